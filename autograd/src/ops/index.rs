//! Shape and indexing ops: reshape, permute/transpose, concat/stack, narrow, gather,
//! index_select, where/masked_fill, split/merge heads.

use crate::graph::Op;
use crate::shape::MAX_RANK;
use crate::{Float, Graph, Shape, Tensor, Var, pool};

/// Copies `x` (padded dims `id`) into `out` in the order of `perm` (padded to rank 4).
/// With `inverse`, scatters instead: `out` is in x's layout and `x` in the permuted layout.
pub(crate) fn permute_copy<T: Float>(
    src: &[T],
    src_shape: Shape,
    perm: [u8; 4],
    dst: &mut [T],
    accumulate: bool,
) {
    // out[i0,i1,i2,i3] = src[... index with dims permuted ...]
    let ss = src_shape.padded_strides();
    let sd = src_shape.padded();
    let od: [usize; MAX_RANK] = std::array::from_fn(|k| sd[perm[k] as usize]);
    let st: [usize; MAX_RANK] = std::array::from_fn(|k| ss[perm[k] as usize]);
    if perm[3] == 3 {
        // the last dim stays last: copy contiguous runs of od[3] (split/merge heads)
        let run = od[3];
        let mut o = 0;
        for i0 in 0..od[0] {
            for i1 in 0..od[1] {
                for i2 in 0..od[2] {
                    let base = i0 * st[0] + i1 * st[1] + i2 * st[2];
                    let (s, d) = (&src[base..base + run], &mut dst[o..o + run]);
                    if accumulate {
                        d.iter_mut().zip(s).for_each(|(d, &s)| *d += s);
                    } else {
                        copy_short(d, s);
                    }
                    o += run;
                }
            }
        }
        return;
    }
    let mut o = 0;
    for i0 in 0..od[0] {
        for i1 in 0..od[1] {
            for i2 in 0..od[2] {
                let base = i0 * st[0] + i1 * st[1] + i2 * st[2];
                for i3 in 0..od[3] {
                    let v = src[base + i3 * st[3]];
                    if accumulate {
                        dst[o] += v;
                    } else {
                        dst[o] = v;
                    }
                    o += 1;
                }
            }
        }
    }
}

/// Copies a short run without a `memcpy` call: the runs here are a head's width (~32
/// elements), where the call costs more than the copy. Fixed 8-element blocks compile to
/// plain vector moves.
#[inline]
pub(crate) fn copy_short<T: Float>(d: &mut [T], s: &[T]) {
    let mut dc = d.chunks_exact_mut(8);
    let mut sc = s.chunks_exact(8);
    for (d8, s8) in (&mut dc).zip(&mut sc) {
        let s8: &[T; 8] = s8.try_into().unwrap();
        let d8: &mut [T; 8] = d8.try_into().unwrap();
        *d8 = *s8;
    }
    for (d, &s) in dc.into_remainder().iter_mut().zip(sc.remainder()) {
        *d = s;
    }
}

/// Pads a rank-r permutation to rank 4 (leading identity).
fn pad_perm(perm: &[usize]) -> [u8; 4] {
    let off = MAX_RANK - perm.len();
    std::array::from_fn(|k| {
        if k < off {
            k as u8
        } else {
            (off + perm[k - off]) as u8
        }
    })
}

/// The inverse of a padded permutation.
pub(crate) fn invert_perm(p: [u8; 4]) -> [u8; 4] {
    let mut inv = [0u8; 4];
    for (k, &pk) in p.iter().enumerate() {
        inv[pk as usize] = k as u8;
    }
    inv
}

