//! "Sequential state" sampling (Kumar 2020, the IB thesis's Tables 4.17/4.18):
//! `Replay::sample_sequences` and DQN's `agent.sequential = k`.

use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rl::replay::{ActionCoding, Columns, Replay, ReplayConfig, Row, ViewLayout};
use rl::run::RunConfig;

const K: usize = 3;

/// Episodes of 5, 2 and 7 rows (ended) and an open one of 4 rows, in a ring of 16 that has
/// overwritten the first episode's first 2 rows; row j of episode e has state 100e + j. With
/// 2-step returns the open episode's newest row is not yet available.
fn replay() -> Replay {
    let mut r = Replay::new(ReplayConfig {
        capacity: 16,
        state_dim: 1,
        action: ActionCoding::Discrete { n: 2 },
        layout: ViewLayout::Constant {
            obs_delay: 0,
            action_delay: 0,
        },
        n_step: 2,
        n_step_uniform: false,
        gamma: 0.9,
        columns: Columns {
            view: true,
            state: true,
            ..Columns::default()
        },
        prioritized: None,
        seed: 0,
    });
    for (e, rows) in [5, 2, 7, 4].into_iter().enumerate() {
        r.begin_episode(Vec::new(), false);
        for j in 0..rows {
            let (s, next) = ([(100 * e + j) as f32], [(100 * e + j + 1) as f32]);
            let last = j + 1 == rows;
            r.push(&Row {
                state: &s,
                action: &[(j % 2) as f32],
                reward: 1.0,
                next_state: &next,
                terminated: last,
                truncated: false,
                sampleable: true,
                delays: [0; 3],
                next_delays: [0; 3],
                features: &[],
                next_features: &[],
            });
        }
        if e < 3 {
            r.end_episode();
        }
    }
    r
}

/// The available rows [first, last] of each episode, by state code.
const RUNS: [(usize, usize); 4] = [(2, 4), (100, 101), (200, 206), (300, 302)];

/// The batch's states split into its windows.
fn windows_of(states: &[f32]) -> Vec<Vec<usize>> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < states.len() {
        let v = states[i] as usize;
        let (first, last) = RUNS[v / 100];
        let len = K.min(last - first + 1);
        out.push(states[i..i + len].iter().map(|&s| s as usize).collect());
        i += len;
    }
    out
}

#[test]
fn windows_are_consecutive_rows_of_one_episode_inside_its_available_rows() {
    let mut r = replay();
    assert_eq!(r.len(), 16);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(7);
    let mut starts = std::collections::BTreeSet::new();
    for _ in 0..50 {
        let b = r.sample_sequences(8, K, &mut rng);
        let states = b.state().data().to_vec();
        let windows = windows_of(&states);
        assert_eq!(windows.len(), 8, "{states:?}");
        for w in &windows {
            let (first, last) = RUNS[w[0] / 100];
            // consecutive rows of one episode, inside its available run: never the
            // overwritten rows 0, 1 of episode 0 nor the open episode's newest row 303
            for (i, &s) in w.iter().enumerate() {
                assert_eq!(s, w[0] + i, "{w:?} is not consecutive");
                assert!(
                    (first..=last).contains(&s),
                    "{w:?} leaves [{first}, {last}]"
                );
            }
            // only the 2-row episode gives a window shorter than k
            assert_eq!(w.len(), K.min(last - first + 1), "{w:?}");
            starts.insert(w[0]);
        }
        // the views are the states (no delay) and each row has its own 2-step return
        assert_eq!(b.view().data(), b.state().data());
        assert_eq!(b.len(), b.slots.len());
        for (i, &s) in states.iter().enumerate() {
            let s = s as usize;
            let ends = s == RUNS[s / 100].1 && s / 100 < 3;
            let want = if ends { 1.0 } else { 1.9 };
            assert!((b.rewards.data()[i] - want).abs() < 1e-6, "row {s}");
        }
    }
    // windows drawn near an episode's end are shifted back, never cut short: the 7-row
    // episode's windows start at 200..=204 only, and all of them occur
    let long: Vec<usize> = starts.iter().copied().filter(|s| s / 100 == 2).collect();
    assert_eq!(long, vec![200, 201, 202, 203, 204]);
    assert!(starts.contains(&100) && !starts.contains(&101));
    assert!(starts.contains(&2) && !starts.contains(&3));
    assert!(starts.contains(&300) && !starts.contains(&301));
}

