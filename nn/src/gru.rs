//! A GRU cell (belief baselines use one), PyTorch's equations.

use autograd::{Float, Graph, Var};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::init::Init;
use crate::linear::Linear;

/// r = σ(W_ir x + b_ir + W_hr h + b_hr), z = σ(W_iz x + b_iz + W_hz h + b_hz),
/// n = tanh(W_in x + b_in + r ⊙ (W_hn h + b_hn)), h' = (1 − z) ⊙ n + z ⊙ h.
/// The three gates are packed [r | z | n] along the output axis, as `torch.nn.GRUCell`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct GruCell<T: Float = f32> {
    /// Input-to-hidden weights W_i· and biases b_i·, `d_in → 3·d_hidden`, packed [r | z | n].
    pub input: Linear<T>,
    /// Hidden-to-hidden weights W_h· and biases b_h·, `d_hidden → 3·d_hidden`, packed [r | z | n].
    pub hidden: Linear<T>,
}
crate::impl_module!(GruCell<T> { input, hidden });

impl<T: Float> GruCell<T> {
    /// PyTorch's init for recurrent layers: every weight and bias U(±1/√hidden).
    pub fn new(d_in: usize, d_hidden: usize, rng: &mut impl Rng) -> Self {
        let b = 1.0 / (d_hidden as f64).sqrt();
        let init = Init::Uniform { lo: -b, hi: b };
        GruCell {
            input: Linear::new(d_in, 3 * d_hidden, true, init, rng),
            hidden: Linear::new(d_hidden, 3 * d_hidden, true, init, rng),
        }
    }
    /// Width of the hidden state h.
    pub fn d_hidden(&self) -> usize {
        self.hidden.d_in()
    }
    /// x: `[B, d_in]`, h: `[B, d_hidden]` -> h': `[B, d_hidden]`
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, x: Var, h: Var) -> Var {
        let d = self.d_hidden();
        let gi = self.input.forward(g, x);
        let gh = self.hidden.forward(g, h);
        let (i_r, i_z, i_n) = (
            g.narrow_last(gi, 0, d),
            g.narrow_last(gi, d, d),
            g.narrow_last(gi, 2 * d, d),
        );
        let (h_r, h_z, h_n) = (
            g.narrow_last(gh, 0, d),
            g.narrow_last(gh, d, d),
            g.narrow_last(gh, 2 * d, d),
        );
        let r = g.add(i_r, h_r);
        let r = g.sigmoid(r);
        let z = g.add(i_z, h_z);
        let z = g.sigmoid(z);
        let rn = g.mul(r, h_n);
        let n = g.add(i_n, rn);
        let n = g.tanh(n);
        // h' = n + z ⊙ (h − n)
        let hn = g.sub(h, n);
        let zh = g.mul(z, hn);
        g.add(n, zh)
    }
}
