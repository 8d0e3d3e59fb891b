//! MLP training step, f32, one thread: forward + MSE + backward + plain SGD update, the
//! tape-overhead and raw-speed benchmark of the autograd engine. Sizes as
//! ../shared/baselines/bench_mlp.py: "sac" 17→256→256→6 at batch 256 and "tiny" 6→64→64→3 at
//! batch 64, ReLU between hidden layers. Also forward+backward alone, inference forward, and
//! the per-node cost of tiny ops.
//!
//!     cargo bench -p delayrl-benches --bench mlp [-- --repeats 15]
//!
//! Compare with PyTorch side by side (same machine, same window): benches/python/mlp_sgd.py
//! (plain SGD, the same step) and ../shared/baselines/bench_mlp.py (Adam).

use autograd::{Graph, Param, Tensor};
use delayrl_benches::{bench, repeats_arg, report};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde_json::json;

struct Mlp {
    layers: Vec<(Param, Param)>,
}

impl Mlp {
    fn new(sizes: &[usize], rng: &mut Xoshiro256PlusPlus) -> Self {
        let layers = sizes
            .windows(2)
            .map(|w| {
                let bound = 1.0 / (w[0] as f32).sqrt();
                let mut u = |n: usize| Tensor::from_fn([n], |_| rng.random_range(-bound..bound));
                (
                    Param::new(u(w[0] * w[1]).reshape([w[0], w[1]])),
                    Param::new(u(w[1])),
                )
            })
            .collect();
        Mlp { layers }
    }
    fn forward<'a>(&'a self, g: &mut Graph<'a>, x: autograd::Var) -> autograd::Var {
        let mut h = x;
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let (wv, bv) = (g.param(w), g.param(b));
            h = g.linear(h, wv, Some(bv));
            if i + 1 < self.layers.len() {
                h = g.relu(h);
            }
        }
        h
    }
}

fn train_flops(sizes: &[usize], batch: usize) -> f64 {
    let mac: usize = sizes.windows(2).map(|w| w[0] * w[1]).sum();
    (3 * 2 * batch * mac) as f64
}

fn main() {
    let repeats = repeats_arg();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    for (name, sizes, batch) in [
        ("sac", vec![17, 256, 256, 6], 256),
        ("tiny", vec![6, 64, 64, 3], 64),
    ] {
        let mut net = Mlp::new(&sizes, &mut rng);
        let x = Tensor::<f32>::from_fn([batch, sizes[0]], |_| rng.random_range(-1.0..1.0));
        let y = Tensor::<f32>::from_fn([batch, *sizes.last().unwrap()], |_| {
            rng.random_range(-1.0..1.0)
        });
        let lr = 1e-3f32;
        let mut hint = 16;
        let s = bench(
            &format!("mlp_{name}_train_step_sgd_f32"),
            repeats,
            0.2,
            || {
                let grads = {
                    let mut g = Graph::with_capacity(hint);
                    let xv = g.constant_ref(&x);
                    let out = net.forward(&mut g, xv);
                    let t = g.constant_ref(&y);
                    let loss = g.mse(out, t);
                    hint = g.len();
                    g.backward(loss)
                };
                for (w, b) in &mut net.layers {
                    for p in [w, b] {
                        let gr = grads.of(p).expect("every parameter reaches the loss");
                        for (v, &d) in p.value.data_mut().iter_mut().zip(gr.data()) {
                            *v -= lr * d;
                        }
                    }
                }
            },
        );
        let flops = train_flops(&sizes, batch);
        report(
            &s,
            json!({"net": name, "sizes": sizes, "batch": batch, "gflops": flops / (s.median_us * 1e-6) / 1e9}),
        );
        let s = bench(&format!("mlp_{name}_fwd_bwd_f32"), repeats, 0.2, || {
            let mut g = Graph::new();
            let xv = g.constant_ref(&x);
            let out = net.forward(&mut g, xv);
            let t = g.constant_ref(&y);
            let loss = g.mse(out, t);
            std::hint::black_box(g.backward(loss));
        });
        report(&s, json!({"net": name}));
        let s = bench(
            &format!("mlp_{name}_fwd_inference_f32"),
            repeats,
            0.2,
            || {
                let mut g = Graph::inference();
                let xv = g.constant_ref(&x);
                let out = net.forward(&mut g, xv);
                std::hint::black_box(g.data(out)[0]);
            },
        );
        report(&s, json!({"net": name}));
        let x1 = Tensor::<f32>::from_fn([1, sizes[0]], |_| 0.5);
        let s = bench(
            &format!("mlp_{name}_fwd_inference_batch1_f32"),
            repeats,
            0.2,
            || {
                let mut g = Graph::inference();
                let xv = g.constant_ref(&x1);
                let out = net.forward(&mut g, xv);
                std::hint::black_box(g.data(out)[0]);
            },
        );
        report(&s, json!({"net": name}));
    }
    // per-node overhead: a chain of 100 tiny elementwise ops on 8 elements, forward+backward
    let small = Tensor::<f32>::from_fn([8], |i| i as f32 * 0.1);
    let s = bench("tiny_op_chain_100_fwd_bwd", repeats, 0.2, || {
        let mut g = Graph::with_capacity(128);
        let mut h = g.input(small.clone());
        for _ in 0..100 {
            h = g.mul_scalar(h, 0.99);
        }
        let l = g.sum(h);
        std::hint::black_box(g.backward(l));
    });
    report(&s, json!({"ns_per_node": s.median_us * 1e3 / 102.0}));
}
