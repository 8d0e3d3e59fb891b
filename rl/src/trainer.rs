//! The off-policy loop every replay learner runs on (DQN family, SAC family, the delayed
//! methods):
//!
//! ```text
//! for t = 1 .. T:
//!     a_t = uniform random                    if t ≤ random_steps        (warm-up)
//!           learner.act(x_t, Explore)          otherwise                  (x_t: the AgentView)
//!     step the delayed env; the hindsight transition it releases (the env step whose next
//!     state just arrived) becomes a replay row
//!     if t > update_after and t ≡ 0 mod train_freq: updates_per_step learner updates
//!     every eval_every steps: deterministic evaluation on a separately seeded env
//! ```
//!
//! **Rows come from hindsight.** The reward stored with a_d is the one a_d produced, and the
//! true states come with it (`envs::HindsightTransition`); the replay rebuilds the views
//! from indices. Under random delays (DC/AC) there is no hindsight: a row is the agent's own
//! step (its observation, delays, action and received reward).
//!
//! Truncation is bootstrapped through, never treated as terminal (unless
//! `truncation_as_terminal`). Every training episode starts from its own seed
//! (`episode_seed`), which is what makes a checkpoint small and resumable bit-exactly: the
//! env's mid-episode state is restored by resetting with the episode's seed and replaying
//! the episode's actions.

use std::collections::VecDeque;
use std::path::Path;

use envs::{
    Action, AgentView, DelayedEnv, EnvSpec, HindsightTransition, Privileged, RandomDelayEnv,
    Source, Space,
};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::checkpoint::{load_json, save_json};
use crate::learner::{
    Clock, Evaluation, Event, Learner, MetricSums, Mode, OffPolicyLearner, Policy, UpdateContext,
    episode_seed, eval_seed, evaluate, report_evaluation,
};
use crate::replay::{Priority, Replay, ReplayConfig, Row, ViewLayout};

/// Prioritised experience replay (Schaul et al. 2016), the `[trainer.per]` table; defaults
/// to the proportional variant, α = 0.6, β₀ = 0.4 (algorithms.md §3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PerConfig {
    /// α, how strongly priorities shape sampling: P(i) ∝ p_i^α (0: uniform). In [0, 1]; default 0.6.
    pub alpha: f64,
    /// β at the start; annealed linearly to 1 at the last step.
    pub beta0: f64,
    /// How a row's priority is derived from its |δ| (default proportional, p = |δ| + 1e-6).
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

/// The off-policy loop's settings, the `[trainer]` table of a run config; the defaults are
/// algorithms.md §21's verified CartPole settings. [`OffPolicyConfig::validate`] checks the ranges.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct OffPolicyConfig {
    /// The run's length in agent steps (default 100,000; ≥ 1).
    pub total_steps: u64,
    /// Uniformly random actions up to this step (the warm-up).
    pub random_steps: u64,
    /// No updates up to this step (may differ from `random_steps`: BPQL updates from step
    /// 1,000 inside a 10,000-step random phase).
    pub update_after: u64,
    /// An update round every this many env steps...
    pub train_freq: u64,
    /// ... of this many gradient updates (the update-to-data ratio is their quotient).
    pub updates_per_step: u64,
    /// Replay capacity in rows (transitions); the oldest are overwritten. Default 100,000, at most 10⁸.
    pub buffer_size: usize,
    /// The n of n-step returns (default 1: one-step TD; in 1..=1000).
    pub n_step: usize,
    /// Each sample's length m drawn uniformly from 1..=n_step (DFBT-SAC's multi-step
    /// bootstrapping, algorithms.md §14) instead of m = n_step.
    pub n_step_uniform: bool,
    /// Prioritised replay (absent: uniform).
    pub per: Option<PerConfig>,
    /// Evaluate every this many agent steps, and at `total_steps` (default 10,000).
    pub eval_every: u64,
    /// Greedy episodes per evaluation (default 10).
    pub eval_episodes: usize,
    /// The training seed: the env's episode seeds, the exploration stream, the replay's
    /// sampling and the evaluation seeds all derive from it (default 1).
    pub seed: u64,
    /// Anneal the learning rate linearly from its initial value to this fraction of it by
    /// the last step (1.0: constant). A decaying rate keeps the final greedy policy from
    /// oscillating, which fixed-step thresholds measure.
    pub lr_final_fraction: f64,
    /// Rewards are multiplied by this before they enter replay (what the learner sees);
    /// logs and evaluations report the env's own rewards. The IB thesis trains on cost/100.
    pub reward_scale: f64,
    /// σ of Gaussian noise added to every reward before it enters replay, r + σ·N(0, 1)
    /// (SUNRISE's noisy-reward ablation, Lee et al. 2021); logs and evaluations report the
    /// env's own rewards. 0: none.
    pub reward_noise: f64,
    /// Store time-limit truncations as terminal (no bootstrap), as the IB thesis code and
    /// several reference codes do (algorithms.md §20 rows 5, 12). Off: truncation bootstraps.
    pub truncation_as_terminal: bool,
    /// Let the learner act with its privileged protocol during training (the reference
    /// codes' acting, algorithms.md §20 row 2; evaluation never does). Off: the firewall
    /// holds, the policy sees only the agent's view.
    pub privileged_acting: bool,
}

