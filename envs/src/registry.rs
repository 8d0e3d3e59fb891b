//! Environments by name, with options written `name:key=value,…` everywhere in the CLI
//! (e.g. `acrobot:variant=nips`, `pendulum:delay=5`, `lqr:system=random,n=6`). Every env
//! accepts the delay options `delay` (observation delay), `action_delay` and
//! `start=random|noop|masked`, and the generic `random_action=p` and `stack=k` (observe the
//! last k observations); an unknown name or option, or a bad value, is a clear error.

use crate::acrobot::{Acrobot, AcrobotConfig, AcrobotVariant};
use crate::classic::cartpole::{CartPole, CartPoleConfig, Integrator};
use crate::classic::pendulum::{Pendulum, PendulumConfig};
use crate::compass_gait::{CompassGait, CompassGaitConfig, CompassGaitReturnMap, ReturnMapConfig};
use crate::core::Action;
use crate::core::{Env, EnvError};
use crate::delay::{
    AgentView, DelayConfig, DelayedEnv, RandomDelayConfig, RandomDelayEnv, StartPolicy,
    StochasticDelay,
};
use crate::industrial_benchmark::{IbActions, IbConfig, IbReward, IndustrialBenchmark};
use crate::lqr::{Lqr, LqrConfig};
use crate::morimoto::{Links, MorimotoBiped, MorimotoConfig};
use crate::walkers::{Walker, WalkerKind};

/// One documented option of an env.
#[derive(Clone, Debug)]
pub struct EnvOption {
    /// The option's key in `name:key=value`.
    pub key: &'static str,
    /// The value used when the option is absent, as written in a spec.
    pub default: &'static str,
    /// One-line description, printed by the CLI's list of environments.
    pub doc: &'static str,
}

/// A registered environment.
#[derive(Clone, Debug)]
pub struct EnvInfo {
    /// The registry name used in specs, e.g. `acrobot`.
    pub name: &'static str,
    /// One-line description of the environment.
    pub summary: &'static str,
    /// The env's own options (the delay options of [`delay_options`] come on top).
    pub options: Vec<EnvOption>,
}

const fn opt(key: &'static str, default: &'static str, doc: &'static str) -> EnvOption {
    EnvOption { key, default, doc }
}

/// The delay options every env takes.
pub fn delay_options() -> Vec<EnvOption> {
    vec![
        opt("delay", "0", "observation delay Δo in steps"),
        opt("action_delay", "0", "action delay Δa in steps"),
        opt(
            "start",
            "random",
            "episode start: random (pad with random actions) | noop (no-op warm-up) | masked",
        ),
        opt(
            "stochastic",
            "none",
            "none | iid (delay ~ U(1, delay) each step) | monotone (rlrd random delays: obs_min, obs_sup, act_min, act_sup)",
        ),
        opt(
            "random_action",
            "0",
            "with this probability the env executes a uniform random action instead (AD-RL's stochastic MDPs)",
        ),
        opt(
            "stack",
            "1",
            "stack the last k observations, oldest first; resets pad with the first observation",
        ),
    ]
}

/// The Morimoto bipeds' options.
fn biped_options() -> Vec<EnvOption> {
    vec![
        opt(
            "extended",
            "false",
            "observe hip height/rate, pitch/rate and ω̂ too",
        ),
        opt("max_steps", "200", "time limit (decisions)"),
        opt(
            "slope_deg",
            "0",
            "downhill slope towards +x in degrees, in (-30, 30) (gravity tilted in the planar core)",
        ),
        opt(
            "adapt",
            "true",
            "adapt the walking frequency ω̂ at every touchdown; false keeps its initial π/0.3 rad/s",
        ),
    ]
}

/// Builds an env registered with [`register_env`] from its parsed spec (read its options
/// with [`EnvSpec::option`]; the delay options are the delay layer's and never reach it).
pub type EnvBuilder = fn(&EnvSpec) -> Result<Box<dyn Env>, EnvError>;

/// Envs registered at run time, after the built-in ones.
static REGISTERED: std::sync::RwLock<Vec<(EnvInfo, EnvBuilder)>> =
    std::sync::RwLock::new(Vec::new());

