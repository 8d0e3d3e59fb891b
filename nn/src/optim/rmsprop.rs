//! RMSprop (`torch.optim.RMSprop`): smoothing α, optional momentum and centring.

use autograd::{Float, Grads, Shape, Tensor};
use serde::{Deserialize, Serialize};

use super::{Optimizer, check_state, flush_subnormal, for_each_with_grad, zeros_like};
use crate::error::NnError;
use crate::module::Module;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RmsPropConfig {
    pub lr: f64,
    pub alpha: f64,
    pub eps: f64,
    pub momentum: f64,
    pub centered: bool,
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

#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(bound = "")]
pub struct RmsProp<T: Float = f32> {
    pub cfg: RmsPropConfig,
    square_avg: Vec<Tensor<T>>,
    grad_avg: Vec<Tensor<T>>,
    momentum: Vec<Tensor<T>>,
}

impl<T: Float> RmsProp<T> {
    pub fn new<M: Module<T>>(model: &M, cfg: RmsPropConfig) -> Self {
        RmsProp {
            cfg,
            square_avg: zeros_like(model),
            grad_avg: zeros_like(model),
            momentum: zeros_like(model),
        }
    }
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
