//! Learning tests of the belief methods (algorithms.md §13, §14, §16), seeded, on delayed
//! Pendulum, with the whole pipeline a user runs: record datasets from a trained run, train
//! the beliefs offline, then the online learner on the frozen belief. Seeds tried and what
//! they reached are in docs/learning.md.

use std::fs;
use std::path::Path;
use std::process::Command;

use super::{delayrl, final_eval, scratch};

use rl::replay::Replay;

/// The small belief shape of the CPU tests (the paper's is 10 blocks × 256 wide).
const SMALL_BELIEF: &str = "[belief]
ae_hidden = 64
latent = 64
d_model = 64
layers = 2
heads = 2
d_ff = 128
dropout = 0.0
dynamics_hidden = [128, 128]
[train]
batch_size = 128
lr = 1e-3
weight_decay = 1e-4
eval_every = 500
";

/// DFBT's claim on Δ = 32 Pendulum (1.6 s of delay), end to end:
/// 1. data: a 12k-step SAC run's policy (expert, 20k transitions) and the uniform policy
///    (20k), concatenated — D4RL's recipe at Pendulum's scale;
/// 2. the direct transformer and the recursive model, 1,500 steps each on the same windows:
///    the transformer's held-out error falls as it trains and ends below constant velocity,
///    zero-order hold and the recursive model (direct beats recursive);
/// 3. DFBT-SAC on the frozen transformer beats A-SAC at the same 30k-step budget;
/// 4. under U(1, 32) staleness (`stochastic=iid`: each observation 1–32 steps old) the same
///    belief forecasts from the fresher observations, and DFBT-SAC does better than at a
///    constant Δ = 32. A-SAC acts on the Δ-old augmented state whatever the staleness: its
///    U(1, 32) run is bit-identical to its constant one (checked on seed 3), so its constant
///    run is the baseline of both.
///
/// Seeds 1–3 (start=masked, 30k steps; the belief of a 15k-step expert, 2,000 steps):
/// DFBT-SAC −866, −855, −784; A-SAC −1080, −1062, −967; D-SAC (seed 1) −1248. As here
/// (12k-step expert, 1,500 belief steps; the RL seed varied, the belief's fixed): DFBT-SAC
/// −843 (seed 1), −840, −828 (seeds 3, 4); under U(1, 32) −645, −693, −599, −670 (seeds 1–4);
/// A-SAC −1080, −1062, −967 (seeds 1–3). Random ≈ −1,400 on the 232-step delayed episodes.
/// The test asserts, on seed 1, DFBT-SAC ≥ A-SAC + 100 and ≥ −1,000; under staleness
/// DFBT-SAC ≥ A-SAC + 200 and ≥ its constant-delay run + 50.
#[test]
fn dfbt_sac_beats_a_sac_at_delay_32_constant_and_stale_and_direct_beats_recursive() {
    let dir = scratch("belief_dfbt");
    let p = |name: &str| dir.join(name).display().to_string();
    delayrl(
        &dir,
        &[
            "train",
            "--algo",
            "sac",
            "--env",
            "pendulum",
            "--steps",
            "12000",
            "--seed",
            "1",
            "--quiet",
            "--out",
            &p("expert_run"),
        ],
    );
    delayrl(
        &dir,
        &[
            "dataset",
            "make",
            "--kind",
            "expert",
            "--run",
            &p("expert_run"),
            "--steps",
            "20000",
            "--out",
            &p("expert.safetensors"),
        ],
    );
    delayrl(
        &dir,
        &[
            "dataset",
            "make",
            "--kind",
            "random",
            "--env",
            "pendulum",
            "--steps",
            "20000",
            "--out",
            &p("random.safetensors"),
        ],
    );
    delayrl(
        &dir,
        &[
            "dataset",
            "make",
            "--kind",
            "medium-expert",
            "--from",
            &p("random.safetensors"),
            "--from",
            &p("expert.safetensors"),
            "--out",
            &p("mixed.safetensors"),
        ],
    );
    fs::write(dir.join("small.toml"), SMALL_BELIEF).unwrap();
    let errors = |out: &str| -> Vec<(f64, f64, f64)> {
        out.lines()
            .filter(|l| l.starts_with("step"))
            .map(|l| {
                let nums: Vec<f64> = l
                    .split(|c: char| !(c.is_ascii_digit() || c == '.'))
                    .filter_map(|t| t.parse().ok())
                    .collect();
                // step, model, zero-order hold, constant velocity
                (nums[1], nums[2], nums[3])
            })
            .collect()
    };
    let train_belief = |kind: &str| {
        delayrl(
            &dir,
            &[
                "belief",
                "train",
                "--dataset",
                &p("mixed.safetensors"),
                "--kind",
                kind,
                "--delay",
                "32",
                "--steps",
                "1500",
                "--config",
                &p("small.toml"),
                "--out",
                &p(&format!("{kind}.safetensors")),
            ],
        )
    };
    let (direct, recursive) = std::thread::scope(|s| {
        let r = s.spawn(|| train_belief("recursive"));
        (train_belief("transformer"), r.join().unwrap())
    });
    let (d, r) = (errors(&direct), errors(&recursive));
    let (first, last) = (d[0].0, d[d.len() - 1]);
    let report = format!("direct {d:?}\nrecursive {r:?}");
    assert!(
        last.0 < 0.7 * first,
        "the direct model's error did not fall: {report}"
    );
    assert!(
        last.0 < last.1 && last.0 < last.2,
        "direct vs model-free references: {report}"
    );
    assert!(
        last.0 < 0.5 * r[r.len() - 1].0,
        "direct vs recursive: {report}"
    );

    fs::write(
        dir.join("dfbt.toml"),
        format!("[agent]\nbelief = \"{}\"\n", p("transformer.safetensors")),
    )
    .unwrap();
    let env = "pendulum:delay=32,start=masked";
    // U(1, 32) staleness: each step's observation is 1 to 32 steps old, drawn iid
    let stale = "pendulum:delay=32,start=masked,stochastic=iid";
    let cfg = p("dfbt.toml");
    let runs = [
        ("a_sac", "a-sac", env, None),
        ("dfbt_sac", "dfbt-sac", env, Some(cfg.as_str())),
        ("dfbt_sac_iid", "dfbt-sac", stale, Some(cfg.as_str())),
    ];
    // the three runs side by side
    std::thread::scope(|s| {
        for (out, algo, env, config) in runs {
            let (dir, out) = (&dir, p(out));
            s.spawn(move || {
                let mut args = vec!["train", "--algo", algo, "--env", env];
                args.extend(config.map(|c| ["--config", c]).into_iter().flatten());
                args.extend(["--seed", "1", "--quiet", "--out", &out]);
                delayrl(dir, &args)
            });
        }
    });
    let [a_sac, dfbt, dfbt_iid] =
        ["a_sac", "dfbt_sac", "dfbt_sac_iid"].map(|r| final_eval(&dir.join(r)));
    let report = format!(
        "at Δ = 32, 30k steps: DFBT-SAC {dfbt:.0}, A-SAC {a_sac:.0}; \
         under U(1, 32) staleness DFBT-SAC {dfbt_iid:.0}"
    );
    eprintln!("{report}");
    assert!(dfbt >= -1000.0 && dfbt >= a_sac + 100.0, "{report}");
    // the same belief under staleness: the forecast starts from the freshest observation
    // (the view's mask says how many of the Δ steps are unseen), so fresher states help it
    assert!(
        dfbt_iid >= a_sac + 200.0 && dfbt_iid >= dfbt + 50.0,
        "{report}"
    );
}

