//! A training run as the command line does it: the algorithm registry and its tuned
//! presets, the TOML run configuration (presets < config file < command-line flags), the
//! output folder (config.toml, metrics.jsonl, curve.csv, curve.svg, checkpoint/,
//! summary.json, and with `[log] tensorboard = true` tensorboard/: `crate::tensorboard`),
//! progress reporting, and resume.
//!
//! Everything that can be wrong with the input is checked before anything is written: a run
//! that fails validation leaves the file system as it found it.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use envs::{EnvSpec, StartPolicy};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use crate::RlError;
use crate::checkpoint::{load_json, save_json, write_dir_atomic};
use crate::learner::{Evaluation, Event, Learner};
use crate::plot::learning_curve_svg;
use crate::registry::{Algorithm, algorithm, preset_text};

/// Everything that defines a run. `config.toml` in a run folder is this, resolved.
#[derive(Clone, Debug, PartialEq)]
pub struct RunConfig {
    /// The algorithm's registry name (`--algo`, e.g. `sac`).
    pub algo: String,
    /// Env spec, `name:key=value,…`, delay options included.
    pub env: String,
    /// The loop's settings (`[trainer]`: total_steps, seed, evaluation, …), as typed by the
    /// algorithm's registry entry.
    pub trainer: Table,
    /// The algorithm's own settings (`[agent]`).
    pub agent: Table,
    /// What the run writes besides its fixed files (`[log]`).
    pub log: LogOptions,
}

/// A run's optional outputs: the `[log]` table of a config file and of `config.toml` (so a
/// resumed run keeps them). They change what is written, never what is learned.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LogOptions {
    /// Also write the scalars of metrics.jsonl as TensorBoard event files into
    /// `<run folder>/tensorboard/` (`train --tensorboard`; tags: `crate::tensorboard`).
    pub tensorboard: bool,
}

const CONFIG_FORMAT: u32 = 2;

/// The top-level keys of a config file; `versions` and `protocol` are what a run records
/// about itself and are ignored on reading.
const TOP_KEYS: &[&str] = &[
    "algo", "env", "trainer", "agent", "log", "versions", "protocol",
];

