//! `delayrl reproduce ib-thesis`: every numeric table of Kumar's MS thesis on the Industrial
//! Benchmark (seed `001_a1bb880d6124aeb6.txt`; algorithms.md §19, paper-tables.md), Tables
//! 4.1–4.21, as grids of ordinary `dqn` / `ddqn` runs, in the thesis's protocol or in ours.
//!
//! **What a row is.** Every thesis table is an ablation of one setup (paper-tables.md, "Defaults
//! for every thesis table"): DDQN, uniform replay of 50k, learning from 1,000 transitions,
//! minibatch 64, Dense 124 → 56 ReLU → 27, Adam 1e-3, MSE, γ 0.99, ε × 0.99 per episode down
//! to 0.001, the target copied every 5 episodes, setpoint 100, 27 discrete actions, 1,000
//! episodes of 1,000 steps. A row changes what its labels name ([`setup_of`]), and a cell is
//! the run of one [`Setup`] under one [`Treatment`] and seed. Rows the thesis reports more
//! than once (the default appears in 4.3, 4.7 and 4.15) are the same cell, so `--table all`
//! runs each setup once.
//!
//! **The statistic** is the thesis's: mean, std, min and max over the run's *training*
//! episodes (ε-greedy acting included) of the per-episode sum of rewards r = −(c + 3f),
//! divided by 100. Our extra column is the greedy evaluation of the final network (10
//! episodes on separately seeded envs), which the thesis does not report.
//!
//! **Two protocols** (`--protocol`):
//! - `thesis`, what the thesis's code does: the 1,000-step time limit stored as terminal
//!   (algorithms.md §20 row 12), the target copied one episode later than stated (its code's
//!   counter copies every 6th episode when 5 is stated: §20 row 12; we apply the same
//!   off-by-one to the 1- and 2-episode cadences of Tables 4.11–4.14, an inference), and
//!   one run per row with seed 123;
//! - `corrected` (the default): truncation bootstrapped, the stated cadence, 5 seeds per row
//!   (1…5), each statistic as mean ± std over seeds.
//!
//! `--table protocol` is the finding the README reports: the default DDQN row with one
//! protocol difference changed at a time, 5 seeds each, and the target cadences 1 / 2 / 5 in
//! both protocols (the thesis's headline: copying every 1–2 episodes beats every 5).
//!
//! The loss is the thesis code's: Keras's `mse` on full target vectors, `model.fit(x, y)` with
//! y = Q(x, ·) except at the taken action (`loss = "mse_all_outputs"`: δ² / 27 per sample), in
//! both protocols; it is the stated loss as the code computes it, and with SGD (Tables 4.5/4.6)
//! its 27 times smaller gradient decides between learning and diverging.
//!
//! Decisions where the thesis is silent (each also in the table's notes): PER's α and β are
//! Schaul et al.'s 0.6 and 0.4 → 1; Tables 4.1, 4.17, 4.19 and 4.20 and Table 4.5's
//! minibatch-512 row ran 100 episodes (Table 4.1 says it summarises 100 episodes, 4.17/4.19/4.20
//! repeat its rows, and 4.21 labels the 512 row "(100 episodes)"); "sequential state" k samples
//! minibatches of k consecutive transitions of one episode (`agent.sequential`), the minibatch
//! size counting windows; "long state" stacks the last 3 observations (`stack=3`).

use std::collections::BTreeSet;

use envs::EnvSpec;
use serde::Deserialize;
use serde_json::{Map, Value};

use super::grid::{Cell, CellOutcome, GridOptions};
use super::table::{CurveGroup, Published, ReproTable, Run, Series, Stat, TableCell, TableRow};
use crate::RlError;
use crate::learner::Evaluation;
use crate::rollout::{FixedPolicy, run_fixed_policy};
use crate::run::RunConfig;
use crate::trainer::PerConfig;

