//! Timing helpers for the benches: the same method as ../shared/baselines/benchutil.py
//! (warm-up, samples of ~0.2 s, median/min over repeats), plus on-CPU thread time, because the
//! machines are shared and wall time alone is unreliable (architecture.md §12).

use std::time::{Duration, Instant};

/// Nanoseconds this thread has spent on a CPU (Linux `schedstat`), if available.
pub fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct Stats {
    pub name: String,
    /// microseconds per call, over `samples` samples
    pub median_us: f64,
    pub min_us: f64,
    pub max_us: f64,
    /// median on-CPU thread time per call; equal to `median_us` when never descheduled
    pub cpu_median_us: Option<f64>,
    pub samples: usize,
    pub calls_per_sample: usize,
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Times `f`: at least 0.5 s (and 3 calls) of warm-up, then `repeats` samples of ~`sample_s`.
pub fn bench(name: &str, repeats: usize, sample_s: f64, mut f: impl FnMut()) -> Stats {
    let warm = Instant::now();
    let mut calls = 0usize;
    while calls < 3 || warm.elapsed() < Duration::from_millis(500) {
        f();
        calls += 1;
    }
    let per_call = warm.elapsed().as_secs_f64() / calls as f64;
    let inner = ((sample_s / per_call).ceil() as usize).max(1);
    let (mut wall, mut cpu) = (Vec::new(), Vec::new());
    for _ in 0..repeats {
        let c0 = thread_cpu_ns();
        let t0 = Instant::now();
        for _ in 0..inner {
            f();
        }
        let dt = t0.elapsed().as_secs_f64();
        wall.push(dt / inner as f64 * 1e6);
        if let (Some(a), Some(b)) = (c0, thread_cpu_ns()) {
            cpu.push((b - a) as f64 / 1e3 / inner as f64);
        }
    }
    let min = wall.iter().cloned().fold(f64::INFINITY, f64::min);
    let max = wall.iter().cloned().fold(0.0, f64::max);
    Stats {
        name: name.to_string(),
        median_us: median(&mut wall),
        min_us: min,
        max_us: max,
        cpu_median_us: (!cpu.is_empty()).then(|| median(&mut cpu)),
        samples: repeats,
        calls_per_sample: inner,
    }
}

/// `--repeats N` from the command line (default 15), as the baseline scripts take it.
pub fn repeats_arg() -> usize {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == "--repeats")
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(15)
}

/// Prints one human line and one JSON line per result.
pub fn report(stats: &Stats, extra: serde_json::Value) {
    eprintln!(
        "{:<48} median {:>9.1} µs   min {:>9.1} µs   cpu {:>9.1} µs",
        stats.name,
        stats.median_us,
        stats.min_us,
        stats.cpu_median_us.unwrap_or(f64::NAN)
    );
    let mut v = serde_json::to_value(stats).unwrap();
    if let (Some(o), serde_json::Value::Object(e)) = (v.as_object_mut(), extra) {
        o.extend(e);
    }
    println!("{v}");
}

/// The transformer-block workload of the nn issue and of ../shared/baselines/bench_transformer.py:
/// one encoder block, seq 16, d_model 128, 4 heads, feed-forward 256, ReLU, dropout 0,
/// batch 64, forward + backward of an MSE loss. Shared by the nn bench and `block_profile`.
pub mod encoder_block {
    use autograd::{Grads, Graph, Tensor};
    use nn::{Activation, AttentionMask, BlockConfig, EncoderBlock};
    use rand::{Rng, RngExt};

    pub const BATCH: usize = 64;
    pub const SEQ: usize = 16;
    pub const D_MODEL: usize = 128;
    pub const HEADS: usize = 4;
    pub const FF: usize = 256;

