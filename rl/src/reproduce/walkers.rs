//! The delayed-walker tables of the AD-RL, VDPO and DFBT papers (algorithms.md §0.3, §12–14,
//! §16) share one grid: methods × our Hopper/Walker2d/HalfCheetah × delays × seeds, each
//! method's run normalised by the delay-free SAC of the same task and seed (Ret_df, a cell of
//! the grid) and the uniform policy (Ret_rand):
//!
//! ```text
//! Ret_nor = (Ret_alg − Ret_rand) / (Ret_df − Ret_rand)          (§0.3)
//! ```
//!
//! A `WalkerGrid` names the methods, the delays (constant, or U(1, k) staleness) and the
//! paper's table; `cells` builds the cells and `table` the normalised table beside the
//! paper's, with the paper's other tasks as "not reproduced: no environment" rows and the
//! methods we do not have as "not implemented" cells (never a copied paper number in our
//! column). `steps_table` is VDPO's sample-efficiency statistic on the same cells.
//!
//! The belief methods read a belief trained offline (DFBT-SAC the direct transformer, D-SAC
//! the recursive model); with `beliefs`, the grid holds their pipeline as cells: a medium SAC
//! run, D4RL-style datasets of the task (random, medium, expert: the delay-free SAC of seed
//! 1), their concatenation, and one belief of each kind per delay, which every seed's run
//! reads.

use std::collections::BTreeMap;

use super::adrl::{group, series};
use super::grid::{BELIEF_FILE, BeliefJob, Cell, CellOutcome, DatasetJob, GridOptions, Job};
use super::table::{CurveGroup, Published, ReproTable, Stat, TableCell, TableRow};
use crate::RlError;
use crate::belief::{BeliefFile, BeliefKind};
use crate::dataset::Kind;
use crate::rollout::{FixedPolicy, run_fixed_policy};
use crate::run::RunConfig;

/// A column of a walker table.
#[derive(Clone, Copy)]
pub(super) struct Method {
    /// Our column's name.
    pub name: &'static str,
    /// The registered algorithm; None: not implemented in delayrl (the cell says so).
    pub algo: Option<&'static str>,
    /// The paper's column.
    pub paper: &'static str,
}

/// The belief methods' pipeline (DFBT's tables).
pub(super) struct Beliefs {
    /// Transitions per dataset (D4RL: 1M each).
    pub dataset_steps: usize,
    pub quick_dataset_steps: usize,
}

/// One delayed-walker table.
pub(super) struct WalkerGrid {
    pub name: &'static str,
    pub title: &'static str,
    pub methods: &'static [Method],
    pub delays: &'static [usize],
    pub quick_delays: &'static [usize],
    /// U(1, Δ) i.i.d. staleness instead of a constant delay (DFBT's stochastic table).
    pub stochastic: bool,
    /// The paper's task names' suffix (`-v4`, `-v2`).
    pub version: &'static str,
    /// The bundled paper table (rl/data/paper-tables) and where it comes from.
    pub paper: &'static str,
    pub paper_note: &'static str,
    pub beliefs: Option<Beliefs>,
}

/// Our tasks (quick: hopper only).
pub(super) fn tasks(opts: &GridOptions) -> Vec<&'static str> {
    if opts.quick {
        vec!["hopper"]
    } else {
        vec!["hopper", "walker2d", "halfcheetah"]
    }
}

/// The paper's name of our task.
fn paper_task(task: &str, version: &str) -> String {
    let name = match task {
        "hopper" => "Hopper",
        "walker2d" => "Walker2d",
        "halfcheetah" => "HalfCheetah",
        other => other,
    };
    format!("{name}{version}")
}

pub(super) fn seeds(opts: &GridOptions) -> Vec<u64> {
    let n = opts.seeds.unwrap_or(if opts.quick { 1 } else { 5 });
    (1..=n as u64).collect()
}