/// The thesis's tables (copies of ../shared/reference/paper-tables, rl/data/paper-tables/README.md).
pub const TABLES: [(&str, &str); 21] = [
    (
        "4.1",
        include_str!("../../data/paper-tables/ib_thesis_table_4_1.json"),
    ),
    (
        "4.2",
        include_str!("../../data/paper-tables/ib_thesis_table_4_2.json"),
    ),
    (
        "4.3",
        include_str!("../../data/paper-tables/ib_thesis_table_4_3.json"),
    ),
    (
        "4.4",
        include_str!("../../data/paper-tables/ib_thesis_table_4_4.json"),
    ),
    (
        "4.5",
        include_str!("../../data/paper-tables/ib_thesis_table_4_5.json"),
    ),
    (
        "4.6",
        include_str!("../../data/paper-tables/ib_thesis_table_4_6.json"),
    ),
    (
        "4.7",
        include_str!("../../data/paper-tables/ib_thesis_table_4_7.json"),
    ),
    (
        "4.8",
        include_str!("../../data/paper-tables/ib_thesis_table_4_8.json"),
    ),
    (
        "4.9",
        include_str!("../../data/paper-tables/ib_thesis_table_4_9.json"),
    ),
    (
        "4.10",
        include_str!("../../data/paper-tables/ib_thesis_table_4_10.json"),
    ),
    (
        "4.11",
        include_str!("../../data/paper-tables/ib_thesis_table_4_11.json"),
    ),
    (
        "4.12",
        include_str!("../../data/paper-tables/ib_thesis_table_4_12.json"),
    ),
    (
        "4.13",
        include_str!("../../data/paper-tables/ib_thesis_table_4_13.json"),
    ),
    (
        "4.14",
        include_str!("../../data/paper-tables/ib_thesis_table_4_14.json"),
    ),
    (
        "4.15",
        include_str!("../../data/paper-tables/ib_thesis_table_4_15.json"),
    ),
    (
        "4.16",
        include_str!("../../data/paper-tables/ib_thesis_table_4_16.json"),
    ),
    (
        "4.17",
        include_str!("../../data/paper-tables/ib_thesis_table_4_17.json"),
    ),
    (
        "4.18",
        include_str!("../../data/paper-tables/ib_thesis_table_4_18.json"),
    ),
    (
        "4.19",
        include_str!("../../data/paper-tables/ib_thesis_table_4_19.json"),
    ),
    (
        "4.20",
        include_str!("../../data/paper-tables/ib_thesis_table_4_20.json"),
    ),
    (
        "4.21",
        include_str!("../../data/paper-tables/ib_thesis_table_4_21_best_models.json"),
    ),
];

/// `--table protocol`: the protocol study (module docs).
pub const PROTOCOL_TABLE: &str = "protocol";

/// A thesis table as its JSON file holds it.
#[derive(Clone, Debug, Deserialize)]
pub struct ThesisTable {
    /// Where it is printed (`source.table` is the caption).
    pub source: Source,
    /// What the thesis says of the table's setup (`agent`, `varied`, `input`, ...).
    #[serde(default)]
    pub settings: Map<String, Value>,
    /// Its label and value columns.
    pub columns: Columns,
    /// Its rows, in the printed order.
    pub rows: Vec<ThesisRow>,
}

/// A table's caption.
#[derive(Clone, Debug, Deserialize)]
pub struct Source {
    /// The printed caption, e.g. "Table 4.3: Summary of Sum of All Rewards Vs. Mini-batch Size".
    pub table: String,
}

/// A table's columns.
#[derive(Clone, Debug, Deserialize)]
pub struct Columns {
    /// The label columns' keys, e.g. `["setpoint", "batch_size"]`.
    pub labels: Vec<String>,
    /// The printed header: the label columns' names, then Mean, Std. Dev, Min, Max.
    pub printed_header: Vec<String>,
}

/// One printed row.
#[derive(Clone, Debug, Deserialize)]
pub struct ThesisRow {
    /// The row's labels (`setpoint`, `batch_size`, `num_dense_layers`, ...).
    pub labels: Map<String, Value>,
    /// The printed mean, std, min and max (null where not printed or unreadable).
    pub values: Values,
    /// Table 4.21's continuation rows lost their names: the model our reading infers.
    #[serde(default)]
    pub probable_model: Option<String>,
    /// Rows of other tables with the same four numbers (Table 4.21's rows are earlier rows).
    #[serde(default)]
    pub identical_values_in: Vec<Reference>,
}

/// A row of another table, by its labels.
#[derive(Clone, Debug, Deserialize)]
pub struct Reference {
    /// The table's number, e.g. `4.11`.
    pub table: String,
    /// The row's labels there.
    pub labels: Map<String, Value>,
}

/// The four printed statistics.
#[derive(Clone, Copy, Debug, Deserialize)]
pub struct Values {
    /// Mean over the training episodes of the per-episode reward sum / 100.
    pub mean: Option<f64>,
    /// Their standard deviation.
    pub std: Option<f64>,
    /// The worst episode.
    pub min: Option<f64>,
    /// The best episode.
    pub max: Option<f64>,
}

impl Values {
    fn get(&self, k: usize) -> Option<f64> {
        [self.mean, self.std, self.min, self.max][k]
    }
}

/// Thesis table `id` (`4.1` … `4.21`), parsed from its bundled JSON; None for another id.
pub fn thesis_table(id: &str) -> Option<ThesisTable> {
    let text = TABLES.iter().find(|t| t.0 == id)?.1;
    Some(serde_json::from_str(text).expect("the bundled thesis tables parse"))
}

