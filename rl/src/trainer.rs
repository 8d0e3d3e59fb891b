//! The off-policy training loop every learner runs on (DQN family, SAC, and the delayed
//! methods built on them):
//!
//! ```text
//! for t = 1 .. T:
//!     a_t = uniform random              if t ≤ learning_starts   (warm-up)
//!           agent.act(x_t, explore)     otherwise                 (x_t: the agent's view,
//!                                                                  the augmented state)
//!     step the env; the n-step window turns (x_t, a_t, r_t, x_t+1, d_t) into replay entries
//!     every train_freq steps after warm-up: updates_per_step updates on replay batches
//!     every eval_every steps: deterministic evaluation on a separately seeded env
//! ```
//!
//! Truncation is bootstrapped through, never treated as terminal. Every training episode
//! starts from its own seed (`episode_seed`), which is what makes a checkpoint small and
//! resumable bit-exactly: the env's mid-episode state is restored by resetting with the
//! episode's seed and replaying the episode's actions (envs are deterministic given their
//! seed), instead of serialising every env's internals.

use std::path::Path;

use autograd::Tensor;
use envs::{Action, DelayedEnv, EnvError, EnvSpec, Space};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::buffers::{Batch, NStep, PrioritizedReplay, Priority, Replay, ReplayBuffer, Transition};
use crate::checkpoint::{load_json, save_json};

/// Where training stands: env steps taken and episodes completed so far.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    pub step: u64,
    pub episode: u64,
}

