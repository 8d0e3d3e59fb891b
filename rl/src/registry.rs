//! The algorithm registry: every algorithm registers one [`Algorithm`] value (its name, the
//! paper it implements, what it accepts, its config types and how to build it), and
//! `delayrl list`, config parsing, validation and `train` all read this one table. Adding
//! an algorithm is its module plus one line in [`ALGORITHMS`] (and, if it has tuned
//! settings, TOML files under `rl/presets/<name>/`). An algorithm written outside this crate
//! is added at run time with [`register`]; from then on [`algorithm`], [`algorithms`],
//! `train --algo` ([`crate::cli::run`]), reproduction cells and `delayrl list` find it as
//! they find the built-in ones (the `new_algorithm` example).
//!
//! Presets are data: `rl/presets/<algo>/default.toml` holds the algorithm's run settings,
//! `rl/presets/<algo>/<env>.toml` those tuned for one env (by its base name), each with its
//! rationale as comments. A run's configuration is layered: the config types' defaults (the
//! papers' reference values) < `default.toml` < `<env>.toml` < a `--config` file < flags.

use envs::{EnvSpec, Space, StochasticDelay};
use serde::Serialize;
use serde::de::DeserializeOwned;
use toml::{Table, Value};

use crate::RlError;
use crate::learner::Learner;
use crate::trainer::{OffPolicyConfig, OffPolicyLearnerBox, Trainer, agent_dims};

/// Which action spaces an algorithm takes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Actions {
    /// Discrete action spaces only.
    Discrete,
    /// Box (continuous) action spaces only.
    Continuous,
    /// Either kind of action space.
    Any,
}

/// The delay settings an env spec can have.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DelayKind {
    /// No delay at all.
    Undelayed,
    /// Constant observation and/or action delays.
    Constant,
    /// i.i.d. staleness U(1, k) (`stochastic=iid`).
    Iid,
    /// Random delays with monotone arrival (`stochastic=monotone`, rlrd).
    Monotone,
}

impl DelayKind {
    /// The delay kind of `spec`.
    pub fn of(spec: &EnvSpec) -> DelayKind {
        if spec.random_delay.is_some() {
            DelayKind::Monotone
        } else if spec.delay.stochastic == StochasticDelay::IidStaleness {
            DelayKind::Iid
        } else if spec.delay.total() > 0 {
            DelayKind::Constant
        } else {
            DelayKind::Undelayed
        }
    }
    /// The name `delayrl list` shows (`undelayed`, `constant`, `iid`, `monotone`).
    pub fn name(self) -> &'static str {
        match self {
            DelayKind::Undelayed => "undelayed",
            DelayKind::Constant => "constant",
            DelayKind::Iid => "iid",
            DelayKind::Monotone => "monotone",
        }
    }
}

/// Every delay kind.
pub const ALL_DELAYS: &[DelayKind] = &[
    DelayKind::Undelayed,
    DelayKind::Constant,
    DelayKind::Iid,
    DelayKind::Monotone,
];
/// Every kind of delay, but some delay (the methods that correct for one).
pub const DELAYED: &[DelayKind] = &[DelayKind::Constant, DelayKind::Iid, DelayKind::Monotone];
/// Constant delays and i.i.d. staleness (at its bound), but some delay.
pub const CONSTANT_DELAYED: &[DelayKind] = &[DelayKind::Constant, DelayKind::Iid];
/// Constant delays and i.i.d. staleness (at its bound), the augmented-state family.
pub const CONSTANT_DELAYS: &[DelayKind] =
    &[DelayKind::Undelayed, DelayKind::Constant, DelayKind::Iid];

/// The typed round trip of an algorithm's (`[trainer]`, `[agent]`) tables.
pub type ResolveFn = fn(&Table, &Table) -> Result<(Table, Table), RlError>;
/// Builds a run from an env and resolved (`[trainer]`, `[agent]`) tables.
pub type BuildFn = fn(&EnvSpec, &Table, &Table) -> Result<Box<dyn Learner>, RlError>;

/// A registered algorithm.
pub struct Algorithm {
    /// The name `--algo` and config files use (e.g. `dqn`, `ad-sac`).
    pub name: &'static str,
    /// The paper it implements (authors, year, title) and the spec section.
    pub paper: &'static str,
    /// One line for `delayrl list`.
    pub summary: &'static str,
    /// The action spaces it accepts.
    pub actions: Actions,
    /// The delay kinds it accepts.
    pub delays: &'static [DelayKind],
    /// Envs it is restricted to (empty: any env of the right action space).
    pub envs: &'static [&'static str],
    /// The typed round trip of its tables: fills defaults, rejects unknown keys and values
    /// out of range, and returns the canonical tables.
    pub resolve: ResolveFn,
    /// Builds the run for resolved tables.
    pub build: BuildFn,
}