/// The delayed policy's mean action at every valid position of `batch` against the
/// reference policy's at the state that position is cloned from, mean |a_Δ − a_ref|.
fn cloning_gap(
    vdpo: &rl::algorithms::vdpo::Vdpo,
    model: &rl::algorithms::vdpo::DelayedTransformer,
    batch: &rl::replay::Batch,
) -> f64 {
    use autograd::{Graph, Tensor};
    let (sd, delay) = (3, 5);
    let view = batch.view();
    let counts = batch.unseen_counts.as_ref().unwrap();
    let w = view.dims()[1];
    let mut gap = (0.0, 0usize);
    for (i, &c) in counts.iter().enumerate() {
        if c == 0 {
            continue;
        }
        let row = &view.data()[i * w..(i + 1) * w];
        let mut g = Graph::inference();
        let o = g.constant(Tensor::from_vec([1, sd], row[..sd].to_vec()));
        let a = g.constant(Tensor::from_vec([1, c, 1], row[w - c..].to_vec()));
        let h = model.trunk(&mut g, o, a, None);
        let (mean, _) = model.policy(&mut g, h, vdpo.reference.head.log_std);
        let a_delta = vdpo.reference.head.deterministic(&mut g, mean);
        let s = &batch.unseen_states().data()[i * delay * sd..(i * delay + c) * sd];
        let sv = g.constant(Tensor::from_vec([c, sd], s.to_vec()));
        let a_ref = vdpo
            .reference
            .actor
            .mean_action(&mut g, &vdpo.reference.head, sv);
        for (x, y) in g.data(a_delta).iter().zip(g.data(a_ref)) {
            gap.0 += (x - y).abs() as f64;
            gap.1 += 1;
        }
    }
    gap.0 / gap.1 as f64
}