/// Adds an env written outside this crate to this process's catalogue: from then on
/// `EnvSpec::parse("name:key=value,…")` accepts it with its documented options and every
/// delay option, `build_env` / `build_agent_env` build it (behind the delay layer), and
/// `delayrl list` shows it. The name must be new.
pub fn register_env(info: EnvInfo, build: EnvBuilder) -> Result<(), EnvError> {
    let mut registered = REGISTERED.write().unwrap_or_else(|e| e.into_inner());
    if builtin_catalogue()
        .iter()
        .chain(registered.iter().map(|(i, _)| i))
        .any(|i| i.name == info.name)
    {
        return Err(config_error(
            info.name,
            "register_env: an environment of that name is already registered".into(),
        ));
    }
    registered.push((info, build));
    Ok(())
}

/// Every registered environment with its options: the built-in ones, then those added by
/// [`register_env`].
pub fn catalogue() -> Vec<EnvInfo> {
    let registered = REGISTERED.read().unwrap_or_else(|e| e.into_inner());
    let mut all = builtin_catalogue();
    all.extend(registered.iter().map(|(info, _)| info.clone()));
    all
}

/// The environments this crate has.
fn builtin_catalogue() -> Vec<EnvInfo> {
    vec![
        EnvInfo {
            name: "acrobot",
            summary: "Acrobot-v1 (Gymnasium-exact): swing a two-link arm up, 3 torques, 500 steps",
            options: vec![
                opt("variant", "book", "equations: book | nips"),
                opt(
                    "torque_noise",
                    "0",
                    "uniform torque noise ±value per step (stochastic Acrobot)",
                ),
                opt("max_steps", "500", "time limit"),
            ],
        },
        EnvInfo {
            name: "acrobot-nips",
            summary: "Acrobot-v1 with the NIPS-paper equations (same as acrobot:variant=nips)",
            options: vec![
                opt("torque_noise", "0", "uniform torque noise ±value per step"),
                opt("max_steps", "500", "time limit"),
            ],
        },
        EnvInfo {
            name: "cartpole",
            summary: "CartPole-v1 (Gymnasium-exact): balance a pole, 2 pushes, 500 steps",
            options: vec![
                opt("integrator", "euler", "euler | semi-implicit"),
                opt(
                    "sutton_barto",
                    "false",
                    "reward 0 per step and −1 on failure instead of +1 per step",
                ),
                opt("max_steps", "500", "time limit"),
            ],
        },
        EnvInfo {
            name: "pendulum",
            summary: "Pendulum-v1 (Gymnasium-exact): swing up a pendulum, torque in [−2, 2] (clipped), 200 steps",
            options: vec![
                opt("g", "10.0", "gravity"),
                opt("max_steps", "200", "time limit"),
            ],
        },
        EnvInfo {
            name: "hopper",
            summary: "Hopper-v4 on the planar simulator (MuJoCo's model and contacts): hop forward, 3 torques, 1000 steps",
            options: vec![opt("max_steps", "1000", "time limit")],
        },
        EnvInfo {
            name: "walker2d",
            summary: "Walker2d-v4 on the planar simulator: walk forward, 6 torques, 1000 steps",
            options: vec![opt("max_steps", "1000", "time limit")],
        },
        EnvInfo {
            name: "halfcheetah",
            summary: "HalfCheetah-v4 on the planar simulator: run forward, 6 torques, 1000 steps, never terminates",
            options: vec![opt("max_steps", "1000", "time limit")],
        },
        EnvInfo {
            name: "compass-gait",
            summary: "compass-gait walker on a slope (closed form): hip torque in [−5, 5] (clipped) every 10 ms, 1000 steps",
            options: vec![
                opt("slope_deg", "3", "slope angle in degrees"),
                opt("max_steps", "1000", "time limit"),
            ],
        },
        EnvInfo {
            name: "compass-gait-map",
            summary: "compass gait's return map (Tedrake-style): one step per footstep, torque in [−2, 2] held for the step, 100 steps",
            options: vec![
                opt(
                    "slope_deg",
                    "3",
                    "nominal slope in degrees (its passive gait is the target)",
                ),
                opt(
                    "slope_noise_deg",
                    "1",
                    "each step's slope is nominal ± U(value)",
                ),
                opt("max_steps", "100", "time limit"),
            ],
        },
        EnvInfo {
            name: "morimoto3",
            summary: "Morimoto et al.'s three-link biped: choose the foot placement in [0, 0.6] rad at each Poincaré section, 200 decisions",
            options: biped_options(),
        },
        EnvInfo {
            name: "morimoto5",
            summary: "Morimoto et al.'s five-link biped (knees): foot placement at each Poincaré section, 200 decisions",
            options: biped_options(),
        },
        EnvInfo {
            name: "ib",
            summary: "Industrial Benchmark (reference-exact): 3 steering deltas or 27 actions, reward −(c + 3f), 1000 steps",
            options: vec![
                opt("setpoint", "50", "load p in [0, 100]"),
                opt(
                    "actions",
                    "continuous",
                    "continuous (3 deltas in [−1, 1], clipped) | discrete (27)",
                ),
                opt(
                    "reward",
                    "classic",
                    "classic −(c + 3f) | delta (change of the classic reward)",
                ),
                opt(
                    "stationary",
                    "true",
                    "false: the variable setpoint random walk",
                ),
                opt("max_steps", "1000", "time limit"),
            ],
        },
        EnvInfo {
            name: "adrl-toy",
            summary: "the AD-RL paper's tabular toy MDP: 2 actions, 100 steps; deterministic (reward 1 iff the last action is A) or stochastic (2 states)",
            options: vec![
                opt("kind", "deterministic", "deterministic | stochastic"),
                opt(
                    "p",
                    "0.1",
                    "stochastic kind: the probability of staying (matching action) or switching",
                ),
            ],
        },
        EnvInfo {
            name: "lqr",
            summary: "linear-quadratic regulator (ARS paper), with its Riccati optimum",
            options: vec![
                opt(
                    "system",
                    "dean",
                    "dean (the ARS paper's 3-state system) | random",
                ),
                opt("n", "4", "states of a random system"),
                opt("m", "2", "inputs of a random system"),
                opt("rho", "1.2", "spectral radius of a random system's A"),
                opt("seed", "0", "seed of a random system"),
                opt("noise", "1.0", "noise std"),
                opt("horizon", "300", "episode length"),
            ],
        },
    ]
}

