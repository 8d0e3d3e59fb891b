//! Fused multi-head scaled dot-product attention on token-major tensors.
//!
//! Layouts (row-major): queries `[B, Tq, H·dh]`, keys and values `[B, Tk, H·dh]`, context
//! `[B, Tq, H·dh]`, head h owning columns `h·dh..(h+1)·dh` of every token row. These are the
//! projections' own outputs, so no head is ever split out or merged back (the unfused graph
//! copies q, k, v and the context through two permutes each way). Per-head matrices
//! `[B, H, Tq, Tk]` hold the scores, the softmax and its gradient.
//!
//! Forward, per (batch, head): S = scale·Q Kᵀ + M, P = softmax_rows(S), C = P V.
//! Backward: dV = Pᵀ dC, dP = dC Vᵀ, dS = P ⊙ (dP − rowsum(P ⊙ dP)), dQ = scale·dS K,
//! dK = scale·dSᵀ Q.
//!
//! At seq 16 and dh 32 each head's products are far too small for a blocked GEMM (faer spent
//! most of the unfused attention's time in per-call set-up), so these are direct loops. Each
//! sum runs in one fixed order and the vector lanes only ever span the *other* index, so the
//! AVX2 and the baseline build of a loop (chosen at run time by `pulp`) round identically:
//! results are the same bit for bit on every machine path (a gradient-check test runs both
//! builds through `with_baseline_kernels` and compares them).
//!
//! A mask's −inf entries make exact zeros of the softmax, so the products skip them:
//! [`KeySpans`] bounds, per query, the keys its mask row leaves finite (for a causal mask,
//! keys 0..=i), and every kernel only visits entries inside a block's spans, which halves
//! the work of causal attention. This changes no bit: a skipped term is an exact zero added
//! to a sum that starts at +0 (in round-to-nearest such a sum is never −0, so adding ±0
//! leaves it unchanged), and the entries never visited are written as zeros.

use super::{Kernel, SimdKernel, dispatch, dispatch_simd};
use crate::Float;
use pulp::Simd;

/// Sizes of one attention call.
#[derive(Clone, Copy, Debug)]
pub struct AttentionDims {
    /// Sequences in the batch, B.
    pub batch: usize,
    /// Attention heads, H.
    pub heads: usize,
    /// Queries per sequence.
    pub tq: usize,
    /// Keys (and values) per sequence.
    pub tk: usize,
    /// Width of one head.
    pub dh: usize,
}

impl AttentionDims {
    /// Width of a token row, H·dh.
    fn width(&self) -> usize {
        self.heads * self.dh
    }
    /// Offset of head h's slice of token t of sequence b, in a `[B, T, H·dh]` tensor with
    /// `t_len` tokens per sequence.
    fn token(&self, b: usize, t: usize, t_len: usize, h: usize) -> usize {
        (b * t_len + t) * self.width() + h * self.dh
    }
    /// Offset of row i of head (b, h) in a `[B, H, Tq, Tk]` tensor.
    fn head_row(&self, b: usize, h: usize, i: usize) -> usize {
        ((b * self.heads + h) * self.tq + i) * self.tk
    }
    /// Elements of a `[B, H, Tq, Tk]` tensor.
    pub fn head_matrices_len(&self) -> usize {
        self.batch * self.heads * self.tq * self.tk
    }
}

/// For every query, the keys its mask leaves visible, as a range `[lo, hi)` outside of which
/// the mask is −inf (so its probabilities are exact zeros); and for every key, the range of
/// queries whose spans contain it (the sums of the transposed products). Without a mask every
/// span is whole. Spans are kept per mask row: `Tq` of them for a shared `[Tq, Tk]` mask,
/// `B·H·Tq` for a per-head one.
#[derive(Clone, Debug, Default)]
pub struct KeySpans {
    /// `[lo, hi)` of keys per mask row; empty without a mask
    rows: Vec<[u32; 2]>,
    /// `[lo, hi)` of queries per mask column (key)
    cols: Vec<[u32; 2]>,
    per_head: bool,
}

