//! Tabular AD-QL — Auxiliary-Delayed Q-learning (Wu et al., ICML 2024, §4; algorithms.md
//! §12.1) and its baseline, plain delayed Q-learning on the augmented state (A-QL).
//!
//! Two tables, updated online from each hindsight transition (x_d, x^τ_d, a, r, x_{d+1},
//! x^τ_{d+1}) the delay layer releases:
//!
//! ```text
//! auxiliary  Q^τ(x^τ, a) += η [r + γ(1 − d) max_a' Q^τ(x^τ', a') − Q^τ(x^τ, a)]
//! AD-QL      Q^Δ(x, a)   += η [r + γ(1 − d) Q^τ(x^τ', argmax_a' Q^Δ(x', a')) − Q^Δ(x, a)]
//! A-QL       Q^Δ(x, a)   += η [r + γ(1 − d) max_a' Q^Δ(x', a') − Q^Δ(x, a)]
//! acting     ε-greedy on Q^Δ(x) (ties broken uniformly); evaluation greedy on Q^Δ, after
//!            every episode, on `eval_episodes` rollouts
//! ```
//!
//! The reference code's behaviour — the greedy candidate is whichever of argmax Q^τ(x^τ) and
//! argmax Q^Δ(x) the auxiliary table values higher, which reads the fresher x^τ — is the
//! privileged protocol `ad-ql-auxiliary-acting` (trainer.privileged_acting). Its update
//! multiplies the bootstrap by d instead of 1 − d and compares a table entry with itself
//! (§20 row 15): we use the formulas above. Unvisited entries are 0.
//!
//! The loop's unit is the **episode** (the paper's): `trainer.total_steps` counts episodes,
//! and the run folder's curves are per episode.

use std::collections::BTreeMap;
use std::path::Path;

use envs::{Action, AgentView, DelayedEnv, EnvSpec, HindsightTransition, Privileged, Source};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::checkpoint::{load_json_checked, save_json};
use crate::learner::{
    Clock, Evaluation, Event, Learner, Mode, Policy, episode_seed, eval_seed, evaluate,
    report_evaluation,
};
use crate::registry::{Actions, Algorithm, CONSTANT_DELAYED, Validate, resolve_typed, typed};

/// The tabular loop's settings (`[trainer]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TabularLoopConfig {
    /// Episodes to train (the loop's unit).
    pub total_steps: u64,
    /// Greedy rollouts after every episode.
    pub eval_episodes: usize,
    /// Seeds the episodes' env resets, the evaluations and the exploration RNG (default 1).
    pub seed: u64,
    /// Act in training with the reference code's rule, which reads the privileged auxiliary view
    /// x^τ (the protocol `ad-ql-auxiliary-acting`; default false, AD-QL only).
    pub privileged_acting: bool,
}

impl Default for TabularLoopConfig {
    /// The AD-RL script: 100 episodes, 10 evaluation rollouts after each.
    fn default() -> Self {
        TabularLoopConfig {
            total_steps: 100,
            eval_episodes: 10,
            seed: 1,
            privileged_acting: false,
        }
    }
}

impl Validate for TabularLoopConfig {
    fn validate(&self) -> Result<(), RlError> {
        if self.total_steps == 0 || self.eval_episodes == 0 {
            return Err(RlError::config(
                "trainer.total_steps (episodes) and trainer.eval_episodes must be >= 1",
            ));
        }
        Ok(())
    }
}

/// A-QL's settings (`[agent]` of `a-ql`): AD-QL's without the auxiliary table.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AqlConfig {
    /// η, the step size of the table update in (0, 1] (default 0.2).
    pub step_size: f64,
    /// ε of ε-greedy exploration in training, in [0, 1] (default 0.1).
    pub epsilon: f64,
    /// γ, the discount factor in [0, 1] (default 1).
    pub gamma: f64,
}

impl Default for AqlConfig {
    fn default() -> Self {
        let d = AdQlConfig::default();
        AqlConfig {
            step_size: d.step_size,
            epsilon: d.epsilon,
            gamma: d.gamma,
        }
    }
}

impl AqlConfig {
    fn tables(&self) -> AdQlConfig {
        AdQlConfig {
            aux_delay: None,
            step_size: self.step_size,
            epsilon: self.epsilon,
            gamma: self.gamma,
        }
    }
}

impl Validate for AqlConfig {
    fn validate(&self) -> Result<(), RlError> {
        self.tables().validate()
    }
}

