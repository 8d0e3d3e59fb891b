//! The stochastic-MDP wrapper of the AD-RL experiments (algorithms.md §12.2): with
//! probability p the env executes a uniformly random action instead of the one it was given.
//! The agent is not told; its own action is what the delay layer, the views and the replay
//! record, so from the agent's side the transition itself is stochastic.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::core::{Action, Env, EnvError, Space, Step};

/// An env whose actions are replaced, with probability `p` each step, by a uniform random one
/// from its action space (module docs); named `<inner> (random action p=<p>)`.
pub struct RandomActions {
    env: Box<dyn Env>,
    p: f64,
    space: Space,
    rng: Xoshiro256PlusPlus,
    name: String,
}

impl RandomActions {
    /// Wraps `env` with replacement probability `p`. Errors if `p` is not in [0, 1].
    pub fn new(env: Box<dyn Env>, p: f64) -> Result<Self, EnvError> {
        let name = format!("{} (random action p={p})", env.name());
        if !(0.0..=1.0).contains(&p) {
            return Err(EnvError::InvalidConfig {
                env: env.name().into(),
                message: format!("random_action = {p} must be a probability in [0, 1]"),
            });
        }
        Ok(RandomActions {
            space: env.action_space(),
            env,
            p,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            name,
        })
    }
}

impl Env for RandomActions {
    fn name(&self) -> &str {
        &self.name
    }
    fn observation_space(&self) -> Space {
        self.env.observation_space()
    }
    fn action_space(&self) -> Space {
        self.space.clone()
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s ^ 0x05EE_D0FA_C710);
        }
        self.env.reset(seed)
    }
    /// An invalid `action` is an error even when it would have been replaced: the agent's
    /// action is checked against the space first, as the inner env would check it.
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        match &self.space {
            Space::Discrete(n) => {
                crate::core::discrete_action(&self.name, action, *n)?;
            }
            Space::Box { low, .. } => crate::core::check_continuous(&self.name, action, low.len())?,
        }
        if self.p > 0.0 && self.rng.random_bool(self.p) {
            let random = self.space.sample(&mut self.rng);
            return self.env.step(&random);
        }
        self.env.step(action)
    }
    fn state(&self) -> Vec<f64> {
        self.env.state()
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        self.env.set_state(state)
    }
    fn max_episode_steps(&self) -> Option<usize> {
        self.env.max_episode_steps()
    }
    fn figure(&self) -> Option<crate::render::Figure> {
        self.env.figure()
    }
    fn noop_action(&self) -> Option<Action> {
        self.env.noop_action()
    }
}