impl KeySpans {
    /// The keys' spans of an additive mask (`[Tq, Tk]` shared or `[B·H, Tq, Tk]`), or whole
    /// spans: all the forward pass needs.
    pub fn keys<T: Float>(dims: AttentionDims, mask: Option<&[T]>) -> Self {
        let Some(mask) = mask else {
            return KeySpans::default();
        };
        let AttentionDims { tq, tk, .. } = dims;
        let per_head = mask.len() != tq * tk;
        assert!(
            mask.len() == tq * tk || mask.len() == dims.head_matrices_len(),
            "KeySpans: mask of {} entries for {dims:?}",
            mask.len()
        );
        let visible = |m: &T| *m != T::NEG_INFINITY;
        let rows: Vec<[u32; 2]> = mask
            .chunks_exact(tk)
            .map(|row| match row.iter().position(visible) {
                None => [0, 0],
                Some(lo) => {
                    let hi = tk - row.iter().rev().position(visible).unwrap_or(0);
                    [lo as u32, hi as u32]
                }
            })
            .collect();
        KeySpans {
            rows,
            cols: Vec::new(),
            per_head,
        }
    }
    /// `keys`, and for every key the queries that see it (the transposed products of the
    /// backward pass: dK = dSᵀ Q, dV = Pᵀ dC).
    pub fn keys_and_queries<T: Float>(dims: AttentionDims, mask: Option<&[T]>) -> Self {
        let KeySpans { rows, per_head, .. } = Self::keys(dims, mask);
        let AttentionDims { tq, tk, .. } = dims;
        // a key's queries: the first and last rows whose span holds it (Σ span lengths)
        let mut cols = vec![[u32::MAX, 0]; rows.len() / tq * tk];
        for (set, spans) in rows.chunks_exact(tq).enumerate() {
            let cols = &mut cols[set * tk..][..tk];
            for (i, &[lo, hi]) in spans.iter().enumerate() {
                for c in &mut cols[lo as usize..hi as usize] {
                    c[0] = c[0].min(i as u32);
                    c[1] = i as u32 + 1;
                }
            }
        }
        cols.iter_mut()
            .filter(|c| c[0] == u32::MAX)
            .for_each(|c| *c = [0, 0]);
        KeySpans {
            rows,
            cols,
            per_head,
        }
    }
    /// Row `r` of a `[B·H·Tq, Tk]` matrix (every head's rows in order): its keys.
    fn row(&self, dims: AttentionDims, r: usize) -> (usize, usize) {
        if self.rows.is_empty() {
            return (0, dims.tk);
        }
        let [lo, hi] = self.rows[if self.per_head { r } else { r % dims.tq }];
        (lo as usize, hi as usize)
    }
    /// For queries `first..first + n` of head (b, h), the keys any of them sees, as one
    /// range; with `transposed`, for keys `first..first + n`, the queries that see any of them.
    fn block(
        &self,
        dims: AttentionDims,
        (b, h): (usize, usize),
        first: usize,
        n: usize,
        transposed: bool,
    ) -> (usize, usize) {
        let set = if self.per_head { b * dims.heads + h } else { 0 };
        let (spans, per_set, whole) = if transposed {
            assert!(
                self.cols.len() == self.rows.len() / dims.tq * dims.tk,
                "KeySpans::block: the queries' spans were not computed (keys_and_queries)"
            );
            (&self.cols, dims.tk, dims.tq)
        } else {
            (&self.rows, dims.tq, dims.tk)
        };
        Self::union(spans, set * per_set + first, n, whole)
    }
    fn union(spans: &[[u32; 2]], at: usize, n: usize, whole: usize) -> (usize, usize) {
        if spans.is_empty() {
            return (0, whole);
        }
        let (mut lo, mut hi) = (u32::MAX, 0);
        for &[l, h] in spans[at..at + n].iter().filter(|s| s[0] < s[1]) {
            lo = lo.min(l);
            hi = hi.max(h);
        }
        if lo >= hi {
            (0, 0)
        } else {
            (lo as usize, hi as usize)
        }
    }
}