/// Every algorithm delayrl has (see the module docs for how to add one).
pub static ALGORITHMS: &[&Algorithm] = &[
    &crate::algorithms::dqn::DQN,
    &crate::algorithms::dqn::DDQN,
    &crate::algorithms::dqn::A_DQN,
    &crate::algorithms::sac::SAC,
    &crate::algorithms::sac::A_SAC,
    &crate::algorithms::bpql::BPQL,
    &crate::algorithms::ad_dqn::AD_DQN,
    &crate::algorithms::ad_sac::AD_SAC,
    &crate::algorithms::dcac::DCAC,
    &crate::algorithms::dida::DIDA,
    &crate::algorithms::belief_sac::DFBT_SAC,
    &crate::algorithms::belief_sac::D_SAC,
    &crate::algorithms::vdpo::VDPO,
    &crate::algorithms::ad_ql::AD_QL,
    &crate::algorithms::ad_ql::A_QL,
    &crate::algorithms::ars::ARS,
    &crate::algorithms::morimoto_mbrl::MORIMOTO_MBRL,
    &crate::algorithms::sunrise_sac::SUNRISE_SAC,
    &crate::algorithms::sunrise_sac::SUNRISE_A_SAC,
    &crate::algorithms::sunrise_sac::SUNRISE_BPQL,
    &crate::algorithms::sunrise_dqn::SUNRISE_DQN,
    &crate::algorithms::sunrise_dqn::SUNRISE_DDQN,
    &crate::algorithms::sunrise_dqn::SUNRISE_A_DQN,
    &crate::algorithms::bc::BC,
    &crate::algorithms::bc::AUG_BC,
    &crate::algorithms::bc::BELIEF_BC,
    &crate::algorithms::cql::CQL,
    &crate::algorithms::cql::AUG_CQL,
    &crate::algorithms::cql::BELIEF_CQL,
    &crate::algorithms::iql::IQL,
    &crate::algorithms::iql::AUG_IQL,
    &crate::algorithms::iql::BELIEF_IQL,
    &crate::algorithms::dtcorl::DTCORL,
    &crate::algorithms::tedrake_ac::TEDRAKE_AC,
];

/// The algorithms registered at run time by [`register`], after the built-in [`ALGORITHMS`].
static REGISTERED: std::sync::RwLock<Vec<&'static Algorithm>> = std::sync::RwLock::new(Vec::new());

/// Adds an algorithm written outside this crate to the registry of this process, so that
/// `train --algo NAME` and everything else that looks algorithms up finds it. Its name must
/// be new; it takes no presets from `rl/presets/` (its config types' defaults are its
/// settings, `--config` files layer on them as for any algorithm).
pub fn register(algorithm: &'static Algorithm) -> Result<(), RlError> {
    let name = algorithm.name;
    let valid = !name.is_empty()
        && name
            .chars()
            .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '-' || c == '_');
    if !valid {
        return Err(RlError::config(format!(
            "register: algorithm name `{name}` must be lowercase letters, digits, - and _"
        )));
    }
    let mut registered = REGISTERED.write().unwrap_or_else(|e| e.into_inner());
    if ALGORITHMS
        .iter()
        .chain(registered.iter())
        .any(|a| a.name == name)
    {
        return Err(RlError::config(format!(
            "register: an algorithm named `{name}` is already registered"
        )));
    }
    registered.push(algorithm);
    Ok(())
}

/// Presets added at run time by [`register_preset`]: (algorithm, env base name or
/// "default", TOML text).
type PresetEntry = (&'static str, &'static str, &'static str);
static REGISTERED_PRESETS: std::sync::RwLock<Vec<PresetEntry>> = std::sync::RwLock::new(Vec::new());

/// Adds a preset for an algorithm of one's own, as a `rl/presets/<algo>/<env>.toml` file
/// would: `env` is an env's base name (`pendulum`) or `"default"`, `toml` its `[trainer]` /
/// `[agent]` tables. Layered as the built-in presets are (defaults < `default` < the env's);
/// checked when a run uses it.
pub fn register_preset(
    algo: &'static str,
    env: &'static str,
    toml: &'static str,
) -> Result<(), RlError> {
    let mut presets = REGISTERED_PRESETS
        .write()
        .unwrap_or_else(|e| e.into_inner());
    if PRESETS
        .iter()
        .chain(presets.iter())
        .any(|(a, e, _)| *a == algo && *e == env)
    {
        return Err(RlError::config(format!(
            "register_preset: {algo} already has a `{env}` preset"
        )));
    }
    presets.push((algo, env, toml));
    Ok(())
}

/// Every algorithm: the built-in [`ALGORITHMS`], then those added by [`register`] in the
/// order they were added.
pub fn algorithms() -> Vec<&'static Algorithm> {
    let registered = REGISTERED.read().unwrap_or_else(|e| e.into_inner());
    ALGORITHMS
        .iter()
        .copied()
        .chain(registered.iter().copied())
        .collect()
}

