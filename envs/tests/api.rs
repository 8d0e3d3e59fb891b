//! The Env API's behaviour: seeding, spaces, time limits, and clear errors for bad input.

use envs::core::EnvError;
use envs::{
    Acrobot, AcrobotConfig, Action, CartPole, CartPoleConfig, Env, Pendulum, PendulumConfig, Space,
};

fn all_envs() -> Vec<Box<dyn Env>> {
    vec![
        Box::new(Acrobot::new(AcrobotConfig::default()).unwrap()),
        Box::new(CartPole::new(CartPoleConfig::default())),
        Box::new(Pendulum::new(PendulumConfig::default()).unwrap()),
    ]
}

fn some_action(env: &dyn Env) -> Action {
    match env.action_space() {
        Space::Discrete(_) => Action::Discrete(0),
        Space::Box { low, .. } => Action::F32(vec![0.5; low.len()]),
    }
}

#[test]
fn reset_is_seeded_and_continues_its_stream() {
    for mut env in all_envs() {
        let a = env.reset(Some(7));
        let b = env.reset(Some(7));
        assert_eq!(a, b, "{}: same seed, same start", env.name());
        let c = env.reset(None);
        assert_ne!(a, c, "{}: reset(None) continues the stream", env.name());
        assert_ne!(
            env.reset(Some(8)),
            a,
            "{}: another seed, another start",
            env.name()
        );
    }
}

#[test]
fn initial_state_distributions() {
    let mut acro = Acrobot::new(AcrobotConfig::default()).unwrap();
    let mut cart = CartPole::new(CartPoleConfig::default());
    let mut pend = Pendulum::new(PendulumConfig::default()).unwrap();
    for seed in 0..200 {
        acro.reset(Some(seed));
        // Gymnasium keeps the reset state in f32
        assert!(
            acro.state()
                .iter()
                .all(|&v| v.abs() <= 0.1 && v == v as f32 as f64)
        );
        cart.reset(Some(seed));
        assert!(cart.state().iter().all(|&v| v.abs() <= 0.05));
        pend.reset(Some(seed));
        let s = pend.state();
        assert!(s[0].abs() <= std::f64::consts::PI && s[1].abs() <= 1.0);
    }
}

#[test]
fn time_limits_truncate() {
    for (mut env, limit) in [
        (
            Box::new(Acrobot::new(AcrobotConfig::default()).unwrap()) as Box<dyn Env>,
            500,
        ),
        (
            Box::new(Pendulum::new(PendulumConfig::default()).unwrap()),
            200,
        ),
    ] {
        env.reset(Some(0));
        let a = some_action(env.as_ref());
        let a = if env.name().starts_with("Acrobot") {
            Action::Discrete(1)
        } else {
            a
        };
        for t in 1..=limit {
            let s = env.step(&a).unwrap();
            assert_eq!(s.truncated, t == limit, "{}: step {t}", env.name());
            assert!(!s.terminated);
        }
        assert_eq!(
            env.step(&a).unwrap_err(),
            EnvError::NeedsReset {
                env: env.name().into()
            }
        );
    }
    // CartPole held upright by hand reaches its 500-step limit (set_state restarts the clock)
    let mut cart = CartPole::new(CartPoleConfig {
        max_episode_steps: Some(3),
        ..Default::default()
    });
    cart.set_state(&[0.0; 4]).unwrap();
    let flags: Vec<bool> = (0..3)
        .map(|i| cart.step(&Action::Discrete(i % 2)).unwrap().truncated)
        .collect();
    assert_eq!(flags, [false, false, true]);
}

#[test]
fn stepping_before_reset_or_after_termination_is_an_error() {
    for mut env in all_envs() {
        let a = some_action(env.as_ref());
        let err = env.step(&a).unwrap_err();
        assert_eq!(
            err.to_string(),
            format!(
                "{}: step called after the episode ended; call reset first",
                env.name()
            )
        );
    }
    let mut cart = CartPole::new(CartPoleConfig::default());
    cart.set_state(&[2.39, 5.0, 0.0, 0.0]).unwrap();
    assert!(cart.step(&Action::Discrete(1)).unwrap().terminated);
    assert!(matches!(
        cart.step(&Action::Discrete(1)),
        Err(EnvError::NeedsReset { .. })
    ));
    cart.reset(Some(1));
    assert!(cart.step(&Action::Discrete(1)).is_ok());
}

