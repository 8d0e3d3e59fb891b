//! A training run as the command line does it: the algorithm registry and its tuned
//! presets, the TOML run configuration (presets < config file < command-line flags), the
//! output folder (config.toml, metrics.jsonl, curve.csv, curve.svg, checkpoint/,
//! summary.json), progress reporting, and resume.
//!
//! Everything that can be wrong with the input is checked before anything is written: a run
//! that fails validation leaves the file system as it found it.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use envs::EnvSpec;
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use crate::RlError;
use crate::checkpoint::{load_json, save_json, write_dir_atomic};
use crate::dqn::{DqnConfig, Epsilon, TargetUpdate, TdLoss, dqn_for};
use crate::plot::learning_curve_svg;
use crate::sac::{SacConfig, sac_for};
use crate::trainer::{Evaluation, Event, OffPolicyAgent, OffPolicyConfig, Trainer};

/// A registered learning algorithm.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AlgoInfo {
    pub name: &'static str,
    pub summary: &'static str,
}

pub const ALGORITHMS: &[AlgoInfo] = &[
    AlgoInfo {
        name: "dqn",
        summary: "DQN (Mnih et al. 2015): ε-greedy Q-learning, replay, target network; discrete actions",
    },
    AlgoInfo {
        name: "ddqn",
        summary: "Double DQN (van Hasselt et al. 2016): online net picks, target net scores; discrete actions",
    },
    AlgoInfo {
        name: "sac",
        summary: "Soft Actor-Critic (Haarnoja et al. 2018, CleanRL form): twin critics, tanh-Gaussian actor, auto-α; continuous actions",
    },
];

fn algo_info(name: &str) -> Result<AlgoInfo, RlError> {
    ALGORITHMS
        .iter()
        .copied()
        .find(|a| a.name == name)
        .ok_or_else(|| {
            let names: Vec<&str> = ALGORITHMS.iter().map(|a| a.name).collect();
            RlError::config(format!(
                "unknown algorithm `{name}` (known: {})",
                names.join(", ")
            ))
        })
}

/// The algorithm's own settings (the `[agent]` table of a config file).
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(untagged)]
pub enum AgentConfig {
    Dqn(DqnConfig),
    Sac(SacConfig),
}

/// Everything that defines a run. `config.toml` in a run folder is this, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    pub algo: String,
    /// Env spec, `name:key=value,…`, delay options included.
    pub env: String,
    pub trainer: OffPolicyConfig,
    pub agent: AgentConfig,
}

const CONFIG_FORMAT: u32 = 1;

impl RunConfig {
    /// The tuned defaults of `algo` on `env` (its base name decides; see each arm for the
    /// source of the numbers).
    pub fn preset(algo: &str, env: &str) -> Result<Self, RlError> {
        algo_info(algo)?;
        let spec = EnvSpec::parse(env)?;
        let base = spec.name.as_str();
        let (trainer, agent) = match algo {
            "dqn" | "ddqn" => {
                let mut dqn = DqnConfig {
                    double: algo == "ddqn",
                    ..DqnConfig::default()
                };
                // algorithms.md §21's verified CartPole settings are the defaults; the step
                // budgets are the (CartPole 150k, Acrobot 100k)
                // plus a learning rate decayed linearly to 0: with a constant rate the greedy
                // policy often collapses late (CartPole 500 -> ~110 between evaluations;
                // Acrobot episodes stuck at -500); the decay fixed Double DQN on Acrobot on
                // all 5 seeds tried
                let mut trainer = OffPolicyConfig {
                    total_steps: if base == "cartpole" { 150_000 } else { 100_000 },
                    lr_final_fraction: 0.0,
                    ..OffPolicyConfig::default()
                };
                if base == "cartpole" {
                    // §21's settings end >= 450 on only ~2/3 of seeds, in PyTorch as here
                    // (22 of 30 at 100k steps): the greedy policy collapses between
                    // evaluations. 3-step returns (failure reaches the Q-values of earlier
                    // states sooner) with a 256-256 network held on 39 of seeds 1-40; on seed
                    // 36 the Q-values diverged past 1/(1 - γ) = 100 (to ~500). Clipping the
                    // gradient norm at 1 instead of 10 keeps every update small enough: all
                    // 50 seeds tried (1-50) end at >= 450 with mean Q <= 101. README, "Presets".
                    trainer.n_step = 3;
                    dqn.hidden = vec![256, 256];
                    dqn.max_grad_norm = 1.0;
                }
                if base == "ib" {
                    // the Industrial Benchmark thesis (algorithms.md §19)
                    dqn = ib_thesis_dqn(algo == "ddqn");
                    trainer = ib_thesis_trainer();
                }
                (trainer, AgentConfig::Dqn(dqn))
            }
            "sac" => {
                let mut sac = SacConfig::default();
                let mut trainer = OffPolicyConfig {
                    total_steps: 1_000_000,
                    learning_starts: 5_000,
                    train_freq: 1,
                    buffer_size: 1_000_000,
                    eval_every: 10_000,
                    ..OffPolicyConfig::default()
                };
                if base == "pendulum" {
                    // algorithms.md §21: hidden 128-128 on Pendulum, 20k steps
                    sac.hidden = vec![128, 128];
                    trainer.total_steps = 20_000;
                    trainer.buffer_size = 100_000;
                    trainer.eval_every = 2_000;
                }
                (trainer, AgentConfig::Sac(sac))
            }
            _ => unreachable!("checked by algo_info"),
        };
        Ok(RunConfig {
            algo: algo.into(),
            env: env.into(),
            trainer,
            agent,
        })
    }

