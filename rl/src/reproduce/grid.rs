//! Reproductions are grids of cells (rl-design.md, "Reproductions are grids of cells"): a
//! cell is one ordinary `train` run (algorithm, env spec with its delay, seed, budget), run
//! into `OUT/cells/<id>/`. Around that:
//!
//! - on one machine the cells run in parallel, one per core (each cell is single-threaded
//!   inside, so its bits do not depend on the schedule);
//! - `--shard i/n` runs the cells whose index ≡ i (mod n); `--cell ID` runs one;
//!   `--list-cells` prints them as JSON lines with stable ids;
//! - a cell whose folder holds a finished `summary.json` is skipped, an unfinished one
//!   resumes from its checkpoint: a preempted cell loses at most the steps since its last
//!   evaluation;
//! - `merge DIR… --out DIR` reads the cells' folders and writes the table: the same code the
//!   unsharded run calls, so the files are identical.
//!
//! A cell may also be a step of a data pipeline (DFBT's: expert runs → datasets → beliefs →
//! the learners that read them): `Job::Dataset` (`delayrl dataset make`) and `Job::Belief`
//! (`delayrl belief train`) write one file into their folder, named by the cells that read
//! it. A cell runs in the phase after every cell it reads, so a pipeline is phases 0, 1, 2, …
//!
//! Scale-out uses an existing engine from outside: Ray tasks (`scripts/ray_grid.py`) or a
//! Slurm job array (`scripts/slurm_grid.sh`), each running `delayrl reproduce NAME --cell ID`
//! or `--shard`.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::learner::Evaluation;
use crate::run::{OutMode, Progress, RunConfig, Summary, execute_with};

/// What a cell does.
#[derive(Clone, Debug, PartialEq)]
pub enum Job {
    /// A training run: the cell's folder is its run folder. A config string `@cells/ID`
    /// names cell ID's folder (DIDA's expert run; a belief: `@cells/ID/belief.safetensors`).
    Train(RunConfig),
    /// `delayrl dataset make`: writes `dataset.safetensors` into the cell's folder.
    Dataset(DatasetJob),
    /// `delayrl belief train`: writes `belief.safetensors` and `forecast.json` (its held-out
    /// errors) into the cell's folder.
    Belief(BeliefJob),
}

/// `delayrl dataset make` as a cell: the run folders and dataset files it reads are cells.
#[derive(Clone, Debug, PartialEq)]
pub struct DatasetJob {
    /// The dataset kind to record.
    pub kind: crate::dataset::Kind,
    /// The env spec (random datasets; the run cell's env otherwise).
    pub env: Option<String>,
    /// The cell whose run acts (medium, expert) or whose replay is exported.
    pub run: Option<String>,
    /// The cell whose run's final evaluation is the expert return.
    pub expert_run: Option<String>,
    /// The dataset cells concatenated (medium-expert, mixed).
    pub from: Vec<String>,
    /// Transitions to record.
    pub steps: usize,
    /// The recording's seed.
    pub seed: u64,
}

/// `delayrl belief train` as a cell, on dataset cell `dataset`.
#[derive(Clone, Debug, PartialEq)]
pub struct BeliefJob {
    /// The id of the dataset cell it trains on.
    pub dataset: String,
    /// The belief's model and training settings (`delayrl belief train`'s settings file).
    pub file: crate::belief::BeliefFile,
}

/// The file a dataset cell writes.
pub const DATASET_FILE: &str = "dataset.safetensors";
/// The belief model a belief cell writes first.
pub const BELIEF_FILE: &str = "belief.safetensors";
/// The held-out forecast errors a belief cell writes last (its presence marks the cell
/// finished).
pub const FORECAST_FILE: &str = "forecast.json";

/// One run of a grid.
#[derive(Clone, Debug, PartialEq)]
pub struct Cell {
    /// Stable and file-system safe, e.g. `a-dqn_acrobot_d25_deterministic_s3`.
    pub id: String,
    /// What the cell runs: a training run, a dataset or a belief.
    pub job: Job,
    /// What the table groups by (method, task, delay, setting, seed).
    pub labels: BTreeMap<String, String>,
    /// A cell runs after every cell of a lower phase: one more than the highest phase of
    /// the cells it reads (`assign_phases`; DIDA's expert is phase 0, DIDA phase 1).
    pub phase: u8,
}

