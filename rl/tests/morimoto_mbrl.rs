//! Morimoto et al. 2004's model-based learner on a learned Poincaré map (algorithms.md §18):
//! the LWR model, the lookahead, the fixed-point analysis, learning to walk on `morimoto3`,
//! bit-exact resume through the CLI and bad input.

use std::fs;
use std::path::Path;

use envs::EnvSpec;
use rl::algorithms::morimoto_mbrl::*;
use rl::learner::Learner;
use rl::registry::Validate;
use rl::return_map::{eigenvalues, linearise};

mod common;
use common::delayrl;
use common::grid::{assert_same_files, s, scratch, tree_without_wall_clock};

/// The constant nominal placement u = 0.3 on the env seed `seed`: decisions survived and
/// whether it fell.
fn nominal_episode(seed: u64) -> (u64, bool) {
    use envs::morimoto::{Links, MorimotoBiped, MorimotoConfig};
    use envs::{Action, Env};
    let mut env = MorimotoBiped::new(MorimotoConfig::new(Links::Three));
    env.reset(Some(seed));
    for k in 1..=200 {
        let s = env.step(&Action::F64(vec![0.3])).unwrap();
        if s.terminated {
            return (k, true);
        }
    }
    (200, false)
}

/// The learner makes the three-link biped walk the whole episode (200 decisions, about 100
/// s of walking, no fall) within 25 trials, on seeds 1, 3, 4 (among those the defaults were
/// chosen on) and 7, 9 (not looked at while tuning); on each walking trial's env seed the
/// constant nominal placement falls. There the learned map's fixed point is locally stable.
#[test]
fn learns_to_walk_the_three_link_biped_within_25_trials() {
    const BUDGET: u64 = 25;
    let spec = EnvSpec::parse("morimoto3").unwrap();
    for seed in [1, 3, 4, 7, 9] {
        let loop_cfg = MorimotoLoopConfig {
            total_steps: BUDGET,
            eval_every: 1000,
            eval_episodes: 1,
            seed,
        };
        let mut l = MorimotoMbrl::new(&spec, loop_cfg, MorimotoMbrlConfig::default()).unwrap();
        // trial by trial (the evaluation runs at the budget only), until a trial walks the
        // whole episode on an env seed where the nominal placement falls (it walks ~15 % of
        // them, and those walks would prove nothing)
        let mut walked = None;
        for trial in 1..BUDGET {
            l.run_until(trial, &mut |_, _| Ok(())).unwrap();
            if l.trials()[trial as usize - 1] == (200, false) {
                let env_seed = rl::learner::episode_seed(seed, trial - 1);
                let (decisions, fell) = nominal_episode(env_seed);
                println!(
                    "seed {seed}: trial {trial} walked; the nominal placement {}",
                    if fell {
                        format!("falls after {decisions} decisions")
                    } else {
                        "walks it too".into()
                    }
                );
                if fell {
                    walked = Some(trial);
                    break;
                }
            }
        }
        let lengths: Vec<u64> = l.trials().iter().map(|t| t.0).collect();
        if walked.is_none() {
            panic!("seed {seed}: no whole-episode walk in {BUDGET} trials: {lengths:?}");
        }
        println!("seed {seed}: decisions per trial {lengths:?}");
        let a = l
            .mbrl_policy()
            .analyse()
            .expect("a fixed point where the gait has been");
        println!(
            "  fixed point {:?}, eigenvalues {:?}",
            a.fixed_point, a.eigenvalues
        );
        assert!(a.largest_modulus < 1.0, "seed {seed}: {a:?}");
    }
}

fn lwr(widths: Vec<f64>, ridge: f64) -> Lwr {
    Lwr::new(&MorimotoMbrlConfig {
        kernel_widths: widths,
        ridge,
        prior_weight: 1e-12,
        max_density: f64::INFINITY,
        ..MorimotoMbrlConfig::default()
    })
}

/// A deterministic grid of (x, u) samples over [−1, 1]² × [0, 1], `n` points per side.
fn samples(n: usize) -> Vec<([f64; 2], f64)> {
    let at = |i: usize| i as f64 / (n - 1) as f64;
    let mut out = Vec::new();
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                out.push(([2.0 * at(i) - 1.0, 2.0 * at(j) - 1.0], at(k)));
            }
        }
    }
    out
}