/// VDPO on Δ = 5 Pendulum with the Pendulum preset (a CPU-sized model), in process:
/// - it learns: beyond random by far at 8k steps (3k of learning). Seeds 1–3 at 8k: −190,
///   −371, −100 (at 10k: −190, −142, −100); random ≈ −1,230. Asserts ≥ −500 on seed 1;
/// - the KL phase clones π_ref into π_Δ: on hindsight samples, π_Δ's mean actions are closer
///   to π_ref's at the states they are cloned from than an untrained transformer's are (at
///   most half the gap).
#[test]
fn vdpo_learns_delayed_pendulum_at_delay_5_and_clones_its_reference() {
    use rl::algorithms::sac::SacConfig;
    use rl::algorithms::vdpo::{DelayedModelConfig, DelayedTransformer, Vdpo};
    use rl::learner::Learner;
    use rl::registry::typed;
    use rl::trainer::{OffPolicyConfig, Trainer, agent_dims};
    let env = "pendulum:delay=5,start=masked";
    let preset = rl::run::RunConfig::preset("vdpo", env).unwrap();
    let mut cfg: OffPolicyConfig = typed(&preset.trainer, "[trainer]").unwrap();
    cfg.total_steps = 8_000;
    cfg.seed = 1;
    let mut agent_table = preset.agent.clone();
    let model_table = match agent_table.remove("delayed") {
        Some(toml::Value::Table(t)) => t,
        _ => panic!("the preset has [agent.delayed]"),
    };
    let sac: SacConfig = typed(&agent_table, "[agent]").unwrap();
    let model_cfg: DelayedModelConfig = typed(&model_table, "[agent.delayed]").unwrap();
    let spec = envs::EnvSpec::parse(env).unwrap();
    let dims = agent_dims(&spec).unwrap();
    let vdpo = Vdpo::for_env(&dims, 5, sac, model_cfg.clone(), cfg.seed).unwrap();
    let mut t = Trainer::new(&spec, vdpo, &cfg).unwrap();
    t.run_until(cfg.total_steps, &mut |_, _| Ok(())).unwrap();
    let ret = t.evaluations().last().unwrap().mean;
    eprintln!("VDPO at Δ = 5, 8k steps: {ret:.0}");
    assert!(ret >= -500.0, "VDPO at Δ = 5, 8k steps: {ret:.0}");

    let mut rng = <rand::rngs::Xoshiro256PlusPlus as rand::SeedableRng>::seed_from_u64(7);
    let mut replay = Replay::new(t.replay().config().clone());
    let tmp = scratch("belief_vdpo_replay").join("replay.bin");
    t.replay().save(&tmp).unwrap();
    replay.restore(&tmp).unwrap();
    let batch = replay.sample(256, &mut rng);
    let untrained: DelayedTransformer = DelayedTransformer::new(
        &model_cfg,
        5,
        3,
        1,
        &mut <rand::rngs::Xoshiro256PlusPlus as rand::SeedableRng>::seed_from_u64(99),
    );
    let (after, before) = (
        cloning_gap(&t.agent, &t.agent.delayed, &batch),
        cloning_gap(&t.agent, &untrained, &batch),
    );
    eprintln!("mean |a_Δ − a_ref|: trained {after:.3}, untrained {before:.3}");
    assert!(
        after <= 0.5 * before,
        "trained {after:.3}, untrained {before:.3}"
    );
}

