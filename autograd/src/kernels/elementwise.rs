//! Elementwise loops that either overwrite (`fresh`: the buffer's contents are stale) or add
//! into a gradient buffer. Branching once outside the loop keeps each loop a plain zip.
//!
//! Every loop runs through `dispatch`: compiled for AVX2 + FMA where the machine has it
//! (twice baseline SSE2's lanes), for baseline x86-64 otherwise. The closures are inlined
//! into the dispatched loop, and neither build contracts a·b + c or reorders a sum, so both
//! give the same bits (tests/tests/gradcheck/builds.rs runs both).

use super::{Kernel, dispatch};
use crate::Float;

struct Acc1<'s, T, F> {
    dst: &'s mut [T],
    fresh: bool,
    a: &'s [T],
    f: F,
}

impl<T: Float, F: Fn(T) -> T> Kernel for Acc1<'_, T, F> {
    #[inline(always)]
    fn run(self) {
        let Acc1 { dst, fresh, a, f } = self;
        if fresh {
            for (d, &a) in dst.iter_mut().zip(a) {
                *d = f(a);
            }
        } else {
            for (d, &a) in dst.iter_mut().zip(a) {
                *d += f(a);
            }
        }
    }
}

/// `dst[i] (=|+=) f(a[i])`
#[inline]
pub fn acc1<T: Float>(dst: &mut [T], fresh: bool, a: &[T], f: impl Fn(T) -> T) {
    debug_assert_eq!(dst.len(), a.len());
    dispatch(Acc1 { dst, fresh, a, f });
}

struct Acc2<'s, T, F> {
    dst: &'s mut [T],
    fresh: bool,
    a: &'s [T],
    b: &'s [T],
    f: F,
}

impl<T: Float, F: Fn(T, T) -> T> Kernel for Acc2<'_, T, F> {
    #[inline(always)]
    fn run(self) {
        let Acc2 {
            dst,
            fresh,
            a,
            b,
            f,
        } = self;
        if fresh {
            for ((d, &a), &b) in dst.iter_mut().zip(a).zip(b) {
                *d = f(a, b);
            }
        } else {
            for ((d, &a), &b) in dst.iter_mut().zip(a).zip(b) {
                *d += f(a, b);
            }
        }
    }
}

/// `dst[i] (=|+=) f(a[i], b[i])`
#[inline]
pub fn acc2<T: Float>(dst: &mut [T], fresh: bool, a: &[T], b: &[T], f: impl Fn(T, T) -> T) {
    debug_assert!(dst.len() == a.len() && a.len() == b.len());
    dispatch(Acc2 {
        dst,
        fresh,
        a,
        b,
        f,
    });
}

struct Acc3<'s, T, F> {
    dst: &'s mut [T],
    fresh: bool,
    a: &'s [T],
    b: &'s [T],
    c: &'s [T],
    f: F,
}

impl<T: Float, F: Fn(T, T, T) -> T> Kernel for Acc3<'_, T, F> {
    #[inline(always)]
    fn run(self) {
        let Acc3 {
            dst,
            fresh,
            a,
            b,
            c,
            f,
        } = self;
        if fresh {
            for (((d, &a), &b), &c) in dst.iter_mut().zip(a).zip(b).zip(c) {
                *d = f(a, b, c);
            }
        } else {
            for (((d, &a), &b), &c) in dst.iter_mut().zip(a).zip(b).zip(c) {
                *d += f(a, b, c);
            }
        }
    }
}

/// `dst[i] (=|+=) f(a[i], b[i], c[i])`
#[inline]
pub fn acc3<T: Float>(
    dst: &mut [T],
    fresh: bool,
    a: &[T],
    b: &[T],
    c: &[T],
    f: impl Fn(T, T, T) -> T,
) {
    debug_assert!(dst.len() == a.len() && a.len() == b.len() && b.len() == c.len());
    dispatch(Acc3 {
        dst,
        fresh,
        a,
        b,
        c,
        f,
    });
}

/// `out[i] = f(a[i])`
#[inline]
pub fn map1<T: Float>(out: &mut [T], a: &[T], f: impl Fn(T) -> T) {
    acc1(out, true, a, f)
}
