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

/// Runs `kernel` on the best instruction set available.
pub(crate) fn dispatch(kernel: impl Kernel) {
    let arch = if BASELINE_ONLY.get() {
        Arch::Scalar
    } else {
        Arch::new()
    };
    arch.dispatch(Dispatch(kernel));
}
