//! Layer normalisation over the last axis.

use autograd::{Float, Graph, Param, Tensor, Var};
use serde::{Deserialize, Serialize};

/// `y = (x − mean) / √(var + eps) · γ + β` over the last axis (biased variance, as PyTorch).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct LayerNorm<T: Float = f32> {
    /// Per-feature scale γ `[d]`, initially 1.
    pub gamma: Param<T>,
    /// Per-feature shift β `[d]`, initially 0.
    pub beta: Param<T>,
    /// Added to the variance under the square root; 1e-5 from `new`.
    pub eps: f64,
}
crate::impl_module!(LayerNorm<T> { gamma, beta });

impl<T: Float> LayerNorm<T> {
    /// γ = 1, β = 0, eps = 1e-5 (PyTorch's defaults).
    pub fn new(d: usize) -> Self {
        LayerNorm {
            gamma: Param::new(Tensor::full([d], T::ONE)),
            beta: Param::new(Tensor::zeros([d])),
            eps: 1e-5,
        }
    }
    /// x: `[..., d]` -> `[..., d]`
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> Var {
        let (gamma, beta) = (g.param(&self.gamma), g.param(&self.beta));
        g.layer_norm_last(x, gamma, beta, T::from_f64(self.eps))
    }
}
