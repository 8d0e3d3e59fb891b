//! DFBT's directly forecasting belief transformer (algorithms.md §14), without reward tokens
//! (the firewall: see the module docs of `belief`).
//!
//! ```text
//! z        = E(s_{t−Δ})                                  bias-free encoder, ReLU
//! h_i      = W_h [z ; W_a a_{t−Δ+i}] + E_pos[i]          i = 0 .. T−1
//! h        = LN_f( Blocks_causal( Drop( LN_0(h) ) ) )    pre-LN blocks, GELU MLP
//! ẑ_{i+1}  = W_o h_i,   ŝ_{t−Δ+i+1} = D(ẑ_{i+1})         bias-free decoder
//! ```
//!
//! All T forecasts come out of one pass, position i from the actions up to a_{t−Δ+i}
//! (causal attention), so no error is fed back into a later forecast.

use autograd::{Float, Graph, Var};
use nn::{
    Activation, AttentionMask, BlockConfig, Dropout, Init, LayerNorm, LearnedPositions, Linear,
    Mlp, MlpConfig, TransformerEncoder, impl_module,
};
use rand::Rng;

use super::BeliefConfig;

/// The bias-free autoencoder of DFBT's belief: E: s → hidden → latent, D: latent → hidden
/// → s, ReLU between (and after E's last layer, as in the reference).
pub fn autoencoder<T: Float>(cfg: &BeliefConfig, rng: &mut impl Rng) -> (Mlp<T>, Mlp<T>) {
    let no_bias = |sizes: &[usize], out: Activation, rng: &mut dyn rand::Rng| {
        let mut m: Mlp<T> = MlpConfig::new(sizes).output(out).build(&mut RngRef(rng));
        for l in &mut m.layers {
            l.bias = None;
        }
        m
    };
    (
        no_bias(
            &[cfg.state_dim, cfg.ae_hidden, cfg.latent],
            Activation::Relu,
            rng,
        ),
        no_bias(
            &[cfg.latent, cfg.ae_hidden, cfg.state_dim],
            Activation::Identity,
            rng,
        ),
    )
}

/// `&mut dyn Rng` as a sized `Rng` (the builders take `impl Rng`).
struct RngRef<'r>(&'r mut dyn rand::Rng);
impl rand::TryRng for RngRef<'_> {
    type Error = core::convert::Infallible;
    fn try_next_u32(&mut self) -> Result<u32, Self::Error> {
        Ok(self.0.next_u32())
    }
    fn try_next_u64(&mut self) -> Result<u64, Self::Error> {
        Ok(self.0.next_u64())
    }
    fn try_fill_bytes(&mut self, dst: &mut [u8]) -> Result<(), Self::Error> {
        self.0.fill_bytes(dst);
        Ok(())
    }
}

/// The causal trunk of the belief transformers (DFBT's and VDPO's):
/// h = LN_f(Blocks_causal(Drop(LN_0(e + E_pos)))) over tokens e `[B, T, d]`, pre-LN blocks with
/// a GELU MLP, GPT-2 / DFBT initialisation (N(0, 0.02) weights, zero biases).
#[derive(Clone, Debug)]
pub struct CausalTrunk<T: Float = f32> {
    /// Learned position embeddings E_pos added to the tokens (at most Δ positions).
    pub positions: LearnedPositions<T>,
    /// LN_0, the layer norm on the embedded tokens before dropout.
    pub ln_in: LayerNorm<T>,
    /// The causal pre-LN blocks (GELU feed-forward), ending with the final norm LN_f.
    pub blocks: TransformerEncoder<T>,
    /// Dropout on the normed tokens; active only when a training RNG is passed.
    pub dropout: Dropout,
}
impl_module!(CausalTrunk<T> { positions, ln_in, blocks });

/// The trunk's initialisation, which its token projections share.
pub const TRUNK_INIT: Init = Init::Normal { std: 0.02 };

