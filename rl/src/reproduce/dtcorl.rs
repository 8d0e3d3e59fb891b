//! The DT-CORL tables (algorithms.md §15) on our walkers, with their whole pipeline as cells:
//!
//! ```text
//! per task    expert SAC run ─┬─ expert dataset ────────────┐
//!             medium SAC run ─┼─ medium dataset ────────────┼─ medium-expert dataset
//!                             └─ medium-replay dataset      │
//! per dataset one transformer belief over the longest delay (causal: it serves every shorter one)
//! per cell    an offline learner × dataset × delay × setting × seed, evaluated in the delayed env
//! ```
//!
//! - `dtcorl-mujoco`: Table 2 — IQL, CQL, Belief-IQL, Belief-CQL, DT-CORL × hopper, walker2d,
//!   halfcheetah × medium, medium-expert, medium-replay, expert × Δ 4/8/16, constant and
//!   U(1, k); D4RL normalised scores (the datasets record the random policy's return and the
//!   expert run's final evaluation), ours beside the paper's. The datasets are ours (D4RL's
//!   recipe on our walkers), said in the header; Table 1's AntMaze is "not reproduced: no
//!   environment".
//! - `dtcorl-data`: Table 4 — DT-CORL, Belief-CQL, Aug-CQL on halfcheetah-medium at Δ = 8
//!   with 25/50/75/100 % of the dataset's episodes (`trainer.data_fraction`).
//!
//! The paper's CQL/IQL rows of Table 2 don't say whether they see the raw delayed observation
//! or an augmented state; ours act on the newest state that arrived (`cql`, `iql`).

use super::adrl::{group, series};
use super::grid::{
    BELIEF_FILE, BeliefJob, Cell, CellOutcome, DATASET_FILE, DatasetJob, GridOptions, Job,
};
use super::table::{CurveGroup, Published, ReproTable, Stat, TableCell, TableRow};
use super::walkers::{paper_rows, seeds};
use crate::RlError;
use crate::belief::{BeliefFile, BeliefKind};
use crate::dataset::Kind;
use crate::run::RunConfig;

/// A method of the tables: our column / row name, the registered algorithm.
struct Method {
    name: &'static str,
    algo: &'static str,
}

const TABLE2_METHODS: &[Method] = &[
    Method {
        name: "IQL",
        algo: "iql",
    },
    Method {
        name: "CQL",
        algo: "cql",
    },
    Method {
        name: "Belief-IQL",
        algo: "belief-iql",
    },
    Method {
        name: "Belief-CQL",
        algo: "belief-cql",
    },
    Method {
        name: "DT-CORL",
        algo: "dtcorl",
    },
];

const TABLE4_METHODS: &[Method] = &[
    Method {
        name: "DT-CORL",
        algo: "dtcorl",
    },
    Method {
        name: "Belief-CQL",
        algo: "belief-cql",
    },
    Method {
        name: "Aug-CQL",
        algo: "aug-cql",
    },
];

/// Our dataset kinds and the paper's column prefix.
const DATASETS: &[(&str, Kind, &str)] = &[
    ("medium", Kind::Medium, "medium"),
    ("medium-expert", Kind::MediumExpert, "med-expert"),
    ("medium-replay", Kind::MediumReplay, "med-replay"),
    ("expert", Kind::Expert, "expert"),
];

const DELAYS: &[usize] = &[4, 8, 16];
const FRACTIONS: &[f64] = &[0.25, 0.5, 0.75, 1.0];

/// The budgets of a grid: the full one (the paper's 1M gradient steps, D4RL's 1M
/// transitions, SAC's preset budget for the expert) or `--quick`'s smoke run.
struct Budget {
    gradient_steps: u64,
    eval_every: u64,
    dataset_steps: usize,
    /// The expert SAC run (None: the preset's budget); the medium run gets a tenth.
    expert_steps: Option<u64>,
}

