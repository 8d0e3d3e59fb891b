//! Elementwise loops that either overwrite (`fresh`: the buffer's contents are stale) or add
//! into a gradient buffer. Branching once outside the loop keeps each loop a plain zip.

use crate::Float;

/// `dst[i] (=|+=) f(a[i])`
#[inline]
pub fn acc1<T: Float>(dst: &mut [T], fresh: bool, a: &[T], f: impl Fn(T) -> T) {
    debug_assert_eq!(dst.len(), a.len());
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

/// `dst[i] (=|+=) f(a[i], b[i])`
#[inline]
pub fn acc2<T: Float>(dst: &mut [T], fresh: bool, a: &[T], b: &[T], f: impl Fn(T, T) -> T) {
    debug_assert!(dst.len() == a.len() && a.len() == b.len());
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

/// `out[i] = f(a[i])`
#[inline]
pub fn map1<T: Float>(out: &mut [T], a: &[T], f: impl Fn(T) -> T) {
    acc1(out, true, a, f)
}