/// The tables' settings (`[agent]` of `ad-ql`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdQlConfig {
    /// Δτ < Δ (None only for A-QL, which has no auxiliary table).
    pub aux_delay: Option<usize>,
    /// η.
    pub step_size: f64,
    /// ε of ε-greedy exploration in training, in [0, 1] (default 0.1).
    pub epsilon: f64,
    /// γ, the discount factor in [0, 1] (default 1, the AD-RL script's undiscounted return).
    pub gamma: f64,
}

impl Default for AdQlConfig {
    /// The AD-RL script's constants: η 0.2, ε 0.1, γ 1, Δτ = 0.
    fn default() -> Self {
        AdQlConfig {
            aux_delay: Some(0),
            step_size: 0.2,
            epsilon: 0.1,
            gamma: 1.0,
        }
    }
}

impl Validate for AdQlConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: &str| Err(RlError::config(format!("agent.{key}: {why}")));
        if !(self.step_size > 0.0 && self.step_size <= 1.0) {
            return bad("step_size", "must be in (0, 1]");
        }
        if !(0.0..=1.0).contains(&self.epsilon) {
            return bad("epsilon", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        Ok(())
    }
}

/// A Q-table over exactly-keyed observations (the f32 bits of the view), two or more
/// actions, 0 for unseen entries.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct QTable {
    actions: usize,
    /// Saved as (key, values) pairs: JSON keys must be strings.
    #[serde(with = "pairs")]
    entries: BTreeMap<Vec<u32>, Vec<f64>>,
}

mod pairs {
    use std::collections::BTreeMap;

    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    type Map = BTreeMap<Vec<u32>, Vec<f64>>;

    pub fn serialize<S: Serializer>(m: &Map, s: S) -> Result<S::Ok, S::Error> {
        m.iter().collect::<Vec<_>>().serialize(s)
    }
    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Map, D::Error> {
        Ok(Vec::<(Vec<u32>, Vec<f64>)>::deserialize(d)?
            .into_iter()
            .collect())
    }
}

fn key(x: &[f32]) -> Vec<u32> {
    x.iter().map(|v| v.to_bits()).collect()
}

impl QTable {
    /// An empty table over `actions` actions.
    pub fn new(actions: usize) -> Self {
        QTable {
            actions,
            entries: BTreeMap::new(),
        }
    }
    /// Q(x, a), 0 when x was never updated.
    pub fn get(&self, x: &[f32], a: usize) -> f64 {
        self.entries.get(&key(x)).map_or(0.0, |q| q[a])
    }
    /// Q(x, ·), every action's value (zeros when x was never updated).
    pub fn values(&self, x: &[f32]) -> Vec<f64> {
        self.entries
            .get(&key(x))
            .cloned()
            .unwrap_or_else(|| vec![0.0; self.actions])
    }
    fn entry(&mut self, x: &[f32]) -> &mut Vec<f64> {
        let n = self.actions;
        self.entries.entry(key(x)).or_insert_with(|| vec![0.0; n])
    }
    /// The best action; ties broken uniformly (with `rng`), or the first when `rng` is None.
    pub fn argmax(&self, x: &[f32], rng: Option<&mut Xoshiro256PlusPlus>) -> usize {
        let q = self.values(x);
        let best = q.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
        let ties: Vec<usize> = (0..q.len()).filter(|&a| q[a] == best).collect();
        match rng {
            Some(r) if ties.len() > 1 => ties[r.random_range(0..ties.len())],
            _ => ties[0],
        }
    }
    /// max_a Q(x, a) (0 when x was never updated).
    pub fn max(&self, x: &[f32]) -> f64 {
        self.values(x).into_iter().fold(f64::NEG_INFINITY, f64::max)
    }
    /// Entries visited.
    pub fn len(&self) -> usize {
        self.entries.len()
    }
    /// True before any entry has been updated.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }
}

/// The tables and their update rule.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AdQl {
    /// The step size, ε, γ and Δτ the tables learn with.
    pub cfg: AdQlConfig,
    /// Q^Δ(x, ·), the delayed task.
    pub q: QTable,
    /// Q^τ(x^τ, ·), the auxiliary task (AD-QL only).
    pub aux_q: QTable,
}

