//! The cross-crate tests' shared part: the f64 gradient-check harness, which is public in
//! `nn::gradcheck` (its docs give the method and the bound), and the README's and docs'
//! code examples as doc-tests.

pub use nn::gradcheck::*;

/// The README's code examples, compiled and run as doctests so they cannot go stale.
#[cfg(doctest)]
#[doc = include_str!("../../README.md")]
mod readme_examples {}

/// docs/engine.md's examples (autograd and nn by example), likewise.
#[cfg(doctest)]
#[doc = include_str!("../../docs/engine.md")]
mod engine_examples {}

/// docs/writing-an-algorithm.md's examples (columns, registering, proving a loss), likewise.
#[cfg(doctest)]
#[doc = include_str!("../../docs/writing-an-algorithm.md")]
mod writing_an_algorithm_examples {}
