//! `delayrl reproduce ib-thesis` (rl/src/reproduce/ib_thesis.rs): every thesis table's grid
//! has the rows and columns of the thesis's JSON, each row's run changes exactly what its
//! labels name, the two protocols differ exactly as documented, and `--quick` of one table
//! runs end to end through the command line.

use std::collections::BTreeSet;

use rl::reproduce::GridOptions;
use rl::reproduce::ib_thesis::{
    PROTOCOL_TABLE, RowKind, Setup, TABLES, cells, rows_of, table, thesis_table,
};
use rl::run::RunConfig;

mod common;
use common::grid::*;

fn opts(table: &str, protocol: Option<&str>, quick: bool) -> GridOptions {
    GridOptions {
        quick,
        seeds: None,
        table: Some(table.into()),
        protocol: protocol.map(String::from),
    }
}

fn agent_int(c: &RunConfig, key: &str) -> i64 {
    c.agent[key].as_integer().unwrap()
}

fn hidden(c: &RunConfig) -> Vec<i64> {
    c.agent["hidden"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_integer().unwrap())
        .collect()
}

fn period(c: &RunConfig) -> i64 {
    c.agent["target"]["period"].as_integer().unwrap()
}

#[test]
fn every_thesis_table_has_its_rows_and_columns() {
    assert_eq!(TABLES.len(), 21, "Tables 4.1–4.21");
    for (id, text) in TABLES {
        let json: serde_json::Value = serde_json::from_str(text).unwrap();
        let printed = json["rows"].as_array().unwrap();
        let o = opts(id, None, true);
        let t = table(&o, &[]).unwrap();
        assert_eq!(
            t.rows.len(),
            printed.len(),
            "table {id}: one row per printed row"
        );
        // the thesis's value columns (as printed), then our greedy evaluation
        let header = json["columns"]["printed_header"].as_array().unwrap();
        let printed_values: Vec<&str> = header[header.len() - 4..]
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert_eq!(&t.columns[..4], &printed_values[..], "table {id}");
        assert!(
            printed_values[0] == "Mean" && printed_values[3] == "Max",
            "{id}"
        );
        assert_eq!(t.columns[4], "greedy eval (ours)");
        for (row, p) in t.rows.iter().zip(printed) {
            // the thesis's four numbers, in parentheses, where it printed them
            for (k, key) in ["mean", "std", "min", "max"].iter().enumerate() {
                assert_eq!(
                    row.cells[k].paper.map(|p| p.mean),
                    p["values"][key].as_f64(),
                    "table {id}, row {}: {key}",
                    row.label
                );
            }
            // the labels are printed in the row's label
            for v in p["labels"].as_object().unwrap().values() {
                if let Some(x) = v.as_u64() {
                    assert!(row.label.contains(&x.to_string()), "{id}: {}", row.label);
                }
            }
        }
        // every learned row has its cells: a valid run config for each
        let grid = cells(&o).unwrap_or_else(|e| panic!("table {id}: {e}"));
        let learned = rows_of(id)
            .iter()
            .filter(|r| matches!(r.kind, RowKind::Learned(_)))
            .count();
        assert!(!grid.is_empty() || learned == 0, "table {id}");
        for c in &grid {
            c.config().unwrap().validate().unwrap();
        }
        assert_eq!(t.curves.len(), 1, "table {id}: one curve plot per table");
    }
}

