//! The f64 gradient check: the harness behind delayrl's gradient-check suite, public so that
//! a user proves the gradients of their own ops, losses and modules the same way.
//!
//! ```
//! use autograd::{Graph, Var};
//! use nn::gradcheck::{check_grad, rng, uniform};
//!
//! // a user-defined composite: mish(x) = x · tanh(softplus(x)), summed
//! let mish = |g: &mut Graph<'_, f64>, x: &[Var]| {
//!     let s = g.softplus(x[0]);
//!     let t = g.tanh(s);
//!     g.mul(x[0], t)
//! };
//! let x = uniform(&mut rng(0), &[3, 4], -2.0, 2.0);
//! check_grad("mish", mish, &[x]); // panics with the worst element if a gradient is wrong
//! ```
//!
//! **Method** (architecture.md §12, with a stricter stencil):
//! 1. `f` is run on a recording graph with the inputs as `g.input(..)`, and its reverse-mode
//!    gradient taken.
//! 2. A non-scalar output is reduced with a **random fixed cotangent**, `Σ out ⊙ R` (R uniform
//!    in [−1, 1), seeded), never with a plain sum: an all-ones cotangent hides transposition
//!    and indexing bugs; a scalar output is scaled by a random R, so a wrong constant factor
//!    shows.
//! 3. Every input element is compared with a **central finite difference**, the fourth-order
//!    five-point stencil `(−f(x+2h) + 8f(x+h) − 8f(x−h) + f(x−2h)) / 12h`, h = [`STEP`] =
//!    1e-4, the forwards run in `Graph::inference()`. Its truncation error is O(h⁴) ≈ 1e-16
//!    and its rounding error about 1e-12·|f|, so the reverse-mode gradient must agree to a
//!    relative error of [`TOLERANCE`] = 1e-6 (`|a − n| / max(|a|, |n|, 1)`), a bound the plain
//!    2-point stencil with h = 1e-6 could not certify. A NaN counts as an infinite error.
//! 4. For a module ([`check_module`]), the parameters are checked along 5 random unit
//!    directions u over all of them jointly (⟨∇θ f, u⟩ against the stencil on f(θ + εu)), and
//!    the inputs element by element.
//!
//! **What it proves:** that the backward pass is the derivative of the forward pass actually
//! computed, at the points tried, to 1e-6 — transposes, broadcasts, indexing, masks, a
//! `detach` in the wrong place, a missing factor. It does not prove that the forward computes
//! the equation you meant (test that against a hand computation), and it says nothing at a
//! kink: draw points at least 1e-3 away from them (relu, abs, clamp, max; [`away_from_zero`],
//! [`distinct`]), well outside the stencil's ±2h, and no looser tolerance is needed. Run it in
//! f64 (the training code is generic over [`Float`](autograd::Float); f32 cannot certify 1e-6).

use autograd::{Graph, Tensor, Var};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

/// The acceptance bound of the suite: max relative error of any gradient element.
pub const TOLERANCE: f64 = 1e-6;
/// Finite-difference step.
pub const STEP: f64 = 1e-4;

/// A seeded generator for test data.
pub fn rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

/// Uniform values in [lo, hi).
pub fn uniform(rng: &mut Xoshiro256PlusPlus, dims: &[usize], lo: f64, hi: f64) -> Tensor<f64> {
    Tensor::from_fn(dims, |_| rng.random_range(lo..hi))
}

/// Uniform values in ±[lo, hi) with a random sign: at least `lo` away from 0, for ops with a
/// kink at zero (relu, abs, leaky_relu, elu).
pub fn away_from_zero(
    rng: &mut Xoshiro256PlusPlus,
    dims: &[usize],
    lo: f64,
    hi: f64,
) -> Tensor<f64> {
    Tensor::from_fn(dims, |_| {
        let m = rng.random_range(lo..hi);
        if rng.random_bool(0.5) { m } else { -m }
    })
}

/// Distinct values (for max/min and ties): a random permutation of an evenly spaced grid,
/// spacing 0.1, plus small jitter.
pub fn distinct(rng: &mut Xoshiro256PlusPlus, dims: &[usize]) -> Tensor<f64> {
    let n: usize = dims.iter().product();
    let mut vals: Vec<f64> = (0..n)
        .map(|i| (i as f64 - n as f64 / 2.0) * 0.1 + rng.random_range(0.0..0.01))
        .collect();
    for i in (1..n).rev() {
        let j = rng.random_range(0..=i);
        vals.swap(i, j);
    }
    Tensor::from_vec(dims, vals)
}

