//! ARS (algorithms.md §7): its pieces against direct computations, its determinism across
//! thread counts and resume, and its input errors. The LQR learning test is in
//! tests/learning/classic.rs.

use envs::EnvSpec;
use rl::algorithms::ars::{Ars, ArsConfig, ArsLoopConfig, LinearPolicy, StateStats, Variant};
use rl::learner::{Clock, Learner, evaluate, evaluate_parallel};

fn run(spec: &str, variant: Variant, steps: u64, threads: usize) -> (Vec<f64>, Vec<f64>) {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let spec = EnvSpec::parse(spec).unwrap();
        let loop_cfg = ArsLoopConfig {
            total_steps: steps,
            eval_every: 2,
            eval_episodes: 4,
            seed: 11,
        };
        let cfg = ArsConfig {
            variant,
            directions: 4,
            top_directions: Some(2),
            noise_table: 1 << 16,
            ..ArsConfig::default()
        };
        let mut ars = Ars::new(&spec, loop_cfg, cfg).unwrap();
        ars.run_until(steps, &mut |_, _| Ok(())).unwrap();
        let evals = ars.evaluations().iter().map(|e| e.mean).collect();
        (ars.weights().to_vec(), evals)
    })
}

#[test]
fn a_seed_gives_the_same_bits_with_one_and_two_threads() {
    // V2-t on a delayed pendulum (the normaliser, the top-b rule and the delay layer), and
    // V1 on the LQR
    for (spec, variant) in [("pendulum:delay=2", Variant::V2T), ("lqr", Variant::V1)] {
        let one = run(spec, variant, 6_000, 1);
        let two = run(spec, variant, 6_000, 2);
        assert!(one.0.iter().any(|&m| m != 0.0), "{spec}: M never moved");
        assert_eq!(
            one.0.iter().map(|m| m.to_bits()).collect::<Vec<_>>(),
            two.0.iter().map(|m| m.to_bits()).collect::<Vec<_>>(),
            "{spec}: M differs between 1 and 2 threads"
        );
        assert_eq!(one.1, two.1, "{spec}: evaluations differ");
    }
}

#[test]
fn resume_continues_bit_exactly() {
    let spec = EnvSpec::parse("pendulum").unwrap();
    let make = || {
        let loop_cfg = ArsLoopConfig {
            total_steps: 8_000,
            eval_every: 3,
            eval_episodes: 2,
            seed: 5,
        };
        let cfg = ArsConfig {
            variant: Variant::V2,
            directions: 3,
            noise_table: 1 << 16,
            ..ArsConfig::default()
        };
        Ars::new(&spec, loop_cfg, cfg).unwrap()
    };
    let mut straight = make();
    straight.run_until(8_000, &mut |_, _| Ok(())).unwrap();

    let dir = std::env::temp_dir().join(format!("delayrl-ars-resume-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let mut first = make();
    first.run_until(4_000, &mut |_, _| Ok(())).unwrap();
    first.save_checkpoint(&dir).unwrap();
    let mut resumed = make();
    resumed.restore(&dir).unwrap();
    assert_eq!(resumed.clock(), first.clock());
    resumed.run_until(8_000, &mut |_, _| Ok(())).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();

    assert_eq!(resumed.clock(), straight.clock());
    assert_eq!(resumed.weights(), straight.weights());
    assert_eq!(resumed.evaluations(), straight.evaluations());
}

#[test]
fn merged_state_statistics_equal_one_pass_over_all_states() {
    let states: Vec<Vec<f32>> = (0..300)
        .map(|i| {
            let t = i as f32 * 0.37;
            vec![t.sin() * 3.0 + 1.0, (t * 0.5).cos(), 0.25]
        })
        .collect();
    let mut whole = StateStats::new(3);
    states.iter().for_each(|s| whole.push(s));
    let mut merged = StateStats::new(3);
    for chunk in states.chunks(37) {
        let mut part = StateStats::new(3);
        chunk.iter().for_each(|s| part.push(s));
        merged.merge(&part);
    }
    assert_eq!(merged.count, whole.count);
    for i in 0..3 {
        assert!((merged.mean[i] - whole.mean[i]).abs() < 1e-12);
        assert!((merged.m2[i] - whole.m2[i]).abs() < 1e-9 * (1.0 + whole.m2[i]));
    }
    // against the textbook two-pass formulas
    let n = states.len() as f64;
    let mean0 = states.iter().map(|s| f64::from(s[0])).sum::<f64>() / n;
    let m2 = states
        .iter()
        .map(|s| (f64::from(s[0]) - mean0).powi(2))
        .sum::<f64>();
    assert!((whole.mean[0] - mean0).abs() < 1e-12);
    assert!((whole.m2[0] - m2).abs() < 1e-9 * m2);
    // the constant component has no variance
    assert!(whole.m2[2].abs() < 1e-12);
}

#[test]
fn parallel_evaluation_equals_the_sequential_one() {
    let spec = EnvSpec::parse("pendulum:delay=1").unwrap();
    let policy = LinearPolicy {
        m: vec![-0.8, 0.3, -0.2, 0.1],
        mean: vec![0.0; 4],
        inv_std: vec![1.0; 4],
        low: vec![-2.0],
        high: vec![2.0],
    };
    let clock = Clock::default();
    let par = evaluate_parallel(&policy, &spec, 6, 99, clock).unwrap();
    let seq = evaluate(&mut policy.clone(), &spec, 6, 99, clock).unwrap();
    assert_eq!(par, seq);
}

#[test]
fn bad_settings_are_named() {
    let err = |spec: &str, cfg: ArsConfig| {
        let spec = EnvSpec::parse(spec).unwrap();
        Ars::new(&spec, ArsLoopConfig::default(), cfg)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    let small = ArsConfig {
        noise_table: 2,
        ..ArsConfig::default()
    };
    assert!(
        err("pendulum", small).contains("agent.noise_table"),
        "a table smaller than M"
    );
    assert!(
        err("cartpole", ArsConfig::default()).contains("discrete actions"),
        "a discrete env"
    );
    use rl::registry::Validate;
    let top = ArsConfig {
        top_directions: Some(9),
        ..ArsConfig::default()
    };
    let e = top.validate().unwrap_err().to_string();
    assert!(
        e.contains("agent.top_directions") && e.contains("1..=8"),
        "{e}"
    );
}