impl WalkerGrid {
    fn delays(&self, opts: &GridOptions) -> &'static [usize] {
        if opts.quick {
            self.quick_delays
        } else {
            self.delays
        }
    }

    fn delay_label(&self, d: usize) -> String {
        format!("d{d}")
    }

    fn delay_text(&self, d: usize) -> String {
        if self.stochastic {
            format!("Δ ~ U(1, {d})")
        } else {
            format!("Δ = {d}")
        }
    }
}

/// The id of the delay-free SAC cell of `task` and `seed` (Ret_df, DIDA's expert, the expert
/// dataset's policy).
fn reference_id(task: &str, seed: u64) -> String {
    format!("{task}_d0_SAC-delay-free_s{seed}")
}

/// `--quick`'s budget: 10k steps with 2k of warm-up, evaluated every 2k.
fn quick_budget(c: &mut RunConfig, steps: u64) {
    c.set_total_steps(steps);
    c.set_trainer("random_steps", 2_000);
    c.set_trainer("update_after", 2_000);
    c.set_trainer("eval_every", 2_000);
}

const QUICK_STEPS: u64 = 10_000;

/// The belief of `kind` a grid trains at delay `d`: the paper's model (10 blocks, 4 heads,
/// width 256) costs hours per thousand steps at Δ = 128 on a CPU, so the full grid states a
/// smaller one (belief_summary says which).
fn belief_file(kind: BeliefKind, d: usize, quick: bool) -> BeliefFile {
    let mut f = BeliefFile::default();
    f.belief.kind = kind;
    f.belief.delay = d;
    if quick {
        (f.belief.ae_hidden, f.belief.latent) = (64, 32);
        (
            f.belief.d_model,
            f.belief.layers,
            f.belief.heads,
            f.belief.d_ff,
        ) = (32, 1, 1, 64);
        f.belief.dynamics_hidden = vec![64, 64];
        (f.train.steps, f.train.batch_size, f.train.lr) = (1_000, 64, 1e-3);
        f.train.eval_every = 500;
        f.train.eval_windows = 200;
    } else {
        (
            f.belief.d_model,
            f.belief.layers,
            f.belief.heads,
            f.belief.d_ff,
        ) = (128, 3, 4, 256);
        f.train.steps = 20_000;
        f.train.batch_size = if d > 32 { 64 } else { 256 };
        f.train.lr = 3e-4;
    }
    f
}

fn belief_summary(quick: bool) -> String {
    let f = belief_file(BeliefKind::Transformer, 8, quick);
    format!(
        "Beliefs (trained offline on the task's random + medium + expert datasets, one per delay, shared by the seeds): the direct transformer (blocks {}, heads {}, width {}) and the recursive model f(z, a) (hidden {:?}) on an autoencoder {} → {}; {} AdamW steps at lr {} (batch {}; 64 at Δ > 32). This is smaller than the paper's 10 blocks × 4 heads × width 256 trained 1,000 epochs, which a CPU cannot train at Δ = 128 (docs/benchmarks.md).",
        f.belief.layers,
        f.belief.heads,
        f.belief.d_model,
        f.belief.dynamics_hidden,
        f.belief.ae_hidden,
        f.belief.latent,
        f.train.steps,
        f.train.lr,
        f.train.batch_size
    )
}

fn belief_id(task: &str, kind: BeliefKind, d: usize) -> String {
    format!("{task}_belief_{}_d{d}", kind.name())
}

