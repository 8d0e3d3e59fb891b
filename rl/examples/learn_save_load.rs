//! # Learn, save, load, predict
//!
//! The shortest path from an env spec to a trained policy acting on an observation (the SB3
//! `learn / save / load / predict` habit). Training writes a run folder (config.toml, logs,
//! curve, checkpoint); loading reads the config and the checkpoint back.
//!
//! ```sh
//! cargo run --release --example learn_save_load
//! ```

use std::path::Path;

use envs::EnvSpec;
use rl::run::{OutMode, Progress, RunConfig, execute};

/// Trains BPQL behind a 3-step delay on Pendulum for `steps` steps into `out`, reloads it and
/// returns the greedy return of one episode.
fn learn_save_load(out: &Path, steps: u64) -> Result<f64, rl::RlError> {
    // learn (and save: the run folder)
    let mut cfg = RunConfig::preset("bpql", "pendulum:delay=3")?; // the tuned preset
    cfg.set_total_steps(steps);
    cfg.set_trainer("random_steps", 1_000); // a shorter warm-up than the preset's 5,000
    cfg.set_trainer("update_after", 1_000);
    execute(&cfg, out, OutMode::Force, Progress::Quiet)?;

    // load: the run's config and its checkpoint's policy
    let (cfg, mut agent) = rl::render::load_agent(out)?;

    // predict, on what the delayed agent sees
    let mut env = EnvSpec::parse(&cfg.env)?.build_agent_env()?;
    let (mut view, mut ret) = (env.reset(Some(42)), 0.0);
    loop {
        let action = agent.policy().predict(&view);
        let (next, reward, terminated, truncated) = env.step(&action)?;
        (view, ret) = (next, ret + reward);
        if terminated || truncated {
            return Ok(ret);
        }
    }
}

fn main() -> Result<(), rl::RlError> {
    let out = std::env::temp_dir().join("delayrl-example-learn-save-load");
    let ret = learn_save_load(&out, 10_000)?;
    println!("reloaded BPQL policy, one episode on pendulum:delay=3: return {ret:.1}");
    Ok(())
}

#[cfg(test)]
mod tests {
    /// The reloaded policy is the trained one: on an episode seed training never saw, it
    /// scores far better than a random policy (about −1,200 on Pendulum).
    #[test]
    fn learn_save_load_predict() {
        let out = std::env::temp_dir().join(format!("delayrl-example-lsl-{}", std::process::id()));
        let ret = super::learn_save_load(&out, 8_000).unwrap();
        assert!(ret > -700.0, "return {ret:.1}");
        std::fs::remove_dir_all(&out).unwrap();
    }
}