#[test]
fn bad_actions_are_clear_errors_and_change_nothing() {
    let mut pend = Pendulum::new(PendulumConfig::default()).unwrap();
    pend.reset(Some(0));
    let before = pend.state();
    let cases: Vec<(Action, &str)> = vec![
        (
            Action::F32(vec![f32::NAN]),
            "Pendulum-v1: invalid action: component 0 is NaN (must be finite)",
        ),
        (
            Action::F64(vec![f64::INFINITY]),
            "Pendulum-v1: invalid action: component 0 is inf (must be finite)",
        ),
        (
            Action::F32(vec![0.1, 0.2]),
            "Pendulum-v1: invalid action: expected 1 values, got 2 ([0.1, 0.2] (f32))",
        ),
        (
            Action::Discrete(1),
            "Pendulum-v1: invalid action: expected 1 continuous values, got the discrete action 1",
        ),
    ];
    for (a, msg) in cases {
        assert_eq!(pend.step(&a).unwrap_err().to_string(), msg);
    }
    assert_eq!(
        pend.state(),
        before,
        "a rejected action must not move the env"
    );
    let mut acro = Acrobot::new(AcrobotConfig::default()).unwrap();
    acro.reset(Some(0));
    assert_eq!(
        acro.step(&Action::Discrete(3)).unwrap_err().to_string(),
        "Acrobot-v1: invalid action: index 3 out of range 0..3"
    );
    assert!(
        acro.step(&Action::F32(vec![1.0]))
            .unwrap_err()
            .to_string()
            .contains("expected a discrete action in 0..3")
    );
    assert!(
        acro.set_state(&[0.0; 3])
            .unwrap_err()
            .to_string()
            .contains("expected 4 values, got 3")
    );
    assert!(acro.set_state(&[0.0, f64::NAN, 0.0, 0.0]).is_err());
}

#[test]
fn pendulum_clips_finite_out_of_range_torques_like_gymnasium() {
    let mut a = Pendulum::new(PendulumConfig::default()).unwrap();
    let mut b = Pendulum::new(PendulumConfig::default()).unwrap();
    for (big, edge) in [(5.0f32, 2.0f32), (-100.0, -2.0)] {
        a.set_state(&[0.3, -0.2]).unwrap();
        b.set_state(&[0.3, -0.2]).unwrap();
        let (sa, sb) = (
            a.step(&Action::F32(vec![big])).unwrap(),
            b.step(&Action::F32(vec![edge])).unwrap(),
        );
        assert_eq!((sa, a.state()), (sb, b.state()));
    }
}

#[test]
fn acrobot_torque_noise_is_seeded_and_changes_the_dynamics() {
    let run = |noise: f64, seed: u64| {
        let mut env = Acrobot::new(AcrobotConfig {
            torque_noise_max: noise,
            ..Default::default()
        })
        .unwrap();
        env.reset(Some(seed));
        for t in 0..50 {
            env.step(&Action::Discrete(t % 3)).unwrap();
        }
        env.state()
    };
    assert_eq!(run(0.2, 3), run(0.2, 3));
    assert_ne!(run(0.2, 3), run(0.0, 3));
    assert!(
        Acrobot::new(AcrobotConfig {
            torque_noise_max: -1.0,
            ..Default::default()
        })
        .is_err()
    );
}

#[test]
fn spaces() {
    let acro = Acrobot::new(AcrobotConfig::default()).unwrap();
    assert_eq!(acro.action_space(), Space::Discrete(3));
    assert_eq!(acro.observation_space().dim(), 6);
    let cart = CartPole::new(CartPoleConfig::default());
    assert_eq!(cart.action_space().n(), Some(2));
    let pend = Pendulum::new(PendulumConfig::default()).unwrap();
    assert_eq!(
        pend.action_space(),
        Space::Box {
            low: vec![-2.0],
            high: vec![2.0]
        }
    );
    assert_eq!(pend.max_episode_steps(), Some(200));
}