/// The pipeline's cells for `task`: a medium SAC run, the datasets, the beliefs.
fn belief_cells(
    g: &WalkerGrid,
    b: &Beliefs,
    opts: &GridOptions,
    task: &str,
) -> Result<Vec<Cell>, RlError> {
    let mut cells = Vec::new();
    let full_steps = RunConfig::preset("sac", task)?.total_steps();
    // D4RL's medium: a policy at about a third of the expert's return; SAC on our walkers
    // is there after about a tenth of the budget
    let mut medium = RunConfig::preset("sac", task)?;
    medium.set_seed(1);
    if opts.quick {
        quick_budget(&mut medium, QUICK_STEPS / 2);
    } else {
        medium.set_total_steps(full_steps / 10);
    }
    medium.resolve()?;
    let medium_id = format!("{task}_medium-run");
    cells.push(Cell::new(
        medium,
        &[("a_task", task.into()), ("b_job", "medium-run".into())],
    ));
    let steps = if opts.quick {
        b.quick_dataset_steps
    } else {
        b.dataset_steps
    };
    let expert = reference_id(task, 1);
    let datasets = [
        ("random", Kind::Random, None),
        ("medium", Kind::Medium, Some(medium_id)),
        ("expert", Kind::Expert, Some(expert.clone())),
    ];
    for (name, kind, run) in datasets.clone() {
        cells.push(Cell::of(
            Job::Dataset(DatasetJob {
                kind,
                env: (kind == Kind::Random).then(|| task.to_string()),
                run,
                expert_run: Some(expert.clone()),
                from: Vec::new(),
                steps,
                seed: 1,
            }),
            &[
                ("a_task", task.into()),
                ("b_job", format!("dataset-{name}")),
            ],
        ));
    }
    let mixed = format!("{task}_dataset-mixed");
    cells.push(Cell::of(
        Job::Dataset(DatasetJob {
            kind: Kind::Mixed,
            env: None,
            run: None,
            expert_run: Some(expert),
            from: datasets
                .iter()
                .map(|(name, ..)| format!("{task}_dataset-{name}"))
                .collect(),
            steps: 0,
            seed: 1,
        }),
        &[("a_task", task.into()), ("b_job", "dataset-mixed".into())],
    ));
    for &d in g.delays(opts) {
        for kind in [BeliefKind::Transformer, BeliefKind::Recursive] {
            let cell = Cell::of(
                Job::Belief(BeliefJob {
                    dataset: mixed.clone(),
                    file: belief_file(kind, d, opts.quick),
                }),
                &[
                    ("a_task", task.into()),
                    ("b_job", "belief".into()),
                    ("c_kind", kind.name().into()),
                    ("d_delay", format!("d{d}")),
                ],
            );
            debug_assert_eq!(cell.id, belief_id(task, kind, d));
            cells.push(cell);
        }
    }
    Ok(cells)
}

/// Every cell of `g`: per task the delay-free SAC of each seed, the belief pipeline if any,
/// then every implemented method × delay × seed.
pub(super) fn cells(g: &WalkerGrid, opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let mut cells = Vec::new();
    for task in tasks(opts) {
        for seed in seeds(opts) {
            let mut c = RunConfig::preset("sac", task)?;
            c.set_seed(seed);
            if opts.quick {
                quick_budget(&mut c, QUICK_STEPS);
            }
            c.resolve()?;
            let cell = Cell::new(
                c,
                &[
                    ("a_task", task.to_string()),
                    ("b_delay", "d0".into()),
                    ("c_method", "SAC-delay-free".into()),
                    ("d_seed", format!("s{seed}")),
                ],
            );
            debug_assert_eq!(cell.id, reference_id(task, seed));
            cells.push(cell);
        }
        if let Some(b) = &g.beliefs {
            cells.extend(belief_cells(g, b, opts, task)?);
        }
        for &d in g.delays(opts) {
            for m in g.methods {
                let Some(algo) = m.algo else { continue };
                for seed in seeds(opts) {
                    cells.push(method_cell(g, opts, task, d, m.name, algo, seed)?);
                }
            }
        }
    }
    super::grid::assign_phases(&mut cells);
    Ok(cells)
}

