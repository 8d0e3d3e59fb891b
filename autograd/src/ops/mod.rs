//! Ops as methods on `Graph`, one file per family. Each computes its forward value here;
//! every derivative is in `backward.rs`.

mod attention;
mod elementwise;
mod fused;
mod index;
pub(crate) mod matmul;
mod reduce;

pub(crate) mod elementwise_support {
    pub(crate) use super::elementwise::{FRAC_1_SQRT_2, FRAC_1_SQRT_2PI, GELU_C, GELU_K, sigmoid};
}
pub(crate) mod fused_support {
    pub(crate) use super::fused::LayerNormBackward;
}
pub(crate) mod index_support {
    pub(crate) use super::index::{copy_short, invert_perm, permute_copy};
}