/// The fourth-order central difference of `f` at 0 with step `h`.
fn five_point(mut f: impl FnMut(f64) -> f64, h: f64) -> f64 {
    (-f(2.0 * h) + 8.0 * f(h) - 8.0 * f(-h) + f(-2.0 * h)) / (12.0 * h)
}

/// Gradients of the `input` leaves, zeros where none arrived.
fn input_grads(
    grads: &autograd::Grads<f64>,
    vars: &[Var],
    inputs: &[Tensor<f64>],
) -> Vec<Tensor<f64>> {
    vars.iter()
        .zip(inputs)
        .map(|(&v, x)| {
            grads
                .of_input(v)
                .cloned()
                .unwrap_or_else(|| Tensor::zeros(x.shape()))
        })
        .collect()
}

/// What a check found.
#[derive(Debug, Clone)]
pub struct GradReport {
    /// Largest `|a − n| / max(|a|, |n|, 1)` over all input elements.
    pub max_rel_err: f64,
    /// Where it was: (input number, element index, analytic, numeric).
    pub worst: (usize, usize, f64, f64),
    /// Number of input elements compared.
    pub compared: usize,
}

impl std::fmt::Display for GradReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (input, element, analytic, numeric) = self.worst;
        write!(
            f,
            "max relative error {:.3e} over {} elements (input {input}, element {element}: \
             analytic {analytic:.12e}, numeric {numeric:.12e})",
            self.max_rel_err, self.compared
        )
    }
}

fn scalarise(out: &Tensor<f64>, cot: &Tensor<f64>) -> f64 {
    out.data().iter().zip(cot.data()).map(|(a, b)| a * b).sum()
}

/// Compares reverse-mode and finite-difference gradients of `f` at `inputs`; `seed` fixes
/// the cotangent. A gradient that never arrives (`None`) counts as zero.
pub fn grad_report<F>(f: F, inputs: &[Tensor<f64>], seed: u64) -> GradReport
where
    F: for<'g> Fn(&mut Graph<'g, f64>, &[Var]) -> Var,
{
    let eval = |xs: &[Tensor<f64>]| -> Tensor<f64> {
        let mut g = Graph::inference();
        let vars: Vec<Var> = xs.iter().map(|x| g.constant(x.clone())).collect();
        let out = f(&mut g, &vars);
        g.value(out).to_tensor()
    };
    let out0 = eval(inputs);
    let mut r = rng(seed ^ 0x9E37_79B9_7F4A_7C15);
    let cot = Tensor::from_fn(out0.shape(), |_| r.random_range(-1.0..1.0));

    // analytic
    let analytic: Vec<Tensor<f64>> = {
        let mut g = Graph::new();
        let vars: Vec<Var> = inputs.iter().map(|x| g.input(x.clone())).collect();
        let out = f(&mut g, &vars);
        let loss = if g.shape(out).numel() == 1 && g.shape(out).rank() == 0 {
            // a scalar still gets the random scale, so a wrong constant factor shows
            let c = g.constant(cot.clone());
            g.mul(out, c)
        } else {
            let c = g.constant(cot.clone());
            let p = g.mul(out, c);
            g.sum(p)
        };
        let grads = g.backward(loss);
        input_grads(&grads, &vars, inputs)
    };

    let mut report = GradReport {
        max_rel_err: 0.0,
        worst: (0, 0, 0.0, 0.0),
        compared: 0,
    };
    let mut xs: Vec<Tensor<f64>> = inputs.to_vec();
    for (k, a) in analytic.iter().enumerate() {
        assert_eq!(
            a.shape(),
            inputs[k].shape(),
            "gradient of input {k} has the wrong shape"
        );
        for e in 0..inputs[k].numel() {
            let x0 = inputs[k].data()[e];
            let mut at = |d: f64| {
                xs[k].data_mut()[e] = x0 + d;
                let v = scalarise(&eval(&xs), &cot);
                xs[k].data_mut()[e] = x0;
                v
            };
            let h = STEP;
            let num = five_point(&mut at, h);
            let ana = a.data()[e];
            let err = (ana - num).abs() / ana.abs().max(num.abs()).max(1.0);
            // a NaN gradient must fail: it is recorded as an infinite error
            if err.is_nan() || err > report.max_rel_err {
                report.max_rel_err = if err.is_nan() { f64::INFINITY } else { err };
                report.worst = (k, e, ana, num);
            }
            report.compared += 1;
        }
    }
    report
}