    /// The env spec with `delay=n` set (replacing any delay option already there).
    pub fn set_delay(&mut self, delay: usize) {
        let (name, rest) = self.env.split_once(':').unwrap_or((&self.env, ""));
        let mut opts: Vec<&str> = rest
            .split(',')
            .filter(|kv| !kv.is_empty() && !kv.starts_with("delay="))
            .collect();
        let d = format!("delay={delay}");
        opts.push(&d);
        self.env = format!("{name}:{}", opts.join(","));
    }

    /// The configured observation delay (0 without one).
    pub fn delay(&self) -> Result<usize, RlError> {
        Ok(EnvSpec::parse(&self.env)?.delay.obs_delay)
    }

    /// Applies the `[trainer]` and `[agent]` tables of a config file over `self`. Unknown keys
    /// and values of the wrong type are errors naming the key.
    pub fn apply_tables(&mut self, file: &Table, source: &str) -> Result<(), RlError> {
        for key in file.keys() {
            if !["algo", "env", "trainer", "agent", "versions"].contains(&key.as_str()) {
                return Err(RlError::config(format!(
                    "{source}: unknown key `{key}` (top-level keys: algo, env, trainer, agent, versions)"
                )));
            }
        }
        if let Some(t) = file.get("trainer") {
            self.trainer = merged(&self.trainer, t, &format!("{source}: [trainer]"))?;
        }
        if let Some(a) = file.get("agent") {
            let at = format!("{source}: [agent]");
            self.agent = match &self.agent {
                AgentConfig::Dqn(c) => AgentConfig::Dqn(merged(c, a, &at)?),
                AgentConfig::Sac(c) => AgentConfig::Sac(merged(c, a, &at)?),
            };
        }
        Ok(())
    }

    /// Reads a config file: its `algo` and `env` (either may be given instead by
    /// `algo`/`env`, which win), the preset of that pair, and the file's tables over it.
    pub fn from_file(path: &Path, algo: Option<&str>, env: Option<&str>) -> Result<Self, RlError> {
        let source = path.display().to_string();
        let text = fs::read_to_string(path).map_err(|e| RlError::io(path, e))?;
        let file: Table = text.parse().map_err(|e: toml::de::Error| {
            RlError::config(format!("{source}: not valid TOML: {}", e.message().trim()))
        })?;
        let field = |k: &str| -> Result<Option<String>, RlError> {
            match file.get(k) {
                None => Ok(None),
                Some(Value::String(s)) => Ok(Some(s.clone())),
                Some(_) => Err(RlError::config(format!("{source}: `{k}` must be a string"))),
            }
        };
        let algo = match algo {
            Some(a) => a.to_string(),
            None => field("algo")?.ok_or_else(|| {
                RlError::config(format!("{source}: no `algo` (and no --algo given)"))
            })?,
        };
        let env = match env {
            Some(e) => e.to_string(),
            None => field("env")?.ok_or_else(|| {
                RlError::config(format!("{source}: no `env` (and no --env given)"))
            })?,
        };
        let mut cfg = RunConfig::preset(&algo, &env)?;
        cfg.apply_tables(&file, &source)?;
        Ok(cfg)
    }

