//! LQR: the env's optimum against independent results (scalar closed form, two formulas for
//! the optimal cost, optimality under perturbation, Monte-Carlo rollouts).

use envs::{Action, Env, Lqr, LqrConfig};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

fn scalar(a: f64, b: f64, q: f64, r: f64) -> LqrConfig {
    LqrConfig {
        a: vec![vec![a]],
        b: vec![vec![b]],
        q: vec![vec![q]],
        r: vec![vec![r]],
        noise_std: 0.5,
        init_std: 1.0,
        horizon: 100,
    }
}

#[test]
fn scalar_riccati_matches_the_closed_form() {
    for (a, b, q, r) in [
        (1.2, 1.0, 1.0, 1.0),
        (0.5, 2.0, 3.0, 0.1),
        (-1.5, 0.7, 0.2, 2.0),
    ] {
        let env = Lqr::new(scalar(a, b, q, r)).unwrap();
        let sol = env.solve().unwrap();
        // b²p² + (r − a²r − qb²)p − qr = 0, positive root
        let c1 = r - a * a * r - q * b * b;
        let p = (-c1 + (c1 * c1 + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
        assert!(
            (sol.p[(0, 0)] - p).abs() < 1e-9 * p,
            "P {} vs {p}",
            sol.p[(0, 0)]
        );
        let k = a * b * p / (r + b * b * p);
        assert!((sol.k[(0, 0)] - k).abs() < 1e-9 * k.abs().max(1.0));
        assert!((sol.average_cost - 0.25 * p).abs() < 1e-9 * p);
    }
}

fn gain_rows(k: &faer::Mat<f64>) -> Vec<Vec<f64>> {
    (0..k.nrows())
        .map(|i| (0..k.ncols()).map(|j| k[(i, j)]).collect())
        .collect()
}

#[test]
fn optimal_gain_is_optimal_and_both_cost_formulas_agree() {
    for cfg in [LqrConfig::dean(), LqrConfig::random(4, 2, 1.2, 7)] {
        let env = Lqr::new(cfg).unwrap();
        let sol = env.solve().unwrap();
        let k = gain_rows(&sol.k);
        // σ²·tr(P) (Riccati) against tr((Q + KᵀRK)Σ) (Lyapunov) for the same gain
        let lyap = env.average_cost_of_gain(&k);
        assert!(
            (lyap - sol.average_cost).abs() < 1e-8 * sol.average_cost,
            "{lyap} vs {}",
            sol.average_cost
        );
        // any perturbation of K* costs more
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
        for _ in 0..20 {
            let pert: Vec<Vec<f64>> = k
                .iter()
                .map(|row| {
                    row.iter()
                        .map(|v| v + rng.random_range(-0.05..0.05))
                        .collect()
                })
                .collect();
            assert!(env.average_cost_of_gain(&pert) > sol.average_cost);
        }
        // no control on an unstable system: infinite cost
        let zero = vec![vec![0.0; env.n()]; env.m()];
        assert!(
            env.average_cost_of_gain(&zero).is_infinite(),
            "both systems are open-loop unstable"
        );
    }
}

#[test]
fn rollouts_of_the_optimal_gain_average_the_optimal_cost() {
    let mut env = Lqr::new(LqrConfig {
        horizon: 2000,
        ..LqrConfig::dean()
    })
    .unwrap();
    let sol = env.solve().unwrap();
    let k = gain_rows(&sol.k);
    let mut batch_means = Vec::new();
    env.reset(Some(1));
    env.set_state(&[0.0, 0.0, 0.0]).unwrap();
    let mut total = 0.0;
    for t in 0..2000 {
        let x = env.state();
        let u: Vec<f64> = k
            .iter()
            .map(|row| -row.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>())
            .collect();
        total += -env.step(&Action::F64(u)).unwrap().reward;
        if (t + 1) % 100 == 0 {
            batch_means.push(total / 100.0);
            total = 0.0;
        }
    }
    // skip the first batch (transient from x₀ = 0), then mean ± 3 standard errors
    let b = &batch_means[1..];
    let mean = b.iter().sum::<f64>() / b.len() as f64;
    let se =
        (b.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (b.len() - 1) as f64 / b.len() as f64)
            .sqrt();
    assert!(
        (mean - sol.average_cost).abs() < 3.0 * se,
        "rollout {mean} ± {se} vs J* {}",
        sol.average_cost
    );
}

#[test]
fn the_optimal_return_is_the_mean_return_of_episodes_under_the_optimal_gain() {
    // Monte Carlo: 4,000 episodes of the default horizon (300) from the reset distribution,
    // each with its own seed, against the Lyapunov recursion of `optimal_return`
    let mut env = Lqr::new(LqrConfig::dean()).unwrap();
    let expected = env.optimal_return().unwrap();
    let k = gain_rows(&env.solve().unwrap().k);
    let returns: Vec<f64> = (0..4000)
        .map(|ep| {
            env.reset(Some(ep));
            let mut ret = 0.0;
            loop {
                let x = env.state();
                let u: Vec<f64> = k
                    .iter()
                    .map(|row| -row.iter().zip(&x).map(|(a, b)| a * b).sum::<f64>())
                    .collect();
                let step = env.step(&Action::F64(u)).unwrap();
                ret += step.reward;
                if step.truncated {
                    return ret;
                }
            }
        })
        .collect();
    let n = returns.len() as f64;
    let mean = returns.iter().sum::<f64>() / n;
    let se = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1.0) / n).sqrt();
    assert!(
        (mean - expected).abs() < 3.0 * se,
        "episodes {mean} ± {se} vs optimal_return {expected}"
    );
    // about horizon × J*, less the transient from x₀ ~ N(0, I) below the stationary spread
    let j = env.solve().unwrap().average_cost;
    assert!(
        (expected + 300.0 * j).abs() < 0.1 * 300.0 * j,
        "{expected} vs {}",
        -300.0 * j
    );
}

#[test]
fn bad_configurations_are_errors() {
    let mut cfg = LqrConfig::dean();
    cfg.r = vec![
        vec![-1.0, 0.0, 0.0],
        vec![0.0, 1.0, 0.0],
        vec![0.0, 0.0, 1.0],
    ];
    assert!(
        Lqr::new(cfg)
            .err()
            .unwrap()
            .to_string()
            .contains("R must be positive definite")
    );
    let mut cfg = LqrConfig::dean();
    cfg.b = vec![vec![1.0]];
    assert!(Lqr::new(cfg).is_err());
    // an uncontrollable unstable mode: Riccati does not converge
    let bad = LqrConfig {
        b: vec![vec![0.0]],
        ..scalar(1.5, 0.0, 1.0, 1.0)
    };
    assert!(Lqr::new(bad).unwrap().solve().is_err());
}