impl<'a, T: Float> Graph<'a, T> {
    /// The same data with a new shape of equal size (zero-copy alias).
    #[track_caller]
    pub fn reshape(&mut self, x: Var, shape: impl Into<Shape>) -> Var {
        let shape = shape.into();
        let sx = self.shape(x);
        assert_eq!(
            sx.numel(),
            shape.numel(),
            "reshape: cannot reshape {sx} ({} elements) into {shape} ({} elements)",
            sx.numel(),
            shape.numel()
        );
        self.push_alias(x, shape, Op::Reshape(x))
    }
    /// Inserts a size-1 dim at `axis` (alias).
    #[track_caller]
    pub fn unsqueeze(&mut self, x: Var, axis: usize) -> Var {
        let sx = self.shape(x);
        assert!(
            axis <= sx.rank(),
            "unsqueeze: axis {axis} out of range for shape {sx}"
        );
        self.reshape(x, sx.with_inserted(axis, 1))
    }
    /// Removes a size-1 dim at `axis` (alias).
    #[track_caller]
    pub fn squeeze(&mut self, x: Var, axis: usize) -> Var {
        let sx = self.shape(x);
        assert!(
            axis < sx.rank() && sx.dim(axis) == 1,
            "squeeze: axis {axis} of shape {sx} is not a size-1 dim"
        );
        self.reshape(x, sx.without_dim(axis))
    }
    /// Reorders the dims: output dim k is input dim `perm[k]` (copies).
    #[track_caller]
    pub fn permute(&mut self, x: Var, perm: &[usize]) -> Var {
        let sx = self.shape(x);
        let mut seen = [false; MAX_RANK];
        let valid = perm.len() == sx.rank()
            && perm
                .iter()
                .all(|&p| p < sx.rank() && !std::mem::replace(&mut seen[p], true));
        assert!(
            valid,
            "permute: {perm:?} is not a permutation of the dims of {sx}"
        );
        let p4 = pad_perm(perm);
        let out_shape = Shape::new(&perm.iter().map(|&p| sx.dim(p)).collect::<Vec<_>>());
        let mut out = pool::take_for_overwrite(sx.numel());
        permute_copy(self.data(x), sx, p4, &mut out, false);
        let t = Tensor::from_vec(out_shape, out);
        self.push_op(t, Op::Permute { x, perm: p4 }, &[x])
    }
    /// Swaps two dims (copies).
    #[track_caller]
    pub fn transpose(&mut self, x: Var, d0: usize, d1: usize) -> Var {
        let r = self.shape(x).rank();
        assert!(
            d0 < r && d1 < r,
            "transpose: dims ({d0}, {d1}) out of range for shape {}",
            self.shape(x)
        );
        let mut perm: Vec<usize> = (0..r).collect();
        perm.swap(d0, d1);
        self.permute(x, &perm)
    }

    /// Joins tensors along `axis`; all other dims must agree.
    #[track_caller]
    pub fn concat(&mut self, xs: &[Var], axis: usize) -> Var {
        assert!(!xs.is_empty(), "concat: needs at least one input");
        let s0 = self.shape(xs[0]);
        assert!(
            axis < s0.rank(),
            "concat: axis {axis} out of range for shape {s0}"
        );
        let mut total = 0;
        for &x in xs {
            let s = self.shape(x);
            assert!(
                s.rank() == s0.rank() && (0..s.rank()).all(|d| d == axis || s.dim(d) == s0.dim(d)),
                "concat: shapes {s0} and {s} differ outside axis {axis}"
            );
            total += s.dim(axis);
        }
        let out_shape = s0.with_dim(axis, total);
        let (outer, _, inner) = out_shape.split_at_axis(axis);
        let mut out = pool::take_for_overwrite(out_shape.numel());
        let mut offset = 0;
        for &x in xs {
            let len = self.shape(x).dim(axis);
            let src = self.data(x);
            for o in 0..outer {
                let d0 = (o * total + offset) * inner;
                out[d0..d0 + len * inner]
                    .copy_from_slice(&src[o * len * inner..(o + 1) * len * inner]);
            }
            offset += len;
        }
        let inputs = self.push_aux(xs.iter().map(|v| v.0));
        let t = Tensor::from_vec(out_shape, out);
        self.push_op(
            t,
            Op::Concat {
                inputs,
                axis: axis as u8,
            },
            xs,
        )
    }
    /// Concatenation along the last axis (`[s; a]` critic inputs).
    #[track_caller]
    pub fn concat_last(&mut self, xs: &[Var]) -> Var {
        assert!(!xs.is_empty(), "concat_last: needs at least one input");
        let ax = self.last_axis("concat_last", xs[0]);
        self.concat(xs, ax)
    }
    /// Stacks equal-shaped tensors along a new axis `axis`.
    #[track_caller]
    pub fn stack(&mut self, xs: &[Var], axis: usize) -> Var {
        assert!(!xs.is_empty(), "stack: needs at least one input");
        let s0 = self.shape(xs[0]);
        assert!(
            axis <= s0.rank(),
            "stack: axis {axis} out of range for shape {s0}"
        );
        let expanded: Vec<Var> = xs
            .iter()
            .map(|&x| {
                let s = self.shape(x);
                assert!(s == s0, "stack: shapes {s0} and {s} differ");
                self.unsqueeze(x, axis)
            })
            .collect();
        self.concat(&expanded, axis)
    }
    /// Elements `start..start+len` along `axis` (copies).
    #[track_caller]
    pub fn narrow(&mut self, x: Var, axis: usize, start: usize, len: usize) -> Var {
        let sx = self.shape(x);
        assert!(
            axis < sx.rank() && start + len <= sx.dim(axis),
            "narrow: range {start}..{} along axis {axis} out of bounds for shape {sx}",
            start + len
        );
        let (outer, full, inner) = sx.split_at_axis(axis);
        let out_shape = sx.with_dim(axis, len);
        let mut out = pool::take_for_overwrite(out_shape.numel());
        let src = self.data(x);
        for o in 0..outer {
            let s0 = (o * full + start) * inner;
            out[o * len * inner..(o + 1) * len * inner].copy_from_slice(&src[s0..s0 + len * inner]);
        }
        let t = Tensor::from_vec(out_shape, out);
        self.push_op(
            t,
            Op::Narrow {
                x,
                axis: axis as u8,
                start: start as u32,
            },
            &[x],
        )
    }
    /// `narrow` along the last axis (mean / log-std heads).
    #[track_caller]
    pub fn narrow_last(&mut self, x: Var, start: usize, len: usize) -> Var {
        let ax = self.last_axis("narrow_last", x);
        self.narrow(x, ax, start, len)
    }

