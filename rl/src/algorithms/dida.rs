//! DIDA — Delayed Imitation with Dataset Aggregation (Liotet, Maran, Bisi & Restelli,
//! ICML 2022, "Delayed reinforcement learning by imitation"; algorithms.md §10).
//!
//! A delay-free expert π_E (SAC trained on the undelayed env, here or in a run folder) is
//! imitated by a delayed policy π_θ(x) on the augmented state, with DAgger:
//!
//! ```text
//! for round k = 1 … R:
//!     collect `steps_per_round` steps in trajectories of ≤ `trajectory_length`:
//!         execute a_E(s_t) with probability β_k (the expert sees the true current state:
//!         privileged acting, `dida-expert-acting`), else π_θ(x_t)
//!         label x_t with a_E(s_t) + N(0, σ²)   (s_t arrives in hindsight: no privilege)
//!     aggregate the pairs with every earlier round's
//!     fit: `epochs` shuffled passes over the dataset (the code: one), batches of 32,
//!          L = Σ_b Σ_j |π_θ(x_b)_j − a_E,bj|  (L1, summed), RMSprop(1e-3, α 0.9, ε 1e-10)
//!     evaluate π_θ on the delayed env
//! ```
//!
//! β routines: `default` [1, 0, 0, …], `linear` 1 → 0, `bc` all ones, `no_undelayed` the
//! default with round 1 labelled from the delayed observation instead of the true state.
//! Deviations from the reference code (algorithms.md §20 #10, notes #27, #30): the true state
//! comes from the delay layer's generic privileged view (not Pendulum's internals), only
//! filled samples are labelled, and the expert acts deterministically (`stochastic_expert`
//! restores its sampled actions).

use std::path::{Path, PathBuf};

use autograd::{Float, Graph, Tensor, Var};
use envs::{Action, AgentView, DelayedEnv, EnvSpec, Privileged, Space};
use nn::heads::standard_normal;
use nn::optim::{Optimizer, RmsProp, RmsPropConfig};
use nn::{Activation, Mlp, MlpConfig};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::algorithms::sac::Sac;
use crate::checkpoint::{Archive, load_json, save_json};
use crate::common::{load_net, save_net};
use crate::learner::{
    Clock, Evaluation, Event, Learner, Mode, Policy, episode_seed, eval_seed, evaluate,
    report_evaluation,
};
use crate::registry::{Actions, Algorithm, CONSTANT_DELAYED, Validate, typed};
use crate::run::RunConfig;
use crate::trainer::agent_dims;

/// Where the expert comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Expert {
    /// Train SAC (its preset for the env) on the undelayed env for `steps` steps first.
    Train {
        /// Env steps of the expert's SAC training (≥ 1).
        steps: u64,
    },
    /// A finished `delayrl train --algo sac` run folder of the same env, undelayed.
    Run {
        /// The folder of a finished, undelayed `sac` run on the same env (its checkpoint is
        /// loaded).
        path: PathBuf,
    },
}

/// The β routine: the probability of executing the expert's action in each round.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BetaRoutine {
    /// β = 1 in round 1, 0 afterwards (DIDA's default).
    Default,
    /// β falling linearly from 1 in the first round to 0 in the last (1 throughout with a single
    /// round).
    Linear,
    /// β = 1 in every round: behaviour cloning of the expert.
    Bc,
    /// The default routine, with round 1 labelled from the delayed observation instead of the true
    /// state (the "no undelayed data" ablation).
    NoUndelayed,
}

impl BetaRoutine {
    /// β_k of round `round` (0-based) out of `rounds`.
    pub fn beta(self, round: usize, rounds: usize) -> f64 {
        match self {
            BetaRoutine::Default | BetaRoutine::NoUndelayed => {
                if round == 0 {
                    1.0
                } else {
                    0.0
                }
            }
            BetaRoutine::Linear if rounds > 1 => 1.0 - round as f64 / (rounds - 1) as f64,
            BetaRoutine::Linear | BetaRoutine::Bc => 1.0,
        }
    }
}

/// The DAgger loop's settings (`[trainer]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DaggerConfig {
    /// Env steps of data collection, `steps_per_round` per round.
    pub total_steps: u64,
    /// Env steps collected per DAgger round (default 1,000).
    pub steps_per_round: u64,
    /// The longest trajectory of a collection, in env steps (default 250).
    pub trajectory_length: usize,
    /// Delayed-env rollouts of π_θ after each round (default 10).
    pub eval_episodes: usize,
    /// Seeds the collection episodes, the evaluations, the label noise and the fits (default 1).
    pub seed: u64,
    /// Let the expert act on the true state during collection (β_k > 0 needs it).
    pub privileged_acting: bool,
}

