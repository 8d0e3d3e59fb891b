//! The recurrent belief (DT-CORL's GRU baseline, algorithms.md §15–16; D-Dreamer's kind of
//! latent model): the autoencoder's latent of the observed state starts a GRU, which reads
//! the actions in flight one by one; each hidden state is the latent of the next state.
//!
//! ```text
//! h_0 = E(s_{t−Δ}),   h_{i+1} = GRU(a_{t−Δ+i}, h_i),   ŝ_{t−Δ+i+1} = D(h_{i+1})
//! L   = Σ mask (ŝ − s)² / Σ mask     over all Δ positions of a window (trained unrolled)
//! ```
//!
//! Unlike the recursive model (one-step training, errors compound when unrolled) it is
//! trained through the whole unroll, like the transformer; unlike the transformer its cost
//! per position does not grow with Δ.

use autograd::{Float, Graph, Var};
use nn::{GruCell, Mlp, impl_module};
use rand::Rng;

use super::BeliefConfig;
use super::direct::autoencoder;

/// The recurrent forecaster (the module docs' equations): the autoencoder's latent of the observed
/// state starts a GRU over the actions.
#[derive(Clone, Debug)]
pub struct GruForecaster<T: Float = f32> {
    /// E, the bias-free state encoder s → latent (h_0).
    pub encoder: Mlp<T>,
    /// D, the bias-free decoder h → ŝ.
    pub decoder: Mlp<T>,
    /// GRU(a, h) → h′ with |h| = the latent's size.
    pub cell: GruCell<T>,
}
impl_module!(GruForecaster<T> { encoder, decoder, cell });

impl<T: Float> GruForecaster<T> {
    /// A forecaster of `cfg`'s sizes (the GRU's hidden size is `cfg.latent`).
    pub fn new(cfg: &BeliefConfig, rng: &mut impl Rng) -> Self {
        let (encoder, decoder) = autoencoder(cfg, rng);
        GruForecaster {
            encoder,
            decoder,
            cell: GruCell::new(cfg.action_dim, cfg.latent, rng),
        }
    }

    /// Normalised forecasts `[B, T, |S|]`: the GRU unrolled along the T actions.
    pub fn forecast<'a>(&'a self, g: &mut Graph<'a, T>, s0: Var, actions: Var) -> Var {
        let sa = g.shape(actions);
        let (b, t, ad) = (sa.dim(0), sa.dim(1), sa.dim(2));
        let mut h = self.encoder.forward(g, s0);
        let mut out = Vec::with_capacity(t);
        for i in 0..t {
            let a = g.narrow(actions, 1, i, 1);
            let a = g.reshape(a, [b, ad]);
            h = self.cell.forward(g, a, h);
            out.push(self.decoder.forward(g, h));
        }
        g.stack(&out, 1)
    }
}