impl Cell {
    /// A training cell.
    pub fn new(config: RunConfig, labels: &[(&str, String)]) -> Self {
        Cell::of(Job::Train(config), labels)
    }
    /// The training run's config (None for a dataset or belief cell).
    pub fn config(&self) -> Option<&RunConfig> {
        match &self.job {
            Job::Train(c) => Some(c),
            _ => None,
        }
    }
    /// The cells this one reads.
    pub fn inputs(&self) -> Vec<String> {
        fn walk(v: &toml::Value, ids: &mut Vec<String>) {
            match v {
                toml::Value::String(s) => ids.extend(
                    s.strip_prefix("@cells/")
                        .map(|rest| rest.split('/').next().unwrap_or(rest).to_string()),
                ),
                toml::Value::Table(t) => t.values().for_each(|v| walk(v, ids)),
                toml::Value::Array(a) => a.iter().for_each(|v| walk(v, ids)),
                _ => {}
            }
        }
        let mut ids = Vec::new();
        match &self.job {
            Job::Train(c) => {
                for table in [&c.trainer, &c.agent] {
                    table.values().for_each(|v| walk(v, &mut ids));
                }
            }
            Job::Dataset(d) => {
                ids.extend(d.run.iter().chain(&d.expert_run).chain(&d.from).cloned());
            }
            Job::Belief(b) => ids.push(b.dataset.clone()),
        }
        ids
    }
    /// The env steps the cell takes (the progress bar's unit; a belief cell takes none).
    pub fn env_steps(&self) -> u64 {
        match &self.job {
            Job::Train(c) => c.total_steps(),
            Job::Dataset(d) => d.steps as u64,
            Job::Belief(_) => 0,
        }
    }
    /// A cell of any job, its id the labels' values joined by `_` (each made file-system safe)
    /// and its phase 0 until [`assign_phases`] sets it.
    pub fn of(job: Job, labels: &[(&str, String)]) -> Self {
        let labels: BTreeMap<String, String> = labels
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        // the labels' values joined by `_`, each with its runs of other characters
        // (spaces, commas, Greek letters) turned into one `-`
        let id = labels
            .values()
            .map(|v| {
                let mut out = String::new();
                for c in v.chars() {
                    if c.is_ascii_alphanumeric() || c == '.' {
                        out.push(c);
                    } else if !out.ends_with('-') {
                        out.push('-');
                    }
                }
                out.trim_matches('-').to_string()
            })
            .collect::<Vec<_>>()
            .join("_");
        Cell {
            id,
            job,
            labels,
            phase: 0,
        }
    }
    /// The cell's label `key` ("" if it has none).
    pub fn label(&self, key: &str) -> &str {
        self.labels.get(key).map_or("", |s| s.as_str())
    }
}

/// The options every reproduction takes.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct GridOptions {
    /// The minutes-long version (smaller budgets, fewer seeds), said in the table's header.
    pub quick: bool,
    /// Seeds per cell group (None: the reproduction's default).
    pub seeds: Option<usize>,
    /// `--table`: which of the paper's tables (for reproductions listing `table` in
    /// [`super::Reproduction::takes`]; `ib-thesis`: 4.1 … 4.21, all, protocol).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<String>,
    /// `--protocol`: whose protocol (`ib-thesis`: thesis or corrected).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol: Option<String>,
}

/// What a finished cell left in its folder.
#[derive(Clone, Debug, PartialEq)]
pub struct CellOutcome {
    /// The cell's id.
    pub id: String,
    /// The cell's labels (method, task, delay, setting, seed).
    pub labels: BTreeMap<String, String>,
    /// The run's `summary.json`.
    pub summary: Summary,
    /// Every evaluation of the run, in step order (the `eval` lines of its metrics.jsonl).
    pub evals: Vec<Evaluation>,
    /// Every training episode's return (the env's own rewards), in order (the `episode`
    /// lines of its metrics.jsonl).
    pub episode_returns: Vec<f64>,
    /// The learner's update metrics reported with each evaluation, parallel to `evals`.
    pub eval_updates: Vec<BTreeMap<String, f64>>,
    /// The cell's run folder (for tables that read its checkpoint).
    pub dir: PathBuf,
}

