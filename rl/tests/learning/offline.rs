//! The offline learners (algorithms.md §15) on Pendulum datasets recorded from a scripted
//! swing-up controller: BC, CQL, IQL without delay, and DT-CORL against its baselines at
//! Δ = 8. The controller (energy pumping, then PD near the top) stands in for D4RL's expert
//! policy so that the datasets cost seconds, not a SAC run.

use std::path::{Path, PathBuf};

use autograd::Tensor;
use envs::{Action, AgentView, EnvSpec};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rl::algorithms::cql::{Cql, CqlConfig};
use rl::common::offline::{Input, InputKind, StateNorm};
use rl::common::sac::min_q;
use rl::dataset::{Dataset, DatasetInfo, Recorder, random_return, record};
use rl::learner::{Clock, Learner, Mode, Policy, evaluate};
use rl::offline::{OfflineConfig, OfflineData, OfflineTrainer};
use rl::registry::typed;
use rl::run::RunConfig;
use rl::trainer::agent_dims;

use super::scratch;

/// Energy-based swing-up for gymnasium's pendulum (θ = 0 upright, θ̈ = 15 sin θ + 3u,
/// |u| ≤ 2): pump E = θ̇²/6 + 5(cos θ − 1) towards 0, then PD u = −10θ − 2θ̇ near the top.
/// With probability `random` per step (per episode: `random_by_episode`) the action is
/// uniform instead, and Gaussian noise σ = `noise` is added otherwise.
pub struct SwingUp {
    pub noise: f64,
    pub random_by_episode: Vec<f64>,
    episode: usize,
}

impl SwingUp {
    pub fn new(noise: f64, random_by_episode: Vec<f64>) -> Self {
        SwingUp {
            noise,
            random_by_episode,
            episode: 0,
        }
    }
    fn control(obs: &[f32]) -> f64 {
        let (c, s, w) = (obs[0] as f64, obs[1] as f64, obs[2] as f64);
        let theta = s.atan2(c);
        if c > 0.85 {
            return (-10.0 * theta - 2.0 * w).clamp(-2.0, 2.0);
        }
        let energy = w * w / 6.0 + 5.0 * (c - 1.0);
        if energy < 0.0 {
            if w >= 0.0 { 2.0 } else { -2.0 }
        } else {
            0.0
        }
    }
}

impl Policy for SwingUp {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        if view.t == 0 && mode == Mode::Explore {
            self.episode += 1;
        }
        let u = Self::control(&view.observed);
        if mode == Mode::Greedy {
            return Action::F32(vec![u as f32]);
        }
        let p = self
            .random_by_episode
            .get(self.episode - 1)
            .copied()
            .unwrap_or(0.0);
        let a = if rng.random_bool(p) {
            rng.random_range(-2.0..2.0)
        } else {
            let n: f64 = rand_distr::Distribution::sample(&rand_distr::StandardNormal, rng);
            (u + self.noise * n).clamp(-2.0, 2.0)
        };
        Action::F32(vec![a as f32])
    }
}

/// The controller's greedy return on Pendulum (normalised scores' 100) over 20 episodes.
pub fn expert_return() -> f64 {
    let spec = EnvSpec::parse("pendulum").unwrap();
    let mut p = SwingUp::new(0.0, vec![]);
    evaluate(&mut p, &spec, 20, 7, Clock::default())
        .unwrap()
        .mean
}

/// Records `episodes` Pendulum episodes of the controller (200 steps each) into `dir/name`.
pub fn dataset(dir: &Path, name: &str, noise: f64, random: Vec<f64>, seed: u64) -> PathBuf {
    let spec = EnvSpec::parse("pendulum").unwrap();
    let episodes = random.len().max(1);
    let info = DatasetInfo {
        env: "pendulum".into(),
        kind: name.into(),
        source: format!("scripted swing-up, noise {noise}"),
        seed,
        random_return: Some(random_return(&spec, 1).unwrap()),
        expert_return: Some(expert_return()),
    };
    let mut p = SwingUp::new(noise, random);
    let data: Dataset =
        record(&spec, Recorder::Policy(&mut p), episodes * 200, seed, info).unwrap();
    let path = dir.join(format!("{name}.safetensors"));
    data.save(&path).unwrap();
    path
}