    /// Every value in range, and the env and agent build (right action space, etc.).
    pub fn validate(&self) -> Result<(), RlError> {
        self.trainer.validate()?;
        match &self.agent {
            AgentConfig::Dqn(c) => c.validate()?,
            AgentConfig::Sac(c) => c.validate()?,
        }
        let spec = EnvSpec::parse(&self.env)?;
        if spec.random_delay.is_some() {
            return Err(RlError::config(
                "stochastic=monotone delays need a learner for random delays (DC/AC); the off-policy trainer takes constant or i.i.d. delays",
            ));
        }
        self.build_agent().map(|_| ())
    }

    /// A fresh agent for this config, seeded from the trainer seed.
    pub fn build_agent(&self) -> Result<Box<dyn OffPolicyAgent>, RlError> {
        let spec = EnvSpec::parse(&self.env)?;
        let seed = self.trainer.seed;
        Ok(match &self.agent {
            AgentConfig::Dqn(c) => Box::new(dqn_for(&spec, c.clone(), seed)?),
            AgentConfig::Sac(c) => Box::new(sac_for(&spec, c.clone(), seed)?),
        })
    }

    /// The resolved config as TOML, with the versions that produced it.
    pub fn to_toml(&self) -> String {
        #[derive(Serialize)]
        struct Versions {
            delayrl: &'static str,
            config_format: u32,
        }
        #[derive(Serialize)]
        struct File<'a> {
            algo: &'a str,
            env: &'a str,
            versions: Versions,
            trainer: &'a OffPolicyConfig,
            agent: &'a AgentConfig,
        }
        let body = toml::to_string(&File {
            algo: &self.algo,
            env: &self.env,
            versions: Versions {
                delayrl: env!("CARGO_PKG_VERSION"),
                config_format: CONFIG_FORMAT,
            },
            trainer: &self.trainer,
            agent: &self.agent,
        })
        .expect("a run config always serialises to TOML");
        format!(
            "# delayrl run configuration, fully resolved (presets, config file and flags applied).\n\
             # `delayrl train --config config.toml --out NEW_DIR` reruns it.\n{body}"
        )
    }
}

/// `base` with the TOML table `over` applied key by key (nested tables merge; a table with a
/// `kind` key replaces the whole value, since it selects another variant).
fn merged<T: Serialize + for<'de> Deserialize<'de>>(
    base: &T,
    over: &Value,
    at: &str,
) -> Result<T, RlError> {
    fn merge(base: &mut Value, over: &Value) {
        match (base, over) {
            (Value::Table(b), Value::Table(o)) if !o.contains_key("kind") => {
                for (k, v) in o {
                    match b.get_mut(k) {
                        Some(bv) => merge(bv, v),
                        None => {
                            b.insert(k.clone(), v.clone());
                        }
                    }
                }
            }
            (b, o) => *b = o.clone(),
        }
    }
    if !over.is_table() {
        return Err(RlError::config(format!("{at} must be a table")));
    }
    let mut value = Value::try_from(base).expect("configs serialise to TOML");
    merge(&mut value, over);
    value
        .try_into()
        .map_err(|e: toml::de::Error| RlError::config(format!("{at}: {}", e.message().trim())))
}

/// The IB thesis's network and exploration (algorithms.md §19): 124-56 ReLU, Adam 1e-3, MSE,
/// batch 64, ε × 0.99 per episode down to 0.001, hard target copy every 5 episodes.
pub fn ib_thesis_dqn(double: bool) -> DqnConfig {
    DqnConfig {
        hidden: vec![124, 56],
        lr: 1e-3,
        gamma: 0.99,
        batch_size: 64,
        loss: TdLoss::Mse,
        target: TargetUpdate::HardEpisodes { period: 5 },
        double,
        dueling: false,
        max_grad_norm: 0.0,
        epsilon: Epsilon::PerEpisode {
            start: 1.0,
            end: 0.001,
            decay: 0.99,
        },
    }
}