impl Default for DaggerConfig {
    /// DIDA's code: 4 rounds of 1,000 steps, trajectories of 250.
    fn default() -> Self {
        DaggerConfig {
            total_steps: 4_000,
            steps_per_round: 1_000,
            trajectory_length: 250,
            eval_episodes: 10,
            seed: 1,
            privileged_acting: true,
        }
    }
}

impl Validate for DaggerConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: &str| Err(RlError::config(format!("trainer.{key}: {why}")));
        if self.steps_per_round == 0 {
            return bad("steps_per_round", "must be >= 1");
        }
        if self.total_steps == 0 || !self.total_steps.is_multiple_of(self.steps_per_round) {
            return bad(
                "total_steps",
                "must be a positive multiple of steps_per_round (whole rounds)",
            );
        }
        if self.trajectory_length == 0 {
            return bad("trajectory_length", "must be >= 1");
        }
        if self.eval_episodes == 0 {
            return bad("eval_episodes", "must be >= 1");
        }
        Ok(())
    }
}

/// DIDA's own settings (`[agent]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DidaConfig {
    /// Where the delay-free expert comes from (default: train SAC for 20,000 steps first).
    pub expert: Expert,
    /// The β routine (default `default`: the expert acts in round 1 only).
    pub beta: BetaRoutine,
    /// σ of the Gaussian noise added to the expert's labels.
    pub label_noise: f64,
    /// The expert's actions are samples of its policy (the reference code) instead of its
    /// mean action.
    pub stochastic_expert: bool,
    /// Hidden sizes of π_θ's MLP (ReLU, linear output; default `[100, 100]`).
    pub hidden: Vec<usize>,
    /// RMSprop's learning rate (default 1e-3).
    pub lr: f64,
    /// RMSprop's smoothing α.
    pub decay: f64,
    /// RMSprop's ε (default 1e-10).
    pub eps: f64,
    /// (x, label) pairs per gradient step (default 32).
    pub batch_size: usize,
    /// Shuffled passes over the aggregated dataset after each round (the code makes one).
    pub epochs: usize,
}

impl Default for DidaConfig {
    fn default() -> Self {
        DidaConfig {
            expert: Expert::Train { steps: 20_000 },
            beta: BetaRoutine::Default,
            label_noise: 0.0,
            stochastic_expert: false,
            hidden: vec![100, 100],
            lr: 1e-3,
            decay: 0.9,
            eps: 1e-10,
            batch_size: 32,
            epochs: 1,
        }
    }
}

impl Validate for DidaConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: &str| Err(RlError::config(format!("agent.{key}: {why}")));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", "needs at least one layer, every size >= 1");
        }
        if !(self.lr > 0.0 && self.lr.is_finite() && self.eps > 0.0) {
            return bad("lr", "lr and eps must be positive numbers");
        }
        if !(0.0..1.0).contains(&self.decay) {
            return bad("decay", "must be in [0, 1)");
        }
        if !(self.label_noise >= 0.0 && self.label_noise.is_finite()) {
            return bad("label_noise", "must be >= 0");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be >= 1");
        }
        if self.epochs == 0 {
            return bad("epochs", "must be >= 1");
        }
        if let Expert::Train { steps: 0 } = self.expert {
            return bad("expert.steps", "must be >= 1");
        }
        Ok(())
    }
}

/// The L1 imitation loss Σ_b Σ_j |π_θ(x_b)_j − label_bj|.
pub fn l1_loss<'a, T: Float>(g: &mut Graph<'a, T>, policy: &'a Mlp<T>, x: Var, labels: Var) -> Var {
    let out = policy.forward(g, x);
    let d = g.sub(out, labels);
    let a = g.abs(d);
    g.sum(a)
}

/// The delayed policy: π_θ(x) an MLP with a linear output (actions outside the box are the
/// env's to clip).
pub struct DelayedPolicy {
    /// π_θ: the MLP from the augmented state to the action (ReLU hidden layers, linear output).
    pub net: Mlp,
}

