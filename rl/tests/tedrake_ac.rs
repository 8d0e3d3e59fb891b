//! Tedrake-AC (algorithms.md §17) and the return-map analysis: the fit recovers known maps,
//! the updates match a hand-computed sequence, learning makes the compass gait survive slope
//! noise that fells the passive walker, resume is bit-exact, bad settings are one line.

mod common;

use std::path::Path;

use envs::compass_gait::{CompassGaitParams, passive_gait};
use rl::algorithms::tedrake_ac::{
    Footstep, Normaliser, TedrakeConfig, Tiles, Traces, footstep_update,
};
use rl::reproduce::tedrake::{ENV, PassiveWalker, fit_compass_gait, footsteps_before_a_fall};
use rl::return_map::{analyse, eigenvalues, fit_linear_map};
use rl::run::RunConfig;

use common::delayrl as run_cli;
use common::grid::{assert_same_files, s, scratch, tree_without_wall_clock};

#[test]
fn the_fit_recovers_a_known_linear_map_and_its_eigenvalues() {
    // A = P diag-block(0.6 ± 0.3i, −0.2) P⁻¹ with a non-orthogonal P, about a fixed point
    // that is not the origin
    let x_star: [f64; 3] = [0.3, -1.0, 2.0];
    let block: [[f64; 3]; 3] = [[0.6, -0.3, 0.0], [0.3, 0.6, 0.0], [0.0, 0.0, -0.2]];
    let p = [[1.0, 0.5, 0.0], [0.0, 1.0, 0.3], [0.2, 0.0, 1.0]];
    let p_inv = invert3(p);
    let a: Vec<f64> = (0..9)
        .map(|k| {
            let (i, j) = (k / 3, k % 3);
            (0..3)
                .flat_map(|l| (0..3).map(move |m| (l, m)))
                .map(|(l, m)| p[i][l] * block[l][m] * p_inv[m][j])
                .sum()
        })
        .collect();
    let map = |x: &[f64]| -> Option<Vec<f64>> {
        Some(
            (0..3)
                .map(|i| {
                    x_star[i]
                        + (0..3)
                            .map(|j| a[i * 3 + j] * (x[j] - x_star[j]))
                            .sum::<f64>()
                })
                .collect(),
        )
    };
    let fit = analyse(&map, &[0.0, 0.0, 0.0], &[0.1, 0.1, 0.1], 50, 7, 1e-12).unwrap();
    for (f, x) in fit.fixed_point.iter().zip(&x_star) {
        assert!((*f - *x).abs() < 1e-10, "fixed point {:?}", fit.fixed_point);
    }
    for (f, t) in fit.a.iter().zip(&a) {
        assert!((*f - *t).abs() < 1e-9, "A {:?} vs {a:?}", fit.a);
    }
    let modulus = 0.6f64.hypot(0.3);
    assert!((fit.largest_modulus - modulus).abs() < 1e-9);
    assert_eq!(fit.eigenvalues.len(), 3);
    assert!(
        (fit.eigenvalues[2].0 + 0.2).abs() < 1e-9,
        "{:?}",
        fit.eigenvalues
    );
    assert!((fit.eigenvalues[0].1.abs() - 0.3).abs() < 1e-9);
    // too few distinct starts to span the section: an error, not a guess
    let samples = vec![(vec![1.0, 0.0, 0.0], vec![0.5, 0.0, 0.0]); 4];
    assert!(fit_linear_map(&[0.0; 3], &samples).is_err());
    assert_eq!(
        eigenvalues(&[2.0, 0.0, 0.0, 0.5], 2).unwrap(),
        vec![(2.0, 0.0), (0.5, 0.0)]
    );
}

fn invert3(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
        - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let c = |i: usize, j: usize| {
        let r: Vec<usize> = (0..3).filter(|&k| k != i).collect();
        let s: Vec<usize> = (0..3).filter(|&k| k != j).collect();
        let minor = m[r[0]][s[0]] * m[r[1]][s[1]] - m[r[0]][s[1]] * m[r[1]][s[0]];
        if (i + j).is_multiple_of(2) {
            minor
        } else {
            -minor
        }
    };
    std::array::from_fn(|i| std::array::from_fn(|j| c(j, i) / det))
}

#[test]
fn the_passive_walkers_fit_is_the_exact_maps_eigenvalue() {
    // walkers.md §12.2: Newton on the exact step-to-step map, |λ|max = 0.580 at 3°
    let exact = passive_gait(&CompassGaitParams::default(), 3f64.to_radians())
        .unwrap()
        .max_abs_eigenvalue();
    assert!((exact - 0.580).abs() < 5e-4, "{exact}");
    let fit = fit_compass_gait(&mut PassiveWalker, 0).unwrap();
    assert!(
        (fit.largest_modulus - exact).abs() < 5e-3,
        "fitted {} vs exact {exact}",
        fit.largest_modulus
    );
    assert_eq!(fit.trials, 200, "no perturbed start falls");
}

