//! RMSprop (`torch.optim.RMSprop`): smoothing α, optional momentum and centring.

use autograd::{Float, Grads, Shape, Tensor};
use serde::{Deserialize, Serialize};

use super::{Optimizer, check_state, flush_subnormal, for_each_with_grad, zeros_like};
use crate::error::NnError;
use crate::module::Module;

/// Hyperparameters of [`RmsProp`]; [`RmsPropConfig::lr`] fills in PyTorch's defaults.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RmsPropConfig {
    /// Learning rate (PyTorch's default 1e-2).
    pub lr: f64,
    /// Smoothing constant α of the running averages `E[g²]` and `E[g]`; default 0.99.
    pub alpha: f64,
    /// Added to the root of the average in the denominator; default 1e-8.
    pub eps: f64,
    /// Momentum μ of the update buffer; default 0 (none; only a positive value takes effect).
    pub momentum: f64,
    /// Centred RMSprop: divide by `√(E[g²] − E[g]²)`, a variance estimate, instead of `√E[g²]`;
    /// default false.
    pub centered: bool,
    /// L2 penalty λ added to the gradient (g + λθ); default 0.
    pub weight_decay: f64,
}

impl RmsPropConfig {
    /// PyTorch's defaults: lr 1e-2, α 0.99, eps 1e-8.
    pub fn lr(lr: f64) -> Self {
        RmsPropConfig {
            lr,
            alpha: 0.99,
            eps: 1e-8,
            momentum: 0.0,
            centered: false,
            weight_decay: 0.0,
        }
    }
}

/// RMSprop with PyTorch's update rule. State per parameter, in visit order: `E[g²]`, `E[g]`
/// (used when centred) and the momentum buffer.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct RmsProp<T: Float = f32> {
    /// The hyperparameters; `lr` may change between steps ([`Optimizer::set_lr`]).
    pub cfg: RmsPropConfig,
    square_avg: Vec<Tensor<T>>,
    grad_avg: Vec<Tensor<T>>,
    momentum: Vec<Tensor<T>>,
}

impl<T: Float> RmsProp<T> {
    /// Zero state for every parameter of `model`, in visit order; it must then step this model
    /// (another one panics at `step`).
    pub fn new<M: Module<T>>(model: &M, cfg: RmsPropConfig) -> Self {
        RmsProp {
            cfg,
            square_avg: zeros_like(model),
            grad_avg: zeros_like(model),
            momentum: zeros_like(model),
        }
    }
    /// Checks restored state against `model`, naming the first mismatching parameter.
    pub fn check_compatible<M: Module<T>>(&self, model: &M) -> Result<(), NnError> {
        check_state(
            "RmsProp",
            model,
            &self
                .square_avg
                .iter()
                .map(|t| t.shape())
                .collect::<Vec<Shape>>(),
        )
    }
}

impl<T: Float> Optimizer<T> for RmsProp<T> {
    fn step<M: Module<T>>(&mut self, model: &mut M, grads: &Grads<T>) {
        let c = self.cfg;
        let shapes: Vec<Shape> = self.square_avg.iter().map(|t| t.shape()).collect();
        let (a, oa) = (T::from_f64(c.alpha), T::from_f64(1.0 - c.alpha));
        let (lr, eps, mu, wd) = (
            T::from_f64(c.lr),
            T::from_f64(c.eps),
            T::from_f64(c.momentum),
            T::from_f64(c.weight_decay),
        );
        let (sq, ga, mo) = (&mut self.square_avg, &mut self.grad_avg, &mut self.momentum);
        for_each_with_grad("RmsProp", model, grads, &shapes, |i, p, g| {
            let (sq, ga, mo) = (sq[i].data_mut(), ga[i].data_mut(), mo[i].data_mut());
            for (k, (th, &gr)) in p.value.data_mut().iter_mut().zip(g.data()).enumerate() {
                let gr = gr + wd * *th;
                sq[k] = flush_subnormal(a * sq[k] + oa * gr * gr); // E[g²] ← αE[g²] + (1 − α)g²
                let avg = if c.centered {
                    ga[k] = flush_subnormal(a * ga[k] + oa * gr); // E[g] ← αE[g] + (1 − α)g
                    (sq[k] - ga[k] * ga[k]).sqrt() + eps
                } else {
                    sq[k].sqrt() + eps
                };
                if c.momentum > 0.0 {
                    mo[k] = flush_subnormal(mu * mo[k] + gr / avg);
                    *th -= lr * mo[k];
                } else {
                    *th -= lr * gr / avg;
                }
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
