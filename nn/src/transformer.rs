//! Transformer encoder blocks (pre-LayerNorm by default, post-LayerNorm on request) and stacks.

use autograd::{Float, Graph, Var};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::attention::{AttentionMask, MultiHeadAttention};
use crate::embedding::Dropout;
use crate::init::Init;
use crate::layer_norm::LayerNorm;
use crate::linear::{Activation, Linear};

/// Reborrows an optional RNG for one call (a plain `as_deref_mut` cannot shorten the trait
/// object's lifetime inside the `Option`).
fn reborrow<'b>(rng: &'b mut Option<&mut dyn rand::Rng>) -> Option<&'b mut dyn rand::Rng> {
    match rng {
        Some(r) => Some(&mut **r),
        None => None,
    }
}

/// Shape of a block.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct BlockConfig {
    /// Width d of every token vector.
    pub d_model: usize,
    /// Attention heads; must divide `d_model`.
    pub heads: usize,
    /// Hidden width of the feed-forward sub-layer.
    pub d_ff: usize,
    /// Dropout probability on each sub-layer's output, in [0, 1); 0.1 from `new`.
    pub dropout: f64,
    /// Activation of the feed-forward hidden layer; GELU (tanh form) from `new`.
    pub activation: Activation,
    /// Initialiser of every linear layer; [`Init::TorchDefault`] from `new`.
    pub init: Init,
    /// LayerNorm before each sub-layer (pre-LN, GPT-2 and the belief transformers) or after
    /// each residual sum (post-LN, the original Transformer and PyTorch's default
    /// `nn.TransformerEncoderLayer(norm_first=False)`). Configs written before the option
    /// existed load as pre-LN.
    #[serde(default = "pre_layer_norm")]
    pub norm_first: bool,
}

fn pre_layer_norm() -> bool {
    true
}

impl BlockConfig {
    /// Pre-LN, GELU feed-forward, dropout 0.1, PyTorch default init.
    pub fn new(d_model: usize, heads: usize, d_ff: usize) -> Self {
        BlockConfig {
            d_model,
            heads,
            d_ff,
            dropout: 0.1,
            activation: Activation::Gelu,
            init: Init::TorchDefault,
            norm_first: true,
        }
    }
}

/// Pre-LN: x ← x + Drop(MHA(LN₁(x))); x ← x + Drop(FF(LN₂(x))).
/// Post-LN: x ← LN₁(x + Drop(MHA(x))); x ← LN₂(x + Drop(FF(x))). FF(h) = W₂ act(W₁ h).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct EncoderBlock<T: Float = f32> {
    /// LayerNorm of the attention sub-layer: before it (pre-LN), or after its residual sum
    /// (post-LN).
    pub ln1: LayerNorm<T>,
    /// Multi-head self-attention.
    pub attn: MultiHeadAttention<T>,
    /// LayerNorm of the feed-forward sub-layer, placed as `ln1`.
    pub ln2: LayerNorm<T>,
    /// First feed-forward layer W₁, `d_model → d_ff`.
    pub ff1: Linear<T>,
    /// Second feed-forward layer W₂, `d_ff → d_model`.
    pub ff2: Linear<T>,
    /// Dropout on each sub-layer's output, before the residual sum.
    pub dropout: Dropout,
    /// The feed-forward activation `act`.
    pub activation: Activation,
    /// Pre-LN (true) or post-LN (false), see [`BlockConfig::norm_first`]; a block saved before
    /// the field existed loads as pre-LN.
    #[serde(default = "pre_layer_norm")]
    pub norm_first: bool,
}
crate::impl_module!(EncoderBlock<T> { ln1, attn, ln2, ff1, ff2 });

impl<T: Float> EncoderBlock<T> {
    /// A block of `cfg`'s shape, drawn from `rng`; panics unless `cfg.heads` divides
    /// `cfg.d_model` and 0 ≤ `cfg.dropout` < 1.
    pub fn new(cfg: &BlockConfig, rng: &mut impl Rng) -> Self {
        EncoderBlock {
            ln1: LayerNorm::new(cfg.d_model),
            attn: MultiHeadAttention::new(cfg.d_model, cfg.heads, cfg.init, rng),
            ln2: LayerNorm::new(cfg.d_model),
            ff1: Linear::new(cfg.d_model, cfg.d_ff, true, cfg.init, rng),
            ff2: Linear::new(cfg.d_ff, cfg.d_model, true, cfg.init, rng),
            dropout: Dropout::new(cfg.dropout),
            activation: cfg.activation,
            norm_first: cfg.norm_first,
        }
    }
    /// x: `[B, T, d]` -> `[B, T, d]`; `train_rng: None` = evaluation (no dropout).
    pub fn forward<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        x: Var,
        mask: AttentionMask<'_>,
        mut train_rng: Option<&mut dyn rand::Rng>,
    ) -> Var {
        if self.norm_first {
            let h = self.ln1.forward(g, x);
            let a = self.self_attention(g, h, mask, reborrow(&mut train_rng));
            let x = g.add(x, a);
            let h = self.ln2.forward(g, x);
            let f = self.feed_forward(g, h, train_rng);
            g.add(x, f)
        } else {
            let a = self.self_attention(g, x, mask, reborrow(&mut train_rng));
            let x = g.add(x, a);
            let x = self.ln1.forward(g, x);
            let f = self.feed_forward(g, x, train_rng);
            let x = g.add(x, f);
            self.ln2.forward(g, x)
        }
    }
    /// Drop(MHA(h)).
    fn self_attention<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        h: Var,
        mask: AttentionMask<'_>,
        train_rng: Option<&mut dyn rand::Rng>,
    ) -> Var {
        let a = self.attn.forward(g, h, mask);
        self.dropout.forward(g, a, train_rng)
    }
    /// Drop(W₂ act(W₁ h)).
    fn feed_forward<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        h: Var,
        train_rng: Option<&mut dyn rand::Rng>,
    ) -> Var {
        let f = self.ff1.forward(g, h);
        let f = self.activation.apply(g, f);
        let f = self.ff2.forward(g, f);
        self.dropout.forward(g, f, train_rng)
    }
}

/// A stack of blocks followed by a final LayerNorm (as GPT-2 / DFBT with pre-LN blocks; with
/// post-LN blocks it is one more normalisation, as PyTorch's `TransformerEncoder(norm=…)`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct TransformerEncoder<T: Float = f32> {
    /// The blocks, applied in order.
    pub blocks: Vec<EncoderBlock<T>>,
    /// LayerNorm after the last block.
    pub final_ln: LayerNorm<T>,
}
crate::impl_module!(TransformerEncoder<T> { blocks, final_ln });

impl<T: Float> TransformerEncoder<T> {
    /// `layers` blocks of `cfg`'s shape, then the final LayerNorm.
    pub fn new(layers: usize, cfg: &BlockConfig, rng: &mut impl Rng) -> Self {
        TransformerEncoder {
            blocks: (0..layers).map(|_| EncoderBlock::new(cfg, rng)).collect(),
            final_ln: LayerNorm::new(cfg.d_model),
        }
    }
    /// x: `[B, T, d]` -> `[B, T, d]`: every block in turn with the same `mask`, then the final
    /// LayerNorm; `train_rng: None` = evaluation (no dropout).
    pub fn forward<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        x: Var,
        mask: AttentionMask<'_>,
        mut train_rng: Option<&mut dyn rand::Rng>,
    ) -> Var {
        let mut h = x;
        for b in &self.blocks {
            h = b.forward(g, h, mask, reborrow(&mut train_rng));
        }
        self.final_ln.forward(g, h)
    }
}