impl Policy for DelayedPolicy {
    fn act(&mut self, view: &AgentView, _: Mode, _: Clock, _: &mut Xoshiro256PlusPlus) -> Action {
        let x = view.augmented();
        let mut g = Graph::inference();
        let xv = g.constant(Tensor::from_vec([1, x.len()], x));
        let a = self.net.forward(&mut g, xv);
        Action::F32(g.data(a).to_vec())
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
struct DaggerState {
    clock: Clock,
    round: usize,
    evals: Vec<Evaluation>,
    rng: Xoshiro256PlusPlus,
    /// Loss of the latest fit (mean per sample), for the logs.
    last_loss: f64,
    expert_return: f64,
}

/// A DIDA run: the expert, the delayed policy, the aggregated dataset and the loop state.
pub struct Dida {
    spec: EnvSpec,
    loop_cfg: DaggerConfig,
    cfg: DidaConfig,
    expert: Option<Sac>,
    policy: DelayedPolicy,
    opt: RmsProp,
    /// Aggregated (x, label) pairs, flattened.
    inputs: Vec<f32>,
    labels: Vec<f32>,
    view_dim: usize,
    action_dim: usize,
    token: Option<Privileged>,
    state: DaggerState,
}

impl Dida {
    /// A DIDA run on `spec`'s delayed env, seeded by `loop_cfg.seed`; errors on a discrete action
    /// space, when the β routine executes the expert without `privileged_acting`, or when
    /// `Expert::Run`'s folder does not hold a fitting SAC run.
    pub fn new(spec: &EnvSpec, loop_cfg: DaggerConfig, cfg: DidaConfig) -> Result<Self, RlError> {
        let dims = agent_dims(spec)?;
        let Space::Box { low, .. } = &dims.space else {
            return Err(RlError::config(format!(
                "{}: DIDA needs a continuous (box) action space",
                dims.name
            )));
        };
        let rounds = (loop_cfg.total_steps / loop_cfg.steps_per_round) as usize;
        let needs_expert_acting = (0..rounds).any(|k| cfg.beta.beta(k, rounds) > 0.0);
        if needs_expert_acting && !loop_cfg.privileged_acting {
            return Err(RlError::config(format!(
                "agent.beta = {:?} executes the expert on the true state: set trainer.privileged_acting = true (or beta routine without expert acting)",
                cfg.beta
            )));
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(loop_cfg.seed);
        let sizes: Vec<usize> = std::iter::once(dims.view_dim)
            .chain(cfg.hidden.iter().copied())
            .chain([low.len()])
            .collect();
        let net: Mlp = MlpConfig::new(&sizes)
            .hidden(Activation::Relu)
            .build(&mut rng);
        let opt = RmsProp::new(
            &net,
            RmsPropConfig {
                alpha: cfg.decay,
                eps: cfg.eps,
                ..RmsPropConfig::lr(cfg.lr)
            },
        );
        let expert = match &cfg.expert {
            Expert::Run { path } => Some(load_expert(spec, path)?),
            Expert::Train { .. } => None,
        };
        Ok(Dida {
            spec: spec.clone(),
            token: loop_cfg
                .privileged_acting
                .then(|| Privileged::grant("dida-expert-acting")),
            state: DaggerState {
                clock: Clock::default(),
                round: 0,
                evals: Vec::new(),
                rng: Xoshiro256PlusPlus::seed_from_u64(loop_cfg.seed ^ 0xD1DA),
                last_loss: 0.0,
                expert_return: f64::NAN,
            },
            loop_cfg,
            view_dim: dims.view_dim,
            action_dim: low.len(),
            cfg,
            expert,
            policy: DelayedPolicy { net },
            opt,
            inputs: Vec::new(),
            labels: Vec::new(),
        })
    }

    /// The expert's action at true state `s`.
    fn expert_action(&mut self, s: &[f32]) -> Vec<f32> {
        let mode = if self.cfg.stochastic_expert {
            Mode::Explore
        } else {
            Mode::Greedy
        };
        let expert = self
            .expert
            .as_mut()
            .expect("the expert exists from the first round on");
        match expert.act(
            &AgentView::of_state(s),
            mode,
            self.state.clock,
            &mut self.state.rng,
        ) {
            Action::F32(a) => a,
            other => other.to_f64().iter().map(|&v| v as f32).collect(),
        }
    }

    /// An untrained expert of the right shape (SAC's preset for the undelayed env).
    fn fresh_expert(&self) -> Result<Sac, RlError> {
        let base = undelayed(&self.spec);
        let cfg = RunConfig::preset("sac", &base)?;
        let spec = EnvSpec::parse(&base)?;
        Sac::for_env(
            &agent_dims(&spec)?,
            typed(&cfg.agent, "[agent]")?,
            self.loop_cfg.seed,
        )
    }

    /// Trains the expert (SAC's preset for the undelayed env) when the config asks for it.
    fn ensure_expert(&mut self) -> Result<(), RlError> {
        if self.expert.is_some() {
            return Ok(());
        }
        let Expert::Train { steps } = self.cfg.expert.clone() else {
            unreachable!("a run-folder expert is loaded in new")
        };
        let base = undelayed(&self.spec);
        let mut cfg = RunConfig::preset("sac", &base)?;
        cfg.set_total_steps(steps);
        cfg.set_seed(self.loop_cfg.seed);
        cfg.set_trainer("eval_every", steps as i64);
        cfg.resolve()?;
        let spec = EnvSpec::parse(&base)?;
        let trainer_cfg: crate::trainer::OffPolicyConfig = typed(&cfg.trainer, "[trainer]")?;
        let sac_cfg = typed(&cfg.agent, "[agent]")?;
        let sac = Sac::for_env(&agent_dims(&spec)?, sac_cfg, self.loop_cfg.seed)?;
        let mut t = crate::trainer::Trainer::new(&spec, sac, &trainer_cfg)?;
        t.run_until(steps, &mut |_, _| Ok(()))?;
        self.state.expert_return = t.evaluations().last().map_or(f64::NAN, |e| e.mean);
        self.expert = Some(t.agent);
        Ok(())
    }

    /// One DAgger round: collect, aggregate, fit.
    fn round(
        &mut self,
        on_event: &mut dyn FnMut(&dyn Learner, Event) -> Result<(), RlError>,
    ) -> Result<(), RlError> {
        let rounds = (self.loop_cfg.total_steps / self.loop_cfg.steps_per_round) as usize;
        let k = self.state.round;
        let beta = self.cfg.beta.beta(k, rounds);
        let label_delayed = self.cfg.beta == BetaRoutine::NoUndelayed && k == 0;
        let mut env: DelayedEnv = self.spec.build_delayed()?;
        let mut collected = 0;
        let mut trajectory = 0u64;
        while collected < self.loop_cfg.steps_per_round {
            let seed = episode_seed(self.loop_cfg.seed, (k as u64) << 32 | trajectory);
            trajectory += 1;
            let mut view = env.reset(Some(seed));
            let mut ret = 0.0;
            let mut length = 0;
            let mut hindsight = env.take_reset_hindsight();
            // x_d of every decision, until its label can be computed from ŝ_d in hindsight
            let mut pending: std::collections::VecDeque<(usize, Vec<f32>)> = Default::default();
            loop {
                let use_expert = beta > 0.0 && self.state.rng.random_bool(beta);
                let a = if use_expert {
                    let token = self.token.as_ref().expect("checked in new");
                    let s = env.privileged_view(token).state;
                    Action::F32(self.expert_action(&s))
                } else {
                    let clock = self.state.clock;
                    self.policy
                        .act(&view, Mode::Explore, clock, &mut self.state.rng)
                };
                if label_delayed {
                    // round 1 of `no_undelayed`: the expert labels from the delayed state
                    let label = self.expert_action(&view.observed);
                    self.push_pair(view.augmented(), label);
                } else {
                    pending.push_back((view.t, view.augmented()));
                }
                let step = env.step(&a)?;
                hindsight.extend(step.hindsight);
                // label every decision whose true state has arrived
                for h in hindsight.drain(..) {
                    if h.decision < 0 {
                        continue;
                    }
                    while let Some((t, _)) = pending.front() {
                        if (*t as isize) < h.decision {
                            pending.pop_front();
                        } else {
                            break;
                        }
                    }
                    if let Some((t, _)) = pending.front()
                        && *t as isize == h.decision
                    {
                        let (_, x) = pending.pop_front().unwrap();
                        let label = self.expert_action(&h.state);
                        self.push_pair(x, label);
                    }
                }
                self.state.clock.step += 1;
                collected += 1;
                ret += step.reward;
                length += 1;
                on_event(self, Event::Step)?;
                view = step.view;
                if step.terminated
                    || step.truncated
                    || length >= self.loop_cfg.trajectory_length
                    || collected >= self.loop_cfg.steps_per_round
                {
                    break;
                }
            }
            self.state.clock.episode += 1;
            on_event(
                self,
                Event::Episode {
                    episode: self.state.clock.episode,
                    ret,
                    length: length as u64,
                },
            )?;
        }
        for _ in 0..self.cfg.epochs {
            self.fit();
        }
        self.state.round += 1;
        Ok(())
    }

    fn push_pair(&mut self, x: Vec<f32>, mut label: Vec<f32>) {
        if self.cfg.label_noise > 0.0 {
            let n: Tensor = standard_normal([label.len()], &mut self.state.rng);
            for (l, e) in label.iter_mut().zip(n.data()) {
                *l += self.cfg.label_noise as f32 * e;
            }
        }
        self.inputs.extend(x);
        self.labels.extend(label);
    }

    /// One shuffled pass of L1 fitting over the aggregated dataset (`last_loss`: its mean).
    fn fit(&mut self) {
        let n = self.labels.len() / self.action_dim;
        if n == 0 {
            return;
        }
        let mut order: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let j = self.state.rng.random_range(0..=i);
            order.swap(i, j);
        }
        let (vd, ad) = (self.view_dim, self.action_dim);
        let mut total = 0.0;
        for chunk in order.chunks(self.cfg.batch_size) {
            let b = chunk.len();
            let mut x = Vec::with_capacity(b * vd);
            let mut y = Vec::with_capacity(b * ad);
            for &i in chunk {
                x.extend_from_slice(&self.inputs[i * vd..(i + 1) * vd]);
                y.extend_from_slice(&self.labels[i * ad..(i + 1) * ad]);
            }
            let (xt, yt) = (Tensor::from_vec([b, vd], x), Tensor::from_vec([b, ad], y));
            let grads = {
                let mut g = Graph::new();
                let (xv, yv) = (g.constant_ref(&xt), g.constant_ref(&yt));
                let loss = l1_loss(&mut g, &self.policy.net, xv, yv);
                total += g.item(loss) as f64;
                g.backward(loss)
            };
            self.opt.step(&mut self.policy.net, &grads);
        }
        self.state.last_loss = total / n as f64;
    }
}

/// The env spec without its delay options (the expert's env).
fn undelayed(spec: &EnvSpec) -> String {
    let opts: Vec<String> = spec
        .options
        .iter()
        .map(|(k, v)| format!("{k}={v}"))
        .collect();
    if opts.is_empty() {
        spec.name.clone()
    } else {
        format!("{}:{}", spec.name, opts.join(","))
    }
}

/// A SAC expert from a finished run folder of the same env without delay.
fn load_expert(spec: &EnvSpec, path: &Path) -> Result<Sac, RlError> {
    let cfg = crate::run::saved_config(path)
        .map_err(|e| RlError::config(format!("agent.expert.path {}: {e}", path.display())))?;
    let expert_spec = EnvSpec::parse(&cfg.env)?;
    if cfg.algo != "sac" || expert_spec.name != spec.name || expert_spec.delay.total() != 0 {
        return Err(RlError::config(format!(
            "agent.expert.path {}: needs an undelayed SAC run of {} (it is {} on {})",
            path.display(),
            spec.name,
            cfg.algo,
            cfg.env
        )));
    }
    let checkpoint = crate::checkpoint::resolve(&path.join("checkpoint")).ok_or_else(|| {
        RlError::config(format!(
            "agent.expert.path {}: the run has no checkpoint",
            path.display()
        ))
    })?;
    let sac_cfg = typed(&cfg.agent, "expert [agent]")?;
    let mut sac = Sac::for_env(&agent_dims(&expert_spec)?, sac_cfg, 0)?;
    crate::learner::OffPolicyLearner::load(&mut sac, &checkpoint.join("agent"))?;
    Ok(sac)
}

impl Learner for Dida {
    fn clock(&self) -> Clock {
        self.state.clock
    }
    fn total_steps(&self) -> u64 {
        self.loop_cfg.total_steps
    }
    fn evaluations(&self) -> &[Evaluation] {
        &self.state.evals
    }
    fn run_until(
        &mut self,
        until: u64,
        on_event: &mut dyn FnMut(&dyn Learner, Event) -> Result<(), RlError>,
    ) -> Result<(), RlError> {
        self.ensure_expert()?;
        let until = until.min(self.loop_cfg.total_steps);
        while self.state.clock.step < until {
            self.round(on_event)?;
            let eval = evaluate(
                &mut self.policy,
                &self.spec,
                self.loop_cfg.eval_episodes,
                eval_seed(self.loop_cfg.seed),
                self.state.clock,
            )?;
            self.state.evals.push(eval);
            let updates = vec![
                ("l1_loss".to_string(), self.state.last_loss),
                (
                    "dataset".to_string(),
                    (self.labels.len() / self.action_dim) as f64,
                ),
                ("expert_return".to_string(), self.state.expert_return),
            ];
            report_evaluation(self, &updates, on_event)?;
        }
        Ok(())
    }
    fn save_checkpoint(&self, dir: &Path) -> Result<(), RlError> {
        let agent = dir.join("agent");
        std::fs::create_dir_all(&agent).map_err(|e| RlError::io(&agent, e))?;
        save_net(&agent, "policy", &self.policy.net)?;
        nn::save_json(&self.opt, &agent.join("policy_opt.json"))?;
        if let Some(e) = &self.expert {
            let ed = agent.join("expert");
            std::fs::create_dir_all(&ed).map_err(|e| RlError::io(&ed, e))?;
            crate::learner::OffPolicyLearner::save(e, &ed)?;
        }
        let mut ar = Archive::new(serde_json::json!({
            "view_dim": self.view_dim, "action_dim": self.action_dim,
            "pairs": self.labels.len() / self.action_dim,
        }));
        ar.put_f32("inputs", &self.inputs);
        ar.put_f32("labels", &self.labels);
        ar.save(&dir.join("dataset.bin"))?;
        save_json(&self.state, &dir.join("dagger.json"))
    }
    fn restore(&mut self, dir: &Path) -> Result<(), RlError> {
        let agent = dir.join("agent");
        load_net(&agent, "policy", &mut self.policy.net)?;
        let opt: RmsProp = nn::load_json(&agent.join("policy_opt.json"))?;
        opt.check_compatible(&self.policy.net)?;
        self.opt = opt;
        let ed = agent.join("expert");
        if ed.is_dir() {
            if self.expert.is_none() {
                self.expert = Some(self.fresh_expert()?);
            }
            crate::learner::OffPolicyLearner::load(self.expert.as_mut().unwrap(), &ed)?;
        }
        let mut ar = Archive::load(&dir.join("dataset.bin"))?;
        let vd: usize = ar.meta_field("view_dim")?;
        let ad: usize = ar.meta_field("action_dim")?;
        let pairs: usize = ar.meta_field("pairs")?;
        if (vd, ad) != (self.view_dim, self.action_dim) {
            return Err(RlError::Checkpoint {
                path: dir.display().to_string(),
                message: format!(
                    "the dataset has views of {vd} and actions of {ad}; this run has {} and {}",
                    self.view_dim, self.action_dim
                ),
            });
        }
        self.inputs = ar.take_f32("inputs", pairs * vd)?;
        self.labels = ar.take_f32("labels", pairs * ad)?;
        self.state = load_json(&dir.join("dagger.json"))?;
        Ok(())
    }
    fn policy(&mut self) -> &mut dyn Policy {
        &mut self.policy
    }
    fn load_policy(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(&dir.join("agent"), "policy", &mut self.policy.net)
    }
    fn firewall(&self) -> String {
        match &self.token {
            Some(t) => format!("privileged acting in training: {}", t.mode()),
            None => "on".into(),
        }
    }
}

fn resolve(
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<(toml::Table, toml::Table), RlError> {
    crate::registry::resolve_typed::<DaggerConfig, DidaConfig>(trainer, agent)
}

fn build(
    spec: &EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn Learner>, RlError> {
    let loop_cfg: DaggerConfig = typed(trainer, "[trainer]")?;
    let cfg: DidaConfig = typed(agent, "[agent]")?;
    Ok(Box::new(Dida::new(spec, loop_cfg, cfg)?))
}

/// The registry entry `dida`.
pub static DIDA: Algorithm = Algorithm {
    name: "dida",
    paper: "Liotet et al. 2022, Delayed reinforcement learning by imitation (DIDA, ICML; algorithms.md §10)",
    summary: "DIDA: DAgger from a delay-free SAC expert (trained, or agent.expert = { kind = \"run\", path }) into an MLP on the augmented state",
    actions: Actions::Continuous,
    delays: CONSTANT_DELAYED,
    envs: &[],
    resolve,
    build,
};