impl Default for OffPolicyConfig {
    /// algorithms.md §21's verified CartPole settings.
    fn default() -> Self {
        OffPolicyConfig {
            total_steps: 100_000,
            random_steps: 1_000,
            update_after: 1_000,
            train_freq: 4,
            updates_per_step: 1,
            buffer_size: 100_000,
            n_step: 1,
            n_step_uniform: false,
            per: None,
            eval_every: 10_000,
            eval_episodes: 10,
            seed: 1,
            lr_final_fraction: 1.0,
            reward_scale: 1.0,
            reward_noise: 0.0,
            truncation_as_terminal: false,
            privileged_acting: false,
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
        if self.buffer_size > 100_000_000 {
            return bad("buffer_size", "must be at most 100,000,000 rows");
        }
        if self.n_step == 0 || self.n_step > 1_000 {
            return bad("n_step", "must be in 1..=1000");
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
        if !(self.reward_noise >= 0.0 && self.reward_noise.is_finite()) {
            return bad("reward_noise", "must be a number >= 0 (0: no noise)");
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

/// The env the loop steps: the constant / i.i.d. delay layer (rows from hindsight) or random
/// delays (rows from the agent's steps).
enum LoopEnv {
    Constant(DelayedEnv),
    Random(RandomDelayEnv),
}

impl LoopEnv {
    /// `aux_delay`: also expose the auxiliary view x^τ_t to privileged acting.
    fn build(spec: &EnvSpec, aux_delay: Option<usize>) -> Result<Self, RlError> {
        Ok(match &spec.random_delay {
            Some(cfg) => LoopEnv::Random(RandomDelayEnv::new(spec.build_env()?, cfg.clone())?),
            None => {
                let mut delay = spec.delay.clone();
                delay.aux_delay = aux_delay;
                LoopEnv::Constant(DelayedEnv::new(spec.build_env()?, delay)?)
            }
        })
    }
    fn space(&self) -> &Space {
        match self {
            LoopEnv::Constant(e) => e.action_space(),
            LoopEnv::Random(e) => e.action_space(),
        }
    }
    fn state_dim(&self) -> usize {
        match self {
            LoopEnv::Constant(e) => e.inner().observation_space().dim(),
            LoopEnv::Random(e) => e.inner().observation_space().dim(),
        }
    }
    fn layout(&self) -> ViewLayout {
        match self {
            LoopEnv::Constant(e) => ViewLayout::Constant {
                obs_delay: e.config().obs_delay,
                action_delay: e.config().action_delay,
            },
            LoopEnv::Random(e) => ViewLayout::Random {
                buffer_len: e.buffer_len(),
            },
        }
    }
}

/// The reward a row stores: (r + σ·N(0, 1))·scale, the noise drawn from the loop's own
/// noise stream (none without `reward_noise`).
fn stored_reward(
    reward: f64,
    cfg: &OffPolicyConfig,
    noise: &mut Option<Xoshiro256PlusPlus>,
) -> f32 {
    let noisy = match noise {
        Some(rng) => {
            reward
                + cfg.reward_noise
                    * rand_distr::Distribution::<f64>::sample(&rand_distr::StandardNormal, rng)
        }
        None => reward,
    };
    (noisy * cfg.reward_scale) as f32
}

/// What a hindsight row stores, with the loop's terminal rule (`reward` as `stored_reward`
/// gives it).
fn hindsight_row<'a>(
    h: &'a HindsightTransition,
    action: &'a [f32],
    reward: f32,
    features: (&'a [f32], &'a [f32]),
    cfg: &OffPolicyConfig,
) -> Row<'a> {
    Row {
        state: &h.state,
        action,
        reward,
        next_state: &h.next_state,
        terminated: h.terminated || (cfg.truncation_as_terminal && h.truncated),
        truncated: h.truncated,
        sampleable: h.source == Source::Agent,
        delays: [0; 3],
        next_delays: [0; 3],
        features: features.0,
        next_features: features.1,
    }
}

fn view_delays(v: &AgentView) -> [u16; 3] {
    let (k, b) = v.kappa_beta.unwrap_or((0, 0));
    [v.delay as u16, k as u16, b as u16]
}

/// The loop's own state: everything but the env, the replay and the learner.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct LoopState {
    clock: Clock,
    updates: u64,
    episode_return: f64,
    /// The current episode's actions, replayed from its seed on resume.
    episode_actions: Vec<Action>,
    rng: Xoshiro256PlusPlus,
    evals: Vec<Evaluation>,
    /// Per metric of the learner: (name, sum, count) since the last evaluation.
    metric_sums: MetricSums,
    /// `Columns::features`: the features of the decisions whose rows the delay layer has
    /// not released yet, oldest first (the newest is the current view's).
    #[serde(default)]
    pending_features: VecDeque<Vec<f32>>,
    /// With `reward_noise`: the stream the training rewards' noise comes from.
    #[serde(default)]
    reward_noise_rng: Option<Xoshiro256PlusPlus>,
}

const TRAINER_FORMAT: &str = "delayrl-trainer";
const TRAINER_VERSION: u32 = 2;

#[derive(Serialize, Deserialize)]
struct TrainerFile {
    format: String,
    version: u32,
    /// The env spec, and the sizes of its rows (state, stored action).
    env: String,
    state_dim: usize,
    action_dim: usize,
    state: LoopState,
}

/// One training run: env, replay, learner and loop state. `run_until` advances it;
/// `save_checkpoint` / `restore` make it resumable bit-exactly.
pub struct Trainer<A: OffPolicyLearner> {
    /// The env spec the loop trains on (delays included).
    pub spec: EnvSpec,
    /// The loop's settings, as validated by [`Trainer::new`].
    pub cfg: OffPolicyConfig,
    /// The learner being trained.
    pub agent: A,
    env: LoopEnv,
    replay: Replay,
    state: LoopState,
    /// The agent's view of the current step.
    view: AgentView,
    privileged: Option<Privileged>,
}

impl<A: OffPolicyLearner> Trainer<A> {
    /// A fresh run at step 0: builds the env and the replay the learner asks for, and resets
    /// the first episode.
    ///
    /// Errors on an invalid `cfg`, an env that fails to build, `privileged_acting` without a
    /// protocol or under random delays, and feature columns under random delays.
    pub fn new(spec: &EnvSpec, mut agent: A, cfg: &OffPolicyConfig) -> Result<Self, RlError> {
        cfg.validate()?;
        let aux = cfg
            .privileged_acting
            .then(|| agent.columns().aux_view)
            .flatten();
        let env = LoopEnv::build(spec, aux)?;
        let privileged = match (cfg.privileged_acting, agent.privileged()) {
            (false, _) => None,
            (true, Some(p)) => Some(Privileged::grant(p.mode())),
            (true, None) => {
                return Err(RlError::config(
                    "trainer.privileged_acting: this algorithm has no privileged acting protocol",
                ));
            }
        };
        if agent.columns().features.is_some() && matches!(env, LoopEnv::Random(_)) {
            return Err(RlError::config(
                "this algorithm stores per-decision features (a belief's forecast), which needs the constant or i.i.d. delay layer, not stochastic=monotone",
            ));
        }
        if privileged.is_some() && matches!(env, LoopEnv::Random(_)) {
            return Err(RlError::config(
                "trainer.privileged_acting: privileged acting needs the constant-delay layer",
            ));
        }
        let replay = Replay::new(ReplayConfig {
            capacity: cfg.buffer_size,
            state_dim: env.state_dim(),
            action: agent.action_coding(),
            layout: env.layout(),
            n_step: cfg.n_step,
            n_step_uniform: cfg.n_step_uniform,
            gamma: agent.gamma(),
            columns: agent.columns(),
            prioritized: cfg.per.as_ref().map(|p| (p.alpha, p.priority)),
            seed: cfg.seed,
        });
        let state = LoopState {
            clock: Clock::default(),
            updates: 0,
            episode_return: 0.0,
            episode_actions: Vec::new(),
            rng: Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x007E_570F_C0DE),
            evals: Vec::new(),
            metric_sums: MetricSums::default(),
            pending_features: VecDeque::new(),
            reward_noise_rng: (cfg.reward_noise > 0.0)
                .then(|| Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x0015_E4E5_ADDE_D000)),
        };
        let mut t = Trainer {
            spec: spec.clone(),
            cfg: cfg.clone(),
            agent,
            env,
            replay,
            state,
            view: AgentView {
                t: 0,
                observed: Vec::new(),
                actions: Vec::new(),
                mask: Vec::new(),
                delay: 0,
                fresh: None,
                kappa_beta: None,
            },
            privileged,
        };
        t.view = t.begin_episode(0, true);
        Ok(t)
    }

