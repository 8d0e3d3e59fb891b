//! Fused losses: mean squared error and Huber, each one node.

use crate::graph::Op;
use crate::kernels::reduce::lane_sum;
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
        for (row, o) in xd
            .chunks_exact(d.max(1))
            .zip(out.chunks_exact_mut(d.max(1)))
        {
            let (mean, rstd) = row_stats(row, eps);
            for (((o, &v), &g), &b) in o.iter_mut().zip(row).zip(gd).zip(bd) {
                *o = (v - mean) * rstd * g + b;
            }
        }
        let op = Op::LayerNorm {
            x,
            gamma,
            beta,
            eps,
        };
        self.push_op(Tensor::from_vec(sx, out), op, &[x, gamma, beta])
    }
}
