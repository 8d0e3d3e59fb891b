//! Constant observation and action delays over any `Env` (see the module docs for the
//! time conventions).

use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::core::{Action, Env, EnvError, Space, check_continuous, discrete_action};

/// How a delayed episode starts, before the history is real (the papers differ; record the
/// choice with the run).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StartPolicy {
    /// AD-RL, VDPO baselines: the missing past actions are uniform random actions (the last Δa
    /// of them are really applied) and ŝ_{t−Δ} := s₀ for t < Δ.
    RandomPad,
    /// BPQL: the wrapper itself executes the no-op action for the first Δ decisions, returns
    /// nothing from them, and hands over once the history is real.
    NoOpWarmup,
    /// VDPO/DFBT transformers: the missing past actions are zero vectors with `mask = false`
    /// (the no-op, or a random action where there is none, is what the action queue applies).
    Masked,
}

/// Stochastic observation delays (algorithms.md §0.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StochasticDelay {
    /// Constant delays only.
    None,
    /// "U(1, k)" (DFBT/VDPO): at each decision Δ_t ~ U{1..k} i.i.d., k = `obs_delay`, and the
    /// agent also receives s_{t−Δ_t} (out-of-order arrival allowed) in `AgentView::fresh`.
    /// Everything else is the conservative constant-k view: s_{t−k} has surely arrived.
    IidStaleness,
}

/// The delays of a [`DelayedEnv`] and how its episodes start (algorithms.md §0.2). Shorthand:
/// [`DelayConfig::observation`] for a pure observation delay.
#[derive(Clone, Debug, PartialEq)]
pub struct DelayConfig {
    /// Δo: steps between a state and its arrival (the bound k under `IidStaleness`).
    pub obs_delay: usize,
    /// Δa: steps between sending an action and its application.
    pub action_delay: usize,
    /// How the views are filled before the history is real.
    pub start: StartPolicy,
    /// Δτ < Δ: also build AD-RL's auxiliary views from the same index in each transition.
    pub aux_delay: Option<usize>,
    /// Whether the observation delay is constant or i.i.d. per decision.
    pub stochastic: StochasticDelay,
}

impl DelayConfig {
    /// A constant observation delay with random padding.
    pub fn observation(delay: usize) -> Self {
        DelayConfig {
            obs_delay: delay,
            action_delay: 0,
            start: StartPolicy::RandomPad,
            aux_delay: None,
            stochastic: StochasticDelay::None,
        }
    }
    /// Δ = Δo + Δa.
    pub fn total(&self) -> usize {
        self.obs_delay + self.action_delay
    }
}

/// What the delayed agent may see at decision `t`.
#[derive(Clone, Debug, PartialEq)]
pub struct AgentView {
    /// The decision index t (0 at reset; counts the agent's decisions, warm-up ones included).
    pub t: usize,
    /// ŝ_{t−Δ}, the newest state that has arrived (s₀ before any has).
    pub observed: Vec<f32>,
    /// a_{t−Δ}, …, a_{t−1}, each encoded (one-hot for a discrete space), oldest first.
    pub actions: Vec<f32>,
    /// For each of the Δ action slots: is it a real past action (false only for `Masked`
    /// padding)?
    pub mask: Vec<bool>,
    /// The delay of `observed`.
    pub delay: usize,
    /// Under `IidStaleness`: this decision's delay Δ_t ∈ 1..=k and ŝ_{t−Δ_t}.
    pub fresh: Option<(usize, Vec<f32>)>,
    /// Under random delays (rlrd, DC/AC): κ, the buffer index (newest = 0) of the action to
    /// be applied next, and β, that of the action that produced `observed`.
    pub kappa_beta: Option<(usize, usize)>,
}

impl AgentView {
    /// The view of an undelayed agent at state `x` (for tests and tools that act on states).
    pub fn of_state(x: &[f32]) -> Self {
        AgentView {
            t: 0,
            observed: x.to_vec(),
            actions: Vec::new(),
            mask: Vec::new(),
            delay: 0,
            fresh: None,
            kappa_beta: None,
        }
    }
    /// The augmented state x_t, flattened: the state, then the actions oldest to newest; under
    /// random delays (rlrd, DC/AC, §9) also the delays as one-hots of the buffer length K:
    /// (s, u, one-hot(α), one-hot(κ)).
    pub fn augmented(&self) -> Vec<f32> {
        let mut x = Vec::with_capacity(self.observed.len() + self.actions.len());
        x.extend_from_slice(&self.observed);
        x.extend_from_slice(&self.actions);
        if let Some((kappa, _)) = self.kappa_beta {
            let k = self.mask.len();
            x.extend((0..k).map(|i| if i == self.delay { 1.0 } else { 0.0 }));
            x.extend((0..k).map(|i| if i == kappa { 1.0 } else { 0.0 }));
        }
        x
    }
}

