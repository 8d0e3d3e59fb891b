//! The `delayrl` command line.
//!
//! With no arguments it runs the built-in demo: a small MLP trained with the autograd engine
//! on a toy regression (y = sin(x) on [-π, π]), printing the loss as it falls. Later work
//! replaces the default with a short delayed-RL run.

use std::process::ExitCode;
use std::time::Instant;

use autograd::{Graph, Param, Tensor};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

const USAGE: &str = "usage: delayrl            run the built-in demo (MLP regression on sin(x))
       delayrl demo [--seed S] [--steps N]";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match parse(&args) {
        Ok(cfg) => {
            demo(cfg);
            ExitCode::SUCCESS
        }
        Err(msg) => {
            eprintln!("delayrl: {msg}\n{USAGE}");
            ExitCode::from(2)
        }
    }
}

struct DemoConfig {
    seed: u64,
    steps: usize,
}

fn parse(args: &[String]) -> Result<DemoConfig, String> {
    let mut cfg = DemoConfig {
        seed: 0,
        steps: 3000,
    };
    let mut it = args.iter();
    if let Some(first) = args.first() {
        match first.as_str() {
            "demo" => {
                it.next();
            }
            "-h" | "--help" => return Err("help".into()),
            other if !other.starts_with("--") => return Err(format!("unknown command `{other}`")),
            _ => {}
        }
    }
    while let Some(flag) = it.next() {
        let mut value = |name: &str| {
            it.next()
                .ok_or_else(|| format!("{name} needs a value"))?
                .parse::<u64>()
                .map_err(|e| format!("{name}: {e}"))
        };
        match flag.as_str() {
            "--seed" => cfg.seed = value("--seed")?,
            "--steps" => {
                cfg.steps = value("--steps")? as usize;
                if cfg.steps == 0 {
                    return Err("--steps must be at least 1".into());
                }
            }
            other => return Err(format!("unknown option `{other}`")),
        }
    }
    Ok(cfg)
}

/// One dense layer of the demo network, PyTorch's default init U(±1/√fan_in).
struct Layer {
    w: Param,
    b: Param,
}

impl Layer {
    fn new(d_in: usize, d_out: usize, rng: &mut Xoshiro256PlusPlus) -> Self {
        let bound = 1.0 / (d_in as f32).sqrt();
        let mut u = |n: usize| {
            (0..n)
                .map(|_| rng.random_range(-bound..bound))
                .collect::<Vec<f32>>()
        };
        Layer {
            w: Param::new(Tensor::from_vec([d_in, d_out], u(d_in * d_out))),
            b: Param::new(Tensor::from_vec([d_out], u(d_out))),
        }
    }
}

fn demo(cfg: DemoConfig) {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(cfg.seed);
    let sizes = [1, 64, 64, 1];
    let mut net: Vec<Layer> = sizes
        .windows(2)
        .map(|w| Layer::new(w[0], w[1], &mut rng))
        .collect();
    let n = 256;
    let xs: Vec<f32> = (0..n)
        .map(|i| -std::f32::consts::PI + 2.0 * std::f32::consts::PI * i as f32 / (n - 1) as f32)
        .collect();
    let x = Tensor::from_vec([n, 1], xs.clone());
    let y = Tensor::from_vec([n, 1], xs.iter().map(|v| v.sin()).collect());
    // SGD with momentum 0.9 (the optimiser library arrives with the nn crate)
    let (lr, momentum) = (0.05f32, 0.9f32);
    let mut velocity: Vec<Tensor> = net
        .iter()
        .flat_map(|l| {
            [
                Tensor::zeros(l.w.value.shape()),
                Tensor::zeros(l.b.value.shape()),
            ]
        })
        .collect();
    println!(
        "delayrl demo: MLP {sizes:?} (tanh) fits y = sin(x) on [-pi, pi], {n} points, SGD+momentum, seed {}",
        cfg.seed
    );
    let start = Instant::now();
    for step in 0..=cfg.steps {
        let (loss, grads) = {
            let mut g = Graph::new();
            let mut h = g.constant(x.clone());
            for (i, layer) in net.iter().enumerate() {
                let (w, b) = (g.param(&layer.w), g.param(&layer.b));
                h = g.linear(h, w, Some(b));
                if i + 1 < net.len() {
                    h = g.tanh(h);
                }
            }
            let target = g.constant(y.clone());
            let loss = g.mse(h, target);
            let value = g.item(loss);
            (value, g.backward(loss))
        };
        if step % (cfg.steps / 10).max(1) == 0 {
            println!("  step {step:>6}  mse {loss:.6}");
        }
        let params = net.iter_mut().flat_map(|l| [&mut l.w, &mut l.b]);
        for (p, v) in params.zip(velocity.iter_mut()) {
            let Some(grad) = grads.of(p) else { continue };
            for ((pv, vv), &gv) in p
                .value
                .data_mut()
                .iter_mut()
                .zip(v.data_mut())
                .zip(grad.data())
            {
                *vv = momentum * *vv + gv;
                *pv -= lr * *vv;
            }
        }
    }
    println!("done in {:.2} s", start.elapsed().as_secs_f64());
}
