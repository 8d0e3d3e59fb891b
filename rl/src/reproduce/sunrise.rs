//! SUNRISE's Gym table (Lee, Laskin, Srinivas & Abbeel, ICML 2021, Table 1; algorithms.md
//! §5): SAC against SUNRISE-SAC at 200k steps on our hopper, walker2d and halfcheetah, each a
//! grid of ordinary `sac` and `sunrise-sac` runs of the same settings (SUNRISE's: Adam 3e-4
//! everywhere, one actor step per update, log-std clamped to [−20, 2], 1,000 steps before
//! the first update), beside the paper's rows; and the noisy-reward ablation, the same runs
//! trained on r + N(0, 1) (`trainer.reward_noise = 1`) and evaluated on the true reward.
//!
//! Table 1's other tasks (Ant, SlimHumanoid-ET) have no environment here, and its other
//! methods (PETS, POPLIN, METRPO, TD3) are not implemented: their cells say so beside the
//! published numbers, never a copied number in our column.

use super::grid::{Cell, CellOutcome, GridOptions};
use super::table::{CurveGroup, Published, ReproTable, Run, Series, Stat, TableCell, TableRow};
use super::walkers::paper_rows;
use crate::RlError;
use crate::run::RunConfig;

/// The paper's task columns and ours (None: no environment).
const TASKS: &[(&str, Option<&str>)] = &[
    ("Cheetah", Some("halfcheetah")),
    ("Walker", Some("walker2d")),
    ("Hopper", Some("hopper")),
    ("Ant", None),
    ("SlimHumanoid-ET", None),
];

/// Our methods: (row label, algorithm, the paper's row).
const METHODS: &[(&str, &str, &str)] =
    &[("SAC", "sac", "SAC"), ("SUNRISE", "sunrise-sac", "SUNRISE")];

/// The reference's seeds (OpenAIGym_SAC/scripts/run_sunrise.sh); more are 1, 2, ...
const REFERENCE_SEEDS: [u64; 4] = [1234, 2341, 3412, 4123];

fn seeds(opts: &GridOptions) -> Vec<u64> {
    let n = opts.seeds.unwrap_or(if opts.quick { 1 } else { 4 });
    (0..n)
        .map(|i| REFERENCE_SEEDS.get(i).copied().unwrap_or(i as u64 + 1))
        .collect()
}

fn envs(opts: &GridOptions) -> Vec<&'static str> {
    TASKS
        .iter()
        .filter_map(|t| t.1)
        .filter(|&e| !opts.quick || e == "hopper")
        .collect()
}

/// Steps per run: the paper's 200k; `--quick` 15k with 64-64 networks.
fn steps(opts: &GridOptions) -> u64 {
    if opts.quick { 15_000 } else { 200_000 }
}

/// A run of `algo` on `env`, SUNRISE's settings for both methods (so the two differ only in
/// the ensemble), with or without noisy training rewards.
fn cell(
    opts: &GridOptions,
    algo: &str,
    env: &str,
    noisy: bool,
    seed: u64,
) -> Result<Cell, RlError> {
    // sunrise-sac's preset is SAC's presets plus SUNRISE's settings; SAC takes the same
    let mut c = RunConfig::preset("sunrise-sac", env)?;
    c.algo = algo.into();
    if algo != "sunrise-sac" {
        c.agent.remove("ensemble");
    }
    c.set_seed(seed);
    c.set_total_steps(steps(opts));
    c.set_trainer("eval_every", if opts.quick { 5_000 } else { 10_000 } as i64);
    if noisy {
        c.set_trainer("reward_noise", 1.0);
    }
    if opts.quick {
        c.set_agent("hidden", toml::Value::Array(vec![64.into(), 64.into()]));
        c.set_trainer("eval_episodes", 5);
    }
    c.resolve()?;
    Ok(Cell::new(
        c,
        &[
            ("a_task", env.into()),
            ("b_method", algo.into()),
            ("c_reward", if noisy { "noisy" } else { "clean" }.into()),
            ("z_seed", format!("s{seed}")),
        ],
    ))
}

/// The `sunrise-gym` grid: SAC and SUNRISE-SAC at 200k steps on hopper, walker2d and
/// halfcheetah, each with true and with noisy rewards r + N(0, 1).
pub fn gym_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let mut cells = Vec::new();
    for noisy in [false, true] {
        for env in envs(opts) {
            for &(_, algo, _) in METHODS {
                for seed in seeds(opts) {
                    cells.push(cell(opts, algo, env, noisy, seed)?);
                }
            }
        }
    }
    Ok(cells)
}

fn published(v: Option<&serde_json::Value>) -> Option<Published> {
    let v = v?;
    Some(Published {
        mean: v.get("mean")?.as_f64()?,
        std: v.get("std").and_then(|s| s.as_f64()),
    })
}