    /// Resets the env for episode `episode`; with `store`, opens the episode in the replay
    /// (a resume replays an episode the replay already holds).
    fn begin_episode(&mut self, episode: u64, store: bool) -> AgentView {
        let seed = Some(episode_seed(self.cfg.seed, episode));
        match &mut self.env {
            LoopEnv::Constant(env) => {
                let view = env.reset(seed);
                let released = env.take_reset_hindsight();
                if store {
                    let (starts, masked) = env.start_actions();
                    self.replay.begin_episode(starts, masked);
                    let coding = self.agent.action_coding();
                    // rows released at reset are warm-up steps, not decisions
                    let zeros = vec![0.0; self.agent.columns().features.unwrap_or(0)];
                    for h in &released {
                        let a = coding.store(&h.action);
                        let r =
                            stored_reward(h.reward, &self.cfg, &mut self.state.reward_noise_rng);
                        self.replay
                            .push(&hindsight_row(h, &a, r, (&zeros, &zeros), &self.cfg));
                    }
                    if self.agent.columns().features.is_some() {
                        let f = self.agent.features(&view);
                        self.state.pending_features.clear();
                        self.state.pending_features.push_back(f);
                    }
                }
                view
            }
            LoopEnv::Random(env) => {
                let view = env.reset(seed);
                if store {
                    // the K actions of the first view are its start actions
                    self.replay.begin_episode(view.actions.clone(), false);
                }
                view
            }
        }
    }