/// Who chose the action of a hindsight transition.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// One of the Δa start actions applied before the agent's first decision (decision < 0).
    Start,
    /// A no-op of the `NoOpWarmup` start, decisions 0..Δ: the wrapper chose it, not the agent.
    Warmup,
    /// The agent's own decision.
    Agent,
}

/// The true transition of env step `env_step` (decision `decision` = env_step − Δa), released
/// to the learner once its next state has arrived at the agent (decision d + Δ + 1), in env-step
/// order. Every env step of an episode is released exactly once, the start and warm-up steps
/// included (see `source`): replay buffers rebuild the agent's views from these rows, so they
/// need the whole episode. Never give it to the acting policy.
#[derive(Clone, Debug, PartialEq)]
pub struct HindsightTransition {
    /// d = env_step − Δa; negative for the start actions applied before the first decision.
    pub decision: isize,
    /// The env step k at which the action was applied.
    pub env_step: usize,
    /// Whether a start action, a warm-up no-op or the agent chose `action`.
    pub source: Source,
    /// ŝ_d, the true state when a_d was applied.
    pub state: Vec<f32>,
    /// a_d, the action applied at `env_step`.
    pub action: Action,
    /// r_k, the reward of env step k.
    pub reward: f64,
    /// ŝ_{d+1}.
    pub next_state: Vec<f32>,
    /// The env terminated at this step (a true terminal: do not bootstrap through `next_state`).
    pub terminated: bool,
    /// The time limit ended the episode at this step (bootstrap through `next_state`).
    pub truncated: bool,
    /// x_d, the agent's augmented state ([`AgentView::augmented`]) at the decision (empty
    /// for d < 0).
    pub view: Vec<f32>,
    /// x_{d+1}, the agent's augmented state at the next decision (empty for d + 1 < 0).
    pub next_view: Vec<f32>,
    /// x^τ_d, the augmented state with the auxiliary delay Δτ, if configured (empty for
    /// d < 0).
    pub aux_view: Option<Vec<f32>>,
    /// x^τ_{d+1}, the auxiliary-delay augmented state at the next decision, if configured.
    pub aux_next_view: Option<Vec<f32>>,
}

/// One delayed step as the agent experiences it.
#[derive(Clone, Debug, PartialEq)]
pub struct DelayedStep {
    /// What the agent sees at its next decision.
    pub view: AgentView,
    /// The reward of the transition that produced `view.observed` (0 while padding).
    pub reward: f64,
    /// The true termination, arriving with its state.
    pub terminated: bool,
    /// The time-limit truncation, arriving with its state like `terminated`.
    pub truncated: bool,
    /// The learner's transition released at this step, if any.
    pub hindsight: Option<HindsightTransition>,
}

/// The largest total delay a `DelayedEnv` accepts (the views hold Δ actions each).
pub const MAX_DELAY: usize = 100_000;

/// An env with constant observation and action delays.
pub struct DelayedEnv {
    env: Box<dyn Env>,
    cfg: DelayConfig,
    name: String,
    action_space: Space,
    rng: Xoshiro256PlusPlus,
    /// s_0, s_1, … as observed from the env (env time).
    states: Vec<Vec<f32>>,
    /// r_k and (terminated, truncated) of env step k.
    rewards: Vec<f64>,
    flags: Vec<(bool, bool)>,
    /// Actions applied at env steps 0, 1, …
    applied: Vec<Action>,
    /// The Δ start actions standing for decisions −Δ, …, −1.
    pad: Vec<Action>,
    /// Actions sent at decisions 0, 1, …
    sent: Vec<Action>,
    t: usize,
    /// The first decision the agent takes itself (Δ after a no-op warm-up).
    first_decision: usize,
    episode_over: bool,
    /// Transitions released by the warm-up steps inside `reset`.
    reset_released: Vec<HindsightTransition>,
}

/// The opt-in for privileged acting (DIDA's expert, the reference codes' fresher acting of
/// AD-RL and VDPO; algorithms.md §0.2 "firewall"). Holding one is what lets a caller read
/// the true current state through `DelayedEnv::privileged_view`; a normal policy only ever
/// receives an `AgentView`. The mode names the protocol, so a run records which one
/// produced its numbers.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Privileged {
    mode: &'static str,
}

