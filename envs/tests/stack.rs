//! `stack=k` (envs::stack::FrameStack): the stacked observations against an unwrapped run of
//! the same env, seed and actions; the contract with and without the delay layer; the errors.

use envs::core::EnvError;
use envs::registry::{EnvInfo, register_env};
use envs::{Action, Env, EnvSpec, FrameStack, Space, Step};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

fn build(spec: &str) -> Box<dyn Env> {
    EnvSpec::parse(spec).unwrap().build_env().unwrap()
}

fn err(spec: &str) -> String {
    match EnvSpec::parse(spec).and_then(|s| s.build_env()) {
        Ok(e) => panic!("{spec} built {}", e.name()),
        Err(e) => e.to_string(),
    }
}

/// The documented stack at step t of `history` (o_0, o_1, …): o_{t−k+1}, …, o_t, oldest
/// first, indices below 0 padded with the reset observation o_0.
fn expected_stack(history: &[Vec<f32>], t: usize, k: usize) -> Vec<f32> {
    (0..k)
        .flat_map(|j| history[(t + 1 + j).saturating_sub(k)].clone())
        .collect()
}

/// Every stacked observation of a whole episode (and of the next one, reset without a seed)
/// is exactly the last k unwrapped observations, reset-padded; rewards and flags are the
/// unwrapped env's.
#[test]
fn stacked_observations_are_the_last_k_unwrapped_ones() {
    for (base, k) in [
        ("pendulum", 3),
        ("pendulum", 2),
        ("ib:setpoint=100,actions=discrete", 3),
        ("ib:setpoint=100,actions=discrete,random_action=0.3", 4),
    ] {
        let sep = if base.contains(':') { ',' } else { ':' };
        let mut plain = build(base);
        let mut stacked = build(&format!("{base}{sep}stack={k}"));
        assert_eq!(stacked.name(), format!("{} (stack {k})", plain.name()));
        assert_eq!(stacked.action_space(), plain.action_space());
        assert_eq!(stacked.max_episode_steps(), plain.max_episode_steps());
        assert_eq!(stacked.noop_action(), plain.noop_action());
        let Space::Box { low, high } = plain.observation_space() else {
            unreachable!()
        };
        assert_eq!(
            stacked.observation_space(),
            Space::Box {
                low: low.repeat(k),
                high: high.repeat(k)
            }
        );
        let space = plain.action_space();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
        for (episode, seed) in [Some(5), None].into_iter().enumerate() {
            let mut history = vec![plain.reset(seed)];
            let first = stacked.reset(seed);
            assert_eq!(first, history[0].repeat(k), "{base}: reset padding");
            assert_eq!(first, expected_stack(&history, 0, k));
            for t in 1.. {
                let a = space.sample(&mut rng);
                let p = plain.step(&a).unwrap();
                let s = stacked.step(&a).unwrap();
                history.push(p.obs.clone());
                assert_eq!(
                    s.obs,
                    expected_stack(&history, t, k),
                    "{base} stack={k}, episode {episode}, step {t}"
                );
                assert_eq!(
                    (s.reward, s.terminated, s.truncated),
                    (p.reward, p.terminated, p.truncated)
                );
                if p.terminated || p.truncated {
                    assert!(
                        t >= k,
                        "{base}: the episode is long enough to fill the stack"
                    );
                    break;
                }
            }
        }
    }
}

#[test]
fn stack_one_is_the_plain_env_and_the_default() {
    assert_eq!(EnvSpec::parse("pendulum").unwrap().stack, 1);
    assert_eq!(EnvSpec::parse("pendulum:stack=4").unwrap().stack, 4);
    let one = build("pendulum:stack=1");
    assert_eq!(one.name(), "Pendulum-v1");
    assert_eq!(
        one.observation_space(),
        build("pendulum").observation_space()
    );
}

/// The contract holds on stacked envs, every env of the catalogue among them (the contract
/// runs on `build_env`, the undelayed env; the delayed view is pinned in the next test).
#[test]
fn stacked_envs_keep_the_contract() {
    let catalogue: Vec<String> = envs::catalogue()
        .into_iter()
        .filter(|i| i.name != COUNTER) // registered by another test of this binary
        .map(|i| format!("{}:stack=3", i.name))
        .collect();
    let others = [
        "pendulum:stack=2",
        "pendulum:stack=3,delay=2",
        "ib:setpoint=100,actions=discrete,stack=3",
        "adrl-toy:kind=stochastic,stack=4",
    ];
    for spec in catalogue.iter().map(String::as_str).chain(others) {
        let spec = EnvSpec::parse(spec).unwrap();
        for seed in [3, 11] {
            let report = envs::contract::check_contract(&|| spec.build_env(), seed).unwrap();
            assert!(report.env.ends_with(")") && report.env.contains("(stack "));
            assert!(report.passed(), "{report}");
        }
    }
}

/// `random_action=p` keeps the contract too, alone and under the stack: an invalid action is
/// an error even on the steps where it would have been replaced by a random one.
#[test]
fn random_action_envs_refuse_invalid_actions() {
    for spec in [
        "acrobot:random_action=0.9",
        "pendulum:random_action=1",
        "ib:setpoint=100,actions=discrete,random_action=0.5,stack=2",
    ] {
        let spec = EnvSpec::parse(spec).unwrap();
        let report = envs::contract::check_contract(&|| spec.build_env(), 5).unwrap();
        assert!(report.passed(), "{report}");
    }
}

