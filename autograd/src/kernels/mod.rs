//! Slice-level loops and faer calls. No graph knowledge lives here.

pub mod attention;
pub mod axis;
pub mod broadcast;
pub mod elementwise;
pub mod matmul;
pub mod reduce;

use std::cell::Cell;

use pulp::{Arch, Simd, WithSimd};

/// A loop nest to run compiled for the best instruction set `pulp` finds at run time
/// (AVX2 + FMA, else baseline x86-64). `run` must be `#[inline(always)]`, and so must
/// everything it calls that should vectorise: only code inlined into pulp's
/// `#[target_feature]` function is compiled with those features. Rust never contracts a·b + c
/// into an FMA and vectorising reorders no sum, so both builds give identical bits.
pub(crate) trait Kernel {
    fn run(self);
}

struct Dispatch<K>(K);

impl<K: Kernel> WithSimd for Dispatch<K> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, _simd: S) {
        self.0.run()
    }
}

thread_local! {
    static BASELINE_ONLY: Cell<bool> = const { Cell::new(false) };
}

/// Runs `f` with every hand-written kernel called on this thread compiled for baseline
/// x86-64 instead of the best instruction set: the tests compare both builds bit for bit.
pub fn with_baseline_kernels<R>(f: impl FnOnce() -> R) -> R {
    let before = BASELINE_ONLY.replace(true);
    let r = f();
    BASELINE_ONLY.set(before);
    r
}

/// A loop nest written with explicit `pulp` vectors: `run` receives the instruction set it
/// was compiled for. Under [`with_baseline_kernels`] that is pulp's scalar set, whose vectors
/// have one lane, so the same code runs element by element: explicit vectors only decide
/// which elements share an instruction, never the order of a sum, so both give the same bits.
pub(crate) trait SimdKernel {
    fn run<S: Simd>(self, simd: S);
}

struct SimdDispatch<K>(K);

impl<K: SimdKernel> WithSimd for SimdDispatch<K> {
    type Output = ();
    #[inline(always)]
    fn with_simd<S: Simd>(self, simd: S) {
        self.0.run(simd)
    }
}

/// Runs `kernel` on the best instruction set available, handing it that set.
pub(crate) fn dispatch_simd(kernel: impl SimdKernel) {
    arch().dispatch(SimdDispatch(kernel));
}

/// The vector operations of the explicit-vector kernels for one element type: a `pulp`
/// vector of it (8 f32 or 4 f64 under AVX2, 1 under the scalar set). Only plain multiplies
/// and adds, never a fused multiply-add: a baseline machine has none, and the bits must match.
pub trait Lanes: Sized + Copy {
    /// One vector of `Self` on instruction set `S`.
    type V<S: Simd>: Copy;
    /// Elements per vector.
    fn vcount<S: Simd>() -> usize;
    /// A vector with `v` in every lane.
    fn vsplat<S: Simd>(simd: S, v: Self) -> Self::V<S>;
    /// Lane-wise a + b.
    fn vadd<S: Simd>(simd: S, a: Self::V<S>, b: Self::V<S>) -> Self::V<S>;
    /// Lane-wise a · b (a plain multiply, rounded before any later add).
    fn vmul<S: Simd>(simd: S, a: Self::V<S>, b: Self::V<S>) -> Self::V<S>;
    /// The vector of the first [`vcount`](Lanes::vcount) elements of `x` (unaligned; panics if
    /// `x` is shorter).
    fn vload<S: Simd>(x: &[Self]) -> Self::V<S>;
    /// Writes `v` over the first [`vcount`](Lanes::vcount) elements of `x` (panics if `x` is
    /// shorter).
    fn vstore<S: Simd>(x: &mut [Self], v: Self::V<S>);
}

macro_rules! impl_lanes {
    ($t:ident, $v:ident, $n:ident, $splat:ident, $add:ident, $mul:ident, $as:ident, $as_mut:ident) => {
        impl Lanes for $t {
            type V<S: Simd> = S::$v;
            #[inline(always)]
            fn vcount<S: Simd>() -> usize {
                S::$n
            }
            #[inline(always)]
            fn vsplat<S: Simd>(simd: S, v: Self) -> S::$v {
                simd.$splat(v)
            }
            #[inline(always)]
            fn vadd<S: Simd>(simd: S, a: S::$v, b: S::$v) -> S::$v {
                simd.$add(a, b)
            }
            #[inline(always)]
            fn vmul<S: Simd>(simd: S, a: S::$v, b: S::$v) -> S::$v {
                simd.$mul(a, b)
            }
            #[inline(always)]
            fn vload<S: Simd>(x: &[Self]) -> S::$v {
                S::$as(&x[..S::$n]).0[0]
            }
            #[inline(always)]
            fn vstore<S: Simd>(x: &mut [Self], v: S::$v) {
                S::$as_mut(&mut x[..S::$n]).0[0] = v;
            }
        }
    };
}
impl_lanes!(
    f32,
    f32s,
    F32_LANES,
    splat_f32s,
    add_f32s,
    mul_f32s,
    as_simd_f32s,
    as_mut_simd_f32s
);
impl_lanes!(
    f64,
    f64s,
    F64_LANES,
    splat_f64s,
    add_f64s,
    mul_f64s,
    as_simd_f64s,
    as_mut_simd_f64s
);

/// Runs `kernel` on the best instruction set available.
pub(crate) fn dispatch(kernel: impl Kernel) {
    arch().dispatch(Dispatch(kernel));
}

/// The instruction set kernels run on: the best available, or baseline x86-64 inside
/// [`with_baseline_kernels`].
fn arch() -> Arch {
    if BASELINE_ONLY.get() {
        Arch::Scalar
    } else {
        Arch::new()
    }
}