#[test]
fn the_updates_match_a_hand_computed_sequence() {
    // one action, two features; footstep 1 at φ = (0.25, 0.75) → φ′ = (1, 0), footstep 2 from
    // there falls
    let cfg = TedrakeConfig {
        gamma: 0.5,
        actor_lr: 0.1,
        critic_lr: 0.2,
        lambda: 0.0,
        ..TedrakeConfig::default()
    };
    let (mut w, mut v) = (vec![0.0, 0.0], vec![1.0, 2.0]);
    let mut traces = Traces::new(2, 2);
    let phi0 = [(0, 0.25), (1, 0.75)];
    let phi1 = [(0, 1.0)];
    let d1 = footstep_update(
        &cfg,
        &mut w,
        &mut v,
        &mut traces,
        &Footstep {
            active: &phi0,
            active_next: &phi1,
            z: &[0.2, -0.4],
            cost: 3.0,
            fell: false,
        },
    );
    // δ₁ = 3 + 0.5·1 − (0.25·1 + 0.75·2) = 1.75
    assert!((d1 - 1.75).abs() < 1e-15);
    // e = (0.25·0.2, 0.75·(−0.4)) = (0.05, −0.3); w = −0.1·1.75·e
    assert!((traces.actor[0] - 0.05).abs() < 1e-15 && (traces.actor[1] + 0.3).abs() < 1e-15);
    assert!(
        (w[0] + 0.00875).abs() < 1e-15 && (w[1] - 0.0525).abs() < 1e-15,
        "{w:?}"
    );
    // v = (1, 2) + 0.2·1.75·(0.25, 0.75) = (1.0875, 2.2625)
    assert!(
        (v[0] - 1.0875).abs() < 1e-15 && (v[1] - 2.2625).abs() < 1e-15,
        "{v:?}"
    );
    let d2 = footstep_update(
        &cfg,
        &mut w,
        &mut v,
        &mut traces,
        &Footstep {
            active: &phi1,
            active_next: &phi0,
            z: &[-0.1, 0.3],
            cost: 10.0,
            fell: true,
        },
    );
    // δ₂ = 10 + 0 − 1.0875 = 8.9125 (nothing follows a fall)
    assert!((d2 - 8.9125).abs() < 1e-12);
    // e = 0.5·(0.05, −0.3) + (1·(−0.1), 0·0.3) = (−0.075, −0.15)
    assert!((traces.actor[0] + 0.075).abs() < 1e-15 && (traces.actor[1] + 0.15).abs() < 1e-15);
    let w_expected = [
        -0.00875 + 0.1 * 8.9125 * 0.075,
        0.0525 + 0.1 * 8.9125 * 0.15,
    ];
    assert!((w[0] - w_expected[0]).abs() < 1e-14 && (w[1] - w_expected[1]).abs() < 1e-14);
    // λ = 0: the critic's trace is ψ(x̂(2)) alone
    assert!((v[0] - (1.0875 + 0.2 * 8.9125)).abs() < 1e-14 && (v[1] - 2.2625).abs() < 1e-15);
}

#[test]
fn the_tiles_are_a_partition_of_unity_that_interpolates_linearly() {
    let tiles = Tiles {
        normaliser: Normaliser {
            mean: vec![0.0, 1.0],
            inv_scale: vec![1.0, 0.5],
        },
        nodes: 3,
        range: 2.0,
    };
    assert_eq!(tiles.features(), 9);
    for x in [[0.3, 1.2], [-5.0, 9.0], [1.999, -2.5], [0.0, 1.0]] {
        let active = tiles.active(&x);
        assert_eq!(active.len(), 4);
        let total: f64 = active.iter().map(|a| a.1).sum();
        assert!((total - 1.0).abs() < 1e-15 && active.iter().all(|a| a.1 >= 0.0));
    }
    // weights linear in each coordinate: the node value x̃₀ is reproduced inside the range
    let node_x0 = |i: usize| -2.0 + 2.0 * (i % 3) as f64;
    let interp: f64 = tiles
        .active(&[0.7, 1.0])
        .iter()
        .map(|&(i, p)| p * node_x0(i))
        .sum();
    assert!((interp - 0.7).abs() < 1e-12, "{interp}");
}

/// The return-map cost's return (−Σ‖x̂(n+1) − x̂*‖², −10 for a fall) of `policy` over 100
/// greedy episodes with seeds 2,000,000 + i.
fn greedy_return(policy: &mut dyn rl::learner::Policy) -> f64 {
    let spec = envs::EnvSpec::parse(ENV).unwrap();
    rl::learner::evaluate(policy, &spec, 100, 2_000_000, rl::learner::Clock::default())
        .unwrap()
        .mean
}

/// (footsteps before a fall, greedy return) after `steps` footsteps of training.
fn learned(seed: u64, steps: u64) -> (f64, f64) {
    let mut c = RunConfig::preset("tedrake-ac", ENV).unwrap();
    c.set_seed(seed);
    c.set_total_steps(steps);
    c.resolve().unwrap();
    let mut learner = c.build().unwrap();
    learner.run_until(steps, &mut |_, _| Ok(())).unwrap();
    (
        footsteps_before_a_fall(learner.policy()).unwrap(),
        greedy_return(learner.policy()),
    )
}