#[test]
fn lwr_recovers_a_linear_map_exactly_and_a_smooth_one_closely() {
    // linear: a local linear fit reproduces it at any query (ridge and prior ~0)
    let linear = |x: [f64; 2], u: f64| {
        [
            0.9 * x[0] + 0.2 * x[1] - 0.5 * u + 0.1,
            -0.3 * x[0] + 0.7 * x[1] + u,
        ]
    };
    let mut m = lwr(vec![0.5, 0.5, 0.5], 1e-12);
    for (x, u) in samples(5) {
        let next = linear(x, u);
        m.update(
            &x,
            u,
            Outcome {
                reward: 2.0 * u - x[0],
                next: Some(next.to_vec()),
            },
        );
    }
    for (x, u) in [
        ([0.13, -0.41], 0.37),
        ([-0.77, 0.52], 0.91),
        ([0.0, 0.0], 0.5),
    ] {
        let p = m.predict(&x, u);
        let truth = linear(x, u);
        for d in 0..2 {
            assert!(
                (p.next[d] - truth[d]).abs() < 1e-9,
                "{:?} vs {truth:?}",
                p.next
            );
        }
        assert!((p.reward - (2.0 * u - x[0])).abs() < 1e-9);
        assert!(p.fall < 1e-9);
    }
    // smooth nonlinear: close inside the data
    let smooth = |x: [f64; 2], u: f64| [(x[0] + 0.5 * u).sin(), 0.5 * x[1] * x[1] - 0.3 * u];
    let mut m = lwr(vec![0.12, 0.12, 0.12], 1e-6);
    for (x, u) in samples(13) {
        m.update(
            &x,
            u,
            Outcome {
                reward: 0.0,
                next: Some(smooth(x, u).to_vec()),
            },
        );
    }
    for (x, u) in [
        ([0.13, -0.41], 0.37),
        ([-0.5, 0.52], 0.61),
        ([0.3, 0.1], 0.2),
    ] {
        let p = m.predict(&x, u);
        let truth = smooth(x, u);
        for d in 0..2 {
            assert!(
                (p.next[d] - truth[d]).abs() < 0.02,
                "{:?} vs {truth:?}",
                p.next
            );
        }
    }
    // the fall probability: the kernel-weighted share of falls, the prior where no data is
    let mut m = lwr(vec![0.1, 0.1, 0.1], 1e-6);
    m.fall_prior = 0.5;
    m.prior_weight = 1e-9;
    for k in 0..10 {
        let x = [0.0, 0.0];
        let outcome = Outcome {
            reward: -1.0,
            next: (k % 2 == 0).then(|| vec![0.0, 0.0]),
        };
        m.update(&x, 0.2, outcome);
    }
    assert!((m.predict(&[0.0, 0.0], 0.2).fall - 0.5).abs() < 1e-6);
    assert!(
        (m.predict(&[5.0, 5.0], 0.2).fall - 0.5).abs() < 1e-6,
        "no data: the prior"
    );
    // predict_actions equals predict action by action
    let us = [0.0, 0.1, 0.2, 0.3];
    let many = m.predict_actions(&[0.01, -0.02], &us);
    for (p, &u) in many.iter().zip(&us) {
        assert_eq!(*p, m.predict(&[0.01, -0.02], u));
    }
}

/// A hand-made model: x̂′ = (x₀ + u, 0), no reward, p̂ = 0; with V(x) = −(x₀ − 0.37)² the best
/// placement is u* = 0.37 − x₀, found exactly between grid points by the parabola.
struct Shift;
impl MapModel for Shift {
    fn update(&mut self, _: &[f64], _: f64, _: Outcome) {}
    fn predict(&self, x: &[f64], u: f64) -> Prediction {
        Prediction {
            next: vec![x[0] + u, 0.0],
            reward: 0.0,
            fall: 0.0,
        }
    }
}

#[test]
fn the_lookahead_picks_the_best_action() {
    let grid: Vec<f64> = (0..31).map(|i| 0.02 * i as f64).collect();
    let value = |x: &[f64]| -(x[0] - 0.37).powi(2);
    for x0 in [0.0, 0.05, -0.1, 0.123] {
        let (u, q) = best_action(&Shift, &value, &[x0, 0.0], &grid, 0.9, -1.0);
        assert!((u - (0.37 - x0)).abs() < 1e-9, "x0 {x0}: u {u}");
        assert!(q <= 0.0);
    }
    // at the box's edge the argmax stays on the grid's end
    let (u, _) = best_action(&Shift, &value, &[-0.5, 0.0], &grid, 0.9, -1.0);
    assert_eq!(u, 0.6);
    // a certain fall loses to any survived outcome with V > r_fall
    struct Falls;
    impl MapModel for Falls {
        fn update(&mut self, _: &[f64], _: f64, _: Outcome) {}
        fn predict(&self, x: &[f64], u: f64) -> Prediction {
            Prediction {
                next: x.to_vec(),
                reward: 0.1,
                fall: if u > 0.3 { 1.0 } else { 0.0 },
            }
        }
    }
    let flat = |_: &[f64]| 1.0;
    let (u, q) = best_action(&Falls, &flat, &[0.0, 0.0], &grid, 0.9, -1.0);
    assert!(u <= 0.3 + 1e-12 && (q - 1.0).abs() < 1e-12, "u {u} q {q}");
}

