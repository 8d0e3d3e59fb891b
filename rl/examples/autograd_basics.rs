//! # The autograd engine in five steps
//!
//! 1. tensors;
//! 2. a graph and its gradient;
//! 3. a function of one's own made of the engine's ops;
//! 4. its gradient proven with the public f64 gradient check (`nn::gradcheck`), and a planted
//!    bug caught;
//! 5. a small MLP fitted with Adam.
//!
//! ```sh
//! cargo run --release --example autograd_basics
//! ```

use autograd::{Float, Graph, Param, Tensor, Var};
use nn::gradcheck::{check_grad, grad_report, rng, uniform};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Activation, MlpConfig};
use rand::SeedableRng;

/// Step 3, a composite of one's own: the soft-clipped loss ℓ(x, y) = mean log cosh(x − y),
/// generic over the float type so it trains in f32 and is checked in f64.
/// log cosh(d) = |d| + softplus(−2|d|) − log 2, the form that stays finite for large |d|.
fn log_cosh_loss<T: Float>(g: &mut Graph<'_, T>, x: Var, y: Var) -> Var {
    let d = g.sub(x, y);
    let a = g.abs(d);
    let m = g.mul_scalar(a, T::from_f64(-2.0));
    let s = g.softplus(m);
    let v = g.add(a, s);
    let v = g.add_scalar(v, T::from_f64(-std::f64::consts::LN_2));
    g.mean(v)
}

/// The same forward value with the gradient of the |d| term cut off: a `detach` in the
/// wrong place, the kind of bug the check exists for.
fn log_cosh_loss_planted<T: Float>(g: &mut Graph<'_, T>, x: Var, y: Var) -> Var {
    let d = g.sub(x, y);
    let a = g.abs(d);
    let a_cut = g.detach(a);
    let m = g.mul_scalar(a, T::from_f64(-2.0));
    let s = g.softplus(m);
    let v = g.add(a_cut, s);
    let v = g.add_scalar(v, T::from_f64(-std::f64::consts::LN_2));
    g.mean(v)
}

fn main() {
    // 1. tensors: dense, row-major, f32 or f64, rank <= 4
    let w = Param::new(Tensor::<f32>::from_f64([2, 1], &[0.5, -1.0]));
    let x = Tensor::<f32>::from_f64([3, 2], &[1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
    println!("x = {:?} {:?}", x.dims(), x.data());

    // 2. a fresh graph per step: ops are methods, parameters are borrowed, backward consumes
    //    the graph and returns the gradients
    let grads = {
        let mut g = Graph::new();
        let (xv, wv) = (g.constant_ref(&x), g.param(&w));
        let y = g.matmul(xv, wv); // [3, 1]
        let y2 = g.square(y);
        let loss = g.sum(y2); // Σ (x w)²
        println!("loss = {}", g.item(loss));
        g.backward(loss)
    };
    // d/dw Σ (x w)² = 2 xᵀ (x w)
    println!("dloss/dw = {:?}", grads.of(&w).unwrap().data());

    // 3 and 4. the composite, checked element by element against the five-point stencil
    let inputs = [
        uniform(&mut rng(1), &[4, 3], -2.0, 2.0),
        uniform(&mut rng(2), &[4, 3], -2.0, 2.0),
    ];
    let loss = |g: &mut Graph<'_, f64>, v: &[Var]| log_cosh_loss(g, v[0], v[1]);
    check_grad("log cosh loss", loss, &inputs); // panics with the worst element if wrong
    let right = grad_report(loss, &inputs, 7);
    let planted = |g: &mut Graph<'_, f64>, v: &[Var]| log_cosh_loss_planted(g, v[0], v[1]);
    let wrong = grad_report(planted, &inputs, 7);
    println!("log cosh loss: {right}");
    println!("with the planted bug: {wrong}");
    // the bound is 1e-6; the planted bug misses it by three orders of magnitude or more
    assert!(right.max_rel_err <= nn::gradcheck::TOLERANCE);
    assert!(wrong.max_rel_err > 1e3 * nn::gradcheck::TOLERANCE);

    // 5. fit sin(3x) on [−1, 1] with a 1-32-32-1 tanh MLP and Adam, on the loss above
    let final_loss = fit_sine(2_000);
    println!("MLP fit of sin(3x): log cosh loss {final_loss:.2e} after 2000 Adam steps");
}

/// Fits sin(3x) at 64 points; returns the final loss.
fn fit_sine(steps: usize) -> f32 {
    let mut r = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(0);
    let mut net = MlpConfig::new(&[1, 32, 32, 1])
        .hidden(Activation::Tanh)
        .build::<f32>(&mut r);
    let mut opt = Adam::new(&net, AdamConfig::lr(3e-3));
    let xs: Vec<f64> = (0..64).map(|i| -1.0 + 2.0 * i as f64 / 63.0).collect();
    let ys: Vec<f64> = xs.iter().map(|x| (3.0 * x).sin()).collect();
    let (x, y) = (
        Tensor::<f32>::from_f64([64, 1], &xs),
        Tensor::<f32>::from_f64([64, 1], &ys),
    );
    let mut last = f32::INFINITY;
    for _ in 0..steps {
        let grads = {
            let mut g = Graph::new();
            let (xv, yv) = (g.constant_ref(&x), g.constant_ref(&y));
            let pred = net.forward(&mut g, xv);
            let loss = log_cosh_loss(&mut g, pred, yv);
            last = g.item(loss);
            g.backward(loss)
        };
        opt.step(&mut net, &grads);
    }
    last
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_tutorial_runs_and_the_mlp_fits() {
        super::main();
        // log cosh ≈ d²/2 for small d: 1e-4 is an RMS error of about 0.014
        assert!(super::fit_sine(2_000) < 1e-4);
    }
}
