//! Fused multi-head scaled dot-product attention: one node instead of split-heads, two
//! batched matmuls, scale, mask, softmax and merge-heads (kernels/attention.rs).

use crate::graph::Op;
use crate::kernels::attention::{AttentionDims, KeySpans, row_dots, softmax_rows, weighted_rows};
use crate::{Float, Graph, Shape, Tensor, Var, pool};

impl<'a, T: Float> Graph<'a, T> {
    /// `softmax(scale·Q_h K_hᵀ + mask) V_h` for every head h, on token-major tensors:
    /// `q` `[B, Tq, H·dh]`, `k` and `v` `[B, Tk, H·dh]` -> `[B, Tq, H·dh]`, head h in columns
    /// `h·dh..(h+1)·dh`. `mask` is an additive constant (0 / −inf), `[Tq, Tk]` shared by
    /// every sequence and head, or `[B·H, Tq, Tk]`; a query whose keys are all −inf gets a
    /// zero context. The softmax is kept for the backward pass (B·H·Tq·Tk values).
    #[track_caller]
    pub fn attention(
        &mut self,
        q: Var,
        k: Var,
        v: Var,
        heads: usize,
        scale: T,
        mask: Option<Var>,
    ) -> Var {
        let (sq, sk, sv) = (self.shape(q), self.shape(k), self.shape(v));
        assert!(
            sq.rank() == 3 && sk.rank() == 3 && sk == sv,
            "attention: q {sq}, k {sk}, v {sv}: need q [B, Tq, D] and k, v both [B, Tk, D]"
        );
        assert!(
            sq.dim(0) == sk.dim(0) && sq.dim(2) == sk.dim(2),
            "attention: q {sq} vs k {sk}: batch and width must agree"
        );
        assert!(
            heads > 0 && sq.dim(2).is_multiple_of(heads),
            "attention: width {} of q {sq} does not split into {heads} heads",
            sq.dim(2)
        );
        let dims = AttentionDims {
            batch: sq.dim(0),
            heads,
            tq: sq.dim(1),
            tk: sk.dim(1),
            dh: sq.dim(2) / heads,
        };
        if let Some(m) = mask {
            let sm = self.shape(m);
            let shared = Shape::new(&[dims.tq, dims.tk]);
            let per_head = Shape::new(&[dims.batch * heads, dims.tq, dims.tk]);
            assert!(
                sm == shared || sm == per_head,
                "attention: mask {sm} vs q {sq}, k {sk}: need {shared} or {per_head}"
            );
            assert!(
                !self.requires_grad(m),
                "attention: the mask is a constant and takes no gradient"
            );
        }
        // the keys each query can see: the products skip the −inf part of the mask
        let spans = KeySpans::keys(dims, mask.map(|m| self.data(m)));
        let mut probs = pool::take_for_overwrite(dims.head_matrices_len());
        row_dots(dims, &spans, self.data(q), self.data(k), &mut probs);
        softmax_rows(dims, &spans, &mut probs, scale, mask.map(|m| self.data(m)));
        let mut ctx = pool::take_for_overwrite(sq.numel());
        weighted_rows(dims, &spans, &probs, self.data(v), &mut ctx, true);
        let probs_shape = Shape::new(&[dims.batch, heads, dims.tq, dims.tk]);
        let probs = self.constant(Tensor::from_vec(probs_shape, probs));
        let op = Op::Attention {
            q,
            k,
            v,
            probs,
            mask,
            heads: heads as u32,
            scale,
        };
        self.push_op(Tensor::from_vec(sq, ctx), op, &[q, k, v])
    }
}