/// Trains `algo` offline on `data`, evaluated on `env`; extra `[trainer]` / `[agent]` keys.
pub fn train(
    algo: &str,
    env: &str,
    data: &Path,
    steps: u64,
    seed: u64,
    agent: &[(&str, toml::Value)],
) -> (f64, Box<dyn Learner>) {
    let mut cfg = RunConfig::preset(algo, env).unwrap();
    cfg.set_trainer("dataset", data.display().to_string());
    cfg.set_total_steps(steps);
    cfg.set_trainer("eval_every", steps as i64);
    cfg.set_seed(seed);
    for (k, v) in agent {
        cfg.set_agent(k, v.clone());
    }
    cfg.resolve().unwrap();
    let mut l = cfg.build().unwrap();
    l.run_until(steps, &mut |_, _| Ok(())).unwrap();
    let ret = l.evaluations().last().unwrap().mean;
    (ret, l)
}

/// The scripted datasets every test here reads: expert (20 episodes, noise σ 0.3) and
/// medium-replay-style (40 episodes whose share of uniform actions falls from 1 to 0.025, as
/// a learner's replay improves).
fn datasets(dir: &Path, seed: u64) -> (PathBuf, PathBuf) {
    let expert = dataset(dir, "expert", 0.3, vec![0.0; 20], seed);
    let replay_mix: Vec<f64> = (0..40).map(|e| 1.0 - e as f64 / 40.0).collect();
    let mixed = dataset(dir, "medium-replay", 0.3, replay_mix, seed + 1);
    (expert, mixed)
}

/// BC on the expert data matches the behaviour policy: 3k steps of the Pendulum preset
/// (64-64). Threshold: within 60 of the controller's greedy return (−165). Seeds in
/// docs/learning.md.
#[test]
fn bc_matches_the_expert_it_clones() {
    let dir = scratch("offline_bc_expert");
    let (expert, _) = datasets(&dir, 1);
    let (ret, _) = train("bc", "pendulum", &expert, 3_000, 1, &[]);
    let target = expert_return();
    assert!(
        ret >= target - 60.0,
        "BC {ret:.1}, the controller {target:.1}"
    );
}

/// On medium-replay-style data (mostly poor episodes) BC imitates the average behaviour;
/// CQL and IQL, which weigh actions by their value, each beat it by ≥ 150 with the same
/// seed. Budgets: BC 3k, IQL 10k, CQL 3k gradient steps (Pendulum presets, 64-64).
#[test]
fn cql_and_iql_beat_bc_on_replay_data() {
    let dir = scratch("offline_replay");
    let (_, mixed) = datasets(&dir, 1);
    let (bc, _) = train("bc", "pendulum", &mixed, 3_000, 1, &[]);
    let (iql, _) = train("iql", "pendulum", &mixed, 10_000, 1, &[]);
    assert!(iql >= bc + 150.0, "IQL {iql:.1}, BC {bc:.1}");
    let (cql, _) = train_cql(&mixed, 3_000, 1, &[]);
    assert!(cql >= bc + 150.0, "CQL {cql:.1}, BC {bc:.1}");
}

/// CQL's penalty, numerically: on expert data (a narrow band of actions) CQL keeps Q of
/// uniform actions below Q of the data's actions, by ≥ 1.5 on average over the dataset's
/// states and by ≥ 1 more than the same learner without the penalty (α_cql = 0, offline SAC,
/// whose Q does not tell them apart). 2k steps each.
#[test]
fn cql_penalty_keeps_out_of_data_q_below_data_q() {
    let dir = scratch("offline_penalty");
    let (expert, _) = datasets(&dir, 1);
    let (_, with) = train_cql(&expert, 2_000, 1, &[]);
    let (_, without) = train_cql(&expert, 2_000, 1, &[("cql_alpha", toml::Value::Float(0.0))]);
    let gap = |t: &OfflineTrainer<Cql>| {
        let (data, ood) = q_gap(t);
        data - ood
    };
    let (g5, g0) = (gap(&with), gap(&without));
    assert!(
        g5 >= 1.5,
        "Q(s, a_data) − Q(s, uniform) = {g5:.2} with the penalty"
    );
    assert!(
        g5 >= g0 + 1.0,
        "gap {g5:.2} with the penalty, {g0:.2} without"
    );
}