fn budget(opts: &GridOptions) -> Budget {
    if opts.quick {
        Budget {
            gradient_steps: 2_000,
            eval_every: 1_000,
            dataset_steps: 5_000,
            expert_steps: Some(10_000),
        }
    } else {
        Budget {
            gradient_steps: 1_000_000,
            eval_every: 10_000,
            dataset_steps: 1_000_000,
            expert_steps: None,
        }
    }
}

fn tasks(opts: &GridOptions, table4: bool) -> Vec<&'static str> {
    match (table4, opts.quick) {
        (true, _) => vec!["halfcheetah"],
        (false, true) => vec!["hopper"],
        (false, false) => vec!["hopper", "walker2d", "halfcheetah"],
    }
}

fn run_id(task: &str, which: &str) -> String {
    format!("{task}_{which}-run")
}
fn dataset_id(task: &str, name: &str) -> String {
    format!("{task}_dataset-{name}")
}
fn belief_id(task: &str, name: &str) -> String {
    format!("{task}_belief-{name}")
}

/// The belief DT-CORL and the Belief-* baselines read: DFBT's transformer at the grid's
/// scale (smaller than the paper's 10 blocks × width 256, which a CPU cannot train here).
fn belief_file(delay: usize, quick: bool) -> BeliefFile {
    let mut f = BeliefFile::default();
    f.belief.kind = BeliefKind::Transformer;
    f.belief.delay = delay;
    if quick {
        (f.belief.ae_hidden, f.belief.latent) = (64, 32);
        (
            f.belief.d_model,
            f.belief.layers,
            f.belief.heads,
            f.belief.d_ff,
        ) = (32, 1, 1, 64);
        (f.train.steps, f.train.batch_size, f.train.lr) = (500, 64, 1e-3);
        f.train.eval_every = 500;
        f.train.eval_windows = 200;
        // 5k transitions are 5 halfcheetah episodes: hold out every second one
        f.train.holdout_every = 2;
    } else {
        (
            f.belief.d_model,
            f.belief.layers,
            f.belief.heads,
            f.belief.d_ff,
        ) = (128, 3, 4, 256);
        (f.train.steps, f.train.lr) = (20_000, 3e-4);
    }
    f
}

/// The pipeline of `task` up to the beliefs, for the datasets `names`.
fn pipeline(
    task: &str,
    names: &[&str],
    max_delay: usize,
    opts: &GridOptions,
    dataset_steps: usize,
) -> Result<Vec<Cell>, RlError> {
    let b = budget(opts);
    let mut cells = Vec::new();
    let mut expert = RunConfig::preset("sac", task)?;
    expert.set_seed(1);
    if let Some(steps) = b.expert_steps {
        expert.set_total_steps(steps);
        expert.set_trainer("eval_every", (steps / 5) as i64);
    }
    let full = expert.total_steps();
    expert.resolve()?;
    // D4RL's medium: a policy at about a third of the expert's return; SAC on our walkers is
    // there after about a tenth of the budget
    let mut medium = RunConfig::preset("sac", task)?;
    medium.set_seed(2);
    medium.set_total_steps(full / 10);
    medium.set_trainer("eval_every", (full / 50).max(1) as i64);
    if opts.quick {
        medium.set_trainer("random_steps", 500);
        medium.set_trainer("update_after", 500);
        expert.set_trainer("random_steps", 2_000);
        expert.set_trainer("update_after", 2_000);
        expert.resolve()?;
    }
    medium.resolve()?;
    cells.push(Cell::new(
        expert,
        &[("a_task", task.into()), ("b_job", "expert-run".into())],
    ));
    cells.push(Cell::new(
        medium,
        &[("a_task", task.into()), ("b_job", "medium-run".into())],
    ));
    let expert_run = run_id(task, "expert");
    for &(name, kind, _) in DATASETS {
        let wanted = names.contains(&name)
            || (names.contains(&"medium-expert") && matches!(name, "medium" | "expert"));
        if !wanted {
            continue;
        }
        let job = match kind {
            Kind::MediumExpert => DatasetJob {
                kind,
                env: None,
                run: None,
                expert_run: Some(expert_run.clone()),
                from: vec![dataset_id(task, "medium"), dataset_id(task, "expert")],
                steps: 0,
                seed: 1,
            },
            _ => DatasetJob {
                kind,
                env: None,
                run: Some(if kind == Kind::Expert {
                    expert_run.clone()
                } else {
                    run_id(task, "medium")
                }),
                expert_run: Some(expert_run.clone()),
                from: Vec::new(),
                steps: dataset_steps,
                seed: 1,
            },
        };
        cells.push(Cell::of(
            Job::Dataset(job),
            &[
                ("a_task", task.into()),
                ("b_job", format!("dataset-{name}")),
            ],
        ));
    }
    for &name in names {
        let cell = Cell::of(
            Job::Belief(BeliefJob {
                dataset: dataset_id(task, name),
                file: belief_file(max_delay, opts.quick),
            }),
            &[("a_task", task.into()), ("b_job", format!("belief-{name}"))],
        );
        debug_assert_eq!(cell.id, belief_id(task, name));
        cells.push(cell);
    }
    Ok(cells)
}