impl AdQl {
    /// One update from a released transition (the module docs' rules).
    pub fn learn(&mut self, h: &HindsightTransition) {
        let Action::Discrete(a) = h.action else {
            unreachable!("the registry gives tabular learners discrete actions only")
        };
        let (eta, gamma) = (self.cfg.step_size, self.cfg.gamma);
        let live = if h.terminated { 0.0 } else { 1.0 };
        let target = match (&h.aux_view, &h.aux_next_view) {
            (Some(xt), Some(xt_next)) => {
                // auxiliary: r + γ(1 − d) max Q^τ(x^τ', ·)
                let y_tau = h.reward + gamma * live * self.aux_q.max(xt_next);
                let q = &mut self.aux_q.entry(xt)[a];
                *q += eta * (y_tau - *q);
                // AD-QL: r + γ(1 − d) Q^τ(x^τ', argmax Q^Δ(x', ·))
                let a_next = self.q.argmax(&h.next_view, None);
                h.reward + gamma * live * self.aux_q.get(xt_next, a_next)
            }
            // A-QL: r + γ(1 − d) max Q^Δ(x', ·)
            _ => h.reward + gamma * live * self.q.max(&h.next_view),
        };
        let q = &mut self.q.entry(&h.view)[a];
        *q += eta * (target - *q);
    }
}

impl Policy for AdQl {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let x = view.augmented();
        if mode == Mode::Explore && rng.random_bool(self.cfg.epsilon) {
            return Action::Discrete(rng.random_range(0..self.q.actions));
        }
        Action::Discrete(self.q.argmax(&x, Some(rng)))
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct LoopState {
    clock: Clock,
    evals: Vec<Evaluation>,
    rng: Xoshiro256PlusPlus,
    learner: AdQl,
}

/// The tabular run: env, tables, loop state.
pub struct TabularRun {
    spec: EnvSpec,
    cfg: TabularLoopConfig,
    env: DelayedEnv,
    token: Option<Privileged>,
    state: LoopState,
}

impl TabularRun {
    /// A run of AD-QL (`agent.aux_delay` set) or A-QL (unset) on `spec`'s env with empty tables;
    /// errors unless the action space is discrete, Δτ < Δ, and privileged acting comes with an
    /// auxiliary table.
    pub fn new(spec: &EnvSpec, cfg: TabularLoopConfig, agent: AdQlConfig) -> Result<Self, RlError> {
        let mut delay = spec.delay.clone();
        if let Some(tau) = agent.aux_delay {
            if tau >= delay.total() {
                return Err(RlError::config(format!(
                    "agent.aux_delay: Δτ = {tau} must be below the env's delay Δ = {}",
                    delay.total()
                )));
            }
            delay.aux_delay = Some(tau);
        } else if cfg.privileged_acting {
            return Err(RlError::config(
                "trainer.privileged_acting: A-QL (no agent.aux_delay) has no auxiliary table to act with",
            ));
        }
        let env = DelayedEnv::new(spec.build_env()?, delay)?;
        let actions = env.action_space().n().ok_or_else(|| {
            RlError::config(format!(
                "{}: tabular Q-learning needs discrete actions",
                env.name()
            ))
        })?;
        Ok(TabularRun {
            spec: spec.clone(),
            token: cfg
                .privileged_acting
                .then(|| Privileged::grant("ad-ql-auxiliary-acting")),
            state: LoopState {
                clock: Clock::default(),
                evals: Vec::new(),
                rng: Xoshiro256PlusPlus::seed_from_u64(cfg.seed ^ 0x7AB1E),
                learner: AdQl {
                    cfg: agent,
                    q: QTable::new(actions),
                    aux_q: QTable::new(actions),
                },
            },
            cfg,
            env,
        })
    }

    /// The tables learned so far.
    pub fn learner(&self) -> &AdQl {
        &self.state.learner
    }

