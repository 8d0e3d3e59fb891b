//! Optimisers with PyTorch's update rules. State lives in visit order, one entry per
//! parameter, and serialises directly; a parameter without a gradient is skipped (like
//! PyTorch's `p.grad is None`) and its state, step count included, is left unchanged.

mod adam;
mod rmsprop;
mod schedule;
mod sgd;

pub use adam::{Adam, AdamConfig};
pub use rmsprop::{RmsProp, RmsPropConfig};
pub use schedule::LrSchedule;
pub use sgd::{Sgd, SgdConfig};

use autograd::{Float, Grads, Param, Shape, Tensor};

use crate::error::NnError;
use crate::module::Module;

/// An update rule with state per parameter, applied to a [`Module`] with the gradients of
/// one backward pass.
pub trait Optimizer<T: Float = f32> {
    /// One update of every parameter of `model` that has a gradient in `grads`.
    fn step<M: Module<T>>(&mut self, model: &mut M, grads: &Grads<T>);
    /// The current learning rate.
    fn lr(&self) -> f64;
    /// Changes the learning rate for the following steps (e.g. from an [`LrSchedule`]).
    fn set_lr(&mut self, lr: f64);
}

/// Zeroed buffers shaped like each parameter of `model`, in visit order.
pub(crate) fn zeros_like<T: Float, M: Module<T>>(model: &M) -> Vec<Tensor<T>> {
    let mut v = Vec::new();
    model.visit(&mut |p| v.push(Tensor::zeros(p.value.shape())));
    v
}

/// Visits `model`'s parameters with their index and gradient, checking that the state built
/// for it still matches (count and shapes): an optimiser used with the wrong model panics
/// with the parameter's index and both shapes.
#[track_caller]
pub(crate) fn for_each_with_grad<T: Float, M: Module<T>>(
    opt: &str,
    model: &mut M,
    grads: &Grads<T>,
    shapes: &[Shape],
    mut f: impl FnMut(usize, &mut Param<T>, &Tensor<T>),
) {
    let mut i = 0;
    model.visit_mut(&mut |p| {
        assert!(
            i < shapes.len(),
            "{opt}: model has more parameters than the optimiser was built for ({})",
            shapes.len()
        );
        assert_eq!(
            p.value.shape(),
            shapes[i],
            "{opt}: parameter #{i} has shape {} but the optimiser state has {}",
            p.value.shape(),
            shapes[i]
        );
        if let Some(g) = grads.of(p) {
            f(i, p, g);
        }
        i += 1;
    });
    assert_eq!(
        i,
        shapes.len(),
        "{opt}: model has {i} parameters, the optimiser was built for {}",
        shapes.len()
    );
}

/// Checks that saved state (`shapes`) fits `model`, naming the first mismatch.
pub(crate) fn check_state<T: Float, M: Module<T>>(
    opt: &str,
    model: &M,
    shapes: &[Shape],
) -> Result<(), NnError> {
    let named = model.named_params();
    if named.len() != shapes.len() {
        return Err(NnError::Mismatch {
            name: format!("{opt} state"),
            expected: format!("{} parameters", named.len()),
            found: format!("{} parameters", shapes.len()),
        });
    }
    for ((name, p), s) in named.iter().zip(shapes) {
        if p.value.shape() != *s {
            return Err(NnError::Mismatch {
                name: format!("{opt} state for {name}"),
                expected: format!("{}", p.value.shape()),
                found: format!("{s}"),
            });
        }
    }
    Ok(())
}

/// 0 for subnormal values. A parameter whose gradient stays 0 (a dead ReLU unit) has its
/// moments decay geometrically through the subnormal range, where x86 arithmetic is ~100×
/// slower: over a long run this made Adam 54 % of a DQN run's time. The update such a moment
/// contributes is below 1e-30 · lr, so flushing it (what FTZ/DAZ hardware modes do) changes
/// nothing a model can see; normal values are untouched.
#[inline(always)]
pub(crate) fn flush_subnormal<T: Float>(x: T) -> T {
    if x.abs() < T::MIN_POSITIVE {
        T::ZERO
    } else {
        x
    }
}