/// `out[b,h,i,j] = Σ_e a[b,i,h,e] · c[b,j,h,e]`: Q Kᵀ (scores) and dC Vᵀ (dP), per head.
/// `a` is `[B, Tq, H·dh]`, `c` is `[B, Tk, H·dh]`, `out` is `[B, H, Tq, Tk]`. Only entries
/// inside the spans are sure to be written (the softmax kernels read nothing else).
pub fn row_dots<T: Float>(dims: AttentionDims, spans: &KeySpans, a: &[T], c: &[T], out: &mut [T]) {
    struct RowDots<'s, T> {
        dims: AttentionDims,
        spans: &'s KeySpans,
        a: &'s [T],
        c: &'s [T],
        out: &'s mut [T],
    }
    impl<T: Float> SimdKernel for RowDots<'_, T> {
        #[inline(always)]
        fn run<S: Simd>(self, simd: S) {
            let RowDots {
                dims,
                spans,
                a,
                c,
                out,
            } = self;
            let AttentionDims { tq, tk, dh, .. } = dims;
            // c of one head, transposed to [dh, Tk] so the inner loop runs along j
            let mut ct = vec![T::ZERO; dh * tk];
            for b in 0..dims.batch {
                for h in 0..dims.heads {
                    for j in 0..tk {
                        let row = &c[dims.token(b, j, tk, h)..][..dh];
                        for (e, &value) in row.iter().enumerate() {
                            ct[e * tk + j] = value;
                        }
                    }
                    let a_at = |i: usize| dims.token(b, i, tq, h);
                    weighted_sums(
                        simd,
                        out,
                        tq,
                        |i| dims.head_row(b, h, i),
                        tk,
                        |first, n| spans.block(dims, (b, h), first, n, false),
                        true,
                        |_, _| (0, dh),
                        |i, e| a[a_at(i) + e],
                        |e| &ct[e * tk..][..tk],
                    );
                }
            }
        }
    }
    check_lengths(dims, a.len(), c.len(), out.len());
    dispatch_simd(RowDots {
        dims,
        spans,
        a,
        c,
        out,
    });
}

/// In place on `[B, H, Tq, Tk]` scores: `p = softmax_rows(scale·s + mask)`, where `mask` is
/// additive, `[Tq, Tk]` (shared) or `[B·H, Tq, Tk]`. A row whose every entry is −inf gets
/// zeros (the convention of `Graph::softmax`). Reads each row inside its span only (`spans`
/// must be the mask's) and writes zeros outside it.
pub fn softmax_rows<T: Float>(
    dims: AttentionDims,
    spans: &KeySpans,
    scores: &mut [T],
    scale: T,
    mask: Option<&[T]>,
) {
    struct SoftmaxRows<'s, T> {
        dims: AttentionDims,
        spans: &'s KeySpans,
        scores: &'s mut [T],
        scale: T,
        mask: Option<&'s [T]>,
    }
    impl<T: Float> Kernel for SoftmaxRows<'_, T> {
        #[inline(always)]
        fn run(self) {
            let SoftmaxRows {
                dims,
                spans,
                scores,
                scale,
                mask,
            } = self;
            let tk = dims.tk;
            for (r, row) in scores.chunks_exact_mut(tk).enumerate() {
                // outside the span every probability is an exact zero
                let (lo, hi) = spans.row(dims, r);
                row[..lo].fill(T::ZERO);
                row[hi..].fill(T::ZERO);
                let row = &mut row[lo..hi];
                match mask {
                    Some(m) => {
                        let m = &m[(r * tk) % m.len() + lo..][..hi - lo];
                        for (s, &add) in row.iter_mut().zip(m) {
                            *s = *s * scale + add;
                        }
                    }
                    None => row.iter_mut().for_each(|s| *s *= scale),
                }
                let max = row.iter().fold(T::NEG_INFINITY, |m, &s| m.maxf(s));
                if max == T::NEG_INFINITY {
                    row.fill(T::ZERO);
                    continue;
                }
                row.iter_mut().for_each(|s| *s = (*s - max).exp_kernel());
                let inv_sum = T::ONE / row.iter().fold(T::ZERO, |acc, &e| acc + e);
                row.iter_mut().for_each(|e| *e *= inv_sum);
            }
        }
    }
    assert_eq!(
        scores.len(),
        dims.head_matrices_len(),
        "softmax_rows: scores"
    );
    if let Some(m) = mask {
        assert!(
            m.len() == dims.tq * dims.tk || m.len() == dims.head_matrices_len(),
            "softmax_rows: mask of {} entries",
            m.len()
        );
    }
    dispatch(SoftmaxRows {
        dims,
        spans,
        scores,
        scale,
        mask,
    });
}

