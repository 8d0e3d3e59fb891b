//! Linear layers and activations.

use autograd::{Float, Graph, Param, Var};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::init::Init;

/// `y = x·W + b`, weight `[d_in, d_out]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Linear<T: Float = f32> {
    /// Weight `[d_in, d_out]` (the transpose of PyTorch's `nn.Linear.weight`).
    pub weight: Param<T>,
    /// Bias `[d_out]`, if the layer has one.
    pub bias: Option<Param<T>>,
}
crate::impl_module!(Linear<T> { weight, bias });

impl<T: Float> Linear<T> {
    /// A `d_in → d_out` layer, with a bias if `bias` is true; weight and bias drawn from `rng` by
    /// `init` (fan_in = `d_in`).
    pub fn new(d_in: usize, d_out: usize, bias: bool, init: Init, rng: &mut impl Rng) -> Self {
        let weight = Param::new(init.weight(&[d_in, d_out], rng));
        let bias = bias.then(|| Param::new(init.bias(d_in, &[d_out], rng)));
        Linear { weight, bias }
    }
    /// Input width (rows of the weight).
    pub fn d_in(&self) -> usize {
        self.weight.value.dims()[0]
    }
    /// Output width (columns of the weight).
    pub fn d_out(&self) -> usize {
        self.weight.value.dims()[1]
    }
    /// x: `[..., d_in]` -> `[..., d_out]`
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> Var {
        let w = g.param(&self.weight);
        let b = self.bias.as_ref().map(|b| g.param(b));
        g.linear(x, w, b)
    }
}

/// Elementwise nonlinearities used between layers.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Activation {
    /// No nonlinearity (a linear output).
    Identity,
    /// max(x, 0).
    Relu,
    /// x for x > 0, `slope·x` otherwise; the value is the slope.
    LeakyRelu(f64),
    /// x for x > 0, `α·(e^x − 1)` otherwise; the value is α.
    Elu(f64),
    /// tanh x.
    Tanh,
    /// The logistic function 1/(1 + e^−x).
    Sigmoid,
    /// ln(1 + e^x).
    Softplus,
    /// GELU, tanh approximation
    Gelu,
    /// GELU, exact (erf)
    GeluErf,
}

impl Activation {
    /// Applies the nonlinearity to `x` elementwise (`Identity` returns `x` itself, adding no node).
    pub fn apply<T: Float>(self, g: &mut Graph<'_, T>, x: Var) -> Var {
        match self {
            Activation::Identity => x,
            Activation::Relu => g.relu(x),
            Activation::LeakyRelu(s) => g.leaky_relu(x, T::from_f64(s)),
            Activation::Elu(a) => g.elu(x, T::from_f64(a)),
            Activation::Tanh => g.tanh(x),
            Activation::Sigmoid => g.sigmoid(x),
            Activation::Softplus => g.softplus(x),
            Activation::Gelu => g.gelu(x),
            Activation::GeluErf => g.gelu_erf(x),
        }
    }
}
