//! The grid machinery of `delayrl reproduce` (rl/src/reproduce/grid.rs) as a user and a
//! cluster drive it, on the tiny grid `adrl-toy --quick --seeds 1` (8 cells, seconds):
//! shards merged into the same bytes as one run, cells that do not depend on the schedule,
//! finished cells never rerun, interrupted cells resumed to the same files, `--list-cells`
//! ids that `--cell` takes (also from concurrent processes, as Ray tasks run them), and bad
//! requests refused with nothing written.

use std::fs;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

mod common;
use common::grid::*;

const PREFIX: &str = "reproduce";

/// The unsharded run every test compares with: `--jobs 2`, RAYON_NUM_THREADS=2.
fn base() -> &'static Path {
    static BASE: OnceLock<PathBuf> = OnceLock::new();
    BASE.get_or_init(|| {
        let out = scratch(PREFIX, "base").join("out");
        toy_env(1, &out, &["--jobs", "2"], &[("RAYON_NUM_THREADS", "2")]);
        out
    })
}

/// `--shard 0/3`, `1/3` and `2/3`, each into its own folder.
fn shards() -> &'static [PathBuf] {
    static SHARDS: OnceLock<Vec<PathBuf>> = OnceLock::new();
    SHARDS.get_or_init(|| {
        let dir = scratch(PREFIX, "shards");
        (0..3)
            .map(|i| {
                let out = dir.join(format!("shard{i}"));
                let o = toy(1, &out, &["--shard", &format!("{i}/3")]);
                assert!(o.stdout.contains("delayrl merge"), "{}", o.stdout);
                out
            })
            .collect()
    })
}

fn cell_ids(seeds: usize) -> Vec<String> {
    toy_cells(seeds)
        .iter()
        .map(|c| c["id"].as_str().unwrap().to_string())
        .collect()
}

fn merge(dirs: &[&Path], out: &Path) -> Output {
    let mut args = vec!["merge"];
    args.extend(dirs.iter().map(|d| s(d)));
    args.extend(["--out", s(out)]);
    delayrl_env(&args, &[])
}

#[test]
fn shards_merged_give_the_unsharded_tables_byte_for_byte() {
    let shards = shards();
    let ids = cell_ids(1);
    // a shard writes no table, and holds exactly the cells whose index ≡ i (mod 3)
    for (i, d) in shards.iter().enumerate() {
        for f in TABLE_FILES {
            assert!(!d.join(f).exists(), "shard {i} wrote {f}");
        }
        let mut held: Vec<String> = fs::read_dir(d.join("cells"))
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        held.sort();
        let mut want: Vec<String> = ids.iter().skip(i).step_by(3).cloned().collect();
        want.sort();
        assert_eq!(held, want, "shard {i}/3");
    }
    let dir = scratch(PREFIX, "merged");
    let refs: Vec<&Path> = shards.iter().map(|p| p.as_path()).collect();
    let out = dir.join("merged");
    let o = merge(&refs, &out);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert_same_files(
        &tables(&out),
        &tables(base()),
        "merge of 3 shards vs unsharded",
    );
    // the order of the folders does not matter
    let out = dir.join("merged-reversed");
    let reversed: Vec<&Path> = refs.iter().rev().copied().collect();
    assert_eq!(merge(&reversed, &out).code, 0);
    assert_same_files(
        &tables(&out),
        &tables(base()),
        "reversed merge vs unsharded",
    );
    // and the merged cells are the unsharded run's (but for the wall clock)
    let mut cells = std::collections::BTreeMap::new();
    for d in shards {
        cells.extend(tree_without_wall_clock(&d.join("cells")));
    }
    assert_same_files(
        &cells,
        &tree_without_wall_clock(&base().join("cells")),
        "the shards' cells vs the unsharded run's",
    );
}

