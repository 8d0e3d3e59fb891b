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
}
