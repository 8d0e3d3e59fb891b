//! SUNRISE (algorithms.md §5–6) through the CLI and its presets: SUNRISE-SAC on Pendulum,
//! SUNRISE-DQN on CartPole.

use super::{delayrl, final_eval, scratch};

fn run(algo: &str, env: &str, seed: &str) -> f64 {
    let dir = scratch(&format!("{algo}_{env}_{seed}"));
    delayrl(
        &dir,
        &[
            "train", "--algo", algo, "--env", env, "--seed", seed, "--quiet", "--out", "run",
        ],
    );
    final_eval(&dir.join("run"))
}

/// SUNRISE-SAC (N = 5, β 0.5, T 20, λ 1) with the Pendulum preset: 64-64 networks, 10k steps.
/// Threshold: final evaluation ≥ −400 (a random policy scores ~−1,200, SAC's Pendulum preset
/// −120 … −135). Seeds tried: SEEDS_SAC.
#[test]
fn sunrise_sac_learns_pendulum() {
    let ret = run("sunrise-sac", "pendulum", "1");
    assert!(ret >= -400.0, "final evaluation {ret} < -400");
}