impl Privileged {
    /// Opens privileged acting for the named protocol (e.g. `"dida-expert"`). The training
    /// loop calls this only when the run's config enables that protocol.
    pub fn grant(mode: &'static str) -> Self {
        Privileged { mode }
    }
    /// The protocol name given to [`Privileged::grant`], recorded with the run.
    pub fn mode(&self) -> &'static str {
        self.mode
    }
}

/// What privileged acting may read at decision t (see `Privileged`).
#[derive(Clone, Debug, PartialEq)]
pub struct PrivilegedView {
    /// The env's current true state (env time s_t: with an action delay Δa that is ŝ_{t−Δa},
    /// since the state the action will meet has not been produced yet).
    pub state: Vec<f32>,
    /// x^τ_t, the auxiliary shorter-delay view, if the env is configured with one.
    pub aux_view: Option<Vec<f32>>,
}

impl DelayedEnv {
    /// Wraps `env` with the delays of `cfg`; the result must be reset before the first step.
    /// Errors if Δ exceeds [`MAX_DELAY`] or reaches the env's time limit, if `IidStaleness` has
    /// Δo = 0, if the auxiliary delay is not below Δ, or if `NoOpWarmup` is asked of an env
    /// without a no-op action.
    pub fn new(env: Box<dyn Env>, cfg: DelayConfig) -> Result<Self, EnvError> {
        let name = format!(
            "{} (delay {}+{})",
            env.name(),
            cfg.obs_delay,
            cfg.action_delay
        );
        let bad = |m: String| {
            Err(EnvError::InvalidConfig {
                env: name.clone(),
                message: m,
            })
        };
        if cfg.total() > MAX_DELAY {
            return bad(format!(
                "delay {} is beyond delayrl's bound of {MAX_DELAY} steps (every view holds Δ actions)",
                cfg.total()
            ));
        }
        if let Some(limit) = env.max_episode_steps()
            && cfg.total() >= limit
        {
            return bad(format!(
                "delay {} must be below the time limit of {limit} steps: the agent would never receive a state of its episode",
                cfg.total()
            ));
        }
        if cfg.stochastic == StochasticDelay::IidStaleness && cfg.obs_delay == 0 {
            return bad("i.i.d. staleness U(1, k) needs an observation delay bound k >= 1".into());
        }
        if let Some(tau) = cfg.aux_delay
            && tau >= cfg.total().max(1)
        {
            return bad(format!(
                "auxiliary delay {tau} must be smaller than the delay {}",
                cfg.total()
            ));
        }
        if cfg.start == StartPolicy::NoOpWarmup && env.noop_action().is_none() && cfg.total() > 0 {
            return bad(format!(
                "{} has no no-op action, so it cannot start with a no-op warm-up",
                env.name()
            ));
        }
        let action_space = env.action_space();
        Ok(DelayedEnv {
            env,
            cfg,
            name,
            action_space,
            rng: Xoshiro256PlusPlus::seed_from_u64(0),
            states: Vec::new(),
            rewards: Vec::new(),
            flags: Vec::new(),
            applied: Vec::new(),
            pad: Vec::new(),
            sent: Vec::new(),
            t: 0,
            first_decision: 0,
            episode_over: true,
            reset_released: Vec::new(),
        })
    }

    /// The inner env's name with the delays, e.g. `Pendulum-v1 (delay 3+2)` (Δo + Δa).
    pub fn name(&self) -> &str {
        &self.name
    }
    /// The delay configuration the env was built with.
    pub fn config(&self) -> &DelayConfig {
        &self.cfg
    }
    /// The inner env's action space (the agent sends actions from it, undelayed in shape).
    pub fn action_space(&self) -> &Space {
        &self.action_space
    }
    /// The wrapped env, e.g. for its spaces, `figure` or `optimal_return`.
    pub fn inner(&self) -> &dyn Env {
        self.env.as_ref()
    }
    /// Length of one encoded action (`|A|` one-hot for discrete).
    pub fn action_encoding_dim(&self) -> usize {
        match &self.action_space {
            Space::Discrete(n) => *n,
            Space::Box { low, .. } => low.len(),
        }
    }
    /// dim x_t = |S| + Δ·|A|.
    pub fn augmented_dim(&self) -> usize {
        self.env.observation_space().dim() + self.cfg.total() * self.action_encoding_dim()
    }

    fn random_action(&mut self) -> Action {
        self.action_space.sample(&mut self.rng)
    }