/// What a row changes from the thesis's defaults (module docs).
#[derive(Clone, Debug, PartialEq)]
pub struct Setup {
    /// DDQN's double-Q target (false: plain DQN, Tables 4.9/4.10).
    pub double: bool,
    /// Proportional prioritised replay (PRB) instead of uniform (URB).
    pub prioritised: bool,
    /// The setpoint p (the start of the random walk with a variable setpoint).
    pub setpoint: u32,
    /// The variable setpoint of Table 4.2 (IB `stationary=false`).
    pub variable_setpoint: bool,
    /// The minibatch size (windows, with `sequential` > 1).
    pub batch: usize,
    /// Hidden layer sizes (empty: a linear Q-function, "0 dense layers").
    pub hidden: Vec<usize>,
    /// SGD with momentum 0.9 at this learning rate (Tables 4.5/4.6); None: Adam 1e-3.
    pub sgd_lr: Option<f64>,
    /// The stated target-copy cadence in episodes.
    pub target_period: u64,
    /// The replay capacity in transitions.
    pub buffer: usize,
    /// "Sequential state": minibatches of windows of this many consecutive transitions.
    pub sequential: usize,
    /// "Long state": the last this many observations, stacked.
    pub stack: usize,
    /// Training episodes of 1,000 steps.
    pub episodes: u64,
}

impl Default for Setup {
    /// The thesis's default DDQN row (Table 4.3, minibatch 64).
    fn default() -> Self {
        Setup {
            double: true,
            prioritised: false,
            setpoint: 100,
            variable_setpoint: false,
            batch: 64,
            hidden: vec![124, 56],
            sgd_lr: None,
            target_period: 5,
            buffer: 50_000,
            sequential: 1,
            stack: 1,
            episodes: 1_000,
        }
    }
}

impl Setup {
    /// The env spec of the setup.
    pub fn env(&self) -> String {
        let mut s = format!("ib:setpoint={},actions=discrete", self.setpoint);
        if self.variable_setpoint {
            s.push_str(",stationary=false");
        }
        if self.stack > 1 {
            s.push_str(&format!(",stack={}", self.stack));
        }
        s
    }
    /// A stable, file-system safe name of the setup (the cell id's first part).
    pub fn key(&self) -> String {
        let hidden = if self.hidden.is_empty() {
            "linear".to_string()
        } else {
            self.hidden
                .iter()
                .map(|h| h.to_string())
                .collect::<Vec<_>>()
                .join("-")
        };
        let mut k = format!(
            "{}-{}-p{}{}-b{}-h{}-{}-t{}-buf{}",
            if self.double { "ddqn" } else { "dqn" },
            if self.prioritised { "prb" } else { "urb" },
            self.setpoint,
            if self.variable_setpoint { "var" } else { "" },
            self.batch,
            hidden,
            match self.sgd_lr {
                None => "adam".to_string(),
                Some(lr) => format!("sgd{lr:e}"),
            },
            self.target_period,
            self.buffer,
        );
        if self.sequential > 1 {
            k.push_str(&format!("-seq{}", self.sequential));
        }
        if self.stack > 1 {
            k.push_str(&format!("-stack{}", self.stack));
        }
        k.push_str(&format!("-e{}", self.episodes));
        k
    }
}

/// How a run differs from the stated settings: the thesis code's two deviations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Treatment {
    /// The time limit is stored as terminal (no bootstrap).
    pub terminal: bool,
    /// The target is copied one episode later than stated (the code's counter).
    pub code_cadence: bool,
}

impl Treatment {
    /// `--protocol thesis`.
    pub const THESIS: Treatment = Treatment {
        terminal: true,
        code_cadence: true,
    };
    /// `--protocol corrected`.
    pub const CORRECTED: Treatment = Treatment {
        terminal: false,
        code_cadence: false,
    };
    /// The cell label.
    pub fn name(self) -> &'static str {
        match (self.terminal, self.code_cadence) {
            (false, false) => "corrected",
            (true, true) => "thesis",
            (true, false) => "terminal",
            (false, true) => "code-cadence",
        }
    }
    /// The cadence really used for a stated one.
    pub fn period(self, stated: u64) -> u64 {
        stated + self.code_cadence as u64
    }
}

fn label_u64(labels: &Map<String, Value>, key: &str) -> Option<u64> {
    labels.get(key)?.as_u64()
}

/// The hidden layers of "n dense layers" (Tables 4.7–4.14: 124, 56, 124 units).
fn layers(n: u64) -> Vec<usize> {
    [124, 56, 124][..n as usize].to_vec()
}