#[test]
fn cells_do_not_depend_on_jobs_or_rayon_threads() {
    let dir = scratch(PREFIX, "schedule");
    let want = tree_without_wall_clock(base());
    for (name, jobs, rayon) in [("jobs1", "1", "2"), ("rayon1", "2", "1")] {
        let out = dir.join(name);
        toy_env(1, &out, &["--jobs", jobs], &[("RAYON_NUM_THREADS", rayon)]);
        assert_same_files(
            &tree_without_wall_clock(&out),
            &want,
            &format!("--jobs {jobs} RAYON_NUM_THREADS={rayon} vs --jobs 2 RAYON_NUM_THREADS=2"),
        );
    }
}

#[test]
fn a_finished_cell_is_never_rerun() {
    let dir = scratch(PREFIX, "rerun");
    let out = dir.join("out");
    toy(1, &out, &["--jobs", "2"]);
    let cells = snapshot(&out.join("cells"));
    let first_tables = tables(&out);
    // the whole grid again, one shard again, one cell again
    toy(1, &out, &[]);
    toy(1, &out, &["--shard", "1/3"]);
    let one = cell_ids(1)[4].clone();
    toy(1, &out, &["--cell", &one]);
    let again = snapshot(&out.join("cells"));
    let changed: Vec<&String> = cells
        .iter()
        .filter(|(k, v)| again.get(*k) != Some(v))
        .map(|(k, _)| k)
        .collect();
    assert!(
        changed.is_empty() && again.len() == cells.len(),
        "rerunning touched finished cells' files (mtime or bytes): {changed:?}"
    );
    assert_same_files(&tables(&out), &first_tables, "the table after reruns");
}

/// Runs cell `id` alone into a fresh folder: (the grid folder, the cell's folder).
fn one_cell(dir: &Path, name: &str, id: &str) -> (PathBuf, PathBuf) {
    let out = dir.join(name);
    toy(1, &out, &["--cell", id]);
    let cell = out.join("cells").join(id);
    assert!(cell.join("summary.json").is_file());
    (out, cell)
}

/// `delayrl train` of the cell's own config with a smaller budget: its run folder at `steps`.
fn shorter_run(dir: &Path, cell: &Path, steps: u64) -> PathBuf {
    let short = dir.join(format!("short{steps}"));
    ok(&[
        "train",
        "--config",
        s(&cell.join("config.toml")),
        "--steps",
        &steps.to_string(),
        "--out",
        s(&short),
        "--quiet",
    ]);
    short
}

fn copy_dir(from: &Path, to: &Path) {
    let _ = fs::remove_dir_all(to);
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        if e.path().is_dir() {
            copy_dir(&e.path(), &to.join(e.file_name()));
        } else {
            fs::copy(e.path(), to.join(e.file_name())).unwrap();
        }
    }
}