/// CQL built by hand (the same settings `train` resolves) so that its critic can be read.
fn train_cql(
    data: &Path,
    steps: u64,
    seed: u64,
    agent: &[(&str, toml::Value)],
) -> (f64, OfflineTrainer<Cql>) {
    let spec = EnvSpec::parse("pendulum").unwrap();
    let mut cfg = RunConfig::preset("cql", "pendulum").unwrap();
    for (k, v) in agent {
        cfg.set_agent(k, v.clone());
    }
    cfg.set_trainer("dataset", data.display().to_string());
    cfg.set_total_steps(steps);
    cfg.set_trainer("eval_every", steps as i64);
    cfg.set_seed(seed);
    cfg.resolve().unwrap();
    let oc: OfflineConfig = typed(&cfg.trainer, "[trainer]").unwrap();
    let cc: CqlConfig = typed(&cfg.agent, "[agent]").unwrap();
    let od = OfflineData::load(&oc, &spec).unwrap();
    let dims = agent_dims(&spec).unwrap();
    let norm = StateNorm {
        mean: od.state_mean.clone(),
        std: od.state_std.clone(),
    };
    let input = Input::new(InputKind::State, &dims, norm, None).unwrap();
    let cql = Cql::new(&dims, cc, input, oc.seed).unwrap();
    let mut t = OfflineTrainer::new(&spec, cql, &oc, od).unwrap();
    t.run_until(steps, &mut |_, _| Ok(())).unwrap();
    (t.evaluations().last().unwrap().mean, t)
}

/// (mean Q(s, a_data), mean Q(s, u)) over every 4th dataset row, u uniform in the box (ten
/// per state), with min(Q1, Q2) of the trained critics.
fn q_gap(t: &OfflineTrainer<Cql>) -> (f64, f64) {
    let d = &t.data.data;
    let rows: Vec<usize> = (0..d.len()).step_by(4).collect();
    let norm = &t.agent.input.norm;
    let states: Vec<f32> = rows
        .iter()
        .flat_map(|&i| {
            d.observation(i)
                .iter()
                .zip(&norm.mean)
                .zip(&norm.std)
                .map(|((v, m), s)| (v - m) / s)
                .collect::<Vec<_>>()
        })
        .collect();
    let n = rows.len();
    let x = Tensor::from_vec([n, 3], states.clone());
    let a = Tensor::from_vec([n, 1], rows.iter().map(|&i| d.action(i)[0]).collect());
    let critic = &t.agent.core.critic;
    let q_data = min_q(critic, &x, &a).iter().map(|&q| q as f64).sum::<f64>() / n as f64;
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(5);
    let mut q_ood = 0.0;
    for _ in 0..10 {
        let u = Tensor::from_vec(
            [n, 1],
            (0..n).map(|_| rng.random_range(-2.0f32..2.0)).collect(),
        );
        q_ood += min_q(critic, &x, &u).iter().map(|&q| q as f64).sum::<f64>() / n as f64;
    }
    (q_data, q_ood / 10.0)
}

#[test]
#[ignore = "calibration: prints returns, asserts nothing"]
fn calibrate_cql() {
    let dir = scratch(&format!("offline_cal_{}", std::process::id()));
    let var = |k: &str, d: &str| std::env::var(k).unwrap_or(d.into());
    let data_seed: u64 = var("DATA_SEED", "1").parse().unwrap();
    let (expert, mixed) = datasets(&dir, data_seed);
    let mixed = if var("EXPERT", "0") == "1" {
        expert
    } else {
        mixed
    };
    let algo = var("ALGO", "cql");
    let steps: u64 = var("STEPS", "3000").parse().unwrap();
    let seed: u64 = var("SEED", "1").parse().unwrap();
    let mut extra: Vec<(&str, toml::Value)> = vec![];
    for k in ["cql_alpha", "actor_lr", "critic_lr", "alpha_lr"] {
        if let Ok(v) = std::env::var(k.to_uppercase()) {
            extra.push((k, toml::Value::Float(v.parse().unwrap())));
        }
    }
    if let Ok(v) = std::env::var("CQL_SAMPLES") {
        extra.push(("cql_samples", toml::Value::Integer(v.parse().unwrap())));
    }
    let t = std::time::Instant::now();
    if algo == "cql-gap" {
        let (ret, tr) = train_cql(&mixed, steps, seed, &extra);
        let (qd, qo) = q_gap(&tr);
        eprintln!(
            "RESULT cql data {data_seed} seed {seed}: {ret:.1} Q data {qd:.2} Q ood {qo:.2} ({:?})",
            t.elapsed()
        );
        return;
    }
    let (ret, _) = train(&algo, "pendulum", &mixed, steps, seed, &extra);
    eprintln!(
        "RESULT {algo} {extra:?} data {data_seed} steps {steps} seed {seed}: {ret:.1} ({:?})",
        t.elapsed()
    );
}