/// Asserts that `f`'s gradients at `inputs` pass the suite's tolerance.
#[track_caller]
pub fn check_grad<F>(name: &str, f: F, inputs: &[Tensor<f64>])
where
    F: for<'g> Fn(&mut Graph<'g, f64>, &[Var]) -> Var,
{
    let shapes: Vec<String> = inputs.iter().map(|t| format!("{}", t.shape())).collect();
    let r = grad_report(f, inputs, 7);
    assert!(
        r.compared > 0 || inputs.iter().all(|t| t.numel() == 0),
        "{name}: nothing compared"
    );
    assert!(
        r.max_rel_err <= TOLERANCE,
        "{name} at input shapes {shapes:?}: max relative error {:.3e} > {TOLERANCE:e} \
         (input {}, element {}: analytic {:.12e}, numeric {:.12e})",
        r.max_rel_err,
        r.worst.0,
        r.worst.1,
        r.worst.2,
        r.worst.3
    );
}

/// Module-level check (architecture.md §12): for `DIRECTIONS` random unit directions u over
/// all of `model`'s parameters jointly, ⟨∇θ f, u⟩ against the five-point difference of
/// f(θ + εu); the `inputs` are checked element by element as in `check_grad`. The output is
/// reduced with a fixed random cotangent as there. Returns the worst relative error.
pub fn module_grad_report<M, F>(model: &mut M, f: F, inputs: &[Tensor<f64>], seed: u64) -> f64
where
    M: crate::Module<f64>,
    F: for<'g> Fn(&'g M, &mut Graph<'g, f64>, &[Var]) -> Var,
{
    const DIRECTIONS: usize = 5;
    let forward = |m: &M, xs: &[Tensor<f64>], cot: Option<&Tensor<f64>>| -> (Tensor<f64>, f64) {
        let mut g = Graph::inference();
        let vars: Vec<Var> = xs.iter().map(|x| g.constant(x.clone())).collect();
        let out = f(m, &mut g, &vars);
        let t = g.value(out).to_tensor();
        let s = cot.map(|c| scalarise(&t, c)).unwrap_or(0.0);
        (t, s)
    };
    let (out0, _) = forward(model, inputs, None);
    let mut r = rng(seed ^ 0x5851_F42D_4C95_7F2D);
    let cot = Tensor::from_fn(out0.shape(), |_| r.random_range(-1.0..1.0));

    // analytic gradients of params and inputs
    let (param_grads, input_grads): (Vec<Tensor<f64>>, Vec<Tensor<f64>>) = {
        let mut g = Graph::new();
        let vars: Vec<Var> = inputs.iter().map(|x| g.input(x.clone())).collect();
        let m: &M = model;
        let out = f(m, &mut g, &vars);
        let c = g.constant(cot.clone());
        let p = g.mul(out, c);
        let loss = g.sum(p);
        let grads = g.backward(loss);
        let mut pg = Vec::new();
        m.visit(&mut |p| {
            pg.push(
                grads
                    .of(p)
                    .cloned()
                    .unwrap_or_else(|| Tensor::zeros(p.value.shape())),
            )
        });
        let ig = input_grads(&grads, &vars, inputs);
        (pg, ig)
    };
    let rel = |a: f64, n: f64| {
        let e = (a - n).abs() / a.abs().max(n.abs()).max(1.0);
        if e.is_nan() { f64::INFINITY } else { e }
    };
    let mut worst = 0.0f64;
    let h = STEP;
    // directional checks over all parameters
    for _ in 0..DIRECTIONS {
        let dirs: Vec<Tensor<f64>> = param_grads
            .iter()
            .map(|g| Tensor::from_fn(g.shape(), |_| r.random_range(-1.0..1.0)))
            .collect();
        let norm = dirs
            .iter()
            .flat_map(|d| d.data())
            .map(|v| v * v)
            .sum::<f64>()
            .sqrt();
        let analytic: f64 = param_grads
            .iter()
            .zip(&dirs)
            .flat_map(|(g, d)| g.data().iter().zip(d.data()))
            .map(|(a, b)| a * b)
            .sum::<f64>()
            / norm;
        let mut at = |step: f64| {
            let mut k = 0;
            model.visit_mut(&mut |p| {
                for (v, d) in p.value.data_mut().iter_mut().zip(dirs[k].data()) {
                    *v += step * d / norm;
                }
                k += 1;
            });
            let s = forward(model, inputs, Some(&cot)).1;
            let mut k = 0;
            model.visit_mut(&mut |p| {
                for (v, d) in p.value.data_mut().iter_mut().zip(dirs[k].data()) {
                    *v -= step * d / norm;
                }
                k += 1;
            });
            s
        };
        let numeric = five_point(&mut at, h);
        worst = worst.max(rel(analytic, numeric));
    }
    // elementwise checks of the inputs
    let mut xs = inputs.to_vec();
    for (k, a) in input_grads.iter().enumerate() {
        for e in 0..inputs[k].numel() {
            let x0 = inputs[k].data()[e];
            let mut at = |d: f64| {
                xs[k].data_mut()[e] = x0 + d;
                let v = forward(model, &xs, Some(&cot)).1;
                xs[k].data_mut()[e] = x0;
                v
            };
            let numeric = five_point(&mut at, h);
            worst = worst.max(rel(a.data()[e], numeric));
        }
    }
    worst
}