/// In place on `[B, H, Tq, Tk]`: `dp ← scale · p ⊙ (dp − Σ_j p ⊙ dp)`, the gradient of the
/// scaled scores from that of the probabilities (softmax's Jacobian, then the scale). Reads
/// `dp` inside the spans only; zeros outside them (where p is 0).
pub fn softmax_rows_backward<T: Float>(
    dims: AttentionDims,
    spans: &KeySpans,
    probs: &[T],
    dp: &mut [T],
    scale: T,
) {
    struct SoftmaxBackward<'s, T> {
        dims: AttentionDims,
        spans: &'s KeySpans,
        probs: &'s [T],
        dp: &'s mut [T],
        scale: T,
    }
    impl<T: Float> Kernel for SoftmaxBackward<'_, T> {
        #[inline(always)]
        fn run(self) {
            let SoftmaxBackward {
                dims,
                spans,
                probs,
                dp,
                scale,
            } = self;
            let tk = dims.tk;
            for (r, (p, d)) in probs
                .chunks_exact(tk)
                .zip(dp.chunks_exact_mut(tk))
                .enumerate()
            {
                let (lo, hi) = spans.row(dims, r);
                d[..lo].fill(T::ZERO);
                d[hi..].fill(T::ZERO);
                let (p, d) = (&p[lo..hi], &mut d[lo..hi]);
                let dot = p
                    .iter()
                    .zip(d.iter())
                    .fold(T::ZERO, |s, (&p, &d)| s + p * d);
                for (d, &p) in d.iter_mut().zip(p) {
                    *d = scale * (p * (*d - dot));
                }
            }
        }
    }
    assert!(
        probs.len() == dims.head_matrices_len() && dp.len() == probs.len(),
        "softmax_rows_backward: lengths"
    );
    dispatch(SoftmaxBackward {
        dims,
        spans,
        probs,
        dp,
        scale,
    });
}

/// `out[b,i,h,:] (=|+=) Σ_j w[b,h,i,j] · y[b,j,h,:]`: the context P V and dQ = dS K.
/// `w` is `[B, H, Tq, Tk]`, `y` is `[B, Tk, H·dh]`, `out` is `[B, Tq, H·dh]`; `fresh`
/// overwrites (stale contents allowed), otherwise the result is added. `w` must be zero
/// outside the spans (a softmax or its gradient).
pub fn weighted_rows<T: Float>(
    dims: AttentionDims,
    spans: &KeySpans,
    w: &[T],
    y: &[T],
    out: &mut [T],
    fresh: bool,
) {
    weighted_head_rows(dims, spans, w, false, y, out, fresh);
}

/// `out[b,j,h,:] (=|+=) Σ_i w[b,h,i,j] · x[b,i,h,:]`: dV = Pᵀ dC and dK = dSᵀ Q.
/// `w` is `[B, H, Tq, Tk]`, `x` is `[B, Tq, H·dh]`, `out` is `[B, Tk, H·dh]`.
pub fn weighted_rows_transposed<T: Float>(
    dims: AttentionDims,
    spans: &KeySpans,
    w: &[T],
    x: &[T],
    out: &mut [T],
    fresh: bool,
) {
    weighted_head_rows(dims, spans, w, true, x, out, fresh);
}