/// One offline learner's cell.
#[allow(clippy::too_many_arguments)]
fn learner_cell(
    opts: &GridOptions,
    task: &str,
    data: &str,
    delay: usize,
    stochastic: bool,
    m: &Method,
    seed: u64,
    fraction: Option<f64>,
) -> Result<Cell, RlError> {
    let b = budget(opts);
    let belief = m.algo.starts_with("belief-") || m.algo == "dtcorl";
    let env = format!(
        "{task}:delay={delay}{}{}",
        if belief { ",start=masked" } else { "" },
        if stochastic { ",stochastic=iid" } else { "" }
    );
    let mut c = RunConfig::preset(m.algo, &env)?;
    c.set_seed(seed);
    c.set_total_steps(b.gradient_steps);
    c.set_trainer("eval_every", b.eval_every as i64);
    c.set_trainer(
        "dataset",
        format!("@cells/{}/{DATASET_FILE}", dataset_id(task, data)),
    );
    if let Some(f) = fraction {
        c.set_trainer("data_fraction", f);
    }
    if belief {
        c.set_agent(
            "belief",
            format!("@cells/{}/{BELIEF_FILE}", belief_id(task, data)),
        );
    }
    if opts.quick {
        // a smoke run: CI-sized networks, 5 samples of each kind per CQL state
        quick_networks(&mut c, m.algo);
    }
    c.resolve()?;
    let mut labels = vec![
        ("a_task", task.to_string()),
        ("b_data", data.to_string()),
        ("c_delay", format!("d{delay}")),
        (
            "d_setting",
            if stochastic {
                "stochastic".into()
            } else {
                "deterministic".into()
            },
        ),
        ("e_method", m.name.to_string()),
        ("f_seed", format!("s{seed}")),
    ];
    if let Some(f) = fraction {
        labels.insert(2, ("b_fraction", format!("p{}", (f * 100.0).round())));
    }
    Ok(Cell::new(c, &labels))
}

fn quick_networks(c: &mut RunConfig, algo: &str) {
    let small = toml::Value::Array(vec![64.into(), 64.into()]);
    let cql = |t: &mut toml::Table| {
        t.insert("actor_hidden".into(), small.clone());
        t.insert("critic_hidden".into(), small.clone());
        t.insert("cql_samples".into(), 5.into());
        t.insert("actor_lr".into(), 3e-4.into());
    };
    match algo {
        "dtcorl" => {
            let mut t = toml::Table::new();
            cql(&mut t);
            c.set_agent("cql", t);
            for (k, v) in [
                ("regenerate_every", 500),
                ("regeneration_windows", 200),
                ("belief_steps", 50),
                ("belief_batch", 64),
                ("holdout_every", 2),
            ] {
                c.set_agent(k, v);
            }
        }
        a if a.ends_with("cql") => cql(&mut c.agent),
        _ => c.set_agent("hidden", small),
    }
}