/// The setup of row `labels` of thesis table `table` (not 4.21: its rows are other tables'
/// rows, [`rows_of`]). Panics on labels the bundled tables do not have (a test walks them
/// all).
pub fn setup_of(table: &str, labels: &Map<String, Value>) -> Setup {
    let mut s = Setup {
        setpoint: label_u64(labels, "setpoint").expect("every row has a numeric setpoint") as u32,
        ..Setup::default()
    };
    if let Some(b) = label_u64(labels, "batch_size") {
        s.batch = b as usize;
    }
    if let Some(n) = label_u64(labels, "num_dense_layers") {
        s.hidden = layers(n);
    }
    if let Some(k) = label_u64(labels, "window_k") {
        s.sequential = k as usize;
    }
    if let Some(size) = labels.get("replay_buffer_size").and_then(|v| v.as_str()) {
        let k: usize = size
            .strip_suffix('k')
            .and_then(|n| n.parse().ok())
            .expect("buffer sizes are printed as 10k, 50k, 100k");
        s.buffer = k * 1_000;
    }
    if labels.get("state_type").and_then(|v| v.as_str()) == Some("Long") {
        s.stack = 3;
    }
    if let Some(row) = labels.get("state_batch_dense").and_then(|v| v.as_str()) {
        // Table 4.20: "Normal", "Long 64", "Long 64 Dense", "Long 128 Dense"; "Dense" is one
        // more dense layer, 124-56-56 by the figure caption (paper-tables.md)
        let words: Vec<&str> = row.split(' ').collect();
        if words[0] == "Long" {
            s.stack = 3;
            s.batch = words[1].parse().expect("Table 4.20's minibatch");
        }
        if words.last() == Some(&"Dense") {
            s.hidden = vec![124, 56, 56];
        }
    }
    match table {
        "4.2" => s.variable_setpoint = true,
        "4.5" => s.sgd_lr = Some(1e-3),
        "4.6" => s.sgd_lr = Some(1e-4),
        "4.9" | "4.10" => s.double = false,
        "4.11" | "4.12" => s.target_period = 1,
        "4.13" | "4.14" => s.target_period = 2,
        _ => {}
    }
    s.prioritised = matches!(table, "4.4" | "4.8" | "4.10" | "4.12" | "4.14" | "4.16");
    // the 100-episode runs (module docs)
    if matches!(table, "4.1" | "4.17" | "4.19" | "4.20") || (table == "4.5" && s.batch == 512) {
        s.episodes = 100;
    }
    s
}

/// What a printed row is reproduced by.
#[derive(Clone, Debug, PartialEq)]
pub enum RowKind {
    /// A learned setup.
    Learned(Setup),
    /// Table 4.21's random policy with no learning.
    Random,
    /// Not reproduced, and why.
    Not(String),
}

/// A printed row: its label, the thesis's numbers and what reproduces it.
#[derive(Clone, Debug)]
pub struct RowPlan {
    /// The thesis table it is printed in.
    pub table: String,
    /// The printed labels, e.g. "Setpoint 100, Mini-batch 64".
    pub label: String,
    /// The printed numbers.
    pub thesis: Values,
    /// How we reproduce it.
    pub kind: RowKind,
}

/// Every printed row of thesis table `id`, with its setup.
pub fn rows_of(id: &str) -> Vec<RowPlan> {
    let t = thesis_table(id).expect("a bundled table");
    t.rows
        .iter()
        .map(|r| {
            let printed: Vec<String> = t
                .columns
                .labels
                .iter()
                .zip(&t.columns.printed_header)
                .filter(|(k, _)| id != "4.21" || k.as_str() != "model_name")
                .map(|(k, h)| match &r.labels[k.as_str()] {
                    Value::String(s) => format!("{h} {s}"),
                    v => format!("{h} {v}"),
                })
                .collect();
            let (label, kind) = if id == "4.21" {
                let (name, kind) = row_4_21(r);
                (format!("{name} ({})", printed.join(", ")), kind)
            } else {
                let kind = RowKind::Learned(setup_of(id, &r.labels));
                (printed.join(", "), kind)
            };
            RowPlan {
                table: id.into(),
                label,
                thesis: r.values,
                kind,
            }
        })
        .collect()
}