    fn encode(&self, a: &Action, out: &mut Vec<f32>) {
        match (a, &self.action_space) {
            (Action::Discrete(i), Space::Discrete(n)) => {
                out.extend((0..*n).map(|k| if k == *i { 1.0 } else { 0.0 }))
            }
            (a, _) => out.extend(a.to_f64().iter().map(|&v| v as f32)),
        }
    }

    /// The action of decision `d` (negative: a start action).
    fn action_at(&self, d: isize) -> &Action {
        let delta = self.cfg.total() as isize;
        if d < 0 {
            &self.pad[(d + delta) as usize]
        } else {
            &self.sent[d as usize]
        }
    }

    /// ŝ_j = s_{j+Δa}, clamped into the history (s₀ stands for negative indices).
    fn effective_state(&self, j: isize) -> &[f32] {
        let k = (j + self.cfg.action_delay as isize).max(0) as usize;
        &self.states[k.min(self.states.len() - 1)]
    }

    /// x_t with delay `delay` (Δ for the agent, Δτ for the auxiliary view): state ŝ_{t−delay}
    /// and the actions of decisions t−delay … t−1.
    fn view_at(&self, t: usize, delay: usize) -> AgentView {
        let t = t as isize;
        let dl = delay as isize;
        let mut actions = Vec::with_capacity(delay * self.action_encoding_dim());
        let mut mask = Vec::with_capacity(delay);
        for d in t - dl..t {
            let padding = d < 0 && self.cfg.start == StartPolicy::Masked;
            if padding {
                actions.extend(std::iter::repeat_n(0.0, self.action_encoding_dim()));
            } else {
                self.encode(self.action_at(d), &mut actions);
            }
            mask.push(!padding);
        }
        AgentView {
            t: t as usize,
            observed: self.effective_state(t - dl).to_vec(),
            actions,
            mask,
            delay,
            fresh: None,
            kappa_beta: None,
        }
    }

    /// Starts an episode and returns the agent's first view.
    pub fn reset(&mut self, seed: Option<u64>) -> AgentView {
        if let Some(s) = seed {
            self.rng = Xoshiro256PlusPlus::seed_from_u64(s ^ 0xD1B5_4A32_D192_ED03);
        }
        let s0 = self.env.reset(seed);
        self.states = vec![s0];
        self.rewards.clear();
        self.flags.clear();
        self.applied.clear();
        self.sent.clear();
        self.t = 0;
        self.episode_over = false;
        let delta = self.cfg.total();
        let noop = self.env.noop_action();
        self.pad = (0..delta)
            .map(|_| match (self.cfg.start, &noop) {
                (StartPolicy::NoOpWarmup, Some(a)) => a.clone(),
                (StartPolicy::Masked, Some(a)) => a.clone(),
                _ => self.random_action(),
            })
            .collect();
        self.first_decision = 0;
        self.reset_released.clear();
        if self.cfg.start == StartPolicy::NoOpWarmup && delta > 0 {
            let noop = noop.expect("checked in new");
            for _ in 0..delta {
                // warm-up decisions are real steps; the agent gets nothing of them, the
                // learner their transitions (flagged) once they arrive
                match self.step(&noop) {
                    Ok(s) => self.reset_released.extend(s.hindsight),
                    Err(_) => break,
                }
                if self.episode_over {
                    break;
                }
            }
            self.first_decision = self.t;
        }
        self.agent_view()
    }

    /// The transitions released during `reset` (only under `NoOpWarmup` with an action delay:
    /// the start actions' env steps arrive during the warm-up). Taking them empties the list.
    pub fn take_reset_hindsight(&mut self) -> Vec<HindsightTransition> {
        std::mem::take(&mut self.reset_released)
    }

    /// The Δ start actions that stand for decisions −Δ … −1 in the views, encoded as in
    /// `AgentView::actions` (zeros under `Masked`), and whether they are masked padding. The
    /// agent has them all in its first view; replay buffers keep them per episode to rebuild
    /// views from indices.
    pub fn start_actions(&self) -> (Vec<f32>, bool) {
        let masked = self.cfg.start == StartPolicy::Masked;
        let mut out = Vec::with_capacity(self.pad.len() * self.action_encoding_dim());
        for a in &self.pad {
            if masked {
                out.extend(std::iter::repeat_n(0.0, self.action_encoding_dim()));
            } else {
                self.encode(a, &mut out);
            }
        }
        (out, masked)
    }

    /// The first decision the agent takes itself (Δ after a no-op warm-up, else 0).
    pub fn first_decision(&self) -> usize {
        self.first_decision
    }

