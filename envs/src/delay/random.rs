//! Random delays with monotone arrival (rlrd / DC/AC; algorithms.md §0.2 mode 1).
//!
//! Time runs in steps t = 0, 1, … Each step:
//! 1. the agent sends a_t, with travel time κ_t ~ U{κ_min..κ_sup−1};
//! 2. the env (unless the episode already ended) applies the action chosen at the end of the
//!    previous step, then the newest *sent* action that has *arrived* by t becomes the next one
//!    to apply; so an action takes κ + 1 steps from sending to application (rlrd's convention:
//!    an action delay of 0 means 1 step);
//! 3. the produced observation s_{t+1} travels α_t ~ U{α_min..α_sup−1} steps, carrying the
//!    env's cumulative reward and its done flag;
//! 4. the agent receives the newest *produced* observation that has *arrived* by t. Arrival is
//!    therefore monotone (never older than before), and repeats happen.
//!
//! The agent's reward is the increase of the cumulative reward it has received, so every
//! reward reaches it exactly once, with the observation it belongs to; a repeat brings 0.
//! After a true end the simulator is not stepped again: the last observation is re-sent until
//! the agent has it. The view carries the last K = α_sup + κ_sup − 1 sent actions (oldest
//! first, as every view here), the observation's age α, and rlrd's κ and β: the ages, in the
//! action buffer, of the action that will be applied next and of the one that produced the
//! observation.

use std::collections::VecDeque;

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use super::wrapper::AgentView;
use crate::core::{Action, Env, EnvError, Space, check_continuous, discrete_action};

/// The delay ranges of a [`RandomDelayEnv`], each a half-open (min, sup) in steps with
/// min < sup.
#[derive(Clone, Debug, PartialEq)]
pub struct RandomDelayConfig {
    /// Observation travel times U{min..sup−1}.
    pub obs_range: (usize, usize),
    /// Action travel times U{min..sup−1}; each applies one step later still.
    pub act_range: (usize, usize),
}

/// One random-delay step as the agent experiences it.
#[derive(Clone, Debug, PartialEq)]
pub struct RandomDelayStep {
    /// What the agent sees now: the received observation, its age α as `delay`, the last K sent
    /// actions and (κ, β) in `kappa_beta`.
    pub view: AgentView,
    /// The rewards of every transition newly received (0 for a repeated observation).
    pub reward: f64,
    /// The env's true termination, arriving with the observation that carries it.
    pub terminated: bool,
    /// The time-limit truncation, arriving like `terminated`.
    pub truncated: bool,
    /// rlrd's κ for the received observation: the buffer index (newest = 0) of the action
    /// to be applied next when it was produced.
    pub kappa: usize,
    /// rlrd's β for the received observation: the buffer index of the action that produced
    /// it.
    pub beta: usize,
}

struct Packet {
    obs: Vec<f32>,
    cum_reward: f64,
    terminated: bool,
    truncated: bool,
    kappa: usize,
    beta: usize,
    /// Step at which it reaches the agent.
    arrival: i64,
}

/// An env with random observation and action delays and monotone arrival (module docs); it
/// must be reset before the first step.
pub struct RandomDelayEnv {
    env: Box<dyn Env>,
    cfg: RandomDelayConfig,
    name: String,
    space: Space,
    rng: Xoshiro256PlusPlus,
    /// Sent actions and their arrival steps, newest first (rlrd's layout).
    sent: VecDeque<(Action, i64)>,
    /// Produced observations, newest first.
    produced: VecDeque<Packet>,
    next_action: Action,
    prev_action_idx: usize,
    cum_actor: f64,
    cum_agent: f64,
    env_done: bool,
    t: i64,
    episode_over: bool,
    /// Actions actually applied, in order (for tests and hindsight).
    pub applied: Vec<Action>,
}

