//! DQN (Mnih et al. 2015) and Double DQN (van Hasselt et al. 2016), algorithms.md §1–§3,
//! on the agent's view x. With a delay this is A-DQN, the augmented-state baseline of the
//! AD-RL paper (§8): Q(x, ·) on x_t = (s_{t−Δ}, a_{t−Δ}, …, a_{t−1}), rewards paired with the
//! actions that produced them through hindsight.
//!
//! ```text
//! target  y = r^(n) + γ^n (1 − d) · Q̄(x', a*)
//!         a* = argmax_a Q̄(x', a)   (DQN)   or   argmax_a Q_θ(x', a)   (Double DQN: the online
//!         network chooses, the target network scores)
//! loss    mean_b w_b · ℓ(Q_θ(x_b, a_b) − y_b), ℓ = Huber(1) or the square, w the PER weights;
//!         |δ_b| goes back to the replay as priority
//! target  hard copies every `target.period` steps (or episodes), or Polyak averaging
//! ```

use std::path::Path;

use envs::{Action, AgentView, Space};
use nn::heads::greedy;
use nn::optim::{Adam, AdamConfig, Optimizer, Sgd, SgdConfig};
use nn::soft_update;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::common::q::{
    Epsilon, QNetwork, TargetUpdate, TdLoss, epsilon_greedy, maybe_hard_copy, td_step,
};
use crate::common::{load_net, save_net};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::replay::{ActionCoding, Batch, Columns, Replay};
use crate::trainer::EnvDims;

/// Defaults: the settings verified on CartPole in algorithms.md §21.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// Hidden layer sizes of the Q-network; `[]` is a linear Q-network, input → actions (the
    /// IB thesis's 0-hidden-layer rows, Kumar 2020), with a dueling value head on the input.
    pub hidden: Vec<usize>,
    /// The optimiser's learning rate, Adam's or SGD's (default 5e-4).
    pub lr: f64,
    /// The optimiser of the Q-network (default Adam): TOML `{ kind = "adam" }` or
    /// `{ kind = "sgd", momentum = 0.9 }` (`nesterov = true` optional); see [`DqnOptimizer`].
    pub optimizer: DqnOptimizer,
    /// Adam's ε (CleanRL's DQN and AD-DQN use 1e-5; PyTorch's default 1e-8); unused by SGD.
    pub adam_eps: f64,
    /// γ, the discount factor in [0, 1] (default 0.99).
    pub gamma: f64,
    /// Samples per update (default 128): transitions, or with `sequential = k > 1` windows of
    /// k transitions each.
    pub batch_size: usize,
    /// "Sequential state" sampling (Kumar 2020, IB thesis Tables 4.17/4.18: training on k
    /// consecutive transitions), TOML `sequential = k`: each update's minibatch is
    /// `batch_size` windows of k consecutive transitions of one episode
    /// ([`Replay::sample_sequences`]), batch_size · k transitions. The minibatch counts
    /// windows, not transitions, because the thesis varies k and the minibatch size
    /// independently. Default 1: ordinary uniform sampling. Not with prioritised replay.
    pub sequential: usize,
    /// The TD penalty ℓ (default Huber).
    pub loss: TdLoss,
    /// How the target network follows (default: a hard copy every 500 env steps).
    pub target: TargetUpdate,
    /// Double DQN target.
    pub double: bool,
    /// Dueling head: Q = V + A − mean(A).
    pub dueling: bool,
    /// Global gradient-norm clip (0: off).
    pub max_grad_norm: f64,
    /// ε of ε-greedy exploration (default: 1 → 0.05 linearly over 10,000 steps).
    pub epsilon: Epsilon,
}

impl Default for DqnConfig {
    fn default() -> Self {
        DqnConfig {
            hidden: vec![120, 84],
            lr: 5e-4,
            optimizer: DqnOptimizer::Adam,
            adam_eps: 1e-8,
            gamma: 0.99,
            batch_size: 128,
            sequential: 1,
            loss: TdLoss::Huber,
            target: TargetUpdate::Hard { period: 500 },
            double: false,
            dueling: false,
            max_grad_norm: 10.0,
            epsilon: Epsilon::Linear {
                start: 1.0,
                end: 0.05,
                steps: 10_000,
            },
        }
    }
}