fn method_cell(
    g: &WalkerGrid,
    opts: &GridOptions,
    task: &str,
    d: usize,
    name: &str,
    algo: &str,
    seed: u64,
) -> Result<Cell, RlError> {
    // each method's start: BPQL its no-op warm-up, the transformers the masked start, the
    // others random start actions (algorithms.md §0.2)
    let start = match algo {
        "bpql" => ",start=noop",
        "vdpo" | "dfbt-sac" | "d-sac" => ",start=masked",
        _ => "",
    };
    let stochastic = if g.stochastic { ",stochastic=iid" } else { "" };
    let env = format!("{task}:delay={d}{start}{stochastic}");
    let mut c = RunConfig::preset(algo, &env)?;
    c.set_seed(seed);
    match algo {
        "dida" => {
            // DAgger from the delay-free SAC of the same task and seed
            let mut expert = toml::Table::new();
            expert.insert("kind".into(), "run".into());
            expert.insert(
                "path".into(),
                format!("@cells/{}", reference_id(task, seed)).into(),
            );
            c.set_agent("expert", expert);
            if opts.quick {
                c.set_total_steps(2_000);
            }
        }
        "vdpo" => {
            // the paper's model (3 blocks, width 256) costs ~1.4 s per update at Δ = 25 on a
            // CPU core (docs/beliefs.md): 16 days per 1M-step run; the grid states a smaller one
            let mut model = toml::Table::new();
            for (k, v) in VDPO_GRID_MODEL {
                model.insert(k.into(), v.into());
            }
            c.set_agent("delayed", model);
        }
        "dfbt-sac" | "d-sac" => {
            let kind = if algo == "dfbt-sac" {
                BeliefKind::Transformer
            } else {
                BeliefKind::Recursive
            };
            c.set_agent(
                "belief",
                format!("@cells/{}/{BELIEF_FILE}", belief_id(task, kind, d)),
            );
        }
        _ => {}
    }
    if opts.quick && algo != "dida" {
        quick_budget(&mut c, QUICK_STEPS);
    }
    c.resolve()?;
    Ok(Cell::new(
        c,
        &[
            ("a_task", task.to_string()),
            ("b_delay", g.delay_label(d)),
            ("c_method", name.to_string()),
            ("d_seed", format!("s{seed}")),
        ],
    ))
}

/// VDPO's transformer in the grids (`[agent.delayed]`): 2 blocks of width 64, the paper's
/// 1 head and policy head.
const VDPO_GRID_MODEL: [(&str, i64); 3] = [("d_model", 64), ("layers", 2), ("d_ff", 128)];

/// A bundled paper table (rl/data/paper-tables): rows of labels and values, and what the
/// paper printed where a value is not a number (`raw`: "×").
#[derive(serde::Deserialize)]
struct PaperFile {
    rows: Vec<PaperRow>,
}
#[derive(serde::Deserialize)]
pub(super) struct PaperRow {
    pub labels: serde_json::Map<String, serde_json::Value>,
    pub values: serde_json::Map<String, serde_json::Value>,
    #[serde(default)]
    pub raw: serde_json::Map<String, serde_json::Value>,
}

pub(super) fn paper_rows(text: &str) -> Vec<PaperRow> {
    serde_json::from_str::<PaperFile>(text)
        .expect("the bundled paper table parses")
        .rows
}

fn row_task(r: &PaperRow) -> &str {
    r.labels.get("task").and_then(|v| v.as_str()).unwrap_or("")
}

/// The row's delay: `delay` (a number) or `delay_max_k` (U(1, k)); None for a table of one
/// delay (VDPO's steps table).
fn row_delay(r: &PaperRow) -> Option<u64> {
    r.labels
        .get("delay_max_k")
        .or_else(|| r.labels.get("delay"))
        .and_then(|v| v.as_u64())
}

fn paper_row<'a>(rows: &'a [PaperRow], task: &str, delay: Option<usize>) -> Option<&'a PaperRow> {
    rows.iter().find(|r| {
        row_task(r) == task && (delay.is_none() || row_delay(r) == delay.map(|d| d as u64))
    })
}

/// Whether the paper printed "×" (never within the budget) in `column` of `row`.
fn paper_never(row: Option<&PaperRow>, column: &str) -> bool {
    row.and_then(|r| r.raw.get(column))
        .and_then(|v| v.as_str())
        .is_some_and(|s| s.trim() == "×")
}

fn paper_value(row: Option<&PaperRow>, column: &str) -> Option<Published> {
    let v = row?.values.get(column)?;
    if let Some(x) = v.as_f64() {
        return Some(Published { mean: x, std: None });
    }
    Some(Published {
        mean: v.get("mean")?.as_f64()?,
        std: v.get("std").and_then(|s| s.as_f64()),
    })
}

