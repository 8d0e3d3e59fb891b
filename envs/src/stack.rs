//! k-step observation stacking (the `stack=k` env option): the agent observes the last k
//! observations of the wrapped env, concatenated **oldest first, newest last**, so a
//! partially observed env (the Industrial Benchmark's "long state") gets a short history.
//!
//! **Reset padding.** On reset the stack is filled with k copies of the reset observation,
//! as Gymnasium's `FrameStackObservation` does with its default `padding_type="reset"`:
//! after `reset` returning o₀ the observation is (o₀, …, o₀), after the first step
//! (o₀, …, o₀, o₁), and from step k−1 on (o_{t−k+1}, …, o_t).
//!
//! The wrapper is generic: any env with a [`Space::Box`] observation space, under any learner.
//! In a spec it sits between the env (with its `random_action` noise) and the delay layer, so a
//! delayed agent sees a stack of delayed observations: with `delay=d` the agent's observation
//! at decision t is the stack the undelayed stacked env produced at step t − d.

use crate::core::{Action, Env, EnvError, Space, Step};

/// An env whose observation is the concatenation of the inner env's last `k` observations,
/// oldest first, resets padded with the reset observation (module docs); named
/// `<inner> (stack k)`.
///
/// Its observation space is the inner box's bounds tiled k times. Its Markov state
/// ([`Env::state`]) is the inner env's state followed by the k·d stacked observations (d the
/// inner observation dimension) as f64, so [`Env::set_state`] restores the stack as well.
/// Actions, the time limit, the figure, the no-op action and the optimal return are the
/// inner env's.
pub struct FrameStack {
    env: Box<dyn Env>,
    k: usize,
    obs_dim: usize,
    space: Space,
    /// The k observations, flattened, oldest first.
    frames: Vec<f32>,
    name: String,
}

impl FrameStack {
    /// Wraps `env` to observe its last `k` observations. Errors with
    /// [`EnvError::InvalidConfig`] if `k` is 0 or the observation space is not a box
    /// (`k = 1` is allowed and observes the inner env unchanged; the registry builds no
    /// wrapper then).
    pub fn new(env: Box<dyn Env>, k: usize) -> Result<Self, EnvError> {
        let bad = |message: String| EnvError::InvalidConfig {
            env: env.name().to_string(),
            message,
        };
        if k == 0 {
            return Err(bad(
                "stack = 0: stack at least 1 observation (stack=k, k >= 1)".into(),
            ));
        }
        let Space::Box { low, high } = env.observation_space() else {
            return Err(bad(format!(
                "stack needs a Box observation space; the observation space is {:?}",
                env.observation_space()
            )));
        };
        let obs_dim = low.len();
        let space = Space::Box {
            low: low.repeat(k),
            high: high.repeat(k),
        };
        Ok(FrameStack {
            name: format!("{} (stack {k})", env.name()),
            env,
            k,
            obs_dim,
            space,
            frames: vec![0.0; k * obs_dim],
        })
    }

    /// The number of stacked observations k.
    pub fn k(&self) -> usize {
        self.k
    }

    /// The wrapped env.
    pub fn inner(&self) -> &dyn Env {
        self.env.as_ref()
    }

    /// Panics with the env's name if the inner env broke its own observation space.
    fn check_len(&self, obs: &[f32]) {
        assert_eq!(
            obs.len(),
            self.obs_dim,
            "{}: the inner env returned an observation of {} values, its space has {}",
            self.name,
            obs.len(),
            self.obs_dim
        );
    }
}

impl Env for FrameStack {
    fn name(&self) -> &str {
        &self.name
    }
    /// The inner box's low and high, each tiled k times.
    fn observation_space(&self) -> Space {
        self.space.clone()
    }
    fn action_space(&self) -> Space {
        self.env.action_space()
    }
    /// Resets the inner env and fills the stack with k copies of its reset observation.
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        let obs = self.env.reset(seed);
        self.check_len(&obs);
        self.frames = obs.repeat(self.k);
        self.frames.clone()
    }
    /// Steps the inner env (which validates the action) and pushes its observation as the
    /// newest, dropping the oldest; an error from the inner env leaves the stack unchanged.
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        let step = self.env.step(action)?;
        self.check_len(&step.obs);
        let d = self.obs_dim;
        self.frames.copy_within(d.., 0);
        let newest = self.frames.len() - d;
        self.frames[newest..].copy_from_slice(&step.obs);
        Ok(Step {
            obs: self.frames.clone(),
            ..step
        })
    }
    /// The inner env's state followed by the k·d stacked observations (oldest first), as f64.
    fn state(&self) -> Vec<f64> {
        let mut s = self.env.state();
        s.extend(self.frames.iter().map(|&x| x as f64));
        s
    }
    /// Splits `state` as [`state`](Env::state) lays it out: the last k·d values are the stack,
    /// the rest goes to the inner env's `set_state`. A state shorter than k·d, a non-finite
    /// stacked value or an inner state the inner env refuses is an
    /// [`EnvError::InvalidState`], and nothing changes.
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        let n = self.frames.len();
        let layout = || {
            format!(
                "the state is the inner state followed by the {}×{} stacked observations",
                self.k, self.obs_dim
            )
        };
        if state.len() < n {
            return Err(EnvError::InvalidState {
                env: self.name.clone(),
                message: format!(
                    "expected at least {n} values, got {} ({})",
                    state.len(),
                    layout()
                ),
            });
        }
        let (inner, stacked) = state.split_at(state.len() - n);
        if let Some((i, v)) = stacked.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(EnvError::InvalidState {
                env: self.name.clone(),
                message: format!("stacked value {i} is {v}"),
            });
        }
        self.env.set_state(inner).map_err(|e| match e {
            EnvError::InvalidState { env, message } => EnvError::InvalidState {
                env: self.name.clone(),
                message: format!("inner state: {env}: {message} ({})", layout()),
            },
            e => e,
        })?;
        self.frames = stacked.iter().map(|&x| x as f32).collect();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.env.max_episode_steps()
    }
    fn figure(&self) -> Option<crate::render::Figure> {
        self.env.figure()
    }
    /// The inner env's: stacking adds information, never changes the optimum of a Markov env.
    fn optimal_return(&self) -> Option<f64> {
        self.env.optimal_return()
    }
    fn noop_action(&self) -> Option<Action> {
        self.env.noop_action()
    }
}
