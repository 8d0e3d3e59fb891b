//! The ARS paper's studies (Mania, Guy & Recht, NeurIPS 2018; algorithms.md §7), each a grid
//! of ordinary `ars` runs:
//!
//! - `ars-lqr`: ARS V1-t on the LQR (Dean et al.'s system) against the Riccati optimum the env
//!   computes: the final evaluation, its relative cost, and the samples until the evaluated
//!   return first comes within 5 % of the optimum.
//! - `ars-walkers`: the Table 2 analogue, the maximum average reward of V1, V1-t, V2 and V2-t
//!   over seeds on our hopper, walker2d and halfcheetah beside the paper's maximum over every
//!   version and hyperparameter set (Swimmer, Ant, Humanoid: no environment here).
//! - `ars-seeds`: the paper's many-seeds study, V2-t on the hopper over 100 seeds: percentiles
//!   of the final evaluation and the median learning curve with 10–90 % and 25–75 % bands.

use super::grid::{Cell, CellOutcome, GridOptions};
use super::table::{
    CurveGroup, Published, ReproTable, Run, Series, Stat, TableCell, TableRow, percentile,
};
use super::walkers::paper_rows;
use crate::RlError;
use crate::run::RunConfig;

fn seeds(opts: &GridOptions, default: usize) -> Vec<u64> {
    (1..=opts.seeds.unwrap_or(default) as u64).collect()
}

fn quick_tag(opts: &GridOptions) -> &'static str {
    if opts.quick { "QUICK: " } else { "" }
}

/// An `ars` run of the env's preset with `variant` (None: the preset's), seed and budget.
fn ars_cell(
    env: &str,
    variant: Option<&str>,
    seed: u64,
    steps: u64,
    labels: &[(&str, String)],
) -> Result<Cell, RlError> {
    let mut c = RunConfig::preset("ars", env)?;
    if let Some(v) = variant {
        c.set_agent("variant", v);
    }
    c.set_seed(seed);
    c.set_total_steps(steps);
    c.resolve()?;
    let mut labels = labels.to_vec();
    labels.push(("z_seed", format!("s{seed}")));
    Ok(Cell::new(c, &labels))
}

fn curve_runs(outs: &[&CellOutcome]) -> Vec<Run> {
    outs.iter()
        .map(|o| Run {
            seed: o.seed(),
            points: o.curve(),
        })
        .collect()
}

/// One number in a table cell (a statistic over seeds, shown without a spread).
fn single(value: f64) -> TableCell {
    TableCell {
        ours: Stat::of(&[(0, value)]),
        ..TableCell::default()
    }
}

// ---- ars-lqr ------------------------------------------------------------------------------

const LQR_HORIZON: f64 = 300.0;

/// The `ars-lqr` grid: ARS V1-t on the LQR, 3,000,000 samples and 5 seeds (1,000,000 and 2
/// with `--quick`), seeds overridable by `--seeds`.
pub fn lqr_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let steps = if opts.quick { 1_000_000 } else { 3_000_000 };
    let n = if opts.quick { 2 } else { 5 };
    seeds(opts, n)
        .into_iter()
        .map(|s| ars_cell("lqr", None, s, steps, &[("a_method", "ARS V1-t".into())]))
        .collect()
}

/// The `ars-lqr` table: the final evaluation against the Riccati optimum, its relative cost,
/// and the samples until the evaluated return first comes within 5 % of the optimum.
pub fn lqr_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let optimal = |o: &CellOutcome| o.summary.optimal_return.unwrap_or(f64::NAN);
    let per_seed = |f: &dyn Fn(&CellOutcome) -> f64| TableCell {
        ours: Stat::of(&outs.iter().map(|o| (o.seed(), f(o))).collect::<Vec<_>>()),
        ..TableCell::default()
    };
    // the first evaluation within 5 % of the optimal cost (returns are negative costs)
    let reached: Vec<(u64, f64)> = outs
        .iter()
        .filter_map(|o| {
            let target = 1.05 * optimal(o);
            o.evals
                .iter()
                .find(|e| e.mean >= target)
                .map(|e| (o.seed(), e.step as f64))
        })
        .collect();
    let note =
        (reached.len() < outs.len()).then(|| format!("{} of {} seeds", reached.len(), outs.len()));
    let reach = |scale: f64| TableCell {
        ours: Stat::of(
            &reached
                .iter()
                .map(|&(s, steps)| (s, steps / scale))
                .collect::<Vec<_>>(),
        ),
        note: note.clone(),
        ..TableCell::default()
    };
    let steps = if opts.quick { "1M" } else { "3M" };
    Ok(ReproTable {
        grid: "ars-lqr".into(),
        title: "ARS on the LQR: a static linear policy against the Riccati optimum".into(),
        protocol: vec![
            format!(
                "{}{} seed(s) of ARS V1-t (rl/presets/ars/lqr.toml: α 0.005, ν 0.01, N 16, b 8), {steps} steps each, on Dean et al.'s 3-state system (horizon 300, noise σ_w = 1, x₀ ~ N(0, I)).",
                quick_tag(opts),
                outs.len()
            ),
            "Evaluation: 100 rollouts of the learned M every 50 iterations. The optimum is the env's: the expected return of the optimal stationary gain K* (Riccati), exact, not sampled.".into(),
        ],
        row_header: "measure".into(),
        columns: vec!["ARS V1-t".into()],
        rows: vec![
            TableRow {
                label: "final evaluation return".into(),
                cells: vec![per_seed(&|o| o.summary.final_eval_mean)],
            },
            TableRow {
                label: "optimal return (K*)".into(),
                cells: vec![per_seed(&optimal)],
            },
            TableRow {
                label: "relative cost of the final evaluation, % above the optimum".into(),
                cells: vec![per_seed(&|o| {
                    100.0 * (o.summary.final_eval_mean / optimal(o) - 1.0)
                })],
            },
            TableRow {
                label: "timesteps until an evaluation is within 5 % of the optimum".into(),
                cells: vec![reach(1.0)],
            },
            TableRow {
                label: "episodes until then".into(),
                cells: vec![reach(LQR_HORIZON)],
            },
        ],
        curves: vec![CurveGroup {
            title: "ARS V1-t on the LQR".into(),
            x_label: "environment steps".into(),
            y_label: "evaluation return".into(),
            percentiles: false,
            series: vec![Series {
                label: "ARS V1-t".into(),
                runs: curve_runs(&outs.iter().collect::<Vec<_>>()),
            }],
        }],
        notes: vec![
            "The paper shows its LQR results as figures (relative cost and stability frequency against samples, beside nominal control, LSPI and policy gradients), not as a table: there is no published number to place beside ours.".into(),
            "The evaluations are sampled (100 rollouts); the learning test (rl/tests/learning/ars.rs) checks the exact average cost J(K) of the learned gain instead: within 5 % of J* (docs/learning.md).".into(),
        ],
    })
}