impl DqnConfig {
    /// Every value in range, or the first one that is not, by its config key.
    pub fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: &str| Err(RlError::config(format!("agent.{key}: {why}")));
        // an empty list is allowed: a linear Q-network (the thesis's 0-hidden-layer tables)
        if self.hidden.contains(&0) {
            return bad("hidden", "every size must be >= 1 ([]: a linear Q-network)");
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad("lr", "must be a positive number");
        }
        if let DqnOptimizer::Sgd { momentum, nesterov } = self.optimizer {
            // μ ≥ 1 makes the velocity grow without bound
            if !(0.0..1.0).contains(&momentum) {
                return bad("optimizer.momentum", "must be in [0, 1)");
            }
            if nesterov && momentum == 0.0 {
                return bad("optimizer.nesterov", "needs momentum > 0");
            }
        }
        if !(self.adam_eps > 0.0 && self.adam_eps.is_finite()) {
            return bad("adam_eps", "must be a positive number");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be >= 1");
        }
        if self.sequential == 0 {
            return bad("sequential", "must be >= 1 (1: ordinary sampling)");
        }
        if self.max_grad_norm.is_nan() || self.max_grad_norm < 0.0 {
            return bad("max_grad_norm", "must be >= 0 (0: no clipping)");
        }
        self.target.validate("target")?;
        self.epsilon.validate()
    }
}

/// Which optimiser trains DQN's Q-network, the `agent.optimizer` key: TOML
/// `optimizer = { kind = "adam" }` (the default) or
/// `optimizer = { kind = "sgd", momentum = 0.9 }` (`momentum` defaults to 0, plain SGD;
/// `nesterov = true` for Nesterov momentum). Both use `agent.lr`.
///
/// SGD is the IB thesis's Keras `SGD(momentum=0.9)` (Kumar 2020): v ← μv − lr·g, θ ← θ + v.
/// It is run as PyTorch's rule without dampening, b ← μb + g, θ ← θ − lr·b, which is the same
/// update while lr is constant (v = −lr·b); with `trainer.lr_final_fraction < 1` they differ
/// slightly, PyTorch applying the current lr to the whole buffer.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum DqnOptimizer {
    /// Adam with `agent.adam_eps` and PyTorch's betas (0.9, 0.999).
    Adam,
    /// SGD with momentum (`torch.optim.SGD`, no dampening, no weight decay).
    Sgd {
        /// μ in [0, 1) (0: plain SGD).
        #[serde(default)]
        momentum: f64,
        /// Nesterov momentum (needs μ > 0).
        #[serde(default)]
        nesterov: bool,
    },
}

/// The state of DQN's optimiser, one of the [`DqnOptimizer`] kinds.
#[derive(Clone, Debug)]
pub enum QOptimizer {
    /// Adam's moments and step counts.
    Adam(Adam),
    /// SGD's momentum buffers.
    Sgd(Sgd),
}

impl QOptimizer {
    /// A fresh optimiser of kind `kind` for `net`, at learning rate `lr` (Adam with ε `adam_eps`).
    pub fn new<M: nn::Module>(net: &M, kind: DqnOptimizer, lr: f64, adam_eps: f64) -> Self {
        match kind {
            DqnOptimizer::Adam => QOptimizer::Adam(Adam::new(
                net,
                AdamConfig {
                    eps: adam_eps,
                    ..AdamConfig::lr(lr)
                },
            )),
            DqnOptimizer::Sgd { momentum, nesterov } => QOptimizer::Sgd(Sgd::new(
                net,
                SgdConfig::lr(lr).momentum(momentum).nesterov(nesterov),
            )),
        }
    }
    /// The kind's name in TOML (`adam` or `sgd`).
    pub fn kind(&self) -> &'static str {
        match self {
            QOptimizer::Adam(_) => "adam",
            QOptimizer::Sgd(_) => "sgd",
        }
    }
    /// Writes the state to `{name}.json`: an Adam's file is the one DQN always wrote, so older
    /// checkpoints still load.
    pub fn save(&self, dir: &Path, name: &str) -> Result<(), RlError> {
        let path = dir.join(format!("{name}.json"));
        match self {
            QOptimizer::Adam(o) => nn::save_json(o, &path),
            QOptimizer::Sgd(o) => nn::save_json(o, &path),
        }
        .map_err(RlError::from)
    }
    /// Reads what `save` wrote into an optimiser of the same kind as `self`, checking that it
    /// fits `net`: a checkpoint of the other kind is an error naming both.
    pub fn load<M: nn::Module>(&self, dir: &Path, name: &str, net: &M) -> Result<Self, RlError> {
        let path = dir.join(format!("{name}.json"));
        let value: serde_json::Value = nn::load_json(&path)?;
        // Adam's state has moments `m`, SGD's a `momentum` buffer per parameter
        let saved = if value.get("m").is_some() {
            "adam"
        } else if value.get("momentum").is_some() {
            "sgd"
        } else {
            "unknown"
        };
        if saved != self.kind() {
            return Err(RlError::Checkpoint {
                path: path.display().to_string(),
                message: format!(
                    "the checkpoint's optimiser is {saved}, this run's agent.optimizer is {}",
                    self.kind()
                ),
            });
        }
        let corrupt = |e: serde_json::Error| RlError::Checkpoint {
            path: path.display().to_string(),
            message: e.to_string(),
        };
        let opt = match self {
            QOptimizer::Adam(_) => {
                let o: Adam = serde_json::from_value(value).map_err(corrupt)?;
                o.check_compatible(net)?;
                QOptimizer::Adam(o)
            }
            QOptimizer::Sgd(_) => {
                let o: Sgd = serde_json::from_value(value).map_err(corrupt)?;
                o.check_compatible(net)?;
                QOptimizer::Sgd(o)
            }
        };
        Ok(opt)
    }
}

