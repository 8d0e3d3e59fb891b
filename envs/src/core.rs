//! The environment API, in Gymnasium's shape: `reset(seed) -> obs`,
//! `step(action) -> Step { obs, reward, terminated, truncated }`, plus `state()` /
//! `set_state()` for environments whose full Markov state is known.
//!
//! Decisions (the reference envs are silent or lax here; delayrl is strict):
//! - An action with NaN or ±inf, of the wrong length, or an out-of-range discrete index is an
//!   `EnvError::InvalidAction` naming the environment and the value, and the env is unchanged.
//! - A *finite* out-of-range continuous action follows the reference env's own rule
//!   (Pendulum clips to ±2, as Gymnasium does); each env documents its rule.
//! - Each env applies its registered time limit itself (Gymnasium's `TimeLimit` wrapper) and
//!   reports it as `truncated`. Stepping after `terminated` or `truncated` without a reset is
//!   `EnvError::NeedsReset`.

use std::fmt;

/// An observation or action space.
#[derive(Clone, Debug, PartialEq)]
pub enum Space {
    /// Integers `0..n`.
    Discrete(usize),
    /// A box of reals with per-dimension bounds (may be ±inf).
    Box {
        /// Lower bound of each dimension (may be −inf).
        low: Vec<f64>,
        /// Upper bound of each dimension (may be +inf); same length as `low`.
        high: Vec<f64>,
    },
}

impl Space {
    /// A box of `dim` reals without bounds.
    pub fn unbounded(dim: usize) -> Space {
        Space::Box {
            low: vec![f64::NEG_INFINITY; dim],
            high: vec![f64::INFINITY; dim],
        }
    }
    /// A box of `dim` reals in [−bound, bound].
    pub fn symmetric(bound: f64, dim: usize) -> Space {
        Space::Box {
            low: vec![-bound; dim],
            high: vec![bound; dim],
        }
    }
    /// Number of dimensions of a box; `1` for a discrete space.
    pub fn dim(&self) -> usize {
        match self {
            Space::Discrete(_) => 1,
            Space::Box { low, .. } => low.len(),
        }
    }
    /// A uniformly random action: an index for a discrete space, each box dimension uniform
    /// in its bounds (an unbounded dimension, e.g. the LQR's, in [−1, 1)), as f32.
    pub fn sample(&self, rng: &mut impl rand::Rng) -> Action {
        use rand::RngExt;
        match self {
            Space::Discrete(n) => Action::Discrete(rng.random_range(0..*n)),
            Space::Box { low, high } => Action::F32(
                low.iter()
                    .zip(high)
                    .map(|(&l, &h)| {
                        let (l, h) = if l.is_finite() && h.is_finite() {
                            (l, h)
                        } else {
                            (-1.0, 1.0)
                        };
                        rng.random_range(l..h) as f32
                    })
                    .collect(),
            ),
        }
    }
    /// Number of actions of a discrete space.
    pub fn n(&self) -> Option<usize> {
        match self {
            Space::Discrete(n) => Some(*n),
            Space::Box { .. } => None,
        }
    }
}

/// An action. Continuous actions carry their element type because the reference envs compute
/// differently with f32 and f64 actions (Pendulum, classic-control.md §B5); agents usually
/// produce f32.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Action {
    /// An index into a [`Space::Discrete`] of `n` actions, in `0..n`.
    Discrete(usize),
    /// A continuous action in single precision, one value per box dimension (what agents emit).
    F32(Vec<f32>),
    /// A continuous action in double precision, one value per box dimension (the reference
    /// replays of [`check`](crate::check) with float64 actions, the walkers' no-op).
    F64(Vec<f64>),
}

impl Action {
    /// The components as f64 (a discrete action has none).
    pub fn to_f64(&self) -> Vec<f64> {
        match self {
            Action::Discrete(_) => Vec::new(),
            Action::F32(v) => v.iter().map(|&x| x as f64).collect(),
            Action::F64(v) => v.clone(),
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Action::Discrete(a) => write!(f, "{a}"),
            Action::F32(v) => write!(f, "{v:?} (f32)"),
            Action::F64(v) => write!(f, "{v:?} (f64)"),
        }
    }
}

/// The result of one step.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The observation after the step, laid out as the env's observation space.
    pub obs: Vec<f32>,
    /// The reward of the transition just taken.
    pub reward: f64,
    /// A true terminal state of the MDP: do not bootstrap through it.
    pub terminated: bool,
    /// The episode was cut by the time limit: not terminal, bootstrap through it.
    pub truncated: bool,
}

/// Why an environment refused a call; every variant names the environment (its
/// [`Env::name`], or the spec for a registry error), so a message from deep inside a wrapper
/// stack still says which env spoke.
#[derive(Clone, Debug, PartialEq)]
pub enum EnvError {
    /// The action had the wrong kind or length, a non-finite component, or an out-of-range
    /// discrete index; the env's state is unchanged.
    InvalidAction {
        /// Name of the refusing environment.
        env: String,
        /// What was wrong with the action, quoting the value.
        message: String,
    },
    /// `step` was called after the episode terminated or was truncated, or before the first
    /// `reset`.
    NeedsReset {
        /// Name of the refusing environment.
        env: String,
    },
    /// A state was refused or lost: `set_state` got a vector of the wrong length or with a
    /// non-finite or out-of-domain component, or a simulation diverged during `step` (the
    /// walkers).
    InvalidState {
        /// Name of the refusing environment.
        env: String,
        /// What was wrong with the state.
        message: String,
    },
    /// A constructor or the registry refused a configuration (bad option value, unknown
    /// option, inconsistent shapes).
    InvalidConfig {
        /// Name of the environment being built (the whole spec, for a registry error).
        env: String,
        /// What was wrong with the configuration.
        message: String,
    },
}

