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
use delayrl_benches::{bench, encoder_block, repeats_arg, report};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{AttentionMask, Mlp, MlpConfig};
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
    let x = encoder_block::random_input(&mut rng);
    let y = encoder_block::random_input(&mut rng);
    let post_ln = encoder_block::new(false, &mut rng);
    let pre_ln = encoder_block::new(true, &mut rng);
    for (layout, block, norm_first) in [("post_ln", &post_ln, false), ("pre_ln", &pre_ln, true)] {
        let s = bench(
            &format!("transformer_block_{layout}_fwd_bwd_f32"),
            repeats,
            0.3,
            || {
                std::hint::black_box(encoder_block::fwd_bwd(block, &x, &y));
            },
        );
        let flops = encoder_block::fwd_bwd_flops(norm_first);
        report(
            &s,
            json!({"layout": layout, "batch": encoder_block::BATCH, "seq": encoder_block::SEQ,
                   "d_model": encoder_block::D_MODEL, "heads": encoder_block::HEADS,
                   "ff": encoder_block::FF, "gflops": flops / (s.median_us * 1e-6) / 1e9}),
        );
    }
    let block = &post_ln;
    let s = bench("transformer_block_fwd_inference_f32", repeats, 0.3, || {
        let mut g = Graph::inference();
        let xv = g.constant_ref(&x);
        let out = block.forward(&mut g, xv, AttentionMask::none(), None);
        std::hint::black_box(g.data(out)[0]);
    });
    report(&s, json!({}));
}