/// The `sunrise-gym` table: final returns beside the paper's Table 1 rows (its other tasks
/// and methods marked not reproduced).
pub fn gym_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let paper = paper_rows(include_str!(
        "../../data/paper-tables/sunrise_table1_gym_200k.json"
    ));
    let paper_cell = |method: &str, task: &str| {
        paper
            .iter()
            .find(|r| r.labels.get("method").and_then(|m| m.as_str()) == Some(method))
            .and_then(|r| published(r.values.get(task)))
    };
    let of = |env: &str, algo: &str, reward: &str| -> Vec<&CellOutcome> {
        outs.iter()
            .filter(|o| {
                o.label("a_task") == env
                    && o.label("b_method") == algo
                    && o.label("c_reward") == reward
            })
            .collect()
    };
    let ran = envs(opts);
    let our_cell = |env: Option<&str>, algo: &str, reward: &str, paper: Option<Published>| match env
    {
        None => TableCell {
            paper,
            note: Some("not reproduced: no environment".into()),
            ..TableCell::default()
        },
        Some(e) if !ran.contains(&e) => TableCell {
            paper,
            note: Some("not run in --quick".into()),
            ..TableCell::default()
        },
        Some(e) => {
            let runs = of(e, algo, reward);
            let pairs: Vec<(u64, f64)> = runs
                .iter()
                .map(|o| (o.seed(), o.summary.final_eval_mean))
                .collect();
            TableCell {
                ours: Stat::of(&pairs),
                paper,
                note: None,
            }
        }
    };
    let mut rows = Vec::new();
    // the paper's methods we do not have, with its numbers
    for r in &paper {
        let method = r
            .labels
            .get("method")
            .and_then(|m| m.as_str())
            .unwrap_or("");
        if METHODS.iter().any(|m| m.2 == method) {
            continue;
        }
        rows.push(TableRow {
            label: format!("{method} (paper)"),
            cells: TASKS
                .iter()
                .map(|&(task, _)| TableCell {
                    paper: published(r.values.get(task)),
                    note: Some("not implemented".into()),
                    ..TableCell::default()
                })
                .collect(),
        });
    }
    for (reward, suffix) in [("clean", ""), ("noisy", ", noisy reward r + N(0, 1)")] {
        for &(label, algo, paper_method) in METHODS {
            rows.push(TableRow {
                label: format!("{label}{suffix}"),
                cells: TASKS
                    .iter()
                    .map(|&(task, env)| {
                        // the paper's Table 1 has the clean rewards only
                        let p = (reward == "clean")
                            .then(|| paper_cell(paper_method, task))
                            .flatten();
                        our_cell(env, algo, reward, p)
                    })
                    .collect(),
            });
        }
    }
    let mut curves = Vec::new();
    for env in &ran {
        for (reward, what) in [("clean", ""), ("noisy", ", noisy training reward")] {
            curves.push(CurveGroup {
                title: format!("SAC and SUNRISE on {env}{what}"),
                x_label: "environment steps".into(),
                y_label: "evaluation return".into(),
                percentiles: false,
                series: METHODS
                    .iter()
                    .map(|&(label, algo, _)| Series {
                        label: label.into(),
                        runs: of(env, algo, reward)
                            .iter()
                            .map(|o| Run {
                                seed: o.seed(),
                                points: o.curve(),
                            })
                            .collect(),
                    })
                    .collect(),
            });
        }
    }
    let quick = if opts.quick { "QUICK: " } else { "" };
    let n = seeds(opts).len();
    Ok(ReproTable {
        grid: "sunrise-gym".into(),
        title: "SUNRISE Table 1: SAC and SUNRISE at 200k steps, and with noisy rewards".into(),
        protocol: vec![
            format!(
                "{quick}{n} seed(s) (the reference's 1234, 2341, 3412, 4123, then 1, 2, ...) per method and task, {} steps each{}; the final evaluation's mean return (10 episodes, §0.3; --quick 5), mean ± std over seeds.",
                steps(opts),
                if opts.quick { ", 64-64 networks" } else { "" }
            ),
            "Both methods run SUNRISE's settings (rl/presets/sunrise-sac/default.toml: Adam 3e-4 for actor, critics and α; one actor step per update; log-std in [−20, 2]; 256-256; batch 256; updates from step 1,000, one per step); SUNRISE adds N = 5 members, β = 0.5, T = 20, λ = 1. The noisy rows train on r + N(0, 1) and are evaluated on r.".into(),
            "The paper's tasks are the MBBL versions of the Gym tasks (1,000-step episodes, its own reward shaping); ours are delayrl's planar walkers (docs/environments.md), so compare the SAC → SUNRISE gap, not the returns.".into(),
        ],
        row_header: "method".into(),
        columns: TASKS.iter().map(|t| t.0.to_string()).collect(),
        rows,
        curves,
        notes: vec![
            "Published figures: rl/data/paper-tables/sunrise_table1_gym_200k.json (Table 1 of the paper; mean ± std over ten runs, the baselines copied by the paper from prior work). The paper has no noisy-reward table on these tasks; its noisy-reward experiment is a figure, so those rows have our numbers only.".into(),
        ],
    })
}