#[test]
fn each_row_changes_what_its_labels_name() {
    let learned = |id: &str| -> Vec<Setup> {
        rows_of(id)
            .into_iter()
            .filter_map(|r| match r.kind {
                RowKind::Learned(s) => Some(s),
                _ => None,
            })
            .collect()
    };
    let d = Setup::default();
    // the default row is printed three times (4.3 batch 64, 4.7 two layers, 4.15 50k): one setup
    assert_eq!(learned("4.3")[0], d);
    assert_eq!(learned("4.7")[2], d);
    assert_eq!(learned("4.15")[1], d);
    assert_eq!(
        learned("4.1")
            .iter()
            .map(|s| s.setpoint)
            .collect::<Vec<_>>(),
        (1..=10).map(|k| 10 * k).collect::<Vec<_>>()
    );
    assert!(learned("4.1").iter().all(|s| s.episodes == 100));
    assert!(learned("4.2").iter().all(|s| s.variable_setpoint));
    assert_eq!(
        learned("4.3").iter().map(|s| s.batch).collect::<Vec<_>>(),
        [64, 128, 256]
    );
    assert!(learned("4.4").iter().all(|s| s.prioritised && s.double));
    assert!(learned("4.5").iter().all(|s| s.sgd_lr == Some(1e-3)));
    assert_eq!(
        learned("4.5")
            .iter()
            .map(|s| s.episodes)
            .collect::<Vec<_>>(),
        [1000, 1000, 1000, 100]
    );
    assert!(learned("4.6").iter().all(|s| s.sgd_lr == Some(1e-4)));
    assert_eq!(
        learned("4.7")
            .iter()
            .map(|s| s.hidden.clone())
            .collect::<Vec<_>>(),
        [vec![], vec![124], vec![124, 56], vec![124, 56, 124]]
    );
    assert!(learned("4.9").iter().all(|s| !s.double && !s.prioritised));
    assert!(learned("4.10").iter().all(|s| !s.double && s.prioritised));
    assert!(learned("4.11").iter().all(|s| s.target_period == 1));
    assert!(
        learned("4.14")
            .iter()
            .all(|s| s.target_period == 2 && s.prioritised)
    );
    assert_eq!(
        learned("4.16").iter().map(|s| s.buffer).collect::<Vec<_>>(),
        [10_000, 50_000, 100_000]
    );
    assert_eq!(
        learned("4.17")
            .iter()
            .map(|s| s.sequential)
            .collect::<Vec<_>>(),
        [1, 3, 5, 1, 3, 5]
    );
    // 4.17's k = 1 rows are 4.1's runs (the same numbers in the thesis, the same cells here)
    assert_eq!(learned("4.17")[0], learned("4.1")[0]);
    assert_eq!(learned("4.17")[3], learned("4.1")[9]);
    assert_eq!(
        learned("4.19").iter().map(|s| s.stack).collect::<Vec<_>>(),
        [1, 3, 1, 3]
    );
    let t420 = learned("4.20");
    assert_eq!(
        t420.iter()
            .map(|s| (s.stack, s.batch, s.hidden.len()))
            .collect::<Vec<_>>(),
        [(1, 64, 2), (3, 64, 2), (3, 64, 3), (3, 128, 3)]
    );
    // Table 4.21: Oracle, FPSRL, FGPRL and the unreadable row are not reproduced; random
    // is; every other row is the earlier table's row it equals
    let r421 = rows_of("4.21");
    assert_eq!(r421.len(), 19);
    let not = r421
        .iter()
        .filter(|r| matches!(r.kind, RowKind::Not(_)))
        .count();
    assert_eq!(not, 4, "Oracle, the unreadable row, FPSRL, FGPRL");
    assert_eq!(r421.iter().filter(|r| r.kind == RowKind::Random).count(), 1);
    assert_eq!(
        r421[2].kind,
        RowKind::Learned(learned("4.9")[0].clone()),
        "DQN, 0 layers"
    );
    assert_eq!(
        r421[6].kind,
        RowKind::Learned(learned("4.5")[3].clone()),
        "SGD 512"
    );
    assert!(r421[8].label.starts_with("[inferred]"), "{}", r421[8].label);
    assert!(thesis_table("4.22").is_none());
}

#[test]
fn the_protocols_differ_exactly_as_documented() {
    let thesis = cells(&opts("4.13", Some("thesis"), false)).unwrap();
    let ours = cells(&opts("4.13", None, false)).unwrap();
    // the thesis: one run per row, seed 123; ours: 5 seeds per row
    assert_eq!(thesis.len(), 4);
    assert_eq!(ours.len(), 20);
    for c in &thesis {
        let c = c.config().unwrap();
        assert_eq!(c.seed(), 123);
        assert_eq!(c.trainer["truncation_as_terminal"].as_bool(), Some(true));
        assert_eq!(
            period(c),
            3,
            "stated every 2nd episode, the code's counter: every 3rd"
        );
        assert_eq!(c.total_steps(), 1_000_000);
    }
    let seeds: BTreeSet<u64> = ours.iter().map(|c| c.config().unwrap().seed()).collect();
    assert_eq!(seeds, (1..=5).collect());
    for c in &ours {
        let c = c.config().unwrap();
        assert_eq!(c.trainer["truncation_as_terminal"].as_bool(), Some(false));
        assert_eq!(period(c), 2);
    }
    // the rows' own changes reach the run configs
    let c = cells(&opts("4.7", None, false)).unwrap();
    let layers: BTreeSet<Vec<i64>> = c.iter().map(|c| hidden(c.config().unwrap())).collect();
    assert_eq!(layers.len(), 4);
    assert!(layers.contains(&vec![]));
    let c = cells(&opts("4.18", None, false)).unwrap();
    assert!(c.iter().any(|c| {
        let c = c.config().unwrap();
        agent_int(c, "sequential") == 3 && agent_int(c, "batch_size") == 256
    }));
    let c = cells(&opts("4.19", None, false)).unwrap();
    assert!(
        c.iter()
            .any(|c| c.config().unwrap().env.contains("stack=3"))
    );
    let c = cells(&opts("4.5", None, false)).unwrap();
    assert!(
        c.iter()
            .all(|c| c.config().unwrap().agent["optimizer"]["kind"].as_str() == Some("sgd"))
    );
    // --table all runs each distinct setup once per seed
    let all = cells(&opts("all", None, false)).unwrap();
    let ids: BTreeSet<&str> = all.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(ids.len(), all.len(), "no cell twice");
    let per_table: usize = TABLES
        .iter()
        .map(|(id, _)| cells(&opts(id, None, false)).unwrap().len())
        .sum();
    assert!(all.len() < per_table, "shared rows are one cell");
    // the protocol study: 8 rows × 5 seeds, four treatments of the default row
    let study = cells(&opts(PROTOCOL_TABLE, None, false)).unwrap();
    assert_eq!(study.len(), 40);
    let treatments: BTreeSet<&str> = study.iter().map(|c| c.label("b_protocol")).collect();
    assert_eq!(
        treatments,
        ["code-cadence", "corrected", "terminal", "thesis"].into()
    );
}

