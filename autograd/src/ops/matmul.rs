//! Matrix products (2-D and batched 3-D, transposed operands as free views) and fused linear.

use crate::graph::Op;
use crate::kernels::matmul::{MatOperand, MatmulPlan, gemm};
use crate::{Float, Graph, Shape, Tensor, Var, pool};

impl<'a, T: Float> Graph<'a, T> {
    /// `op(a)·op(b)` where `op` transposes the last two dims when the flag is set (no copy).
    /// Shapes: `[m,k]·[k,n] -> [m,n]`, `[B,m,k]·[B,k,n] -> [B,m,n]`; a rank-2 (or batch-1)
    /// operand is shared across the other's batch.
    #[track_caller]
    pub fn matmul_t(&mut self, a: Var, b: Var, ta: bool, tb: bool) -> Var {
        let name = match (ta, tb) {
            (false, false) => "matmul",
            (false, true) => "matmul_nt",
            (true, false) => "matmul_tn",
            (true, true) => "matmul_tt",
        };
        let plan = MatmulPlan::new(name, self.shape(a), self.shape(b), ta, tb);
        let (ad, bd) = (self.data(a), self.data(b));
        let mut out = pool::take_for_overwrite(plan.out_shape.numel());
        let (sa, sb) = (
            if ta {
                (plan.k, plan.m)
            } else {
                (plan.m, plan.k)
            },
            if tb {
                (plan.n, plan.k)
            } else {
                (plan.k, plan.n)
            },
        );
        for bi in 0..plan.batch {
            let (ao, bo, co) = plan.offsets(bi);
            gemm(
                &mut out[co..co + plan.m * plan.n],
                false,
                MatOperand::new(&ad[ao..ao + plan.m * plan.k], sa.0, sa.1, ta),
                MatOperand::new(&bd[bo..bo + plan.k * plan.n], sb.0, sb.1, tb),
                T::ONE,
            );
        }
        let t = Tensor::from_vec(plan.out_shape, out);
        self.push_op(t, Op::MatMul { a, b, ta, tb }, &[a, b])
    }
    /// `a·b`: `[m,k]·[k,n]` or batched `[B,m,k]·[B,k,n]`.
    #[track_caller]
    pub fn matmul(&mut self, a: Var, b: Var) -> Var {
        self.matmul_t(a, b, false, false)
    }
    /// `a·bᵀ` (attention scores Q·Kᵀ) without copying b.
    #[track_caller]
    pub fn matmul_nt(&mut self, a: Var, b: Var) -> Var {
        self.matmul_t(a, b, false, true)
    }
    /// `aᵀ·b` without copying a.
    #[track_caller]
    pub fn matmul_tn(&mut self, a: Var, b: Var) -> Var {
        self.matmul_t(a, b, true, false)
    }

    /// Fused `x·W + b`: x `[..., d_in]`, w `[d_in, d_out]`, b `[d_out]` -> `[..., d_out]`.
    /// One node; the bias is added in the matmul's accumulate pass.
    #[track_caller]
    pub fn linear(&mut self, x: Var, w: Var, b: Option<Var>) -> Var {
        let (sx, sw) = (self.shape(x), self.shape(w));
        assert!(
            sw.rank() == 2 && sx.rank() >= 1 && sx.last() == sw.dim(0),
            "linear: input {sx} vs weight {sw}: need x [..., d_in] and w [d_in, d_out]"
        );
        let (d_in, d_out) = (sw.dim(0), sw.dim(1));
        if let Some(b) = b {
            let sb = self.shape(b);
            assert!(
                sb.dims() == [d_out],
                "linear: bias {sb} vs weight {sw}: bias must be [{d_out}]"
            );
        }
        let rows = sx.numel() / d_in.max(1);
        let out_shape = {
            let mut d = sx.dims().to_vec();
            *d.last_mut().unwrap() = d_out;
            Shape::new(&d)
        };
        let mut out = pool::take_for_overwrite(rows * d_out);
        let accumulate = if let Some(b) = b {
            let bias = self.data(b);
            for row in out.chunks_exact_mut(d_out.max(1)) {
                crate::ops_support::copy_short(row, bias);
            }
            true
        } else {
            false
        };
        gemm(
            &mut out,
            accumulate,
            MatOperand::new(self.data(x), rows, d_in, false),
            MatOperand::new(self.data(w), d_in, d_out, false),
            T::ONE,
        );
        let t = Tensor::from_vec(out_shape, out);
        match b {
            Some(bv) => self.push_op(t, Op::Linear { x, w, b }, &[x, w, bv]),
            None => self.push_op(t, Op::Linear { x, w, b }, &[x, w]),
        }
    }