#[test]
fn the_fixed_point_and_its_eigenvalues() {
    // x′ = A (x − x*) + x*, A with eigenvalues 0.5 ± 0.2i (|λ| = √0.29)
    let xs = [0.02, 0.1];
    let a = [0.5, -0.2, 0.2, 0.5];
    let f = |x: &[f64]| {
        let d = [x[0] - xs[0], x[1] - xs[1]];
        Some(vec![
            a[0] * d[0] + a[1] * d[1] + xs[0],
            a[2] * d[0] + a[3] * d[1] + xs[1],
        ])
    };
    let m = linearise(&f, &[0.3, -0.4], 200, 1e-12, &[1e-5, 1e-5]).unwrap();
    assert!((m.fixed_point[0] - xs[0]).abs() < 1e-10 && (m.fixed_point[1] - xs[1]).abs() < 1e-10);
    assert!((m.largest_modulus - 0.29f64.sqrt()).abs() < 1e-8, "{m:?}");
    // an unstable map: iteration diverges, Newton still finds the fixed point
    let g = |x: &[f64]| Some(vec![1.5 * x[0] - 0.05, 0.2 * x[1]]);
    let m = linearise(&g, &[0.0, 1.0], 200, 1e-12, &[1e-5, 1e-5]).unwrap();
    assert!((m.fixed_point[0] - 0.1).abs() < 1e-9, "{m:?}");
    assert!((m.largest_modulus - 1.5).abs() < 1e-8);
    assert_eq!(
        eigenvalues(&[2.0, 0.0, 0.0, 3.0], 2).unwrap(),
        vec![(3.0, 0.0), (2.0, 0.0)]
    );
}

#[test]
fn bad_settings_are_named() {
    for (cfg, key) in [
        (
            MorimotoMbrlConfig {
                gamma: 1.0,
                ..Default::default()
            },
            "agent.gamma",
        ),
        (
            MorimotoMbrlConfig {
                action_grid: 2,
                ..Default::default()
            },
            "agent.action_grid",
        ),
        (
            MorimotoMbrlConfig {
                kernel_widths: vec![0.1, 0.0, 0.1],
                ..Default::default()
            },
            "agent.kernel_widths",
        ),
        (
            MorimotoMbrlConfig {
                value_low: vec![0.0],
                ..Default::default()
            },
            "agent.value_low",
        ),
        (
            MorimotoMbrlConfig {
                fall_prior: 2.0,
                ..Default::default()
            },
            "agent.fall_prior",
        ),
    ] {
        let e = cfg.validate().unwrap_err().to_string();
        assert!(e.contains(key) && !e.contains('\n'), "{e}");
    }
    let extended = EnvSpec::parse("morimoto3:extended=true").unwrap();
    let e = MorimotoMbrl::new(
        &extended,
        MorimotoLoopConfig::default(),
        MorimotoMbrlConfig::default(),
    )
    .err()
    .unwrap()
    .to_string();
    assert!(e.contains("value_centres") && e.contains("extended"), "{e}");
}

