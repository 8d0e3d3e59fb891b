//! D-SAC's recursive belief (algorithms.md §16): a deterministic one-step model in the
//! autoencoder's latent space, trained on single transitions and unrolled along the
//! actions in flight — the foil of DFBT's direct forecast.
//!
//! ```text
//! ẑ_0 = E(s_{t−Δ}),   ẑ_{i+1} = f([ẑ_i ; a_{t−Δ+i}]),   ŝ_{t−Δ+i+1} = D(ẑ_{i+1})
//! L   = mean (D(f([E(s) ; a])) − s′)² + mean (D(E(s)) − s)²      (one-step + reconstruction)
//! ```

use autograd::{Float, Graph, Var};
use nn::{Mlp, MlpConfig, impl_module};
use rand::Rng;

use super::direct::autoencoder;
use super::{BeliefConfig, Windows};

/// D-SAC's recursive forecaster (the module docs' equations): a one-step latent dynamics model
/// unrolled along the actions.
#[derive(Clone, Debug)]
pub struct RecursiveForecaster<T: Float = f32> {
    /// E, the bias-free state encoder s → latent (ẑ_0).
    pub encoder: Mlp<T>,
    /// D, the bias-free decoder ẑ → ŝ.
    pub decoder: Mlp<T>,
    /// f(z, a) → z′.
    pub dynamics: Mlp<T>,
}
impl_module!(RecursiveForecaster<T> { encoder, decoder, dynamics });

impl<T: Float> RecursiveForecaster<T> {
    /// A forecaster of `cfg`'s sizes: f is an MLP [z ; a] → `cfg.dynamics_hidden` → latent.
    pub fn new(cfg: &BeliefConfig, rng: &mut impl Rng) -> Self {
        let (encoder, decoder) = autoencoder(cfg, rng);
        let sizes: Vec<usize> = std::iter::once(cfg.latent + cfg.action_dim)
            .chain(cfg.dynamics_hidden.iter().copied())
            .chain([cfg.latent])
            .collect();
        RecursiveForecaster {
            encoder,
            decoder,
            dynamics: MlpConfig::new(&sizes).build(rng),
        }
    }

    /// Normalised forecasts `[B, T, |S|]`: f applied T times along the actions.
    pub fn forecast<'a>(&'a self, g: &mut Graph<'a, T>, s0: Var, actions: Var) -> Var {
        let sa = g.shape(actions);
        let (b, t, ad) = (sa.dim(0), sa.dim(1), sa.dim(2));
        let mut z = self.encoder.forward(g, s0);
        let mut out = Vec::with_capacity(t);
        for i in 0..t {
            let a = g.narrow(actions, 1, i, 1);
            let a = g.reshape(a, [b, ad]);
            let za = g.concat_last(&[z, a]);
            z = self.dynamics.forward(g, za);
            out.push(self.decoder.forward(g, z));
        }
        g.stack(&out, 1)
    }

    /// The one-step loss of the module docs on the windows' first transitions.
    pub fn one_step_loss<'a>(&'a self, g: &mut Graph<'a, T>, w: &Windows<T>) -> Var {
        let sd = w.s0.dims()[1];
        let (b, delay, ad) = (
            w.actions.dims()[0],
            w.actions.dims()[1],
            w.actions.dims()[2],
        );
        let s = g.constant(w.s0.clone());
        let a_all = g.constant(w.actions.clone());
        let a0 = g.narrow(a_all, 1, 0, 1);
        let a0 = g.reshape(a0, [b, ad]);
        let y_all = g.constant(w.targets.clone());
        let y = g.narrow(y_all, 1, 0, 1);
        let y = g.reshape(y, [b, sd]);
        let _ = delay;
        let z = self.encoder.forward(g, s);
        let za = g.concat_last(&[z, a0]);
        let z_next = self.dynamics.forward(g, za);
        let pred = self.decoder.forward(g, z_next);
        let d = g.sub(pred, y);
        let d2 = g.square(d);
        let one_step = g.mean(d2);
        let recon = self.decoder.forward(g, z);
        let r = g.sub(recon, s);
        let r2 = g.square(r);
        let recon = g.mean(r2);
        g.add(one_step, recon)
    }
}