/// The IB thesis's loop: replay 50k, learning starts at 1k, one fit per env step,
/// 1,000 episodes of 1,000 steps.
pub fn ib_thesis_trainer() -> OffPolicyConfig {
    OffPolicyConfig {
        total_steps: 1_000_000,
        learning_starts: 1_000,
        train_freq: 1,
        updates_per_step: 1,
        buffer_size: 50_000,
        n_step: 1,
        per: None,
        eval_every: 50_000,
        eval_episodes: 10,
        seed: 123,
        lr_final_fraction: 1.0,
        // the thesis trains on the cost divided by 100 (algorithms.md §19)
        reward_scale: 0.01,
        truncation_as_terminal: false,
    }
}

/// What a finished run reports (`summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub algo: String,
    pub env: String,
    pub delay: usize,
    pub seed: u64,
    pub steps: u64,
    pub episodes: u64,
    pub final_eval_mean: f64,
    pub final_eval_median: f64,
    pub final_eval_std: f64,
    pub final_eval_min: f64,
    pub final_eval_max: f64,
    pub best_eval_mean: f64,
    pub best_eval_step: u64,
    pub evaluations: usize,
    pub wall_seconds: f64,
    pub steps_per_second: f64,
    pub delayrl_version: String,
}

/// How to treat an existing output folder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OutMode {
    /// It must not exist or be empty.
    Fresh,
    /// Its contents are replaced.
    Force,
    /// Continue the run saved in it.
    Resume,
}

/// How a run reports progress to the person running it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    /// A progress bar on a terminal (one line per evaluation otherwise), on stderr.
    Bar,
    /// Nothing.
    Quiet,
}

/// One line of metrics.jsonl.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
enum Record {
    Episode {
        step: u64,
        episode: u64,
        #[serde(rename = "return")]
        ret: f64,
        length: u64,
    },
    Eval {
        #[serde(flatten)]
        eval: Evaluation,
        /// Means of the agent's update metrics since the previous evaluation.
        updates: std::collections::BTreeMap<String, f64>,
    },
}

impl Record {
    fn step(&self) -> u64 {
        match self {
            Record::Episode { step, .. } => *step,
            Record::Eval { eval, .. } => eval.step,
        }
    }
}

/// The run folder's files.
struct RunFiles {
    dir: PathBuf,
}

impl RunFiles {
    fn path(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }
    fn io(&self, name: &str) -> impl Fn(std::io::Error) -> RlError {
        let p = self.path(name);
        move |e| RlError::io(&p, e)
    }
}

#[derive(Serialize, Deserialize)]
struct RunProgress {
    /// Wall time of every session of this run up to the checkpoint.
    wall_seconds: f64,
}

/// Checks `out` against `mode` without touching anything; `resumable` names --resume in the
/// hint (`reproduce` has none).
pub(crate) fn check_out_dir(out: &Path, mode: OutMode, resumable: bool) -> Result<(), RlError> {
    let non_empty = out.is_dir()
        && fs::read_dir(out)
            .map_err(|e| RlError::io(out, e))?
            .next()
            .is_some();
    if out.exists() && !out.is_dir() {
        return Err(RlError::config(format!(
            "--out {}: exists and is not a folder",
            out.display()
        )));
    }
    match mode {
        OutMode::Fresh if non_empty => Err(RlError::config(format!(
            "--out {}: folder is not empty ({}--force to replace it)",
            out.display(),
            if resumable {
                "use --resume to continue the run in it, "
            } else {
                "use "
            }
        ))),
        OutMode::Resume if crate::checkpoint::resolve(&out.join("checkpoint")).is_none() => {
            Err(RlError::config(format!(
                "--resume: {} holds no checkpoint to resume from",
                out.display()
            )))
        }
        _ => Ok(()),
    }
}

/// Empties `out` under `OutMode::Force` and makes sure it exists (after `check_out_dir`).
pub(crate) fn prepare_out_dir(out: &Path, mode: OutMode) -> Result<(), RlError> {
    if mode == OutMode::Force && out.exists() {
        fs::remove_dir_all(out).map_err(|e| RlError::io(out, e))?;
    }
    fs::create_dir_all(out).map_err(|e| RlError::io(out, e))
}