// ---- ars-walkers --------------------------------------------------------------------------

const VARIANTS: &[(&str, &str)] = &[
    ("V1", "v1"),
    ("V1-t", "v1-t"),
    ("V2", "v2"),
    ("V2-t", "v2-t"),
];
/// (paper task, our env)
const WALKER_TASKS: &[(&str, Option<&str>)] = &[
    ("Swimmer-v1", None),
    ("Hopper-v1", Some("hopper")),
    ("HalfCheetah-v1", Some("halfcheetah")),
    ("Walker2d-v1", Some("walker2d")),
    ("Ant-v1", None),
    ("Humanoid-v1", None),
];

fn walker_envs(opts: &GridOptions) -> Vec<&'static str> {
    WALKER_TASKS
        .iter()
        .filter_map(|t| t.1)
        .filter(|&e| !opts.quick || e == "hopper")
        .collect()
}

/// The `ars-walkers` grid: ARS V1, V1-t, V2, V2-t on hopper, walker2d, halfcheetah,
/// 2,000,000 samples and 3 seeds (100,000 and 1 with `--quick`).
pub fn walkers_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let steps = if opts.quick { 100_000 } else { 2_000_000 };
    let n = if opts.quick { 1 } else { 3 };
    let mut cells = Vec::new();
    for env in walker_envs(opts) {
        for &(name, variant) in VARIANTS {
            for seed in seeds(opts, n) {
                cells.push(ars_cell(
                    env,
                    Some(variant),
                    seed,
                    steps,
                    &[("a_task", env.into()), ("b_variant", name.into())],
                )?);
            }
        }
    }
    Ok(cells)
}