    #[track_caller]
    fn check_indices(&self, op: &str, idx: &[usize], bound: usize, shape: Shape) {
        if let Some((pos, &i)) = idx.iter().enumerate().find(|&(_, &i)| i >= bound) {
            panic!("{op}: index {i} (at position {pos}) out of range 0..{bound} for shape {shape}");
        }
    }
    /// PyTorch's `gather`: `out[o, j, i] = x[o, idx[o, j, i], i]` along `axis`. `idx` is
    /// row-major with x's shape except `axis`, whose length is `idx.len() / (other dims)`.
    #[track_caller]
    pub fn gather(&mut self, x: Var, axis: usize, idx: &[usize]) -> Var {
        let sx = self.shape(x);
        assert!(
            axis < sx.rank(),
            "gather: axis {axis} out of range for shape {sx}"
        );
        let (outer, len, inner) = sx.split_at_axis(axis);
        let lanes = outer * inner;
        assert!(
            lanes > 0 && idx.len().is_multiple_of(lanes),
            "gather: {} indices do not fit shape {sx} along axis {axis} (need a multiple of {lanes})",
            idx.len()
        );
        self.check_indices("gather", idx, len, sx);
        let m = idx.len() / lanes;
        let out_shape = sx.with_dim(axis, m);
        let src = self.data(x);
        let mut out = pool::take_for_overwrite(idx.len());
        for o in 0..outer {
            for j in 0..m {
                for i in 0..inner {
                    let k = (o * m + j) * inner + i;
                    out[k] = src[(o * len + idx[k]) * inner + i];
                }
            }
        }
        let r = self.push_aux(idx.iter().map(|&i| i as u32));
        let t = Tensor::from_vec(out_shape, out);
        self.push_op(
            t,
            Op::Gather {
                x,
                axis: axis as u8,
                idx: r,
            },
            &[x],
        )
    }
    /// `[B, n]` with one index per row -> `[B, 1]`: Q(s, a) selection.
    #[track_caller]
    pub fn gather_last(&mut self, x: Var, idx: &[usize]) -> Var {
        let ax = self.last_axis("gather_last", x);
        self.gather(x, ax, idx)
    }
    /// Selects whole slices along `axis` (repeats allowed): mini-batch rows, embeddings.
    #[track_caller]
    pub fn index_select(&mut self, x: Var, axis: usize, idx: &[usize]) -> Var {
        let sx = self.shape(x);
        assert!(
            axis < sx.rank(),
            "index_select: axis {axis} out of range for shape {sx}"
        );
        let (outer, len, inner) = sx.split_at_axis(axis);
        self.check_indices("index_select", idx, len, sx);
        let m = idx.len();
        let out_shape = sx.with_dim(axis, m);
        let src = self.data(x);
        let mut out = pool::take_for_overwrite(out_shape.numel());
        for o in 0..outer {
            for (j, &r) in idx.iter().enumerate() {
                let d0 = (o * m + j) * inner;
                let s0 = (o * len + r) * inner;
                out[d0..d0 + inner].copy_from_slice(&src[s0..s0 + inner]);
            }
        }
        let r = self.push_aux(idx.iter().map(|&i| i as u32));
        let t = Tensor::from_vec(out_shape, out);
        self.push_op(
            t,
            Op::IndexSelect {
                x,
                axis: axis as u8,
                idx: r,
            },
            &[x],
        )
    }
    /// Rows of a table: `[n, d]` at `idx` -> `[idx.len(), d]` (embedding lookup).
    #[track_caller]
    pub fn index_rows(&mut self, table: Var, idx: &[usize]) -> Var {
        self.index_select(table, 0, idx)
    }

