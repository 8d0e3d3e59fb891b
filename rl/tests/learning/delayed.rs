//! Learning tests of the delayed-RL methods: seeded runs of the presets, each asserting a
//! stated threshold on its own summary.json. The seeds tried and what they reached are in
//! each test's comment and in docs/learning.md; rerun any with
//! `delayrl train --algo A --env E --seed S --out DIR`.

use std::fs;
use std::path::Path;
use std::process::Command;

use super::{delayrl, final_eval, scratch};

fn train(dir: &Path, algo: &str, env: &str, steps: u64, seed: u64) -> f64 {
    let out = dir.join(format!("{algo}_s{seed}"));
    let (steps, seed) = (steps.to_string(), seed.to_string());
    delayrl(
        dir,
        &[
            "train", "--algo", algo, "--env", env, "--steps", &steps, "--seed", &seed, "--quiet",
            "--out",
        ]
        .into_iter()
        .chain([out.to_str().unwrap()])
        .collect::<Vec<_>>(),
    );
    final_eval(&out)
}

/// The default job (`delayrl` without arguments, as a new user runs it in an empty folder) is
/// the delayed-Pendulum comparison, and it shows the field's first result; then seeds 2 and 3
/// of the delayed methods, run as cells of the same grid in the same folder, show it holds: at
/// Δ = 10 BPQL and AD-SAC beat A-SAC at 30k steps on every seed.
///
/// Final evaluations at Δ = 10, 30k steps (random policy ≈ −1,230):
/// - A-SAC, seeds 1–6: −781, −623, −649, −629, −681, −733
/// - BPQL: −180, −143, −124, −153, −156, −190
/// - AD-SAC (one-step returns on Pendulum, rl/presets/ad-sac/pendulum.toml): −215, −143, −271,
///   −141, −160, −204
///
/// Threshold: on each seed BPQL and AD-SAC ≥ −400 and ≥ A-SAC's run + 200; A-SAC itself beyond
/// random, ≥ −1,000; the delay-free SAC (seed 1) ≥ −250.
#[test]
fn the_default_job_shows_what_a_delay_does_and_bpql_and_ad_sac_beat_a_sac_over_3_seeds() {
    let cwd = scratch("delayed_default_job");
    let stdout = delayrl(&cwd, &[]);
    let out = cwd.join("delayrl-runs/default");
    assert!(stdout.contains("A-SAC, Δ = 10"), "{stdout}");
    assert!(stdout.contains("curves-0.svg"), "{stdout}");
    for f in ["table.md", "table.json", "report.html", "curves-0.svg"] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    // seeds 2 and 3 of the delayed methods, as cells of the same grid grown to three seeds in
    // the default job's folder (`--cell`, all at once; the delay-free SAC of seeds 2-3 is left
    // out to keep CI short: the comparison is between the delayed methods)
    let children: Vec<_> = ["A-SAC-10", "BPQL-10", "AD-SAC-10"]
        .iter()
        .flat_map(|m| [2, 3].map(|seed| format!("{m}_s{seed}")))
        .map(|id| {
            let child = Command::new(env!("CARGO_BIN_EXE_delayrl"))
                .current_dir(&cwd)
                .args(["reproduce", "delayed-pendulum", "--seeds", "3", "--quiet"])
                .args(["--out", out.to_str().unwrap(), "--cell", &id])
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap();
            (id, child)
        })
        .collect();
    for (id, child) in children {
        let o = child.wait_with_output().unwrap();
        assert!(
            o.status.success(),
            "--cell {id}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let sac = final_eval(&out.join("cells/SAC-no-delay_s1"));
    assert!(sac >= -250.0, "delay-free SAC {sac}");
    let cell = |method: &str, seed: u64| final_eval(&out.join(format!("cells/{method}_s{seed}")));
    let mut report = Vec::new();
    for seed in 1..=3 {
        let a_sac = cell("A-SAC-10", seed);
        let (bpql, ad_sac) = (cell("BPQL-10", seed), cell("AD-SAC-10", seed));
        report.push(format!(
            "seed {seed}: A-SAC {a_sac:.0}, BPQL {bpql:.0}, AD-SAC {ad_sac:.0}"
        ));
        assert!(a_sac >= -1000.0, "A-SAC no better than random: {report:?}");
        for (name, v) in [("BPQL", bpql), ("AD-SAC", ad_sac)] {
            assert!(
                v >= -400.0 && v >= a_sac + 200.0,
                "{name} does not beat A-SAC by 200 on seed {seed}: {report:?}"
            );
        }
    }
    eprintln!("{report:#?}");
}

/// DC/AC and DIDA learn delayed Pendulum at Δ = 5 (random policy ≈ −1,230).
/// - DC/AC, 30k steps (its Pendulum preset): seeds 1–3: −182, −144, −99
/// - DIDA (its Pendulum preset: 10 DAgger rounds of 1,000 steps, 10 passes per round, from a
///   20k-step SAC expert): seeds 1–4: −245, −230, −478, −147
///
/// Threshold: ≥ −600 each.
#[test]
fn dcac_and_dida_learn_delayed_pendulum_at_delay_5() {
    let dir = scratch("delayed_pendulum5");
    let dcac = train(&dir, "dcac", "pendulum:delay=5", 30_000, 1);
    let dida = train(&dir, "dida", "pendulum:delay=5", 10_000, 1);
    assert!(dcac >= -600.0, "DC/AC {dcac}");
    assert!(dida >= -600.0, "DIDA {dida}");
}

/// A-DQN and AD-DQN on delayed Acrobot with the AD-RL code's protocol (the `adrl-acrobot`
/// cells: 500k steps, ε 1 → 0.05 over 200k, learning rate annealed to 0; random policy −500),
/// Δ = 5, deterministic. Mean of the last ten evaluations (410k–500k), seeds 1–5: A-DQN −99,
/// −99, −87, −97, −98; AD-DQN −104, −92, −90, −92, −92 (seeds 6, 7: −87, −89; −107, −99).
///
/// Threshold: both ≥ −200.
#[test]
fn a_dqn_and_ad_dqn_learn_acrobot_at_delay_5() {
    let dir = scratch("delayed_acrobot5");
    for algo in ["a-dqn", "ad-dqn"] {
        train(&dir, algo, "acrobot:delay=5", 500_000, 1);
        let v = mean_eval(&dir.join(format!("{algo}_s1")), 410_000, 500_000, 10);
        assert!(v >= -200.0, "{algo}: {v}");
    }
}

/// The field's first result on Acrobot: at Δ = 25 the augmented-state baseline fails while
/// AD-DQN, bootstrapping from the true-state auxiliary task (Δτ = 0), learns, with the AD-RL
/// code's protocol (the `adrl-acrobot` cells: 500k steps, ε 1 → 0.05 over 200k). Single
/// evaluations swing by ±150 between neighbours, so each number is a mean over evaluations.
/// Deterministic Acrobot, seeds 1–10 (1–5 the grid's; 6–8 and then 9–10 run after the
/// thresholds were set):
/// - 200k steps (the five evaluations 160k–200k): A-DQN −459 to −500; AD-DQN −230, −128, −125,
///   −246, −288, −263, −340, −206, −149, −286
/// - 500k steps (the last ten, 410k–500k): A-DQN −500, −500, −391, −461, −500, −500, −447,
///   −467, −493, −500; AD-DQN −150, −111, −106, −120, −123, −292, −317, −131, −115, −133.
///   AD-DQN solves the task on eight of ten seeds (final evaluations −102 to −174, like the
///   reference's −85 and −159); seeds 6 and 7 plateau near −300.
///
/// Threshold: at 200k AD-DQN ≥ −400 and ≥ A-DQN + 100; at 500k AD-DQN ≥ −350 and ≥ A-DQN + 100.
#[test]
fn ad_dqn_beats_a_dqn_on_acrobot_at_delay_25_at_200k_and_500k() {
    let dir = scratch("delayed_acrobot25");
    let runs = ["a-dqn", "ad-dqn"].map(|algo| {
        train(&dir, algo, "acrobot:delay=25", 500_000, 1);
        let run = dir.join(format!("{algo}_s1"));
        (
            mean_eval(&run, 160_000, 200_000, 5),
            mean_eval(&run, 410_000, 500_000, 10),
        )
    });
    let [(a_200k, a), (ad_200k, ad)] = runs;
    let report =
        format!("200k: A-DQN {a_200k:.0}, AD-DQN {ad_200k:.0}; 500k: A-DQN {a:.0}, AD-DQN {ad:.0}");
    assert!(ad_200k >= -400.0 && ad_200k >= a_200k + 100.0, "{report}");
    assert!(ad >= -350.0 && ad >= a + 100.0, "{report}");
    eprintln!("{report}");
}

/// The mean of the run's `count` evaluations at steps in [from, to] (curve.csv).
fn mean_eval(dir: &Path, from: u64, to: u64, count: usize) -> f64 {
    let text = fs::read_to_string(dir.join("curve.csv")).unwrap();
    let evals: Vec<f64> = text
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut f = l.split(',');
            let step: u64 = f.next()?.parse().ok()?;
            let mean: f64 = f.next()?.parse().ok()?;
            (from..=to).contains(&step).then_some(mean)
        })
        .collect();
    assert_eq!(
        evals.len(),
        count,
        "{}: evaluations in [{from}, {to}]",
        dir.display()
    );
    evals.iter().sum::<f64>() / evals.len() as f64
}