/// The algorithms that learn from a dataset (their `[trainer]` is the offline loop's).
pub fn offline_algorithms() -> Vec<&'static str> {
    algorithms()
        .into_iter()
        .filter(|a| {
            (a.resolve)(&Table::new(), &Table::new())
                .is_ok_and(|(trainer, _)| trainer.contains_key("dataset"))
        })
        .map(|a| a.name)
        .collect()
}

/// The registered algorithm `name`, or an error listing them.
pub fn algorithm(name: &str) -> Result<&'static Algorithm, RlError> {
    let all = algorithms();
    all.iter().copied().find(|a| a.name == name).ok_or_else(|| {
        let names: Vec<&str> = all.iter().map(|a| a.name).collect();
        RlError::config(format!(
            "unknown algorithm `{name}` (known: {})",
            names.join(", ")
        ))
    })
}

impl Algorithm {
    /// Checks that `spec` is an env this algorithm takes.
    pub fn accepts(&self, spec: &EnvSpec) -> Result<(), RlError> {
        if !self.envs.is_empty() && !self.envs.contains(&spec.name.as_str()) {
            return Err(RlError::config(format!(
                "{} runs on {} only, not on {}",
                self.name,
                self.envs.join(", "),
                spec.name
            )));
        }
        let kind = DelayKind::of(spec);
        if !self.delays.contains(&kind) {
            let ok: Vec<&str> = self.delays.iter().map(|d| d.name()).collect();
            return Err(RlError::config(format!(
                "{} does not take {} delays (it takes: {})",
                self.name,
                kind.name(),
                ok.join(", ")
            )));
        }
        let space = spec.build_env()?.action_space();
        match (self.actions, &space) {
            (Actions::Discrete, Space::Box { .. }) => Err(RlError::config(format!(
                "{} needs a discrete action space; {} has a continuous one",
                self.name, spec.name
            ))),
            (Actions::Continuous, Space::Discrete(_)) => Err(RlError::config(format!(
                "{} needs a continuous (box) action space; {} has discrete actions",
                self.name, spec.name
            ))),
            _ => Ok(()),
        }
    }
    /// What `delayrl list` shows of what it accepts.
    pub fn accepts_text(&self) -> String {
        let actions = match self.actions {
            Actions::Discrete => "discrete actions",
            Actions::Continuous => "continuous actions",
            Actions::Any => "any action space",
        };
        let delays: Vec<&str> = self.delays.iter().map(|d| d.name()).collect();
        let envs = if self.envs.is_empty() {
            String::new()
        } else {
            format!("; envs: {}", self.envs.join(", "))
        };
        format!("{actions}; delays: {}{envs}", delays.join(", "))
    }
}

/// `table` read as `T` (unknown keys and wrong types are errors naming the key), or the
/// message prefixed with `at`.
pub fn typed<T: DeserializeOwned>(table: &Table, at: &str) -> Result<T, RlError> {
    Value::Table(table.clone())
        .try_into()
        .map_err(|e: toml::de::Error| RlError::config(format!("{at}: {}", e.message().trim())))
}

/// `value` as a TOML table.
pub fn table_of<T: Serialize>(value: &T) -> Table {
    match Value::try_from(value).expect("configs serialise to TOML") {
        Value::Table(t) => t,
        _ => unreachable!("configs are structs"),
    }
}

/// A config that can check its values.
pub trait Validate {
    /// Every value in range, or an [`RlError::Config`] naming the first that is not by its
    /// config key.
    fn validate(&self) -> Result<(), RlError>;
}

impl Validate for OffPolicyConfig {
    fn validate(&self) -> Result<(), RlError> {
        OffPolicyConfig::validate(self)
    }
}

/// The typed round trip of a (trainer, agent) config pair.
pub fn resolve_typed<L, A>(trainer: &Table, agent: &Table) -> Result<(Table, Table), RlError>
where
    L: DeserializeOwned + Serialize + Validate,
    A: DeserializeOwned + Serialize + Validate,
{
    let l: L = typed(trainer, "[trainer]")?;
    l.validate()?;
    let a: A = typed(agent, "[agent]")?;
    a.validate()?;
    Ok((table_of(&l), table_of(&a)))
}