impl RunConfig {
    /// The registry entry of this run's algorithm.
    pub fn algorithm(&self) -> Result<&'static Algorithm, RlError> {
        algorithm(&self.algo)
    }

    /// The settings of `algo` on `env`: the config types' defaults, then the algorithm's
    /// `default.toml` preset and its preset for the env's base name (rl/presets/), resolved.
    /// An ensemble version (`sunrise-bpql`) or an offline input variant (`aug-cql`) layers
    /// base default < own default < base env preset < own env preset.
    pub fn preset(algo: &str, env: &str) -> Result<Self, RlError> {
        let entry = algorithm(algo)?;
        let spec = EnvSpec::parse(env)?;
        let mut cfg = RunConfig {
            algo: algo.into(),
            env: env.into(),
            trainer: Table::new(),
            agent: Table::new(),
            log: LogOptions::default(),
        };
        // an ensemble version (sunrise-bpql) starts from its base's presets (bpql's); the
        // env presets come after both defaults, as the more specific
        let owners: Vec<&str> = crate::registry::preset_base(entry.name)
            .into_iter()
            .chain([entry])
            .map(|a| a.name)
            .collect();
        for name in ["default", spec.name.as_str()] {
            for &owner in &owners {
                if let Some(text) = preset_text(owner, name) {
                    let file: Table = text.parse().map_err(|e: toml::de::Error| {
                        RlError::config(format!(
                            "preset rl/presets/{owner}/{name}.toml: {}",
                            e.message().trim()
                        ))
                    })?;
                    cfg.apply_tables(&file, &format!("preset rl/presets/{owner}/{name}.toml"))?;
                }
            }
        }
        cfg.resolve()?;
        Ok(cfg)
    }

    /// Fills every default and checks every key and value (the typed round trip of the
    /// algorithm's config types).
    pub fn resolve(&mut self) -> Result<(), RlError> {
        let entry = self.algorithm()?;
        let (trainer, agent) = (entry.resolve)(&self.trainer, &self.agent)?;
        self.trainer = trainer;
        self.agent = agent;
        Ok(())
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

    /// Sets `[trainer].key` (every loop has `total_steps` and `seed`).
    pub fn set_trainer(&mut self, key: &str, value: impl Into<Value>) {
        self.trainer.insert(key.into(), value.into());
    }
    /// Sets `[agent].key` (checked only by the next `resolve`).
    pub fn set_agent(&mut self, key: &str, value: impl Into<Value>) {
        self.agent.insert(key.into(), value.into());
    }
    fn trainer_u64(&self, key: &str) -> u64 {
        self.trainer
            .get(key)
            .and_then(Value::as_integer)
            .unwrap_or(0) as u64
    }
    /// `[trainer].total_steps`, the run's length in the loop's unit (0 if unset).
    pub fn total_steps(&self) -> u64 {
        self.trainer_u64("total_steps")
    }
    /// `[trainer].seed`, the training seed (0 if unset).
    pub fn seed(&self) -> u64 {
        self.trainer_u64("seed")
    }
    /// Sets `[trainer].total_steps`.
    pub fn set_total_steps(&mut self, steps: u64) {
        self.set_trainer("total_steps", steps as i64);
    }
    /// Sets `[trainer].seed`.
    pub fn set_seed(&mut self, seed: u64) {
        self.set_trainer("seed", seed as i64);
    }

    /// Applies the `[trainer]` and `[agent]` tables of a config file over `self`. Unknown
    /// top-level keys are errors; unknown table keys are found by `resolve`.
    pub fn apply_tables(&mut self, file: &Table, source: &str) -> Result<(), RlError> {
        for key in file.keys() {
            if !TOP_KEYS.contains(&key.as_str()) {
                return Err(RlError::config(format!(
                    "{source}: unknown key `{key}` (top-level keys: {})",
                    TOP_KEYS.join(", ")
                )));
            }
        }
        for (key, target) in [("trainer", &mut self.trainer), ("agent", &mut self.agent)] {
            match file.get(key) {
                None => {}
                Some(Value::Table(t)) => merge(target, t),
                Some(_) => {
                    return Err(RlError::config(format!(
                        "{source}: [{key}] must be a table"
                    )));
                }
            }
        }
        match file.get("log") {
            None => {}
            Some(Value::Table(t)) => {
                let mut log = Table::try_from(&self.log).expect("LogOptions serialises");
                merge(&mut log, t);
                self.log = Value::Table(log).try_into().map_err(|e: toml::de::Error| {
                    RlError::config(format!("{source}: [log]: {}", e.message().trim()))
                })?;
            }
            Some(_) => return Err(RlError::config(format!("{source}: [log] must be a table"))),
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
        cfg.resolve()
            .map_err(|e| RlError::config(format!("{source}: {e}")))?;
        Ok(cfg)
    }

    /// Every value in range, and an env the algorithm accepts (action space, delay kind).
    pub fn validate(&self) -> Result<(), RlError> {
        let mut c = self.clone();
        c.resolve()?;
        if c != *self {
            return Err(RlError::config(
                "the configuration is not resolved (call RunConfig::resolve)",
            ));
        }
        let spec = EnvSpec::parse(&self.env)?;
        self.algorithm()?.accepts(&spec)
    }

    /// The run, ready to train (this validates everything the config can get wrong).
    pub fn build(&self) -> Result<Box<dyn Learner>, RlError> {
        self.validate()?;
        let spec = EnvSpec::parse(&self.env)?;
        (self.algorithm()?.build)(&spec, &self.trainer, &self.agent)
    }

    /// The start policy of the env's delay layer, as recorded with a run.
    pub fn start_policy(&self) -> Result<&'static str, RlError> {
        let spec = EnvSpec::parse(&self.env)?;
        Ok(if spec.random_delay.is_some() {
            "monotone random delays: no-op start actions"
        } else {
            match spec.delay.start {
                StartPolicy::RandomPad => "random",
                StartPolicy::NoOpWarmup => "noop",
                StartPolicy::Masked => "masked",
            }
        })
    }

    /// The resolved config as TOML, with the versions that produced it and the protocol
    /// (start policy, firewall) the run's numbers come from.
    pub fn to_toml(&self, firewall: &str) -> String {
        #[derive(Serialize)]
        struct Versions {
            delayrl: &'static str,
            config_format: u32,
        }
        #[derive(Serialize)]
        struct Protocol<'a> {
            start: &'a str,
            firewall: &'a str,
        }
        #[derive(Serialize)]
        struct File<'a> {
            algo: &'a str,
            env: &'a str,
            versions: Versions,
            protocol: Protocol<'a>,
            log: &'a LogOptions,
            trainer: &'a Table,
            agent: &'a Table,
        }
        let body = toml::to_string(&File {
            algo: &self.algo,
            env: &self.env,
            versions: Versions {
                delayrl: env!("CARGO_PKG_VERSION"),
                config_format: CONFIG_FORMAT,
            },
            protocol: Protocol {
                start: self.start_policy().unwrap_or("?"),
                firewall,
            },
            log: &self.log,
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

/// `over` merged into `base` key by key (nested tables merge; a table with a `kind` key
/// replaces the whole value, since it selects another variant).
fn merge(base: &mut Table, over: &Table) {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(Value::Table(b)), Value::Table(o)) if !o.contains_key("kind") => merge(b, o),
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
}

/// What a finished run reports (`summary.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// The algorithm's registry name.
    pub algo: String,
    /// The env spec, delay options included.
    pub env: String,
    /// The configured observation delay Δo (0 without one; action and random delays are not counted).
    pub delay: usize,
    /// The training seed.
    pub seed: u64,
    /// Steps trained, in the loop's unit (`Clock::step`: agent steps online, gradient steps
    /// offline).
    pub steps: u64,
    /// Training episodes completed (0 for offline runs).
    pub episodes: u64,
    /// The mean return of the final evaluation (at `total_steps`).
    pub final_eval_mean: f64,
    /// The optimal expected return, where the env computes one (LQR) and the run has no
    /// delay, for comparison with `final_eval_mean`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optimal_return: Option<f64>,
    /// The final evaluation as D4RL's normalised score, for offline runs whose dataset
    /// records the random and expert returns (§0.3).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub final_normalised_score: Option<f64>,
    /// The median return of the final evaluation.
    pub final_eval_median: f64,
    /// The population standard deviation of the final evaluation's returns.
    pub final_eval_std: f64,
    /// The smallest return of the final evaluation.
    pub final_eval_min: f64,
    /// The largest return of the final evaluation.
    pub final_eval_max: f64,
    /// The highest evaluation mean of the run (the earliest on ties).
    pub best_eval_mean: f64,
    /// The step at which `best_eval_mean` was measured.
    pub best_eval_step: u64,
    /// The number of evaluations run.
    pub evaluations: usize,
    /// Training wall-clock time in seconds, summed over the sessions of a resumed run.
    pub wall_seconds: f64,
    /// `steps` / `wall_seconds`.
    pub steps_per_second: f64,
    /// The delay layer's start policy the numbers come from (`random`, `noop`, `masked`, or
    /// the random-delay layer's no-op starts).
    pub start: String,
    /// The firewall mode the numbers come from: `on`, or the privileged protocol of training.
    pub firewall: String,
    /// The delayrl version (`CARGO_PKG_VERSION`) that wrote the summary.
    pub delayrl_version: String,
    /// The first evaluation step at which a network parameter was NaN or ±∞ (the learner
    /// diverged): from there on no checkpoint is written (one cannot hold them), the run
    /// goes on to its budget, and its numbers are those of the diverged network. None: it
    /// never diverged.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diverged_at: Option<u64>,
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
        #[serde(deserialize_with = "null_as_nan")]
        updates: std::collections::BTreeMap<String, f64>,
    },
}