impl Optimizer for QOptimizer {
    fn step<M: nn::Module>(&mut self, model: &mut M, grads: &autograd::Grads) {
        match self {
            QOptimizer::Adam(o) => o.step(model, grads),
            QOptimizer::Sgd(o) => o.step(model, grads),
        }
    }
    fn lr(&self) -> f64 {
        match self {
            QOptimizer::Adam(o) => o.lr(),
            QOptimizer::Sgd(o) => o.lr(),
        }
    }
    fn set_lr(&mut self, lr: f64) {
        match self {
            QOptimizer::Adam(o) => o.set_lr(lr),
            QOptimizer::Sgd(o) => o.set_lr(lr),
        }
    }
}

/// What the latest update did, for the logs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Stats {
    loss: f32,
    mean_q: f32,
}

/// The DQN learner (DQN, Double DQN, A-DQN; the module docs' update): the online and target
/// Q-networks and their optimiser.
pub struct Dqn {
    /// The hyper-parameters it was built with.
    pub cfg: DqnConfig,
    /// Q_θ(x, ·), the online network.
    pub q: QNetwork,
    /// Q̄(x, ·), the target network.
    pub target_q: QNetwork,
    /// The optimiser of the online network (`agent.optimizer`: Adam or SGD).
    pub opt: QOptimizer,
    /// The number of discrete actions.
    pub actions: usize,
    last: Stats,
}

impl Dqn {
    /// A learner on `input`-wide views with `actions` discrete actions; the target starts as a copy
    /// of the online network.
    pub fn new(input: usize, actions: usize, cfg: DqnConfig, rng: &mut impl rand::Rng) -> Self {
        let q = QNetwork::new(input, actions, &cfg.hidden, cfg.dueling, rng);
        let target_q = q.clone();
        let opt = QOptimizer::new(&q, cfg.optimizer, cfg.lr, cfg.adam_eps);
        Dqn {
            cfg,
            q,
            target_q,
            opt,
            actions,
            last: Stats::default(),
        }
    }

    /// A learner for an env of `dims` (its discrete action space and view), seeded.
    pub fn for_env(dims: &EnvDims, cfg: DqnConfig, seed: u64) -> Result<Self, RlError> {
        let Space::Discrete(actions) = dims.space else {
            return Err(RlError::config(format!(
                "{}: DQN needs a discrete action space",
                dims.name
            )));
        };
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        Ok(Dqn::new(dims.view_dim, actions, cfg, &mut rng))
    }

    /// One update on `batch` (the module docs' rule); returns |δ| per sample for the
    /// priorities.
    pub fn learn(&mut self, batch: &Batch) -> Vec<f64> {
        let n = self.actions;
        // y = r + γ^n (1 − d) Q̄(x', a*), a* from the target (DQN) or online (Double DQN) net
        let next_target = self.target_q.q_values(batch.next_view());
        let next_choice = if self.cfg.double {
            greedy(&self.q.q_values(batch.next_view()), n)
        } else {
            greedy(&next_target, n)
        };
        let y: Vec<f32> = (0..batch.len())
            .map(|i| {
                let (r, d, disc) = (
                    batch.rewards.data()[i],
                    batch.dones.data()[i],
                    batch.discounts.data()[i],
                );
                r + disc * (1.0 - d) * next_target[i * n + next_choice[i]]
            })
            .collect();
        let step = td_step(
            &mut self.q,
            &mut self.opt,
            batch.view(),
            &batch.discrete_actions(),
            y,
            self.cfg.loss,
            batch.weights.as_ref(),
            self.cfg.max_grad_norm,
        );
        if let TargetUpdate::Polyak { tau } = self.cfg.target {
            soft_update(&mut self.target_q, &self.q, tau);
        }
        self.last = Stats {
            loss: step.loss,
            mean_q: step.mean_q,
        };
        step.td
    }
}

impl Policy for Dqn {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let eps = match mode {
            Mode::Explore => self.cfg.epsilon.at(clock),
            Mode::Greedy => 0.0,
        };
        Action::Discrete(epsilon_greedy(&self.q, &view.augmented(), eps, rng))
    }
}