/// Both of the above: per head, output row r is a sum over the input rows s weighted by
/// w[r, s] (or w[s, r] when `transposed`), with Tq and Tk swapping roles.
fn weighted_head_rows<T: Float>(
    dims: AttentionDims,
    spans: &KeySpans,
    w: &[T],
    transposed: bool,
    rows: &[T],
    out: &mut [T],
    fresh: bool,
) {
    struct WeightedHeadRows<'s, T> {
        dims: AttentionDims,
        spans: &'s KeySpans,
        w: &'s [T],
        transposed: bool,
        rows: &'s [T],
        out: &'s mut [T],
        fresh: bool,
    }
    impl<T: Float> SimdKernel for WeightedHeadRows<'_, T> {
        #[inline(always)]
        fn run<S: Simd>(self, simd: S) {
            let WeightedHeadRows {
                dims,
                spans,
                w,
                transposed,
                rows,
                out,
                fresh,
            } = self;
            let AttentionDims { tq, tk, dh, .. } = dims;
            let (n_out, n_in) = if transposed { (tk, tq) } else { (tq, tk) };
            // w[i, j] sits at i·Tk + j: (r, s) = (i, j), or (j, i) when transposed
            let (r_stride, s_stride) = if transposed { (1, tk) } else { (tk, 1) };
            for b in 0..dims.batch {
                for h in 0..dims.heads {
                    let w0 = dims.head_row(b, h, 0);
                    weighted_sums(
                        simd,
                        out,
                        n_out,
                        |r| dims.token(b, r, n_out, h),
                        dh,
                        |_, _| (0, dh),
                        fresh,
                        |first, n| spans.block(dims, (b, h), first, n, transposed),
                        |r, s| w[w0 + r * r_stride + s * s_stride],
                        |s| &rows[dims.token(b, s, n_in, h)..][..dh],
                    );
                }
            }
        }
    }
    let (n_out, n_in) = if transposed {
        (dims.tk, dims.tq)
    } else {
        (dims.tq, dims.tk)
    };
    assert!(
        w.len() == dims.head_matrices_len()
            && rows.len() == dims.batch * n_in * dims.width()
            && out.len() == dims.batch * n_out * dims.width(),
        "weighted_head_rows: lengths"
    );
    dispatch_simd(WeightedHeadRows {
        dims,
        spans,
        w,
        transposed,
        rows,
        out,
        fresh,
    });
}

/// Output rows summed together: their independent accumulators hide the add latency that a
/// single in-order sum would wait on (4 rows × 2 vectors = 8 AVX2 registers).
const ROWS: usize = 4;

/// For every output row r < `n_out`: `out[at(r) + l] (=|+=) Σ_s weight(r, s) · row(s)[l]`,
/// l < `width`, each sum over s in ascending order from 0 (so the result does not depend on
/// how rows and lanes are blocked); every `row(s)` has `width` elements. `fresh` overwrites,
/// otherwise adds. For a block of rows `first..first + n`, `sums(first, n)` bounds the s whose
/// weights may be nonzero (the others are exact zeros, skipped) and `lanes(first, n)` the
/// lanes that are needed (a block of lanes outside it is not computed). The core of every
/// kernel above.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn weighted_sums<'r, S: Simd, T: Float + 'r>(
    simd: S,
    out: &mut [T],
    n_out: usize,
    at: impl Fn(usize) -> usize,
    width: usize,
    lanes: impl Fn(usize, usize) -> (usize, usize),
    fresh: bool,
    sums: impl Fn(usize, usize) -> (usize, usize),
    weight: impl Fn(usize, usize) -> T,
    row: impl Fn(usize) -> &'r [T],
) {
    // lanes outermost: the n rows' slice of the current lanes (n · 2 vectors) stays in L1
    // while every block of output rows reads it, where rows outermost would stream all
    // n · width inputs from L2 once per block
    let v = T::vcount::<S>();
    let mut start = 0;
    while start < width {
        // two vectors of lanes, one, or (under AVX2, a tail shorter than a vector) one lane
        let vectors = if start + 2 * v <= width {
            2
        } else if start + v <= width {
            1
        } else {
            0
        };
        let step = if vectors == 0 { 1 } else { vectors * v };
        let mut first = 0;
        while first < n_out {
            let rows = if first + ROWS <= n_out { ROWS } else { 1 };
            let (lo, hi) = lanes(first, rows);
            if start >= hi || start + step <= lo {
                first += rows;
                continue;
            }
            let (s0, s1) = sums(first, rows);
            let b = Block {
                first,
                start,
                fresh,
                s0,
                s1,
            };
            match (rows, vectors) {
                (ROWS, 2) => b.vectors::<ROWS, 2, S, T>(simd, out, &at, &weight, &row),
                (_, 2) => b.vectors::<1, 2, S, T>(simd, out, &at, &weight, &row),
                (ROWS, 1) => b.vectors::<ROWS, 1, S, T>(simd, out, &at, &weight, &row),
                (_, 1) => b.vectors::<1, 1, S, T>(simd, out, &at, &weight, &row),
                (ROWS, _) => b.element::<ROWS, T>(out, &at, &weight, &row),
                _ => b.element::<1, T>(out, &at, &weight, &row),
            }
            first += rows;
        }
        start += step;
    }
}

