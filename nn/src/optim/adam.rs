//! Adam (Kingma & Ba 2015) and AdamW (Loshchilov & Hutter 2019) with PyTorch's defaults.

use autograd::{Float, Grads, Shape, Tensor};
use serde::{Deserialize, Serialize};

use super::{Optimizer, check_state, flush_subnormal, for_each_with_grad, zeros_like};
use crate::error::NnError;
use crate::module::Module;

/// Hyperparameters of [`Adam`]; `Default` is PyTorch's `torch.optim.Adam`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// Learning rate; default 1e-3.
    pub lr: f64,
    /// Decay rates (β₁, β₂) of the first- and second-moment averages; default (0.9, 0.999).
    pub betas: (f64, f64),
    /// Added to the bias-corrected √v in the denominator (outside the root, as PyTorch);
    /// default 1e-8.
    pub eps: f64,
    /// Weight decay λ, as L2 or decoupled according to `decoupled`; default 0.
    pub weight_decay: f64,
    /// true: AdamW's decoupled decay θ ← θ(1 − lr·λ); false: PyTorch Adam's L2 (g ← g + λθ).
    pub decoupled: bool,
}

impl Default for AdamConfig {
    /// PyTorch's `torch.optim.Adam` defaults: lr 1e-3, betas (0.9, 0.999), eps 1e-8, no decay.
    fn default() -> Self {
        AdamConfig {
            lr: 1e-3,
            betas: (0.9, 0.999),
            eps: 1e-8,
            weight_decay: 0.0,
            decoupled: false,
        }
    }
}

impl AdamConfig {
    /// PyTorch's Adam defaults with learning rate `lr`.
    pub fn lr(lr: f64) -> Self {
        AdamConfig {
            lr,
            ..Default::default()
        }
    }
    /// `torch.optim.AdamW`: decoupled weight decay, default 1e-2.
    pub fn adamw(lr: f64, weight_decay: f64) -> Self {
        AdamConfig {
            lr,
            weight_decay,
            decoupled: true,
            ..Default::default()
        }
    }
}

/// Per parameter: first and second moments and its own step count (as PyTorch keeps one per
/// parameter, so a parameter skipped for lack of a gradient keeps its bias correction).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Adam<T: Float = f32> {
    /// The hyperparameters; `lr` may change between steps ([`Optimizer::set_lr`]).
    pub cfg: AdamConfig,
    m: Vec<Tensor<T>>,
    v: Vec<Tensor<T>>,
    steps: Vec<u64>,
}

impl<T: Float> Adam<T> {
    /// Zero moments and step counts for every parameter of `model`, in visit order; it must then
    /// step this model (another one panics at `step`).
    pub fn new<M: Module<T>>(model: &M, cfg: AdamConfig) -> Self {
        let m = zeros_like(model);
        let v = zeros_like(model);
        let steps = vec![0; m.len()];
        Adam { cfg, m, v, steps }
    }
    /// Step count of parameter `i` (visit order).
    pub fn steps(&self, i: usize) -> u64 {
        self.steps[i]
    }
    fn shapes(&self) -> Vec<Shape> {
        self.m.iter().map(|t| t.shape()).collect()
    }
    /// Checks restored state against `model`, naming the first mismatching parameter.
    pub fn check_compatible<M: Module<T>>(&self, model: &M) -> Result<(), NnError> {
        check_state("Adam", model, &self.shapes())
    }
}

impl<T: Float> Optimizer<T> for Adam<T> {
    fn step<M: Module<T>>(&mut self, model: &mut M, grads: &Grads<T>) {
        let AdamConfig {
            lr,
            betas: (b1, b2),
            eps,
            weight_decay: wd,
            decoupled,
        } = self.cfg;
        let shapes = self.shapes();
        let (ms, vs, steps) = (&mut self.m, &mut self.v, &mut self.steps);
        for_each_with_grad("Adam", model, grads, &shapes, |i, p, g| {
            steps[i] += 1;
            let t = steps[i] as i32;
            // bias corrections 1 − β^t, and PyTorch's step size lr / (1 − β₁^t)
            let bc1 = 1.0 - b1.powi(t);
            let bc2_sqrt = (1.0 - b2.powi(t)).sqrt();
            let step_size = T::from_f64(lr / bc1);
            let (tb1, tb2) = (T::from_f64(b1), T::from_f64(b2));
            let (ob1, ob2) = (T::from_f64(1.0 - b1), T::from_f64(1.0 - b2));
            let teps = T::from_f64(eps);
            let inv_bc2 = T::from_f64(1.0 / bc2_sqrt);
            // L2 (PyTorch Adam) adds λθ to the gradient; AdamW decays θ directly instead.
            // Both are hoisted so the update loop below is branch-free and vectorises.
            let l2 = T::from_f64(if decoupled { 0.0 } else { wd });
            let theta = p.value.data_mut();
            if decoupled && wd != 0.0 {
                let decay = T::from_f64(1.0 - lr * wd);
                theta.iter_mut().for_each(|th| *th *= decay); // θ ← θ(1 − lr·λ)
            }
            let (m, v) = (ms[i].data_mut(), vs[i].data_mut());
            for (((th, &gr), m), v) in theta.iter_mut().zip(g.data()).zip(m).zip(v) {
                let gr = gr + l2 * *th;
                *m = flush_subnormal(tb1 * *m + ob1 * gr); // m ← β₁m + (1 − β₁)g
                *v = flush_subnormal(tb2 * *v + ob2 * gr * gr); // v ← β₂v + (1 − β₂)g²
                // θ ← θ − lr/(1 − β₁^t) · m / (√v/√(1 − β₂^t) + ε)   (eps outside the sqrt)
                *th -= step_size * *m / (v.sqrt() * inv_bc2 + teps);
            }
        });
    }
    fn lr(&self) -> f64 {
        self.cfg.lr
    }
    fn set_lr(&mut self, lr: f64) {
        self.cfg.lr = lr;
    }
}
