//! The element type: a small sealed trait over `f32` (training) and `f64` (gradient checks).

use std::cell::RefCell;
use std::fmt::{Debug, Display};
use std::ops::Neg;
use std::thread::LocalKey;

use serde::Serialize;
use serde::de::DeserializeOwned;

use crate::pool::Pool;

mod sealed {
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}

/// Scalar math the kernels need, on top of faer's `RealField` (the bound faer's `matmul` wants).
/// Only `f32` and `f64` implement it.
pub trait Float:
    faer::traits::RealField
    + Copy
    + Send
    + Sync
    + Debug
    + Display
    + Default
    + PartialOrd
    + Neg<Output = Self>
    + Serialize
    + DeserializeOwned
    + sealed::Sealed
    + crate::kernels::Lanes
    + 'static
{
    /// Zero, the additive identity.
    const ZERO: Self;
    /// One, the multiplicative identity.
    const ONE: Self;
    /// Two (the factor in the gradient of x²).
    const TWO: Self;
    /// One half (the factor in the gradient of √x, and GELU's ½·x).
    const HALF: Self;
    /// Positive infinity.
    const INFINITY: Self;
    /// Negative infinity: the start of a running maximum, and the value of a masked logit
    /// (the attention kernels skip keys whose mask entry is exactly this).
    const NEG_INFINITY: Self;
    /// Machine epsilon.
    const EPSILON: Self;
    /// The smallest positive normal number; below it lie the subnormals.
    const MIN_POSITIVE: Self;
    /// "f32" or "f64", for file headers and messages.
    const NAME: &'static str;

    /// Converts from f64 with an `as` cast (round to nearest; out-of-range values become ±∞).
    fn from_f64(v: f64) -> Self;
    /// Widens to f64 (exact for both types).
    fn to_f64(self) -> f64;
    /// A count as this type, through f64 (exact up to 2⁵³; f32 rounds past 2²⁴).
    fn from_usize(v: usize) -> Self {
        Self::from_f64(v as f64)
    }
    /// e^x, from the pure-Rust `libm` crate (within 1 ulp), not the system's C library.
    fn exp(self) -> Self;
    /// Natural logarithm, from `libm` (−∞ at 0, NaN below 0).
    fn ln(self) -> Self;
    /// ln(1 + x), from `libm`; accurate where x is tiny and `(1 + x).ln()` would round to 0.
    fn ln_1p(self) -> Self;
    /// Square root (std's single instruction; NaN below 0).
    fn sqrt(self) -> Self;
    /// Absolute value.
    fn abs(self) -> Self;
    /// Hyperbolic tangent, from `libm` (exact; the vectorising approximation is `tanh_kernel`).
    fn tanh(self) -> Self;
    /// The error function erf(x) = 2/√π ∫₀ˣ e^(−t²) dt, from `libm` (for the exact GELU).
    fn erf(self) -> Self;
    /// `self` raised to the power `p`, from `libm`.
    fn powf(self, p: Self) -> Self;
    /// The larger of `self` and `other`, `self` on a tie. Not IEEE `max`: if either is NaN the
    /// result is `other`, so `x.maxf(lo)` maps a NaN `x` to `lo`.
    fn maxf(self, other: Self) -> Self;
    /// The smaller of `self` and `other`, `self` on a tie; if either is NaN the result is `other`
    /// (as for [`maxf`](Float::maxf)).
    fn minf(self, other: Self) -> Self;
    /// Whether the value is neither infinite nor NaN.
    fn is_finite(self) -> bool;
    /// Whether the value is NaN.
    fn is_nan(self) -> bool;
    /// e^x for the softmax family's hot loop: for f32 a branch-free polynomial that
    /// vectorises (relative error ≤ 3e-7, i.e. ~2 ulp; exactly 0 at and below −87.3, so a −inf logit gets 0), for f64
    /// the exact `exp`.
    fn exp_kernel(self) -> Self {
        self.exp()
    }
    /// tanh for GELU's hot loop: for f32 a branch-free form on `exp_kernel` that vectorises
    /// (absolute error ≤ 3e-7, what 1 + tanh and 1 − tanh² need), for f64 the exact `tanh`.
    fn tanh_kernel(self) -> Self {
        self.tanh()
    }
    /// The thread-local buffer pool of this element type (see `pool.rs`).
    fn pool() -> &'static LocalKey<RefCell<Pool<Self>>>;
}

