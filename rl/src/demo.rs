//! The built-in demo: a small MLP trained with the engine on y = sin(x), printing the loss.

use std::time::Instant;

use autograd::{Graph, Tensor};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Activation, MlpConfig};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

/// Trains `[1, 64, 64, 1]` (tanh) with Adam for `steps` full-batch steps; returns the final MSE.
pub fn sin_regression(seed: u64, steps: usize, mut log: impl FnMut(&str)) -> f32 {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut net = MlpConfig::new(&[1, 64, 64, 1])
        .hidden(Activation::Tanh)
        .build::<f32>(&mut rng);
    let mut opt = Adam::new(&net, AdamConfig::lr(3e-3));
    let n = 256;
    let pi = std::f32::consts::PI;
    let xs: Vec<f32> = (0..n)
        .map(|i| -pi + 2.0 * pi * i as f32 / (n - 1) as f32)
        .collect();
    let x = Tensor::from_vec([n, 1], xs.clone());
    let y = Tensor::from_vec([n, 1], xs.iter().map(|v| v.sin()).collect());
    log(&format!(
        "delayrl demo: MLP [1, 64, 64, 1] (tanh) fits y = sin(x) on [-pi, pi], {n} points, Adam, seed {seed}"
    ));
    let start = Instant::now();
    let mut loss = f32::NAN;
    for step in 0..=steps {
        let grads = {
            let mut g = Graph::new();
            let xv = g.constant_ref(&x);
            let out = net.forward(&mut g, xv);
            let t = g.constant_ref(&y);
            let l = g.mse(out, t);
            loss = g.item(l);
            g.backward(l)
        };
        if step % (steps / 10).max(1) == 0 {
            log(&format!("  step {step:>6}  mse {loss:.6}"));
        }
        if step < steps {
            opt.step(&mut net, &grads);
        }
    }
    log(&format!("done in {:.2} s", start.elapsed().as_secs_f64()));
    loss
}
