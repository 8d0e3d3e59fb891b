//! Slice-level loops and faer calls. No graph knowledge lives here.

pub mod attention;
pub mod axis;
pub mod broadcast;
pub mod elementwise;
pub mod matmul;
pub mod reduce;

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

/// Runs `kernel` on the best instruction set available.
pub(crate) fn dispatch(kernel: impl Kernel) {
    Arch::new().dispatch(Dispatch(kernel));
}
