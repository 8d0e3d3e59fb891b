//! Replay buffers against brute force and exact probabilities.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rl::buffers::{NStep, PrioritizedReplay, Priority, ReplayBuffer, SumTree, Transition};

fn tr(i: usize, reward: f32, terminated: bool) -> Transition {
    Transition {
        obs: vec![i as f32, 0.5],
        action: vec![(i % 3) as f32],
        reward,
        next_obs: vec![i as f32 + 1.0, 0.5],
        terminated,
        discount: 0.99,
    }
}

#[test]
fn ring_buffer_wraps_and_gathers() {
    let mut b = ReplayBuffer::new(5, 2, 1);
    for i in 0..8 {
        b.push(&tr(i, i as f32, i == 7));
    }
    assert_eq!(b.len(), 5);
    // slots 0..2 were overwritten by transitions 5..7
    assert_eq!(b.get(0).obs[0], 5.0);
    assert_eq!(b.get(3).obs[0], 3.0);
    let batch = b.gather(vec![2, 0]);
    assert_eq!(batch.obs.dims(), &[2, 2]);
    assert_eq!(batch.rewards.data(), &[7.0, 5.0]);
    assert_eq!(batch.dones.data(), &[1.0, 0.0]);
    assert_eq!(batch.discrete_actions(), vec![1, 2]);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let s = b.sample(64, &mut rng);
    assert!(s.indices.iter().all(|&i| i < 5));
}

#[test]
fn n_step_returns_match_brute_force_and_never_cross_episodes() {
    let gamma = 0.9f64;
    for n in [1usize, 3, 5] {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(n as u64);
        let mut acc = NStep::new(n, gamma);
        let mut emitted = Vec::new();
        let mut expected = Vec::new();
        for _episode in 0..30 {
            let len = rng.random_range(1..12);
            let terminal = rng.random_bool(0.5); // else truncated
            let rewards: Vec<f32> = (0..len).map(|_| rng.random_range(-1.0..1.0)).collect();
            let base = emitted.len() as f32 * 100.0 + expected.len() as f32; // distinct obs values
            for (t, &reward) in rewards.iter().enumerate() {
                let last = t + 1 == len;
                let step = Transition {
                    obs: vec![base + t as f32],
                    action: vec![t as f32],
                    reward,
                    next_obs: vec![base + t as f32 + 1.0],
                    terminated: last && terminal,
                    discount: 0.0,
                };
                emitted.extend(acc.push(step, last));
            }
            for t in 0..len {
                let m = n.min(len - t);
                let ret: f64 = (0..m)
                    .map(|k| gamma.powi(k as i32) * rewards[t + k] as f64)
                    .sum();
                expected.push(Transition {
                    obs: vec![base + t as f32],
                    action: vec![t as f32],
                    reward: ret as f32,
                    next_obs: vec![base + (t + m) as f32],
                    terminated: t + m == len && terminal,
                    discount: gamma.powi(m as i32) as f32,
                });
            }
        }
        assert_eq!(emitted, expected, "n = {n}");
    }
}

#[test]
fn sum_tree_search_matches_a_linear_scan() {
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(3);
    for cap in [1usize, 5, 16, 37] {
        let mut t = SumTree::new(cap);
        let vals: Vec<f64> = (0..cap)
            .map(|i| {
                if i % 4 == 1 {
                    0.0
                } else {
                    rng.random_range(0.1..3.0)
                }
            })
            .collect();
        for (i, &v) in vals.iter().enumerate() {
            t.set(i, v);
        }
        let total: f64 = vals.iter().sum();
        assert!((t.total() - total).abs() < 1e-12);
        for _ in 0..500 {
            let mass = rng.random_range(0.0..total);
            let mut acc = 0.0;
            let want = vals.iter().position(|&v| {
                acc += v;
                mass < acc
            });
            assert_eq!(Some(t.find(mass)), want, "cap {cap}, mass {mass}");
        }
    }
}

