//! SUNRISE (algorithms.md §5–6) through the CLI and its presets: SUNRISE-SAC on Pendulum,
//! SUNRISE-DQN on CartPole.

use std::process::Command;

use super::{final_eval, scratch};

/// One run on one rayon thread: the test binary already runs two tests side by side on CI's
/// two cores, and a run's bits do not depend on its thread count (rl/tests/sunrise.rs).
fn run(algo: &str, env: &str, seed: &str) -> f64 {
    let dir = scratch(&format!("{algo}_{env}_{seed}"));
    let o = Command::new(env!("CARGO_BIN_EXE_delayrl"))
        .current_dir(&dir)
        .env("RAYON_NUM_THREADS", "1")
        .args([
            "train", "--algo", algo, "--env", env, "--seed", seed, "--quiet", "--out", "run",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    final_eval(&dir.join("run"))
}

/// SUNRISE-SAC (N = 5, β 0.5, T 20, λ 1) with the Pendulum preset: 64-64 networks, 15k steps.
/// Threshold: final evaluation ≥ −400 (a random policy scores ~−1,200, SAC's Pendulum preset
/// −99 … −182 at 20k). Seeds 1–4: −187, −243, −114, −138.
#[test]
fn sunrise_sac_learns_pendulum() {
    let ret = run("sunrise-sac", "pendulum", "1");
    assert!(ret >= -400.0, "final evaluation {ret} < -400");
}

/// SUNRISE-DQN (N = 5 double / dueling / 3-step members on PER, β 0.5, T 20, λ 1) with the
/// CartPole preset: DQN's CartPole settings with 64-64 networks, 80k steps. Threshold: final
/// evaluation ≥ 300 (a random policy scores ~22; DQN's 150k-step preset ≥ 450 on 50 of 50
/// seeds). Seeds 1–6: 476, 451, 341, 500, 455, 464.
#[test]
fn sunrise_dqn_learns_cartpole() {
    let ret = run("sunrise-dqn", "cartpole", "1");
    assert!(ret >= 300.0, "final evaluation {ret} < 300");
}
