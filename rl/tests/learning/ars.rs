//! ARS (algorithms.md §7) through the CLI and its presets: V1-t on the LQR against the
//! Riccati optimum, V2-t on the hopper against the zero policy.

use envs::{Env, EnvSpec, Lqr, LqrConfig};
use rl::algorithms::ars::LinearPolicy;
use rl::learner::{Clock, evaluate_parallel};

use super::{delayrl, final_eval, scratch};

/// M (row-major |A| × |x|) from a run folder's checkpoint.
fn weights(dir: &std::path::Path) -> Vec<f64> {
    let text = std::fs::read_to_string(dir.join("checkpoint/ars.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["m"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m.as_f64().unwrap())
        .collect()
}

#[test]
fn ars_v1t_reaches_within_5_percent_of_the_riccati_optimal_cost_on_the_lqr() {
    // the preset: 3M steps (~3 s); the learned gain's exact average cost J(K), K = −M, from
    // the env's Lyapunov equation against J* = σ²·tr(P) (seeds 1-11: 0.3-4.1 % above J*)
    let env = Lqr::new(LqrConfig::dean()).unwrap();
    let j_star = env.solve().unwrap().average_cost;
    for seed in ["1", "2"] {
        let dir = scratch(&format!("ars_lqr_{seed}"));
        delayrl(
            &dir,
            &[
                "train", "--algo", "ars", "--env", "lqr", "--seed", seed, "--quiet", "--out", "run",
            ],
        );
        let run = dir.join("run");
        let m = weights(&run);
        let k: Vec<Vec<f64>> = m
            .chunks(3)
            .map(|row| row.iter().map(|v| -v).collect())
            .collect();
        let gap = env.average_cost_of_gain(&k) / j_star - 1.0;
        assert!(
            gap < 0.05,
            "seed {seed}: J(K) is {:.1} % above J*",
            100.0 * gap
        );
        // the summary records the optimum beside the (sampled) final evaluation
        let s: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap())
                .unwrap();
        let optimal = s["optimal_return"].as_f64().unwrap();
        assert_eq!(optimal, env.optimal_return().unwrap());
        let (mean, std) = (final_eval(&run), s["final_eval_std"].as_f64().unwrap());
        assert!(
            (mean - optimal).abs() < 0.1 * optimal.abs() + 3.0 * std / 10.0,
            "seed {seed}: final evaluation {mean} ± {std} vs the optimum {optimal}"
        );
    }
}

#[test]
fn ars_v2t_learns_the_hopper_far_beyond_the_zero_policy_in_200k_steps() {
    // seeds 1-10 of the preset at 200k steps: nine of ten above 1,300 (docs/learning.md);
    // ARS's spread across seeds is large (the paper's 100-seed study), so the assertion is
    // on two of three seeds
    let spec = EnvSpec::parse("hopper").unwrap();
    let dim = spec.build_env().unwrap().observation_space().dim();
    let zero = LinearPolicy {
        m: vec![0.0; 3 * dim],
        mean: vec![0.0; dim],
        inv_std: vec![1.0; dim],
        low: vec![-1.0; 3],
        high: vec![1.0; 3],
    };
    let zero = evaluate_parallel(&zero, &spec, 100, 1, Clock::default())
        .unwrap()
        .mean;
    let finals: Vec<f64> = ["1", "2", "3"]
        .iter()
        .map(|seed| {
            let dir = scratch(&format!("ars_hopper_{seed}"));
            delayrl(
                &dir,
                &[
                    "train", "--algo", "ars", "--env", "hopper", "--steps", "200000", "--seed",
                    seed, "--quiet", "--out", "run",
                ],
            );
            final_eval(&dir.join("run"))
        })
        .collect();
    let good = finals.iter().filter(|&&r| r > zero + 1000.0).count();
    assert!(
        good >= 2,
        "final evaluations {finals:?}: fewer than two seeds 1,000 above the zero policy's {zero:.0}"
    );
}