#[test]
fn an_interrupted_cell_resumes_from_its_checkpoint_to_the_same_files() {
    let dir = scratch(PREFIX, "resume");
    // the deterministic AD-QL(5) cell: 100 episodes, a checkpoint every 10
    let id = cell_ids(1)[2].clone();
    let want = tree_without_wall_clock(&base().join("cells").join(&id));
    let (_, full) = one_cell(&dir, "full", &id);
    assert_same_files(
        &tree_without_wall_clock(&full),
        &want,
        "a --cell run vs the same cell of the whole grid",
    );
    let short = shorter_run(&dir, &full, 40);
    const PLANTED: f64 = 1e6;
    let metrics = fs::read_to_string(full.join("metrics.jsonl")).unwrap();
    let upto = |step: u64| -> String {
        metrics
            .lines()
            .filter(|l| {
                let v: serde_json::Value = serde_json::from_str(l).unwrap();
                v["step"].as_u64().unwrap() <= step
            })
            .map(|l| format!("{l}\n"))
            .collect()
    };
    // the cell's folder as a kill would leave it, in several ways
    type Damage<'a> = Box<dyn Fn(&Path) + 'a>;
    let cases: Vec<(&str, Damage)> = vec![
        (
            // killed right after the checkpoint at 40: logs, curves and checkpoint agree
            "killed at a checkpoint",
            Box::new(|c: &Path| {
                fs::write(c.join("metrics.jsonl"), upto(40)).unwrap();
                for f in ["curve.csv", "curve.svg"] {
                    fs::copy(short.join(f), c.join(f)).unwrap();
                }
                copy_dir(&short.join("checkpoint"), &c.join("checkpoint"));
            }),
        ),
        (
            // killed between checkpoints: the logs ran on to 47, the last line cut short
            "killed between checkpoints, mid-line",
            Box::new(|c: &Path| {
                let mut m = upto(47);
                m.push_str(r#"{"kind":"episode","step":48,"epis"#);
                fs::write(c.join("metrics.jsonl"), m).unwrap();
                copy_dir(&short.join("checkpoint"), &c.join("checkpoint"));
            }),
        ),
        (
            // killed while swapping checkpoints: only checkpoint.old is there
            "killed while swapping checkpoints",
            Box::new(|c: &Path| {
                fs::write(c.join("metrics.jsonl"), upto(45)).unwrap();
                fs::remove_dir_all(c.join("checkpoint")).unwrap();
                copy_dir(&short.join("checkpoint"), &c.join("checkpoint.old"));
            }),
        ),
    ];
    for (k, (what, damage)) in cases.iter().enumerate() {
        let (out, cell) = one_cell(&dir, &format!("case{k}"), &id);
        fs::remove_file(cell.join("summary.json")).unwrap();
        damage(&cell);
        let ck = ["checkpoint", "checkpoint.old"]
            .map(|n| cell.join(n))
            .into_iter()
            .find(|p| p.is_dir())
            .unwrap();
        fs::write(
            ck.join("run.json"),
            format!("{{\"wall_seconds\":{PLANTED:.1}}}"),
        )
        .unwrap();
        let o = toy(1, &out, &["--cell", &id]);
        assert!(o.stdout.contains("1 cells done"), "{what}: {}", o.stdout);
        assert_same_files(
            &tree_without_wall_clock(&cell),
            &want,
            &format!("{what}: the resumed cell vs an uninterrupted run"),
        );
        // it resumed from the checkpoint (the first 40 episodes were not run again): the
        // wall clock we planted in it carried on
        let ran: serde_json::Value =
            serde_json::from_str(&fs::read_to_string(cell.join("summary.json")).unwrap()).unwrap();
        assert!(
            ran["wall_seconds"].as_f64().unwrap() >= PLANTED,
            "{what}: did not resume from the checkpoint: {ran}"
        );
    }
}

#[test]
fn list_cells_ids_are_stable_unique_and_taken_by_cell_even_concurrently() {
    let cells = toy_cells(1);
    assert_eq!(cells.len(), 8);
    let ids = cell_ids(1);
    let mut unique = ids.clone();
    unique.sort();
    unique.dedup();
    assert_eq!(unique.len(), ids.len(), "ids repeat: {ids:?}");
    for (k, c) in cells.iter().enumerate() {
        assert_eq!(c["index"], k);
        assert_eq!(c["phase"], 0);
        let id = c["id"].as_str().unwrap();
        assert!(
            id.chars()
                .all(|ch| ch.is_ascii_alphanumeric() || "-._".contains(ch)),
            "{id}: not file-system safe"
        );
        for key in ["algo", "env", "seed", "steps", "labels"] {
            assert!(!c[key].is_null(), "{c}: no {key}");
        }
    }
    // stable: the same on every call, and a cell keeps its id when the grid grows
    assert_eq!(cell_ids(1), ids);
    let two = cell_ids(2);
    assert_eq!(two.len(), 16);
    for id in &ids {
        assert!(two.contains(id), "{id} is not in the --seeds 2 grid");
    }
    // every id is taken by --cell: all of them at once, as concurrent processes (Ray tasks)
    // into one fresh folder, then merged in place
    let dir = scratch(PREFIX, "cells");
    let out = dir.join("out");
    let children: Vec<_> = ids
        .iter()
        .map(|id| {
            std::process::Command::new(env!("CARGO_BIN_EXE_delayrl"))
                .args(TOY)
                .args(["--seeds", "1", "--out", s(&out), "--quiet", "--jobs", "1"])
                .args(["--cell", id])
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for (id, child) in ids.iter().zip(children) {
        let o = child.wait_with_output().unwrap();
        assert!(
            o.status.success(),
            "--cell {id} beside the other cells: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(out.join("cells").join(id).join("summary.json").is_file());
    }
    for f in TABLE_FILES {
        assert!(!out.join(f).exists(), "a --cell run wrote {f}");
    }
    let o = merge(&[&out], &out);
    assert_eq!(o.code, 0, "{}", o.stderr);
    assert_same_files(
        &tables(&out),
        &tables(base()),
        "--cell runs merged vs unsharded",
    );
    // the folder grows to two seeds: its cells are reused (not rerun), the new ones run
    let before: Vec<Vec<u8>> = ids
        .iter()
        .map(|id| fs::read(out.join("cells").join(id).join("summary.json")).unwrap())
        .collect();
    let o = delayrl_env(
        &[&TOY[..], &["--seeds", "2", "--out", s(&out), "--quiet"]].concat(),
        &[],
    );
    assert_eq!(o.code, 0, "{}", o.stderr);
    for (id, b) in ids.iter().zip(&before) {
        let now = fs::read(out.join("cells").join(id).join("summary.json")).unwrap();
        assert_eq!(&now, b, "{id} was rerun when the grid grew");
    }
    for id in &two {
        assert!(out.join("cells").join(id).join("summary.json").is_file());
    }
    let grid: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("grid.json")).unwrap()).unwrap();
    assert_eq!(grid["cells"].as_array().unwrap().len(), 16);
}

/// Asserts `delayrl args…` fails with exit code 2 and one line on stderr containing
/// `needle`, printing nothing on stdout.
fn refused(args: &[&str], needle: &str) {
    let o = delayrl_env(args, &[]);
    let what = format!("delayrl {}", args.join(" "));
    assert_eq!(o.code, 2, "{what}: {}{}", o.stdout, o.stderr);
    assert_eq!(o.stdout, "", "{what}");
    let lines: Vec<&str> = o.stderr.lines().collect();
    assert_eq!(lines.len(), 1, "{what}: not one line:\n{}", o.stderr);
    assert!(lines[0].starts_with("delayrl: "), "{what}: {}", lines[0]);
    assert!(
        lines[0].contains(needle),
        "{what}: `{needle}` not in {}",
        lines[0]
    );
}

#[test]
fn bad_requests_are_one_line_errors_that_write_nothing() {
    let dir = scratch(PREFIX, "bad");
    let fresh = dir.join("fresh");
    let toy_args = |out: &Path, extra: &[&str]| -> Vec<String> {
        let mut a: Vec<String> = TOY.iter().map(|x| x.to_string()).collect();
        a.extend(["--out", s(out)].map(String::from));
        if !extra.contains(&"--seeds") {
            a.extend(["--seeds", "1"].map(String::from));
        }
        a.extend(extra.iter().map(|x| x.to_string()));
        a
    };
    let run = |args: Vec<String>, needle: &str| {
        let args: Vec<&str> = args.iter().map(|a| a.as_str()).collect();
        refused(&args, needle);
    };
    for shard in ["3/3", "0/0", "x", "1", "1/", "/3", "-1/3", "1/3/4"] {
        run(toy_args(&fresh, &[&format!("--shard={shard}")]), "--shard");
        assert!(!fresh.exists(), "--shard {shard} wrote {}", fresh.display());
    }
    run(
        vec![
            "reproduce".into(),
            "no-such-grid".into(),
            "--out".into(),
            s(&fresh).into(),
        ],
        "unknown reproduction `no-such-grid`",
    );
    assert!(!fresh.exists());
    run(
        toy_args(&fresh, &["--cell", "no-such-cell"]),
        "--cell no-such-cell",
    );
    assert!(
        !fresh.exists(),
        "an unknown --cell wrote {}",
        fresh.display()
    );
    // a folder of another grid, or of this grid with other options, or of something else
    let other = dir.join("other");
    fs::create_dir_all(other.join("cells")).unwrap();
    fs::copy(base().join("grid.json"), other.join("grid.json")).unwrap();
    fs::write(other.join("notes.txt"), "mine").unwrap();
    let before = snapshot(&other);
    let full_toy: Vec<String> = ["reproduce", "adrl-toy", "--seeds", "2", "--out", s(&other)]
        .map(String::from)
        .to_vec();
    run(full_toy, "holds adrl-toy with GridOptions { quick: true");
    let mut quick_acrobot: Vec<String> =
        ["reproduce", "adrl-acrobot", "--quick", "--out", s(&other)]
            .map(String::from)
            .to_vec();
    run(quick_acrobot.clone(), "holds adrl-toy");
    quick_acrobot.extend(["--cell".into(), "x".into()]);
    run(quick_acrobot, "holds adrl-toy");
    assert_eq!(
        snapshot(&other),
        before,
        "a refused run changed {}",
        other.display()
    );
    let mine = dir.join("mine");
    fs::create_dir_all(&mine).unwrap();
    fs::write(mine.join("thesis.tex"), "mine").unwrap();
    let before = snapshot(&mine);
    run(toy_args(&mine, &[]), "holds no grid.json");
    assert_eq!(snapshot(&mine), before);
    // merge of a folder that is no grid's
    let o = merge(&[&mine], &dir.join("merged"));
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(!dir.join("merged").exists());
}

#[test]
fn merge_of_incomplete_shards_names_a_missing_cell() {
    let shards = shards();
    let ids = cell_ids(1);
    let dir = scratch(PREFIX, "incomplete");
    // shard 2/3 is missing: its first cell (index 2) is named
    let out = dir.join("two-of-three");
    let o = merge(&[&shards[0], &shards[1]], &out);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert_eq!(o.stderr.lines().count(), 1, "{}", o.stderr);
    assert!(
        o.stderr
            .contains(&format!("cell {} is not finished", ids[2])),
        "{}",
        o.stderr
    );
    assert!(!out.exists(), "a failed merge wrote {}", out.display());
    // a cell that did not finish (no summary.json) is missing too
    let partial = dir.join("partial");
    copy_dir(&shards[1], &partial);
    fs::remove_file(partial.join("cells").join(&ids[4]).join("summary.json")).unwrap();
    let o = merge(&[&shards[0], &partial, &shards[2]], &out);
    assert_eq!(o.code, 2, "{}", o.stderr);
    assert!(
        o.stderr
            .contains(&format!("cell {} is not finished", ids[4])),
        "{}",
        o.stderr
    );
    assert!(!out.exists());
}

#[test]
fn a_cell_that_reads_an_unfinished_cell_is_refused() {
    // adrl-mujoco's DIDA cells (phase 1) read the delay-free SAC cell of their task and seed
    let o = ok(&[
        "reproduce",
        "adrl-mujoco",
        "--quick",
        "--seeds",
        "1",
        "--list-cells",
    ]);
    let cells: Vec<serde_json::Value> = o
        .stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let dida = cells
        .iter()
        .find(|c| c["phase"] == 1)
        .expect("a phase-1 cell");
    let expert = cells
        .iter()
        .find(|c| {
            c["phase"] == 0
                && c["algo"] == "sac"
                && c["labels"]["a_task"] == dida["labels"]["a_task"]
                && c["labels"]["d_seed"] == dida["labels"]["d_seed"]
        })
        .expect("its expert's cell");
    let (dida, expert) = (dida["id"].as_str().unwrap(), expert["id"].as_str().unwrap());
    let dir = scratch(PREFIX, "phases");
    let out = dir.join("out");
    let args = [
        "reproduce",
        "adrl-mujoco",
        "--quick",
        "--seeds",
        "1",
        "--out",
        s(&out),
        "--quiet",
        "--cell",
        dida,
    ];
    let needle = format!("cell {dida}: it reads cell {expert}, which is not finished");
    // no expert at all
    refused(&args, &needle);
    // an expert still training (another shard's): a SAC run with a checkpoint, no summary
    let partial = out.join("cells").join(expert);
    ok(&[
        "train",
        "--algo",
        "sac",
        "--env",
        "hopper",
        "--steps",
        "300",
        "--out",
        s(&partial),
        "--quiet",
    ]);
    fs::remove_file(partial.join("summary.json")).unwrap();
    refused(&args, &needle);
    assert!(
        !out.join("cells").join(dida).exists(),
        "the DIDA cell started"
    );
}

#[test]
fn belief_models_measures_every_belief_and_says_which_are_missing() {
    let out = scratch(PREFIX, "belief_models").join("out");
    let o = ok(&["reproduce", "belief-models", "--quick", "--out", s(&out)]);
    let md = fs::read_to_string(out.join("table.md")).unwrap();
    assert!(o.stdout.contains(md.trim_end()), "prints its table.md");
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let rows = json["rows"].as_array().unwrap();
    // 3 measured models × Δ 4, 8, 16
    assert_eq!(rows.len(), 9, "{json}");
    for r in rows {
        assert!(r["parameters"].as_u64().unwrap() > 1_000, "{r}");
        let (mean, min) = (
            r["inference_ms_mean"].as_f64().unwrap(),
            r["inference_ms_min"].as_f64().unwrap(),
        );
        assert!(min > 0.0 && min <= mean && mean < 1e3, "{r}");
    }
    // the recursive model unrolls Δ steps: its forecast costs more at Δ = 16 than at 4
    let recursive: Vec<f64> = rows
        .iter()
        .filter(|r| r["model"].as_str().unwrap().starts_with("Recursive"))
        .map(|r| r["inference_ms_min"].as_f64().unwrap())
        .collect();
    assert!(recursive[2] > recursive[0], "{recursive:?}");
    assert!(
        md.contains("| Diffusion | 16 | not implemented (3.96)"),
        "{md}"
    );
    refused(
        &[
            "reproduce",
            "belief-models",
            "--seeds",
            "3",
            "--out",
            s(&out),
        ],
        "belief-models measures inference times in one process",
    );
}

#[test]
fn ars_lqr_reports_the_riccati_optimum_beside_the_learned_policy() {
    // one seed of the quick grid (1M steps, ~1 s): the table's optimum is the env's, and the
    // learned policy's sampled cost is within 10 % of it
    let out = scratch(PREFIX, "ars_lqr").join("out");
    ok(&[
        "reproduce",
        "ars-lqr",
        "--quick",
        "--seeds",
        "1",
        "--out",
        s(&out),
    ]);
    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    let value = |row: usize| {
        json["rows"][row]["cells"][0]["ours"]["mean"]
            .as_f64()
            .unwrap()
    };
    let expected = envs::Lqr::new(envs::LqrConfig::dean())
        .unwrap()
        .optimal_return()
        .unwrap();
    use envs::Env;
    assert_eq!(value(1), expected, "{json}");
    assert!(value(2) < 10.0, "{}% above the optimum", value(2));
    assert!(
        fs::read_to_string(out.join("report.html"))
            .unwrap()
            .contains("<svg")
    );
}

#[test]
fn sunrise_gym_is_sac_against_sunrise_on_the_same_settings_clean_and_noisy() {
    // the full grid: 3 tasks × {sac, sunrise-sac} × the reference's 4 seeds × {clean, noisy}
    let r = rl::reproduce::reproduction("sunrise-gym").unwrap();
    let opts = rl::reproduce::grid::GridOptions::default();
    let cells = (r.cells)(&opts).unwrap();
    assert_eq!(cells.len(), 48);
    let mut seeds: Vec<u64> = cells.iter().map(|c| c.config().unwrap().seed()).collect();
    seeds.sort();
    seeds.dedup();
    assert_eq!(seeds, [1234, 2341, 3412, 4123]);
    let find = |algo: &str, reward: &str| {
        cells
            .iter()
            .map(|c| c.config().unwrap())
            .find(|c| {
                c.algo == algo
                    && c.env == "hopper"
                    && c.seed() == 1234
                    && (c.trainer["reward_noise"].as_float() == Some(1.0)) == (reward == "noisy")
            })
            .unwrap_or_else(|| panic!("{algo} {reward}"))
    };
    let (sac, sunrise) = (find("sac", "clean"), find("sunrise-sac", "clean"));
    assert_eq!(sac.total_steps(), 200_000);
    // the two methods differ only in the ensemble: the same trainer, the same SAC settings
    assert_eq!(sac.trainer, sunrise.trainer);
    let mut without = sunrise.agent.clone();
    let ens = without
        .remove("ensemble")
        .expect("SUNRISE's [agent.ensemble]");
    assert_eq!(sac.agent, without);
    assert_eq!(ens["members"].as_integer(), Some(5));
    assert_eq!(sac.agent["actor_lr"].as_float(), Some(3e-4));
    assert_eq!(sac.agent["policy_frequency"].as_integer(), Some(1));
    // the noisy cells differ from the clean ones by the reward noise alone
    let mut noisy = find("sunrise-sac", "noisy").trainer.clone();
    assert_eq!(
        noisy.remove("reward_noise").and_then(|v| v.as_float()),
        Some(1.0)
    );
    let mut clean = sunrise.trainer.clone();
    clean.remove("reward_noise");
    assert_eq!(noisy, clean);
}

/// `dtcorl-mujoco`'s full table has the paper's Table 2 columns in its order and a row for
/// every row the paper prints (plus the IQL / CQL rows the paper gives for Hopper only), with
/// the paper's number in each cell; `dtcorl-data` has Table 4's rows and columns.
#[test]
fn the_dtcorl_tables_have_the_papers_rows_and_columns() {
    use rl::reproduce::GridOptions;
    use rl::reproduce::dtcorl::{data_cells, data_table, mujoco_cells, mujoco_table};
    let opts = GridOptions {
        seeds: Some(2),
        ..GridOptions::default()
    };
    let paper: serde_json::Value = serde_json::from_str(include_str!(
        "../data/paper-tables/dtcorl_d4rl_mujoco_normalized_table2.json"
    ))
    .unwrap();
    let t = mujoco_table(&opts, &[]).unwrap();
    let want: Vec<String> = paper["columns"]["values"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap().to_string())
        .collect();
    assert_eq!(t.columns, want);
    assert_eq!(t.rows.len(), 2 * 3 * 5, "settings × tasks × methods");
    for r in paper["rows"].as_array().unwrap() {
        let l = &r["labels"];
        let label = format!(
            "{}, {}, {}",
            l["delay_setting"].as_str().unwrap(),
            l["task"].as_str().unwrap(),
            l["method"].as_str().unwrap()
        );
        let row = t
            .rows
            .iter()
            .find(|x| x.label == label)
            .unwrap_or_else(|| panic!("no row {label}"));
        for (c, col) in want.iter().enumerate() {
            assert_eq!(
                row.cells[c].paper.map(|p| p.mean),
                r["values"][col].as_f64(),
                "{label} {col}"
            );
        }
    }
    // the grid: 3 tasks × (2 runs + 4 datasets + 4 beliefs) + 3 × 4 × 2 × 3 × 5 × 2 learners
    assert_eq!(mujoco_cells(&opts).unwrap().len(), 3 * 10 + 720);
    let d = data_table(&opts, &[]).unwrap();
    assert_eq!(d.columns, ["DT-CORL", "Belief-CQL", "Aug-CQL"]);
    let labels: Vec<&str> = d.rows.iter().map(|r| r.label.as_str()).collect();
    assert_eq!(labels, ["25 %", "50 %", "75 %", "100 %"]);
    assert_eq!(d.rows[3].cells[0].paper.map(|p| p.mean), Some(27.8));
    // halfcheetah: 2 runs, 1 dataset, 1 belief; 4 fractions × 3 methods × 2 seeds
    assert_eq!(data_cells(&opts).unwrap().len(), 4 + 24);
}
