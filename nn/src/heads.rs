//! Policy heads shared by every algorithm: categorical over discrete actions, diagonal
//! Gaussian, and the tanh-squashed Gaussian of SAC (algorithms.md §0.4). Noise is sampled
//! outside the tape and enters as a constant, so no stochastic op needs a backward.

use autograd::{Float, Graph, Tensor, Var};
use rand::{Rng, RngExt};
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

/// ½·log(2π)
const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_8;

/// A tensor of standard-normal draws (reparameterisation noise ε).
pub fn standard_normal<T: Float>(
    shape: impl Into<autograd::Shape>,
    rng: &mut impl Rng,
) -> Tensor<T> {
    Tensor::from_fn(shape, |_| T::from_f64(StandardNormal.sample(rng)))
}

// ------------------------------------------------------------------ categorical

/// log π(·|s) from logits `[B, n]`.
pub fn categorical_log_probs<T: Float>(g: &mut Graph<'_, T>, logits: Var) -> Var {
    g.log_softmax_last(logits)
}
/// log π(a|s) for one action per row: `[B, n]` -> `[B, 1]`.
pub fn categorical_log_prob<T: Float>(g: &mut Graph<'_, T>, logits: Var, actions: &[usize]) -> Var {
    let lp = g.log_softmax_last(logits);
    g.gather_last(lp, actions)
}
/// H = −Σ p log p per row: `[B, n]` -> `[B, 1]`.
pub fn categorical_entropy<T: Float>(g: &mut Graph<'_, T>, logits: Var) -> Var {
    let lp = g.log_softmax_last(logits);
    let p = g.exp(lp);
    let plp = g.mul(p, lp);
    let s = g.sum_last(plp);
    g.neg(s)
}
/// Row-wise argmax of `[B, n]` values (first index on ties): the greedy action.
#[track_caller]
pub fn greedy<T: Float>(values: &[T], n: usize) -> Vec<usize> {
    assert!(
        n > 0 && values.len().is_multiple_of(n),
        "greedy: {} values are not rows of {n}",
        values.len()
    );
    values
        .chunks_exact(n)
        .map(|row| {
            let mut best = 0;
            for (j, &v) in row.iter().enumerate() {
                if v > row[best] {
                    best = j;
                }
            }
            best
        })
        .collect()
}
/// One sampled action per row of `[B, n]` logits (inverse CDF of the softmax, in f64).
#[track_caller]
pub fn sample_categorical<T: Float>(logits: &[T], n: usize, rng: &mut impl Rng) -> Vec<usize> {
    assert!(
        n > 0 && logits.len().is_multiple_of(n),
        "sample_categorical: {} logits are not rows of {n}",
        logits.len()
    );
    logits
        .chunks_exact(n)
        .map(|row| {
            let m = row
                .iter()
                .map(|v| v.to_f64())
                .fold(f64::NEG_INFINITY, f64::max);
            let w: Vec<f64> = row.iter().map(|v| (v.to_f64() - m).exp()).collect();
            let total: f64 = w.iter().sum();
            let mut u = rng.random_range(0.0..total);
            for (j, &wj) in w.iter().enumerate() {
                if u < wj {
                    return j;
                }
                u -= wj;
            }
            n - 1
        })
        .collect()
}

// ------------------------------------------------------------------ Gaussian

/// The two log-std parameterisations of algorithms.md §0.4.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum LogStd {
    /// A (CleanRL family: AD-RL, VDPO, DFBT): log σ = lo + ½(hi − lo)(tanh(u) + 1), lo = −5, hi = 2.
    Squash {
        /// Lower bound l of log σ.
        lo: f64,
        /// Upper bound h of log σ.
        hi: f64,
    },
    /// B (BPQL): clamp(u, lo, hi), lo = −20, hi = 2.
    Clamp {
        /// Lower bound of log σ.
        lo: f64,
        /// Upper bound of log σ.
        hi: f64,
    },
}

impl LogStd {
    /// Parameterisation A with the CleanRL family's bounds: log σ squashed into [−5, 2].
    pub const CLEANRL: LogStd = LogStd::Squash { lo: -5.0, hi: 2.0 };
    /// Parameterisation B with BPQL's bounds: log σ clamped to [−20, 2].
    pub const BPQL: LogStd = LogStd::Clamp { lo: -20.0, hi: 2.0 };
    /// Raw head output -> log σ.
    pub fn apply<T: Float>(self, g: &mut Graph<'_, T>, raw: Var) -> Var {
        match self {
            LogStd::Squash { lo, hi } => {
                let t = g.tanh(raw);
                g.affine(
                    t,
                    T::from_f64(0.5 * (hi - lo)),
                    T::from_f64(lo + 0.5 * (hi - lo)),
                )
            }
            LogStd::Clamp { lo, hi } => g.clamp(raw, T::from_f64(lo), T::from_f64(hi)),
        }
    }
}