fn filled(kind: Priority, n: usize, seed: u64) -> (PrioritizedReplay, Vec<f64>) {
    let mut per = PrioritizedReplay::new(n, 2, 1, 0.6, kind);
    for i in 0..n {
        per.push(&tr(i, 0.0, false));
    }
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let td: Vec<f64> = (0..n).map(|_| rng.random_range(0.01..4.0)).collect();
    per.update(&(0..n).collect::<Vec<_>>(), &td);
    (per, td)
}

/// Exact P(i) from the definitions, independently of the trees.
fn exact_probs(kind: Priority, td: &[f64], alpha: f64) -> Vec<f64> {
    let p: Vec<f64> = match kind {
        Priority::Proportional { eps } => td.iter().map(|d| (d.abs() + eps).powf(alpha)).collect(),
        Priority::RankBased => {
            let mut order: Vec<usize> = (0..td.len()).collect();
            order.sort_by(|&a, &b| td[b].partial_cmp(&td[a]).unwrap());
            let mut p = vec![0.0; td.len()];
            for (r, &i) in order.iter().enumerate() {
                p[i] = (1.0 / (r + 1) as f64).powf(alpha);
            }
            p
        }
    };
    let s: f64 = p.iter().sum();
    p.iter().map(|v| v / s).collect()
}

#[test]
fn prioritized_sampling_frequencies_follow_the_priorities() {
    for kind in [Priority::Proportional { eps: 1e-6 }, Priority::RankBased] {
        let n = 20;
        let (mut per, td) = filled(kind, n, 11);
        let probs = exact_probs(kind, &td, 0.6);
        for (i, &p) in probs.iter().enumerate() {
            assert!((per.probability(i) - p).abs() < 1e-12, "{kind:?}: P({i})");
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(5);
        let mut counts = vec![0f64; n];
        let rounds = 1000;
        for _ in 0..rounds {
            let (b, _) = per.sample(32, 0.4, &mut rng);
            b.indices.iter().for_each(|&i| counts[i] += 1.0);
        }
        let total = (rounds * 32) as f64;
        // chi-square against the exact probabilities: 19 dof, 1% critical value 36.19
        let chi2: f64 = counts
            .iter()
            .zip(&probs)
            .map(|(c, p)| (c - total * p).powi(2) / (total * p))
            .sum();
        assert!(chi2 < 36.19, "{kind:?}: chi-square {chi2:.1}");
    }
}

#[test]
fn importance_weights_are_normalised_by_their_maximum() {
    let n = 12;
    let (mut per, td) = filled(Priority::Proportional { eps: 0.01 }, n, 2);
    let probs = exact_probs(Priority::Proportional { eps: 0.01 }, &td, 0.6);
    let beta = 0.7;
    let max_w = probs
        .iter()
        .map(|p| (n as f64 * p).powf(-beta))
        .fold(0.0, f64::max);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(9);
    let (b, w) = per.sample(64, beta, &mut rng);
    for (&i, &wi) in b.indices.iter().zip(w.data()) {
        let want = (n as f64 * probs[i]).powf(-beta) / max_w;
        assert!((wi as f64 - want).abs() < 1e-6, "w[{i}] {wi} vs {want}");
        assert!(wi <= 1.0 + 1e-6);
    }
    // β = 1 gives full correction; β = 0 gives all ones
    let (_, w0) = per.sample(16, 0.0, &mut rng);
    assert!(w0.data().iter().all(|&x| (x - 1.0).abs() < 1e-6));
}

#[test]
fn new_transitions_get_the_maximum_priority() {
    let (_, td) = filled(Priority::Proportional { eps: 0.0 }, 8, 4);
    let mut per2 = PrioritizedReplay::new(16, 2, 1, 0.6, Priority::Proportional { eps: 0.0 });
    for i in 0..8 {
        per2.push(&tr(i, 0.0, false));
    }
    per2.update(&(0..8).collect::<Vec<_>>(), &td);
    let i = per2.push(&tr(8, 0.0, false));
    let max = td.iter().cloned().fold(0.0, f64::max);
    let biggest = (0..9).map(|k| per2.probability(k)).fold(0.0, f64::max);
    assert!(
        (per2.probability(i) - biggest).abs() < 1e-15,
        "a new transition has the largest priority ({max})"
    );
}