/// One block of `weighted_sums`: output rows from `first`, lanes from `start`, summed over
/// s in `s0..s1`.
#[derive(Clone, Copy)]
struct Block {
    first: usize,
    start: usize,
    fresh: bool,
    s0: usize,
    s1: usize,
}

impl Block {
    /// R output rows × W vectors of lanes, the accumulators explicit vectors (so they stay
    /// in registers whatever the compiler's vectoriser decides).
    #[inline(always)]
    fn vectors<'r, const R: usize, const W: usize, S: Simd, T: Float + 'r>(
        self,
        simd: S,
        out: &mut [T],
        at: &impl Fn(usize) -> usize,
        weight: &impl Fn(usize, usize) -> T,
        row: &impl Fn(usize) -> &'r [T],
    ) {
        let Block {
            first,
            start,
            fresh,
            s0,
            s1,
        } = self;
        let v = T::vcount::<S>();
        let mut acc = [[T::vsplat(simd, T::ZERO); W]; R];
        for s in s0..s1 {
            let x = &row(s)[start..start + W * v];
            let xs: [T::V<S>; W] = std::array::from_fn(|k| T::vload::<S>(&x[k * v..]));
            for (r, acc_r) in acc.iter_mut().enumerate() {
                let w = T::vsplat(simd, weight(first + r, s));
                for k in 0..W {
                    acc_r[k] = T::vadd(simd, acc_r[k], T::vmul(simd, w, xs[k]));
                }
            }
        }
        for (r, acc_r) in acc.iter().enumerate() {
            let o = &mut out[at(first + r) + start..];
            for (k, &a) in acc_r.iter().enumerate() {
                let o = &mut o[k * v..];
                let a = if fresh {
                    a
                } else {
                    T::vadd(simd, T::vload::<S>(o), a)
                };
                T::vstore::<S>(o, a);
            }
        }
    }

    /// R output rows × the one lane `start`.
    #[inline(always)]
    fn element<'r, const R: usize, T: Float + 'r>(
        self,
        out: &mut [T],
        at: &impl Fn(usize) -> usize,
        weight: &impl Fn(usize, usize) -> T,
        row: &impl Fn(usize) -> &'r [T],
    ) {
        let Block {
            first,
            start,
            fresh,
            s0,
            s1,
        } = self;
        let mut acc = [T::ZERO; R];
        for s in s0..s1 {
            let x = row(s)[start];
            for (r, acc_r) in acc.iter_mut().enumerate() {
                *acc_r += weight(first + r, s) * x;
            }
        }
        for (r, &a) in acc.iter().enumerate() {
            let o = &mut out[at(first + r) + start];
            *o = if fresh { a } else { *o + a };
        }
    }
}

fn check_lengths(dims: AttentionDims, a: usize, c: usize, out: usize) {
    assert!(
        a == dims.batch * dims.tq * dims.width()
            && c == dims.batch * dims.tk * dims.width()
            && out == dims.head_matrices_len(),
        "row_dots: lengths {a}, {c}, {out} do not fit {dims:?}"
    );
}
