//! SAC on Pendulum-v1 (algorithms.md §21's verified settings: hidden 128-128, learning starts
//! 5k, 20k steps) over the given seeds, printing every evaluation — the runs behind the SAC
//! learning test's threshold.
//!
//!     [SAC_HIDDEN=256,256] cargo run --release -p rl --example sac_seeds [-- 1 2 3 4 5]

use envs::EnvSpec;
use rl::sac::{SacConfig, sac_for};
use rl::trainer::{OffPolicyConfig, train};

fn main() {
    let seeds: Vec<u64> = std::env::args()
        .skip(1)
        .filter_map(|s| s.parse().ok())
        .collect();
    let seeds = if seeds.is_empty() {
        vec![1, 2, 3, 4, 5]
    } else {
        seeds
    };
    let spec = EnvSpec::parse("pendulum").unwrap();
    for seed in seeds {
        let t = std::time::Instant::now();
        let cfg = OffPolicyConfig {
            total_steps: 20_000,
            learning_starts: 5_000,
            train_freq: 1,
            buffer_size: 100_000,
            eval_every: 5_000,
            seed,
            ..Default::default()
        };
        let hidden: Vec<usize> = std::env::var("SAC_HIDDEN")
            .ok()
            .map(|h| h.split(',').map(|v| v.parse().unwrap()).collect())
            .unwrap_or(vec![128, 128]);
        let mut agent = sac_for(
            &spec,
            SacConfig {
                hidden,
                ..Default::default()
            },
            seed,
        )
        .unwrap();
        let evals = train(&spec, &mut agent, &cfg).unwrap();
        let curve: Vec<String> = evals.iter().map(|e| format!("{:.0}", e.mean)).collect();
        println!(
            "pendulum seed {seed}: final mean {:.1} ({:.1} s, alpha {:.3})  curve {}",
            evals.last().unwrap().mean,
            t.elapsed().as_secs_f64(),
            agent.alpha(),
            curve.join(" ")
        );
    }
}