#[test]
fn cli_resume_and_thread_count_are_bit_exact_and_bad_input_exits_2() {
    let dir = scratch("morimoto_mbrl", "resume");
    let cfg = dir.join("run.toml");
    fs::write(
        &cfg,
        "algo = \"morimoto-mbrl\"\nenv = \"morimoto3\"\n[trainer]\neval_every = 3\neval_episodes = 2\n",
    )
    .unwrap();
    let (whole, parts) = (dir.join("whole"), dir.join("parts"));
    let run = |out: &Path, steps: &str, resume: bool| {
        let mut args = vec!["train", "--out", s(out), "--steps", steps, "--quiet"];
        if resume {
            args.push("--resume");
        } else {
            args.extend(["--config", s(&cfg)]);
        }
        let (code, _, stderr) = delayrl(&args);
        assert_eq!(code, 0, "{stderr}");
    };
    run(&whole, "8", false);
    run(&parts, "3", false);
    run(&parts, "8", true);
    // every file but what the wall clock writes
    assert_same_files(
        &tree_without_wall_clock(&whole),
        &tree_without_wall_clock(&parts),
        "resumed morimoto-mbrl run",
    );
    // the same bits with one rayon thread (the evaluation episodes run in parallel)
    let one = dir.join("one-thread");
    let o = common::grid::delayrl_env(
        &[
            "train",
            "--out",
            s(&one),
            "--steps",
            "8",
            "--quiet",
            "--config",
            s(&cfg),
        ],
        &[("RAYON_NUM_THREADS", "1")],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert!(
        fs::read(one.join("metrics.jsonl")).unwrap()
            == fs::read(whole.join("metrics.jsonl")).unwrap(),
        "one thread differs"
    );
    // bad input: one line naming the value, exit 2, nothing written
    let bad_cfg = dir.join("bad.toml");
    fs::write(
        &bad_cfg,
        "algo = \"morimoto-mbrl\"\nenv = \"morimoto3\"\n[agent]\ngamma = 1.5\n",
    )
    .unwrap();
    for (args, needle) in [
        (vec!["--config", s(&bad_cfg)], "agent.gamma"),
        (
            vec!["--algo", "morimoto-mbrl", "--env", "morimoto3:slope_deg=40"],
            "slope_deg",
        ),
        (
            vec!["--algo", "morimoto-mbrl", "--env", "pendulum"],
            "pendulum",
        ),
    ] {
        let out = dir.join("never");
        let mut full = vec!["train", "--out", s(&out), "--steps", "2", "--quiet"];
        full.extend(args.iter().copied());
        let (code, _, stderr) = delayrl(&full);
        assert_eq!(code, 2, "{full:?}: {stderr}");
        assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
        assert!(stderr.contains(needle), "{stderr}");
        assert!(!out.exists());
    }
}

/// `reproduce morimoto-biped`: the cells are ordinary `morimoto-mbrl` runs, one per row
/// (three-link level / 1° / 4° with and without ω̂ adaptation, five-link level) and seed, and
/// the table has one row per setting and the six columns (the full grid runs in
/// docs/reproductions.md; `--quick` takes about a minute on 2 cores, so CI checks the shape).
#[test]
fn the_reproduction_has_its_rows_columns_and_cells() {
    use rl::reproduce::GridOptions;
    let r = rl::reproduce::reproduction("morimoto-biped").unwrap();
    let quick = GridOptions {
        quick: true,
        ..GridOptions::default()
    };
    let envs_of = |opts: &GridOptions| -> Vec<(String, u64, u64)> {
        (r.cells)(opts)
            .unwrap()
            .iter()
            .map(|c| {
                let c = c.config().unwrap();
                assert_eq!(c.algo, "morimoto-mbrl");
                (c.env.clone(), c.seed(), c.total_steps())
            })
            .collect()
    };
    let q = envs_of(&quick);
    let rows = [
        "morimoto3",
        "morimoto3:slope_deg=1",
        "morimoto3:slope_deg=4",
        "morimoto3:adapt=false",
        "morimoto3:slope_deg=1,adapt=false",
        "morimoto3:slope_deg=4,adapt=false",
        "morimoto5",
    ];
    assert_eq!(
        q,
        rows.iter()
            .map(|e| (e.to_string(), 1, 15))
            .collect::<Vec<_>>()
    );
    let full = envs_of(&GridOptions::default());
    assert_eq!(full.len(), 21);
    assert!(full.iter().all(|c| c.2 == 40 && (1..=3).contains(&c.1)));
    let two = GridOptions {
        seeds: Some(2),
        ..quick.clone()
    };
    assert_eq!(envs_of(&two).len(), 14);
    let t = (r.table)(&quick, &[]).unwrap();
    assert_eq!(t.rows.len(), 7);
    assert_eq!(t.columns.len(), 6);
    assert!(t.protocol[0].starts_with("QUICK"));
    assert!(t.protocol[1].contains("walkers.md"));
    for (row, env) in t.rows.iter().zip(rows) {
        assert!(row.label.contains(env), "{}", row.label);
        assert_eq!(row.cells.len(), 6);
        let paper = row.cells[5].note.as_deref().unwrap();
        assert!(paper.starts_with("paper: "), "{paper}");
    }
    assert_eq!(t.curves.len(), 2);
}