impl CellOutcome {
    /// The cell's label `key` ("" if it has none).
    pub fn label(&self, key: &str) -> &str {
        self.labels.get(key).map_or("", |s| s.as_str())
    }
    /// The run's training seed.
    pub fn seed(&self) -> u64 {
        self.summary.seed
    }
    /// (step, evaluation mean) of every evaluation.
    pub fn curve(&self) -> Vec<(f64, f64)> {
        self.evals.iter().map(|e| (e.step as f64, e.mean)).collect()
    }
}

/// `OUT/grid.json`: which reproduction, with which options and cells, a folder holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GridFile {
    /// The reproduction's name.
    pub reproduction: String,
    /// The options the grid was run with.
    pub options: GridOptions,
    /// The ids of all the grid's cells, in order.
    pub cells: Vec<String>,
    /// The delayrl version that wrote the file.
    pub delayrl_version: String,
}

/// A slice of a grid: cells whose index ≡ `index` (mod `count`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// i, the shard's index in 0..n.
    pub index: usize,
    /// n, the number of shards.
    pub count: usize,
}

impl Shard {
    /// Parses `i/n` with 0 ≤ i < n.
    pub fn parse(s: &str) -> Result<Shard, RlError> {
        let bad = || {
            RlError::config(format!(
                "--shard {s}: expected i/n with 0 <= i < n (e.g. 0/4)"
            ))
        };
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (usize, usize) =
            (i.parse().map_err(|_| bad())?, n.parse().map_err(|_| bad())?);
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Shard { index, count })
    }
    /// Does the shard hold the cell of index `k`?
    pub fn contains(&self, k: usize) -> bool {
        k % self.count == self.index
    }
}

/// Sets every cell's phase to one more than the highest phase of the cells it reads (0 for
/// a cell that reads none). Panics on a cell reading an unknown cell or a cycle: the grid's
/// code is wrong, not the user's input.
pub fn assign_phases(cells: &mut [Cell]) {
    let index: BTreeMap<String, usize> = cells
        .iter()
        .enumerate()
        .map(|(k, c)| (c.id.clone(), k))
        .collect();
    let inputs: Vec<Vec<usize>> = cells
        .iter()
        .map(|c| {
            c.inputs()
                .iter()
                .map(|id| {
                    *index
                        .get(id)
                        .unwrap_or_else(|| panic!("cell {} reads unknown cell {id}", c.id))
                })
                .collect()
        })
        .collect();
    let mut phase: Vec<Option<u8>> = vec![None; cells.len()];
    fn visit(k: usize, inputs: &[Vec<usize>], phase: &mut [Option<u8>], depth: usize) -> u8 {
        assert!(depth <= inputs.len(), "a cycle of cell inputs");
        if let Some(p) = phase[k] {
            return p;
        }
        let p = inputs[k]
            .iter()
            .map(|&i| visit(i, inputs, phase, depth + 1) + 1)
            .max()
            .unwrap_or(0);
        phase[k] = Some(p);
        p
    }
    for (k, c) in cells.iter_mut().enumerate() {
        c.phase = visit(k, &inputs, &mut phase, 0);
    }
}

/// `config` with every string `@cells/ID` replaced by that cell's folder under `out`.
fn resolve_cell_paths(config: &RunConfig, out: &Path) -> RunConfig {
    fn walk(v: &mut toml::Value, out: &Path) {
        match v {
            toml::Value::String(s) => {
                if let Some(id) = s.strip_prefix("@cells/") {
                    *s = cell_dir(out, id).display().to_string();
                }
            }
            toml::Value::Table(t) => t.iter_mut().for_each(|(_, v)| walk(v, out)),
            toml::Value::Array(a) => a.iter_mut().for_each(|v| walk(v, out)),
            _ => {}
        }
    }
    let mut c = config.clone();
    for table in [&mut c.trainer, &mut c.agent] {
        table.iter_mut().for_each(|(_, v)| walk(v, out));
    }
    c
}

/// The first cell `c` reads that is not finished in `out`.
fn unfinished_input(c: &Cell, cells: &[Cell], out: &Path) -> Option<String> {
    c.inputs().into_iter().find(|id| {
        cells
            .iter()
            .find(|d| d.id == *id)
            .is_none_or(|d| !finished(d, &cell_dir(out, id)))
    })
}

