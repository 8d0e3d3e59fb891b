//! The off-policy loop's evaluation protocol.

use rl::learner::{Learner, eval_seed};
use rl::trainer::agent_dims;

#[test]
fn evaluation_episodes_of_different_training_seeds_do_not_overlap() {
    // episode i of training seed s is evaluated from env seed eval_seed(s) + i
    let episodes = 100u64;
    let ranges: Vec<(u64, u64)> = (0..50u64)
        .map(|s| (eval_seed(s), eval_seed(s).wrapping_add(episodes)))
        .collect();
    for (i, a) in ranges.iter().enumerate() {
        for b in &ranges[i + 1..] {
            assert!(
                a.1 <= b.0 || b.1 <= a.0,
                "evaluation seed ranges {a:?} and {b:?} overlap"
            );
        }
    }
    assert_eq!(eval_seed(7), eval_seed(7), "deterministic");
}

/// Runs `dqn` on `spec` to `cfg.total_steps` once whole and once interrupted at `stop`
/// (checkpointed, rebuilt from scratch and restored), and asserts that both end bit for bit
/// the same: evaluations, clock, networks, optimiser state, replay and loop state. Returns
/// the folder holding the interrupted run's checkpoint (`ck`).
fn assert_resume_is_bit_exact(
    name: &str,
    spec: &str,
    cfg: &rl::trainer::OffPolicyConfig,
    dqn: &rl::algorithms::dqn::DqnConfig,
    stop: u64,
    check_mid_episode: bool,
) -> std::path::PathBuf {
    use rl::algorithms::dqn::Dqn;
    use rl::trainer::Trainer;

    let spec = envs::EnvSpec::parse(spec).unwrap();
    let total = cfg.total_steps;
    let dims = agent_dims(&spec).unwrap();
    let agent = || Dqn::for_env(&dims, dqn.clone(), cfg.seed).unwrap();
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = std::fs::remove_dir_all(&dir);
    let (whole_dir, ck_dir, parts_dir) = (dir.join("whole"), dir.join("ck"), dir.join("parts"));
    for d in [&whole_dir, &ck_dir, &parts_dir] {
        std::fs::create_dir_all(d).unwrap();
    }

    let mut whole = Trainer::new(&spec, agent(), cfg).unwrap();
    whole.run_until(total, &mut |_, _| Ok(())).unwrap();
    whole.save_checkpoint(&whole_dir).unwrap();

    let mut first = Trainer::new(&spec, agent(), cfg).unwrap();
    first.run_until(stop, &mut |_, _| Ok(())).unwrap();
    if check_mid_episode {
        // Acrobot episodes are long: the checkpoint falls mid-episode
        assert!(first.clock().episode < 4, "{:?}", first.clock());
    }
    first.save_checkpoint(&ck_dir).unwrap();
    drop(first);
    let mut resumed = Trainer::new(&spec, agent(), cfg).unwrap();
    resumed.restore(&ck_dir).unwrap();
    assert_eq!(resumed.clock().step, stop);
    resumed.run_until(total, &mut |_, _| Ok(())).unwrap();
    resumed.save_checkpoint(&parts_dir).unwrap();

    assert_eq!(whole.evaluations(), resumed.evaluations());
    assert_eq!(whole.clock(), resumed.clock());
    for f in [
        "agent/q.json",
        "agent/q_target.json",
        "agent/q_opt.json",
        "replay.bin",
        "trainer.json",
    ] {
        assert!(
            std::fs::read(whole_dir.join(f)).unwrap() == std::fs::read(parts_dir.join(f)).unwrap(),
            "{f} differs after resume"
        );
    }
    ck_dir
}