/// Asserts `module_grad_report` is within the suite's tolerance.
#[track_caller]
pub fn check_module<M, F>(name: &str, model: &mut M, f: F, inputs: &[Tensor<f64>])
where
    M: crate::Module<f64>,
    F: for<'g> Fn(&'g M, &mut Graph<'g, f64>, &[Var]) -> Var,
{
    let err = module_grad_report(model, f, inputs, 11);
    assert!(
        err <= TOLERANCE,
        "{name}: max relative error {err:.3e} > {TOLERANCE:e}"
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// mish(x) = x · tanh(softplus(x)) written by a "user" from the engine's ops.
    fn mish<'g>(g: &mut Graph<'g, f64>, x: &[Var]) -> Var {
        let s = g.softplus(x[0]);
        let t = g.tanh(s);
        g.mul(x[0], t)
    }

    /// The same forward values with a planted gradient bug, the kind a stop-gradient in the
    /// wrong place makes: tanh(softplus(x)) is detached, so the backward pass drops the
    /// x · d tanh(softplus(x))/dx term.
    fn mish_planted<'g>(g: &mut Graph<'g, f64>, x: &[Var]) -> Var {
        let s = g.softplus(x[0]);
        let t = g.tanh(s);
        let t = g.detach(t);
        g.mul(x[0], t)
    }

    #[test]
    fn a_correct_user_composite_passes() {
        let x = uniform(&mut rng(1), &[4, 5], -3.0, 3.0);
        let r = grad_report(mish, std::slice::from_ref(&x), 3);
        assert_eq!(r.compared, 20);
        assert!(r.max_rel_err <= TOLERANCE, "{r}");
        check_grad("mish", mish, &[x]);
    }

    #[test]
    fn a_planted_wrong_gradient_in_a_user_composite_is_caught() {
        let x = uniform(&mut rng(1), &[4, 5], -3.0, 3.0);
        let r = grad_report(mish_planted, std::slice::from_ref(&x), 3);
        assert!(r.max_rel_err > 1e-2, "the planted bug passed: {r}");
        // the report points at a real element, with the analytic value the bug produces:
        // tanh(softplus(x)) alone, times the cotangent
        let (input, element, analytic, numeric) = r.worst;
        assert_eq!(input, 0);
        assert!(element < 20 && (analytic - numeric).abs() > 1e-3);
        let caught = std::panic::catch_unwind(|| check_grad("mish_planted", mish_planted, &[x]));
        let message = *caught
            .expect_err("check_grad must fail")
            .downcast::<String>()
            .unwrap();
        assert!(message.contains("mish_planted") && message.contains("max relative error"));
    }

    #[test]
    fn a_planted_wrong_gradient_in_a_module_is_caught() {
        use crate::{Activation, MlpConfig};
        let mut model = MlpConfig::new(&[3, 4, 2])
            .hidden(Activation::Tanh)
            .build::<f64>(&mut rng(2));
        let x = uniform(&mut rng(3), &[5, 3], -1.0, 1.0);
        let right = module_grad_report(
            &mut model,
            |m, g, x| m.forward(g, x[0]),
            std::slice::from_ref(&x),
            4,
        );
        assert!(right <= TOLERANCE, "{right:.3e}");
        // the same outputs, y = ½y + ½·detach(y), so every gradient arrives at half its value
        let wrong = module_grad_report(
            &mut model,
            |m, g, x| {
                let y = m.forward(g, x[0]);
                let frozen = g.detach(y);
                let scaled = g.mul_scalar(y, 0.5);
                let half = g.mul_scalar(frozen, 0.5);
                g.add(scaled, half)
            },
            &[x],
            4,
        );
        assert!(wrong > 1e-2, "the planted bug passed: {wrong:.3e}");
    }
}