    /// The block; `norm_first: false` is PyTorch's (post-LN) layout.
    pub fn new(norm_first: bool, rng: &mut impl Rng) -> EncoderBlock {
        let cfg = BlockConfig {
            dropout: 0.0,
            activation: Activation::Relu,
            norm_first,
            ..BlockConfig::new(D_MODEL, HEADS, FF)
        };
        EncoderBlock::new(&cfg, rng)
    }
    /// A `[BATCH, SEQ, D_MODEL]` tensor of U(−1, 1) values (inputs and targets).
    pub fn random_input(rng: &mut impl Rng) -> Tensor<f32> {
        Tensor::from_fn([BATCH, SEQ, D_MODEL], |_| rng.random_range(-1.0..1.0))
    }
    /// Forward, MSE against `target`, backward: the timed step.
    pub fn fwd_bwd(block: &EncoderBlock, x: &Tensor<f32>, target: &Tensor<f32>) -> Grads<f32> {
        let mut g = Graph::new();
        let xv = g.constant_ref(x);
        let out = block.forward(&mut g, xv, AttentionMask::none(), None);
        let tv = g.constant_ref(target);
        let loss = g.mse(out, tv);
        g.backward(loss)
    }
    /// Matmul FLOPs of one forward + backward. Post-LN: the input takes no gradient, so q/k/v
    /// skip their input gradients (PyTorch's count); pre-LN: LayerNorm sits before them and
    /// needs them.
    pub fn fwd_bwd_flops(norm_first: bool) -> f64 {
        let tok = (BATCH * SEQ) as f64;
        let (d, ff, t) = (D_MODEL as f64, FF as f64, SEQ as f64);
        let fwd = 2.0 * tok * (4.0 * d * d + 2.0 * d * ff) + 4.0 * tok * t * d;
        let skipped = if norm_first {
            0.0
        } else {
            2.0 * tok * 3.0 * d * d
        };
        3.0 * fwd - skipped
    }
}

/// 16 batches of `batch` random transitions (states in [−2, 2), actions in [−1, 1) or
/// indices below `discrete`), gathered from an undelayed replay holding exactly them, as
/// the PyTorch references pre-sample theirs; `columns` as the learner declares them.
pub fn random_batches(
    obs: usize,
    act: usize,
    discrete: Option<usize>,
    batch: usize,
    columns: rl::replay::Columns,
) -> Vec<rl::replay::Batch> {
    use rand::{RngExt, SeedableRng};
    use rl::replay::{ActionCoding, Replay, ReplayConfig, Row, ViewLayout};
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(0);
    let mut replay = Replay::new(ReplayConfig {
        capacity: batch,
        state_dim: obs,
        action: match discrete {
            Some(n) => ActionCoding::Discrete { n },
            None => ActionCoding::Continuous { dim: act },
        },
        layout: ViewLayout::Constant {
            obs_delay: 0,
            action_delay: 0,
        },
        n_step: 1,
        n_step_uniform: false,
        gamma: 0.99,
        columns,
        prioritized: None,
        seed: 0,
    });
    (0..16)
        .map(|_| {
            replay.begin_episode(Vec::new(), false);
            for _ in 0..batch {
                let mut normal = |n| {
                    (0..n)
                        .map(|_| rng.random_range(-2.0..2.0f32))
                        .collect::<Vec<_>>()
                };
                let (s, s2) = (normal(obs), normal(obs));
                let action = match discrete {
                    Some(n) => vec![rng.random_range(0..n) as f32],
                    None => (0..act).map(|_| rng.random_range(-1.0..1.0f32)).collect(),
                };
                replay.push(&Row {
                    state: &s,
                    action: &action,
                    reward: rng.random_range(-1.0..1.0),
                    next_state: &s2,
                    terminated: rng.random::<f64>() < 0.01,
                    truncated: false,
                    sampleable: true,
                    delays: [0; 3],
                    next_delays: [0; 3],
                    features: &[],
                    next_features: &[],
                });
            }
            replay.end_episode();
            replay.gather(&replay.slots_in_order())
        })
        .collect()
}
