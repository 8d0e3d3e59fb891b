//! Ensembles: N independent members of one architecture evaluated in one batched call
//! (twin critics, SUNRISE, ensemble belief models).

use autograd::{Float, Graph, Param, Tensor, Var};
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::init::Init;
use crate::linear::{Activation, Linear};
use crate::mlp::{Mlp, MlpConfig};

/// N linear layers at once: weight `[N, d_in, d_out]`, bias `[N, 1, d_out]`.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct EnsembleLinear<T: Float = f32> {
    /// Stacked weights `[N, d_in, d_out]`: slice i is member i's `[d_in, d_out]` weight.
    pub weight: Param<T>,
    /// Stacked biases `[N, 1, d_out]`.
    pub bias: Param<T>,
}
crate::impl_module!(EnsembleLinear<T> { weight, bias });

impl<T: Float> EnsembleLinear<T> {
    /// Each member initialised independently, exactly as a `Linear` of its own would be.
    pub fn new(members: usize, d_in: usize, d_out: usize, init: Init, rng: &mut impl Rng) -> Self {
        EnsembleLinear {
            weight: Param::new(init.weight(&[members, d_in, d_out], rng)),
            bias: Param::new(init.bias(d_in, &[members, 1, d_out], rng)),
        }
    }
    /// Number of members N (the weight's leading dimension).
    pub fn members(&self) -> usize {
        self.weight.value.dims()[0]
    }
    /// x: `[N, B, d_in]` (one input per member) or `[B, d_in]` (shared) -> `[N, B, d_out]`.
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> Var {
        let (w, b) = (g.param(&self.weight), g.param(&self.bias));
        g.ensemble_linear(x, w, Some(b))
    }
    /// Member `i` as a plain `Linear` (a copy).
    pub fn member(&self, i: usize) -> Linear<T> {
        let d = self.weight.value.dims();
        let (d_in, d_out) = (d[1], d[2]);
        let w = &self.weight.value.data()[i * d_in * d_out..(i + 1) * d_in * d_out];
        let b = &self.bias.value.data()[i * d_out..(i + 1) * d_out];
        Linear {
            weight: Param::new(Tensor::from_vec([d_in, d_out], w.to_vec())),
            bias: Some(Param::new(Tensor::from_vec([d_out], b.to_vec()))),
        }
    }
}

/// N MLPs of the same shape, evaluated together.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct EnsembleMlp<T: Float = f32> {
    /// The layers, input first; each holds all N members.
    pub layers: Vec<EnsembleLinear<T>>,
    /// Activation after every layer but the last.
    pub hidden: Activation,
    /// Activation after the last layer.
    pub output: Activation,
}
crate::impl_module!(EnsembleMlp<T> { layers });

impl<T: Float> EnsembleMlp<T> {
    /// `members` independent MLPs of `cfg`'s sizes and activations, every member initialised on
    /// its own with `cfg.init`. Panics if `cfg.layer_norm` is set (unsupported here), if
    /// `members` is 0 or if `cfg.sizes` has fewer than two entries.
    #[track_caller]
    pub fn new(members: usize, cfg: &MlpConfig, rng: &mut impl Rng) -> Self {
        assert!(
            !cfg.layer_norm,
            "EnsembleMlp: layer norm is not supported in ensembles"
        );
        assert!(
            members > 0 && cfg.sizes.len() >= 2,
            "EnsembleMlp: need members > 0 and at least two sizes"
        );
        EnsembleMlp {
            layers: cfg
                .sizes
                .windows(2)
                .map(|w| EnsembleLinear::new(members, w[0], w[1], cfg.init, rng))
                .collect(),
            hidden: cfg.hidden,
            output: cfg.output,
        }
    }
    /// Number of members N.
    pub fn members(&self) -> usize {
        self.layers[0].members()
    }
    /// x: `[B, d_in]` shared or `[N, B, d_in]` per member -> `[N, B, d_out]`.
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> Var {
        let last = self.layers.len() - 1;
        let mut h = x;
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(g, h);
            h = if i < last {
                self.hidden.apply(g, h)
            } else {
                self.output.apply(g, h)
            };
        }
        h
    }
    /// Member `i` as a plain `Mlp` (a copy).
    pub fn member(&self, i: usize) -> Mlp<T> {
        Mlp {
            layers: self.layers.iter().map(|l| l.member(i)).collect(),
            norms: Vec::new(),
            hidden: self.hidden,
            output: self.output,
        }
    }
}
