//! `envs::check` on reference files in the shared (full) format: passes on the real data and
//! reports a deliberately corrupted row.

use std::path::PathBuf;

use envs::check::{check_file, check_rows};
use serde_json::Value;

fn data(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(p)
}

#[test]
fn real_reference_files_pass() {
    for (env, file, rows) in [
        ("acrobot", "acrobot/single_step.jsonl", 351),
        ("acrobot", "acrobot/derivs.jsonl", 320),
        ("acrobot-nips", "acrobot/single_step_nips.jsonl", 120),
        ("cartpole", "cartpole/single_step_semi_implicit.jsonl", 152),
        ("cartpole", "cartpole/episodes_full_sample.jsonl", 2),
        ("pendulum", "pendulum/single_step.jsonl", 912),
        ("ib", "ib/gym_sp50_discrete_300.jsonl", 300),
        ("ib", "ib/ids_nonstationary_p85_400.jsonl", 400),
    ] {
        let r = check_file(env, &data(file)).unwrap();
        assert_eq!(r.rows, rows, "{file}");
        assert!(
            r.passed(),
            "{file}: {:?}",
            &r.failures[..r.failures.len().min(3)]
        );
        assert_eq!(
            (r.max_state_dev, r.max_obs_dev, r.max_reward_dev),
            (0.0, 0.0, 0.0),
            "{file}: bit-exact"
        );
    }
}

#[test]
fn a_corrupted_row_is_reported() {
    let text = std::fs::read_to_string(data("cartpole/episodes_full_sample.jsonl")).unwrap();
    let mut rows: Vec<Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    rows[0]["steps"][3]["state_after"][0] =
        Value::from(rows[0]["steps"][3]["state_after"][0].as_f64().unwrap() + 1e-6);
    rows[1]["return"] = Value::from(0.0);
    let r = check_rows("cartpole", &rows).unwrap();
    assert!(!r.passed());
    assert!(
        r.failures
            .iter()
            .any(|f| f.contains("shared-ep04 step 3: state deviation")),
        "{:?}",
        r.failures
    );
    assert!(
        r.failures.iter().any(|f| f.contains("shared-ep05: return")),
        "{:?}",
        r.failures
    );
    assert!(
        check_rows("cartpole", &[serde_json::json!({"id": "x"})])
            .unwrap_err()
            .contains("not a derivative, single-step or episode row")
    );
}