/// An interrupted run (stopped at 2k of 4k steps, checkpointed, rebuilt from scratch and
/// restored) equals the uninterrupted one bit for bit, with every stateful option on:
/// prioritised replay (β annealed over the run), a decaying learning rate, 3-step returns,
/// per-episode ε and target copies, Double DQN, and a delayed env stopped mid-episode.
#[test]
fn interrupted_run_resumes_bit_exactly_with_per_nstep_and_schedules() {
    use rl::algorithms::dqn::DqnConfig;
    use rl::common::q::{Epsilon, TargetUpdate};
    use rl::trainer::{OffPolicyConfig, PerConfig};

    let cfg = OffPolicyConfig {
        total_steps: 4_000,
        random_steps: 500,
        update_after: 500,
        train_freq: 2,
        updates_per_step: 2,
        buffer_size: 3_000,
        n_step: 3,
        per: Some(PerConfig::default()),
        eval_every: 1_000,
        eval_episodes: 2,
        seed: 9,
        lr_final_fraction: 0.1,
        ..Default::default()
    };
    let dqn = DqnConfig {
        hidden: vec![32],
        batch_size: 32,
        double: true,
        epsilon: Epsilon::PerEpisode {
            start: 1.0,
            end: 0.05,
            decay: 0.5,
        },
        target: TargetUpdate::HardEpisodes { period: 2 },
        ..Default::default()
    };
    assert_resume_is_bit_exact("trainer_resume", "acrobot:delay=2", &cfg, &dqn, 2_000, true);
}

/// The same with DQN's SGD-with-momentum optimiser (the IB thesis's) and a decaying
/// learning rate: its momentum buffers survive the checkpoint bit for bit. A checkpoint of
/// the SGD run loaded into an Adam-configured DQN is refused with a message naming both.
#[test]
fn interrupted_run_resumes_bit_exactly_with_sgd_momentum() {
    use rl::algorithms::dqn::{Dqn, DqnConfig, DqnOptimizer};
    use rl::learner::OffPolicyLearner;
    use rl::trainer::OffPolicyConfig;

    let cfg = OffPolicyConfig {
        total_steps: 1_200,
        random_steps: 200,
        update_after: 200,
        train_freq: 2,
        buffer_size: 1_000,
        eval_every: 600,
        eval_episodes: 1,
        seed: 4,
        lr_final_fraction: 0.5,
        ..Default::default()
    };
    let dqn = DqnConfig {
        hidden: vec![16],
        batch_size: 16,
        lr: 1e-3,
        optimizer: DqnOptimizer::Sgd {
            momentum: 0.9,
            nesterov: false,
        },
        ..Default::default()
    };
    let ck = assert_resume_is_bit_exact("trainer_resume_sgd", "cartpole", &cfg, &dqn, 700, false);

    let dims = agent_dims(&envs::EnvSpec::parse("cartpole").unwrap()).unwrap();
    let mut adam = Dqn::for_env(
        &dims,
        DqnConfig {
            optimizer: DqnOptimizer::Adam,
            ..dqn
        },
        4,
    )
    .unwrap();
    let err = adam
        .load(&ck.join("agent"))
        .expect_err("must refuse")
        .to_string();
    assert!(
        err.contains("optimiser is sgd") && err.contains("adam"),
        "{err}"
    );
}

/// A checkpoint of another env is refused with a message, not loaded.
#[test]
fn restoring_a_checkpoint_of_another_env_is_refused() {
    use rl::algorithms::dqn::{Dqn, DqnConfig};
    use rl::trainer::{OffPolicyConfig, Trainer};
    let cfg = OffPolicyConfig {
        total_steps: 300,
        random_steps: 100,
        update_after: 100,
        eval_every: 300,
        eval_episodes: 1,
        ..Default::default()
    };
    let dir = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("trainer_other_env");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let make = |name: &str| {
        let spec = envs::EnvSpec::parse(name).unwrap();
        let dims = agent_dims(&spec).unwrap();
        let dqn = Dqn::for_env(&dims, DqnConfig::default(), 1).unwrap();
        Trainer::new(&spec, dqn, &cfg).unwrap()
    };
    let mut t = make("cartpole");
    t.run_until(300, &mut |_, _| Ok(())).unwrap();
    t.save_checkpoint(&dir).unwrap();
    let mut other = make("acrobot");
    let err = other.restore(&dir).expect_err("must refuse").to_string();
    assert!(
        err.contains("CartPole") && err.contains("state size 4") && err.contains("state size 6"),
        "{err}"
    );
}
