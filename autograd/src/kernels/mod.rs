//! Slice-level loops and faer calls. No graph knowledge lives here.

pub mod attention;
pub mod axis;
pub mod broadcast;
pub mod elementwise;
pub mod matmul;
pub mod reduce;