    /// Where the run stands (agent steps and episodes done).
    pub fn clock(&self) -> Clock {
        self.state.clock
    }
    fn spec_text(&self) -> String {
        match &self.env {
            LoopEnv::Constant(e) => e.name().to_string(),
            LoopEnv::Random(e) => e.name().to_string(),
        }
    }
    /// The replay buffer the loop fills.
    pub fn replay(&self) -> &Replay {
        &self.replay
    }

    /// One env step; returns (return, length) if it ended an episode.
    fn env_step(&mut self) -> Result<Option<(f64, u64)>, RlError> {
        let st = &mut self.state;
        st.clock.step += 1;
        let a = if st.clock.step <= self.cfg.random_steps {
            self.env.space().sample(&mut st.rng)
        } else {
            match (&self.privileged, &self.env) {
                (Some(token), LoopEnv::Constant(env)) => {
                    let pv = env.privileged_view(token);
                    let p = self.agent.privileged().expect("checked in new");
                    p.act_privileged(&self.view, &pv, Mode::Explore, st.clock, &mut st.rng)
                }
                _ => self
                    .agent
                    .act(&self.view, Mode::Explore, st.clock, &mut st.rng),
            }
        };
        let coding = self.agent.action_coding();
        let (next_view, reward, done) = match &mut self.env {
            LoopEnv::Constant(env) => {
                let s = env.step(&a)?;
                let width = self.agent.columns().features;
                if width.is_some() {
                    // the next decision's features first: a row's f_{d+1} may be that view's
                    let f = self.agent.features(&s.view);
                    self.state.pending_features.push_back(f);
                }
                if let Some(h) = &s.hindsight {
                    let stored = coding.store(&h.action);
                    let pending = &mut self.state.pending_features;
                    let zeros = vec![0.0; width.unwrap_or(0)];
                    // a decision's row: its features leave the queue, the next one's are
                    // the queue's front
                    let f = match (width, h.source) {
                        (Some(_), Source::Agent) => pending.pop_front().expect("queued at acting"),
                        _ => zeros.clone(),
                    };
                    let f_next = match (width, h.source) {
                        (Some(_), Source::Agent) => {
                            pending.front().expect("queued at acting").clone()
                        }
                        _ => zeros,
                    };
                    let r = stored_reward(h.reward, &self.cfg, &mut self.state.reward_noise_rng);
                    self.replay
                        .push(&hindsight_row(h, &stored, r, (&f, &f_next), &self.cfg));
                }
                (s.view, s.reward, s.terminated || s.truncated)
            }
            LoopEnv::Random(env) => {
                let s = env.step(&a)?;
                let stored = coding.store(&a);
                self.replay.push(&Row {
                    state: &self.view.observed,
                    action: &stored,
                    reward: stored_reward(s.reward, &self.cfg, &mut self.state.reward_noise_rng),
                    next_state: &s.view.observed,
                    terminated: s.terminated || (self.cfg.truncation_as_terminal && s.truncated),
                    truncated: s.truncated,
                    sampleable: true,
                    delays: view_delays(&self.view),
                    next_delays: view_delays(&s.view),
                    features: &[],
                    next_features: &[],
                });
                (s.view, s.reward, s.terminated || s.truncated)
            }
        };
        let st = &mut self.state;
        st.episode_actions.push(a);
        st.episode_return += reward;
        if !done {
            self.view = next_view;
            return Ok(None);
        }
        self.replay.end_episode();
        let ended = (st.episode_return, st.episode_actions.len() as u64);
        st.clock.episode += 1;
        st.episode_return = 0.0;
        st.episode_actions.clear();
        let episode = st.clock.episode;
        self.view = self.begin_episode(episode, true);
        Ok(Some(ended))
    }

