//! Offline datasets: the file format's checks, D4RL's recipe on a trained run, the CLI.

mod common;
use common::delayrl;

use rl::dataset::{Dataset, DatasetInfo, Recorder, crc32, record};

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("delayrl-dataset-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn random_pendulum(steps: usize, seed: u64) -> Dataset {
    let spec = envs::EnvSpec::parse("pendulum").unwrap();
    let info = DatasetInfo {
        env: "pendulum".into(),
        kind: "random".into(),
        source: "test".into(),
        seed,
        random_return: Some(-1200.0),
        expert_return: Some(-150.0),
    };
    record(&spec, Recorder::Random, steps, seed, info).unwrap()
}

#[test]
fn crc32_is_zlibs() {
    // the check value of CRC-32/ISO-HDLC (zlib.crc32(b"123456789"))
    assert_eq!(crc32(0, b"123456789"), 0xCBF4_3926);
    // continued over pieces = over the whole
    assert_eq!(crc32(crc32(0, b"1234"), b"56789"), 0xCBF4_3926);
}

#[test]
fn save_load_round_trips_bit_exactly_and_windows_stay_inside_episodes() {
    let d = random_pendulum(1030, 4);
    assert_eq!(d.len(), 1030);
    // 200-step episodes: 5 full ones, and the recording's cut is a timeout
    assert_eq!(d.episodes().len(), 6);
    assert!(d.timeouts[1029] && !d.terminals[1029]);
    for i in 0..d.len() - 1 {
        if !d.episode_starts[i + 1] {
            assert_eq!(d.next_observation(i), d.observation(i + 1), "row {i}");
        }
    }
    let dir = tmp("roundtrip");
    let path = dir.join("p.safetensors");
    d.save(&path).unwrap();
    let back = Dataset::load(&path).unwrap();
    assert_eq!(back, d);
    // windows of Δ + 1 = 33 rows never cross an episode
    let starts = d.window_starts(33);
    // 200 − 32 starts in each full episode, none in the 30-row cut
    assert_eq!(starts.len(), 5 * (200 - 32));
    for &s in &starts {
        assert!(
            (s + 1..s + 33).all(|i| !d.episode_starts[i]),
            "window at {s}"
        );
    }
    // the same seed records the same bytes
    let again = dir.join("q.safetensors");
    random_pendulum(1030, 4).save(&again).unwrap();
    assert!(
        std::fs::read(&path).unwrap() == std::fs::read(&again).unwrap(),
        "same seed, different bytes"
    );
}

#[test]
fn a_bad_file_is_a_one_line_error() {
    let dir = tmp("bad");
    let good = dir.join("good.safetensors");
    random_pendulum(300, 1).save(&good).unwrap();
    let bytes = std::fs::read(&good).unwrap();

    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "flipped",
            {
                let mut b = bytes.clone();
                let k = b.len() - 7;
                b[k] ^= 0x40;
                b
            },
            "checksum",
        ),
        (
            "truncated",
            bytes[..bytes.len() - 100].to_vec(),
            "corrupt or truncated",
        ),
        ("empty", Vec::new(), "corrupt or truncated"),
        // a header claiming a petabyte: refused before any allocation
        (
            "huge-header",
            {
                let mut b = (1u64 << 50).to_le_bytes().to_vec();
                b.extend_from_slice(b"{}");
                b
            },
            "header too large",
        ),
        // a tensor whose shape claims far more than the file holds
        (
            "huge-shape",
            {
                let h =
                    r#"{"rewards":{"dtype":"F32","shape":[1000000000000],"data_offsets":[0,4]}}"#;
                let mut b = (h.len() as u64).to_le_bytes().to_vec();
                b.extend_from_slice(h.as_bytes());
                b.extend_from_slice(&[0; 4]);
                b
            },
            "corrupt or truncated",
        ),
    ];
    for (name, b, needle) in cases {
        let p = dir.join(format!("{name}.safetensors"));
        std::fs::write(&p, b).unwrap();
        let e = Dataset::load(&p).unwrap_err().to_string();
        assert!(e.contains(needle) && !e.contains('\n'), "{name}: {e}");
    }
    // a model file is not a dataset
    let mlp = nn::MlpConfig::new(&[3, 4, 1])
        .build::<f32>(&mut <rand::rngs::Xoshiro256PlusPlus as rand::SeedableRng>::seed_from_u64(0));
    let model = dir.join("model.safetensors");
    nn::save_module_safetensors(&mlp, &model, &[]).unwrap();
    let e = Dataset::load(&model).unwrap_err().to_string();
    assert!(e.contains("not a delayrl dataset"), "{e}");
}

