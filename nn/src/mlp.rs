//! Multi-layer perceptrons.

use autograd::{Float, Graph, Var};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::init::Init;
use crate::layer_norm::LayerNorm;
use crate::linear::{Activation, Linear};
use crate::module::{Module, join};

/// How to build an MLP: layer sizes (input first), activations, optional LayerNorm after each
/// hidden linear layer (before its activation), and the initialiser.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Layer widths, input first and output last: `[d_in, h1, .., d_out]` (at least two).
    pub sizes: Vec<usize>,
    /// Activation after each hidden layer; ReLU from `new`.
    pub hidden: Activation,
    /// Activation after the last layer; `Identity` from `new`.
    pub output: Activation,
    /// A LayerNorm after each hidden linear layer, before its activation; off from `new`.
    pub layer_norm: bool,
    /// Initialiser of every linear layer; [`Init::TorchDefault`] from `new`.
    pub init: Init,
}

impl MlpConfig {
    /// ReLU hidden layers, linear output, PyTorch default init: algorithms.md §0.4's MLP.
    pub fn new(sizes: &[usize]) -> Self {
        MlpConfig {
            sizes: sizes.to_vec(),
            hidden: Activation::Relu,
            output: Activation::Identity,
            layer_norm: false,
            init: Init::TorchDefault,
        }
    }
    /// With activation `a` after every hidden layer.
    pub fn hidden(mut self, a: Activation) -> Self {
        self.hidden = a;
        self
    }
    /// With activation `a` after the last layer.
    pub fn output(mut self, a: Activation) -> Self {
        self.output = a;
        self
    }
    /// With (`true`) or without a LayerNorm after each hidden linear layer.
    pub fn layer_norm(mut self, on: bool) -> Self {
        self.layer_norm = on;
        self
    }
    /// With `init` for every linear layer.
    pub fn init(mut self, init: Init) -> Self {
        self.init = init;
        self
    }
    /// The MLP this config describes, drawn from `rng` ([`Mlp::new`]).
    pub fn build<T: Float>(&self, rng: &mut impl Rng) -> Mlp<T> {
        Mlp::new(self, rng)
    }
}

/// Linear → [LayerNorm] → activation, repeated; the last layer gets `output`.
/// Parameters are named `layer0.weight`, `layer0.bias`, `norm0.gamma`, ...
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Mlp<T: Float = f32> {
    /// The linear layers, input first: `sizes.len() − 1` of them.
    pub layers: Vec<Linear<T>>,
    /// One LayerNorm per hidden layer, or empty when built without.
    pub norms: Vec<LayerNorm<T>>,
    /// Activation after each hidden layer.
    pub hidden: Activation,
    /// Activation after the last layer.
    pub output: Activation,
}

impl<T: Float> Mlp<T> {
    /// Builds the layers `cfg` describes, drawing them from `rng` in order; panics if
    /// `cfg.sizes` has fewer than two entries.
    #[track_caller]
    pub fn new(cfg: &MlpConfig, rng: &mut impl Rng) -> Self {
        assert!(
            cfg.sizes.len() >= 2,
            "Mlp: need at least input and output sizes, got {:?}",
            cfg.sizes
        );
        let layers: Vec<Linear<T>> = cfg
            .sizes
            .windows(2)
            .map(|w| Linear::new(w[0], w[1], true, cfg.init, rng))
            .collect();
        let norms = if cfg.layer_norm {
            cfg.sizes[1..cfg.sizes.len() - 1]
                .iter()
                .map(|&d| LayerNorm::new(d))
                .collect()
        } else {
            Vec::new()
        };
        Mlp {
            layers,
            norms,
            hidden: cfg.hidden,
            output: cfg.output,
        }
    }
    /// Input width, `sizes[0]`.
    pub fn d_in(&self) -> usize {
        self.layers[0].d_in()
    }
    /// Output width, the last of `sizes`.
    pub fn d_out(&self) -> usize {
        self.layers.last().unwrap().d_out()
    }
    /// x: `[..., d_in]` -> `[..., d_out]`
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> Var {
        let last = self.layers.len() - 1;
        let mut h = x;
        for (i, layer) in self.layers.iter().enumerate() {
            h = layer.forward(g, h);
            if i < last {
                if let Some(norm) = self.norms.get(i) {
                    h = norm.forward(g, h);
                }
                h = self.hidden.apply(g, h);
            } else {
                h = self.output.apply(g, h);
            }
        }
        h
    }
}

impl<T: Float> Module<T> for Mlp<T> {
    fn visit<'s>(&'s self, f: &mut dyn FnMut(&'s autograd::Param<T>)) {
        self.layers.visit(f);
        self.norms.visit(f);
    }
    fn visit_mut(&mut self, f: &mut dyn FnMut(&mut autograd::Param<T>)) {
        self.layers.visit_mut(f);
        self.norms.visit_mut(f);
    }
    fn visit_named<'s>(&'s self, prefix: &str, f: &mut dyn FnMut(&str, &'s autograd::Param<T>)) {
        for (i, l) in self.layers.iter().enumerate() {
            l.visit_named(&join(prefix, &format!("layer{i}")), f);
        }
        for (i, n) in self.norms.iter().enumerate() {
            n.visit_named(&join(prefix, &format!("norm{i}")), f);
        }
    }
}