// The transcendental functions come from the pure-Rust `libm` crate, not from std (which
// calls the system's C libm). Measured on this project's machines: once faer's AVX-512
// matmul kernels have run in a thread, every later call into glibc's exp/log/pow/tanh is
// ~50x slower (10 ms instead of 0.2 ms for 65k expf calls; a transformer block spent 19 of
// its 23 ms in softmax), while code compiled in our crates is unaffected. libm is musl's
// implementation (errors within 1 ulp) and is already built as a faer dependency.
// sqrt is a single instruction and stays on std.
macro_rules! impl_float {
    ($t:ident, $pool:ident, $exp:path, $ln:path, $ln1p:path, $tanh:path, $erf:path, $pow:path $(, $extra:item)*) => {
        thread_local! {
            static $pool: RefCell<Pool<$t>> = RefCell::new(Pool::new());
        }
        impl Float for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            const TWO: Self = 2.0;
            const HALF: Self = 0.5;
            const INFINITY: Self = $t::INFINITY;
            const NEG_INFINITY: Self = $t::NEG_INFINITY;
            const EPSILON: Self = $t::EPSILON;
            const MIN_POSITIVE: Self = $t::MIN_POSITIVE;
            const NAME: &'static str = stringify!($t);

            #[inline(always)]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn exp(self) -> Self {
                $exp(self)
            }
            #[inline(always)]
            fn ln(self) -> Self {
                $ln(self)
            }
            #[inline(always)]
            fn ln_1p(self) -> Self {
                $ln1p(self)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                $t::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                $t::abs(self)
            }
            #[inline(always)]
            fn tanh(self) -> Self {
                $tanh(self)
            }
            #[inline(always)]
            fn erf(self) -> Self {
                $erf(self)
            }
            #[inline(always)]
            fn powf(self, p: Self) -> Self {
                $pow(self, p)
            }
            #[inline(always)]
            fn maxf(self, other: Self) -> Self {
                if self >= other { self } else { other }
            }
            #[inline(always)]
            fn minf(self, other: Self) -> Self {
                if self <= other { self } else { other }
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                $t::is_finite(self)
            }
            #[inline(always)]
            fn is_nan(self) -> bool {
                $t::is_nan(self)
            }
            fn pool() -> &'static LocalKey<RefCell<Pool<Self>>> {
                &$pool
            }
            $($extra)*
        }
    };
}

impl_float!(
    f32,
    POOL_F32,
    libm::expf,
    libm::logf,
    libm::log1pf,
    libm::tanhf,
    libm::erff,
    libm::powf,
    // tanh x = x (1 − x²/3 + 2x⁴/15 − 17x⁶/315 + 62x⁸/2835) for |x| < 0.3 (truncation
    // < 2e-8 relative), else sign(x) (1 − 2 / (e^{2|x|} + 1)); both branches are computed
    // and one selected, so the loop vectorises and scalar and vector builds agree.
    #[inline(always)]
    fn tanh_kernel(self) -> f32 {
        let a = self.abs();
        let x2 = self * self;
        let series = self
            * (1.0
                + x2 * (-1.0 / 3.0
                    + x2 * (2.0 / 15.0 + x2 * (-17.0 / 315.0 + x2 * (62.0 / 2835.0)))));
        let e = (2.0 * a.min(10.0)).exp_kernel();
        let big = 1.0 - 2.0 / (e + 1.0);
        let big = if self < 0.0 { -big } else { big };
        if self.is_nan() {
            self
        } else if a < 0.3 {
            series
        } else {
            big
        }
    },
    // Cody–Waite reduction e^x = 2^n·e^r, |r| ≤ ln2/2, and Cephes' expf polynomial for e^r
    // (relative error ≤ 3e-7, pinned by a test). Every step is a plain add, multiply, compare
    // or integer op, so a loop over it vectorises; no FMA is used, so the scalar and the
    // vector builds give identical bits. n comes from the 1.5·2²³ rounding trick, and 2^n is
    // applied as two normal halves so that n = 128 (x up to ln(f32::MAX)) stays finite.
    #[inline(always)]
    fn exp_kernel(self) -> f32 {
        const LOG2_E: f32 = std::f32::consts::LOG2_E;
        const LN2_HI: f32 = 0.693_359_4;
        const LN2_LO: f32 = -2.121_944_4e-4;
        const ROUND: f32 = 12_582_912.0;
        const LO: f32 = -87.336_54;
        const HI: f32 = 88.722_83;
        let x = self.clamp(LO, HI);
        let shifted = x * LOG2_E + ROUND;
        let n = shifted - ROUND;
        let r = (x - n * LN2_HI) - n * LN2_LO;
        let poly =
            ((((1.987_569_2e-4 * r + 1.398_199_9e-3) * r + 8.333_452e-3) * r + 4.166_579_6e-2) * r
                + 1.666_666_5e-1)
                * r
                + 0.5;
        let e_r = poly * (r * r) + r + 1.0;
        let n_int = shifted.to_bits().wrapping_sub(ROUND.to_bits()) as i32;
        let half = n_int >> 1;
        let pow2 = |k: i32| f32::from_bits((k.wrapping_add(127) as u32) << 23);
        let e = e_r * pow2(half) * pow2(n_int - half);
        if self.is_nan() {
            self
        } else if self < LO {
            0.0
        } else if self > HI {
            f32::INFINITY
        } else {
            e
        }
    }
);
impl_float!(
    f64,
    POOL_F64,
    libm::exp,
    libm::log,
    libm::log1p,
    libm::tanh,
    libm::erf,
    libm::pow
);
