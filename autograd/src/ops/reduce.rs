//! Reductions (over all elements or one axis), logsumexp, softmax and log-softmax.

use crate::graph::{Op, ReduceOp};
use crate::kernels::axis::for_each_lane;
use crate::{Float, Graph, Shape, Tensor, Var, pool};

#[track_caller]
fn check_axis(op: &str, shape: Shape, axis: usize) {
    assert!(
        axis < shape.rank(),
        "{op}: axis {axis} out of range for shape {shape} (rank {})",
        shape.rank()
    );
}

/// Reduces each lane of `x` seen as (outer, len, inner) into `out` (outer·inner).
fn reduce_lanes<T: Float>(
    kind: ReduceOp,
    x: &[T],
    (outer, len, inner): (usize, usize, usize),
    out: &mut [T],
) {
    match kind {
        ReduceOp::Sum | ReduceOp::Mean => {
            // sum with the inner index innermost, so the loop is a contiguous vector add
            out.fill(T::ZERO);
            for o in 0..outer {
                let dst = &mut out[o * inner..(o + 1) * inner];
                for l in 0..len {
                    let src = &x[(o * len + l) * inner..(o * len + l + 1) * inner];
                    for (d, &s) in dst.iter_mut().zip(src) {
                        *d += s;
                    }
                }
            }
            if kind == ReduceOp::Mean {
                let inv = T::ONE / T::from_usize(len);
                out.iter_mut().for_each(|v| *v *= inv);
            }
        }
        ReduceOp::Max | ReduceOp::Min => {
            let is_max = kind == ReduceOp::Max;
            for_each_lane(outer, len, inner, |lane, base| {
                let mut best = x[base];
                for l in 1..len {
                    let v = x[base + l * inner];
                    if (is_max && v > best) || (!is_max && v < best) || v.is_nan() {
                        best = v;
                    }
                }
                out[lane] = best;
            });
        }
    }
}

impl<'a, T: Float> Graph<'a, T> {
    #[track_caller]
    fn reduce(&mut self, kind: ReduceOp, x: Var, axis: Option<usize>, keepdim: bool) -> Var {
        let sx = self.shape(x);
        let name = match kind {
            ReduceOp::Sum => "sum",
            ReduceOp::Mean => "mean",
            ReduceOp::Max => "max",
            ReduceOp::Min => "min",
        };
        let (lanes, out_shape) = match axis {
            None => ((1, sx.numel(), 1), Shape::scalar()),
            Some(ax) => {
                check_axis(name, sx, ax);
                let s = if keepdim {
                    sx.with_dim(ax, 1)
                } else {
                    sx.without_dim(ax)
                };
                (sx.split_at_axis(ax), s)
            }
        };
        assert!(
            lanes.1 > 0 || matches!(kind, ReduceOp::Sum),
            "{name}: cannot reduce an empty axis (shape {sx})"
        );
        let mut out = pool::take_for_overwrite(out_shape.numel());
        reduce_lanes(kind, self.data(x), lanes, &mut out);
        let op = Op::Reduce {
            x,
            kind,
            axis: axis.map(|a| a as u8),
        };
        self.push_op(Tensor::from_vec(out_shape, out), op, &[x])
    }

    /// Sum of all elements -> scalar `[]`.
    #[track_caller]
    pub fn sum(&mut self, x: Var) -> Var {
        self.reduce(ReduceOp::Sum, x, None, false)
    }
    /// Mean of all elements -> scalar `[]`.
    #[track_caller]
    pub fn mean(&mut self, x: Var) -> Var {
        self.reduce(ReduceOp::Mean, x, None, false)
    }
    /// Largest element -> scalar; the gradient goes to the first maximal element.
    #[track_caller]
    pub fn max_all(&mut self, x: Var) -> Var {
        self.reduce(ReduceOp::Max, x, None, false)
    }
    /// Smallest element -> scalar; the gradient goes to the first minimal element.
    #[track_caller]
    pub fn min_all(&mut self, x: Var) -> Var {
        self.reduce(ReduceOp::Min, x, None, false)
    }
    /// Sum over `axis`; `keepdim` keeps it as size 1.
    #[track_caller]
    pub fn sum_axis(&mut self, x: Var, axis: usize, keepdim: bool) -> Var {
        self.reduce(ReduceOp::Sum, x, Some(axis), keepdim)
    }
    /// Mean over `axis`.
    #[track_caller]
    pub fn mean_axis(&mut self, x: Var, axis: usize, keepdim: bool) -> Var {
        self.reduce(ReduceOp::Mean, x, Some(axis), keepdim)
    }
    /// Max over `axis`; the gradient goes to the first maximal element of each lane.
    #[track_caller]
    pub fn max_axis(&mut self, x: Var, axis: usize, keepdim: bool) -> Var {
        self.reduce(ReduceOp::Max, x, Some(axis), keepdim)
    }
    /// Min over `axis`; the gradient goes to the first minimal element of each lane.
    #[track_caller]
    pub fn min_axis(&mut self, x: Var, axis: usize, keepdim: bool) -> Var {
        self.reduce(ReduceOp::Min, x, Some(axis), keepdim)
    }
    /// `[..., n] -> [..., 1]` sum over the last axis.
    #[track_caller]
    pub fn sum_last(&mut self, x: Var) -> Var {
        let ax = self.last_axis("sum_last", x);
        self.sum_axis(x, ax, true)
    }
    /// `[..., n] -> [..., 1]` mean over the last axis.
    #[track_caller]
    pub fn mean_last(&mut self, x: Var) -> Var {
        let ax = self.last_axis("mean_last", x);
        self.mean_axis(x, ax, true)
    }
    /// `[..., n] -> [..., 1]` max over the last axis.
    #[track_caller]
    pub fn max_last(&mut self, x: Var) -> Var {
        let ax = self.last_axis("max_last", x);
        self.max_axis(x, ax, true)
    }
    #[track_caller]
    pub(crate) fn last_axis(&self, op: &str, x: Var) -> usize {
        let s = self.shape(x);
        assert!(s.rank() > 0, "{op}: needs rank >= 1, got a scalar");
        s.rank() - 1
    }