fn delays(opts: &GridOptions) -> &'static [usize] {
    if opts.quick { &[8] } else { DELAYS }
}

fn settings(opts: &GridOptions) -> &'static [bool] {
    if opts.quick { &[false] } else { &[false, true] }
}

fn table2_datasets(opts: &GridOptions) -> Vec<&'static str> {
    if opts.quick {
        vec!["medium"]
    } else {
        DATASETS.iter().map(|d| d.0).collect()
    }
}

/// The `dtcorl-mujoco` grid: per task the expert and medium SAC runs, the datasets, one
/// belief per dataset, then IQL, CQL, Belief-IQL, Belief-CQL, DT-CORL × dataset × Δ 4/8/16
/// × constant and U(1, k) × seed; phases assigned.
pub fn mujoco_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let mut cells = Vec::new();
    let names = table2_datasets(opts);
    let max_delay = *delays(opts).last().expect("delays");
    for task in tasks(opts, false) {
        cells.extend(pipeline(
            task,
            &names,
            max_delay,
            opts,
            budget(opts).dataset_steps,
        )?);
        for &data in &names {
            for &stochastic in settings(opts) {
                for &d in delays(opts) {
                    for m in TABLE2_METHODS {
                        for seed in seeds(opts) {
                            cells.push(learner_cell(
                                opts, task, data, d, stochastic, m, seed, None,
                            )?);
                        }
                    }
                }
            }
        }
    }
    super::grid::assign_phases(&mut cells);
    Ok(cells)
}

/// The `dtcorl-data` grid: the halfcheetah-medium pipeline, then DT-CORL, Belief-CQL and
/// Aug-CQL at Δ = 8 on 25/50/75/100 % of the dataset's episodes (25 and 100 % with `--quick`).
pub fn data_cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let task = "halfcheetah";
    // --quick: 20 halfcheetah episodes, so that a quarter of them still splits into
    // training and held-out episodes
    let steps = budget(opts).dataset_steps.max(20_000);
    let mut cells = pipeline(task, &["medium"], 8, opts, steps)?;
    let fractions: &[f64] = if opts.quick { &[0.25, 1.0] } else { FRACTIONS };
    for &f in fractions {
        for m in TABLE4_METHODS {
            for seed in seeds(opts) {
                cells.push(learner_cell(
                    opts,
                    task,
                    "medium",
                    8,
                    false,
                    m,
                    seed,
                    Some(f),
                )?);
            }
        }
    }
    super::grid::assign_phases(&mut cells);
    Ok(cells)
}

/// The final normalised scores of `runs` (per seed).
fn scores(runs: &[&CellOutcome]) -> Vec<(u64, f64)> {
    runs.iter()
        .filter_map(|o| Some((o.seed(), o.summary.final_normalised_score?)))
        .collect()
}

fn paper_task(task: &str) -> &'static str {
    match task {
        "hopper" => "Hopper",
        "walker2d" => "Walker2d",
        _ => "HalfCheetah",
    }
}