impl RandomDelayEnv {
    /// Wraps `env` with the delay ranges of `cfg`. Errors if a range has min ≥ sup.
    pub fn new(env: Box<dyn Env>, cfg: RandomDelayConfig) -> Result<Self, EnvError> {
        let name = format!(
            "{} (random delays obs {:?}, act {:?})",
            env.name(),
            cfg.obs_range,
            cfg.act_range
        );
        let ok = |(lo, hi): (usize, usize)| lo < hi;
        if !ok(cfg.obs_range) || !ok(cfg.act_range) {
            return Err(EnvError::InvalidConfig {
                env: name,
                message: "each delay range min..sup needs min < sup".into(),
            });
        }
        let space = env.action_space();
        let next_action = env.noop_action().unwrap_or(Action::Discrete(0));
        Ok(RandomDelayEnv {
            env,
            cfg,
            name,
            space,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            sent: VecDeque::new(),
            produced: VecDeque::new(),
            next_action,
            prev_action_idx: 0,
            cum_actor: 0.0,
            cum_agent: 0.0,
            env_done: false,
            t: 0,
            episode_over: true,
            applied: Vec::new(),
        })
    }
    /// The inner env's name with the ranges, e.g. `Pendulum-v1 (random delays obs (0, 3), act
    /// (0, 2))`.
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The inner env's action space.
    pub fn action_space(&self) -> &Space {
        &self.space
    }
    /// The wrapped env.
    pub fn inner(&self) -> &dyn Env {
        self.env.as_ref()
    }
    /// K = α_sup + κ_sup − 1 actions in the view.
    pub fn buffer_len(&self) -> usize {
        self.cfg.obs_range.1 + self.cfg.act_range.1 - 1
    }
    fn encode(&self, a: &Action, out: &mut Vec<f32>) {
        match (a, &self.space) {
            (Action::Discrete(i), Space::Discrete(n)) => {
                out.extend((0..*n).map(|k| if k == *i { 1.0 } else { 0.0 }))
            }
            (a, _) => out.extend(a.to_f64().iter().map(|&v| v as f32)),
        }
    }
    fn sample_delay(&mut self, (lo, hi): (usize, usize)) -> i64 {
        self.rng.random_range(lo..hi) as i64
    }
    fn send_action(&mut self, a: Action, kappa: i64) {
        self.sent.push_front((a, self.t + kappa));
        self.sent
            .truncate(self.cfg.obs_range.1 + self.cfg.act_range.1);
    }
    /// The newest sent action that has arrived becomes the next to apply; returns (κ, β).
    fn receive_action(&mut self) -> (usize, usize) {
        let prev = self.prev_action_idx + 1;
        let idx = self
            .sent
            .iter()
            .position(|(_, arr)| *arr <= self.t)
            .expect("a start action has always arrived");
        self.prev_action_idx = idx;
        self.next_action = self.sent[idx].0.clone();
        (idx, prev)
    }
    fn send_observation(&mut self, mut p: Packet) {
        p.arrival = self.t + self.sample_delay(self.cfg.obs_range);
        self.produced.push_front(p);
        self.produced.truncate(self.cfg.obs_range.1);
    }
    /// The newest produced observation that has arrived, and its age α.
    fn receive_observation(&mut self) -> (AgentView, f64, bool, bool, usize, usize) {
        let alpha = self
            .produced
            .iter()
            .position(|p| p.arrival <= self.t)
            .expect("the oldest kept observation has arrived");
        let p = &self.produced[alpha];
        let k = self.buffer_len();
        let mut actions = Vec::new();
        // oldest first: the buffer is newest first, the view is not
        for (a, _) in self
            .sent
            .iter()
            .take(k)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
        {
            self.encode(a, &mut actions);
        }
        let view = AgentView {
            t: self.t.max(0) as usize,
            observed: p.obs.clone(),
            actions,
            mask: vec![true; k],
            delay: alpha,
            fresh: None,
            kappa_beta: Some((p.kappa, p.beta)),
        };
        (
            view,
            p.cum_reward,
            p.terminated,
            p.truncated,
            p.kappa,
            p.beta,
        )
    }

    /// Starts an episode and returns the first view: the buffers are filled as if the episode had
    /// started K + 1 steps earlier with start actions (the env's no-op, else a random discrete
    /// action) and copies of s₀.
    pub fn reset(&mut self, seed: Option<u64>) -> AgentView {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s ^ 0x94D0_49BB_1331_11EB);
        }
        let s0 = self.env.reset(seed);
        self.sent.clear();
        self.produced.clear();
        self.applied.clear();
        self.cum_actor = 0.0;
        self.cum_agent = 0.0;
        self.prev_action_idx = 0;
        self.env_done = false;
        self.episode_over = false;
        // fill the buffers as if the episode had started K + 1 steps ago with start actions
        // that arrive at once, and copies of s₀
        let start = self.env.noop_action();
        self.t = -((self.cfg.obs_range.1 + self.cfg.act_range.1) as i64);
        while self.t < 0 {
            let a = match (&start, &self.space) {
                (Some(a), _) => a.clone(),
                (None, Space::Discrete(n)) => Action::Discrete(self.rng.random_range(0..*n)),
                (None, Space::Box { low, .. }) => Action::F32(vec![0.0; low.len()]),
            };
            self.send_action(a, 0);
            self.send_observation(Packet {
                obs: s0.clone(),
                cum_reward: 0.0,
                terminated: false,
                truncated: false,
                kappa: 0,
                beta: 1,
                arrival: 0,
            });
            self.t += 1;
        }
        self.receive_action();
        self.receive_observation().0
    }

    /// Sends `action` and advances one step; returns what the agent receives. Errors with
    /// [`EnvError::InvalidAction`] for an action outside the space and [`EnvError::NeedsReset`]
    /// after the received observation carried the end of the episode.
    pub fn step(&mut self, action: &Action) -> Result<RandomDelayStep, EnvError> {
        if self.episode_over {
            return Err(EnvError::NeedsReset {
                env: self.name.clone(),
            });
        }
        match &self.space {
            Space::Discrete(n) => {
                discrete_action(&self.name, action, *n)?;
            }
            Space::Box { low, .. } => check_continuous(&self.name, action, low.len())?,
        }
        let kappa = self.sample_delay(self.cfg.act_range);
        self.send_action(action.clone(), kappa);
        if self.env_done {
            // re-send the last observation until the agent has it; the simulator rests
            let last = &self.produced[0];
            let again = Packet {
                obs: last.obs.clone(),
                cum_reward: last.cum_reward,
                terminated: last.terminated,
                truncated: last.truncated,
                kappa: last.kappa,
                beta: last.beta,
                arrival: 0,
            };
            self.send_observation(again);
        } else {
            let a = self.next_action.clone();
            let s = self.env.step(&a)?;
            self.applied.push(a);
            let (kappa, beta) = self.receive_action();
            self.cum_actor += s.reward;
            self.env_done = s.terminated || s.truncated;
            self.send_observation(Packet {
                obs: s.obs,
                cum_reward: self.cum_actor,
                terminated: s.terminated,
                truncated: s.truncated,
                kappa,
                beta,
                arrival: 0,
            });
        }
        let (mut view, cum, terminated, truncated, kappa, beta) = self.receive_observation();
        let reward = cum - self.cum_agent;
        self.cum_agent = cum;
        self.t += 1;
        view.t = self.t as usize;
        if terminated || truncated {
            self.episode_over = true;
        }
        Ok(RandomDelayStep {
            view,
            reward,
            terminated,
            truncated,
            kappa,
            beta,
        })
    }
}