/// With `delay=2,stack=3` the observation in the agent's view at decision t is the stack the
/// undelayed stacked env produced at step t − 2 (its reset stack before any has arrived).
#[test]
fn a_delayed_agent_sees_a_stack_of_delayed_observations() {
    let d = 2;
    let spec = EnvSpec::parse("pendulum:delay=2,stack=3").unwrap();
    assert_eq!((spec.delay.obs_delay, spec.stack), (d, 3));
    let mut agent = spec.build_delayed().unwrap();
    assert_eq!(agent.name(), "Pendulum-v1 (stack 3) (delay 2+0)");
    let mut stacked = build("pendulum:stack=3");
    let space = stacked.action_space();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let mut stacks = vec![stacked.reset(Some(9))];
    let mut view = agent.reset(Some(9));
    let mut stacked_over = false;
    for t in 0usize.. {
        assert_eq!(view.observed.len(), 9);
        assert_eq!(view.observed, stacks[t.saturating_sub(d)], "decision {t}");
        let a = space.sample(&mut rng);
        let step = agent.step(&a).unwrap();
        if !stacked_over {
            let s = stacked.step(&a).unwrap();
            stacked_over = s.terminated || s.truncated;
            stacks.push(s.obs);
        }
        view = step.view;
        if step.terminated || step.truncated {
            // the truncation at env step 200 reaches the agent at decision 200 + Δ
            assert_eq!((t + 1, stacks.len()), (200 + d, 201));
            assert_eq!(view.observed, stacks[200]);
            break;
        }
    }
    // random delays too: the stack is what the agent observes
    let mut random = EnvSpec::parse("pendulum:stochastic=monotone,obs_sup=3,stack=3")
        .unwrap()
        .build_agent_env()
        .unwrap();
    assert_eq!(random.reset(Some(0)).observed.len(), 9);
}

/// The state holds the stack: a fresh instance set to it continues exactly as the original.
#[test]
fn state_makes_set_state_markov_and_wrong_lengths_are_errors() {
    let mut a = build("pendulum:stack=3");
    let mut b = build("pendulum:stack=3");
    a.reset(Some(2));
    let push = Action::F32(vec![1.5]);
    for _ in 0..4 {
        a.step(&push).unwrap();
    }
    let state = a.state();
    assert_eq!(state.len(), 2 + 3 * 3, "(θ, θ̇) and the stack");
    b.set_state(&state).unwrap();
    assert_eq!(b.state(), state);
    for t in 0..10 {
        let act = Action::F32(vec![(t as f32 - 5.0) / 3.0]);
        assert_eq!(a.step(&act).unwrap(), b.step(&act).unwrap());
    }
    let short = b.set_state(&[0.0; 5]).unwrap_err().to_string();
    assert!(
        short.contains("Pendulum-v1 (stack 3): invalid state: expected at least 9 values, got 5"),
        "{short}"
    );
    let long = b.set_state(&vec![0.0; state.len() + 1]).unwrap_err();
    let long = long.to_string();
    assert!(
        long.starts_with("Pendulum-v1 (stack 3): invalid state: inner state: Pendulum-v1:")
            && long.contains("the inner state followed by the 3×3 stacked observations"),
        "{long}"
    );
    let before = b.state();
    let mut nan = state.clone();
    nan[5] = f64::NAN;
    assert!(b.set_state(&nan).is_err());
    assert_eq!(b.state(), before, "a refused state changes nothing");
    // a refused action changes nothing either
    assert!(b.step(&Action::F32(vec![f32::NAN])).is_err());
    assert_eq!(b.state(), before);
}

/// The registry name of [`Counter`].
const COUNTER: &str = "discrete-obs-counter";

/// An env observing a discrete space (none of the catalogue does).
struct Counter {
    n: usize,
}

impl Env for Counter {
    fn name(&self) -> &str {
        "Counter"
    }
    fn observation_space(&self) -> Space {
        Space::Discrete(4)
    }
    fn action_space(&self) -> Space {
        Space::Discrete(2)
    }
    fn reset(&mut self, _seed: Option<u64>) -> Vec<f32> {
        self.n = 0;
        vec![0.0]
    }
    fn step(&mut self, _action: &Action) -> Result<Step, EnvError> {
        self.n = (self.n + 1) % 4;
        Ok(Step {
            obs: vec![self.n as f32],
            reward: 0.0,
            terminated: false,
            truncated: false,
        })
    }
    fn state(&self) -> Vec<f64> {
        vec![self.n as f64]
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        self.n = state[0] as usize;
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(10)
    }
}

#[test]
fn bad_stacks_are_one_line_errors() {
    for (spec, value) in [
        ("pendulum:stack=0", "0"),
        ("pendulum:stack=x", "x"),
        ("pendulum:stack=-1", "-1"),
        ("pendulum:stack=2.5", "2.5"),
    ] {
        let e = err(spec);
        assert_eq!(
            e,
            format!("{spec}: option stack: `{value}` is not a whole number >= 1")
        );
        assert!(!e.contains('\n'));
    }
    let e = FrameStack::new(build("pendulum"), 0)
        .err()
        .unwrap()
        .to_string();
    assert!(e.starts_with("Pendulum-v1: stack = 0"), "{e}");

    register_env(
        EnvInfo {
            name: COUNTER,
            summary: "counts 0..4 (test)",
            options: vec![],
        },
        |_| Ok(Box::new(Counter { n: 0 })),
    )
    .unwrap();
    let e = err(&format!("{COUNTER}:stack=2"));
    assert_eq!(
        e,
        "Counter: stack needs a Box observation space; the observation space is Discrete(4)"
    );
    assert!(build(&format!("{COUNTER}:stack=1")).name() == "Counter");
    let e = FrameStack::new(Box::new(Counter { n: 0 }), 3)
        .err()
        .unwrap();
    assert!(matches!(e, EnvError::InvalidConfig { .. }), "{e:?}");
}