/// A parsed `name:key=value,…`.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvSpec {
    /// The registry name, e.g. `pendulum`.
    pub name: String,
    /// The env's own options in the order written, not yet validated (a repeated key: the last
    /// one wins when the env is built).
    pub options: Vec<(String, String)>,
    /// The constant / i.i.d. delay layer's configuration from `delay`, `action_delay`, `start` and
    /// `stochastic` (all zero by default: a pass-through).
    pub delay: DelayConfig,
    /// `stochastic=monotone`: rlrd-style random delays instead of `delay`.
    pub random_delay: Option<RandomDelayConfig>,
    /// `random_action=p`: the env executes a uniform random action with probability p.
    pub random_action: f64,
    /// `stack=k`: the env observes its last k observations, oldest first, a reset padding the
    /// stack with the reset observation ([`FrameStack`](crate::stack::FrameStack)); 1 (the
    /// default) observes the env as it is.
    pub stack: usize,
}

fn config_error(spec: &str, msg: String) -> EnvError {
    EnvError::InvalidConfig {
        env: spec.to_string(),
        message: msg,
    }
}

impl EnvSpec {
    /// Parses `name:key=value,…`. Errors on an unknown name or option, an option without `=`, a
    /// malformed delay option, or `stochastic=monotone` combined with `delay`/`action_delay`; the
    /// env's own option values are checked only when it is built.
    pub fn parse(spec: &str) -> Result<Self, EnvError> {
        let (name, rest) = spec.split_once(':').unwrap_or((spec, ""));
        let info = catalogue()
            .into_iter()
            .find(|i| i.name == name)
            .ok_or_else(|| {
                let names: Vec<&str> = catalogue().iter().map(|i| i.name).collect();
                config_error(
                    spec,
                    format!("unknown environment `{name}` (known: {})", names.join(", ")),
                )
            })?;
        let mut options = Vec::new();
        let mut delay = DelayConfig::observation(0);
        let mut monotone = false;
        let mut random_action = 0.0;
        let mut stack = 1;
        let mut ranges = [0usize, 2, 0, 2];
        for kv in rest.split(',').filter(|s| !s.is_empty()) {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| config_error(spec, format!("option `{kv}` is not key=value")))?;
            let parse_usize = |v: &str| {
                v.parse::<usize>().map_err(|_| {
                    config_error(spec, format!("option {k}: `{v}` is not a whole number"))
                })
            };
            match k {
                "delay" => delay.obs_delay = parse_usize(v)?,
                "action_delay" => delay.action_delay = parse_usize(v)?,
                "stochastic" => {
                    delay.stochastic = match v {
                        "none" => StochasticDelay::None,
                        "iid" => StochasticDelay::IidStaleness,
                        "monotone" => {
                            monotone = true;
                            StochasticDelay::None
                        }
                        _ => {
                            return Err(config_error(
                                spec,
                                format!("option stochastic: `{v}` is not none, iid or monotone"),
                            ));
                        }
                    }
                }
                "random_action" => {
                    random_action = v
                        .parse::<f64>()
                        .ok()
                        .filter(|p| (0.0..=1.0).contains(p))
                        .ok_or_else(|| {
                            config_error(
                                spec,
                                format!(
                                    "option random_action: `{v}` is not a probability in [0, 1]"
                                ),
                            )
                        })?
                }
                "stack" => {
                    stack = v.parse::<usize>().ok().filter(|&k| k >= 1).ok_or_else(|| {
                        config_error(
                            spec,
                            format!("option stack: `{v}` is not a whole number >= 1"),
                        )
                    })?
                }
                "obs_min" => ranges[0] = parse_usize(v)?,
                "obs_sup" => ranges[1] = parse_usize(v)?,
                "act_min" => ranges[2] = parse_usize(v)?,
                "act_sup" => ranges[3] = parse_usize(v)?,
                "start" => {
                    delay.start = match v {
                        "random" => StartPolicy::RandomPad,
                        "noop" => StartPolicy::NoOpWarmup,
                        "masked" => StartPolicy::Masked,
                        _ => {
                            return Err(config_error(
                                spec,
                                format!("option start: `{v}` is not random, noop or masked"),
                            ));
                        }
                    }
                }
                _ if info.options.iter().any(|o| o.key == k) => {
                    options.push((k.to_string(), v.to_string()))
                }
                _ => {
                    let keys: Vec<&str> = info
                        .options
                        .iter()
                        .map(|o| o.key)
                        .chain([
                            "delay",
                            "action_delay",
                            "start",
                            "stochastic",
                            "obs_min",
                            "obs_sup",
                            "act_min",
                            "act_sup",
                            "random_action",
                            "stack",
                        ])
                        .collect();
                    return Err(config_error(
                        spec,
                        format!(
                            "unknown option `{k}` for {name} (options: {})",
                            keys.join(", ")
                        ),
                    ));
                }
            }
        }
        let random_delay = monotone.then_some(RandomDelayConfig {
            obs_range: (ranges[0], ranges[1]),
            act_range: (ranges[2], ranges[3]),
        });
        if random_delay.is_some() && (delay.obs_delay > 0 || delay.action_delay > 0) {
            return Err(config_error(
                spec,
                "stochastic=monotone takes obs_min/obs_sup/act_min/act_sup, not delay/action_delay"
                    .into(),
            ));
        }
        Ok(EnvSpec {
            name: name.to_string(),
            options,
            delay,
            random_delay,
            random_action,
            stack,
        })
    }

    /// The value of option `key` parsed as `T` (the last one given wins), or `default` when
    /// the spec does not set it; an unparsable value is an error naming the option.
    pub fn option<T: std::str::FromStr>(&self, key: &str, default: T) -> Result<T, EnvError> {
        self.get(key, default)
    }

    fn get<T: std::str::FromStr>(&self, key: &str, default: T) -> Result<T, EnvError> {
        match self.options.iter().rev().find(|(k, _)| k == key) {
            None => Ok(default),
            Some((_, v)) => v
                .parse()
                .map_err(|_| config_error(&self.name, format!("option {key}: cannot parse `{v}`"))),
        }
    }

    /// The undelayed env: the plain env, wrapped with its random-action noise (if any), then
    /// with the observation stack (if `stack` > 1). The delay layers wrap this result, so a
    /// delayed agent sees a stack of delayed observations.
    pub fn build_env(&self) -> Result<Box<dyn Env>, EnvError> {
        let mut env = self.build_plain_env()?;
        if self.random_action > 0.0 {
            env = Box::new(crate::random_actions::RandomActions::new(
                env,
                self.random_action,
            )?);
        }
        if self.stack > 1 {
            env = Box::new(crate::stack::FrameStack::new(env, self.stack)?);
        }
        Ok(env)
    }

    fn build_plain_env(&self) -> Result<Box<dyn Env>, EnvError> {
        let limit =
            |d: usize| -> Result<Option<usize>, EnvError> { Ok(Some(self.get("max_steps", d)?)) };
        Ok(match self.name.as_str() {
            "acrobot" | "acrobot-nips" => {
                let variant = match (
                    self.name.as_str(),
                    self.get("variant", "book".to_string())?.as_str(),
                ) {
                    ("acrobot-nips", _) | (_, "nips") => AcrobotVariant::Nips,
                    (_, "book") => AcrobotVariant::Book,
                    (_, v) => {
                        return Err(config_error(
                            &self.name,
                            format!("option variant: `{v}` is not book or nips"),
                        ));
                    }
                };
                let cfg = AcrobotConfig {
                    variant,
                    torque_noise_max: self.get("torque_noise", 0.0)?,
                    max_episode_steps: limit(500)?,
                };
                Box::new(Acrobot::new(cfg)?)
            }
            "cartpole" => {
                let integrator = match self.get("integrator", "euler".to_string())?.as_str() {
                    "euler" => Integrator::Euler,
                    "semi-implicit" => Integrator::SemiImplicitEuler,
                    v => {
                        return Err(config_error(
                            &self.name,
                            format!("option integrator: `{v}` is not euler or semi-implicit"),
                        ));
                    }
                };
                Box::new(CartPole::new(CartPoleConfig {
                    integrator,
                    sutton_barto_reward: self.get("sutton_barto", false)?,
                    max_episode_steps: limit(500)?,
                }))
            }
            "pendulum" => Box::new(Pendulum::new(PendulumConfig {
                g: self.get("g", 10.0)?,
                max_episode_steps: limit(200)?,
            })?),
            "hopper" => Box::new(Walker::new(WalkerKind::Hopper, limit(1000)?)),
            "walker2d" => Box::new(Walker::new(WalkerKind::Walker2d, limit(1000)?)),
            "halfcheetah" => Box::new(Walker::new(WalkerKind::HalfCheetah, limit(1000)?)),
            "compass-gait" => Box::new(CompassGait::new(CompassGaitConfig {
                slope: self.get("slope_deg", 3.0f64)?.to_radians(),
                max_episode_steps: limit(1000)?,
                ..CompassGaitConfig::default()
            })?),
            "compass-gait-map" => Box::new(CompassGaitReturnMap::new(ReturnMapConfig {
                slope: self.get("slope_deg", 3.0f64)?.to_radians(),
                slope_noise: self.get("slope_noise_deg", 1.0f64)?.to_radians(),
                max_episode_steps: limit(100)?,
                ..ReturnMapConfig::default()
            })?),
            "morimoto3" | "morimoto5" => {
                let links = if self.name == "morimoto3" {
                    Links::Three
                } else {
                    Links::Five
                };
                let slope_deg: f64 = self.get("slope_deg", 0.0)?;
                if slope_deg.is_nan() || slope_deg.abs() >= 30.0 {
                    return Err(config_error(
                        &self.name,
                        format!("option slope_deg: {slope_deg} must be in (-30, 30) degrees"),
                    ));
                }
                Box::new(MorimotoBiped::new(MorimotoConfig {
                    links,
                    extended_observation: self.get("extended", false)?,
                    max_episode_steps: limit(200)?,
                    slope: slope_deg.to_radians(),
                    adapt: self.get("adapt", true)?,
                }))
            }
            "ib" => {
                let actions = match self.get("actions", "continuous".to_string())?.as_str() {
                    "continuous" => IbActions::Continuous,
                    "discrete" => IbActions::Discrete,
                    v => {
                        return Err(config_error(
                            &self.name,
                            format!("option actions: `{v}` is not continuous or discrete"),
                        ));
                    }
                };
                let reward = match self.get("reward", "classic".to_string())?.as_str() {
                    "classic" => IbReward::Classic,
                    "delta" => IbReward::Delta,
                    v => {
                        return Err(config_error(
                            &self.name,
                            format!("option reward: `{v}` is not classic or delta"),
                        ));
                    }
                };
                let cfg = IbConfig {
                    setpoint: self.get("setpoint", 50.0)?,
                    stationary: self.get("stationary", true)?,
                    actions,
                    reward,
                    max_episode_steps: limit(1000)?,
                };
                Box::new(IndustrialBenchmark::new(cfg)?)
            }
            "adrl-toy" => {
                let kind = match self.get("kind", "deterministic".to_string())?.as_str() {
                    "deterministic" => crate::adrl_toy::ToyKind::Deterministic,
                    "stochastic" => crate::adrl_toy::ToyKind::Stochastic {
                        p: self.get("p", 0.1)?,
                    },
                    v => {
                        return Err(config_error(
                            &self.name,
                            format!("option kind: `{v}` is not deterministic or stochastic"),
                        ));
                    }
                };
                Box::new(crate::adrl_toy::AdrlToy::new(kind)?)
            }
            "lqr" => {
                let mut cfg = match self.get("system", "dean".to_string())?.as_str() {
                    "dean" => LqrConfig::dean(),
                    "random" => LqrConfig::random(
                        self.get("n", 4)?,
                        self.get("m", 2)?,
                        self.get("rho", 1.2)?,
                        self.get("seed", 0)?,
                    ),
                    v => {
                        return Err(config_error(
                            &self.name,
                            format!("option system: `{v}` is not dean or random"),
                        ));
                    }
                };
                cfg.noise_std = self.get("noise", cfg.noise_std)?;
                cfg.horizon = self.get("horizon", cfg.horizon)?;
                Box::new(Lqr::new(cfg)?)
            }
            other => {
                let registered = REGISTERED.read().unwrap_or_else(|e| e.into_inner());
                return match registered.iter().find(|(info, _)| info.name == other) {
                    Some((_, build)) => build(self),
                    None => Err(config_error(other, "not buildable".into())),
                };
            }
        })
    }

    /// The env behind the constant / i.i.d. delay layer (Δ = 0 gives a pass-through wrapper).
    pub fn build_delayed(&self) -> Result<DelayedEnv, EnvError> {
        DelayedEnv::new(self.build_env()?, self.delay.clone())
    }

    /// The env behind whichever delay layer the spec asks for.
    pub fn build_agent_env(&self) -> Result<AgentEnv, EnvError> {
        Ok(match &self.random_delay {
            Some(cfg) => AgentEnv::Random(RandomDelayEnv::new(self.build_env()?, cfg.clone())?),
            None => AgentEnv::Constant(self.build_delayed()?),
        })
    }
}