/// The config of the run saved in `out` (for `--resume`).
pub fn saved_config(out: &Path) -> Result<RunConfig, RlError> {
    let path = out.join("config.toml");
    if !path.is_file() {
        return Err(RlError::config(format!(
            "--resume: {} holds no checkpoint to resume from (no config.toml)",
            out.display()
        )));
    }
    RunConfig::from_file(&path, None, None)
}

/// Validates `cfg` and `out`, then trains, writing the run folder; returns the summary.
/// With `OutMode::Resume`, `cfg` must be the saved config (its `total_steps` may be raised).
pub fn execute(
    cfg: &RunConfig,
    out: &Path,
    mode: OutMode,
    progress: Progress,
) -> Result<Summary, RlError> {
    // 1. everything that can fail on bad input, before a single write
    cfg.validate()?;
    check_out_dir(out, mode, true)?;
    let spec = EnvSpec::parse(&cfg.env)?;
    let mut trainer = Trainer::new(&spec, cfg.build_agent()?, &cfg.trainer)?;
    let files = RunFiles {
        dir: out.to_path_buf(),
    };
    let mut records: Vec<Record> = Vec::new();
    let mut wall_before = 0.0;
    if mode == OutMode::Resume {
        let ck = crate::checkpoint::resolve(&files.path("checkpoint")).expect("checked above");
        trainer.restore(&ck)?;
        wall_before = load_json::<RunProgress>(&ck.join("run.json"))?.wall_seconds;
        // the logs may run past the checkpoint (a run killed between checkpoints): keep
        // exactly what the checkpoint has seen
        let at = trainer.clock().step;
        let text = fs::read_to_string(files.path("metrics.jsonl")).unwrap_or_default();
        for (k, line) in text.lines().enumerate() {
            let r: Record = serde_json::from_str(line).map_err(|e| {
                RlError::config(format!(
                    "{}: line {}: {e}",
                    files.path("metrics.jsonl").display(),
                    k + 1
                ))
            })?;
            if r.step() <= at {
                records.push(r);
            }
        }
    }
    // 2. the folder
    prepare_out_dir(out, mode)?;
    nn::write_atomic(&files.path("config.toml"), cfg.to_toml().as_bytes())?;
    let mut metrics = {
        let mut text = String::new();
        for r in &records {
            text.push_str(&serde_json::to_string(r).expect("records serialise"));
            text.push('\n');
        }
        nn::write_atomic(&files.path("metrics.jsonl"), text.as_bytes())?;
        fs::OpenOptions::new()
            .append(true)
            .open(files.path("metrics.jsonl"))
            .map_err(files.io("metrics.jsonl"))?
    };
    let mut episodes: Vec<(u64, f64)> = records
        .iter()
        .filter_map(|r| match r {
            Record::Episode { step, ret, .. } => Some((*step, *ret)),
            _ => None,
        })
        .collect();

    // 3. train
    let title = format!("{} on {}, seed {}", cfg.algo, cfg.env, cfg.trainer.seed);
    let total = cfg.trainer.total_steps;
    let bar = match progress {
        Progress::Bar => indicatif::ProgressBar::new(total),
        Progress::Quiet => indicatif::ProgressBar::hidden(),
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} steps ({rate}, eta {eta}) {msg}",
        )
        .expect("valid template")
        .with_key(
            "rate",
            |s: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                let _ = write!(w, "{:.0} steps/s", s.per_sec());
            },
        ),
    );
    bar.set_prefix(cfg.algo.clone());
    bar.set_position(trainer.clock().step);
    let show_lines = progress == Progress::Bar && bar.is_hidden();
    let start = Instant::now();
    trainer.run_until(total, &mut |t, ev| {
        match ev {
            Event::Step => {
                if t.clock().step.is_multiple_of(64) {
                    bar.set_position(t.clock().step);
                }
            }
            Event::Episode {
                episode,
                ret,
                length,
            } => {
                let r = Record::Episode {
                    step: t.clock().step,
                    episode,
                    ret,
                    length,
                };
                writeln!(
                    metrics,
                    "{}",
                    serde_json::to_string(&r).expect("serialises")
                )
                .map_err(files.io("metrics.jsonl"))?;
                episodes.push((t.clock().step, ret));
            }
            Event::Evaluation { eval, updates } => {
                let r = Record::Eval {
                    eval: eval.clone(),
                    updates: updates.iter().cloned().collect(),
                };
                writeln!(
                    metrics,
                    "{}",
                    serde_json::to_string(&r).expect("serialises")
                )
                .map_err(files.io("metrics.jsonl"))?;
                metrics.flush().map_err(files.io("metrics.jsonl"))?;
                write_curve_csv(&files.path("curve.csv"), t.evaluations())?;
                let svg = learning_curve_svg(&title, t.evaluations(), &episodes, total)
                    .map_err(|e| RlError::config(format!("curve.svg: {e}")))?;
                nn::write_atomic(&files.path("curve.svg"), svg.as_bytes())?;
                let wall = wall_before + start.elapsed().as_secs_f64();
                write_dir_atomic(&files.path("checkpoint"), |dir| {
                    t.save_checkpoint(dir)?;
                    save_json(&RunProgress { wall_seconds: wall }, &dir.join("run.json"))
                })?;
                let msg = format!("eval {:.1} ± {:.1}", eval.mean, eval.std);
                if show_lines {
                    eprintln!("{} step {}/{total}: {msg}", cfg.algo, eval.step);
                }
                bar.set_message(msg);
            }
        }
        Ok(())
    })?;
    bar.finish();
    if !bar.is_hidden() {
        eprintln!();
    }
    let wall_seconds = wall_before + start.elapsed().as_secs_f64();

    // 4. the summary
    let evals = trainer.evaluations();
    let last = evals.last().expect("the last step always evaluates");
    let best = evals
        .iter()
        .max_by(|a, b| a.mean.total_cmp(&b.mean).then(b.step.cmp(&a.step)))
        .expect("non-empty");
    let summary = Summary {
        algo: cfg.algo.clone(),
        env: cfg.env.clone(),
        delay: cfg.delay()?,
        seed: cfg.trainer.seed,
        steps: trainer.clock().step,
        episodes: trainer.clock().episode,
        final_eval_mean: last.mean,
        final_eval_median: last.median,
        final_eval_std: last.std,
        final_eval_min: last.min,
        final_eval_max: last.max,
        best_eval_mean: best.mean,
        best_eval_step: best.step,
        evaluations: evals.len(),
        wall_seconds,
        steps_per_second: trainer.clock().step as f64 / wall_seconds.max(1e-9),
        delayrl_version: env!("CARGO_PKG_VERSION").into(),
    };
    nn::write_atomic(
        &files.path("summary.json"),
        serde_json::to_string_pretty(&summary)
            .expect("serialises")
            .as_bytes(),
    )?;
    Ok(summary)
}

