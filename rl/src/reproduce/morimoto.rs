//! `morimoto-biped`: Morimoto, Cheng, Atkeson & Zeglin 2004's experiments (algorithms.md §18,
//! walkers.md §11), each cell an ordinary `morimoto-mbrl` run: the three-link biped on level
//! ground and 1° and 4° downhill slopes, with and without the oscillator's frequency
//! adaptation, and the five-link biped on level ground. The table gives the trials until the
//! first whole-episode walk, the final greedy evaluation, the largest |eigenvalue| of the
//! learned map's Jacobian at its fixed point, and the constant nominal placement's decisions
//! on the same evaluation episodes, beside what the paper says (qualitatively: it gives no
//! trial counts in the sources we have).

use envs::{Action, EnvSpec};

use super::grid::{Cell, CellOutcome, GridOptions};
use super::table::{CurveGroup, ReproTable, Run, Series, Stat, TableCell, TableRow};
use crate::RlError;
use crate::learner::eval_seed;
use crate::run::RunConfig;

/// (label, env spec, what the paper says)
const ROWS: &[(&str, &str, &str)] = &[
    (
        "three-link, level, adaptation",
        "morimoto3",
        "learns to walk (with timing adaptation)",
    ),
    (
        "three-link, 1° downhill, adaptation",
        "morimoto3:slope_deg=1",
        "learns to walk (with timing adaptation)",
    ),
    (
        "three-link, 4° downhill, adaptation",
        "morimoto3:slope_deg=4",
        "learns to walk (with timing adaptation)",
    ),
    (
        "three-link, level, ω̂ fixed",
        "morimoto3:adapt=false",
        "falls without adaptation (timing example: ω = 10 rad/s fixed)",
    ),
    (
        "three-link, 1° downhill, ω̂ fixed",
        "morimoto3:slope_deg=1,adapt=false",
        "falls without adaptation",
    ),
    (
        "three-link, 4° downhill, ω̂ fixed",
        "morimoto3:slope_deg=4,adapt=false",
        "falls without adaptation",
    ),
    (
        "five-link, level, adaptation",
        "morimoto5",
        "learns to walk",
    ),
];

/// (trials, seeds, eval_every, eval_episodes) of the full and the `--quick` grid.
fn budget(opts: &GridOptions) -> (u64, usize, u64, usize) {
    if opts.quick {
        (15, 1, 5, 3)
    } else {
        (40, 3, 5, 5)
    }
}

fn seeds(opts: &GridOptions) -> Vec<u64> {
    (1..=opts.seeds.unwrap_or(budget(opts).1) as u64).collect()
}

/// The `morimoto-biped` grid: one `morimoto-mbrl` run per row and seed (40 trials and 3
/// seeds; 15 and 1 with `--quick`).
pub fn cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let (trials, _, eval_every, eval_episodes) = budget(opts);
    let mut cells = Vec::new();
    for (k, &(label, env, _)) in ROWS.iter().enumerate() {
        for seed in seeds(opts) {
            let mut c = RunConfig::preset("morimoto-mbrl", env)?;
            c.set_seed(seed);
            c.set_total_steps(trials);
            c.set_trainer("eval_every", eval_every as i64);
            c.set_trainer("eval_episodes", eval_episodes as i64);
            c.resolve()?;
            cells.push(Cell::new(
                c,
                &[
                    ("a_row", format!("{k}")),
                    ("b_setting", label.to_string()),
                    ("z_seed", format!("s{seed}")),
                ],
            ));
        }
    }
    Ok(cells)
}

/// The constant nominal placement u = 0.3 on the final evaluation's episodes of `seed`
/// (the learner's evaluation seeds): decisions survived per episode.
fn nominal_decisions(env: &str, seed: u64, step: u64, episodes: usize) -> Result<f64, RlError> {
    let spec = EnvSpec::parse(env)?;
    let mut total = 0u64;
    let base = eval_seed(seed).wrapping_add(step << 20);
    for ep in 0..episodes {
        let mut e = spec.build_env()?;
        e.reset(Some(base.wrapping_add(ep as u64)));
        loop {
            let s = e.step(&Action::F64(vec![0.3]))?;
            total += 1;
            if s.terminated || s.truncated {
                break;
            }
        }
    }
    Ok(total as f64 / episodes as f64)
}

/// The final evaluation's update metric `key` (None if the learner did not report it).
fn last_update(o: &CellOutcome, key: &str) -> Option<f64> {
    o.eval_updates
        .last()
        .and_then(|u| u.get(key).copied())
        .filter(|v| v.is_finite())
}