/// `train --algo vdpo` through the registry (a short smoke run), and the env settings it
/// refuses: no masked start, an action delay.
#[test]
fn vdpo_runs_from_the_command_line_and_refuses_what_it_cannot_read() {
    let dir = scratch("belief_vdpo_cli");
    let out = dir.join("run").display().to_string();
    delayrl(
        &dir,
        &[
            "train",
            "--algo",
            "vdpo",
            "--env",
            "pendulum:delay=3,start=masked",
            "--steps",
            "600",
            "--seed",
            "2",
            "--quiet",
            "--out",
            &out,
        ],
    );
    assert!(dir.join("run/checkpoint").is_dir());
    for env in [
        "pendulum:delay=3",
        "pendulum:delay=3,action_delay=1,start=masked",
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_delayrl"))
            .current_dir(&dir)
            .args([
                "train", "--algo", "vdpo", "--env", env, "--steps", "600", "--quiet", "--out",
                "bad",
            ])
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{env}: {err}");
        assert!(
            err.contains("VDPO") && !dir.join("bad").exists(),
            "{env}: {err}"
        );
    }
}

/// The belief methods at the longest delay of the DFBT tables (Δ = 128) and under i.i.d.
/// staleness U(1, 128): a tiny belief trained on random Pendulum data, then DFBT-SAC on it and
/// VDPO, each a short run with a few hundred updates (a smoke run: every forecast and every
/// update at that length, through the command line; the returns only have to be finite).
#[test]
fn belief_methods_run_at_delay_128_and_under_iid_staleness() {
    let dir = scratch("belief_delay128");
    let p = |name: &str| dir.join(name).display().to_string();
    delayrl(
        &dir,
        &[
            "dataset",
            "make",
            "--kind",
            "random",
            "--env",
            "pendulum",
            "--steps",
            "3000",
            "--out",
            &p("random.safetensors"),
        ],
    );
    fs::write(
        dir.join("tiny.toml"),
        "[belief]\nae_hidden = 16\nlatent = 16\nd_model = 16\nlayers = 1\nheads = 1\nd_ff = 32\n\
         [train]\nbatch_size = 8\neval_every = 10\neval_windows = 20\nholdout_every = 3\n",
    )
    .unwrap();
    let out = delayrl(
        &dir,
        &[
            "belief",
            "train",
            "--dataset",
            &p("random.safetensors"),
            "--kind",
            "transformer",
            "--delay",
            "128",
            "--steps",
            "20",
            "--config",
            &p("tiny.toml"),
            "--out",
            &p("b128.safetensors"),
        ],
    );
    assert!(out.contains("Δ 128"), "{out}");
    // 700 steps: the rows of the first 300-odd decisions arrive after the 128-step delay,
    // and a few hundred updates follow
    let trainer = "[trainer]\ntotal_steps = 700\nrandom_steps = 300\nupdate_after = 300\n\
                   eval_every = 700\neval_episodes = 1\n";
    fs::write(
        dir.join("dfbt.toml"),
        format!(
            "{trainer}n_step = 8\n[agent]\nbelief = \"{}\"\n",
            p("b128.safetensors")
        ),
    )
    .unwrap();
    fs::write(
        dir.join("vdpo.toml"),
        format!(
            "{trainer}[agent]\nbatch_size = 32\n\
             [agent.delayed]\nd_model = 16\nlayers = 1\nd_ff = 32\npolicy_hidden = [32]\n\
             kl_every = 100\nkl_iterations = 5\n"
        ),
    )
    .unwrap();
    for (k, env) in [
        "pendulum:delay=128,start=masked",
        "pendulum:delay=128,start=masked,stochastic=iid",
    ]
    .into_iter()
    .enumerate()
    {
        for algo in ["dfbt-sac", "vdpo"] {
            let run = p(&format!("{algo}{k}"));
            let cfg = p(&format!("{}.toml", algo.trim_end_matches("-sac")));
            delayrl(
                &dir,
                &[
                    "train", "--algo", algo, "--env", env, "--config", &cfg, "--quiet", "--out",
                    &run,
                ],
            );
            let ret = final_eval(Path::new(&run));
            assert!(ret.is_finite() && ret < 0.0, "{algo} on {env}: {ret}");
            // it updated: the evaluation record carries the losses of the last updates
            let metrics = fs::read_to_string(Path::new(&run).join("metrics.jsonl")).unwrap();
            let eval: serde_json::Value = metrics
                .lines()
                .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
                .find(|v| v["kind"] == "eval")
                .unwrap();
            let loss = if algo == "vdpo" {
                "belief_loss"
            } else {
                "critic_loss"
            };
            assert!(
                eval["updates"][loss].as_f64().is_some_and(f64::is_finite),
                "{algo} on {env}: no updates: {eval}"
            );
        }
    }
}