fn write_curve_csv(path: &Path, evals: &[Evaluation]) -> Result<(), RlError> {
    let mut text = String::from("step,eval_mean,eval_median,eval_std,eval_min,eval_max\n");
    for e in evals {
        text.push_str(&format!(
            "{},{},{},{},{},{}\n",
            e.step, e.mean, e.median, e.std, e.min, e.max
        ));
    }
    nn::write_atomic(path, text.as_bytes()).map_err(RlError::from)
}

/// A terminal sketch of curve.csv: one bar per evaluation, scaled between the worst and the
/// best mean.
pub fn text_curve(csv: &str) -> String {
    let rows: Vec<(u64, f64)> = csv
        .lines()
        .skip(1)
        .filter_map(|l| {
            let mut f = l.split(',');
            Some((f.next()?.parse().ok()?, f.next()?.parse().ok()?))
        })
        .collect();
    let lo = rows.iter().map(|r| r.1).fold(f64::INFINITY, f64::min);
    let hi = rows.iter().map(|r| r.1).fold(f64::NEG_INFINITY, f64::max);
    let mut out = String::new();
    for (step, mean) in rows {
        let frac = if hi > lo {
            (mean - lo) / (hi - lo)
        } else {
            1.0
        };
        let n = 1 + (frac * 49.0).round() as usize;
        out.push_str(&format!(
            "  step {step:>9}  {mean:>10.1}  {}\n",
            "#".repeat(n)
        ));
    }
    out
}
