//! Fused losses: mean squared error and Huber, each one node.

use crate::graph::Op;
use crate::kernels::reduce::lane_sum;
use crate::kernels::{Kernel, dispatch};
use crate::{Float, Graph, Tensor, Var, pool};

impl<'a, T: Float> Graph<'a, T> {
    #[track_caller]
    fn check_same(&self, op: &str, a: Var, b: Var) {
        let (sa, sb) = (self.shape(a), self.shape(b));
        assert!(
            sa == sb,
            "{op}: pred {sa} vs target {sb}: shapes must be equal"
        );
    }
    /// `mean((pred − target)²)` -> scalar. Shapes must be equal (no silent broadcasting of a
    /// `[B]` target against `[B, 1]` predictions, a classic RL bug).
    #[track_caller]
    pub fn mse(&mut self, pred: Var, target: Var) -> Var {
        self.check_same("mse", pred, target);
        let (p, t) = (self.data(pred), self.data(target));
        let s = lane_sum(p.len(), |i| (p[i] - t[i]) * (p[i] - t[i]));
        let loss = s / T::from_usize(p.len().max(1));
        self.push_op(
            Tensor::scalar(loss),
            Op::Mse { pred, target },
            &[pred, target],
        )
    }
    /// Mean Huber loss (PyTorch's `HuberLoss(delta)`): ½d² for |d| ≤ δ, δ(|d| − ½δ) beyond.
    #[track_caller]
    pub fn huber(&mut self, pred: Var, target: Var, delta: T) -> Var {
        self.check_same("huber", pred, target);
        assert!(delta > T::ZERO, "huber: delta must be > 0, got {delta}");
        let (p, t) = (self.data(pred), self.data(target));
        let mut s = T::ZERO;
        for (&p, &t) in p.iter().zip(t) {
            let d = (p - t).abs();
            s += if d <= delta {
                T::HALF * d * d
            } else {
                delta * (d - T::HALF * delta)
            };
        }
        let loss = s / T::from_usize(p.len().max(1));
        let op = Op::Huber {
            pred,
            target,
            delta,
        };
        self.push_op(Tensor::scalar(loss), op, &[pred, target])
    }
}

/// Mean and 1/√(var + eps) of one row (biased variance, as PyTorch).
#[inline(always)]
pub(crate) fn row_stats<T: Float>(row: &[T], eps: T) -> (T, T) {
    let n = T::from_usize(row.len().max(1));
    let mean = lane_sum(row.len(), |i| row[i]) / n;
    let var = lane_sum(row.len(), |i| (row[i] - mean) * (row[i] - mean)) / n;
    (mean, T::ONE / (var + eps).sqrt())
}

impl<'a, T: Float> Graph<'a, T> {
    /// Fused layer norm over the last axis: `(x − mean)/√(var + eps)·γ + β`, x `[..., d]`,
    /// γ and β `[d]`.
    #[track_caller]
    pub fn layer_norm_last(&mut self, x: Var, gamma: Var, beta: Var, eps: T) -> Var {
        let sx = self.shape(x);
        let d = sx.last();
        for (name, v) in [("gamma", gamma), ("beta", beta)] {
            let s = self.shape(v);
            assert!(
                s.dims() == [d],
                "layer_norm_last: input {sx} vs {name} {s}: {name} must be [{d}]"
            );
        }
        let (xd, gd, bd) = (self.data(x), self.data(gamma), self.data(beta));
        let mut out = pool::take_for_overwrite(sx.numel());
        dispatch(LayerNormRows {
            x: xd,
            gamma: gd,
            beta: bd,
            eps,
            out: &mut out,
        });
        let op = Op::LayerNorm {
            x,
            gamma,
            beta,
            eps,
        };
        self.push_op(Tensor::from_vec(sx, out), op, &[x, gamma, beta])
    }
}

/// Layer norm's forward rows: `out = (x − μ)·r·γ + β` per row of `x` (dispatched: AVX2
/// where the machine has it, same bits as baseline, kernels/elementwise.rs).
struct LayerNormRows<'s, T> {
    x: &'s [T],
    gamma: &'s [T],
    beta: &'s [T],
    eps: T,
    out: &'s mut [T],
}

impl<T: Float> Kernel for LayerNormRows<'_, T> {
    #[inline(always)]
    fn run(self) {
        let d = self.gamma.len().max(1);
        for (row, o) in self.x.chunks_exact(d).zip(self.out.chunks_exact_mut(d)) {
            let (mean, rstd) = row_stats(row, self.eps);
            for (((o, &v), &g), &b) in o.iter_mut().zip(row).zip(self.gamma).zip(self.beta) {
                *o = (v - mean) * rstd * g + b;
            }
        }
    }
}

/// Layer norm's backward rows (x̂ = (x − μ)·r, r = 1/√(σ² + eps), y = x̂γ + β, dx̂ = dy·γ):
/// `dγ += Σ_rows dy·x̂` and `dx (=|+=) r·(dx̂ − mean(dx̂) − x̂·mean(dx̂·x̂))`, one pass per row
/// that recomputes its statistics. Dispatched like the forward.
pub(crate) struct LayerNormBackward<'s, T> {
    pub x: &'s [T],
    pub gamma: &'s [T],
    pub dy: &'s [T],
    pub eps: T,
    pub dgamma: Option<&'s mut [T]>,
    /// dx's buffer and whether it is fresh (overwrite) or adds
    pub dx: Option<(&'s mut [T], bool)>,
}

impl<T: Float> Kernel for LayerNormBackward<'_, T> {
    #[inline(always)]
    fn run(self) {
        let LayerNormBackward {
            x,
            gamma,
            dy,
            eps,
            mut dgamma,
            mut dx,
        } = self;
        let d = gamma.len().max(1);
        let inv_d = T::ONE / T::from_usize(d);
        for (r, (row, gr)) in x.chunks_exact(d).zip(dy.chunks_exact(d)).enumerate() {
            let (mean, rstd) = row_stats(row, eps);
            if let Some(dg) = dgamma.as_deref_mut() {
                for ((o, &v), &gy) in dg.iter_mut().zip(row).zip(gr) {
                    *o += gy * (v - mean) * rstd;
                }
            }
            if let Some((dst, fresh)) = dx.as_mut() {
                let m1 = lane_sum(d, |c| gr[c] * gamma[c]) * inv_d;
                let m2 = lane_sum(d, |c| gr[c] * gamma[c] * (row[c] - mean) * rstd) * inv_d;
                let dr = &mut dst[r * d..(r + 1) * d];
                let terms = dr.iter_mut().zip(row).zip(gr).zip(gamma);
                if *fresh {
                    for (((o, &v), &gy), &ga) in terms {
                        *o = rstd * (gy * ga - m1 - (v - mean) * rstd * m2);
                    }
                } else {
                    for (((o, &v), &gy), &ga) in terms {
                        *o += rstd * (gy * ga - m1 - (v - mean) * rstd * m2);
                    }
                }
            }
        }
    }
}