/// The `ars-walkers` table: each version's maximum average reward over seeds beside the
/// paper's Table 2 maximum.
pub fn walkers_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let paper = paper_rows(include_str!(
        "../../data/paper-tables/ars_table2_max_reward.json"
    ));
    let of = |env: &str, variant: Option<&str>| -> Vec<&CellOutcome> {
        outs.iter()
            .filter(|o| {
                o.label("a_task") == env && variant.is_none_or(|v| o.label("b_variant") == v)
            })
            .collect()
    };
    // the paper's statistic: the maximum average reward over seeds (its evaluations)
    let best = |cells: &[&CellOutcome]| {
        cells
            .iter()
            .map(|o| o.summary.best_eval_mean)
            .fold(None, |m: Option<f64>, v| Some(m.map_or(v, |m| m.max(v))))
    };
    let mut rows = Vec::new();
    let mut curves = Vec::new();
    for &(task, env) in WALKER_TASKS {
        let published = paper
            .iter()
            .find(|r| r.labels.get("task").and_then(|t| t.as_str()) == Some(task))
            .and_then(|r| r.values.get("ARS").and_then(|v| v.as_f64()))
            .map(|mean| Published { mean, std: None });
        let Some(env) = env.filter(|e| walker_envs(opts).contains(e)) else {
            let why = if env.is_some() {
                "not run in --quick"
            } else {
                "not reproduced: no environment"
            };
            let mut cells: Vec<TableCell> = VARIANTS
                .iter()
                .map(|_| TableCell {
                    note: Some(why.into()),
                    ..TableCell::default()
                })
                .collect();
            cells.push(TableCell {
                note: Some(why.into()),
                paper: published,
                ..TableCell::default()
            });
            rows.push(TableRow {
                label: task.into(),
                cells,
            });
            continue;
        };
        let mut cells: Vec<TableCell> = VARIANTS
            .iter()
            .map(|&(name, _)| match best(&of(env, Some(name))) {
                Some(v) => single(v),
                None => TableCell::default(),
            })
            .collect();
        cells.push(TableCell {
            paper: published,
            ..best(&of(env, None)).map(single).unwrap_or_default()
        });
        rows.push(TableRow {
            label: format!("{task} (ours: {env})"),
            cells,
        });
        curves.push(CurveGroup {
            title: format!("ARS on {env}"),
            x_label: "environment steps".into(),
            y_label: "evaluation return".into(),
            percentiles: false,
            series: VARIANTS
                .iter()
                .map(|&(name, _)| Series {
                    label: name.into(),
                    runs: curve_runs(&of(env, Some(name))),
                })
                .collect(),
        });
    }
    let mut columns: Vec<String> = VARIANTS.iter().map(|v| v.0.to_string()).collect();
    columns.push("max over versions (paper)".into());
    let n = seeds(opts, if opts.quick { 1 } else { 3 }).len();
    Ok(ReproTable {
        grid: "ars-walkers".into(),
        title: "ARS Table 2: maximum average reward of V1, V1-t, V2 and V2-t".into(),
        protocol: vec![
            format!(
                "{}{n} seed(s) per version, {} steps each, the env's ARS preset (rl/presets/ars/: α 0.02, ν 0.03, N 8, b 4 for the -t versions, shift 1 on hopper and walker2d) with the version swapped in; each number is the best evaluation (100 rollouts) over the seeds.",
                quick_tag(opts),
                if opts.quick { "100k" } else { "2M" }
            ),
            "The paper's number is the maximum over every version, every hyperparameter set of its grid and three seeds, on MuJoCo's -v1 tasks; ours are one hyperparameter set on our planar walkers (docs/environments.md), so the comparison is of magnitude, not a replication of MuJoCo returns.".into(),
        ],
        row_header: "task".into(),
        columns,
        rows,
        curves,
        notes: vec![
            "Published figures: rl/data/paper-tables/ars_table2_max_reward.json (Table 2 of the paper).".into(),
        ],
    })
}

// ---- ars-seeds ----------------------------------------------------------------------------

/// The `ars-seeds` grid: ARS V2-t on the hopper, 1,000,000 samples over 100 seeds (100,000
/// and 10 with `--quick`).
pub fn seeds_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let steps = if opts.quick { 100_000 } else { 1_000_000 };
    let n = if opts.quick { 10 } else { 100 };
    seeds(opts, n)
        .into_iter()
        .map(|s| ars_cell("hopper", None, s, steps, &[("a_method", "ARS V2-t".into())]))
        .collect()
}

/// The `ars-seeds` table: percentiles of the final evaluation over seeds and the median
/// learning curve with 10–90 % and 25–75 % bands.
pub fn seeds_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let mut finals: Vec<f64> = outs.iter().map(|o| o.summary.final_eval_mean).collect();
    finals.sort_by(f64::total_cmp);
    let q = |p: f64| percentile(&finals, p);
    let share = |threshold: f64| {
        100.0 * finals.iter().filter(|&&r| r >= threshold).count() as f64 / finals.len() as f64
    };
    let mut rows: Vec<TableRow> = [
        ("10th percentile", 0.1),
        ("25th percentile", 0.25),
        ("median", 0.5),
        ("75th percentile", 0.75),
        ("90th percentile", 0.9),
    ]
    .iter()
    .map(|&(label, p)| TableRow {
        label: format!("final evaluation, {label}"),
        cells: vec![single(q(p))],
    })
    .collect();
    for threshold in [1000.0, 2000.0, 3000.0] {
        rows.push(TableRow {
            label: format!("% of seeds whose final evaluation reaches {threshold:.0}"),
            cells: vec![single(share(threshold))],
        });
    }
    Ok(ReproTable {
        grid: "ars-seeds".into(),
        title: "ARS over many seeds: V2-t on the hopper".into(),
        protocol: vec![
            format!(
                "{}{} seeds of ARS V2-t (rl/presets/ars/hopper.toml), {} steps each; evaluation: 100 rollouts every 10 iterations.",
                quick_tag(opts),
                outs.len(),
                if opts.quick { "100k" } else { "1M" }
            ),
            "The paper's study (its Figure 1) runs 100 seeds on MuJoCo's tasks to show how widely random search's outcome varies with the seed; ours does the same on our hopper. The curve is the median over seeds with the 25–75 % and 10–90 % bands.".into(),
        ],
        row_header: "statistic over seeds".into(),
        columns: vec!["ARS V2-t".into()],
        rows,
        curves: vec![CurveGroup {
            title: "ARS V2-t on hopper, every seed".into(),
            x_label: "environment steps".into(),
            y_label: "evaluation return".into(),
            percentiles: true,
            series: vec![Series {
                label: "ARS V2-t".into(),
                runs: curve_runs(&outs.iter().collect::<Vec<_>>()),
            }],
        }],
        notes: vec![],
    })
}