/// A delayed env as the agent sees it, whichever delay layer is underneath.
pub enum AgentEnv {
    /// Constant (or i.i.d.-staleness) delays.
    Constant(DelayedEnv),
    /// rlrd-style random delays with monotone arrival (`stochastic=monotone`).
    Random(RandomDelayEnv),
}

impl AgentEnv {
    /// The delayed env's name, delays included.
    pub fn name(&self) -> &str {
        match self {
            AgentEnv::Constant(e) => e.name(),
            AgentEnv::Random(e) => e.name(),
        }
    }
    /// Starts an episode and returns the agent's first view.
    pub fn reset(&mut self, seed: Option<u64>) -> AgentView {
        match self {
            AgentEnv::Constant(e) => e.reset(seed),
            AgentEnv::Random(e) => e.reset(seed),
        }
    }
    /// (view, reward, terminated, truncated)
    pub fn step(&mut self, a: &Action) -> Result<(AgentView, f64, bool, bool), EnvError> {
        match self {
            AgentEnv::Constant(e) => e
                .step(a)
                .map(|s| (s.view, s.reward, s.terminated, s.truncated)),
            AgentEnv::Random(e) => e
                .step(a)
                .map(|s| (s.view, s.reward, s.terminated, s.truncated)),
        }
    }
}
