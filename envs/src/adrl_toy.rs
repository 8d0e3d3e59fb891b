//! The tabular toy MDPs of the AD-RL paper (Wu et al., ICML 2024; algorithms.md §12.1; the
//! reference scripts DETERMINISTIC-MDP.py and STOCHASTIC-MDP.py).
//!
//! - **Deterministic**: state (k, last action), two actions A = 0 and B = 1, start (0, A).
//!   Action a at (k, ·) leads to (k + 1, a); the episode ends at k = 100 with reward 1 if the
//!   last action was A, and 0 for every other step. The return is 1 iff a_99 = A.
//! - **Stochastic**: two states A = 0 and B = 1, uniform start, no terminal, 100 steps. The
//!   action matching the state stays with probability p (reward 1), else the state switches
//!   (reward 0); the other action switches with probability p, else stays (reward 0).
//!
//! Observations are the state's numbers as floats (`[k, last action]`, or `[state]`): tabular
//! learners key their tables on them exactly.

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::core::{Action, Env, EnvError, EpisodeClock, Space, Step, check_state, discrete_action};

/// The paper's horizon.
pub const HORIZON: usize = 100;

/// Which of the paper's two toy MDPs (module docs).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ToyKind {
    /// State (k, last action), reward 1 at k = 100 iff the last action was A.
    Deterministic,
    /// With the stochasticity p (0.1 in the paper).
    Stochastic {
        /// Probability in [0, 1] that the matching action stays (and the other switches).
        p: f64,
    },
}

/// One of the AD-RL toy MDPs as an [`Env`]: 2 discrete actions, horizon [`HORIZON`].
pub struct AdrlToy {
    kind: ToyKind,
    /// (k, last action) or (state, unused).
    state: [usize; 2],
    rng: Xoshiro256PlusPlus,
    clock: EpisodeClock,
}

impl AdrlToy {
    /// Builds the toy; it must be reset before the first step. Errors if a stochastic `p` is not
    /// in [0, 1].
    pub fn new(kind: ToyKind) -> Result<Self, EnvError> {
        if let ToyKind::Stochastic { p } = kind
            && !(0.0..=1.0).contains(&p)
        {
            return Err(EnvError::InvalidConfig {
                env: "adrl-toy".into(),
                message: format!("p = {p} must be a probability in [0, 1]"),
            });
        }
        Ok(AdrlToy {
            kind,
            state: [0, 0],
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            clock: EpisodeClock::new(Some(HORIZON)),
        })
    }
    fn obs(&self) -> Vec<f32> {
        match self.kind {
            ToyKind::Deterministic => vec![self.state[0] as f32, self.state[1] as f32],
            ToyKind::Stochastic { .. } => vec![self.state[0] as f32],
        }
    }
    /// The exact transition: (probability, next state, reward, terminal) for action `a`.
    pub fn transitions(
        kind: ToyKind,
        state: [usize; 2],
        a: usize,
    ) -> Vec<(f64, [usize; 2], f64, bool)> {
        match kind {
            ToyKind::Deterministic => {
                let k = state[0] + 1;
                let end = k == HORIZON;
                let r = if end && a == 0 { 1.0 } else { 0.0 };
                vec![(1.0, [k, a], r, end)]
            }
            ToyKind::Stochastic { p } => {
                let s = state[0];
                let other = 1 - s;
                if a == s {
                    vec![(p, [s, 0], 1.0, false), (1.0 - p, [other, 0], 0.0, false)]
                } else {
                    vec![(p, [other, 0], 0.0, false), (1.0 - p, [s, 0], 0.0, false)]
                }
            }
        }
    }
}

impl Env for AdrlToy {
    fn name(&self) -> &str {
        match self.kind {
            ToyKind::Deterministic => "AD-RL toy MDP (deterministic)",
            ToyKind::Stochastic { .. } => "AD-RL toy MDP (stochastic)",
        }
    }
    fn observation_space(&self) -> Space {
        match self.kind {
            ToyKind::Deterministic => Space::Box {
                low: vec![0.0, 0.0],
                high: vec![HORIZON as f64, 1.0],
            },
            ToyKind::Stochastic { .. } => Space::Box {
                low: vec![0.0],
                high: vec![1.0],
            },
        }
    }
    fn action_space(&self) -> Space {
        Space::Discrete(2)
    }
    fn reset(&mut self, seed: Option<u64>) -> Vec<f32> {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s);
        }
        self.clock.reset();
        self.state = match self.kind {
            ToyKind::Deterministic => [0, 0],
            ToyKind::Stochastic { .. } => [self.rng.random_range(0..2), 0],
        };
        self.obs()
    }
    fn step(&mut self, action: &Action) -> Result<Step, EnvError> {
        self.clock.check(self.name())?;
        let a = discrete_action(self.name(), action, 2)?;
        let outcomes = AdrlToy::transitions(self.kind, self.state, a);
        let u: f64 = if outcomes.len() > 1 {
            self.rng.random()
        } else {
            0.0
        };
        let mut acc = 0.0;
        let mut pick = outcomes[outcomes.len() - 1];
        for o in &outcomes {
            acc += o.0;
            if u < acc {
                pick = *o;
                break;
            }
        }
        let (_, next, reward, terminated) = pick;
        self.state = next;
        let truncated = self.clock.tick(terminated) && !terminated;
        Ok(Step {
            obs: self.obs(),
            reward,
            terminated,
            truncated,
        })
    }
    fn state(&self) -> Vec<f64> {
        vec![self.state[0] as f64, self.state[1] as f64]
    }
    fn set_state(&mut self, state: &[f64]) -> Result<(), EnvError> {
        check_state(self.name(), state, 2)?;
        self.state = [state[0] as usize, state[1] as usize];
        self.clock.reset();
        Ok(())
    }
    fn max_episode_steps(&self) -> Option<usize> {
        Some(HORIZON)
    }
}
