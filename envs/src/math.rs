//! The scalar math the environments use, in one place.
//!
//! The reference implementations (Gymnasium on NumPy) call the C library's `sin`, `cos` and
//! `pow`; bit-exact agreement with the recorded data needs the same functions, so these are
//! std's (which call the platform libm). `pow2` is the C library's `pow(x, 2)`, which is not
//! always `x·x` (classic-control.md §B8); `black_box` stops LLVM from folding it.
//!
//! Trade-off, measured: musl's versions (the `libm` crate) differ from glibc's in the last bit
//! now and then, which moves CartPole's chaotic replays; with glibc's every reference row and
//! replay matches bit for bit. The cost: in a thread where faer's AVX-512 kernels have run,
//! glibc's transcendental functions are ~50x slower (see autograd/src/float.rs), i.e. ~0.7 µs
//! instead of ~15 ns per call inside a training loop, small next to a network update.

/// sin x (x in radians), std's, which is the platform libm's `sin`.
#[inline]
pub fn sin(x: f64) -> f64 {
    x.sin()
}
/// cos x (x in radians), std's, which is the platform libm's `cos`.
#[inline]
pub fn cos(x: f64) -> f64 {
    x.cos()
}
/// The C library's `pow(x, 2)`.
#[inline]
pub fn pow2(x: f64) -> f64 {
    x.powf(std::hint::black_box(2.0))
}
/// The C library's `powf(x, 2)`.
#[inline]
pub fn pow2f(x: f32) -> f32 {
    x.powf(std::hint::black_box(2.0f32))
}
