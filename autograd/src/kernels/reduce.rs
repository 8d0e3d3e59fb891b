//! Reductions whose order is fixed but not sequential.

use crate::Float;

/// Partial sums of `lane_sum`: one AVX2 register of f32, four SSE registers.
const LANES: usize = 8;

/// `Σ_{i<n} f(i)`, accumulated in 8 interleaved partial sums (element i goes to lane i mod 8)
/// that are then added pairwise. One in-order sum waits a full add latency per element; the
/// lanes are independent, so this runs ~4–8× faster, vectorised or not. The order is a
/// property of the code, not of the instruction set: the result is the same bit for bit on
/// every machine path and thread count. (It differs from the in-order sum by rounding only,
/// usually by less than the in-order sum's own error.)
#[inline(always)]
pub fn lane_sum<T: Float>(n: usize, f: impl Fn(usize) -> T) -> T {
    let mut acc = [T::ZERO; LANES];
    let full = n - n % LANES;
    for start in (0..full).step_by(LANES) {
        for (l, a) in acc.iter_mut().enumerate() {
            *a += f(start + l);
        }
    }
    for (l, i) in (full..n).enumerate() {
        acc[l] += f(i);
    }
    let quads = [
        acc[0] + acc[4],
        acc[1] + acc[5],
        acc[2] + acc[6],
        acc[3] + acc[7],
    ];
    (quads[0] + quads[2]) + (quads[1] + quads[3])
}

#[cfg(test)]
mod tests {
    use super::lane_sum;

    #[test]
    fn lane_sum_adds_every_element_once() {
        for n in [0usize, 1, 7, 8, 9, 16, 17, 100] {
            let exact: f64 = (0..n).map(|i| (i * i + 1) as f64).sum();
            assert_eq!(lane_sum(n, |i| (i * i + 1) as f64), exact, "n = {n}");
        }
    }
}