    /// One training episode; returns (return, decisions).
    fn episode(&mut self) -> Result<(f64, u64), RlError> {
        let st = &mut self.state;
        let mut view = self
            .env
            .reset(Some(episode_seed(self.cfg.seed, st.clock.episode)));
        let (mut ret, mut length) = (0.0, 0);
        loop {
            let a = match &self.token {
                Some(token) if !st.rng.random_bool(st.learner.cfg.epsilon) => {
                    // the reference's greedy candidate: the one Q^τ values higher at x^τ
                    let pv = self.env.privileged_view(token);
                    let xt = pv.aux_view.expect("the env carries the auxiliary view");
                    let a_tau = st.learner.aux_q.argmax(&xt, Some(&mut st.rng));
                    let a_delta = st.learner.q.argmax(&view.augmented(), Some(&mut st.rng));
                    let better =
                        if st.learner.aux_q.get(&xt, a_tau) > st.learner.aux_q.get(&xt, a_delta) {
                            a_tau
                        } else {
                            a_delta
                        };
                    Action::Discrete(better)
                }
                Some(_) => Action::Discrete(st.rng.random_range(0..st.learner.q.actions)),
                None => st.learner.act(&view, Mode::Explore, st.clock, &mut st.rng),
            };
            let step = self.env.step(&a)?;
            if let Some(h) = &step.hindsight
                && h.source == Source::Agent
            {
                st.learner.learn(h);
            }
            ret += step.reward;
            length += 1;
            view = step.view;
            if step.terminated || step.truncated {
                return Ok((ret, length));
            }
        }
    }
}

impl Learner for TabularRun {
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
            let (ret, length) = self.episode()?;
            self.state.clock.step += 1;
            self.state.clock.episode += 1;
            let clock = self.state.clock;
            on_event(
                self,
                Event::Episode {
                    episode: clock.episode,
                    ret,
                    length,
                },
            )?;
            on_event(self, Event::Step)?;
            let eval = evaluate(
                &mut self.state.learner,
                &self.spec,
                self.cfg.eval_episodes,
                eval_seed(self.cfg.seed).wrapping_add(clock.episode << 20),
                clock,
            )?;
            self.state.evals.push(eval);
            let updates = vec![
                ("q_entries".to_string(), self.state.learner.q.len() as f64),
                (
                    "aux_entries".to_string(),
                    self.state.learner.aux_q.len() as f64,
                ),
            ];
            report_evaluation(self, &updates, on_event)?;
        }
        Ok(())
    }
    fn save_checkpoint(&self, dir: &Path) -> Result<(), RlError> {
        save_json(&self.state, &dir.join("tabular.json"))
    }
    fn restore(&mut self, dir: &Path) -> Result<(), RlError> {
        let cfg = &self.state.learner.cfg;
        let state = load_json_checked(&dir.join("tabular.json"), |s: &LoopState| {
            (&s.learner.cfg != cfg)
                .then(|| "the checkpoint's tables were learned with other settings".into())
        })?;
        self.state = state;
        Ok(())
    }
    fn policy(&mut self) -> &mut dyn Policy {
        &mut self.state.learner
    }
    fn load_policy(&mut self, dir: &Path) -> Result<(), RlError> {
        self.restore(dir)
    }
    /// Every 10th episode (the loop evaluates after every one).
    fn checkpoint_due(&self) -> bool {
        self.state.clock.step.is_multiple_of(10)
    }
    fn firewall(&self) -> String {
        match &self.token {
            Some(t) => format!("privileged acting in training: {}", t.mode()),
            None => "on".into(),
        }
    }
}

fn build(
    spec: &EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn Learner>, RlError> {
    let cfg: TabularLoopConfig = typed(trainer, "[trainer]")?;
    let agent: AdQlConfig = typed(agent, "[agent]")?;
    Ok(Box::new(TabularRun::new(spec, cfg, agent)?))
}

fn build_aql(
    spec: &EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn Learner>, RlError> {
    let cfg: TabularLoopConfig = typed(trainer, "[trainer]")?;
    let agent: AqlConfig = typed(agent, "[agent]")?;
    Ok(Box::new(TabularRun::new(spec, cfg, agent.tables())?))
}

/// The registry entry `ad-ql`.
pub static AD_QL: Algorithm = Algorithm {
    name: "ad-ql",
    paper: "Wu et al. 2024, Boosting reinforcement learning with strongly delayed feedback through auxiliary short delays (AD-RL, ICML; algorithms.md §12.1)",
    summary: "AD-QL: tabular Q^Δ bootstrapped from an auxiliary short-delay table Q^τ (agent.aux_delay); the loop counts episodes",
    actions: Actions::Discrete,
    delays: CONSTANT_DELAYED,
    envs: &["adrl-toy"],
    resolve: resolve_typed::<TabularLoopConfig, AdQlConfig>,
    build,
};

/// The registry entry `a-ql`, AD-QL's baseline without the auxiliary table.
pub static A_QL: Algorithm = Algorithm {
    name: "a-ql",
    paper: "the tabular baseline of AD-RL (Wu et al. 2024; algorithms.md §12.1): Q-learning on the augmented state",
    summary: "A-QL: tabular Q-learning on the augmented state x (agent.aux_delay unset); the loop counts episodes",
    actions: Actions::Discrete,
    delays: CONSTANT_DELAYED,
    envs: &["adrl-toy"],
    resolve: resolve_typed::<TabularLoopConfig, AqlConfig>,
    build: build_aql,
};
