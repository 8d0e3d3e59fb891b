//! The `delayrl` binary as a user runs it.

mod common;
use common::delayrl;

fn data(p: &str) -> String {
    format!("{}/../envs/tests/data/{p}", env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn list_documents_every_env_and_its_options() {
    let (code, out, _) = delayrl(&["list"]);
    assert_eq!(code, 0);
    for needle in [
        "acrobot",
        "cartpole",
        "pendulum",
        "lqr",
        "variant",
        "torque_noise",
        "delay",
        "start",
    ] {
        assert!(out.contains(needle), "`{needle}` missing from:\n{out}");
    }
}

#[test]
fn rollout_prints_return_statistics() {
    let args = [
        "rollout",
        "--env",
        "pendulum:delay=2",
        "--policy",
        "random",
        "--episodes",
        "20",
        "--seed",
        "3",
        "--json",
    ];
    let (code, out, err) = delayrl(&args);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["episodes"], 20);
    let mean = v["return_mean"].as_f64().unwrap();
    // a random Pendulum policy scores about −1,200 (Gymnasium: −1,100 to −1,300)
    assert!(
        (-1600.0..-900.0).contains(&mean),
        "random Pendulum return {mean}"
    );
    assert!(v["return_min"].as_f64().unwrap() <= mean && mean <= v["return_max"].as_f64().unwrap());
    // same seed, same numbers
    assert_eq!(delayrl(&args).1, out);
    let (code, out, _) = delayrl(&[
        "rollout",
        "--env",
        "acrobot",
        "--policy",
        "zero",
        "--episodes",
        "2",
        "--steps",
        "50",
    ]);
    assert_eq!(code, 0);
    assert!(out.contains("return_mean -50.0000"), "{out}");
}

#[test]
fn bad_input_is_a_one_line_error_with_exit_code_2() {
    for args in [
        &["rollout", "--env", "walker", "--policy", "random"][..],
        &[
            "rollout",
            "--env",
            "cartpole:colour=red",
            "--policy",
            "random",
        ],
        &["rollout", "--env", "cartpole", "--policy", "zero"],
        &["rollout", "--env", "cartpole", "--policy", "sideways"],
        &[
            "check-env",
            "--env",
            "cartpole",
            "--reference",
            "/nonexistent.jsonl",
        ],
        &["frobnicate"],
    ] {
        let (code, _, err) = delayrl(args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(!err.trim().is_empty());
    }
}

#[test]
fn check_env_passes_on_reference_data_and_fails_on_a_mismatch() {
    let (code, out, err) = delayrl(&[
        "check-env",
        "--env",
        "cartpole",
        "--reference",
        &data("cartpole/single_step.jsonl"),
        &data("cartpole/episodes_full_sample.jsonl"),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("208 rows") && out.contains("— ok"), "{out}");
    // one row whose recorded reward was altered must be reported, with exit code 1
    let bad = std::env::temp_dir().join(format!("delayrl-bad-{}.jsonl", std::process::id()));
    let row = std::fs::read_to_string(data("cartpole/single_step.jsonl"))
        .unwrap()
        .lines()
        .next()
        .unwrap()
        .replace("\"reward\":1.0", "\"reward\":0.5");
    std::fs::write(&bad, row).unwrap();
    let (code, out, _) = delayrl(&[
        "check-env",
        "--env",
        "cartpole",
        "--reference",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("MISMATCH") && out.contains("reward 1 vs 0.5"),
        "{out}"
    );
}

#[test]
fn the_demo_subcommand_trains_the_mlp() {
    let (code, out, _) = delayrl(&["demo", "--steps", "200"]);
    assert_eq!(code, 0);
    assert!(out.contains("mse") && out.contains("done in"), "{out}");
}

/// The walkers replay MuJoCo's fixtures (the copies in envs/tests/data/walkers/); a fixture
/// with one number altered is reported with exit code 1.
#[test]
fn check_env_replays_the_walker_fixtures() {
    for env in ["hopper", "walker2d", "halfcheetah"] {
        let (code, out, err) = delayrl(&[
            "check-env",
            "--env",
            env,
            "--reference",
            &data("walkers/random_states.json"),
            &data("walkers/free_flight.json"),
            &data("walkers/contact_rollouts.json"),
        ]);
        assert_eq!(code, 0, "{env}: {out}{err}");
        for section in [
            "random states",
            "free flight, euler",
            "free flight, rk4",
            "free-running",
        ] {
            assert!(out.contains(section), "{env}: no {section} in {out}");
        }
        assert!(!out.contains("MISMATCH"), "{out}");
    }
    // HalfCheetah's first free-flight qpos, shifted by 1e-6 at its first coordinate
    let text = std::fs::read_to_string(data("walkers/free_flight.json")).unwrap();
    let mut file: serde_json::Value = serde_json::from_str(&text).unwrap();
    let x = &mut file["models"]["half_cheetah"]["euler"]["qpos_after_each_sim_step"][0][0];
    *x = serde_json::json!(x.as_f64().unwrap() + 1e-6);
    let bad = std::env::temp_dir().join(format!("delayrl-bad-ff-{}.json", std::process::id()));
    std::fs::write(&bad, file.to_string()).unwrap();
    let (code, out, _) = delayrl(&[
        "check-env",
        "--env",
        "halfcheetah",
        "--reference",
        bad.to_str().unwrap(),
    ]);
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("free flight, euler") && out.contains("MISMATCH"),
        "{out}"
    );
    let _ = std::fs::remove_file(bad);
}

/// `delayrl train … | head -1`: a reader that has closed the pipe when delayrl prints its
/// summary ends delayrl quietly (the default SIGPIPE action, as Unix tools), never with a
/// panic and a backtrace; the run folder is complete by then.
#[test]
fn a_closed_stdout_pipe_ends_quietly() {
    use std::os::unix::process::ExitStatusExt;
    use std::process::{Command, Stdio};
    let out = std::path::PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("cli_closed_pipe");
    let _ = std::fs::remove_dir_all(&out);
    let mut child = Command::new(env!("CARGO_BIN_EXE_delayrl"))
        .args([
            "train", "--algo", "sac", "--env", "pendulum", "--steps", "300",
        ])
        .args(["--quiet", "--out", out.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // the reader goes away long before the summary is printed, at the end of the run
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.is_empty(), "stderr: {err}");
    assert_eq!(o.status.signal(), Some(13), "{:?}", o.status);
    assert!(
        out.join("summary.json").is_file(),
        "the run folder is incomplete"
    );
}
