//! Reverse-mode automatic differentiation over dense row-major tensors.
//!
//! - [`Tensor`]: owned, contiguous data plus a [`Shape`] (rank ≤ 4), over `f32` or `f64`.
//! - [`Graph`]: a tape built fresh for each step over borrowed [`Param`]s; ops are methods
//!   (`g.relu(x)`, `g.matmul(a, b)`), `g.backward(loss)` returns [`Grads`].
//! - [`Graph::inference`]: the same code with nothing recorded, for acting and evaluation.
//!
//! Errors: shape mismatches and bad indices panic with the op's name and both shapes (see
//! the module docs of `graph`); `Result` only appears at I/O boundaries. The design follows
//! `architecture.md` of the project docs.
#![warn(missing_docs)]
#![forbid(unsafe_code)]

mod backward;
mod float;
mod grads;
mod graph;
pub mod kernels;
mod ops;
mod param;
pub mod pool;
mod shape;
mod tensor;

/// Helpers shared between the forward ops and the backward sweep.
mod ops_support {
    pub(crate) use crate::ops::elementwise_support::*;
    pub(crate) use crate::ops::fused_support::*;
    pub(crate) use crate::ops::index_support::*;
}

pub use float::Float;
pub use grads::Grads;
pub use graph::{Graph, Var, View};
pub use kernels::matmul::set_matmul_parallel_threshold;
pub use param::{Param, ParamId};
pub use shape::{MAX_RANK, Shape, broadcast_shapes};
pub use tensor::Tensor;
