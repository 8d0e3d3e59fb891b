//! A grid that is a data pipeline (the DFBT tables' shape: an expert run → D4RL-style
//! datasets → their concatenation → a belief → the learner that reads it), run by the grid
//! runner of `delayrl reproduce`, at Pendulum's scale (seconds):
//!
//! - phases come from what the cells read (0 to 4 here);
//! - run phase by phase and shard by shard (a Slurm pass per phase, two shards each) it
//!   gives the same files, byte for byte, as one process running everything: the dataset
//!   and belief files name their inputs as `@cells/ID`, not as this machine's paths;
//! - a phase run before the one it reads is refused, naming the cell it waits for, and
//!   writes nothing.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use rl::belief::{BeliefFile, BeliefKind};
use rl::dataset::Kind;
use rl::reproduce::grid::{
    BELIEF_FILE, BeliefJob, Cell, DatasetJob, Job, Selection, Shard, assign_phases, run_cells,
};
use rl::run::{Progress, RunConfig};

mod common;
use common::grid::{assert_same_files, scratch, tree_without_wall_clock};

fn train(algo: &str, env: &str, steps: u64, extra: &[(&str, i64)]) -> RunConfig {
    let mut c = RunConfig::preset(algo, env).unwrap();
    c.set_total_steps(steps);
    c.set_trainer("random_steps", 300);
    c.set_trainer("update_after", 300);
    c.set_trainer("eval_every", steps as i64);
    c.set_trainer("eval_episodes", 2);
    for &(k, v) in extra {
        c.set_trainer(k, v);
    }
    c.set_agent("hidden", toml::Value::Array(vec![32.into(), 32.into()]));
    c.resolve().unwrap();
    c
}

fn dataset(kind: Kind, run: Option<&str>, from: &[&str]) -> Job {
    Job::Dataset(DatasetJob {
        kind,
        env: (kind == Kind::Random).then(|| "pendulum".into()),
        run: run.map(String::from),
        expert_run: Some("expert".into()),
        from: from.iter().map(|s| s.to_string()).collect(),
        steps: if kind == Kind::Mixed { 0 } else { 800 },
        seed: 3,
    })
}

fn cells() -> Vec<Cell> {
    let mut belief = BeliefFile::default();
    belief.belief.kind = BeliefKind::Transformer;
    belief.belief.delay = 4;
    (belief.belief.ae_hidden, belief.belief.latent) = (16, 8);
    (
        belief.belief.d_model,
        belief.belief.layers,
        belief.belief.heads,
    ) = (16, 1, 1);
    belief.belief.d_ff = 32;
    (belief.train.steps, belief.train.batch_size) = (60, 16);
    (belief.train.eval_every, belief.train.eval_windows) = (30, 50);
    belief.train.holdout_every = 2;
    let mut dfbt = train(
        "dfbt-sac",
        "pendulum:delay=4,start=masked",
        600,
        &[("n_step", 4)],
    );
    dfbt.set_agent("belief", format!("@cells/belief/{BELIEF_FILE}"));
    let mut cells = vec![
        Cell::of(Job::Train(train("sac", "pendulum", 600, &[])), &[]),
        Cell::of(dataset(Kind::Random, None, &[]), &[]),
        Cell::of(dataset(Kind::Expert, Some("expert"), &[]), &[]),
        Cell::of(dataset(Kind::Mixed, None, &["random", "expert-data"]), &[]),
        Cell::of(
            Job::Belief(BeliefJob {
                dataset: "mixed".into(),
                file: belief,
            }),
            &[],
        ),
        Cell::of(Job::Train(dfbt), &[]),
    ];
    for (c, id) in cells.iter_mut().zip([
        "expert",
        "random",
        "expert-data",
        "mixed",
        "belief",
        "dfbt-sac",
    ]) {
        c.id = id.into();
    }
    assign_phases(&mut cells);
    cells
}

/// The cells' files with the config.toml of each run made folder-independent (a cell's
/// config records the absolute path `@cells/ID` resolved to).
fn files(out: &Path) -> BTreeMap<String, Vec<u8>> {
    let prefix = format!("{}/", out.join("cells").display());
    tree_without_wall_clock(&out.join("cells"))
        .into_iter()
        .map(|(rel, bytes)| {
            let bytes = if rel.ends_with("config.toml") {
                String::from_utf8(bytes)
                    .unwrap()
                    .replace(&prefix, "@cells/")
                    .into_bytes()
            } else {
                bytes
            };
            (rel, bytes)
        })
        .collect()
}

#[test]
fn a_pipeline_grid_runs_in_phases_and_shards_to_the_same_bytes() {
    let cells = cells();
    let phases: Vec<u8> = cells.iter().map(|c| c.phase).collect();
    assert_eq!(phases, [0, 1, 1, 2, 3, 4], "phases from the cells' inputs");

    let dir = scratch("pipeline_grid", "phases");
    let whole = dir.join("whole");
    run_cells(&cells, &whole, Selection::default(), 2, Progress::Quiet).unwrap();
    for f in [
        "random/dataset.safetensors",
        "mixed/dataset.safetensors",
        "belief/belief.safetensors",
        "belief/forecast.json",
        "dfbt-sac/summary.json",
    ] {
        assert!(whole.join("cells").join(f).is_file(), "{f} missing");
    }
    let belief = fs::read(whole.join("cells/belief/belief.safetensors")).unwrap();
    let text = String::from_utf8_lossy(&belief);
    assert!(
        text.contains("@cells/mixed/dataset.safetensors")
            && !text.contains(&*dir.to_string_lossy()),
        "the belief names its dataset as a cell, not as a path"
    );

    // a phase before the one it reads: refused, nothing written
    let early = dir.join("early");
    let e = run_cells(
        &cells,
        &early,
        Selection {
            phase: Some(3),
            ..Selection::default()
        },
        1,
        Progress::Quiet,
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("cell belief: it reads cell mixed, which is not finished"),
        "{e}"
    );
    assert!(
        !early.join("cells/belief").exists(),
        "the belief cell started"
    );

    // a pass per phase, two shards each, one cell at a time
    let passes = dir.join("passes");
    for phase in 0..=4 {
        for index in 0..2 {
            run_cells(
                &cells,
                &passes,
                Selection {
                    shard: Some(Shard { index, count: 2 }),
                    phase: Some(phase),
                    cell: None,
                },
                1,
                Progress::Quiet,
            )
            .unwrap();
        }
    }
    assert_same_files(
        &files(&passes),
        &files(&whole),
        "phase-by-phase shards vs one process",
    );
}