fn cell_dir(out: &Path, id: &str) -> PathBuf {
    out.join("cells").join(id)
}

/// Is the cell finished in `dir`: a run's summary at its full budget, a dataset's or a
/// belief's file (written atomically, last)?
fn finished(c: &Cell, dir: &Path) -> bool {
    match &c.job {
        Job::Train(config) => {
            let Ok(text) = fs::read_to_string(dir.join("summary.json")) else {
                return false;
            };
            serde_json::from_str::<Summary>(&text).is_ok_and(|s| s.steps >= config.total_steps())
        }
        Job::Dataset(_) => dir.join(DATASET_FILE).is_file(),
        Job::Belief(_) => dir.join(FORECAST_FILE).is_file(),
    }
}

/// Runs a dataset or belief cell into `dir` (emptied first: a killed attempt left at most
/// temporaries), its inputs read from `out`'s cells. The files record their inputs as
/// `@cells/ID`, not as paths, so a grid's bytes do not depend on where it ran.
fn run_pipeline_job(job: &Job, out: &Path, dir: &Path) -> Result<(), RlError> {
    if dir.exists() {
        fs::remove_dir_all(dir).map_err(|e| RlError::io(dir, e))?;
    }
    fs::create_dir_all(dir).map_err(|e| RlError::io(dir, e))?;
    match job {
        Job::Train(_) => unreachable!("training cells run through execute_with"),
        Job::Dataset(d) => {
            let args = crate::dataset::MakeArgs {
                kind: d.kind,
                env: d.env.clone(),
                run: d.run.as_ref().map(|id| cell_dir(out, id)),
                expert_run: d.expert_run.as_ref().map(|id| cell_dir(out, id)),
                from: d
                    .from
                    .iter()
                    .map(|id| cell_dir(out, id).join(DATASET_FILE))
                    .collect(),
                steps: d.steps,
                seed: d.seed,
            };
            let mut data = crate::dataset::make(&args)?;
            // the source names the run by its cell, not by this machine's path
            if let Some(id) = &d.run {
                let path = cell_dir(out, id).display().to_string();
                data.info.source = data.info.source.replace(&path, &format!("@cells/{id}"));
            }
            data.save(&dir.join(DATASET_FILE))
        }
        Job::Belief(b) => {
            let path = cell_dir(out, &b.dataset).join(DATASET_FILE);
            let data = crate::dataset::Dataset::load(&path)?;
            let (_, errors) = crate::belief::train_file(
                &data,
                Path::new(&format!("@cells/{}/{DATASET_FILE}", b.dataset)),
                b.file.clone(),
                &dir.join(BELIEF_FILE),
                &mut |_| {},
            )?;
            // forecast.json, written last, marks the cell finished (a kill between the two
            // files reruns the cell)
            let report = serde_json::to_string_pretty(&errors).expect("serialises");
            nn::write_atomic(&dir.join(FORECAST_FILE), report.as_bytes())?;
            Ok(())
        }
    }
}

/// Checks `out` against this grid: a folder of another reproduction, or of its quick version
/// when this is the full one (or the reverse), is an error (nothing is written); another
/// seed count is not.
pub fn check_out(out: &Path, file: &GridFile, force: bool) -> Result<(), RlError> {
    let path = out.join("grid.json");
    if force {
        return Ok(());
    }
    if !path.is_file() {
        // Another process may be starting this grid in `out` right now (Ray tasks, `--cell`
        // runs side by side): its grid.json.tmp file does not count, and grid.json is the
        // first thing it writes, so look for grid.json again after listing the folder.
        let others = out.is_dir()
            && fs::read_dir(out)
                .map_err(|e| RlError::io(out, e))?
                .filter_map(Result::ok)
                .any(|e| {
                    !e.file_name()
                        .to_string_lossy()
                        .starts_with(".grid.json.tmp")
                });
        if !others {
            return Ok(());
        }
        if !path.is_file() {
            return Err(RlError::config(format!(
                "--out {}: folder is not empty and holds no grid.json (use --force to replace it)",
                out.display()
            )));
        }
    }
    let text = fs::read_to_string(&path).map_err(|e| RlError::io(&path, e))?;
    let saved: GridFile = serde_json::from_str(&text)
        .map_err(|e| RlError::config(format!("{}: {e}", path.display())))?;
    // A cell's config depends on the reproduction and `quick`, never on how many seeds the
    // grid has, so a folder grows to more seeds (or a subset runs in it) and reuses its cells.
    if saved.reproduction != file.reproduction || saved.options.quick != file.options.quick {
        return Err(RlError::config(format!(
            "--out {}: holds {} with {:?}, not {} with {:?} (use another folder, or --force)",
            out.display(),
            saved.reproduction,
            saved.options,
            file.reproduction,
            file.options
        )));
    }
    Ok(())
}