impl fmt::Display for EnvError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EnvError::InvalidAction { env, message } => {
                write!(f, "{env}: invalid action: {message}")
            }
            EnvError::NeedsReset { env } => write!(
                f,
                "{env}: step called after the episode ended; call reset first"
            ),
            EnvError::InvalidState { env, message } => write!(f, "{env}: invalid state: {message}"),
            EnvError::InvalidConfig { env, message } => write!(f, "{env}: {message}"),
        }
    }
}

impl std::error::Error for EnvError {}

/// A reinforcement-learning environment.
pub trait Env: Send {
    /// Registered name, e.g. `Acrobot-v1`.
    fn name(&self) -> &str;
    /// The space observations live in: [`reset`](Env::reset) and [`step`](Env::step) return
    /// vectors of its [`dim`](Space::dim).
    fn observation_space(&self) -> Space;
    /// The space [`step`](Env::step) accepts actions from.
    fn action_space(&self) -> Space;
    /// Starts an episode. `Some(seed)` reseeds the env's generator (Gymnasium's
    /// `reset(seed=...)`); `None` continues its stream.
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32>;
    /// Advances one step under `action`. Errors with [`EnvError::InvalidAction`] (state
    /// unchanged) for an action outside the rules of the module docs, and with
    /// [`EnvError::NeedsReset`] after the episode ended.
    fn step(&mut self, action: &Action) -> Result<Step, EnvError>;
    /// The full Markov state (f64).
    fn state(&self) -> Vec<f64>;
    /// Sets the full Markov state, as a reset to that state (the step counter restarts).
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError>;
    /// The registered time limit, if any.
    fn max_episode_steps(&self) -> Option<usize>;
    /// The scene at the current state, for drawing (`delayrl render`); `None` if the env has
    /// no picture.
    fn figure(&self) -> Option<crate::render::Figure> {
        None
    }
    /// The expected return of an optimal policy from the reset distribution, where the env
    /// can compute it (the LQR's Riccati optimum); `None` elsewhere. Runs record it beside
    /// their final evaluation.
    fn optimal_return(&self) -> Option<f64> {
        None
    }
    /// The action that does nothing, if the env has one (zero torque). Used by the delay
    /// layer's no-op warm-up; defaults to zeros for a box and none for a discrete space.
    fn noop_action(&self) -> Option<Action> {
        match self.action_space() {
            Space::Box { low, .. } => Some(Action::F32(vec![0.0; low.len()])),
            Space::Discrete(_) => None,
        }
    }
}

/// Gymnasium's `TimeLimit` plus the episode-over guard, shared by every env.
#[derive(Clone, Debug)]
pub struct EpisodeClock {
    /// The time limit in steps; `None` = no limit.
    pub limit: Option<usize>,
    steps: usize,
    over: bool,
}

impl EpisodeClock {
    /// A clock with the time limit `limit`, in the "episode over" state: the env must be
    /// reset before its first step.
    pub fn new(limit: Option<usize>) -> Self {
        // an env is usable only after reset
        EpisodeClock {
            limit,
            steps: 0,
            over: true,
        }
    }
    /// Starts a new episode: zero steps taken, stepping allowed.
    pub fn reset(&mut self) {
        self.steps = 0;
        self.over = false;
    }
    /// Errors if the episode is over.
    pub fn check(&self, env: &str) -> Result<(), EnvError> {
        if self.over {
            Err(EnvError::NeedsReset { env: env.into() })
        } else {
            Ok(())
        }
    }
    /// Counts a step; returns `truncated`.
    pub fn tick(&mut self, terminated: bool) -> bool {
        self.steps += 1;
        let truncated = self.limit.is_some_and(|l| self.steps >= l);
        self.over = terminated || truncated;
        truncated
    }
    /// Steps taken since the last [`reset`](EpisodeClock::reset).
    pub fn steps(&self) -> usize {
        self.steps
    }
}

/// Validates a discrete action against `n` actions.
pub fn discrete_action(env: &str, action: &Action, n: usize) -> Result<usize, EnvError> {
    match *action {
        Action::Discrete(a) if a < n => Ok(a),
        Action::Discrete(a) => Err(EnvError::InvalidAction {
            env: env.into(),
            message: format!("index {a} out of range 0..{n}"),
        }),
        _ => Err(EnvError::InvalidAction {
            env: env.into(),
            message: format!("expected a discrete action in 0..{n}, got {action}"),
        }),
    }
}

/// Checks a continuous action's length and that every component is finite.
pub fn check_continuous(env: &str, action: &Action, dim: usize) -> Result<(), EnvError> {
    let vals = match action {
        Action::Discrete(_) => {
            return Err(EnvError::InvalidAction {
                env: env.into(),
                message: format!(
                    "expected {dim} continuous values, got the discrete action {action}"
                ),
            });
        }
        a => a.to_f64(),
    };
    if vals.len() != dim {
        return Err(EnvError::InvalidAction {
            env: env.into(),
            message: format!("expected {dim} values, got {} ({action})", vals.len()),
        });
    }
    if let Some((i, v)) = vals.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EnvError::InvalidAction {
            env: env.into(),
            message: format!("component {i} is {v} (must be finite)"),
        });
    }
    Ok(())
}

/// Checks a state vector's length and finiteness.
pub fn check_state(env: &str, state: &[f64], dim: usize) -> Result<(), EnvError> {
    if state.len() != dim {
        return Err(EnvError::InvalidState {
            env: env.into(),
            message: format!("expected {dim} values, got {}", state.len()),
        });
    }
    if let Some((i, v)) = state.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(EnvError::InvalidState {
            env: env.into(),
            message: format!("component {i} is {v}"),
        });
    }
    Ok(())
}