/// A small transformer belief over Δ = `delay` trained on `data` for `steps` steps: 2 blocks
/// of width 32 on an autoencoder 64 → 16 (the DFBT model at CI size).
fn pretrain_belief(dir: &Path, data: &Path, delay: usize, steps: usize) -> (PathBuf, f64, f64) {
    let mut f = rl::belief::BeliefFile::default();
    f.belief.delay = delay;
    (f.belief.ae_hidden, f.belief.latent) = (64, 16);
    (
        f.belief.d_model,
        f.belief.layers,
        f.belief.heads,
        f.belief.d_ff,
    ) = (32, 2, 2, 64);
    f.belief.dropout = 0.0;
    (f.train.steps, f.train.batch_size, f.train.lr) = (steps, 64, 1e-3);
    f.train.eval_every = steps;
    f.train.eval_windows = 500;
    f.train.seed = 3;
    let d = Dataset::load(data).unwrap();
    let out = dir.join(format!("belief_d{delay}.safetensors"));
    let (_, errors) = rl::belief::train_file(&d, data, f, &out, &mut |_| {}).unwrap();
    let last = errors.last().unwrap();
    (out, last.model, last.zero_order_hold)
}

/// Trains `algo` offline with evaluation every `eval_every` steps; returns the final return
/// and every evaluation's metric means (for DT-CORL's `belief_mse`).
#[allow(clippy::too_many_arguments)]
fn train_logged(
    algo: &str,
    env: &str,
    data: &Path,
    belief: Option<&Path>,
    steps: u64,
    eval_every: u64,
    seed: u64,
    agent: &[(&str, toml::Value)],
) -> (f64, Vec<Vec<(String, f64)>>) {
    let mut cfg = RunConfig::preset(algo, env).unwrap();
    for (k, v) in agent {
        cfg.set_agent(k, v.clone());
    }
    cfg.set_trainer("dataset", data.display().to_string());
    cfg.set_total_steps(steps);
    cfg.set_trainer("eval_every", eval_every as i64);
    cfg.set_seed(seed);
    if let Some(b) = belief {
        cfg.set_agent("belief", b.display().to_string());
    }
    cfg.resolve().unwrap();
    let mut l = cfg.build().unwrap();
    let mut logs = Vec::new();
    l.run_until(steps, &mut |_, e| {
        if let rl::learner::Event::Evaluation { updates, .. } = e {
            logs.push(updates.to_vec());
        }
        Ok(())
    })
    .unwrap();
    (l.evaluations().last().unwrap().mean, logs)
}

/// The evaluations' values of `metric` (DT-CORL's `belief_mse`, `belief_mse_pretrained`).
fn series(logs: &[Vec<(String, f64)>], metric: &str) -> Vec<f64> {
    logs.iter()
        .filter_map(|l| l.iter().find(|(k, _)| k == metric).map(|(_, v)| *v))
        .collect()
}

/// DT-CORL at Δ = 8 against its two baselines on the same medium-replay-style data and
/// budget (3k gradient steps; CQL's Pendulum networks, 5 samples of each kind per state): a
/// transformer belief pretrained 700 steps (held-out MSE ~0.003 in normalised units against
/// zero-order hold's ~0.45) serves DT-CORL, which keeps training it, and Belief-CQL, which
/// keeps it frozen. Thresholds (calibrated on other data and learner seeds, docs/learning.md:
/// DT-CORL led Belief-CQL by 181–854 on all 17 pairs, Aug-CQL by 649–1,135 and v2 led
/// Aug-CQL by 592–997 on the 7 where Aug-CQL ran):
/// - DT-CORL v1 ≥ Belief-CQL + 100 and ≥ Aug-CQL + 500 (Aug-CQL cannot learn Pendulum from
///   8-step-old states here);
/// - its belief's held-out error falls as it trains: the last evaluation's below 0.8 × the
///   pretrained belief's on the same windows (0.24–0.66 × on the calibration pairs);
/// - v2 (belief, critic and constrained actor on the belief's forecasts of dataset windows)
///   ≥ Aug-CQL + 500, its belief's error falling too.
#[test]
fn dtcorl_beats_belief_cql_and_aug_cql_at_delay_8() {
    let dir = scratch("offline_dtcorl");
    let (_, mixed) = datasets(&dir, 1);
    let (belief, _, _) = pretrain_belief(&dir, &mixed, 8, 700);
    let masked = "pendulum:delay=8,start=masked";
    let run = |algo: &str, env: &str, b: Option<&Path>, every: u64, extra| {
        train_logged(algo, env, &mixed, b, 3_000, every, 1, extra)
    };
    let (dt, logs) = run("dtcorl", masked, Some(&belief), 1_000, &[]);
    let (bcql, _) = run("belief-cql", masked, Some(&belief), 3_000, &[]);
    let (aug, _) = run("aug-cql", "pendulum:delay=8", None, 3_000, &[]);
    let v2 = [("variant", toml::Value::from("v2"))];
    let (dt2, logs2) = run("dtcorl", masked, Some(&belief), 1_000, &v2);
    assert!(dt >= bcql + 100.0, "DT-CORL {dt:.1}, Belief-CQL {bcql:.1}");
    assert!(dt >= aug + 500.0, "DT-CORL {dt:.1}, Aug-CQL {aug:.1}");
    assert!(dt2 >= aug + 500.0, "DT-CORL v2 {dt2:.1}, Aug-CQL {aug:.1}");
    for (name, logs) in [("v1", &logs), ("v2", &logs2)] {
        let (mse, pre) = (
            series(logs, "belief_mse"),
            series(logs, "belief_mse_pretrained"),
        );
        assert!(
            mse.len() == 3 && mse[2] < 0.8 * pre[0],
            "{name}: belief MSE {mse:?}, pretrained {pre:?}"
        );
    }
}

