//! NumPy broadcasting for binary ops, rank <= 4.
//!
//! Fast paths for the patterns RL code uses all the time (architecture.md §8): same shape,
//! scalar on either side, a row `[n]` repeated over `[..., n]` (bias, positional embedding,
//! causal mask), a column `[..., 1]` repeated along the last axis (per-row statistics); one
//! generic index-mapping loop for everything else.

use super::{Kernel, dispatch};
use crate::shape::MAX_RANK;
use crate::{Float, Shape};

/// How the two operands map onto the output.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Pattern {
    Same,
    LhsScalar,
    RhsScalar,
    /// the named side has the output's trailing `n` elements, repeated
    LhsRow(usize),
    RhsRow(usize),
    /// the named side is `[..., 1]` of the output's `[..., n]`
    LhsCol(usize),
    RhsCol(usize),
    General,
}

fn is_row(side: Shape, out: Shape) -> bool {
    // strip leading ones of `side`; the remaining dims must equal out's trailing dims
    let d = side.dims();
    let first = d.iter().position(|&x| x != 1).unwrap_or(d.len());
    let rest = &d[first..];
    let od = out.dims();
    rest.len() <= od.len() && &od[od.len() - rest.len()..] == rest
}

fn is_col(side: Shape, out: Shape) -> bool {
    let (ps, po) = (side.padded(), out.padded());
    ps[MAX_RANK - 1] == 1 && ps[..MAX_RANK - 1] == po[..MAX_RANK - 1]
}

fn pattern(sa: Shape, sb: Shape, so: Shape) -> Pattern {
    let (na, nb) = (sa.numel(), sb.numel());
    let no = so.numel();
    if sa == sb {
        Pattern::Same
    } else if nb == 1 && na == no {
        Pattern::RhsScalar
    } else if na == 1 && nb == no {
        Pattern::LhsScalar
    } else if na == no && is_row(sb, so) {
        Pattern::RhsRow(nb)
    } else if nb == no && is_row(sa, so) {
        Pattern::LhsRow(na)
    } else if na == no && is_col(sb, so) {
        Pattern::RhsCol(so.last())
    } else if nb == no && is_col(sa, so) {
        Pattern::LhsCol(so.last())
    } else {
        Pattern::General
    }
}

fn broadcast_strides(side: Shape, out: Shape) -> [usize; MAX_RANK] {
    let (d, o) = (side.padded(), out.padded());
    let mut s = side.padded_strides();
    for i in 0..MAX_RANK {
        if d[i] == 1 && o[i] != 1 {
            s[i] = 0;
        }
    }
    s
}

/// Calls `f(out_index, a_index, b_index)` for every output element, in row-major order.
/// (Always inlined: the binary kernels below run it inside their dispatched loop.)
#[inline(always)]
pub fn for_each_index(sa: Shape, sb: Shape, so: Shape, mut f: impl FnMut(usize, usize, usize)) {
    let no = so.numel();
    match pattern(sa, sb, so) {
        Pattern::Same => (0..no).for_each(|i| f(i, i, i)),
        Pattern::RhsScalar => (0..no).for_each(|i| f(i, i, 0)),
        Pattern::LhsScalar => (0..no).for_each(|i| f(i, 0, i)),
        Pattern::RhsRow(n) => {
            for o in 0..no / n {
                for j in 0..n {
                    f(o * n + j, o * n + j, j)
                }
            }
        }
        Pattern::LhsRow(n) => {
            for o in 0..no / n {
                for j in 0..n {
                    f(o * n + j, j, o * n + j)
                }
            }
        }
        Pattern::RhsCol(n) => {
            for o in 0..no / n {
                for j in 0..n {
                    f(o * n + j, o * n + j, o)
                }
            }
        }
        Pattern::LhsCol(n) => {
            for o in 0..no / n {
                for j in 0..n {
                    f(o * n + j, o, o * n + j)
                }
            }
        }
        Pattern::General => {
            let d = so.padded();
            let (ta, tb) = (broadcast_strides(sa, so), broadcast_strides(sb, so));
            let mut o = 0;
            for i0 in 0..d[0] {
                for i1 in 0..d[1] {
                    for i2 in 0..d[2] {
                        let ba = i0 * ta[0] + i1 * ta[1] + i2 * ta[2];
                        let bb = i0 * tb[0] + i1 * tb[1] + i2 * tb[2];
                        for i3 in 0..d[3] {
                            f(o, ba + i3 * ta[3], bb + i3 * tb[3]);
                            o += 1;
                        }
                    }
                }
            }
        }
    }
}