    fn update(&mut self) {
        let st = &mut self.state;
        // β anneals linearly to 1 over training (PER); the learning rate optionally decays
        let frac = st.clock.step as f64 / self.cfg.total_steps as f64;
        if let Some(p) = &self.cfg.per {
            self.replay.set_beta(p.beta0 + (1.0 - p.beta0) * frac);
        }
        self.agent
            .set_lr_fraction(1.0 - (1.0 - self.cfg.lr_final_fraction) * frac);
        let ctx = UpdateContext {
            clock: st.clock,
            update: st.updates,
        };
        self.agent.update(&mut self.replay, ctx, &mut st.rng);
        st.updates += 1;
        st.metric_sums.add(self.agent.metrics(st.clock));
    }
}

impl<A: OffPolicyLearner> Learner for Trainer<A> {
    fn clock(&self) -> Clock {
        self.state.clock
    }
    fn total_steps(&self) -> u64 {
        self.cfg.total_steps
    }
    fn evaluations(&self) -> &[Evaluation] {
        &self.state.evals
    }

    fn run_until(
        &mut self,
        until: u64,
        on_event: &mut dyn FnMut(&dyn Learner, Event) -> Result<(), RlError>,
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
            if clock.step > self.cfg.update_after
                && clock.step.is_multiple_of(self.cfg.train_freq)
                && self.replay.available() >= self.agent.batch_size()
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
                let updates = self.state.metric_sums.take_means();
                self.state.evals.push(eval);
                report_evaluation(self, &updates, on_event)?;
            }
        }
        Ok(())
    }

    /// Writes the learner, the replay and the loop state into `dir` (a fresh folder; see
    /// `checkpoint::write_dir_atomic` for the atomic swap).
    fn save_checkpoint(&self, dir: &Path) -> Result<(), RlError> {
        let agent_dir = dir.join("agent");
        std::fs::create_dir_all(&agent_dir).map_err(|e| RlError::io(&agent_dir, e))?;
        self.agent.save(&agent_dir)?;
        self.replay.save(&dir.join("replay.bin"))?;
        save_json(
            &TrainerFile {
                format: TRAINER_FORMAT.into(),
                version: TRAINER_VERSION,
                env: self.spec_text(),
                state_dim: self.replay.config().state_dim,
                action_dim: self.replay.config().action.stored_dim(),
                state: self.state.clone(),
            },
            &dir.join("trainer.json"),
        )
    }

    /// Continues from the checkpoint in `dir`, written by a run of the same env, learner and
    /// trainer configuration (`total_steps` may differ: a resumed run can be extended).
    fn restore(&mut self, dir: &Path) -> Result<(), RlError> {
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
        let (sd, ad) = (
            self.replay.config().state_dim,
            self.replay.config().action.stored_dim(),
        );
        if (file.state_dim, file.action_dim) != (sd, ad) {
            return Err(bad(format!(
                "written for {} (state size {}, action size {}), this run is {} (state size {sd}, action size {ad})",
                file.env,
                file.state_dim,
                file.action_dim,
                self.spec_text()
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
        // (the replay already holds what they released)
        let state = file.state;
        let mut view = self.begin_episode(state.clock.episode, false);
        for a in &state.episode_actions {
            let (v, done) = match &mut self.env {
                LoopEnv::Constant(env) => {
                    env.step(a).map(|s| (s.view, s.terminated || s.truncated))
                }
                LoopEnv::Random(env) => env.step(a).map(|s| (s.view, s.terminated || s.truncated)),
            }?;
            if done {
                return Err(bad("the current episode's actions end it early: the checkpoint is of another env or seed".into()));
            }
            view = v;
        }
        self.view = view;
        self.state = state;
        Ok(())
    }

    fn policy(&mut self) -> &mut dyn Policy {
        &mut self.agent
    }

    fn load_policy(&mut self, dir: &Path) -> Result<(), RlError> {
        self.agent.load(&dir.join("agent"))
    }

    fn replay(&self) -> Option<&Replay> {
        Some(&self.replay)
    }

    fn firewall(&self) -> String {
        match &self.privileged {
            None => "on".into(),
            Some(p) => format!("privileged acting in training: {}", p.mode()),
        }
    }
}

/// Trains `agent` on `spec` for `cfg.total_steps` steps; returns every evaluation (the last
/// one at `total_steps`).
pub fn train<A: OffPolicyLearner>(
    spec: &EnvSpec,
    agent: A,
    cfg: &OffPolicyConfig,
) -> Result<Vec<Evaluation>, RlError> {
    let mut trainer = Trainer::new(spec, agent, cfg)?;
    trainer.run_until(cfg.total_steps, &mut |_, _| Ok(()))?;
    Ok(trainer.state.evals)
}

/// What a learner for `spec` is built for: the augmented view's size, the true state's
/// size, the action space, and the env's name (for messages).
pub fn agent_dims(spec: &EnvSpec) -> Result<EnvDims, RlError> {
    let inner = spec.build_env()?;
    let state_dim = inner.observation_space().dim();
    let space = inner.action_space();
    let name = inner.name().to_string();
    let a_view = match &space {
        Space::Discrete(n) => *n,
        Space::Box { low, .. } => low.len(),
    };
    let (view_actions, layout) = match &spec.random_delay {
        Some(cfg) => {
            let k = cfg.obs_range.1 + cfg.act_range.1 - 1;
            (k, ViewLayout::Random { buffer_len: k })
        }
        None => {
            // building it validates the delay options against the env
            let env = spec.build_delayed()?;
            (
                env.config().total(),
                ViewLayout::Constant {
                    obs_delay: env.config().obs_delay,
                    action_delay: env.config().action_delay,
                },
            )
        }
    };
    let delay_one_hots = match layout {
        ViewLayout::Random { buffer_len } => 2 * buffer_len,
        ViewLayout::Constant { .. } => 0,
    };
    Ok(EnvDims {
        view_dim: state_dim + view_actions * a_view + delay_one_hots,
        state_dim,
        space,
        name,
        layout,
    })
}

/// A learner behind a box, as the registry builds them.
pub type OffPolicyLearnerBox = Box<dyn OffPolicyLearner>;

/// The sizes a learner is built for (see `agent_dims`).
#[derive(Clone, Debug, PartialEq)]
pub struct EnvDims {
    /// dim x = |S| + Δ·|A| (one-hot |A| for a discrete space); under random delays
    /// |S| + K·|A| + 2K (the delays' one-hots).
    pub view_dim: usize,
    /// The size |S| of the true (undelayed) state, the inner env's observation.
    pub state_dim: usize,
    /// The env's action space.
    pub space: Space,
    /// The env's name, for messages.
    pub name: String,
    /// Constant-delay (obs and action delays) or random-delay (buffer length K) layout of the view.
    pub layout: ViewLayout,
}