impl<T: Float> CausalTrunk<T> {
    /// A trunk of `layers` blocks of width `d_model` with `heads` heads, feed-forward width `d_ff`
    /// and dropout rate `dropout`, over at most `max_len` tokens.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        d_model: usize,
        layers: usize,
        heads: usize,
        d_ff: usize,
        dropout: f64,
        max_len: usize,
        rng: &mut impl Rng,
    ) -> Self {
        let block = BlockConfig {
            d_model,
            heads,
            d_ff,
            dropout,
            activation: Activation::Gelu,
            init: TRUNK_INIT,
            norm_first: true,
        };
        CausalTrunk {
            positions: LearnedPositions::new(max_len, d_model, rng),
            ln_in: LayerNorm::new(d_model),
            blocks: TransformerEncoder::new(layers, &block, rng),
            dropout: Dropout::new(dropout),
        }
    }

    /// h `[B, T, d]` from tokens `[B, T, d]`; `train_rng: None` = evaluation (no dropout).
    pub fn forward<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        tokens: Var,
        mut train_rng: Option<&mut dyn rand::Rng>,
    ) -> Var {
        let h = self.positions.forward(g, tokens);
        let h = self.ln_in.forward(g, h);
        let h = match train_rng.as_mut() {
            Some(r) => self.dropout.forward(g, h, Some(&mut **r)),
            None => h,
        };
        self.blocks
            .forward(g, h, AttentionMask::causal(), train_rng)
    }
}

/// [e_s ; e_a,i] per position: the state embedding `[B, d_s]` repeated along the actions'
/// embeddings `[B, T, d_a]`, giving `[B, T, d_s + d_a]`.
pub fn state_action_tokens<T: Float>(g: &mut Graph<'_, T>, state: Var, actions: Var) -> Var {
    let sa = g.shape(actions);
    let (b, t) = (sa.dim(0), sa.dim(1));
    let ds = g.shape(state).dim(1);
    let s = g.unsqueeze(state, 1);
    let s = g.broadcast_to(s, [b, t, ds]);
    g.concat_last(&[s, actions])
}

/// DFBT's direct forecaster (the module docs' equations): encoder, token projection, causal trunk,
/// latent head and decoder, all Δ forecasts in one pass.
#[derive(Clone, Debug)]
pub struct DirectForecaster<T: Float = f32> {
    /// E, the bias-free state encoder s → latent.
    pub encoder: Mlp<T>,
    /// D, the bias-free decoder latent → s.
    pub decoder: Mlp<T>,
    /// W_a: action embedding.
    pub action_embed: Linear<T>,
    /// W_h: token projection of [z ; W_a a].
    pub token: Linear<T>,
    /// The causal transformer over the T tokens.
    pub trunk: CausalTrunk<T>,
    /// W_o: the latent head.
    pub head: Linear<T>,
}
impl_module!(DirectForecaster<T> { encoder, decoder, action_embed, token, trunk, head });

impl<T: Float> DirectForecaster<T> {
    /// A forecaster of `cfg`'s sizes, initialised as DFBT's reference ([`TRUNK_INIT`] for the
    /// transformer).
    pub fn new(cfg: &BeliefConfig, rng: &mut impl Rng) -> Self {
        let (encoder, decoder) = autoencoder(cfg, rng);
        let (init, d) = (TRUNK_INIT, cfg.d_model);
        let action_embed = Linear::new(cfg.action_dim, d, true, init, rng);
        let token = Linear::new(cfg.latent + d, d, true, init, rng);
        let trunk = CausalTrunk::new(
            d,
            cfg.layers,
            cfg.heads,
            cfg.d_ff,
            cfg.dropout,
            cfg.delay,
            rng,
        );
        DirectForecaster {
            encoder,
            decoder,
            action_embed,
            token,
            trunk,
            head: Linear::new(d, cfg.latent, true, init, rng),
        }
    }

    /// Normalised forecasts `[B, T, |S|]` (the module docs' equations).
    pub fn forecast<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        s0: Var,
        actions: Var,
        train_rng: Option<&mut dyn rand::Rng>,
    ) -> Var {
        let z = self.encoder.forward(g, s0);
        let wa = self.action_embed.forward(g, actions);
        let tokens = state_action_tokens(g, z, wa);
        let h = self.token.forward(g, tokens);
        let h = self.trunk.forward(g, h, train_rng);
        let z_next = self.head.forward(g, h);
        self.decoder.forward(g, z_next)
    }
}