struct BinaryForward<'s, T, F> {
    out: &'s mut [T],
    a: &'s [T],
    sa: Shape,
    b: &'s [T],
    sb: Shape,
    so: Shape,
    f: F,
}

impl<T: Float, F: Fn(T, T) -> T> Kernel for BinaryForward<'_, T, F> {
    #[inline(always)]
    fn run(self) {
        let BinaryForward {
            out,
            a,
            sa,
            b,
            sb,
            so,
            f,
        } = self;
        if sa == sb {
            for ((o, &x), &y) in out.iter_mut().zip(a).zip(b) {
                *o = f(x, y);
            }
            return;
        }
        for_each_index(sa, sb, so, |o, ia, ib| out[o] = f(a[ia], b[ib]));
    }
}

/// `out[o] = f(a[ia], b[ib])` over the broadcast of `sa` and `sb` (= `so`), dispatched to
/// the best instruction set (kernels/elementwise.rs says why the bits do not depend on it).
#[inline]
pub fn binary_forward<T: Float>(
    out: &mut [T],
    a: &[T],
    sa: Shape,
    b: &[T],
    sb: Shape,
    so: Shape,
    f: impl Fn(T, T) -> T,
) {
    dispatch(BinaryForward {
        out,
        a,
        sa,
        b,
        sb,
        so,
        f,
    });
}

/// Which operand a gradient is for.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// The left operand, `a`.
    Lhs,
    /// The right operand, `b`.
    Rhs,
}

struct BinaryBackward<'s, T, G> {
    dst: &'s mut [T],
    fresh: bool,
    side: Side,
    dy: &'s [T],
    a: &'s [T],
    sa: Shape,
    b: &'s [T],
    sb: Shape,
    so: Shape,
    g: G,
}

impl<T: Float, G: Fn(T, T, T) -> T> Kernel for BinaryBackward<'_, T, G> {
    #[inline(always)]
    fn run(self) {
        let BinaryBackward {
            dst,
            fresh,
            side,
            dy,
            a,
            sa,
            b,
            sb,
            so,
            g,
        } = self;
        let side_shape = if side == Side::Lhs { sa } else { sb };
        if fresh {
            // A broadcast side receives several contributions per element: start from zero.
            if side_shape.numel() != so.numel() {
                dst.fill(T::ZERO);
            } else {
                // One contribution each: overwrite directly.
                for_each_index(sa, sb, so, |o, ia, ib| {
                    let i = if side == Side::Lhs { ia } else { ib };
                    dst[i] = g(dy[o], a[ia], b[ib]);
                });
                return;
            }
        }
        for_each_index(sa, sb, so, |o, ia, ib| {
            let i = if side == Side::Lhs { ia } else { ib };
            dst[i] += g(dy[o], a[ia], b[ib]);
        });
    }
}

/// Gradient of one operand: `dst[i_side] (=|+=) Σ g(dy[o], a[ia], b[ib])` over the output
/// elements that read it, i.e. sum-reduced over the axes that side was broadcast along.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn binary_backward<T: Float>(
    dst: &mut [T],
    fresh: bool,
    side: Side,
    dy: &[T],
    a: &[T],
    sa: Shape,
    b: &[T],
    sb: Shape,
    so: Shape,
    g: impl Fn(T, T, T) -> T,
) {
    if sa == sb {
        super::elementwise::acc3(dst, fresh, dy, a, b, g);
        return;
    }
    dispatch(BinaryBackward {
        dst,
        fresh,
        side,
        dy,
        a,
        sa,
        b,
        sb,
        so,
        g,
    });
}