/// Σ_j log N(x_j; μ_j, σ_j) per row: `[B, A]` -> `[B, 1]`.
pub fn gaussian_log_prob<T: Float>(g: &mut Graph<'_, T>, mean: Var, log_std: Var, x: Var) -> Var {
    let std = g.exp(log_std);
    let z = g.sub(x, mean);
    let z = g.div(z, std);
    let z2 = g.square(z);
    let lp = g.affine(z2, T::from_f64(-0.5), T::from_f64(-HALF_LOG_2PI));
    let lp = g.sub(lp, log_std);
    g.sum_last(lp)
}
/// Entropy of a diagonal Gaussian per row: Σ_j (log σ_j + ½ log 2πe) -> `[B, 1]`.
pub fn gaussian_entropy<T: Float>(g: &mut Graph<'_, T>, log_std: Var) -> Var {
    let e = g.add_scalar(log_std, T::from_f64(0.5 + HALF_LOG_2PI));
    g.sum_last(e)
}
/// Reparameterised sample μ + σ ε with ε a constant `[B, A]`.
pub fn gaussian_sample<T: Float>(
    g: &mut Graph<'_, T>,
    mean: Var,
    log_std: Var,
    eps: Tensor<T>,
) -> Var {
    let std = g.exp(log_std);
    let e = g.constant(eps);
    let n = g.mul(std, e);
    g.add(mean, n)
}

/// SAC's tanh-squashed Gaussian, rescaled to the action box:
/// u = μ + σε, y = tanh u, a = c·y + b with c = (hi − lo)/2, b = (hi + lo)/2, and
/// log π(a) = Σ_j [log N(u_j; μ_j, σ_j) − log(c_j(1 − y_j²) + 1e-6)] (algorithms.md §0.4).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TanhGaussian {
    /// Half-width of the action box per dimension, c = (high − low)/2.
    pub scale: Vec<f64>,
    /// Centre of the action box per dimension, b = (high + low)/2.
    pub bias: Vec<f64>,
    /// How the raw log-std head output becomes log σ.
    pub log_std: LogStd,
}

impl TanhGaussian {
    /// The head for the action box `[low, high]` (one entry per action dimension); panics unless
    /// both have the same length and every bound is finite with low < high.
    #[track_caller]
    pub fn new(low: &[f64], high: &[f64], log_std: LogStd) -> Self {
        assert!(
            low.len() == high.len()
                && low
                    .iter()
                    .zip(high)
                    .all(|(l, h)| l < h && l.is_finite() && h.is_finite()),
            "TanhGaussian: bad action bounds {low:?} .. {high:?}"
        );
        TanhGaussian {
            scale: low.iter().zip(high).map(|(l, h)| 0.5 * (h - l)).collect(),
            bias: low.iter().zip(high).map(|(l, h)| 0.5 * (h + l)).collect(),
            log_std,
        }
    }
    /// Number of action dimensions A.
    pub fn action_dim(&self) -> usize {
        self.scale.len()
    }
    fn rescale<T: Float>(&self, g: &mut Graph<'_, T>, y: Var) -> Var {
        let a = self.action_dim();
        let c = g.constant(Tensor::from_fn([a], |j| T::from_f64(self.scale[j])));
        let b = g.constant(Tensor::from_fn([a], |j| T::from_f64(self.bias[j])));
        let s = g.mul(y, c);
        g.add(s, b)
    }
    /// Reparameterised action and its log-probability: mean and raw log-std `[B, A]`,
    /// ε `[B, A]` standard normal -> (action `[B, A]`, log π `[B, 1]`). An ensemble's
    /// `[N, B, A]` works alike (log π `[N, B, 1]`): every step is elementwise or over the
    /// last axis.
    #[track_caller]
    pub fn sample<T: Float>(
        &self,
        g: &mut Graph<'_, T>,
        mean: Var,
        raw_log_std: Var,
        eps: Tensor<T>,
    ) -> (Var, Var) {
        let s = g.shape(mean);
        assert!(
            (s.rank() == 2 || s.rank() == 3)
                && s.dim(s.rank() - 1) == self.action_dim()
                && eps.shape() == s
                && g.shape(raw_log_std) == s,
            "TanhGaussian::sample: mean {s}, log-std {}, eps {} for {} action dims",
            g.shape(raw_log_std),
            eps.shape(),
            self.action_dim()
        );
        let log_std = self.log_std.apply(g, raw_log_std);
        let std = g.exp(log_std);
        let e = g.constant(eps);
        let noise = g.mul(std, e);
        let u = g.add(mean, noise);
        // log N(u; μ, σ) = −½ε² − log σ − ½ log 2π  ((u − μ)/σ = ε exactly)
        let e2 = g.square(e);
        let gauss = g.affine(e2, T::from_f64(-0.5), T::from_f64(-HALF_LOG_2PI));
        let gauss = g.sub(gauss, log_std);
        let y = g.tanh(u);
        // log(c(1 − y²) + 1e-6)
        let y2 = g.square(y);
        let one_minus = g.rsub_scalar(y2, T::ONE);
        let a = self.action_dim();
        let c = g.constant(Tensor::from_fn([a], |j| T::from_f64(self.scale[j])));
        let jac = g.mul(one_minus, c);
        let jac = g.add_scalar(jac, T::from_f64(1e-6));
        let log_jac = g.log(jac);
        let lp = g.sub(gauss, log_jac);
        let log_prob = g.sum_last(lp);
        (self.rescale(g, y), log_prob)
    }
    /// The deterministic (evaluation) action c·tanh(μ) + b.
    pub fn deterministic<T: Float>(&self, g: &mut Graph<'_, T>, mean: Var) -> Var {
        let y = g.tanh(mean);
        self.rescale(g, y)
    }
}
