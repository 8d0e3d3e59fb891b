//! The Industrial Benchmark against the reference Python package: every recorded episode
//! replayed from its logged random draws (construction included), every state field after
//! every step within 1e-9 (in fact bit for bit); and, with our own generator, the statistics
//! of stats.json.

use envs::check::{EPISODE_TOL, check_file, check_ib};
use envs::industrial_benchmark::{IbActions, IbConfig, IbReward, IndustrialBenchmark};
use envs::{Action, Env, EnvSpec};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde_json::Value;

fn data(p: &str) -> String {
    format!("{}/tests/data/ib/{p}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn every_reference_episode_replays_from_its_draws() {
    let files = [
        ("gym_sp10_uniform_1000", 1000),
        ("gym_sp50_uniform_250", 250),
        ("gym_sp100_uniform_250", 250),
        ("gym_sp10_gaindown_250", 250),
        ("gym_sp100_shiftwave_250", 250),
        ("gym_sp50_discrete_300", 300),
        ("gym_sp70_target_200", 200),
        ("gym_sp100_wide_150", 150),
        ("ids_nonstationary_p85_400", 400),
    ];
    for (f, steps) in files {
        // construction and every step from the logged draws; every state field compared
        let r = check_file("ib", std::path::Path::new(&data(&format!("{f}.jsonl")))).unwrap();
        assert_eq!(r.rows, steps, "{f}");
        assert!(
            r.passed(),
            "{f}: {:?}",
            &r.failures[..r.failures.len().min(3)]
        );
        assert!(r.max_state_dev <= EPISODE_TOL, "{f}: {:e}", r.max_state_dev);
        assert_eq!(
            (r.max_state_dev, r.max_reward_dev),
            (0.0, 0.0),
            "{f}: bit-exact"
        );
    }
}

#[test]
fn a_diverging_replay_is_reported_not_a_crash() {
    let text = std::fs::read_to_string(data("gym_sp50_discrete_300.jsonl")).unwrap();
    let mut rows: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // drop step 5's consumption draw: the dynamics then ask for it and find the next step's draws
    let draws = rows[6]["draws"].as_array_mut().unwrap();
    draws.pop();
    let r = check_ib(&rows).unwrap();
    assert!(!r.passed());
    assert!(r.failures[0].contains("step 5"), "{:?}", r.failures);
}

#[test]
fn own_generator_matches_the_reference_statistics() {
    // stats.json: 100 episodes × 1000 steps per (setpoint, policy); each of our means must lie
    // within 3 standard errors (ours and theirs combined) of the reference mean.
    let stats: Value =
        serde_json::from_str(&std::fs::read_to_string(data("stats.json")).unwrap()).unwrap();
    let mut checked = 0;
    for cfg in stats["configs"].as_array().unwrap() {
        let setpoint = cfg["setpoint"].as_f64().unwrap();
        let policy = cfg["policy"].as_str().unwrap();
        let episodes = 100;
        let mut env = IndustrialBenchmark::new(IbConfig {
            setpoint,
            ..Default::default()
        })
        .unwrap();
        let mut act_rng = Xoshiro256PlusPlus::seed_from_u64(7);
        let mut returns = Vec::new();
        for ep in 0..episodes {
            env.reset(Some(50_000 + ep));
            let mut ret = 0.0;
            for _ in 0..1000 {
                let a = match policy {
                    "zero" => [0.0f32; 3],
                    _ => std::array::from_fn(|_| act_rng.random_range(-1.0..1.0f32)),
                };
                ret += env.step(&Action::F32(a.to_vec())).unwrap().reward;
            }
            returns.push(ret);
        }
        let n = returns.len() as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let sem = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
        let (ref_mean, ref_sem) = (
            cfg["return_mean"].as_f64().unwrap(),
            cfg["return_sem"].as_f64().unwrap(),
        );
        let tol = 3.0 * (sem * sem + ref_sem * ref_sem).sqrt();
        assert!(
            (mean - ref_mean).abs() <= tol,
            "setpoint {setpoint}, {policy}: mean {mean:.1} vs reference {ref_mean:.1} (3 SE = {tol:.1})"
        );
        checked += 1;
    }
    assert!(checked >= 2);
}

#[test]
fn env_api_actions_rewards_and_errors() {
    let mut env = IndustrialBenchmark::new(IbConfig {
        setpoint: 70.0,
        ..Default::default()
    })
    .unwrap();
    let obs = env.reset(Some(1));
    assert_eq!(&obs[..4], &[70.0, 50.0, 50.0, 50.0]);
    assert_eq!(env.state().len(), 22);
    // continuous deltas are clipped to [−1, 1], as the reference does
    let s = env.step(&Action::F32(vec![5.0, -5.0, 0.0])).unwrap();
    assert_eq!((s.obs[1], s.obs[2]), (51.0, 40.0));
    assert!(
        env.step(&Action::F32(vec![f32::NAN, 0.0, 0.0]))
            .unwrap_err()
            .to_string()
            .contains("component 0 is NaN")
    );
    assert!(env.step(&Action::F32(vec![0.0, 0.0])).is_err());
    // 1000-step episodes end by truncation, never termination
    let mut env = IndustrialBenchmark::new(IbConfig::default()).unwrap();
    env.reset(Some(2));
    let mut last = None;
    for _ in 0..1000 {
        last = Some(env.step(&Action::F32(vec![0.0; 3])).unwrap());
    }
    let last = last.unwrap();
    assert!(last.truncated && !last.terminated);
    // delta reward = difference of consecutive classic rewards
    let mk = |reward| {
        IndustrialBenchmark::new(IbConfig {
            reward,
            actions: IbActions::Discrete,
            ..Default::default()
        })
        .unwrap()
    };
    let (mut classic, mut delta) = (mk(IbReward::Classic), mk(IbReward::Delta));
    let r0 = {
        classic.reset(Some(3));
        delta.reset(Some(3));
        classic.ids().state.reward
    };
    let mut prev = r0;
    for k in [0usize, 13, 26, 5] {
        let (a, b) = (
            classic.step(&Action::Discrete(k)).unwrap(),
            delta.step(&Action::Discrete(k)).unwrap(),
        );
        assert_eq!(b.reward, a.reward - prev);
        prev = a.reward;
    }
    assert!(delta.step(&Action::Discrete(27)).is_err());
    // set_state round-trips the Markov state
    let x = classic.state();
    let mut other = mk(IbReward::Classic);
    other.reset(Some(9));
    other.set_state(&x).unwrap();
    assert_eq!(other.state(), x);
    // the registry builds it
    let e = EnvSpec::parse("ib:setpoint=100,actions=discrete,reward=delta")
        .unwrap()
        .build_env()
        .unwrap();
    assert_eq!(e.action_space().n(), Some(27));
}