/// Ret_rand and Ret_df (per seed) of `task`.
struct Normaliser {
    ret_rand: f64,
    ret_df: BTreeMap<u64, f64>,
}

impl Normaliser {
    fn new(task: &str, outs: &[CellOutcome]) -> Result<Self, RlError> {
        // Ret_rand: 100 uniform-random episodes of the delay-free task
        let rand = run_fixed_policy(
            &envs::EnvSpec::parse(task)?,
            FixedPolicy::Random,
            100,
            None,
            0,
        )?;
        Ok(Normaliser {
            ret_rand: rand.return_mean,
            ret_df: ret_df(task, outs),
        })
    }
    fn normalised(&self, o: &CellOutcome) -> Option<(u64, f64)> {
        let df = self.ret_df.get(&o.seed())?;
        Some((
            o.seed(),
            (o.summary.final_eval_mean - self.ret_rand) / (df - self.ret_rand),
        ))
    }
    fn line(&self, paper_task: &str) -> String {
        format!(
            "{paper_task}: Ret_rand = {:.1} (100 random episodes); Ret_df = {} (delay-free SAC, per seed)",
            self.ret_rand,
            self.ret_df
                .values()
                .map(|v| format!("{v:.1}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    }
}

fn not_implemented(paper: Option<Published>) -> TableCell {
    TableCell {
        ours: None,
        paper,
        note: Some("not implemented".into()),
    }
}

/// The paper's rows for tasks we have no environment for (`--quick`'s table leaves out the
/// tasks it does not run).
fn unavailable_rows(
    rows: &[PaperRow],
    version: &str,
    columns: &[&str],
    label: impl Fn(&PaperRow) -> String,
) -> Vec<TableRow> {
    let ours: Vec<String> = tasks(&GridOptions::default())
        .iter()
        .map(|t| paper_task(t, version))
        .collect();
    rows.iter()
        .filter(|r| !ours.iter().any(|t| t == row_task(r)))
        .map(|r| TableRow {
            label: label(r),
            cells: columns
                .iter()
                .map(|c| {
                    // VDPO's steps table prints "×" (never within the budget) as its number
                    let never = paper_never(Some(r), c);
                    TableCell {
                        ours: None,
                        paper: paper_value(Some(r), c),
                        note: Some(
                            if never {
                                "not reproduced: no environment (paper ×)"
                            } else {
                                "not reproduced: no environment"
                            }
                            .into(),
                        ),
                    }
                })
                .collect(),
        })
        .collect()
}

/// The budget line of the protocol.
fn budget_line(g: &WalkerGrid, opts: &GridOptions) -> String {
    let n = seeds(opts).len();
    let delays = if g.stochastic {
        "stochastic observation delays Δ ~ U(1, k) i.i.d. per step"
    } else {
        "constant observation delays"
    };
    format!(
        "{}{n} seed(s) per cell, {} environment steps{}; {delays}; evaluation every {} steps on 10 deterministic episodes of the delayed env (§0.3).",
        if opts.quick {
            format!(
                "QUICK (--quick: hopper, {}, 10k steps — a smoke run, not the table): ",
                g.delay_text(g.quick_delays[0])
            )
        } else {
            String::new()
        },
        if opts.quick { "10k" } else { "1M" },
        if g.methods.iter().any(|m| m.algo == Some("dida")) {
            " (DIDA: 4 DAgger rounds of 1,000 steps from the delay-free SAC run of the same seed)"
        } else {
            ""
        },
        if opts.quick { "2k" } else { "10k" }
    )
}

/// The protocol line of a grid with VDPO: its smaller model.
fn vdpo_line(g: &WalkerGrid) -> Option<String> {
    g.methods.iter().any(|m| m.algo == Some("vdpo")).then(|| {
        format!(
            "VDPO's transformer: {} (the paper's 1 head, policy head 256 × 256, KL every 1,000 updates × 1,000 iterations) — smaller than the paper's 3 blocks of width 256, which cost ~1.4 s per update on a CPU core at Δ = 25 (16 days per run).",
            VDPO_GRID_MODEL
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect::<Vec<_>>()
                .join(", ")
        )
    })
}

const WALKERS_NOTE: &str = "Our walkers are the planar simulator's Hopper/Walker2d/HalfCheetah (MuJoCo's models and contacts; README, Environments), not MuJoCo itself.";

/// What every table of `g` starts from: the paper's rows, its columns of our methods, and
/// the paper's names of the tasks this run has.
fn frame(g: &WalkerGrid, opts: &GridOptions) -> (Vec<PaperRow>, Vec<&'static str>, Vec<String>) {
    let columns = g.methods.iter().map(|m| m.paper).collect();
    let ours = tasks(opts)
        .iter()
        .map(|t| paper_task(t, g.version))
        .collect();
    (paper_rows(g.paper), columns, ours)
}

/// Ret_df of `task` per seed: the final evaluation of its delay-free SAC cell.
fn ret_df(task: &str, outs: &[CellOutcome]) -> BTreeMap<u64, f64> {
    group(outs, &[("a_task", task), ("c_method", "SAC-delay-free")])
        .iter()
        .map(|o| (o.seed(), o.summary.final_eval_mean))
        .collect()
}

/// The normalised table of `g` beside the paper's.
pub(super) fn table(
    g: &WalkerGrid,
    opts: &GridOptions,
    outs: &[CellOutcome],
) -> Result<ReproTable, RlError> {
    let (paper, columns, ours) = frame(g, opts);
    let mut rows = Vec::new();
    let mut curves = Vec::new();
    let mut refs = Vec::new();
    for (task, ptask) in tasks(opts).into_iter().zip(&ours) {
        let norm = Normaliser::new(task, outs)?;
        refs.push(norm.line(ptask));
        for &d in g.delays(opts) {
            let dl = g.delay_label(d);
            let prow = paper_row(&paper, ptask, Some(d));
            let mut cells = Vec::new();
            let mut series_here = Vec::new();
            for m in g.methods {
                let published = paper_value(prow, m.paper);
                if m.algo.is_none() {
                    cells.push(not_implemented(published));
                    continue;
                }
                let runs = group(
                    outs,
                    &[("a_task", task), ("b_delay", &dl), ("c_method", m.name)],
                );
                let pairs: Vec<(u64, f64)> =
                    runs.iter().filter_map(|o| norm.normalised(o)).collect();
                cells.push(TableCell {
                    ours: Stat::of(&pairs),
                    paper: published,
                    note: None,
                });
                series_here.push(series(m.name, &runs, 1.0));
            }
            let df = group(outs, &[("a_task", task), ("c_method", "SAC-delay-free")]);
            series_here.push(series("SAC, delay-free", &df, 1.0));
            rows.push(TableRow {
                label: format!("{ptask}, {}", g.delay_text(d)),
                cells,
            });
            curves.push(CurveGroup {
                title: format!("{ptask}, {}", g.delay_text(d)),
                x_label: "environment steps".into(),
                y_label: "evaluation return".into(),
                percentiles: false,
                series: series_here,
            });
        }
    }
    rows.extend(unavailable_rows(&paper, g.version, &columns, |r| {
        format!(
            "{}, {}",
            row_task(r),
            g.delay_text(row_delay(r).unwrap_or(0) as usize)
        )
    }));
    let mut protocol = vec![
        budget_line(g, opts),
        "Normalised return Ret_nor = (Ret_alg − Ret_rand) / (Ret_df − Ret_rand) per seed, Ret_df the final evaluation of delay-free SAC with the same budget and seed, Ret_rand the mean return of 100 uniform-random episodes; cells: mean ± std over seeds (the paper's in brackets / grey).".into(),
        WALKERS_NOTE.into(),
    ];
    if g.beliefs.is_some() {
        protocol.push(belief_summary(opts.quick));
    }
    protocol.extend(vdpo_line(g));
    protocol.extend(refs);
    let mut notes = vec![g.paper_note.to_string()];
    notes.push(format!(
        "BPQL starts with its no-op warm-up (start=noop), the transformer methods with the masked start (start=masked), the others with random start actions. Firewall on for every method{}.",
        if g.methods.iter().any(|m| m.algo == Some("dida")) {
            " except DIDA, whose expert acts on the true state in round 1 (recorded as its firewall mode)"
        } else {
            ""
        }
    ));
    if g.methods.iter().any(|m| m.algo.is_none()) {
        notes.push(format!(
            "Not implemented in delayrl: {} (their cells show the paper's number only).",
            g.methods
                .iter()
                .filter(|m| m.algo.is_none())
                .map(|m| m.name)
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(ReproTable {
        grid: g.name.into(),
        title: g.title.into(),
        protocol,
        row_header: "task".into(),
        columns: g.methods.iter().map(|m| m.name.to_string()).collect(),
        rows,
        curves,
        notes,
    })
}

/// VDPO's sample efficiency (§0.3): per seed, the first evaluation step whose return reaches
/// Ret_df of the same task and seed, in millions of steps; "×" when no seed reaches it (the
/// cell counts the seeds that did when some did not).
pub(super) fn steps_table(
    g: &WalkerGrid,
    opts: &GridOptions,
    outs: &[CellOutcome],
) -> Result<ReproTable, RlError> {
    let (paper, columns, ours) = frame(g, opts);
    let d = g.delays(opts)[0];
    let dl = g.delay_label(d);
    let mut rows = Vec::new();
    let mut refs = Vec::new();
    for (task, ptask) in tasks(opts).into_iter().zip(&ours) {
        let ret_df = ret_df(task, outs);
        refs.push(format!(
            "{ptask}: Ret_df = {} (delay-free SAC's final evaluation, per seed)",
            ret_df
                .values()
                .map(|v| format!("{v:.1}"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        let prow = paper_row(&paper, ptask, None);
        let mut cells = Vec::new();
        for m in g.methods {
            let (published, paper_never) = (paper_value(prow, m.paper), paper_never(prow, m.paper));
            if m.algo.is_none() {
                cells.push(not_implemented(published));
                continue;
            }
            let runs = group(
                outs,
                &[("a_task", task), ("b_delay", &dl), ("c_method", m.name)],
            );
            let reached: Vec<(u64, f64)> = runs
                .iter()
                .filter_map(|o| {
                    let target = *ret_df.get(&o.seed())?;
                    let e = o.evals.iter().find(|e| e.mean >= target)?;
                    Some((o.seed(), e.step as f64 / 1e6))
                })
                .collect();
            let mut cell = TableCell {
                ours: Stat::of(&reached),
                paper: published,
                note: None,
            };
            if reached.is_empty() {
                cell.note = Some("×".into());
            } else if reached.len() < runs.len() {
                cell.note = Some(format!("{} of {} seeds", reached.len(), runs.len()));
            }
            if paper_never {
                cell.note = Some(match cell.note {
                    Some(n) => format!("{n} (paper ×)"),
                    None => "(paper ×)".into(),
                });
            }
            cells.push(cell);
        }
        rows.push(TableRow {
            label: ptask.clone(),
            cells,
        });
    }
    rows.extend(unavailable_rows(&paper, g.version, &columns, |r| {
        row_task(r).to_string()
    }));
    let mut protocol = vec![
        budget_line(g, opts),
        format!(
            "Millions of environment steps until an evaluation first reaches Ret_df, per seed ({}); cells: mean ± std over the seeds that reach it, \"×\" when none does within the budget, and how many did when some did not.",
            g.delay_text(d)
        ),
        WALKERS_NOTE.into(),
    ];
    protocol.extend(vdpo_line(g));
    protocol.extend(refs);
    Ok(ReproTable {
        grid: g.name.into(),
        title: g.title.into(),
        protocol,
        row_header: "task".into(),
        columns: g.methods.iter().map(|m| m.name.to_string()).collect(),
        rows,
        curves: Vec::new(),
        notes: vec![g.paper_note.to_string()],
    })
}
