//! `delayrl train --tensorboard`: the event files in a run folder, read back with
//! TensorBoard's own reader (`EventAccumulator`, from the `tensorboard` package installed into
//! `target/venv-tb` once), hold every scalar of metrics.jsonl at its step — the f32 rounding
//! of the logged value — and nothing else; after a resume from a checkpoint behind the logs
//! (a killed run), they equal an uninterrupted run's, without duplicates.
//!
//! Needs python3 (with venv), and network access to PyPI on the first run.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::{delayrl, tail};

/// The TensorBoard release the test reads with.
const TENSORBOARD: &str = "tensorboard==2.21.0";

/// A small DQN run whose resume is bit-exact also when extended (no schedule over
/// total_steps: tests/train_cli.rs), evaluating every 1000 steps.
const CONFIG: &str = r#"
algo = "dqn"
env = "cartpole"
[trainer]
random_steps = 500
update_after = 500
eval_every = 1000
eval_episodes = 3
lr_final_fraction = 1.0
n_step = 2
seed = 5
[agent]
hidden = [32, 32]
batch_size = 32
"#;

/// The venv's python, installed once (both tests ask; the first installs, the other waits).
fn python() -> PathBuf {
    static VENV: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    VENV.get_or_init(|| common::python_venv("venv-tb", &[TENSORBOARD]))
        .join("bin/python")
}

fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("tensorboard_{name}"));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn train(args: &[&str]) {
    let (code, _, stderr) = delayrl(&[&["train", "--quiet"], args].concat());
    assert_eq!(code, 0, "delayrl train {args:?}: {stderr}");
}

/// (tag, step) → (value, wall time), as TensorBoard reads `dir/tensorboard`; panics on a
/// (tag, step) held twice.
type Scalars = BTreeMap<(String, u64), (f32, f64)>;