    #[track_caller]
    fn softmax_family(&mut self, x: Var, axis: usize, which: u8) -> Var {
        let name = ["softmax", "log_softmax", "logsumexp"][which as usize];
        let sx = self.shape(x);
        check_axis(name, sx, axis);
        let (outer, len, inner) = sx.split_at_axis(axis);
        let xs = self.data(x);
        let out_shape = if which == 2 { sx.with_dim(axis, 1) } else { sx };
        let mut out = pool::take_for_overwrite(out_shape.numel());
        for_each_lane(outer, len, inner, |lane, base| {
            let at = |l: usize| base + l * inner;
            let mut m = T::NEG_INFINITY;
            for l in 0..len {
                m = m.maxf(xs[at(l)]);
            }
            if m == T::NEG_INFINITY {
                // Fully masked lane (every entry −inf): softmax is defined as zeros rather
                // than NaN (architecture.md §9); log-softmax and logsumexp are −inf.
                match which {
                    0 => (0..len).for_each(|l| out[at(l)] = T::ZERO),
                    1 => (0..len).for_each(|l| out[at(l)] = T::NEG_INFINITY),
                    _ => out[lane] = T::NEG_INFINITY,
                }
                return;
            }
            let mut s = T::ZERO;
            if which == 0 {
                // softmax: keep each e^{x−m} in the output, then normalise (one exp per element)
                for l in 0..len {
                    let e = (xs[at(l)] - m).exp_kernel();
                    out[at(l)] = e;
                    s += e;
                }
            } else {
                for l in 0..len {
                    s += (xs[at(l)] - m).exp();
                }
            }
            match which {
                0 => {
                    let inv = T::ONE / s;
                    (0..len).for_each(|l| out[at(l)] *= inv)
                }
                1 => {
                    let lse = m + s.ln();
                    (0..len).for_each(|l| out[at(l)] = xs[at(l)] - lse)
                }
                _ => out[lane] = m + s.ln(),
            }
        });
        let ax = axis as u8;
        let op = match which {
            0 => Op::Softmax { x, axis: ax },
            1 => Op::LogSoftmax { x, axis: ax },
            _ => Op::LogSumExp { x, axis: ax },
        };
        self.push_op(Tensor::from_vec(out_shape, out), op, &[x])
    }

    /// Softmax along `axis` (stable; a fully −inf lane gives zeros).
    #[track_caller]
    pub fn softmax(&mut self, x: Var, axis: usize) -> Var {
        self.softmax_family(x, axis, 0)
    }
    /// Log-softmax along `axis` (stable).
    #[track_caller]
    pub fn log_softmax(&mut self, x: Var, axis: usize) -> Var {
        self.softmax_family(x, axis, 1)
    }
    /// log Σ exp along `axis`, keeping it as size 1 (stable).
    #[track_caller]
    pub fn logsumexp(&mut self, x: Var, axis: usize) -> Var {
        self.softmax_family(x, axis, 2)
    }
    /// `logsumexp` over `axis` with the axis removed.
    #[track_caller]
    pub fn logsumexp_squeezed(&mut self, x: Var, axis: usize) -> Var {
        let y = self.logsumexp(x, axis);
        let s = self.shape(x).without_dim(axis);
        self.reshape(y, s)
    }
    /// Softmax over the last axis.
    #[track_caller]
    pub fn softmax_last(&mut self, x: Var) -> Var {
        let ax = self.last_axis("softmax_last", x);
        self.softmax(x, ax)
    }
    /// Log-softmax over the last axis.
    #[track_caller]
    pub fn log_softmax_last(&mut self, x: Var) -> Var {
        let ax = self.last_axis("log_softmax_last", x);
        self.log_softmax(x, ax)
    }
    /// `[..., n] -> [..., 1]` log Σ exp over the last axis.
    #[track_caller]
    pub fn logsumexp_last(&mut self, x: Var) -> Var {
        let ax = self.last_axis("logsumexp_last", x);
        self.logsumexp(x, ax)
    }
}
