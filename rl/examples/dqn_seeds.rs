//! Runs DQN on CartPole (150k steps) or Double DQN on Acrobot (100k) over seeds 1–5 with the
//! defaults, printing every evaluation — the runs behind the learning tests' thresholds.
//! `decay` anneals the learning rate to 0 over the run.
//!
//!     cargo run --release -p rl --example dqn_seeds [-- cartpole|acrobot [decay]]

use envs::EnvSpec;
use rl::dqn::DqnConfig;
use rl::dqn::dqn_for;
use rl::trainer::{OffPolicyConfig, train};

fn main() {
    let which = std::env::args().nth(1).unwrap_or_else(|| "cartpole".into());
    for seed in 1..=5 {
        let t = std::time::Instant::now();
        let (spec, dqn, steps) = match which.as_str() {
            "acrobot" => (
                "acrobot",
                DqnConfig {
                    double: true,
                    ..Default::default()
                },
                100_000,
            ),
            _ => ("cartpole", DqnConfig::default(), 150_000),
        };
        let decay = std::env::args().nth(2).as_deref() == Some("decay");
        let cfg = OffPolicyConfig {
            total_steps: steps,
            seed,
            lr_final_fraction: if decay { 0.0 } else { 1.0 },
            ..Default::default()
        };
        let spec = EnvSpec::parse(spec).unwrap();
        let mut agent = dqn_for(&spec, dqn, seed).unwrap();
        let evals = train(&spec, &mut agent, &cfg).unwrap();
        let last = evals.last().unwrap();
        let curve: Vec<String> = evals.iter().map(|e| format!("{:.0}", e.mean)).collect();
        println!(
            "{which} seed {seed}: final mean {:.1} median {:.1} ({:.1} s)  curve {}",
            last.mean,
            last.median,
            t.elapsed().as_secs_f64(),
            curve.join(" ")
        );
    }
}