fn read_back(python: &Path, dir: &Path) -> Scalars {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/tensorboard_scalars.py");
    let out = Command::new(python)
        .arg(&script)
        .arg(dir.join("tensorboard"))
        .output()
        .expect("run python");
    assert!(
        out.status.success(),
        "{}",
        tail(&String::from_utf8_lossy(&out.stderr), 30)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let mut scalars = Scalars::new();
    for row in v["scalars"].as_array().unwrap() {
        let key = (
            row[0].as_str().unwrap().to_string(),
            row[1].as_u64().unwrap(),
        );
        // the reader widens the f32 to a Python float: exact, and so is the way back
        let value = row[2].as_f64().unwrap() as f32;
        let wall = row[3].as_f64().unwrap();
        assert!(
            scalars.insert(key.clone(), (value, wall)).is_none(),
            "{key:?} is in the event file twice"
        );
    }
    scalars
}

/// What the event file must hold by the documented tag scheme (rl/src/tensorboard.rs),
/// from metrics.jsonl: (tag, step) → the f32 rounding of the logged value.
fn expected(dir: &Path) -> BTreeMap<(String, u64), f32> {
    let mut want = BTreeMap::new();
    let mut put = |tag: String, step: u64, v: &serde_json::Value| {
        let v = v.as_f64().unwrap_or_else(|| panic!("{tag}: {v}")) as f32;
        assert!(
            want.insert((tag.clone(), step), v).is_none(),
            "{tag} at {step} twice in metrics.jsonl"
        );
    };
    let text = fs::read_to_string(dir.join("metrics.jsonl")).unwrap();
    for line in text.lines() {
        let r: serde_json::Value = serde_json::from_str(line).unwrap();
        let step = r["step"].as_u64().unwrap();
        match r["kind"].as_str().unwrap() {
            "episode" => {
                put("episode/return".into(), step, &r["return"]);
                put("episode/length".into(), step, &r["length"]);
            }
            "eval" => {
                for k in ["mean", "median", "std", "min", "max"] {
                    put(format!("eval/{k}"), step, &r[k]);
                }
                for (k, v) in r["updates"].as_object().unwrap() {
                    put(format!("train/{k}"), step, v);
                }
            }
            other => panic!("unknown record kind {other}"),
        }
    }
    want
}

/// The read-back scalars equal metrics.jsonl's, tag by tag, step by step, value by value.
fn assert_matches_metrics(got: &Scalars, dir: &Path) {
    let want = expected(dir);
    let got_keys: Vec<_> = got.keys().collect();
    let want_keys: Vec<_> = want.keys().collect();
    if got_keys != want_keys {
        let missing: Vec<_> = want.keys().filter(|k| !got.contains_key(*k)).collect();
        let extra: Vec<_> = got.keys().filter(|k| !want.contains_key(*k)).collect();
        panic!(
            "{}: the event file's (tag, step) differ from metrics.jsonl's: missing {missing:?}, extra {extra:?}",
            dir.display()
        );
    }
    for (k, w) in &want {
        let g = got[k].0;
        assert!(
            g.to_bits() == w.to_bits(),
            "{k:?}: event file {g}, metrics.jsonl {w}"
        );
    }
}

fn values(s: &Scalars) -> Vec<(&(String, u64), u32)> {
    s.iter().map(|(k, v)| (k, v.0.to_bits())).collect()
}

#[test]
fn event_files_hold_every_scalar_of_metrics_jsonl_and_survive_a_resume() {
    let started = std::time::Instant::now();
    let python = python();
    let dir = scratch("runs");
    let cfg = dir.join("run.toml");
    fs::write(&cfg, CONFIG).unwrap();

    // 1. an uninterrupted run of 4000 steps
    let whole = dir.join("whole");
    train(&[
        "--config",
        s(&cfg),
        "--steps",
        "4000",
        "--tensorboard",
        "--out",
        s(&whole),
    ]);
    let files: Vec<_> = fs::read_dir(whole.join("tensorboard"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(files.len(), 1, "one event file per run folder: {files:?}");
    assert!(files[0].starts_with("events.out.tfevents."), "{files:?}");
    let config = fs::read_to_string(whole.join("config.toml")).unwrap();
    assert!(
        config.contains("[log]\ntensorboard = true"),
        "config.toml records the option:\n{config}"
    );
    let w = read_back(&python, &whole);
    assert_matches_metrics(&w, &whole);
    let tags: std::collections::BTreeSet<&str> = w.keys().map(|k| k.0.as_str()).collect();
    for t in [
        "episode/return",
        "episode/length",
        "eval/mean",
        "eval/median",
        "eval/std",
        "eval/min",
        "eval/max",
        "train/loss",
        "train/mean_q",
        "train/epsilon",
    ] {
        assert!(tags.contains(t), "no {t} among {tags:?}");
    }
    assert_eq!(
        w.keys()
            .filter(|k| k.0 == "eval/mean")
            .map(|k| k.1)
            .collect::<Vec<_>>(),
        [1000, 2000, 3000, 4000]
    );

    // 2. the same run killed after logging through step 3000 but before its checkpoint
    // there: 2000 steps, resumed to 3000, then the checkpoint of step 2000 put back (the
    // logs now run 1000 steps past it), then resumed to 4000 without --tensorboard
    // (config.toml keeps it)
    let parts = dir.join("parts");
    train(&[
        "--config",
        s(&cfg),
        "--steps",
        "2000",
        "--tensorboard",
        "--out",
        s(&parts),
    ]);
    let first = read_back(&python, &parts);
    assert_matches_metrics(&first, &parts);
    let saved = dir.join("checkpoint-2000");
    copy_dir(&parts.join("checkpoint"), &saved);
    train(&["--resume", "--steps", "3000", "--out", s(&parts)]);
    fs::remove_dir_all(parts.join("checkpoint")).unwrap();
    copy_dir(&saved, &parts.join("checkpoint"));
    let orphaned = read_back(&python, &parts);
    assert!(orphaned.keys().any(|k| k.1 > 2000 && k.0 == "eval/mean"));
    train(&["--resume", "--steps", "4000", "--out", s(&parts)]);
    let p = read_back(&python, &parts);
    assert_matches_metrics(&p, &parts);
    assert_eq!(
        values(&p),
        values(&w),
        "the resumed run's scalars differ from the uninterrupted run's"
    );
    // the events kept through the resume keep the wall times of the session that logged them
    for (k, (_, wall)) in &first {
        assert_eq!(p[k].1, *wall, "{k:?}: wall time changed on resume");
    }
    let files = fs::read_dir(parts.join("tensorboard")).unwrap().count();
    assert_eq!(files, 1, "a resumed run keeps one event file");
    eprintln!(
        "tensorboard test: {} scalars read back, {:.1} s",
        w.len(),
        started.elapsed().as_secs_f64()
    );
}

#[test]
fn without_the_option_no_event_files_bad_log_keys_refused_and_resume_turns_it_on() {
    let dir = scratch("off");
    let cfg = dir.join("run.toml");
    fs::write(&cfg, CONFIG).unwrap();
    let out = dir.join("run");
    train(&["--config", s(&cfg), "--steps", "1000", "--out", s(&out)]);
    assert!(!out.join("tensorboard").exists());
    let config = fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("[log]\ntensorboard = false"), "{config}");
    // `[log]` is checked like every table: an unknown key is one line, exit 2, nothing written
    let bad = dir.join("bad.toml");
    fs::write(&bad, format!("{CONFIG}\n[log]\ntensorbord = true\n")).unwrap();
    let never = dir.join("never");
    let (code, _, stderr) = delayrl(&["train", "--config", s(&bad), "--out", s(&never)]);
    assert_eq!(code, 2, "{stderr}");
    assert!(
        stderr.contains("[log]") && stderr.contains("tensorbord"),
        "{stderr}"
    );
    assert!(!never.exists());
    // `--resume --tensorboard` turns it on for the rest of the run, the steps already logged
    // included (regenerated from metrics.jsonl)
    train(&[
        "--resume",
        "--steps",
        "2000",
        "--tensorboard",
        "--out",
        s(&out),
    ]);
    let config = fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains("[log]\ntensorboard = true"), "{config}");
    let got = read_back(&python(), &out);
    assert_matches_metrics(&got, &out);
    assert!(got.contains_key(&("eval/mean".to_string(), 1000)));
}

fn copy_dir(from: &Path, to: &Path) {
    fs::create_dir_all(to).unwrap();
    for e in fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.path().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            fs::copy(e.path(), &dest).unwrap();
        }
    }
}
