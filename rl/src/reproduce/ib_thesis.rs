//! `delayrl reproduce ib-thesis`: the Industrial Benchmark experiments of Kumar's MS thesis
//! (algorithms.md §19, the thesis's Table 4.21 layout), rerun with our DQN/DDQN.
//!
//! Protocol, as the thesis measures it: one training run per model (seed 123, setpoint 100,
//! 27 discrete actions, 1,000-step episodes, 1,000 episodes), and each row summarises the
//! per-episode sum of rewards **over the training episodes** (ε-greedy acting included),
//! divided by 100: mean, std, min, max. Our extra column is the greedy evaluation of the final
//! network (10 episodes on separately seeded envs), which the thesis does not report.
//! Deviations, decided in algorithms.md §20: the time limit is a truncation (the thesis code
//! makes it terminal; `truncation_as_terminal = true` in a config reproduces that), and the
//! target copy is every 5 episodes as the thesis states (its code effectively copies every 6).
//! The PER α and β are not stated in the thesis; we use Schaul et al.'s 0.6 and 0.4 → 1.

use std::fmt::Write as _;
use std::path::Path;

use envs::EnvSpec;
use serde::Deserialize;

use crate::RlError;
use crate::learner::Evaluation;
use crate::rollout::{FixedPolicy, run_fixed_policy};
use crate::run::{OutMode, Progress, RunConfig, check_out_dir, execute, prepare_out_dir};
use crate::trainer::PerConfig;

/// The thesis's printed (mean, std, min, max) of a row, with the table it comes from.
#[derive(Clone, Debug, PartialEq)]
pub struct ThesisRow {
    /// The thesis table the row is printed in (`4.3`, `4.4`, `4.9`, `4.10` or `4.21`).
    pub table: &'static str,
    /// The printed mean, std, min and max of the per-episode reward sum over the training
    /// episodes, divided by 100.
    pub stats: [f64; 4],
}

#[derive(Deserialize)]
struct TableFile {
    rows: Vec<TableRow>,
}
#[derive(Deserialize)]
struct TableRow {
    labels: serde_json::Map<String, serde_json::Value>,
    values: Values,
}
#[derive(Deserialize)]
struct Values {
    mean: Option<f64>,
    std: Option<f64>,
    min: Option<f64>,
    max: Option<f64>,
}

/// Copies of ../shared/reference/paper-tables (rl/data/paper-tables/README.md).
fn table_text(table: &str) -> &'static str {
    match table {
        "4.3" => include_str!("../../data/paper-tables/ib_thesis_table_4_3.json"),
        "4.4" => include_str!("../../data/paper-tables/ib_thesis_table_4_4.json"),
        "4.9" => include_str!("../../data/paper-tables/ib_thesis_table_4_9.json"),
        "4.10" => include_str!("../../data/paper-tables/ib_thesis_table_4_10.json"),
        "4.21" => include_str!("../../data/paper-tables/ib_thesis_table_4_21_best_models.json"),
        other => panic!("no copy of thesis table {other}"),
    }
}

/// The row of thesis table `table` whose label `key` equals `value` (setpoint 100).
pub fn thesis_row(table: &'static str, key: &str, value: serde_json::Value) -> ThesisRow {
    let file: TableFile = serde_json::from_str(table_text(table)).expect("bundled table parses");
    let row = file
        .rows
        .iter()
        .find(|r| {
            r.labels.get(key) == Some(&value) && r.labels.get("setpoint") == Some(&100.into())
        })
        .unwrap_or_else(|| panic!("table {table} has no row {key} = {value}"));
    let v = &row.values;
    ThesisRow {
        table,
        stats: [v.mean, v.std, v.min, v.max].map(|x| x.expect("a complete row")),
    }
}

/// One learned row: algorithm and replay.
struct Model {
    name: &'static str,
    folder: &'static str,
    algo: &'static str,
    prioritised: bool,
    thesis: ThesisRow,
}

fn models() -> Vec<Model> {
    let layers = |t| thesis_row(t, "num_dense_layers", 2.into());
    let batch = |t| thesis_row(t, "batch_size", 64.into());
    vec![
        Model {
            name: "DQN, uniform replay (2 dense layers)",
            folder: "dqn-urb",
            algo: "dqn",
            prioritised: false,
            thesis: layers("4.9"),
        },
        Model {
            name: "DQN, prioritised replay (2 dense layers)",
            folder: "dqn-prb",
            algo: "dqn",
            prioritised: true,
            thesis: layers("4.10"),
        },
        Model {
            name: "DDQN, uniform replay (the thesis default)",
            folder: "ddqn-urb",
            algo: "ddqn",
            prioritised: false,
            thesis: batch("4.3"),
        },
        Model {
            name: "DDQN, prioritised replay",
            folder: "ddqn-prb",
            algo: "ddqn",
            prioritised: true,
            thesis: batch("4.4"),
        },
    ]
}