/// An ensemble version's `[agent]` table split into its base method's table and the
/// ensemble's settings (the `[agent.ensemble]` sub-table; defaults when absent).
pub fn split_ensemble<E: DeserializeOwned>(agent: &Table) -> Result<(Table, E), RlError> {
    let mut base = agent.clone();
    let ensemble = match base.remove("ensemble") {
        None => Table::new(),
        Some(Value::Table(t)) => t,
        Some(_) => {
            return Err(RlError::config(
                "[agent.ensemble] must be a table (members, bootstrap, ...)",
            ));
        }
    };
    Ok((base, typed(&ensemble, "[agent.ensemble]")?))
}

/// The typed round trip of an ensemble version (`--ensemble sunrise`): the base method's
/// `[agent]` keys as the base types them, plus its `[agent.ensemble]` sub-table.
pub fn resolve_ensemble<L, A, E>(trainer: &Table, agent: &Table) -> Result<(Table, Table), RlError>
where
    L: DeserializeOwned + Serialize + Validate,
    A: DeserializeOwned + Serialize + Validate,
    E: DeserializeOwned + Serialize + Validate,
{
    let (base, ensemble) = split_ensemble::<E>(agent)?;
    ensemble.validate()?;
    let (trainer, mut agent) = resolve_typed::<L, A>(trainer, &base)?;
    agent.insert("ensemble".into(), Value::Table(table_of(&ensemble)));
    Ok((trainer, agent))
}

/// The ensemble versions: `--ensemble KIND` turns `--algo BASE` into `KIND-BASE`, which
/// starts from its base's presets (rl/presets/BASE/) and then its own.
pub const ENSEMBLES: &[&str] = &["sunrise"];

/// The registered `KIND-BASE` for `--ensemble KIND --algo BASE`, or why there is none.
pub fn ensemble_of(kind: &str, base: &str) -> Result<&'static Algorithm, RlError> {
    if !ENSEMBLES.contains(&kind) {
        return Err(RlError::config(format!(
            "--ensemble {kind}: unknown ensemble (known: {})",
            ENSEMBLES.join(", ")
        )));
    }
    let name = format!("{kind}-{base}");
    let all = algorithms();
    all.iter().copied().find(|a| a.name == name).ok_or_else(|| {
        let bases: Vec<&str> = all
            .iter()
            .filter_map(|a| a.name.strip_prefix(kind)?.strip_prefix('-'))
            .collect();
        RlError::config(format!(
            "--ensemble {kind}: {base} has no {kind} version (those that have one: {})",
            bases.join(", ")
        ))
    })
}

/// The method whose presets an algorithm starts from: an ensemble version's base
/// (`sunrise-bpql` -> `bpql`) or an offline learner's input variant's (`aug-cql`,
/// `belief-cql` -> `cql`).
pub fn preset_base(name: &str) -> Option<&'static Algorithm> {
    ensemble_base(name).or_else(|| {
        let base = ["aug-", "belief-"]
            .iter()
            .find_map(|p| name.strip_prefix(p))?;
        algorithms().into_iter().find(|a| a.name == base)
    })
}

/// The base method of an ensemble version (`sunrise-bpql` -> `bpql`), if `name` is one.
pub fn ensemble_base(name: &str) -> Option<&'static Algorithm> {
    let base = ENSEMBLES
        .iter()
        .find_map(|kind| name.strip_prefix(kind)?.strip_prefix('-'))?;
    algorithms().into_iter().find(|a| a.name == base)
}

/// Builds the off-policy loop around the learner `make` builds for the env's dimensions.
pub fn off_policy<A, F>(
    spec: &EnvSpec,
    trainer: &Table,
    agent: &Table,
    make: F,
) -> Result<Box<dyn Learner>, RlError>
where
    A: DeserializeOwned,
    F: FnOnce(&crate::trainer::EnvDims, A, u64) -> Result<OffPolicyLearnerBox, RlError>,
{
    let cfg: OffPolicyConfig = typed(trainer, "[trainer]")?;
    let a: A = typed(agent, "[agent]")?;
    let dims = agent_dims(spec)?;
    let learner = make(&dims, a, cfg.seed)?;
    Ok(Box::new(Trainer::new(spec, learner, &cfg)?))
}

/// The TOML presets under `rl/presets/`, embedded at build time: (algorithm, env base name
/// or "default", file text).
pub fn presets() -> &'static [(&'static str, &'static str, &'static str)] {
    PRESETS
}

include!(concat!(env!("OUT_DIR"), "/presets.rs"));

/// The preset text of `algo` for `env` ("default" for the algorithm's own), if any.
pub fn preset_text(algo: &str, env: &str) -> Option<&'static str> {
    let registered = REGISTERED_PRESETS.read().unwrap_or_else(|e| e.into_inner());
    PRESETS
        .iter()
        .chain(registered.iter())
        .find(|(a, e, _)| *a == algo && *e == env)
        .map(|(_, _, t)| *t)
}