#[test]
fn env_specs_parse_build_and_reject_bad_options() {
    use envs::{EnvSpec, StartPolicy, VecEnv};
    let s = EnvSpec::parse("acrobot:variant=nips,delay=5,start=noop").unwrap();
    assert_eq!(
        (s.delay.obs_delay, s.delay.start),
        (5, StartPolicy::NoOpWarmup)
    );
    assert_eq!(s.build_env().unwrap().name(), "Acrobot-v1 (nips)");
    assert_eq!(s.build_delayed().unwrap().augmented_dim(), 6 + 5 * 3);
    assert_eq!(
        EnvSpec::parse("pendulum:max_steps=7")
            .unwrap()
            .build_env()
            .unwrap()
            .max_episode_steps(),
        Some(7)
    );
    assert_eq!(
        EnvSpec::parse("lqr:system=random,n=5,m=3")
            .unwrap()
            .build_env()
            .unwrap()
            .observation_space()
            .dim(),
        5
    );
    let err = |spec: &str| {
        EnvSpec::parse(spec)
            .and_then(|s| s.build_env().map(|_| ()))
            .unwrap_err()
            .to_string()
    };
    assert!(err("walker").contains("unknown environment `walker` (known: acrobot"));
    assert!(err("cartpole:colour=red").contains("unknown option `colour` for cartpole (options: integrator, sutton_barto, max_steps, delay, action_delay, start, stochastic, obs_min, obs_sup, act_min, act_sup, random_action, stack)"));
    assert!(err("pendulum:delay=x").contains("option delay: `x` is not a whole number"));
    assert!(err("acrobot:variant=weird").contains("option variant: `weird` is not book or nips"));
    assert!(err("cartpole:max_steps").contains("is not key=value"));
    // the vectorised form: per-copy seeds, same results sequential or parallel
    let make = |_| EnvSpec::parse("cartpole").unwrap().build_env().unwrap();
    let (mut a, mut b) = (VecEnv::new(16, make), VecEnv::new(16, make).sequential());
    assert_eq!(a.reset(3), b.reset(3));
    let actions: Vec<Action> = (0..16).map(|i| Action::Discrete(i % 2)).collect();
    for _ in 0..60 {
        assert_eq!(a.step(&actions).unwrap(), b.step(&actions).unwrap());
    }
    assert!(a.step(&actions[..3]).is_err());
}

#[test]
fn monotone_random_delays_from_a_spec() {
    use envs::EnvSpec;
    use envs::registry::AgentEnv;
    let spec =
        EnvSpec::parse("pendulum:stochastic=monotone,obs_min=1,obs_sup=4,act_sup=3").unwrap();
    let cfg = spec.random_delay.clone().unwrap();
    assert_eq!((cfg.obs_range, cfg.act_range), ((1, 4), (0, 3)));
    let mut env = spec.build_agent_env().unwrap();
    assert!(matches!(env, AgentEnv::Random(_)));
    let v = env.reset(Some(0));
    assert_eq!(v.actions.len(), 4 + 3 - 1);
    let (view, _, _, _) = env.step(&Action::F32(vec![0.5])).unwrap();
    assert!((1..4).contains(&view.delay));
    assert!(EnvSpec::parse("pendulum:stochastic=monotone,delay=2").is_err());
    assert!(matches!(
        EnvSpec::parse("pendulum:delay=2")
            .unwrap()
            .build_agent_env()
            .unwrap(),
        AgentEnv::Constant(_)
    ));
}

/// Every env of the catalogue keeps the Gymnasium-shaped contract (`envs::contract`), from
/// two seeds; the check itself fails on an env that breaks it (`contract.rs`'s own test).
#[test]
fn every_env_in_the_catalogue_keeps_the_contract() {
    for info in envs::catalogue() {
        let spec = envs::EnvSpec::parse(info.name).unwrap();
        for seed in [3, 11] {
            let report = envs::contract::check_contract(&|| spec.build_env(), seed).unwrap();
            assert!(report.passed(), "{report}");
        }
    }
}