/// A Table 4.21 row: the model it names (or our inference of it) and how it is reproduced.
fn row_4_21(r: &ThesisRow) -> (String, RowKind) {
    let name = r.labels.get("model_name").and_then(|v| v.as_str());
    let kind = match (name, r.identical_values_in.first()) {
        (Some("Oracle"), _) => RowKind::Not(
            "not reproduced: the thesis does not say how its Oracle uses the known reward function"
                .into(),
        ),
        (Some("Random with no learning"), _) => RowKind::Random,
        (_, Some(reference)) => RowKind::Learned(setup_of(&reference.table, &reference.labels)),
        (_, None) if r.values.mean.is_none() => {
            RowKind::Not("not reproduced: the row is unreadable in the source".into())
        }
        (_, None) => RowKind::Not(
            "not reproduced: another method (Hein et al.), fitness at horizon 100 over setpoints 10–100"
                .into(),
        ),
    };
    let label = match (name, &r.probable_model) {
        (Some(n), _) => n.to_string(),
        (None, Some(p)) => format!("[inferred] {p}"),
        (None, None) => "[unreadable row]".into(),
    };
    (label, kind)
}

/// The options' table ids: `4.1` … `4.21`, `all` (every one) or `protocol`; default 4.21.
fn selected(opts: &GridOptions) -> Result<Vec<&'static str>, RlError> {
    let t = opts.table.as_deref().unwrap_or("4.21");
    if t == "all" {
        return Ok(TABLES.iter().map(|t| t.0).collect());
    }
    if t == PROTOCOL_TABLE {
        return Ok(vec![PROTOCOL_TABLE]);
    }
    let t = t.strip_prefix("Table ").unwrap_or(t);
    TABLES
        .iter()
        .find(|x| x.0 == t)
        .map(|x| vec![x.0])
        .ok_or_else(|| {
            RlError::config(format!("--table {t}: expected 4.1 … 4.21, all or protocol"))
        })
}

/// `--protocol`: thesis or corrected (default); refused with `--table protocol`, which runs
/// both.
fn protocol(opts: &GridOptions) -> Result<Treatment, RlError> {
    match opts.protocol.as_deref() {
        None | Some("corrected") => Ok(Treatment::CORRECTED),
        Some("thesis") => Ok(Treatment::THESIS),
        Some(p) => Err(RlError::config(format!(
            "--protocol {p}: expected thesis or corrected"
        ))),
    }
}

fn seeds(opts: &GridOptions, t: Treatment, study: bool) -> Vec<u64> {
    if t == Treatment::THESIS && !study {
        // one run per row, seed 123, as the thesis; more are 124, 125, ...
        return (0..opts.seeds.unwrap_or(1) as u64)
            .map(|i| 123 + i)
            .collect();
    }
    let n = opts.seeds.unwrap_or(if opts.quick { 1 } else { 5 });
    (1..=n as u64).collect()
}

/// Episodes per run: the row's; `--quick` at most 100.
fn episodes(opts: &GridOptions, s: &Setup) -> u64 {
    if opts.quick {
        s.episodes.min(100)
    } else {
        s.episodes
    }
}

/// The run of `s` under `t` with `seed`.
fn cell(opts: &GridOptions, s: &Setup, t: Treatment, seed: u64) -> Result<Cell, RlError> {
    let mut c = RunConfig::preset(if s.double { "ddqn" } else { "dqn" }, &s.env())?;
    c.set_seed(seed);
    let steps = episodes(opts, s) * 1_000;
    c.set_total_steps(steps);
    // one greedy evaluation, of the final network (the thesis has none)
    c.set_trainer("eval_every", steps as i64);
    c.set_trainer("buffer_size", s.buffer as i64);
    c.set_trainer("truncation_as_terminal", t.terminal);
    if s.prioritised {
        c.set_trainer("per", crate::registry::table_of(&PerConfig::default()));
    }
    // the thesis code's Keras `fit` on full target vectors (TdLoss::MseAllOutputs)
    c.set_agent("loss", "mse_all_outputs");
    c.set_agent("batch_size", s.batch as i64);
    let hidden: Vec<toml::Value> = s.hidden.iter().map(|&h| (h as i64).into()).collect();
    c.set_agent("hidden", toml::Value::Array(hidden));
    if let Some(lr) = s.sgd_lr {
        c.set_agent("lr", lr);
        let mut sgd = toml::Table::new();
        sgd.insert("kind".into(), "sgd".into());
        sgd.insert("momentum".into(), 0.9.into());
        c.set_agent("optimizer", sgd);
    }
    let mut target = toml::Table::new();
    target.insert("kind".into(), "hard_episodes".into());
    target.insert("period".into(), (t.period(s.target_period) as i64).into());
    c.set_agent("target", target);
    if s.sequential > 1 {
        c.set_agent("sequential", s.sequential as i64);
    }
    c.resolve()?;
    Ok(Cell::new(
        c,
        &[
            ("a_setup", s.key()),
            ("b_protocol", t.name().into()),
            ("z_seed", format!("s{seed}")),
        ],
    ))
}