fn budget_line(opts: &GridOptions, table4: bool) -> String {
    let b = budget(opts);
    format!(
        "{}{} seed(s) per cell, {} gradient steps per learner, evaluated every {} steps on 10 episodes of the delayed env (§0.3); datasets of {} transitions recorded with D4RL's recipe on OUR walkers (not D4RL's MuJoCo files): medium = a SAC run at a tenth of the expert's budget, expert = the delay-free SAC expert, medium-replay = the medium run's replay, medium-expert = both; D4RL normalised score 100 (R − R_random) / (R_expert − R_random) with R_expert the expert run's final evaluation and R_random 100 uniform episodes{}.",
        if opts.quick {
            "QUICK (--quick: a smoke run, not the table; CI-sized networks): "
        } else {
            ""
        },
        seeds(opts).len(),
        b.gradient_steps,
        b.eval_every,
        if table4 {
            b.dataset_steps.max(20_000)
        } else {
            b.dataset_steps
        },
        if table4 {
            "; Δ = 8 (the paper's Table 4 does not state it: its 100 % row equals Table 2's Δ = 8 cells)"
        } else {
            ""
        }
    )
}

fn belief_line(opts: &GridOptions) -> String {
    let f = belief_file(16, opts.quick);
    format!(
        "Beliefs: one transformer per dataset over the longest delay (blocks {}, heads {}, width {}, autoencoder {} → {}; {} Adam(W) steps at lr {}), smaller than the paper's 10 × 4 × 256; DT-CORL trains it on as in v1 (`belief_steps` per regeneration until `belief_train_until`), the Belief-* baselines keep it frozen. Belief methods start masked (start=masked), the others with random start actions.",
        f.belief.layers,
        f.belief.heads,
        f.belief.d_model,
        f.belief.ae_hidden,
        f.belief.latent,
        f.train.steps,
        f.train.lr
    )
}

/// The `dtcorl-mujoco` table: D4RL normalised scores beside the paper's Table 2.
pub fn mujoco_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let paper = paper_rows(include_str!(
        "../../data/paper-tables/dtcorl_d4rl_mujoco_normalized_table2.json"
    ));
    let names = table2_datasets(opts);
    let mut columns = Vec::new();
    for &name in &names {
        let short = DATASETS.iter().find(|d| d.0 == name).expect("known").2;
        for &d in delays(opts) {
            columns.push((name, d, format!("{short}:{d}")));
        }
    }
    let label_of = |r: &super::walkers::PaperRow, k: &str| -> String {
        r.labels
            .get(k)
            .and_then(|v| v.as_str())
            .unwrap_or("")
            .to_string()
    };
    let mut rows = Vec::new();
    let mut curves = Vec::new();
    for &stochastic in settings(opts) {
        let setting = if stochastic {
            "stochastic"
        } else {
            "deterministic"
        };
        for task in tasks(opts, false) {
            for m in TABLE2_METHODS {
                let prow = paper.iter().find(|r| {
                    label_of(r, "delay_setting") == setting
                        && label_of(r, "task") == paper_task(task)
                        && label_of(r, "method") == m.name
                });
                let mut cells = Vec::new();
                for (data, d, col) in &columns {
                    let runs = group(
                        outs,
                        &[
                            ("a_task", task),
                            ("b_data", data),
                            ("c_delay", &format!("d{d}")),
                            ("d_setting", setting),
                            ("e_method", m.name),
                        ],
                    );
                    cells.push(TableCell {
                        ours: Stat::of(&scores(&runs)),
                        paper: prow
                            .and_then(|r| r.values.get(col.as_str()))
                            .and_then(|v| v.as_f64())
                            .map(|mean| Published { mean, std: None }),
                        note: None,
                    });
                }
                rows.push(TableRow {
                    label: format!("{setting}, {}, {}", paper_task(task), m.name),
                    cells,
                });
            }
            for (data, d, col) in &columns {
                let mut series_here = Vec::new();
                for m in TABLE2_METHODS {
                    let runs = group(
                        outs,
                        &[
                            ("a_task", task),
                            ("b_data", data),
                            ("c_delay", &format!("d{d}")),
                            ("d_setting", setting),
                            ("e_method", m.name),
                        ],
                    );
                    series_here.push(series(m.name, &runs, 1.0));
                }
                curves.push(CurveGroup {
                    title: format!("{setting}, {} {col}", paper_task(task)),
                    x_label: "gradient steps".into(),
                    y_label: "evaluation return".into(),
                    percentiles: false,
                    series: series_here,
                });
            }
        }
    }
    let mut notes = vec![
        "Paper figures: Table 2 of the DT-CORL slides (rl/data/paper-tables/dtcorl_d4rl_mujoco_normalized_table2.json), on D4RL's MuJoCo datasets: a reference for the ordering, not for the values, since our datasets are our own walkers'. The paper gives its IQL / CQL rows for Hopper only, and does not say whether they see the raw delayed observation; ours act on the newest state that arrived.".to_string(),
        "Not reproduced: no environment — Table 1 (D4RL AntMaze umaze, umaze-diverse, medium-play, large-play: no AntMaze in delayrl).".into(),
        "DT-CORL is v1 (algorithms.md §15); v2 (`variant = \"v2\"`) is not in this grid.".into(),
    ];
    if opts.quick {
        notes.push("--quick leaves out walker2d, halfcheetah, the medium-expert, medium-replay and expert datasets, Δ 4 and 16 and the stochastic rows.".into());
    }
    Ok(ReproTable {
        grid: "dtcorl-mujoco".into(),
        title: "DT-CORL Table 2: normalised score (%) of offline learners trained on delay-free data, deployed with delays".into(),
        protocol: vec![budget_line(opts, false), belief_line(opts)],
        row_header: "setting, task, method".into(),
        columns: columns.into_iter().map(|c| c.2).collect(),
        rows,
        curves,
        notes,
    })
}