impl OffPolicyLearner for Dqn {
    fn columns(&self) -> Columns {
        Columns {
            view: true,
            ..Columns::default()
        }
    }
    fn action_coding(&self) -> ActionCoding {
        ActionCoding::Discrete { n: self.actions }
    }
    fn gamma(&self) -> f64 {
        self.cfg.gamma
    }
    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }

    fn learn(&mut self, batch: &Batch, _: UpdateContext, _: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        Dqn::learn(self, batch)
    }

    fn update(&mut self, replay: &mut Replay, ctx: UpdateContext, rng: &mut Xoshiro256PlusPlus) {
        let batch = match self.cfg.sequential {
            // the trait's update, as every other learner samples
            1 => replay.sample(self.cfg.batch_size, rng),
            // the thesis's "sequential state": batch_size windows of k consecutive rows (no
            // priorities: resolving a run config refuses PER with it)
            k => replay.sample_sequences(self.cfg.batch_size, k, rng),
        };
        let td = OffPolicyLearner::learn(self, &batch, ctx, rng);
        replay.update_priorities(&batch.slots, &td);
    }

    fn after_step(&mut self, clock: Clock, episode_ended: bool) {
        maybe_hard_copy(
            &mut self.target_q,
            &self.q,
            self.cfg.target,
            clock,
            episode_ended,
        );
    }
    fn set_lr_fraction(&mut self, fraction: f64) {
        self.opt.set_lr(self.cfg.lr * fraction);
    }
    fn metrics(&self, clock: Clock) -> Vec<(&'static str, f64)> {
        vec![
            ("loss", self.last.loss as f64),
            ("mean_q", self.last.mean_q as f64),
            ("epsilon", self.cfg.epsilon.at(clock)),
        ]
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_net(dir, "q", &self.q)?;
        save_net(dir, "q_target", &self.target_q)?;
        self.opt.save(dir, "q_opt")?;
        Ok(())
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(dir, "q", &mut self.q)?;
        load_net(dir, "q_target", &mut self.target_q)?;
        self.opt = self.opt.load(dir, "q_opt", &self.q)?;
        Ok(())
    }
}

impl crate::registry::Validate for DqnConfig {
    fn validate(&self) -> Result<(), RlError> {
        DqnConfig::validate(self)
    }
}

fn build(
    spec: &envs::EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    crate::registry::off_policy(spec, trainer, agent, |dims, cfg: DqnConfig, seed| {
        Ok(Box::new(Dqn::for_env(dims, cfg, seed)?))
    })
}

use crate::registry::{ALL_DELAYS, Actions, Algorithm, resolve_typed, typed};
use crate::trainer::OffPolicyConfig;

/// The typed round trip of DQN's run config, and the one check that needs both tables:
/// sequential sampling (`agent.sequential > 1`) draws windows, which prioritised replay's
/// per-row priorities and importance weights do not describe, so `[trainer.per]` with it is
/// refused.
fn resolve(
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<(toml::Table, toml::Table), RlError> {
    let (t, a) = resolve_typed::<OffPolicyConfig, DqnConfig>(trainer, agent)?;
    let (l, d): (OffPolicyConfig, DqnConfig) = (typed(&t, "[trainer]")?, typed(&a, "[agent]")?);
    if d.sequential > 1 && l.per.is_some() {
        return Err(RlError::config(
            "agent.sequential > 1 samples windows of transitions, which prioritised replay ([trainer.per]) cannot weight: use one or the other",
        ));
    }
    Ok((t, a))
}

/// The registry entry `dqn`.
pub static DQN: Algorithm = Algorithm {
    name: "dqn",
    paper: "Mnih et al. 2015, Human-level control through deep reinforcement learning (algorithms.md §1)",
    summary: "DQN: ε-greedy Q-learning, replay, target network, on the agent's view",
    actions: Actions::Discrete,
    delays: ALL_DELAYS,
    envs: &[],
    resolve,
    build,
};

/// The registry entry `ddqn`: the same learner, whose Double DQN target comes from `double = true`
/// (set by its presets).
pub static DDQN: Algorithm = Algorithm {
    name: "ddqn",
    paper: "van Hasselt et al. 2016, Deep reinforcement learning with double Q-learning (algorithms.md §2)",
    summary: "Double DQN: the online net picks, the target net scores",
    actions: Actions::Discrete,
    delays: ALL_DELAYS,
    envs: &[],
    resolve,
    build,
};

/// The registry entry `a-dqn`: the same learner, named for its role as the augmented-state baseline
/// under a delay.
pub static A_DQN: Algorithm = Algorithm {
    name: "a-dqn",
    paper: "the augmented-state baseline of Wu et al. 2024, Boosting RL with strongly delayed feedback through auxiliary short delays (AD-RL; algorithms.md §8, §12.2)",
    summary: "A-DQN: DQN on the augmented state x = (s_{t-Δ}, a_{t-Δ..t-1}), AD-DQN's settings",
    actions: Actions::Discrete,
    delays: ALL_DELAYS,
    envs: &[],
    resolve,
    build,
};