/// The protocol study's rows: (label, treatment, stated cadence, the thesis table whose
/// 2-layer row it is compared with).
fn study_rows() -> Vec<(String, Treatment, u64, &'static str)> {
    let mut rows = vec![
        (
            "corrected: truncation bootstrapped, target every 5 episodes".to_string(),
            Treatment::CORRECTED,
            5,
            "4.7",
        ),
        (
            "+ the time limit stored as terminal".into(),
            Treatment {
                terminal: true,
                code_cadence: false,
            },
            5,
            "4.7",
        ),
        (
            "+ the target copied every 6th episode (the code's counter)".into(),
            Treatment {
                terminal: false,
                code_cadence: true,
            },
            5,
            "4.7",
        ),
        ("thesis: both".into(), Treatment::THESIS, 5, "4.7"),
    ];
    for (t, name) in [
        (Treatment::CORRECTED, "corrected"),
        (Treatment::THESIS, "thesis"),
    ] {
        for (period, table) in [(1, "4.11"), (2, "4.13")] {
            rows.push((
                format!(
                    "{name}: target every {} (stated {period})",
                    match t.period(period) {
                        1 => "episode".to_string(),
                        p => format!("{p}{} episode", if p == 2 { "nd" } else { "rd" }),
                    }
                ),
                t,
                period,
                table,
            ));
        }
    }
    rows
}

/// The `ib-thesis` grid: every distinct setup of the selected tables, per seed.
pub fn cells(opts: &GridOptions) -> Result<Vec<Cell>, RlError> {
    let tables = selected(opts)?;
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    let mut push = |c: Cell, out: &mut Vec<Cell>| {
        if seen.insert(c.id.clone()) {
            out.push(c);
        }
    };
    if tables == [PROTOCOL_TABLE] {
        if opts.protocol.is_some() {
            return Err(RlError::config(
                "--table protocol runs both protocols: drop --protocol",
            ));
        }
        for (_, t, period, _) in study_rows() {
            let s = Setup {
                target_period: period,
                ..Setup::default()
            };
            for seed in seeds(opts, t, true) {
                push(cell(opts, &s, t, seed)?, &mut out);
            }
        }
        return Ok(out);
    }
    let t = protocol(opts)?;
    for id in tables {
        for row in rows_of(id) {
            if let RowKind::Learned(s) = &row.kind {
                for seed in seeds(opts, t, false) {
                    push(cell(opts, s, t, seed)?, &mut out);
                }
            }
        }
    }
    Ok(out)
}

/// (mean, population std, min, max) of one run's training episodes, rewards / 100.
fn episode_stats(o: &CellOutcome) -> [f64; 4] {
    if o.episode_returns.is_empty() {
        return [f64::NAN; 4];
    }
    let e = Evaluation::of(0, o.episode_returns.iter().map(|r| r / 100.0).collect());
    [e.mean, e.std, e.min, e.max]
}

/// The value columns: the thesis's four, then our greedy evaluation.
const COLUMNS: [&str; 5] = ["Mean", "Std. Dev", "Min", "Max", "greedy eval (ours)"];

/// The thesis's four columns: each statistic over seeds (from every seed's four), the
/// thesis's number in parentheses.
fn statistic_cells(per_seed: &[(u64, [f64; 4])], thesis: Values) -> Vec<TableCell> {
    (0..4)
        .map(|k| TableCell {
            ours: Stat::of(&per_seed.iter().map(|(s, v)| (*s, v[k])).collect::<Vec<_>>()),
            paper: thesis.get(k).map(|mean| Published { mean, std: None }),
            note: None,
        })
        .collect()
}

/// The cells of a learned row: ours over seeds (four statistics and the greedy evaluation),
/// the thesis's in parentheses.
fn row_cells(runs: &[&CellOutcome], thesis: Values) -> Vec<TableCell> {
    let per_seed: Vec<(u64, [f64; 4])> =
        runs.iter().map(|o| (o.seed(), episode_stats(o))).collect();
    let mut cells = statistic_cells(&per_seed, thesis);
    let diverged = runs
        .iter()
        .filter(|o| o.summary.diverged_at.is_some())
        .count();
    cells.push(TableCell {
        ours: Stat::of(
            &runs
                .iter()
                .map(|o| (o.seed(), o.summary.final_eval_mean / 100.0))
                .collect::<Vec<_>>(),
        ),
        // the network's weights went NaN (summary.json: diverged_at)
        note: (diverged > 0).then(|| format!("diverged: {diverged} of {}", runs.len())),
        ..TableCell::default()
    });
    cells
}

fn runs_of<'a>(outs: &'a [CellOutcome], s: &Setup, t: Treatment) -> Vec<&'a CellOutcome> {
    let key = s.key();
    outs.iter()
        .filter(|o| o.label("a_setup") == key && o.label("b_protocol") == t.name())
        .collect()
}