    #[track_caller]
    fn check_mask(&self, op: &str, mask: &[bool], shape: Shape) {
        assert!(
            mask.len() == shape.numel(),
            "{op}: mask of {} elements vs tensor {shape} ({} elements)",
            mask.len(),
            shape.numel()
        );
    }
    /// `mask ? a : b` elementwise, with a constant row-major mask; a, b and mask share a shape.
    #[track_caller]
    pub fn where_(&mut self, mask: &[bool], a: Var, b: Var) -> Var {
        let (sa, sb) = (self.shape(a), self.shape(b));
        assert!(
            sa == sb,
            "where: lhs {sa} vs rhs {sb}: shapes must be equal"
        );
        self.check_mask("where", mask, sa);
        let (ad, bd) = (self.data(a), self.data(b));
        let mut out = pool::take_for_overwrite(sa.numel());
        for (k, o) in out.iter_mut().enumerate() {
            *o = if mask[k] { ad[k] } else { bd[k] };
        }
        let r = self.push_aux(mask.iter().map(|&m| m as u32));
        let t = Tensor::from_vec(sa, out);
        self.push_op(t, Op::Where { mask: r, a, b }, &[a, b])
    }
    /// `mask ? value : x` elementwise, with a constant row-major mask of x's size.
    #[track_caller]
    pub fn masked_fill(&mut self, x: Var, mask: &[bool], value: T) -> Var {
        let sx = self.shape(x);
        self.check_mask("masked_fill", mask, sx);
        let xd = self.data(x);
        let mut out = pool::take_for_overwrite(sx.numel());
        for (k, o) in out.iter_mut().enumerate() {
            *o = if mask[k] { value } else { xd[k] };
        }
        let r = self.push_aux(mask.iter().map(|&m| m as u32));
        let t = Tensor::from_vec(sx, out);
        self.push_op(t, Op::MaskedFill { x, mask: r }, &[x])
    }

    /// `[B, T, H·d] -> [B·H, T, d]`: one attention head per batch item (copies).
    #[track_caller]
    pub fn split_heads(&mut self, x: Var, heads: usize) -> Var {
        let s = self.shape(x);
        assert!(
            s.rank() == 3 && heads > 0 && s.dim(2).is_multiple_of(heads),
            "split_heads: shape {s} cannot split into {heads} heads (need [B, T, H*d])"
        );
        let (b, t, d) = (s.dim(0), s.dim(1), s.dim(2) / heads);
        let x4 = self.reshape(x, [b, t, heads, d]);
        let p = self.permute(x4, &[0, 2, 1, 3]);
        self.reshape(p, [b * heads, t, d])
    }
    /// `[B·H, T, d] -> [B, T, H·d]`, the inverse of `split_heads` (copies).
    #[track_caller]
    pub fn merge_heads(&mut self, x: Var, heads: usize) -> Var {
        let s = self.shape(x);
        assert!(
            s.rank() == 3 && heads > 0 && s.dim(0).is_multiple_of(heads),
            "merge_heads: shape {s} is not [B*{heads}, T, d]"
        );
        let (b, t, d) = (s.dim(0) / heads, s.dim(1), s.dim(2));
        let x4 = self.reshape(x, [b, heads, t, d]);
        let p = self.permute(x4, &[0, 2, 1, 3]);
        self.reshape(p, [b, t, heads * d])
    }
}
