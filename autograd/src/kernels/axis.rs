//! Loops over "lanes": the elements along one axis of a row-major tensor seen as
//! (outer, len, inner). Lane `(o, i)` holds elements `base + l·inner`, `l < len`, with
//! `base = o·len·inner + i`.

/// Calls `f(lane_number, base)` for every lane, lane numbers in row-major (outer, inner) order.
#[inline]
pub fn for_each_lane(outer: usize, len: usize, inner: usize, mut f: impl FnMut(usize, usize)) {
    for o in 0..outer {
        for i in 0..inner {
            f(o * inner + i, o * len * inner + i);
        }
    }
}
