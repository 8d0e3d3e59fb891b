//! Target-network updates, pairing parameters by visit order.

use autograd::{Float, Param};

use crate::module::Module;

/// Collects `online`'s parameters and checks `target` has the same count and shapes.
#[track_caller]
fn paired<'o, T: Float, M: Module<T>>(op: &str, target: &M, online: &'o M) -> Vec<&'o Param<T>> {
    let mut src = Vec::new();
    online.visit(&mut |p| src.push(p));
    let mut k = 0;
    target.visit_named("", &mut |name, p| {
        assert!(
            k < src.len(),
            "{op}: target has more parameters than online ({})",
            src.len()
        );
        assert_eq!(
            p.value.shape(),
            src[k].value.shape(),
            "{op}: parameter {name}: target {} vs online {}",
            p.value.shape(),
            src[k].value.shape()
        );
        k += 1;
    });
    assert_eq!(
        k,
        src.len(),
        "{op}: target has {k} parameters, online {}",
        src.len()
    );
    src
}

/// θ̄ ← τ·θ + (1 − τ)·θ̄ (Polyak averaging, as CleanRL).
#[track_caller]
pub fn soft_update<T: Float, M: Module<T>>(target: &mut M, online: &M, tau: f64) {
    assert!(
        (0.0..=1.0).contains(&tau),
        "soft_update: tau must be in [0, 1], got {tau}"
    );
    let src = paired("soft_update", target, online);
    let (tau, keep) = (T::from_f64(tau), T::from_f64(1.0 - tau));
    let mut k = 0;
    target.visit_mut(&mut |p| {
        for (t, &o) in p.value.data_mut().iter_mut().zip(src[k].value.data()) {
            *t = tau * o + keep * *t;
        }
        k += 1;
    });
}

/// θ̄ ← θ.
#[track_caller]
pub fn hard_update<T: Float, M: Module<T>>(target: &mut M, online: &M) {
    let src = paired("hard_update", target, online);
    let mut k = 0;
    target.visit_mut(&mut |p| {
        p.value.data_mut().copy_from_slice(src[k].value.data());
        k += 1;
    });
}