#[test]
fn invalid_data_is_refused_before_anything_is_written() {
    let dir = tmp("invalid");
    let p = dir.join("x.safetensors");
    let mut d = random_pendulum(50, 2);
    d.rewards[7] = f32::NAN;
    let e = d.save(&p).unwrap_err().to_string();
    assert!(
        e.contains("`rewards`[7]") && e.contains("not finite"),
        "{e}"
    );
    assert!(!p.exists());
    let mut d = random_pendulum(450, 2);
    d.episode_starts[201] = true;
    let e = d.save(&p).unwrap_err().to_string();
    assert!(e.contains("row 201 starts an episode"), "{e}");
    assert!(
        std::fs::read_dir(&dir).unwrap().next().is_none(),
        "nothing written"
    );
    let d = random_pendulum(50, 2);
    let e = d.check_dims(11, 3, "hopper").unwrap_err().to_string();
    assert!(
        e.contains("|S| = 3") && e.contains("hopper has |S| = 11"),
        "{e}"
    );
}

/// D4RL's recipe end to end through the CLI on a short SAC run: expert from the run's
/// policy, medium-replay from its replay, medium-expert concatenated; the references and
/// the normalised score are recorded.
#[test]
fn dataset_make_follows_the_d4rl_recipe_on_a_run() {
    let dir = tmp("recipe");
    let s = |p: &std::path::Path| p.display().to_string();
    let run = dir.join("run");
    let cfg = dir.join("short.toml");
    std::fs::write(&cfg, "[trainer]\neval_every = 1500\neval_episodes = 2\n").unwrap();
    let (code, _, err) = delayrl(&[
        "train",
        "--algo",
        "sac",
        "--env",
        "pendulum",
        "--steps",
        "1500",
        "--seed",
        "3",
        "--config",
        &s(&cfg),
        "--out",
        &s(&run),
        "--quiet",
    ]);
    assert_eq!(code, 0, "{err}");
    let expert = dir.join("expert.safetensors");
    let (code, out, err) = delayrl(&[
        "dataset",
        "make",
        "--kind",
        "expert",
        "--run",
        &s(&run),
        "--steps",
        "700",
        "--out",
        &s(&expert),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("700 transitions"), "{out}");
    let e = Dataset::load(&expert).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(e.info.expert_return, summary["final_eval_mean"].as_f64());
    assert!(e.info.random_return.unwrap() < -900.0);
    assert!(
        e.info.source.contains("sac policy of run"),
        "{}",
        e.info.source
    );

    let replay = dir.join("replay.safetensors");
    let (code, _, err) = delayrl(&[
        "dataset",
        "make",
        "--kind",
        "medium-replay",
        "--run",
        &s(&run),
        "--expert-run",
        &s(&run),
        "--out",
        &s(&replay),
    ]);
    assert_eq!(code, 0, "{err}");
    let r = Dataset::load(&replay).unwrap();
    // the whole buffer: 1,500 steps, 7.5 Pendulum episodes
    assert_eq!(r.len(), 1500);
    assert_eq!(r.episodes().len(), 8);
    assert!(r.timeouts[1499]);

    let both = dir.join("me.safetensors");
    let (code, _, err) = delayrl(&[
        "dataset",
        "make",
        "--kind",
        "medium-expert",
        "--from",
        &s(&replay),
        "--from",
        &s(&expert),
        "--out",
        &s(&both),
    ]);
    assert_eq!(code, 0, "{err}");
    let m = Dataset::load(&both).unwrap();
    assert_eq!(m.len(), 2200);
    assert!(m.episode_starts[1500] && m.timeouts[1499]);
    let (code, out, _) = delayrl(&["dataset", "info", &s(&both), "--json"]);
    assert_eq!(code, 0);
    let v: serde_json::Value = serde_json::from_str(out.trim()).unwrap();
    assert_eq!(v["transitions"], 2200);
    assert!(v["normalised_score"].as_f64().is_some());

    // bad requests: exit 2, one line, nothing written
    let none = dir.join("none.safetensors");
    for args in [
        vec![
            "dataset",
            "make",
            "--kind",
            "random",
            "--env",
            "pendulum:delay=4",
            "--out",
        ],
        vec!["dataset", "make", "--kind", "expert", "--out"],
        vec![
            "dataset",
            "make",
            "--kind",
            "medium-expert",
            "--from",
            "a.safetensors",
            "--out",
        ],
        vec![
            "dataset",
            "make",
            "--kind",
            "random",
            "--env",
            "nosuchenv",
            "--out",
        ],
    ] {
        let mut a = args.clone();
        let o = s(&none);
        a.push(&o);
        let (code, _, err) = delayrl(&a);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(!none.exists());
    }
    let (code, _, err) = delayrl(&[
        "dataset",
        "make",
        "--kind",
        "random",
        "--env",
        "pendulum",
        "--steps",
        "10",
        "--out",
        &s(&expert),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("exists"), "{err}");
}

/// Real D4RL files load through scripts/d4rl_to_delayrl.py (h5py → delayrl's layout), and
/// numpy reads delayrl's files with the same checksum (zlib.crc32). The D4RL-style file is
/// made here with h5py: D4RL itself cannot be downloaded in CI.
#[test]
fn d4rl_hdf5_files_convert_and_delayrl_files_read_in_numpy() {
    let venv = common::python_venv(
        "venv-data",
        &["h5py==3.16.0", "numpy==2.4.6", "safetensors==0.8.0"],
    );
    let python = venv.join("bin/python");
    let dir = tmp("d4rl");
    let hdf5 = dir.join("hopper_fake-v2.hdf5");
    // 2,500 rows in D4RL's layout: observations[i, j] = i / 100 + j, a terminal after rows
    // 300 and 1,200, timeouts after 999 and 2,000 (and the file's end mid-episode)
    let make = format!(
        r#"
import h5py, numpy as np
n = 2500
obs = (np.arange(n)[:, None] / 100 + np.arange(11)[None, :]).astype(np.float32)
term = np.zeros(n, bool); term[[300, 1200]] = True
tout = np.zeros(n, bool); tout[[999, 2000]] = True
with h5py.File(r"{}", "w") as f:
    f["observations"] = obs
    f["next_observations"] = obs + 0.5
    f["actions"] = np.tile(np.float32([0.1, -0.2, 0.3]), (n, 1))
    f["rewards"] = np.arange(n, dtype=np.float32)
    f["terminals"] = term
    f["timeouts"] = tout
"#,
        hdf5.display()
    );
    let run = |args: &[&str]| {
        let out = std::process::Command::new(&python)
            .args(args)
            .output()
            .unwrap();
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).to_string(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    let (code, _, err) = run(&["-c", &make]);
    assert_eq!(code, 0, "{err}");
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/../scripts/d4rl_to_delayrl.py");
    let out = dir.join("hopper-fake.safetensors");
    let (h, o) = (hdf5.display().to_string(), out.display().to_string());
    let (code, _, err) = run(&[
        script, &h, "--env", "hopper", "--kind", "medium", "--out", &o,
    ]);
    assert_eq!(code, 0, "{err}");
    let d = Dataset::load(&out).unwrap();
    assert_eq!((d.len(), d.obs_dim, d.act_dim), (2500, 11, 3));
    assert_eq!(d.observation(1234)[5], (1234.0f64 / 100.0 + 5.0) as f32);
    assert_eq!(d.next_observation(7)[0], (0.07f64 as f32) + 0.5);
    assert!(d.terminals[300] && d.terminals[1200] && d.timeouts[999] && d.timeouts[2000]);
    assert_eq!(d.episodes().len(), 5);
    // D4RL's hopper references (datasets.md)
    assert_eq!(d.info.random_return, Some(-20.272305));
    assert_eq!(d.info.expert_return, Some(3234.3));
    // a wrong task's sizes: exit 2, nothing written
    let bad = dir.join("bad.safetensors");
    let b = bad.display().to_string();
    let (code, _, err) = run(&[
        script, &h, "--env", "walker2d", "--kind", "medium", "--out", &b,
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("walker2d") && !bad.exists(), "{err}");

    // the other way: numpy reads a file delayrl wrote, and its checksum is zlib's
    let ours = dir.join("ours.safetensors");
    random_pendulum(777, 9).save(&ours).unwrap();
    let read = format!(
        r#"
import zlib
from safetensors import safe_open
from safetensors.numpy import load_file
d = load_file(r"{p}")
c = 0
for k in ["observations", "actions", "rewards", "next_observations", "terminals", "timeouts", "episode_starts"]:
    c = zlib.crc32(d[k].tobytes(), c)
m = safe_open(r"{p}", "np").metadata()
print(d["observations"].shape, d["terminals"].dtype, "%08x" % c == m["checksum"], m["kind"])
"#,
        p = ours.display()
    );
    let (code, stdout, err) = run(&["-c", &read]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(stdout.trim(), "(777, 3) uint8 True random");
}

/// A belief file that is not one, is of the other kind, or does not fit the env's delay: a
/// one-line error, exit 2, and no run folder.
#[test]
fn a_wrong_belief_file_is_a_one_line_error() {
    let dir = tmp("belief-errors");
    let s = |p: &std::path::Path| p.display().to_string();
    let data = dir.join("d.safetensors");
    random_pendulum(2_000, 5).save(&data).unwrap();
    let small = dir.join("small.toml");
    std::fs::write(
        &small,
        "[belief]\nae_hidden = 8\nlatent = 8\nd_model = 8\nlayers = 1\nheads = 1\nd_ff = 8\ndynamics_hidden = [8]\n[train]\nbatch_size = 8\neval_every = 2\neval_windows = 20\n",
    )
    .unwrap();
    for kind in ["transformer", "recursive"] {
        let out = dir.join(format!("{kind}.safetensors"));
        let (code, stdout, err) = delayrl(&[
            "belief",
            "train",
            "--dataset",
            &s(&data),
            "--kind",
            kind,
            "--delay",
            "8",
            "--steps",
            "2",
            "--config",
            &s(&small),
            "--out",
            &s(&out),
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(stdout.contains("held-out MSE"), "{stdout}");
    }
    let cases = [
        (
            "dfbt-sac",
            "pendulum:delay=8",
            data.clone(),
            "not a belief model",
        ),
        (
            "dfbt-sac",
            "pendulum:delay=8",
            dir.join("recursive.safetensors"),
            "a recursive belief; dfbt-sac uses a transformer one",
        ),
        (
            "d-sac",
            "pendulum:delay=16",
            dir.join("recursive.safetensors"),
            "forecasts at most 8 steps",
        ),
        (
            "dfbt-sac",
            "pendulum:delay=4",
            dir.join("transformer.safetensors"),
            "n ≤ Δ = 4",
        ),
        (
            "dfbt-sac",
            "pendulum:delay=8",
            dir.join("missing.safetensors"),
            "missing.safetensors: no such file",
        ),
    ];
    for (algo, env, belief, needle) in cases {
        let cfg = dir.join("cfg.toml");
        std::fs::write(&cfg, format!("[agent]\nbelief = \"{}\"\n", s(&belief))).unwrap();
        let run = dir.join("run");
        let (code, _, err) = delayrl(&[
            "train",
            "--algo",
            algo,
            "--env",
            env,
            "--config",
            &s(&cfg),
            "--out",
            &s(&run),
            "--quiet",
        ]);
        assert_eq!(code, 2, "{algo} with {}: {err}", belief.display());
        assert!(
            err.contains(needle) && err.trim().lines().count() == 1,
            "{err}"
        );
        assert!(!run.exists(), "a failed run left {}", run.display());
    }
}
