//! Fused losses: mean squared error and Huber, each one node.

use crate::graph::Op;
use crate::{Float, Graph, Tensor, Var};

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
        let mut s = T::ZERO;
        for (&p, &t) in p.iter().zip(t) {
            s += (p - t) * (p - t);
        }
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