/// The env of every thesis experiment.
pub const IB_THESIS_ENV: &str = "ib:setpoint=100,actions=discrete";

/// (mean, population std, min, max), as the thesis tabulates them.
fn stats(returns: Vec<f64>) -> [f64; 4] {
    let e = Evaluation::of(0, returns);
    [e.mean, e.std, e.min, e.max]
}

fn training_returns(run: &Path) -> Result<Vec<f64>, RlError> {
    let path = run.join("metrics.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|e| RlError::io(&path, e))?;
    let mut out = Vec::new();
    for line in text.lines() {
        let v: serde_json::Value = serde_json::from_str(line)
            .map_err(|e| RlError::config(format!("{}: {e}", path.display())))?;
        if v["kind"] == "episode" {
            out.push(v["return"].as_f64().unwrap_or(f64::NAN));
        }
    }
    Ok(out)
}

/// Runs the reproduction into `out` (one run folder per model) and returns the markdown
/// table (also written to `out/table.md`). `episodes` per model: 1,000 in the thesis.
pub fn ib_thesis(
    out: &Path,
    episodes: u64,
    mode: OutMode,
    progress: Progress,
) -> Result<String, RlError> {
    if episodes == 0 {
        return Err(RlError::config("episodes must be >= 1"));
    }
    // validate every config before the first run writes anything
    let mut configs = Vec::new();
    for m in models() {
        let mut cfg = RunConfig::preset(m.algo, IB_THESIS_ENV)?;
        cfg.set_total_steps(episodes * 1_000);
        cfg.set_trainer("eval_every", (episodes * 1_000) as i64);
        if m.prioritised {
            cfg.set_trainer("per", crate::registry::table_of(&PerConfig::default()));
        }
        cfg.resolve()?;
        cfg.validate()?;
        configs.push((m, cfg));
    }
    check_out_dir(out, mode, false)?;
    prepare_out_dir(out, mode)?;

    let header = "| Model | Setpoint | Mean | Std. Dev | Min | Max | greedy eval (ours) | thesis Mean | thesis Std. Dev | thesis Min | thesis Max | thesis table |\n\
                  |---|---|---|---|---|---|---|---|---|---|---|---|\n";
    let mut table = String::from(header);
    let fmt = |s: [f64; 4]| format!("{:.2} | {:.2} | {:.2} | {:.2}", s[0], s[1], s[2], s[3]);
    let t421 = |name: &str| -> ThesisRow {
        thesis_row("4.21", "model_name", serde_json::Value::String(name.into()))
    };
    let oracle = t421("Oracle");
    writeln!(
        table,
        "| Oracle (thesis only) | 100 | — | — | — | — | — | {} | 4.21 |",
        fmt(oracle.stats)
    )
    .unwrap();
    // the random policy over the same number of episodes, same env
    let spec = EnvSpec::parse(IB_THESIS_ENV)?;
    let random = run_fixed_policy(&spec, FixedPolicy::Random, episodes as usize, None, 123)?;
    let random_stats = [
        random.return_mean,
        random.return_std,
        random.return_min,
        random.return_max,
    ]
    .map(|x| x / 100.0);
    writeln!(
        table,
        "| Random with no learning | 100 | {} | — | {} | 4.21 |",
        fmt(random_stats),
        fmt(t421("Random with no learning").stats)
    )
    .unwrap();
    for (m, cfg) in configs {
        let dir = out.join(m.folder);
        if progress == Progress::Bar {
            eprintln!("ib-thesis: {} ({} episodes)", m.name, episodes);
        }
        let summary = execute(&cfg, &dir, OutMode::Fresh, progress)?;
        let returns: Vec<f64> = training_returns(&dir)?.iter().map(|r| r / 100.0).collect();
        writeln!(
            table,
            "| {} | 100 | {} | {:.2} | {} | {} |",
            m.name,
            fmt(stats(returns)),
            summary.final_eval_mean / 100.0,
            fmt(m.thesis.stats),
            m.thesis.table
        )
        .unwrap();
    }
    let note = format!(
        "\nPer-episode sum of rewards r = −(c + 3f) divided by 100, over the {episodes} training episodes of one run \
         per model (seed 123; the thesis: 1000 episodes), as the thesis reports it; random: {episodes} episodes. \
         Greedy eval: 10 deterministic episodes of the final network. Thesis figures from \
         ../shared/reference/paper-tables (copies in rl/data/paper-tables).\n"
    );
    table.push_str(&note);
    nn::write_atomic(&out.join("table.md"), table.as_bytes())?;
    Ok(table)
}
