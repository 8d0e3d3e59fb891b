//! The learning tests: seeded runs of the presets, each asserting a stated threshold on its
//! own results (docs/learning.md has every seed tried and what it reached).
//!
//! They are one test binary, not three, so that the two cores of CI run them side by side:
//! cargo runs test binaries one after another, and as separate binaries a long
//! single-threaded test (SAC on the hopper, DFBT's pipeline) kept the other core idle for
//! minutes. Run one family with `cargo test --release -p delayrl --test learning -- delayed::`.

/// ARS on the LQR and the hopper (algorithms.md §7).
mod ars;
/// The belief methods: DFBT-SAC, D-SAC and VDPO (algorithms.md §13, §14, §16).
mod belief;
/// DQN, Double DQN and SAC without delay.
mod classic;
/// The delayed-RL family of part 1: A-SAC, BPQL, AD-SAC, DC/AC, DIDA, A-DQN, AD-DQN.
mod delayed;
/// The offline learners and DT-CORL (algorithms.md §15).
mod offline;
/// SUNRISE-SAC and SUNRISE-DQN (algorithms.md §5–6).
mod sunrise;

use std::fs;
use std::path::{Path, PathBuf};
use std::process::Command;

/// A fresh, empty folder for one test, under cargo's scratch directory of this test target.
fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(name);
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// Runs `delayrl ARGS` in `cwd`; panics with its stderr unless it succeeds; returns stdout.
fn delayrl(cwd: &Path, args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_delayrl"))
        .current_dir(cwd)
        .args(args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The final evaluation's mean return in a run folder's summary.json.
fn final_eval(dir: &Path) -> f64 {
    let text = fs::read_to_string(dir.join("summary.json"))
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["final_eval_mean"].as_f64().unwrap()
}
