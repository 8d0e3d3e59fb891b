//! `delayrl train` as a user runs it: the run folder, bit-exact resume, and bad input.

use std::fs;
use std::path::{Path, PathBuf};

mod common;
use common::delayrl;

/// A fresh scratch folder per test (tests run in parallel).
fn scratch(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("train_cli_{name}"));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every file under `dir` with its bytes, by relative path.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.push((rel, fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

fn write_config(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("run.toml");
    fs::write(&p, text).unwrap();
    p
}

const SMALL_DQN: &str = r#"
algo = "dqn"
env = "cartpole"
[trainer]
random_steps = 500
update_after = 500
eval_every = 1000
eval_episodes = 3
[agent]
hidden = [32, 32]
batch_size = 32
"#;

#[test]
fn a_run_folder_has_every_file_and_a_consistent_summary() {
    let dir = scratch("files");
    let cfg = write_config(&dir, SMALL_DQN);
    let out = dir.join("run");
    let (code, stdout, stderr) = delayrl(&[
        "train",
        "--config",
        s(&cfg),
        "--steps",
        "3000",
        "--seed",
        "4",
        "--delay",
        "2",
        "--out",
        s(&out),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stdout.contains("final evaluation"), "{stdout}");
    for f in [
        "config.toml",
        "metrics.jsonl",
        "curve.csv",
        "curve.svg",
        "summary.json",
        "checkpoint/trainer.json",
        "checkpoint/replay.bin",
        "checkpoint/agent/q.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    for key in [
        "algo",
        "env",
        "delay",
        "seed",
        "steps",
        "final_eval_mean",
        "final_eval_median",
        "final_eval_std",
        "best_eval_mean",
        "wall_seconds",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks {key}");
    }
    assert_eq!(summary["algo"], "dqn");
    assert_eq!(summary["delay"], 2);
    assert_eq!(summary["seed"], 4);
    assert_eq!(summary["steps"], 3000);
    // the summary's final evaluation is the last eval record of the log and curve.csv's last row
    let metrics = fs::read_to_string(out.join("metrics.jsonl")).unwrap();
    let evals: Vec<serde_json::Value> = metrics
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|r| r["kind"] == "eval")
        .collect();
    assert_eq!(
        evals
            .iter()
            .map(|e| e["step"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        [1000, 2000, 3000]
    );
    let last = evals.last().unwrap();
    assert_eq!(last["mean"], summary["final_eval_mean"]);
    assert_eq!(last["returns"].as_array().unwrap().len(), 3);
    let best = evals
        .iter()
        .map(|e| e["mean"].as_f64().unwrap())
        .fold(f64::MIN, f64::max);
    assert_eq!(summary["best_eval_mean"].as_f64().unwrap(), best);
    let csv = fs::read_to_string(out.join("curve.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(csv.lines().last().unwrap().starts_with("3000,"));
    let svg = fs::read_to_string(out.join("curve.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("evaluation mean"));
    // the resolved config names the delay and the flags, and reruns the same run
    let resolved = fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(
        resolved.contains("env = \"cartpole:delay=2\""),
        "{resolved}"
    );
    assert!(resolved.contains("seed = 4") && resolved.contains("total_steps = 3000"));
    assert!(resolved.contains("delayrl = \"0.1.0\""));
    let again = dir.join("again");
    let (code, _, stderr) = delayrl(&[
        "train",
        "--config",
        s(&out.join("config.toml")),
        "--out",
        s(&again),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert_eq!(
        fs::read(again.join("metrics.jsonl")).unwrap(),
        fs::read(out.join("metrics.jsonl")).unwrap(),
        "rerunning a run's config.toml must reproduce it"
    );
}

/// The issue's test: 2k steps, then resume to 4k, equals 4k steps in one go, bit for bit:
/// the logs, the networks, the optimiser states, the replay and the loop state.
fn resume_equals_uninterrupted(name: &str, config: &str) {
    let dir = scratch(name);
    let cfg = write_config(&dir, config);
    let whole = dir.join("whole");
    let parts = dir.join("parts");
    let run = |out: &Path, steps: &str, resume: bool| {
        let mut args = vec!["train", "--out", s(out), "--steps", steps, "--quiet"];
        if resume {
            args.push("--resume");
        } else {
            args.extend(["--config", s(&cfg)]);
        }
        let (code, _, stderr) = delayrl(&args);
        assert_eq!(code, 0, "{stderr}");
    };
    run(&whole, "4000", false);
    run(&parts, "2000", false);
    // what a process killed mid-write leaves (temporaries of atomic writes never renamed
    // into place): the resumed run removes them and its folder ends as the uninterrupted one
    fs::write(parts.join(".curve.svg.tmp99999"), "<svg").unwrap();
    fs::create_dir_all(parts.join("checkpoint.tmp99999")).unwrap();
    fs::write(parts.join("checkpoint.tmp99999/run.json"), "{").unwrap();
    fs::write(parts.join("checkpoint/.run.json.tmp4242"), "{").unwrap();
    run(&parts, "4000", true);
    let differs = |a: &[(String, Vec<u8>)], b: &[(String, Vec<u8>)]| -> Vec<String> {
        let mut names = Vec::new();
        for ((na, ba), (nb, bb)) in a.iter().zip(b) {
            assert_eq!(na, nb, "different file sets");
            if ba != bb {
                names.push(na.clone());
            }
        }
        names
    };
    let (tw, tp) = (tree(&whole), tree(&parts));
    assert_eq!(
        tw.iter().map(|f| &f.0).collect::<Vec<_>>(),
        tp.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    // summary.json and the checkpoint's run.json hold wall-clock times; everything else,
    // config.toml included, must be identical
    let diff: Vec<String> = differs(&tw, &tp)
        .into_iter()
        .filter(|n| n != "summary.json" && !n.ends_with("run.json"))
        .collect();
    assert!(diff.is_empty(), "resumed run differs in {diff:?}");
    let summary = |d: &Path| -> serde_json::Value {
        serde_json::from_str(&fs::read_to_string(d.join("summary.json")).unwrap()).unwrap()
    };
    let (a, b) = (summary(&whole), summary(&parts));
    for key in ["final_eval_mean", "best_eval_mean", "steps", "episodes"] {
        assert_eq!(a[key], b[key], "{key}");
    }
}

#[test]
fn dqn_resume_is_bit_exact() {
    // extending a run from 2k to 4k steps keeps it bit-exact when no schedule spans the run:
    // the DQN presets decay the learning rate (and PER anneals β) over total_steps, which
    // extending changes
    // (an interrupted run resumed with its own total is exact with the decay too:
    // tests/trainer.rs)
    let config = SMALL_DQN.replace(
        "eval_episodes = 3",
        "eval_episodes = 3\nlr_final_fraction = 1.0\nn_step = 2",
    );
    resume_equals_uninterrupted("resume_dqn", &config);
}

#[test]
fn sac_resume_is_bit_exact_with_a_delayed_env() {
    // mid-episode checkpoint (Pendulum's episodes are 200 steps; 2000 is an episode end, so
    // use a 300-step limit), a delay buffer, and the autotuned temperature
    resume_equals_uninterrupted(
        "resume_sac",
        r#"
algo = "sac"
env = "pendulum:delay=3,max_steps=300"
[trainer]
random_steps = 1000
update_after = 1000
eval_every = 1000
eval_episodes = 2
buffer_size = 5000
[agent]
hidden = [32, 32]
batch_size = 64
"#,
    );
}

#[test]
fn sunrise_resume_is_bit_exact_with_masks_ucb_and_a_delay() {
    // SUNRISE over A-SAC: the replay's bootstrap masks and their RNG, every member's
    // networks, optimisers and temperature, UCB acting mid-episode and the noisy-reward
    // stream (SUNRISE's ablation) must all come back
    resume_equals_uninterrupted(
        "resume_sunrise",
        r#"
algo = "sunrise-a-sac"
env = "pendulum:delay=2,max_steps=300"
[trainer]
reward_noise = 1.0
random_steps = 500
update_after = 1000
eval_every = 1000
eval_episodes = 2
buffer_size = 5000
[agent]
hidden = [32, 32]
batch_size = 64
[agent.ensemble]
members = 3
ucb_lambda = 1.0
"#,
    );
}

#[test]
fn bad_input_is_one_clear_line_exit_2_and_nothing_written() {
    let dir = scratch("bad");
    let out = dir.join("never");
    let o = s(&out).to_string();
    let cases: Vec<(Vec<&str>, &str, Option<&str>)> = vec![
        (
            vec!["--algo", "ppo", "--env", "cartpole"],
            "unknown algorithm `ppo`",
            None,
        ),
        (
            vec!["--algo", "dqn", "--env", "cartpoles"],
            "unknown environment `cartpoles`",
            None,
        ),
        (
            vec!["--algo", "dqn", "--env", "pendulum"],
            "discrete action space",
            None,
        ),
        (
            vec!["--algo", "sac", "--env", "cartpole"],
            "continuous",
            None,
        ),
        (
            vec!["--algo", "dqn", "--env", "cartpole", "--steps", "0"],
            "trainer.total_steps",
            None,
        ),
        (vec!["--env", "cartpole"], "--algo", None),
        // a delay that cannot fit, or that the time limit makes meaningless
        (
            vec!["--algo", "sac", "--env", "pendulum:delay=1000000000"],
            "delay 1000000000 is beyond delayrl's bound",
            None,
        ),
        (
            vec!["--algo", "a-sac", "--env", "pendulum:delay=250"],
            "must be below the time limit of 200 steps",
            None,
        ),
        // a delay kind the algorithm does not take
        (
            vec![
                "--algo",
                "bpql",
                "--env",
                "pendulum:stochastic=monotone,obs_min=0,obs_sup=3,act_min=0,act_sup=2",
            ],
            "bpql does not take monotone delays (it takes: undelayed, constant, iid)",
            None,
        ),
        (
            vec!["--algo", "ad-dqn", "--env", "acrobot"],
            "ad-dqn does not take undelayed delays",
            None,
        ),
        (
            vec!["--algo", "ad-sac", "--env", "pendulum:delay=3"],
            "agent.aux_delay: Δτ = 5 must be below the env's delay Δ = 3",
            Some("algo = \"ad-sac\"\n[agent]\naux_delay = 5\n"),
        ),
        (
            vec!["--algo", "ad-ql", "--env", "cartpole:delay=3"],
            "ad-ql runs on adrl-toy only",
            None,
        ),
        (
            vec![
                "--algo",
                "dida",
                "--env",
                "pendulum:delay=3",
                "--steps",
                "1500",
            ],
            "trainer.total_steps: must be a positive multiple of steps_per_round",
            None,
        ),
        (
            vec![],
            "unknown field `learning_rate`",
            Some("algo = \"dqn\"\nenv = \"cartpole\"\n[agent]\nlearning_rate = 0.1\n"),
        ),
        (
            vec![],
            "unknown key `trainers`",
            Some("algo = \"dqn\"\nenv = \"cartpole\"\n[trainers]\nseed = 1\n"),
        ),
        (
            vec![],
            "agent.gamma",
            Some("algo = \"dqn\"\nenv = \"cartpole\"\n[agent]\ngamma = 1.5\n"),
        ),
        (
            vec![],
            "agent.entropy_scale: must be a finite number >= 0",
            Some("algo = \"dcac\"\nenv = \"pendulum:delay=2\"\n[agent]\nentropy_scale = inf\n"),
        ),
        (
            vec![],
            "invalid type",
            Some("algo = \"dqn\"\nenv = \"cartpole\"\n[trainer]\nseed = \"one\"\n"),
        ),
        (
            vec![],
            "not valid TOML",
            Some("algo = \"dqn\nenv = cartpole\n"),
        ),
        (
            vec![],
            "trainer.per.alpha",
            Some("algo = \"dqn\"\nenv = \"cartpole\"\n[trainer.per]\nalpha = 2.0\n"),
        ),
        (vec!["--resume"], "holds no checkpoint", None),
    ];
    for (k, (args, needle, config)) in cases.iter().enumerate() {
        let mut full = vec!["train", "--out", o.as_str()];
        let cfg_path;
        if let Some(text) = config {
            cfg_path = dir.join(format!("case{k}.toml"));
            fs::write(&cfg_path, text).unwrap();
            full.extend(["--config", s(&cfg_path)]);
        }
        full.extend(args.iter().copied());
        let (code, stdout, stderr) = delayrl(&full);
        assert_eq!(code, 2, "{full:?}: exit {code}, stderr {stderr}");
        assert!(
            stderr.contains(needle),
            "{full:?}: `{needle}` not in {stderr}"
        );
        assert_eq!(stderr.trim().lines().count(), 1, "one line: {stderr}");
        assert!(stdout.is_empty(), "{stdout}");
        assert!(!out.exists(), "{full:?} wrote {}", out.display());
    }

    // an existing non-empty folder without --resume/--force is refused and left untouched
    let taken = dir.join("taken");
    fs::create_dir_all(&taken).unwrap();
    fs::write(taken.join("notes.txt"), "mine").unwrap();
    let args = [
        "train",
        "--algo",
        "dqn",
        "--env",
        "cartpole",
        "--out",
        s(&taken),
    ];
    let (code, _, stderr) = delayrl(&args);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("not empty") && stderr.contains("--force"),
        "{stderr}"
    );
    assert_eq!(tree(&taken).len(), 1);
    // --force replaces it
    let (code, _, stderr) = delayrl(&[
        "train",
        "--algo",
        "dqn",
        "--env",
        "cartpole",
        "--steps",
        "300",
        "--out",
        s(&taken),
        "--force",
        "--quiet",
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(!taken.join("notes.txt").exists() && taken.join("summary.json").exists());
    // --resume refuses other settings
    let (code, _, stderr) = delayrl(&["train", "--out", s(&taken), "--resume", "--seed", "3"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("only --steps"), "{stderr}");
}

#[test]
fn a_corrupt_checkpoint_is_a_clear_error() {
    let dir = scratch("corrupt");
    let cfg = write_config(&dir, SMALL_DQN);
    let out = dir.join("run");
    let (code, _, stderr) = delayrl(&[
        "train",
        "--config",
        s(&cfg),
        "--steps",
        "1000",
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{stderr}");
    let replay = out.join("checkpoint/replay.bin");
    let mut bytes = fs::read(&replay).unwrap();
    let n = bytes.len();
    bytes[n / 2] ^= 0x40;
    fs::write(&replay, &bytes).unwrap();
    let (code, _, stderr) = delayrl(&["train", "--out", s(&out), "--resume", "--steps", "2000"]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("replay.bin") && stderr.contains("checksum"),
        "{stderr}"
    );
    fs::write(&replay, &bytes[..n - 100]).unwrap();
    let (code, _, stderr) = delayrl(&["train", "--out", s(&out), "--resume", "--steps", "2000"]);
    assert_eq!(code, 2, "{stderr}");
    let q = out.join("checkpoint/agent/q.json");
    let text = fs::read_to_string(&q).unwrap();
    fs::write(&q, &text[..text.len() / 2]).unwrap();
    let (code, _, stderr) = delayrl(&["train", "--out", s(&out), "--resume", "--steps", "2000"]);
    assert_eq!(code, 2);
    assert!(
        stderr.contains("q.json") && stderr.contains("corrupt"),
        "{stderr}"
    );
}

/// `list` shows every registered algorithm with the paper it implements and what it takes.
#[test]
fn list_shows_every_algorithm_its_paper_and_what_it_accepts() {
    let (code, out, _) = delayrl(&["list"]);
    assert_eq!(code, 0);
    for a in rl::registry::ALGORITHMS {
        let at = out
            .find(&format!("  {:<13} ", a.name))
            .unwrap_or_else(|| panic!("`{}` missing from:\n{out}", a.name));
        let entry = &out[at..];
        assert!(
            entry.contains(a.paper) && entry.contains(&a.accepts_text()),
            "{}",
            a.name
        );
    }
    for needle in [
        "Double DQN",
        "Soft actor-critic",
        "delays: undelayed, constant",
    ] {
        assert!(out.contains(needle), "`{needle}` missing from:\n{out}");
    }
}

/// The config example in the README works as documented.
#[test]
fn the_readme_config_example_runs() {
    let readme = fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
    let start = readme
        .find("```toml\n")
        .expect("a toml block in the README")
        + 8;
    let end = start + readme[start..].find("```").unwrap();
    let text: String = readme[start..end]
        .lines()
        .map(|l| l.trim_start())
        .collect::<Vec<_>>()
        .join("\n");
    let dir = scratch("readme");
    let cfg = write_config(&dir, &text);
    let out = dir.join("run");
    let (code, _, stderr) = delayrl(&[
        "train",
        "--config",
        s(&cfg),
        "--steps",
        "1500",
        "--out",
        s(&out),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{stderr}\n{text}");
    let resolved = fs::read_to_string(out.join("config.toml")).unwrap();
    for needle in [
        "[trainer.per]",
        "alpha = 0.6",
        "hidden = [256, 256]",
        "kind = \"polyak\"",
        "cartpole:delay=2",
    ] {
        assert!(resolved.contains(needle), "`{needle}` not in\n{resolved}");
    }
}

/// A learner that diverges is a result, not a crash: the run goes to its budget without
/// checkpoints from the first evaluation whose network holds NaN or ±∞, and summary.json
/// says where (a grid of ablations, e.g. the IB thesis's SGD rows, keeps its other cells).
#[test]
fn a_diverged_run_finishes_and_says_where_it_diverged() {
    let dir = scratch("diverged");
    // SGD with momentum at an absurd learning rate: the weights overflow within the first updates
    let cfg = write_config(
        &dir,
        &format!(
            "{SMALL_DQN}lr = 1e6\nloss = \"mse\"\nmax_grad_norm = 0.0\noptimizer = {{ kind = \"sgd\", momentum = 0.9 }}\n"
        ),
    );
    let out = dir.join("run");
    let (code, _, stderr) = delayrl(&[
        "train",
        "--config",
        s(&cfg),
        "--steps",
        "3000",
        "--out",
        s(&out),
    ]);
    assert_eq!(code, 0, "{stderr}");
    assert!(stderr.contains("diverged at step 1000"), "{stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["diverged_at"], 1000);
    assert_eq!(summary["steps"], 3000);
    // no checkpoint holds the diverged network (the first evaluation was already past it)
    assert!(!out.join("checkpoint").exists());
    // a run that did not diverge has no such key
    let (code, _, stderr) = delayrl(&[
        "train",
        "--config",
        s(&write_config(&dir, SMALL_DQN)),
        "--steps",
        "1000",
        "--out",
        s(&dir.join("fine")),
    ]);
    assert_eq!(code, 0, "{stderr}");
    let fine = fs::read_to_string(dir.join("fine/summary.json")).unwrap();
    assert!(!fine.contains("diverged_at"), "{fine}");
}
