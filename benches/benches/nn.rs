//! nn benchmarks, f32, one thread, as ratios against PyTorch run side by side:
//! - Adam training step of MLP 17→256→256→6 at batch 256 and 6→64→64→3 at batch 64
//!   (../shared/baselines/bench_mlp.py, `train_step_adam_default_f32`);
//! - one transformer encoder block, seq 16, d_model 128, 4 heads, ff 256, batch 64, ReLU,
//!   forward + backward of an MSE loss (../shared/baselines/bench_transformer.py,
//!   `fwd_bwd_dropout0`): post-LN, PyTorch's layout and FLOPs (the input takes no gradient,
//!   so q/k/v skip their input gradients), and pre-LN, the layout of the belief
//!   transformers, whose q/k/v input gradients feed LayerNorm's (0.83 instead of 0.73 GFLOP).
//!
//!     cargo bench -p delayrl-benches --bench nn [-- --repeats 15]

use autograd::{Graph, Tensor};
use delayrl_benches::{bench, repeats_arg, report};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Activation, AttentionMask, BlockConfig, EncoderBlock, Mlp, MlpConfig};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde_json::json;

fn main() {
    let repeats = repeats_arg();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    for (name, sizes, batch) in [
        ("sac", vec![17, 256, 256, 6], 256),
        ("tiny", vec![6, 64, 64, 3], 64),
    ] {
        let mut net: Mlp = MlpConfig::new(&sizes).build(&mut rng);
        let mut opt = Adam::new(&net, AdamConfig::lr(1e-3));
        let x = Tensor::<f32>::from_fn([batch, sizes[0]], |_| rng.random_range(-1.0..1.0));
        let y = Tensor::<f32>::from_fn([batch, *sizes.last().unwrap()], |_| {
            rng.random_range(-1.0..1.0)
        });
        let s = bench(
            &format!("mlp_{name}_train_step_adam_f32"),
            repeats,
            0.2,
            || {
                let grads = {
                    let mut g = Graph::new();
                    let xv = g.constant_ref(&x);
                    let out = net.forward(&mut g, xv);
                    let t = g.constant_ref(&y);
                    let l = g.mse(out, t);
                    g.backward(l)
                };
                opt.step(&mut net, &grads);
            },
        );
        report(&s, json!({"net": name, "sizes": sizes, "batch": batch}));
    }
    let (b, t, d, heads, ff) = (64, 16, 128, 4, 256);
    let x = Tensor::<f32>::from_fn([b, t, d], |_| rng.random_range(-1.0..1.0));
    let y = Tensor::<f32>::from_fn([b, t, d], |_| rng.random_range(-1.0..1.0));
    let tok = (b * t) as f64;
    let fwd_flops =
        2.0 * tok * (4.0 * (d * d) as f64 + 2.0 * (d * ff) as f64) + 4.0 * tok * (t * d) as f64;
    let mut post_ln_block = None;
    for norm_first in [false, true] {
        let cfg = BlockConfig {
            dropout: 0.0,
            activation: Activation::Relu,
            norm_first,
            ..BlockConfig::new(d, heads, ff)
        };
        let block: EncoderBlock = EncoderBlock::new(&cfg, &mut rng);
        let layout = if norm_first { "pre_ln" } else { "post_ln" };
        let s = bench(
            &format!("transformer_block_{layout}_fwd_bwd_f32"),
            repeats,
            0.3,
            || {
                let mut g = Graph::new();
                let xv = g.constant_ref(&x);
                let out = block.forward(&mut g, xv, AttentionMask::none(), None);
                let tv = g.constant_ref(&y);
                let l = g.mse(out, tv);
                std::hint::black_box(g.backward(l));
            },
        );
        // post-LN: q/k/v need no input gradient; pre-LN: they do (LayerNorm sits before them)
        let skipped = if norm_first {
            0.0
        } else {
            2.0 * tok * 3.0 * (d * d) as f64
        };
        let fwd_bwd_flops = 3.0 * fwd_flops - skipped;
        report(
            &s,
            json!({"layout": layout, "batch": b, "seq": t, "d_model": d, "heads": heads, "ff": ff, "gflops": fwd_bwd_flops / (s.median_us * 1e-6) / 1e9}),
        );
        if !norm_first {
            post_ln_block = Some(block);
        }
    }
    let block = post_ln_block.unwrap();
    let s = bench("transformer_block_fwd_inference_f32", repeats, 0.3, || {
        let mut g = Graph::inference();
        let xv = g.constant_ref(&x);
        let out = block.forward(&mut g, xv, AttentionMask::none(), None);
        std::hint::black_box(g.data(out)[0]);
    });
    report(&s, json!({}));
}