    /// N fused linear layers at once (an ensemble): `x·W_i + b_i` for every member i, with
    /// w `[N, d_in, d_out]`, b `[N, 1, d_out]`, x `[B, d_in]` (every member's input) or
    /// `[N, B, d_in]` (member i's in slice i) -> `[N, B, d_out]`. One node; each member's
    /// bias is added in its matmul's accumulate pass, as `linear` does.
    #[track_caller]
    pub fn ensemble_linear(&mut self, x: Var, w: Var, b: Option<Var>) -> Var {
        let (sx, sw) = (self.shape(x), self.shape(w));
        assert!(
            sw.rank() == 3
                && (sx.rank() == 2 || (sx.rank() == 3 && sx.dim(0) == sw.dim(0)))
                && sx.last() == sw.dim(1),
            "ensemble_linear: input {sx} vs weight {sw}: need w [N, d_in, d_out] and x \
             [B, d_in] or [N, B, d_in]"
        );
        let (members, d_in, d_out) = (sw.dim(0), sw.dim(1), sw.dim(2));
        if let Some(b) = b {
            let sb = self.shape(b);
            assert!(
                sb.dims() == [members, 1, d_out],
                "ensemble_linear: bias {sb} vs weight {sw}: bias must be [{members}, 1, {d_out}]"
            );
        }
        let shared = sx.rank() == 2;
        let rows = if shared { sx.dim(0) } else { sx.dim(1) };
        let mut out = pool::take_for_overwrite(members * rows * d_out);
        let (xd, wd) = (self.data(x), self.data(w));
        let bd = b.map(|b| self.data(b));
        let member = |i: usize, o: &mut [T]| {
            if let Some(bd) = bd {
                let bias = &bd[i * d_out..(i + 1) * d_out];
                for row in o.chunks_exact_mut(d_out.max(1)) {
                    crate::ops_support::copy_short(row, bias);
                }
            }
            let xi = if shared {
                xd
            } else {
                &xd[i * rows * d_in..(i + 1) * rows * d_in]
            };
            let wi = &wd[i * d_in * d_out..(i + 1) * d_in * d_out];
            gemm(
                o,
                bd.is_some(),
                MatOperand::new(xi, rows, d_in, false),
                MatOperand::new(wi, d_in, d_out, false),
                T::ONE,
            );
        };
        for_each_member(&mut out, rows * d_out, rows * d_in * d_out, member);
        let t = Tensor::from_vec([members, rows, d_out], out);
        match b {
            Some(bv) => self.push_op(t, Op::EnsembleLinear { x, w, b }, &[x, w, bv]),
            None => self.push_op(t, Op::EnsembleLinear { x, w, b }, &[x, w]),
        }
    }
}

/// Members with at least this many multiply-adds (rows·d_in·d_out) each run on the rayon pool;
/// smaller ones (acting on one state) one after another, where a task costs more than it saves.
pub(crate) const MEMBER_PARALLEL_MIN: usize = 1 << 15;

/// `f(i, chunk_i)` for every member's `chunk`-long slice of `dst`, in parallel when each has at
/// least `MEMBER_PARALLEL_MIN` of `work` and rayon has threads; each call is the same
/// computation either way.
pub(crate) fn for_each_member<T: Float>(
    dst: &mut [T],
    chunk: usize,
    work: usize,
    f: impl Fn(usize, &mut [T]) + Sync,
) {
    use rayon::prelude::*;
    if chunk == 0 {
        return;
    }
    if work >= MEMBER_PARALLEL_MIN && dst.len() > chunk && rayon::current_num_threads() > 1 {
        dst.par_chunks_mut(chunk)
            .enumerate()
            .for_each(|(i, c)| f(i, c));
    } else {
        dst.chunks_mut(chunk).enumerate().for_each(|(i, c)| f(i, c));
    }
}