/// The `morimoto-biped` table.
pub fn table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let (trials, _, _, eval_episodes) = budget(opts);
    let mut rows = Vec::new();
    let mut three = Vec::new();
    let mut five = Vec::new();
    for (k, &(label, env, paper)) in ROWS.iter().enumerate() {
        let of: Vec<&CellOutcome> = outs
            .iter()
            .filter(|o| o.label("a_row") == k.to_string())
            .collect();
        let stat = |f: &dyn Fn(&CellOutcome) -> Option<f64>| -> Vec<(u64, f64)> {
            of.iter()
                .filter_map(|o| f(o).map(|v| (o.seed(), v)))
                .collect()
        };
        let walked = stat(&|o| last_update(o, "first_walk_trial"));
        let radius = stat(&|o| last_update(o, "largest_modulus"));
        let count = |pairs: &[(u64, f64)]| -> Option<String> {
            (pairs.len() < of.len()).then(|| format!("{} of {} seeds", pairs.len(), of.len()))
        };
        let cell = |pairs: &[(u64, f64)], note: Option<String>| TableCell {
            ours: Stat::of(pairs),
            note: if pairs.is_empty() {
                Some(format!("none of {} seeds", of.len()))
            } else {
                note
            },
            ..TableCell::default()
        };
        let mut nominal = Vec::new();
        for o in &of {
            nominal.push((
                o.seed(),
                nominal_decisions(env, o.seed(), o.summary.steps, eval_episodes)?,
            ));
        }
        rows.push(TableRow {
            label: format!("{label} ({env})"),
            cells: vec![
                cell(&walked, count(&walked)),
                cell(&stat(&|o| Some(o.summary.final_eval_mean)), None),
                cell(&stat(&|o| last_update(o, "eval_decisions")), None),
                cell(&radius, count(&radius)),
                cell(&nominal, None),
                TableCell {
                    note: Some(format!("paper: {paper}")),
                    ..TableCell::default()
                },
            ],
        });
        let series = Series {
            label: label.to_string(),
            runs: of
                .iter()
                .map(|o| Run {
                    seed: o.seed(),
                    points: o.curve(),
                })
                .collect(),
        };
        if env.starts_with("morimoto5") {
            five.push(series);
        } else {
            three.push(series);
        }
    }
    let n = seeds(opts).len();
    let quick = if opts.quick { "QUICK: " } else { "" };
    Ok(ReproTable {
        grid: "morimoto-biped".into(),
        title: "Morimoto, Cheng, Atkeson & Zeglin 2004: learning foot placement on a learned Poincaré map".into(),
        protocol: vec![
            format!(
                "{quick}{n} seed(s) per row of morimoto-mbrl (its defaults: LWR model of the half-cycle map, 16 × 22 RBF value by TD(0), γ 0.98, 31 placements, σ 0.01 rad, placement cost 50 (u − 0.3)²), {trials} trials each; every 5 trials {eval_episodes} greedy episodes (no noise)."
            ),
            "The robots' gains, trajectories, reset, ground and reward are walkers.md §11's choices, not the paper's: only the masses, lengths, inertias, the Poincaré sections and the oscillator's structure are the paper's, so no number here is the paper's number.".into(),
            "A trial walks when it survives all 200 decisions (≈ 100 s) without a fall; the first such trial may fall on an env seed the nominal placement walks too (≈ 15 % of seeds; the test rl/tests/morimoto_mbrl.rs counts only walks where it falls). Eigenvalues: the central-difference Jacobian of x ↦ f̂(x, π(x)) at its fixed point, found only where the memory has survived steps. ω̂ fixed: `adapt=false` keeps ω̂ at its initial π/0.3 ≈ 10.5 rad/s (the paper's timing example fixes ω = 10 rad/s).".into(),
        ],
        row_header: "robot, ground, timing".into(),
        columns: vec![
            "trials to the first whole-episode walk".into(),
            "final greedy return".into(),
            "final greedy decisions survived (of 200)".into(),
            "max |λ| at the learned fixed point".into(),
            "nominal u = 0.3: decisions survived".into(),
            "paper".into(),
        ],
        rows,
        curves: vec![
            CurveGroup {
                title: "three-link biped: greedy return per trial".into(),
                x_label: "trials".into(),
                y_label: "evaluation return".into(),
                percentiles: false,
                series: three,
            },
            CurveGroup {
                title: "five-link biped: greedy return per trial".into(),
                x_label: "trials".into(),
                y_label: "evaluation return".into(),
                percentiles: false,
                series: five,
            },
        ],
        notes: vec![
            "The paper's claims are qualitative in our sources (algorithms.md §18, rl/data paper tables of its physical parameters and target postures; the issue's summary of its experiments): the three-link biped learns to walk on level ground and 1° and 4° downhill with timing adaptation and falls without; the five-link biped learns to walk; the learned map's eigenvalues at its fixed point lie inside the unit circle. It gives no trial counts we could quote.".into(),
        ],
    })
}