#[test]
fn the_same_seed_draws_the_same_windows() {
    let draw = |seed: u64| {
        let mut r = replay();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let b = r.sample_sequences(5, K, &mut rng);
        (b.state().data().to_vec(), b.slots)
    };
    assert_eq!(draw(3), draw(3));
    assert_ne!(draw(3), draw(4));
    // k = 1 is one-row windows: as many samples as windows
    let mut r = replay();
    let b = r.sample_sequences(5, 1, &mut Xoshiro256PlusPlus::seed_from_u64(3));
    assert_eq!(b.len(), 5);
}

/// DQN with `sequential = 3` trains through the registry (a tiny CartPole run), and the
/// thesis's other keys (`hidden = []`, SGD with momentum) combine with it.
#[test]
fn dqn_with_sequential_sampling_trains() {
    let mut cfg = RunConfig::preset("ddqn", "cartpole").unwrap();
    cfg.set_trainer("total_steps", 600);
    cfg.set_trainer("random_steps", 200);
    cfg.set_trainer("update_after", 200);
    cfg.set_trainer("eval_every", 600);
    cfg.set_trainer("eval_episodes", 1);
    cfg.set_agent("sequential", 3);
    cfg.set_agent("batch_size", 8);
    cfg.set_agent("hidden", toml::Value::Array(vec![]));
    let sgd: toml::Table = toml::from_str(
        r#"kind = "sgd"
momentum = 0.9"#,
    )
    .unwrap();
    cfg.set_agent("optimizer", toml::Value::Table(sgd));
    cfg.resolve().unwrap();
    let mut run = cfg.build().unwrap();
    run.run_until(600, &mut |_, _| Ok(())).unwrap();
    assert_eq!(run.clock().step, 600);
    let e = run.evaluations().last().unwrap();
    assert!(e.mean.is_finite() && e.mean > 0.0, "{e:?}");
}

/// Prioritised replay with sequential sampling is refused when the run config resolves.
#[test]
fn per_with_sequential_sampling_is_refused() {
    for algo in ["dqn", "ddqn", "a-dqn"] {
        let mut cfg = RunConfig::preset(algo, "cartpole").unwrap();
        cfg.set_agent("sequential", 2);
        cfg.set_trainer("per", toml::Value::Table(toml::Table::new()));
        let err = cfg.resolve().expect_err("must refuse").to_string();
        assert!(
            err.contains("agent.sequential") && err.contains("trainer.per"),
            "{algo}: {err}"
        );
    }
    // the thesis's preset takes the three keys
    let mut cfg = RunConfig::preset("ddqn", "ib:setpoint=100,actions=discrete").unwrap();
    cfg.set_agent("sequential", 4);
    cfg.set_agent("hidden", toml::Value::Array(vec![]));
    cfg.resolve().unwrap();
    cfg.build().unwrap();
    // either alone is fine
    let mut cfg = RunConfig::preset("dqn", "cartpole").unwrap();
    cfg.set_agent("sequential", 2);
    cfg.resolve().unwrap();
    let mut cfg = RunConfig::preset("dqn", "cartpole").unwrap();
    cfg.set_trainer("per", toml::Value::Table(toml::Table::new()));
    cfg.resolve().unwrap();
}

/// DQN's update with `sequential = k` learns on `Replay::sample_sequences(batch_size, k)`,
/// and with k = 1 on `Replay::sample(batch_size)`, from the same RNG stream.
#[test]
fn dqn_update_samples_windows_when_sequential() {
    use rl::algorithms::dqn::{Dqn, DqnConfig};
    use rl::learner::{Clock, OffPolicyLearner, UpdateContext};
    let ctx = UpdateContext {
        clock: Clock::default(),
        update: 0,
    };
    for k in [1, 3] {
        let cfg = DqnConfig {
            hidden: vec![8],
            batch_size: 4,
            sequential: k,
            ..Default::default()
        };
        let new = || Dqn::new(1, 2, cfg.clone(), &mut Xoshiro256PlusPlus::seed_from_u64(1));
        let (mut a, mut b) = (new(), new());
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        a.update(&mut replay(), ctx, &mut rng);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let mut r = replay();
        let batch = if k == 1 {
            r.sample(4, &mut rng)
        } else {
            r.sample_sequences(4, k, &mut rng)
        };
        assert_eq!(batch.len() > 4, k > 1);
        b.learn(&batch);
        assert_eq!(
            a.metrics(Clock::default()),
            b.metrics(Clock::default()),
            "k={k}"
        );
        assert_eq!(a.q.q_values(batch.view()), b.q.q_values(batch.view()));
    }
}