/// Which cells of a grid a run takes: those of a shard, one cell, those of a phase.
#[derive(Clone, Copy, Debug, Default)]
pub struct Selection<'a> {
    /// Only the cells of this shard.
    pub shard: Option<Shard>,
    /// Only the cell of this id.
    pub cell: Option<&'a str>,
    /// Only the cells of this phase.
    pub phase: Option<u8>,
}

/// Runs `cells` (those `select` takes) into `out/cells/`, `jobs` at a time, skipping finished
/// ones and resuming unfinished ones. Returns the wall seconds the cells ran here.
pub fn run_cells(
    cells: &[Cell],
    out: &Path,
    select: Selection,
    jobs: usize,
    progress: Progress,
) -> Result<f64, RlError> {
    let only = select.cell;
    let todo: Vec<&Cell> = cells
        .iter()
        .enumerate()
        .filter(|(k, c)| {
            select.shard.is_none_or(|s| s.contains(*k))
                && only.is_none_or(|id| c.id == id)
                && select.phase.is_none_or(|p| c.phase == p)
        })
        .map(|(_, c)| c)
        .collect();
    if let Some(id) = only
        && todo.is_empty()
    {
        return Err(RlError::config(format!(
            "--cell {id}: no such cell (see --list-cells)"
        )));
    }
    // everything that can be wrong with a cell's config, before the first run
    for c in &todo {
        if let Some(config) = c.config() {
            config.validate()?;
        }
    }
    fs::create_dir_all(out.join("cells")).map_err(|e| RlError::io(out, e))?;
    // one bar over every env step of the cells to run here (finished cells count at once)
    let total: u64 = todo.iter().map(|c| c.env_steps()).sum();
    let bar = match progress {
        Progress::Bar => indicatif::ProgressBar::new(total),
        Progress::Quiet => indicatif::ProgressBar::hidden(),
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} steps of {msg} (eta {eta})",
        )
        .expect("valid template"),
    );
    let done_cells = std::sync::atomic::AtomicUsize::new(0);
    bar.set_message(format!("{} cells, 0 done", todo.len()));
    bar.set_prefix("grid");
    let wall = Mutex::new(0.0f64);
    let first_error: Mutex<Option<RlError>> = Mutex::new(None);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| RlError::config(format!("--jobs {jobs}: {e}")))?;
    let phases = todo.iter().map(|c| c.phase).max().unwrap_or(0);
    for phase in 0..=phases {
        pool.install(|| {
            todo.par_iter().filter(|c| c.phase == phase).for_each(|c| {
                if first_error.lock().unwrap().is_some() {
                    return;
                }
                let dir = cell_dir(out, &c.id);
                let result = if finished(c, &dir) {
                    bar.inc(c.env_steps());
                    Ok(None)
                } else if let Some(id) = unfinished_input(c, cells, out) {
                    // a shard or a --cell run without the phase-0 cell it reads: refuse
                    // rather than read a run that is still going on elsewhere
                    Err(RlError::config(format!(
                        "it reads cell {id}, which is not finished in {} (run the phase-0 cells first; see --list-cells)",
                        out.display()
                    )))
                } else if let Job::Train(config) = &c.job {
                    let mode = if crate::checkpoint::resolve(&dir.join("checkpoint")).is_some() {
                        OutMode::Resume
                    } else {
                        OutMode::Force
                    };
                    execute_with(
                        &resolve_cell_paths(config, out),
                        &dir,
                        mode,
                        Progress::Quiet,
                        Some(&bar),
                    )
                    .map(Some)
                } else {
                    run_pipeline_job(&c.job, out, &dir).map(|()| {
                        bar.inc(c.env_steps());
                        None
                    })
                };
                // the next cell on this thread may run other shapes (a belief's multi-GB
                // steps, then a small SAC): free the idle buffers the autograd pool keeps per
                // length, so a grid holds one cell's working set per thread, not the union
                autograd::pool::release_idle::<f32>();
                autograd::pool::release_idle::<f64>();
                let done = done_cells.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                bar.set_message(format!("{} cells, {done} done", todo.len()));
                match result {
                    Ok(Some(s)) => {
                        *wall.lock().unwrap() += s.wall_seconds;
                        if bar.is_hidden() && progress == Progress::Bar {
                            eprintln!(
                                "cell {} done: final evaluation {:.1}",
                                c.id, s.final_eval_mean
                            );
                        }
                    }
                    Ok(None) => {}
                    Err(e) => {
                        let e = RlError::config(format!("cell {}: {e}", c.id));
                        first_error.lock().unwrap().get_or_insert(e);
                    }
                }
            })
        });
    }
    bar.finish();
    if let Some(e) = first_error.into_inner().unwrap() {
        return Err(e);
    }
    Ok(wall.into_inner().unwrap())
}