fn series(label: &str, runs: &[&CellOutcome]) -> Series {
    Series {
        label: label.into(),
        runs: runs
            .iter()
            .map(|o| Run {
                seed: o.seed(),
                points: o
                    .episode_returns
                    .iter()
                    .enumerate()
                    .map(|(i, r)| ((i + 1) as f64, r / 100.0))
                    .collect(),
            })
            .collect(),
    }
}

fn curve_group(title: String, series: Vec<Series>) -> CurveGroup {
    CurveGroup {
        title,
        x_label: "training episode".into(),
        y_label: "episode reward sum / 100".into(),
        series,
        percentiles: false,
    }
}

/// The random policy's row: the same statistic over the same number of episodes, per seed.
fn random_cells(
    opts: &GridOptions,
    t: Treatment,
    thesis: Values,
) -> Result<Vec<TableCell>, RlError> {
    let spec = EnvSpec::parse(&Setup::default().env())?;
    let n = episodes(opts, &Setup::default()) as usize;
    let mut per_seed = Vec::new();
    for seed in seeds(opts, t, false) {
        let r = run_fixed_policy(&spec, FixedPolicy::Random, n, None, seed)?;
        // the sample std → the population std the other rows use
        let std = r.return_std * (((n - 1) as f64) / n as f64).sqrt();
        per_seed.push((
            seed,
            [r.return_mean, std, r.return_min, r.return_max].map(|x| x / 100.0),
        ));
    }
    let mut cells = statistic_cells(&per_seed, thesis);
    cells.push(TableCell::default());
    Ok(cells)
}

