//! SGD with momentum, dampening, Nesterov and L2 weight decay (`torch.optim.SGD`).

use autograd::{Float, Grads, Shape, Tensor};
use serde::{Deserialize, Serialize};

use super::{Optimizer, check_state, flush_subnormal, for_each_with_grad, zeros_like};
use crate::error::NnError;
use crate::module::Module;

/// Hyperparameters of [`Sgd`] (`torch.optim.SGD`); [`SgdConfig::lr`] starts from plain SGD.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SgdConfig {
    /// Learning rate.
    pub lr: f64,
    /// Momentum μ; 0 (the default of `lr`) for plain SGD.
    pub momentum: f64,
    /// Dampening: each step's direction enters the momentum buffer scaled by 1 − dampening
    /// (not on the first step); default 0.
    pub dampening: f64,
    /// Nesterov momentum (needs momentum > 0 and dampening 0); default false.
    pub nesterov: bool,
    /// L2 penalty λ added to the gradient (g + λθ); default 0.
    pub weight_decay: f64,
}

impl SgdConfig {
    /// Plain SGD with learning rate `lr`: no momentum, dampening, Nesterov or weight decay.
    pub fn lr(lr: f64) -> Self {
        SgdConfig {
            lr,
            momentum: 0.0,
            dampening: 0.0,
            nesterov: false,
            weight_decay: 0.0,
        }
    }
    /// With momentum `m`.
    pub fn momentum(mut self, m: f64) -> Self {
        self.momentum = m;
        self
    }
    /// With Nesterov momentum on or off ([`Sgd::new`] panics if on without momentum).
    pub fn nesterov(mut self, on: bool) -> Self {
        self.nesterov = on;
        self
    }
    /// With L2 weight decay `wd`.
    pub fn weight_decay(mut self, wd: f64) -> Self {
        self.weight_decay = wd;
        self
    }
}

/// SGD with PyTorch's update rule: one momentum buffer per parameter, in visit order, set to
/// the first step's direction and accumulated after that.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct Sgd<T: Float = f32> {
    /// The hyperparameters; `lr` may change between steps ([`Optimizer::set_lr`]).
    pub cfg: SgdConfig,
    momentum: Vec<Tensor<T>>,
    started: Vec<bool>,
}

impl<T: Float> Sgd<T> {
    /// Zero momentum buffers for every parameter of `model`, in visit order; panics if `cfg` asks
    /// for Nesterov without momentum or with dampening.
    #[track_caller]
    pub fn new<M: Module<T>>(model: &M, cfg: SgdConfig) -> Self {
        assert!(
            !cfg.nesterov || (cfg.momentum > 0.0 && cfg.dampening == 0.0),
            "Sgd: Nesterov needs momentum > 0 and zero dampening"
        );
        let momentum = zeros_like(model);
        let started = vec![false; momentum.len()];
        Sgd {
            cfg,
            momentum,
            started,
        }
    }
    /// Checks restored state against `model`, naming the first mismatching parameter.
    pub fn check_compatible<M: Module<T>>(&self, model: &M) -> Result<(), NnError> {
        check_state(
            "Sgd",
            model,
            &self
                .momentum
                .iter()
                .map(|t| t.shape())
                .collect::<Vec<Shape>>(),
        )
    }
}

impl<T: Float> Optimizer<T> for Sgd<T> {
    fn step<M: Module<T>>(&mut self, model: &mut M, grads: &Grads<T>) {
        let c = self.cfg;
        let shapes: Vec<Shape> = self.momentum.iter().map(|t| t.shape()).collect();
        let (bufs, started) = (&mut self.momentum, &mut self.started);
        let (lr, mu, damp, wd) = (
            T::from_f64(c.lr),
            T::from_f64(c.momentum),
            T::from_f64(1.0 - c.dampening),
            T::from_f64(c.weight_decay),
        );
        for_each_with_grad("Sgd", model, grads, &shapes, |i, p, g| {
            let first = !started[i];
            started[i] = true;
            let buf = bufs[i].data_mut();
            for ((th, &gr), b) in p.value.data_mut().iter_mut().zip(g.data()).zip(buf) {
                let mut d = gr + wd * *th; // d = g + λθ
                if c.momentum != 0.0 {
                    // b ← d on the first step, then b ← μb + (1 − dampening)d
                    *b = if first {
                        d
                    } else {
                        flush_subnormal(mu * *b + damp * d)
                    };
                    d = if c.nesterov { d + mu * *b } else { *b };
                }
                *th -= lr * d;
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