/// What the loop needs from a learner. The algorithm's update stays in its own file.
pub trait OffPolicyAgent {
    /// Action for the agent's (augmented) observation; `explore` false = deterministic.
    fn act(
        &mut self,
        obs: &[f32],
        clock: Clock,
        explore: bool,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action;
    /// How an action is stored in replay: its values (continuous) or its index (discrete).
    fn encode_action(&self, a: &Action) -> Vec<f32>;
    fn action_dim(&self) -> usize;
    fn batch_size(&self) -> usize;
    fn gamma(&self) -> f64;
    /// One update on a batch (PER weights if any); returns |δ| per sample for priorities.
    fn update(
        &mut self,
        batch: &Batch,
        weights: Option<&Tensor>,
        clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64>;
    /// Called after every env step (hard target copies and the like); `episode_ended` after
    /// the step that ended an episode (`clock.episode` already counts it).
    fn after_step(&mut self, _clock: Clock, _episode_ended: bool) {}
    /// Scales every learning rate to `fraction` of its configured value.
    fn set_lr_fraction(&mut self, _fraction: f64) {}
    /// Scalars of the latest update worth logging (losses, mean Q, α, ε, ...): only what that
    /// update computed (the logs average each over the updates that report it).
    fn metrics(&self, _clock: Clock) -> Vec<(&'static str, f64)> {
        Vec::new()
    }
    /// Writes networks and optimiser states into the (fresh) folder `dir`.
    fn save(&self, dir: &Path) -> Result<(), RlError>;
    /// Reads what `save` wrote, checking every name and shape; on error the agent may be
    /// partly loaded and must not be used.
    fn load(&mut self, dir: &Path) -> Result<(), RlError>;
}

/// Boxed agents (chosen at run time by the command line) and borrowed ones are agents too.
macro_rules! delegate_agent {
    ($($t:tt)*) => {
        impl<T: OffPolicyAgent + ?Sized> OffPolicyAgent for $($t)* {
            fn act(&mut self, obs: &[f32], clock: Clock, explore: bool, rng: &mut Xoshiro256PlusPlus) -> Action {
                (**self).act(obs, clock, explore, rng)
            }
            fn encode_action(&self, a: &Action) -> Vec<f32> {
                (**self).encode_action(a)
            }
            fn action_dim(&self) -> usize {
                (**self).action_dim()
            }
            fn batch_size(&self) -> usize {
                (**self).batch_size()
            }
            fn gamma(&self) -> f64 {
                (**self).gamma()
            }
            fn update(&mut self, batch: &Batch, weights: Option<&Tensor>, clock: Clock, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
                (**self).update(batch, weights, clock, rng)
            }
            fn after_step(&mut self, clock: Clock, episode_ended: bool) {
                (**self).after_step(clock, episode_ended)
            }
            fn set_lr_fraction(&mut self, fraction: f64) {
                (**self).set_lr_fraction(fraction)
            }
            fn metrics(&self, clock: Clock) -> Vec<(&'static str, f64)> {
                (**self).metrics(clock)
            }
            fn save(&self, dir: &Path) -> Result<(), RlError> {
                (**self).save(dir)
            }
            fn load(&mut self, dir: &Path) -> Result<(), RlError> {
                (**self).load(dir)
            }
        }
    };
}
delegate_agent!(Box<T>);
delegate_agent!(&mut T);

/// What a learner for `spec` is built for: the augmented observation size, the action
/// space, and the env's name (for messages).
pub fn agent_dims(spec: &EnvSpec) -> Result<(usize, Space, String), EnvError> {
    let env = spec.build_delayed()?;
    Ok((
        env.augmented_dim(),
        env.action_space().clone(),
        env.name().to_string(),
    ))
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerConfig {
    pub alpha: f64,
    /// β at the start; annealed linearly to 1 at the last step.
    pub beta0: f64,
    pub priority: Priority,
}

impl Default for PerConfig {
    /// Schaul et al.'s proportional variant (algorithms.md §3).
    fn default() -> Self {
        PerConfig {
            alpha: 0.6,
            beta0: 0.4,
            priority: Priority::Proportional { eps: 1e-6 },
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OffPolicyConfig {
    pub total_steps: u64,
    /// Uniformly random actions, and no updates, up to this step.
    pub learning_starts: u64,
    /// An update round every this many env steps...
    pub train_freq: u64,
    /// ... of this many gradient updates (the update-to-data ratio is their quotient).
    pub updates_per_step: u64,
    pub buffer_size: usize,
    pub n_step: usize,
    /// Prioritised replay (absent: uniform).
    pub per: Option<PerConfig>,
    pub eval_every: u64,
    pub eval_episodes: usize,
    pub seed: u64,
    /// Anneal the learning rate linearly from its initial value to this fraction of it by
    /// the last step (1.0: constant). A decaying rate keeps the final greedy policy from
    /// oscillating, which fixed-step thresholds measure.
    pub lr_final_fraction: f64,
    /// Rewards are multiplied by this before they enter replay (what the learner sees);
    /// logs and evaluations report the env's own rewards. The IB thesis trains on cost/100.
    pub reward_scale: f64,
    /// Store time-limit truncations as terminal (no bootstrap), as the IB thesis code and
    /// several reference codes do (algorithms.md §20 rows 5, 12). Off: truncation bootstraps.
    pub truncation_as_terminal: bool,
}

impl Default for OffPolicyConfig {
    /// algorithms.md §21's verified CartPole settings.
    fn default() -> Self {
        OffPolicyConfig {
            total_steps: 100_000,
            learning_starts: 1_000,
            train_freq: 4,
            updates_per_step: 1,
            buffer_size: 100_000,
            n_step: 1,
            per: None,
            eval_every: 10_000,
            eval_episodes: 10,
            seed: 1,
            lr_final_fraction: 1.0,
            reward_scale: 1.0,
            truncation_as_terminal: false,
        }
    }
}

impl OffPolicyConfig {
    /// Every value in range, or the first one that is not, by its config key.
    pub fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: &str| Err(RlError::config(format!("trainer.{key}: {why}")));
        if self.total_steps == 0 {
            return bad("total_steps", "must be >= 1");
        }
        if self.train_freq == 0 {
            return bad("train_freq", "must be >= 1");
        }
        if self.buffer_size == 0 {
            return bad("buffer_size", "must be >= 1");
        }
        if self.n_step == 0 {
            return bad("n_step", "must be >= 1");
        }
        if self.eval_every == 0 {
            return bad("eval_every", "must be >= 1");
        }
        if self.eval_episodes == 0 {
            return bad("eval_episodes", "must be >= 1");
        }
        if !(0.0..=1.0).contains(&self.lr_final_fraction) {
            return bad("lr_final_fraction", "must be in [0, 1]");
        }
        if !(self.reward_scale.is_finite() && self.reward_scale != 0.0) {
            return bad("reward_scale", "must be a finite, non-zero number");
        }
        if let Some(p) = &self.per {
            if !(0.0..=1.0).contains(&p.alpha) {
                return bad("per.alpha", "must be in [0, 1]");
            }
            if !(0.0..=1.0).contains(&p.beta0) {
                return bad("per.beta0", "must be in [0, 1]");
            }
            if let Priority::Proportional { eps } = p.priority
                && !(eps >= 0.0 && eps.is_finite())
            {
                return bad("per.priority.eps", "must be finite and >= 0");
            }
        }
        Ok(())
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub step: u64,
    pub mean: f64,
    pub median: f64,
    pub std: f64,
    pub min: f64,
    pub max: f64,
    /// Every episode's return, in episode order.
    pub returns: Vec<f64>,
}

impl Evaluation {
    /// Mean, median, (population) standard deviation, min and max of `returns`.
    pub fn of(step: u64, returns: Vec<f64>) -> Self {
        let n = returns.len() as f64;
        let mean = returns.iter().sum::<f64>() / n;
        let mut sorted = returns.clone();
        sorted.sort_by(f64::total_cmp);
        let m = sorted.len();
        let median = if m % 2 == 1 {
            sorted[m / 2]
        } else {
            0.5 * (sorted[m / 2 - 1] + sorted[m / 2])
        };
        let std = (returns.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / n).sqrt();
        Evaluation {
            step,
            mean,
            median,
            std,
            min: sorted[0],
            max: sorted[m - 1],
            returns,
        }
    }
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The evaluation env's seed stream for training seed `seed`: a SplitMix64 hash, so the
/// evaluation episodes (seeds `eval_seed(s) + i`) of different training seeds do not overlap.
/// (Offsetting the training seed instead made seeds 1–5 share most of their evaluation
/// starts, which correlated their evaluations.)
pub fn eval_seed(seed: u64) -> u64 {
    splitmix64(seed)
}

/// The env seed of training episode `episode` (0-based) of training seed `seed`: another
/// hashed stream, disjoint in practice from every evaluation stream.
pub fn episode_seed(seed: u64, episode: u64) -> u64 {
    splitmix64(seed ^ 0x7EA1_5EED_0000_0000).wrapping_add(episode)
}

/// Deterministic returns of `agent` over `episodes` episodes of `spec`, seeds `seed + i`.
pub fn evaluate<A: OffPolicyAgent + ?Sized>(
    agent: &mut A,
    spec: &EnvSpec,
    episodes: usize,
    seed: u64,
    clock: Clock,
) -> Result<Evaluation, EnvError> {
    let mut env = spec.build_delayed()?;
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut returns = Vec::with_capacity(episodes);
    for ep in 0..episodes {
        let mut view = env.reset(Some(seed.wrapping_add(ep as u64)));
        let mut ret = 0.0;
        loop {
            let a = agent.act(&view.augmented(), clock, false, &mut rng);
            let s = env.step(&a)?;
            ret += s.reward;
            view = s.view;
            if s.terminated || s.truncated {
                break;
            }
        }
        returns.push(ret);
    }
    Ok(Evaluation::of(clock.step, returns))
}

/// What the loop reports as it goes (to logs, progress bars and checkpointing).
#[derive(Debug)]
pub enum Event<'a> {
    /// An env step was taken (`clock.step` is its number).
    Step,
    /// A training episode ended.
    Episode { episode: u64, ret: f64, length: u64 },
    /// An evaluation ran; `updates` are the means of the agent's metrics since the last one.
    Evaluation {
        eval: &'a Evaluation,
        updates: &'a [(String, f64)],
    },
}

/// The loop's own state: everything but the env, the replay and the agent.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct LoopState {
    clock: Clock,
    episode_return: f64,
    /// The current episode's actions, replayed from its seed on resume.
    episode_actions: Vec<Action>,
    rng: Xoshiro256PlusPlus,
    nstep: NStep,
    evals: Vec<Evaluation>,
    /// Per metric of the agent: (name, sum, count) since the last evaluation.
    metric_sums: Vec<(String, f64, u64)>,
}

const TRAINER_FORMAT: &str = "delayrl-trainer";
const TRAINER_VERSION: u32 = 1;

#[derive(Serialize, Deserialize)]
struct TrainerFile {
    format: String,
    version: u32,
    obs_dim: usize,
    action_dim: usize,
    state: LoopState,
}

/// One training run: env, replay, agent and loop state. `run_until` advances it;
/// `save_checkpoint` / `restore` make it resumable bit-exactly.
pub struct Trainer<A: OffPolicyAgent> {
    pub spec: EnvSpec,
    pub cfg: OffPolicyConfig,
    pub agent: A,
    env: DelayedEnv,
    space: Space,
    obs_dim: usize,
    replay: Replay,
    state: LoopState,
    /// The agent's view of the current step.
    view: Vec<f32>,
}

impl<A: OffPolicyAgent> Trainer<A> {
    pub fn new(spec: &EnvSpec, agent: A, cfg: &OffPolicyConfig) -> Result<Self, RlError> {
        cfg.validate()?;
        let mut env = spec.build_delayed()?;
        let space = env.action_space().clone();
        let obs_dim = env.augmented_dim();
        let replay = match &cfg.per {
            None => Replay::Uniform(ReplayBuffer::new(
                cfg.buffer_size,
                obs_dim,
                agent.action_dim(),
            )),
            Some(p) => Replay::Prioritized(PrioritizedReplay::new(
                cfg.buffer_size,
                obs_dim,
                agent.action_dim(),
                p.alpha,
                p.priority,
            )),
        };
        let view = env.reset(Some(episode_seed(cfg.seed, 0))).augmented();
        let state = LoopState {
            clock: Clock::default(),
            episode_return: 0.0,
            episode_actions: Vec::new(),
            rng: Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x007E_570F_C0DE),
            nstep: NStep::new(cfg.n_step, agent.gamma()),
            evals: Vec::new(),
            metric_sums: Vec::new(),
        };
        Ok(Trainer {
            spec: spec.clone(),
            cfg: cfg.clone(),
            agent,
            env,
            space,
            obs_dim,
            replay,
            state,
            view,
        })
    }

    pub fn clock(&self) -> Clock {
        self.state.clock
    }
    /// Every evaluation so far.
    pub fn evaluations(&self) -> &[Evaluation] {
        &self.state.evals
    }
    pub fn replay_len(&self) -> usize {
        self.replay.len()
    }

    /// Runs to step `until` (at most `total_steps`), reporting events to `on_event`; an
    /// error from it stops the run.
    pub fn run_until(
        &mut self,
        until: u64,
        on_event: &mut dyn FnMut(&Self, Event) -> Result<(), RlError>,
    ) -> Result<(), RlError> {
        let until = until.min(self.cfg.total_steps);
        while self.state.clock.step < until {
            let ended = self.env_step()?;
            let clock = self.state.clock;
            if let Some((ret, length)) = ended {
                on_event(
                    self,
                    Event::Episode {
                        episode: clock.episode,
                        ret,
                        length,
                    },
                )?;
            }
            if clock.step > self.cfg.learning_starts
                && clock.step.is_multiple_of(self.cfg.train_freq)
                && self.replay.len() >= self.agent.batch_size()
            {
                for _ in 0..self.cfg.updates_per_step {
                    self.update();
                }
            }
            self.agent.after_step(clock, ended.is_some());
            on_event(self, Event::Step)?;
            if clock.step.is_multiple_of(self.cfg.eval_every) || clock.step == self.cfg.total_steps
            {
                let eval = evaluate(
                    &mut self.agent,
                    &self.spec,
                    self.cfg.eval_episodes,
                    eval_seed(self.cfg.seed),
                    clock,
                )?;
                let updates: Vec<(String, f64)> = std::mem::take(&mut self.state.metric_sums)
                    .into_iter()
                    .map(|(k, sum, n)| (k, sum / n as f64))
                    .collect();
                self.state.evals.push(eval);
                let eval = self.state.evals.last().unwrap();
                on_event(
                    self,
                    Event::Evaluation {
                        eval,
                        updates: &updates,
                    },
                )?;
            }
        }
        Ok(())
    }

    /// One env step; returns (return, length) if it ended an episode.
    fn env_step(&mut self) -> Result<Option<(f64, u64)>, RlError> {
        let st = &mut self.state;
        st.clock.step += 1;
        let a = if st.clock.step <= self.cfg.learning_starts {
            self.space.sample(&mut st.rng)
        } else {
            self.agent.act(&self.view, st.clock, true, &mut st.rng)
        };
        let s = self.env.step(&a)?;
        st.episode_actions.push(a.clone());
        st.episode_return += s.reward;
        let next_view = s.view.augmented();
        let t = Transition {
            obs: std::mem::take(&mut self.view),
            action: self.agent.encode_action(&a),
            reward: (s.reward * self.cfg.reward_scale) as f32,
            next_obs: next_view.clone(),
            terminated: s.terminated || (self.cfg.truncation_as_terminal && s.truncated),
            discount: 0.0,
        };
        let done = s.terminated || s.truncated;
        for nt in st.nstep.push(t, done) {
            self.replay.push(&nt);
        }
        if !done {
            self.view = next_view;
            return Ok(None);
        }
        let ended = (st.episode_return, st.episode_actions.len() as u64);
        st.clock.episode += 1;
        st.episode_return = 0.0;
        st.episode_actions.clear();
        self.view = self
            .env
            .reset(Some(episode_seed(self.cfg.seed, st.clock.episode)))
            .augmented();
        Ok(Some(ended))
    }

    fn update(&mut self) {
        let st = &mut self.state;
        // β anneals linearly to 1 over training (PER); the learning rate optionally decays
        let frac = st.clock.step as f64 / self.cfg.total_steps as f64;
        let beta = self
            .cfg
            .per
            .as_ref()
            .map_or(1.0, |p| p.beta0 + (1.0 - p.beta0) * frac);
        self.agent
            .set_lr_fraction(1.0 - (1.0 - self.cfg.lr_final_fraction) * frac);
        let (batch, weights) = self
            .replay
            .sample(self.agent.batch_size(), beta, &mut st.rng);
        let td = self
            .agent
            .update(&batch, weights.as_ref(), st.clock, &mut st.rng);
        self.replay.update_priorities(&batch.indices, &td);
        for (k, v) in self.agent.metrics(st.clock) {
            match st.metric_sums.iter_mut().find(|(name, ..)| name == k) {
                Some(entry) => {
                    entry.1 += v;
                    entry.2 += 1;
                }
                None => st.metric_sums.push((k.to_string(), v, 1)),
            }
        }
    }

    /// Writes the agent, the replay and the loop state into `dir` (a fresh folder; see
    /// `checkpoint::write_dir_atomic` for the atomic swap).
    pub fn save_checkpoint(&self, dir: &Path) -> Result<(), RlError> {
        let agent_dir = dir.join("agent");
        std::fs::create_dir_all(&agent_dir).map_err(|e| RlError::io(&agent_dir, e))?;
        self.agent.save(&agent_dir)?;
        self.replay.save(&dir.join("replay.bin"))?;
        save_json(
            &TrainerFile {
                format: TRAINER_FORMAT.into(),
                version: TRAINER_VERSION,
                obs_dim: self.obs_dim,
                action_dim: self.agent.action_dim(),
                state: self.state.clone(),
            },
            &dir.join("trainer.json"),
        )
    }

    /// Continues from the checkpoint in `dir`, written by a run of the same env, agent and
    /// trainer configuration (`total_steps` may differ: a resumed run can be extended).
    pub fn restore(&mut self, dir: &Path) -> Result<(), RlError> {
        let path = dir.join("trainer.json");
        let file: TrainerFile = load_json(&path)?;
        let bad = |message: String| RlError::Checkpoint {
            path: path.display().to_string(),
            message,
        };
        if file.format != TRAINER_FORMAT || file.version != TRAINER_VERSION {
            return Err(bad(format!(
                "format {} version {} (this build reads {TRAINER_FORMAT} version {TRAINER_VERSION})",
                file.format, file.version
            )));
        }
        if (file.obs_dim, file.action_dim) != (self.obs_dim, self.agent.action_dim()) {
            return Err(bad(format!(
                "written for observation size {} and action size {}, this run has {} and {}",
                file.obs_dim,
                file.action_dim,
                self.obs_dim,
                self.agent.action_dim()
            )));
        }
        if file.state.clock.step > self.cfg.total_steps {
            return Err(bad(format!(
                "already at step {}, beyond total_steps {}",
                file.state.clock.step, self.cfg.total_steps
            )));
        }
        self.agent.load(&dir.join("agent"))?;
        self.replay.restore(&dir.join("replay.bin"))?;
        // the env's mid-episode state: reset with the episode's seed, replay its actions
        let state = file.state;
        let mut view = self
            .env
            .reset(Some(episode_seed(self.cfg.seed, state.clock.episode)))
            .augmented();
        for a in &state.episode_actions {
            let s = self.env.step(a)?;
            if s.terminated || s.truncated {
                return Err(bad("the current episode's actions end it early: the checkpoint is of another env or seed".into()));
            }
            view = s.view.augmented();
        }
        self.view = view;
        self.state = state;
        Ok(())
    }
}

/// Trains `agent` on `spec` for `cfg.total_steps` steps; returns every evaluation (the last
/// one at `total_steps`).
pub fn train<A: OffPolicyAgent>(
    spec: &EnvSpec,
    agent: A,
    cfg: &OffPolicyConfig,
) -> Result<Vec<Evaluation>, RlError> {
    let mut trainer = Trainer::new(spec, agent, cfg)?;
    trainer.run_until(cfg.total_steps, &mut |_, _| Ok(()))?;
    Ok(trainer.state.evals)
}