    /// What a privileged protocol may see at the current decision t: the true current state
    /// ŝ_t (the newest the env has produced for this decision) and, if configured, the
    /// auxiliary view x^τ_t. Only the `Privileged` token opens it, and only the training loop
    /// constructs one, when the run's config names a privileged mode.
    pub fn privileged_view(&self, _token: &Privileged) -> PrivilegedView {
        let t = self.t as isize;
        PrivilegedView {
            state: self.effective_state(t).to_vec(),
            aux_view: self
                .cfg
                .aux_delay
                .map(|tau| self.view_at(self.t, tau).augmented()),
        }
    }

    /// The agent's view at the current decision, with a fresh observation under `IidStaleness`.
    fn agent_view(&mut self) -> AgentView {
        let mut v = self.view_at(self.t, self.cfg.total());
        if self.cfg.stochastic == StochasticDelay::IidStaleness && self.cfg.obs_delay > 0 {
            let d = self.rng.random_range(1..=self.cfg.obs_delay);
            let j = self.t as isize - d as isize - self.cfg.action_delay as isize;
            v.fresh = Some((d, self.effective_state(j).to_vec()));
        }
        v
    }

    fn validate(&self, a: &Action) -> Result<(), EnvError> {
        match &self.action_space {
            Space::Discrete(n) => discrete_action(&self.name, a, *n).map(|_| ()),
            Space::Box { low, .. } => check_continuous(&self.name, a, low.len()),
        }
    }

    /// Sends `action` at the current decision; returns what the agent receives next.
    pub fn step(&mut self, action: &Action) -> Result<DelayedStep, EnvError> {
        if self.episode_over {
            return Err(EnvError::NeedsReset {
                env: self.name.clone(),
            });
        }
        self.validate(action)?;
        let (delta, dobs) = (self.cfg.total(), self.cfg.obs_delay);
        self.sent.push(action.clone());
        let env_done = self.flags.last().is_some_and(|&(d, tr)| d || tr);
        if !env_done {
            // the action applied now was sent Δa decisions ago (a start action before that)
            let k = self.applied.len() as isize;
            let a = self.action_at(k - self.cfg.action_delay as isize).clone();
            let step = match self.env.step(&a) {
                Ok(s) => s,
                Err(e) => {
                    self.sent.pop();
                    return Err(e);
                }
            };
            self.applied.push(a);
            self.states.push(step.obs);
            self.rewards.push(step.reward);
            self.flags.push((step.terminated, step.truncated));
        }
        self.t += 1;
        let t = self.t;
        // what arrives now: the state of env step t − Δo, with its transition's reward and flags
        let (reward, terminated, truncated) = match t.checked_sub(dobs + 1) {
            Some(k) if k < self.rewards.len() => {
                (self.rewards[k], self.flags[k].0, self.flags[k].1)
            }
            _ => (0.0, false, false),
        };
        if terminated || truncated {
            self.episode_over = true;
        }
        // what the learner may have now: env step t − Δo − 1, whose next state just arrived
        let hindsight = t.checked_sub(dobs + 1).and_then(|k| self.transition(k));
        let _ = delta;
        Ok(DelayedStep {
            view: self.agent_view(),
            reward,
            terminated,
            truncated,
            hindsight,
        })
    }

    /// The true transition of env step `k` (decision k − Δa), if it happened.
    fn transition(&self, k: usize) -> Option<HindsightTransition> {
        if k >= self.rewards.len() {
            return None;
        }
        let delta = self.cfg.total();
        let d = k as isize - self.cfg.action_delay as isize;
        let source = if d < 0 {
            Source::Start
        } else if (d as usize) < self.first_decision {
            Source::Warmup
        } else {
            Source::Agent
        };
        let view = |t: isize, delay: usize| {
            if t < 0 {
                Vec::new()
            } else {
                self.view_at(t as usize, delay).augmented()
            }
        };
        let aux = |t: isize| self.cfg.aux_delay.map(|tau| view(t, tau));
        Some(HindsightTransition {
            decision: d,
            env_step: k,
            source,
            state: self.states[k].clone(),
            action: self.applied[k].clone(),
            reward: self.rewards[k],
            next_state: self.states[k + 1].clone(),
            terminated: self.flags[k].0,
            truncated: self.flags[k].1,
            view: view(d, delta),
            next_view: view(d + 1, delta),
            aux_view: aux(d),
            aux_next_view: aux(d + 1),
        })
    }
}