#[test]
fn bad_table_and_protocol_options_are_one_line_errors() {
    for (args, needle) in [
        (
            vec!["--table", "4.22"],
            "--table 4.22: expected 4.1 … 4.21, all or protocol",
        ),
        (
            vec!["--protocol", "kumar"],
            "--protocol kumar: expected thesis or corrected",
        ),
        (
            vec!["--table", "protocol", "--protocol", "thesis"],
            "--table protocol runs both protocols",
        ),
    ] {
        let dir = scratch("ib_thesis", "bad");
        let out = dir.join("out");
        let mut a = vec!["reproduce", "ib-thesis", "--out", s(&out)];
        a.extend(args);
        let o = delayrl_env(&a, &[]);
        assert_eq!(o.code, 2, "{}", o.stderr);
        assert!(o.stderr.contains(needle), "{}", o.stderr);
        assert_eq!(o.stderr.trim().lines().count(), 1, "{}", o.stderr);
        assert!(!out.exists(), "nothing written");
    }
    let o = delayrl_env(&["reproduce", "adrl-toy", "--table", "4.3"], &[]);
    assert_eq!(o.code, 2);
    assert!(
        o.stderr.contains("--table is not an option of adrl-toy"),
        "{}",
        o.stderr
    );
}

#[test]
fn quick_table_4_9_runs_end_to_end_in_under_a_minute() {
    let dir = scratch("ib_thesis", "quick");
    let out = dir.join("out");
    let started = std::time::Instant::now();
    let o = ok(&[
        "reproduce",
        "ib-thesis",
        "--table",
        "4.9",
        "--quick",
        "--jobs",
        "2",
        "--out",
        s(&out),
        "--quiet",
    ]);
    let secs = started.elapsed().as_secs_f64();
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(md.contains("Table 4.9"), "{md}");
    assert!(md.contains("QUICK"), "{md}");
    // three rows (0, 1, 2 dense layers), each with our numbers and the thesis's
    let rows: Vec<&str> = md
        .lines()
        .filter(|l| l.starts_with("| Setpoint 100"))
        .collect();
    assert_eq!(rows.len(), 3, "{md}");
    for r in &rows {
        assert!(r.contains(" ("), "the thesis's number beside ours: {r}");
        assert!(!r.contains("| — ("), "our number is there: {r}");
    }
    assert!(out.join("report.html").is_file());
    assert!(out.join("curves-0.svg").is_file());
    // 100 episodes per run, every one in the statistic
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let runs = json["curves"][0]["series"][0]["runs"].as_array().unwrap();
    assert_eq!(runs[0]["points"].as_array().unwrap().len(), 100);
    assert!(o.stdout.contains("Table 4.9"), "{}", o.stdout);
    assert!(secs < 60.0, "--quick of one table took {secs:.0} s");
}

/// The budget of `--table all` (docs/reproductions.md), measured, not run: every distinct
/// setup trained for 11 episodes (the first 1,000 steps have no updates), its wall time per
/// updating step times the full run's steps. A calibration entry point, not a check:
/// `cargo test --release -p delayrl --test ib_thesis -- --ignored --nocapture budget`.
#[test]
#[ignore = "calibration: measures the --table all budget, asserts nothing (docs/reproductions.md)"]
fn budget_of_table_all() {
    let dir = scratch("ib_thesis", "budget");
    let grid = cells(&opts("all", Some("thesis"), false)).unwrap();
    let (mut core_seconds, mut steps) = (0.0, 0u64);
    for (k, c) in grid.iter().enumerate() {
        let full = c.config().unwrap().clone();
        let mut short = full.clone();
        short.set_total_steps(11_000);
        short.set_trainer("eval_every", 11_000i64);
        short.set_trainer("eval_episodes", 1i64);
        let s = rl::run::execute(
            &short,
            &dir.join(k.to_string()),
            rl::run::OutMode::Fresh,
            rl::run::Progress::Quiet,
        )
        .unwrap();
        let per_step = s.wall_seconds / 10_000.0;
        core_seconds += per_step * full.total_steps() as f64;
        steps += full.total_steps();
        println!("{:>3} {} {:.1} µs/step", k, c.id, per_step * 1e6);
    }
    println!(
        "--table all: {} cells, {steps} steps, {:.1} core-hours per seed (thesis protocol: 1 seed; corrected: 5 seeds, {:.1} core-hours)",
        grid.len(),
        core_seconds / 3600.0,
        5.0 * core_seconds / 3600.0
    );
}
