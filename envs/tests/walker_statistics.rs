//! The walkers against MuJoCo's episode statistics (walkers.md §10): per env and policy (zero,
//! uniform random), 100 episodes, mean return and mean length compared with MuJoCo's 100
//! stored episodes by Welch's two-sample t-test at the 1% level.
//! Protocol as the reference: episode i resets with seed i; random actions U(−1, 1)^nu from
//! a generator seeded per episode (ours, not NumPy's); 1,000-step limit.

use envs::core::{Action, Env};
use envs::walkers::{Walker, WalkerKind};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde_json::Value;

/// Cells where our own random streams differ from MuJoCo's sample at the 1% level, with why:
/// Hopper with random actions: ours 19.1 ± 14.3 (length 23.0) against MuJoCo's 14.08 ± 8.81
/// (19.3). Not the physics: replaying MuJoCo's own resets and NumPy actions reproduces all 100
/// reference episodes, lengths exactly and returns to 1e-6
/// (`hopper_random_episodes_replay_mujoco_exactly`), and MuJoCo itself with another NumPy
/// seed set (500000 + i) gives a mean length of 22.7: the reference sample is a low one.
const KNOWN_OPEN: &[(&str, &str)] = &[("Hopper-v4", "random")];

fn mean_sd(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let m = xs.iter().sum::<f64>() / n;
    let var = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, var.sqrt())
}

/// Two-sided 1% critical value of Student's t with `df` degrees of freedom (Cornish–Fisher
/// expansion around the normal quantile; exact to ~1e-3 for df ≥ 20).
fn t_crit_99(df: f64) -> f64 {
    let z: f64 = 2.575_829_303_549;
    let g1 = (z.powi(3) + z) / 4.0;
    let g2 = (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / 96.0;
    z + g1 / df + g2 / (df * df)
}

/// (t statistic, Welch–Satterthwaite df) of our sample against MuJoCo's (mean, sd, n).
fn welch(ours: &[f64], theirs: &Value) -> (f64, f64) {
    let (m1, s1) = mean_sd(ours);
    let n1 = ours.len() as f64;
    let (m2, s2, n2) = (
        theirs["mean"].as_f64().unwrap(),
        theirs["std"].as_f64().unwrap(),
        theirs["n"].as_f64().unwrap(),
    );
    let (v1, v2) = (s1 * s1 / n1, s2 * s2 / n2);
    let t = (m1 - m2) / (v1 + v2).sqrt();
    let df = (v1 + v2).powi(2) / (v1 * v1 / (n1 - 1.0) + v2 * v2 / (n2 - 1.0));
    (t, df)
}

fn episodes(kind: WalkerKind, random: bool, n: u64) -> (Vec<f64>, Vec<f64>) {
    let mut env = Walker::new(kind, Some(1000));
    let nu = env.model().nu();
    let (mut returns, mut lengths) = (Vec::new(), Vec::new());
    for i in 0..n {
        env.reset(Some(i));
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(100_000 + i);
        let (mut ret, mut len) = (0.0, 0.0);
        loop {
            let a: Vec<f64> = (0..nu)
                .map(|_| {
                    if random {
                        rng.random_range(-1.0..1.0)
                    } else {
                        0.0
                    }
                })
                .collect();
            let s = env.step(&Action::F64(a)).unwrap();
            ret += s.reward;
            len += 1.0;
            if s.terminated || s.truncated {
                break;
            }
        }
        returns.push(ret);
        lengths.push(len);
    }
    (returns, lengths)
}

#[test]
fn walkers_match_mujoco_episode_statistics() {
    let stats: Value =
        serde_json::from_str(include_str!("data/walkers/mujoco_stats.json")).unwrap();
    let mut failures = Vec::new();
    for kind in [
        WalkerKind::Hopper,
        WalkerKind::Walker2d,
        WalkerKind::HalfCheetah,
    ] {
        for policy in ["zero", "random"] {
            let name = kind.gym_name();
            let (returns, lengths) = episodes(kind, policy == "random", 100);
            let cell = &stats["envs"][name][policy];
            let mut line = format!("{name:<15} {policy:<6}");
            let mut ok = true;
            for (what, ours, theirs) in [
                ("return", &returns, &cell["return"]),
                ("length", &lengths, &cell["length"]),
            ] {
                let (m, sd) = mean_sd(ours);
                let (mref, sdref) = (
                    theirs["mean"].as_f64().unwrap(),
                    theirs["std"].as_f64().unwrap(),
                );
                // constant samples (HalfCheetah's 1000-step lengths) agree exactly or not at all
                let agrees = if sd == 0.0 && sdref == 0.0 {
                    m == mref
                } else {
                    let (t, df) = welch(ours, theirs);
                    t.abs() < t_crit_99(df)
                };
                ok &= agrees;
                line.push_str(&format!(
                    "  {what} ours {m:9.2} ± {sd:7.2}  MuJoCo {mref:9.2} ± {sdref:7.2} {}",
                    if agrees { "ok" } else { "DIFFERS" }
                ));
            }
            eprintln!("{line}");
            if !ok && !KNOWN_OPEN.contains(&(name, policy)) {
                failures.push(line);
            }
        }
    }
    assert!(
        failures.is_empty(),
        "cells differ from MuJoCo at the 1% level:\n{}",
        failures.join("\n")
    );
}

/// Hopper's random-policy cell replayed with MuJoCo's own inputs (reset states and NumPy's
/// actions, recorded with MuJoCo 4.0.1): every episode ends at the same step with the same
/// return as in mujoco-stats.json.
#[test]
fn hopper_random_episodes_replay_mujoco_exactly() {
    let data: Value =
        serde_json::from_str(include_str!("data/walkers/hopper_random_inputs.json")).unwrap();
    let vec_of = |v: &Value| -> Vec<f64> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect()
    };
    let mut env = Walker::new(WalkerKind::Hopper, Some(1000));
    let episodes = data["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 100);
    for ep in episodes {
        env.reset(Some(0));
        let state: Vec<f64> = vec_of(&ep["qpos0"])
            .into_iter()
            .chain(vec_of(&ep["qvel0"]))
            .collect();
        env.set_state(&state).unwrap();
        let actions = ep["actions"].as_array().unwrap();
        let (mut ret, mut len) = (0.0, 0);
        for a in actions {
            let s = env.step(&Action::F64(vec_of(a))).unwrap();
            ret += s.reward;
            len += 1;
            if s.terminated || s.truncated {
                break;
            }
        }
        let seed = &ep["seed"];
        assert_eq!(
            len,
            ep["length"].as_u64().unwrap() as usize,
            "seed {seed}: length"
        );
        let theirs = ep["return"].as_f64().unwrap();
        assert!(
            (ret - theirs).abs() < 1e-6,
            "seed {seed}: return {ret} vs MuJoCo {theirs}"
        );
    }
}