#[test]
fn learning_keeps_the_walker_up_on_slopes_that_fell_the_passive_one() {
    // 3° ± 0.5° per footstep: the passive walker falls after about 22 footsteps. The preset
    // was swept on seeds 1 and 2; seeds 3–5 are the test's (83, 61, 75 footsteps measured at
    // 20k; unseen seeds 6–10: 82, 73, 88, 79, 82)
    let passive = footsteps_before_a_fall(&mut PassiveWalker).unwrap();
    let passive_return = greedy_return(&mut PassiveWalker);
    assert!(
        passive < 30.0,
        "the passive walker survives {passive} footsteps"
    );
    for seed in [3, 4, 5] {
        let (footsteps, ret) = learned(seed, 20_000);
        eprintln!(
            "seed {seed}: {footsteps} footsteps before a fall, return {ret} (passive {passive}, {passive_return})"
        );
        assert!(
            footsteps > 2.0 * passive,
            "seed {seed}: {footsteps} footsteps before a fall, the passive walker {passive}"
        );
        // the cost it descends: most of the passive walker's is its fall (−10); measured −3.7,
        // −6.5, −3.5 against −10.2
        assert!(
            ret > passive_return + 2.5,
            "seed {seed}: return {ret}, the passive walker {passive_return}"
        );
    }
}

#[test]
fn resume_continues_bit_exactly() {
    let dir = scratch("tedrake", "resume");
    let (whole, parts) = (dir.join("whole"), dir.join("parts"));
    let train = |out: &Path, steps: &str, resume: bool| {
        let mut args = vec!["train", "--out", s(out), "--steps", steps, "--quiet"];
        if resume {
            args.push("--resume");
        } else {
            args.extend(["--algo", "tedrake-ac", "--env", ENV, "--seed", "3"]);
        }
        let (code, _, stderr) = run_cli(&args);
        assert_eq!(code, 0, "{stderr}");
    };
    train(&whole, "4000", false);
    train(&parts, "2000", false);
    train(&parts, "4000", true);
    assert_same_files(
        &tree_without_wall_clock(&whole),
        &tree_without_wall_clock(&parts),
        "resumed tedrake-ac run",
    );
}

#[test]
fn bad_settings_are_one_line_and_exit_2() {
    let dir = scratch("tedrake", "bad");
    for (key, value, names) in [
        ("sigma", "-0.1", "agent.sigma"),
        ("gamma", "1.5", "agent.gamma"),
        ("tiles", "1", "agent.tiles"),
    ] {
        let cfg = dir.join(format!("{key}.toml"));
        std::fs::write(&cfg, format!("[agent]\n{key} = {value}\n")).unwrap();
        let out = dir.join(format!("out-{key}"));
        let (code, _, stderr) = run_cli(&[
            "train",
            "--algo",
            "tedrake-ac",
            "--env",
            ENV,
            "--steps",
            "100",
            "--out",
            s(&out),
            "--config",
            s(&cfg),
            "--quiet",
        ]);
        assert_eq!(code, 2, "{stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(names), "{stderr}");
        assert!(!out.join("metrics.jsonl").exists(), "nothing is written");
    }
    let (code, _, stderr) = run_cli(&[
        "train",
        "--algo",
        "tedrake-ac",
        "--env",
        "cartpole",
        "--steps",
        "100",
        "--out",
        s(&dir.join("out-discrete")),
        "--quiet",
    ]);
    assert_eq!(code, 2, "{stderr}");
    assert!(stderr.contains("continuous"), "{stderr}");
}

#[test]
fn render_draws_the_return_map_one_frame_per_footstep() {
    let dir = scratch("tedrake", "render");
    let out = dir.join("gait.svg");
    let (code, stdout, stderr) = run_cli(&[
        "render",
        "--env",
        ENV,
        "--policy",
        "zero",
        "--animate",
        "--out",
        s(&out),
    ]);
    assert_eq!(code, 0, "{stderr}");
    // the passive walker on 3° ± 0.5°: it falls (the episode of seed 0 after 30 footsteps)
    assert!(stdout.contains("(terminated)"), "{stdout}");
    let svg = std::fs::read_to_string(&out).unwrap();
    assert!(
        svg.starts_with("<svg") || svg.starts_with("<?xml"),
        "{}",
        &svg[..40]
    );
}

/// A checkpoint whose actor does not fit this run (another tile count) is refused with the
/// file named and both sizes, not loaded into the wrong shape.
#[test]
fn a_checkpoint_of_another_shape_is_refused() {
    let dir = scratch("tedrake_ac", "shape");
    let build = |tiles: i64| {
        let mut c = RunConfig::preset("tedrake-ac", ENV).unwrap();
        c.set_agent("tiles", toml::Value::Integer(tiles));
        c.resolve().unwrap();
        c.build().unwrap()
    };
    build(3).save_checkpoint(&dir).unwrap();
    build(3).restore(&dir).unwrap();
    let e = build(4).restore(&dir).unwrap_err().to_string();
    assert!(
        e.contains("tedrake_ac.json") && e.contains("this run needs"),
        "{e}"
    );
}