#[test]
#[ignore = "calibration: prints returns, asserts nothing"]
fn calibrate_dtcorl() {
    let var = |k: &str, d: &str| std::env::var(k).unwrap_or(d.into());
    let data_seed: u64 = var("DATA_SEED", "1").parse().unwrap();
    let seed: u64 = var("SEED", "1").parse().unwrap();
    let steps: u64 = var("STEPS", "3000").parse().unwrap();
    let belief_steps: usize = var("BELIEF_STEPS", "1500").parse().unwrap();
    let which = var("WHICH", "dtcorl,belief-cql,aug-cql");
    let dir = scratch(&format!("offline_cal_dt_{}", std::process::id()));
    let (_, mixed) = datasets(&dir, data_seed);
    let t = std::time::Instant::now();
    let (belief, mse, zoh) = pretrain_belief(&dir, &mixed, 8, belief_steps);
    eprintln!(
        "RESULT belief {belief_steps} steps: mse {mse:.4} (zero-order hold {zoh:.4}) {:?}",
        t.elapsed()
    );
    for algo in which.split(',') {
        let (name, t) = (algo, std::time::Instant::now());
        let (env, b) = match algo {
            "aug-cql" => ("pendulum:delay=8", None),
            "cql" => ("pendulum:delay=8", None),
            _ => ("pendulum:delay=8,start=masked", Some(belief.as_path())),
        };
        let (algo, extra): (&str, Vec<(&str, toml::Value)>) = match algo {
            "dtcorl-v2" => {
                let mut e: Vec<(&str, toml::Value)> = vec![("variant", "v2".into())];
                if let Ok(v) = std::env::var("ETA") {
                    e.push(("belief_rl_weight", toml::Value::Float(v.parse().unwrap())));
                }
                ("dtcorl", e)
            }
            // Belief-CQL on DT-CORL's CQL core (α_cql 1, α fixed at 0.2), at its batch of
            // 256 or at DT-CORL's 256 + 256: is DT-CORL's lead its method or its settings?
            core @ ("belief-cql-core" | "belief-cql-core512") => {
                let mut e: Vec<(&str, toml::Value)> = vec![
                    ("cql_alpha", toml::Value::Float(1.0)),
                    ("autotune", false.into()),
                    ("initial_alpha", toml::Value::Float(0.2)),
                ];
                if core.ends_with("512") {
                    e.push(("batch_size", 512.into()));
                }
                ("belief-cql", e)
            }
            a => (a, vec![]),
        };
        let (ret, logs) = train_logged(algo, env, &mixed, b, steps, 1000, seed, &extra);
        let fmt = |m: &str| -> Vec<String> {
            series(&logs, m).iter().map(|v| format!("{v:.4}")).collect()
        };
        eprintln!(
            "RESULT {name} data {data_seed} seed {seed}: {ret:.1} belief_mse {:?} pretrained {:?} ({:?})",
            fmt("belief_mse"),
            fmt("belief_mse_pretrained").first(),
            t.elapsed()
        );
    }
}