/// The `ib-thesis` table: the selected thesis tables in their layout, ours beside theirs.
pub fn table(opts: &GridOptions, outs: &[CellOutcome]) -> Result<ReproTable, RlError> {
    let tables = selected(opts)?;
    let quick = if opts.quick { "QUICK: " } else { "" };
    let statistic = "Each statistic is the thesis's: mean, std, min and max over the run's training episodes (ε-greedy acting included) of the per-episode sum of rewards r = −(c + 3f), divided by 100. Our cells: that statistic's mean ± std over seeds, the thesis's number in parentheses; greedy eval: the final network's 10-episode greedy evaluation / 100 (the thesis has none).";
    let mut notes = vec![
        "Thesis figures: rl/data/paper-tables/ib_thesis_table_4_*.json (copies of ../shared/reference/paper-tables; paper-tables.md says how each was read and which cells are uncertain). The thesis's rows are one run each (its figures are 'a single best run for some hyper-parameter and average over five runs for others').".to_string(),
        "The loss is Keras's mse on full target vectors, as the thesis code's model.fit computes it (δ² / 27 per sample: agent.loss = \"mse_all_outputs\"). Where the thesis is silent: PER's α = 0.6, β 0.4 → 1 (Schaul et al.); Tables 4.1, 4.17, 4.19, 4.20 and Table 4.5's minibatch-512 row ran 100 episodes (4.1 says it summarises 100 episodes, 4.17/4.19/4.20 repeat its rows, 4.21 labels the 512 row '(100 episodes)'); 'sequential state' k = minibatches of k consecutive transitions of one episode, the minibatch counting windows; 'long state' = the last 3 observations stacked (env option stack=3); the thesis code's one-episode-late target copy applied to every stated cadence.".to_string(),
        "Our IB is the reference-exact Python IB (industrial-benchmark-python 2.0) drawing its own random numbers; the thesis used the same benchmark through its gym wrapper.".to_string(),
    ];
    if tables == [PROTOCOL_TABLE] {
        let mut rows = Vec::new();
        let mut curves = Vec::new();
        for (label, t, period, tbl) in study_rows() {
            let s = Setup {
                target_period: period,
                ..Setup::default()
            };
            let thesis = rows_of(tbl)
                .into_iter()
                .find(|r| r.kind == RowKind::Learned(s.clone()))
                .map(|r| r.thesis)
                .expect("the compared thesis row");
            let runs = runs_of(outs, &s, t);
            rows.push(TableRow {
                label: format!("{label} [thesis: Table {tbl}]"),
                cells: row_cells(&runs, thesis),
            });
            curves.push(curve_group(label.clone(), vec![series(&label, &runs)]));
        }
        let n = seeds(opts, Treatment::CORRECTED, true).len();
        return Ok(ReproTable {
            grid: "ib-thesis".into(),
            title:
                "Kumar's IB thesis: which protocol difference moves our numbers toward the thesis's"
                    .into(),
            protocol: vec![
                format!(
                    "{quick}The thesis's default DDQN row (setpoint 100, minibatch 64, 124-56, Adam 1e-3, URB 50k, {} episodes), {n} seeds (1…{n}) per row, one protocol difference changed at a time; then the target cadences of Tables 4.11 (every episode) and 4.13 (every 2nd) in both protocols.",
                    episodes(opts, &Setup::default())
                ),
                statistic.into(),
            ],
            row_header: "protocol (DDQN, setpoint 100)".into(),
            columns: COLUMNS.iter().map(|c| c.to_string()).collect(),
            rows,
            curves,
            notes,
        });
    }
    let t = protocol(opts)?;
    let mut rows = Vec::new();
    let mut curves = Vec::new();
    let mut captions = Vec::new();
    let mut what = Vec::new();
    for id in &tables {
        let thesis = thesis_table(id).expect("bundled");
        // the table's agent and what it varies, as the thesis states them
        let said: Vec<String> = ["agent", "varied", "input", "target_update", "setpoints"]
            .iter()
            .filter_map(|k| {
                thesis
                    .settings
                    .get(*k)?
                    .as_str()
                    .map(|v| format!("{}: {v}", k.replace('_', " ")))
            })
            .collect();
        what.push(format!("Table {id}: {}.", said.join("; ")));
        let caption = thesis
            .source
            .table
            .split_whitespace()
            .collect::<Vec<_>>()
            .join(" ");
        captions.push(caption.clone());
        let mut group = Vec::new();
        for row in rows_of(id) {
            let label = if tables.len() > 1 {
                format!("{id} · {}", row.label)
            } else {
                row.label.clone()
            };
            let cells = match &row.kind {
                RowKind::Learned(s) => {
                    let runs = runs_of(outs, s, t);
                    group.push(series(&row.label, &runs));
                    row_cells(&runs, row.thesis)
                }
                RowKind::Random => random_cells(opts, t, row.thesis)?,
                RowKind::Not(why) => {
                    let mut cells: Vec<TableCell> = (0..4)
                        .map(|k| TableCell {
                            paper: row.thesis.get(k).map(|mean| Published { mean, std: None }),
                            note: Some(if k == 0 { why.clone() } else { "—".into() }),
                            ..TableCell::default()
                        })
                        .collect();
                    cells.push(TableCell::default());
                    cells
                }
            };
            rows.push(TableRow { label, cells });
        }
        curves.push(curve_group(caption, group));
    }
    let n = seeds(opts, t, false);
    let protocol_line = match t.name() {
        "thesis" => format!(
            "{quick}Protocol `thesis` (what the thesis's code does): the 1,000-step time limit stored as terminal, the target copied one episode later than stated (5 → every 6th), one run per row with seed{} {}.",
            if n.len() > 1 { "s" } else { "" },
            n.iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        _ => format!(
            "{quick}Protocol `corrected`: truncation bootstrapped, the stated target cadence, {} seed(s) per row ({}).",
            n.len(),
            n.iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
    };
    if tables.contains(&"4.21") {
        notes.push("Table 4.21: its continuation page lost the model names; '[inferred]' rows are identified by all four numbers equalling an earlier table's row (paper-tables.md), and run as that row. The random row is a uniformly random policy over as many episodes; the thesis's random row (std 540) is probably another kind of random policy.".into());
    }
    Ok(ReproTable {
        grid: "ib-thesis".into(),
        title: if tables.len() == 1 {
            format!("Kumar's IB thesis, {}", captions[0])
        } else {
            "Kumar's IB thesis, Tables 4.1–4.21".into()
        },
        protocol: vec![
            protocol_line,
            format!(
                "Every row is the thesis's default DDQN (setpoint 100, minibatch 64, Dense 124-56 ReLU, Adam 1e-3, MSE over the 27 outputs (Keras), URB 50k, learning from 1,000 transitions, ε × 0.99 per episode to 0.001, target every 5 episodes, rewards / 100, 1,000 episodes of 1,000 steps{}) with what its labels name changed.",
                if opts.quick { "; --quick: at most 100 episodes per run" } else { "" }
            ),
            statistic.into(),
        ]
        .into_iter()
        .chain(what)
        .collect(),
        row_header: if tables.len() == 1 {
            let h = thesis_table(tables[0]).expect("bundled").columns;
            h.printed_header[..h.labels.len()].join(", ")
        } else {
            "table · row".into()
        },
        columns: if tables.len() == 1 {
            // the table's own printed value headings ("Std. Dev" or "Std. Dev.")
            let h = thesis_table(tables[0]).expect("bundled").columns.printed_header;
            h[h.len() - 4..]
                .iter()
                .cloned()
                .chain([COLUMNS[4].to_string()])
                .collect()
        } else {
            COLUMNS.iter().map(|c| c.to_string()).collect()
        },
        rows,
        curves,
        notes,
    })
}