/// The `dtcorl-data` table: normalised scores per data fraction beside the paper's Table 4.
pub fn data_table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let paper = paper_rows(include_str!(
        "../../data/paper-tables/dtcorl_data_availability_halfcheetah_medium_table4.json"
    ));
    let fractions: &[f64] = if opts.quick { &[0.25, 1.0] } else { FRACTIONS };
    let mut rows = Vec::new();
    let mut curves = Vec::new();
    for &f in fractions {
        let pct = (f * 100.0).round() as u64;
        let prow = paper.iter().find(|r| {
            r.labels
                .get("data_fraction_percent")
                .and_then(|v| v.as_u64())
                == Some(pct)
        });
        let mut cells = Vec::new();
        let mut series_here = Vec::new();
        for m in TABLE4_METHODS {
            let runs = group(
                outs,
                &[("b_fraction", &format!("p{pct}")), ("e_method", m.name)],
            );
            cells.push(TableCell {
                ours: Stat::of(&scores(&runs)),
                paper: prow
                    .and_then(|r| r.values.get(m.name))
                    .and_then(|v| v.as_f64())
                    .map(|mean| Published { mean, std: None }),
                note: None,
            });
            series_here.push(series(m.name, &runs, 1.0));
        }
        rows.push(TableRow {
            label: format!("{pct} %"),
            cells,
        });
        curves.push(CurveGroup {
            title: format!("halfcheetah-medium, {pct} % of the data, Δ = 8"),
            x_label: "gradient steps".into(),
            y_label: "evaluation return".into(),
            percentiles: false,
            series: series_here,
        });
    }
    Ok(ReproTable {
        grid: "dtcorl-data".into(),
        title: "DT-CORL Table 4: normalised score (%) with 25 / 50 / 75 / 100 % of halfcheetah-medium, Δ = 8".into(),
        protocol: vec![budget_line(opts, true), belief_line(opts)],
        row_header: "data".into(),
        columns: TABLE4_METHODS.iter().map(|m| m.name.to_string()).collect(),
        rows,
        curves,
        notes: vec![
            "Paper figures: Table 4 of the DT-CORL slides (rl/data/paper-tables/dtcorl_data_availability_halfcheetah_medium_table4.json), on D4RL's HalfCheetah-medium-v2; ours on our walker's medium dataset. A fraction keeps a seeded random subset of whole episodes (trainer.data_fraction).".into(),
        ],
    })
}