/// serde_json writes a NaN as `null`: reads it back as NaN, so that a diverged loss does not
/// make its run impossible to resume (the rewritten line is `null` again, the same bytes).
fn null_as_nan<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<std::collections::BTreeMap<String, f64>, D::Error> {
    let m: std::collections::BTreeMap<String, Option<f64>> = Deserialize::deserialize(d)?;
    Ok(m.into_iter()
        .map(|(k, v)| (k, v.unwrap_or(f64::NAN)))
        .collect())
}

impl Record {
    fn step(&self) -> u64 {
        match self {
            Record::Episode { step, .. } => *step,
            Record::Eval { eval, .. } => eval.step,
        }
    }

    /// The record's scalars as TensorBoard tags (the scheme: `crate::tensorboard`).
    fn scalars(&self) -> Vec<(String, f32)> {
        match self {
            Record::Episode { ret, length, .. } => vec![
                ("episode/return".into(), *ret as f32),
                ("episode/length".into(), *length as f32),
            ],
            Record::Eval { eval, updates } => [
                ("mean", eval.mean),
                ("median", eval.median),
                ("std", eval.std),
                ("min", eval.min),
                ("max", eval.max),
            ]
            .iter()
            .map(|(k, v)| (format!("eval/{k}"), *v as f32))
            .chain(
                updates
                    .iter()
                    .map(|(k, v)| (format!("train/{k}"), *v as f32)),
            )
            .collect(),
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

/// Whether `name` is the temporary of an atomic write by process `pid`: `.<file>.tmp<pid>`
/// (`nn::write_atomic`) or `<folder>.tmp<pid>` (`checkpoint::write_dir_atomic`).
fn is_interrupted_write(name: &str) -> bool {
    name.rfind(".tmp").is_some_and(|i| {
        let pid = &name[i + 4..];
        i > 0 && !pid.is_empty() && pid.bytes().all(|b| b.is_ascii_digit())
    })
}

/// Removes, from a run folder about to be resumed, the temporaries of writes that a killed
/// process never renamed into place (a preempted cell leaves `.curve.svg.tmp<pid>` or a
/// half-written `checkpoint.tmp<pid>/`): only the run's own process writes in its folder,
/// and none is running, so they are garbage, and a resumed run's folder ends the same as
/// an uninterrupted one's.
fn remove_interrupted_writes(out: &Path) -> Result<(), RlError> {
    for dir in [
        out.to_path_buf(),
        out.join("checkpoint"),
        out.join("tensorboard"),
    ] {
        let Ok(entries) = fs::read_dir(&dir) else {
            continue;
        };
        for e in entries.filter_map(Result::ok) {
            if !is_interrupted_write(&e.file_name().to_string_lossy()) {
                continue;
            }
            let path = e.path();
            let removed = if path.is_dir() {
                fs::remove_dir_all(&path)
            } else {
                fs::remove_file(&path)
            };
            removed.map_err(|err| RlError::io(&path, err))?;
        }
    }
    Ok(())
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
    execute_with(cfg, out, mode, progress, None)
}

/// `execute`, also advancing `steps` (a progress bar shared by the cells of a grid) by the
/// env steps this run takes.
pub fn execute_with(
    cfg: &RunConfig,
    out: &Path,
    mode: OutMode,
    progress: Progress,
    steps: Option<&indicatif::ProgressBar>,
) -> Result<Summary, RlError> {
    // 1. everything that can fail on bad input, before a single write
    check_out_dir(out, mode, true)?;
    let mut learner = cfg.build()?;
    let files = RunFiles {
        dir: out.to_path_buf(),
    };
    let mut records: Vec<Record> = Vec::new();
    let mut wall_before = 0.0;
    if mode == OutMode::Resume {
        let ck = crate::checkpoint::resolve(&files.path("checkpoint")).expect("checked above");
        learner.restore(&ck)?;
        wall_before = load_json::<RunProgress>(&ck.join("run.json"))?.wall_seconds;
        // the logs may run past the checkpoint (a run killed between checkpoints): keep
        // exactly what the checkpoint has seen
        let at = learner.clock().step;
        let text = fs::read_to_string(files.path("metrics.jsonl")).unwrap_or_default();
        // every record ends with a newline: a last line without one was cut short by the
        // kill (it is past the checkpoint, whose records were flushed before it was saved)
        let complete = &text[..text.rfind('\n').map_or(0, |i| i + 1)];
        for (k, line) in complete.lines().enumerate() {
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
    if mode == OutMode::Resume {
        remove_interrupted_writes(out)?;
    }
    let firewall = learner.firewall();
    nn::write_atomic(
        &files.path("config.toml"),
        cfg.to_toml(&firewall).as_bytes(),
    )?;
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
    // the event file holds exactly the records kept (on resume: regenerated from them)
    let mut events = if cfg.log.tensorboard {
        let history: Vec<(u64, Vec<(String, f32)>)> =
            records.iter().map(|r| (r.step(), r.scalars())).collect();
        Some(crate::tensorboard::EventWriter::open(
            &files.path("tensorboard"),
            &history,
        )?)
    } else {
        None
    };
    let mut episodes: Vec<(u64, f64)> = records
        .iter()
        .filter_map(|r| match r {
            Record::Episode { step, ret, .. } => Some((*step, *ret)),
            _ => None,
        })
        .collect();

    // 3. train
    let title = format!("{} on {}, seed {}", cfg.algo, cfg.env, cfg.seed());
    let total = learner.total_steps();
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
    bar.set_position(learner.clock().step);
    let mut counted = learner.clock().step;
    if let Some(b) = steps {
        b.inc(counted);
    }
    let show_lines = progress == Progress::Bar && bar.is_hidden();
    let start = Instant::now();
    let mut diverged_at: Option<u64> = None;
    learner.run_until(total, &mut |t, ev| {
        match ev {
            Event::Step => {
                // every 64 steps (a loop that takes many steps per event, such as ARS's
                // iterations, updates at every event)
                let now = t.clock().step;
                if now >= counted + 64 {
                    bar.set_position(now);
                    if let Some(b) = steps {
                        b.inc(now - counted);
                    }
                    counted = now;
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
                if let Some(w) = &mut events {
                    w.write(r.step(), r.scalars())?;
                }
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
                if let Some(w) = &mut events {
                    w.write(r.step(), r.scalars())?;
                    w.flush()?;
                }
                // the curves and the checkpoint (loops that evaluate very often thin them)
                if t.checkpoint_due() || eval.step >= total {
                    write_curve_csv(&files.path("curve.csv"), t.evaluations())?;
                    let svg = learning_curve_svg(&title, t.evaluations(), &episodes, total)
                        .map_err(|e| RlError::config(format!("curve.svg: {e}")))?;
                    nn::write_atomic(&files.path("curve.svg"), svg.as_bytes())?;
                    let wall = wall_before + start.elapsed().as_secs_f64();
                    let saved = write_dir_atomic(&files.path("checkpoint"), |dir| {
                        t.save_checkpoint(dir)?;
                        save_json(&RunProgress { wall_seconds: wall }, &dir.join("run.json"))
                    });
                    match saved {
                        // a diverged network cannot be checkpointed: a result, not an error
                        // (a grid of ablations has rows that diverge), so say it and go on
                        Err(RlError::Nn(nn::NnError::NonFinite { name })) => {
                            if diverged_at.is_none() {
                                diverged_at = Some(eval.step);
                                if progress == Progress::Bar {
                                    eprintln!(
                                        "{}: diverged at step {} ({name} is not finite): no more checkpoints; summary.json records it",
                                        cfg.algo, eval.step
                                    );
                                }
                            }
                        }
                        other => other?,
                    }
                }
                let msg = format!("eval {:.1} ± {:.1}", eval.mean, eval.std);
                if show_lines {
                    eprintln!("{} step {}/{total}: {msg}", cfg.algo, eval.step);
                }
                bar.set_message(msg);
            }
        }
        Ok(())
    })?;
    if let Some(w) = &mut events {
        w.flush()?;
    }
    bar.finish();
    if !bar.is_hidden() {
        eprintln!();
    }
    if let Some(b) = steps {
        b.inc(learner.clock().step - counted);
    }
    let wall_seconds = wall_before + start.elapsed().as_secs_f64();

    // 4. the summary
    let evals = learner.evaluations();
    let last = evals.last().expect("the last step always evaluates");
    let best = evals
        .iter()
        .max_by(|a, b| a.mean.total_cmp(&b.mean).then(b.step.cmp(&a.step)))
        .expect("non-empty");
    let summary = Summary {
        algo: cfg.algo.clone(),
        env: cfg.env.clone(),
        delay: cfg.delay()?,
        seed: cfg.seed(),
        steps: learner.clock().step,
        episodes: learner.clock().episode,
        final_eval_mean: last.mean,
        optimal_return: {
            let spec = EnvSpec::parse(&cfg.env)?;
            let undelayed = spec.delay.total() == 0 && spec.random_delay.is_none();
            if undelayed {
                spec.build_env()?.optimal_return()
            } else {
                None
            }
        },
        final_normalised_score: learner.normalised_score(last.mean),
        final_eval_median: last.median,
        final_eval_std: last.std,
        final_eval_min: last.min,
        final_eval_max: last.max,
        best_eval_mean: best.mean,
        best_eval_step: best.step,
        evaluations: evals.len(),
        wall_seconds,
        steps_per_second: learner.clock().step as f64 / wall_seconds.max(1e-9),
        start: cfg.start_policy()?.to_string(),
        firewall,
        delayrl_version: env!("CARGO_PKG_VERSION").into(),
        diverged_at,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_nan_update_metric_survives_the_metrics_round_trip() {
        let record = Record::Eval {
            eval: Evaluation::of(10, vec![-1.0, -2.0]),
            updates: [("loss".to_string(), f64::NAN), ("q".to_string(), 1.5)].into(),
        };
        let line = serde_json::to_string(&record).unwrap();
        assert!(line.contains(r#""loss":null"#), "{line}");
        let back: Record = serde_json::from_str(&line).unwrap();
        let Record::Eval { updates, .. } = &back else {
            panic!("not an evaluation")
        };
        assert!(updates["loss"].is_nan() && updates["q"] == 1.5);
        assert_eq!(serde_json::to_string(&back).unwrap(), line);
    }
}