/// Reads the finished training cells of `cells` from the first of `dirs` that holds each
/// (dataset and belief cells are the pipeline's, read by the cells after them); a cell
/// missing everywhere is an error naming it.
pub fn collect(cells: &[Cell], dirs: &[PathBuf]) -> Result<Vec<CellOutcome>, RlError> {
    let mut out = Vec::with_capacity(cells.len());
    for c in cells.iter().filter(|c| c.config().is_some()) {
        let dir = dirs
            .iter()
            .map(|d| cell_dir(d, &c.id))
            .find(|d| finished(c, d))
            .ok_or_else(|| {
                RlError::config(format!(
                    "cell {} is not finished in {} (run its shard, or `reproduce … --cell {}`)",
                    c.id,
                    dirs.iter()
                        .map(|d| d.display().to_string())
                        .collect::<Vec<_>>()
                        .join(", "),
                    c.id
                ))
            })?;
        let summary: Summary = crate::checkpoint::load_json(&dir.join("summary.json"))?;
        let text =
            fs::read_to_string(dir.join("metrics.jsonl")).map_err(|e| RlError::io(&dir, e))?;
        let (mut evals, mut episode_returns, mut eval_updates) =
            (Vec::new(), Vec::new(), Vec::new());
        for line in text.lines() {
            let v: serde_json::Value = serde_json::from_str(line)
                .map_err(|e| RlError::config(format!("{}: {e}", dir.display())))?;
            if v["kind"] == "episode" {
                episode_returns.push(v["return"].as_f64().unwrap_or(f64::NAN));
            } else if v["kind"] == "eval" {
                // a NaN metric is written as null
                let updates = v["updates"].as_object().map(|m| {
                    m.iter()
                        .map(|(k, x)| (k.clone(), x.as_f64().unwrap_or(f64::NAN)))
                        .collect()
                });
                eval_updates.push(updates.unwrap_or_default());
                evals.push(serde_json::from_value(v).map_err(|e| {
                    RlError::config(format!("{}: metrics.jsonl: {e}", dir.display()))
                })?);
            }
        }
        out.push(CellOutcome {
            id: c.id.clone(),
            labels: c.labels.clone(),
            summary,
            evals,
            episode_returns,
            eval_updates,
            dir,
        });
    }
    Ok(out)
}

/// The cells as `--list-cells` prints them: one JSON object per line.
pub fn list_lines(cells: &[Cell]) -> Vec<String> {
    cells
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let (job, algo, env, seed) = match &c.job {
                Job::Train(config) => (
                    "train",
                    Some(config.algo.clone()),
                    Some(config.env.clone()),
                    Some(config.seed()),
                ),
                Job::Dataset(d) => ("dataset", None, d.env.clone(), Some(d.seed)),
                Job::Belief(b) => ("belief", None, None, Some(b.file.train.seed)),
            };
            serde_json::json!({
                "index": k,
                "id": c.id,
                "job": job,
                "algo": algo,
                "env": env,
                "seed": seed,
                "steps": c.env_steps(),
                "phase": c.phase,
                "labels": c.labels,
            })
            .to_string()
        })
        .collect()
}
