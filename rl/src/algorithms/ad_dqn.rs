//! AD-DQN — Auxiliary-Delayed DQN (Wu et al., ICML 2024, "Boosting reinforcement learning
//! with strongly delayed feedback through auxiliary short delays"; algorithms.md §12.2).
//!
//! Learn Q-values for a short auxiliary delay Δτ (a small input, easy) and bootstrap the
//! long-delay task from them: the replay pairs x_t with x^τ_t of the same trajectory, so the
//! delayed belief is sampled, never modelled.
//!
//! ```text
//! networks  Q^τ(x^τ, ·) and Q^Δ(x, ·), each with a target copy
//! each update flips a fair coin:
//!   auxiliary  y^τ = r + γ(1 − d) max_a' Q̄^τ(x^τ', a')              L = mean (Q^τ(x^τ, a) − y^τ)²
//!   main       y^Δ = r + γ(1 − d) Q̄^τ(x^τ', argmax_a' Q̄^Δ(x', a'))   L = mean (Q^Δ(x, a) − y^Δ)²
//! targets   hard copies of both every `target.period` steps
//! acting    ε-greedy on Q^Δ(x) (evaluation: greedy on Q^Δ)
//! ```
//!
//! The reference code's training-time comparison of the two greedy actions by Q^τ reduces to
//! executing argmax Q^Δ except on exact ties (docs: reference-code notes), so acting on Q^Δ
//! alone is both the firewalled and the faithful protocol. The reference feeds actions to the
//! networks as raw indices; our views one-hot them (algorithms.md §0.2).

use std::path::Path;

use envs::{Action, AgentView, Space};
use nn::heads::greedy;
use nn::optim::{Adam, AdamConfig, Optimizer};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::common::q::{
    Epsilon, QNetwork, TargetUpdate, TdLoss, epsilon_greedy, maybe_hard_copy, td_step,
};
use crate::common::{load_net, load_opt, save_net, save_opt};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::registry::{Actions, Algorithm, CONSTANT_DELAYED, Validate, resolve_typed};
use crate::replay::{ActionCoding, Batch, Columns};
use crate::trainer::{EnvDims, OffPolicyConfig};

/// Defaults: the AD-RL code's Acrobot settings (algorithms.md §12.2).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdDqnConfig {
    /// Δτ < Δ, the auxiliary delay (0: the auxiliary task sees the true state).
    pub aux_delay: usize,
    /// Hidden sizes of both Q-networks.
    pub hidden: Vec<usize>,
    /// Adam's learning rate for both Q-networks (default 2.5e-4).
    pub lr: f64,
    /// Adam's ε (default 1e-5).
    pub adam_eps: f64,
    /// γ, the discount factor in [0, 1] (default 0.99).
    pub gamma: f64,
    /// Transitions per update (default 128).
    pub batch_size: usize,
    /// The TD penalty ℓ (default: the square).
    pub loss: TdLoss,
    /// Hard copies of both targets (the reference: every 500 steps).
    pub target: TargetUpdate,
    /// Global gradient-norm clipping of each update (0, the default: off).
    pub max_grad_norm: f64,
    /// ε of ε-greedy exploration (default: 1 → 0.05 linearly over 200,000 steps).
    pub epsilon: Epsilon,
}

impl Default for AdDqnConfig {
    fn default() -> Self {
        AdDqnConfig {
            aux_delay: 0,
            hidden: vec![128, 64],
            lr: 2.5e-4,
            adam_eps: 1e-5,
            gamma: 0.99,
            batch_size: 128,
            loss: TdLoss::Mse,
            target: TargetUpdate::Hard { period: 500 },
            max_grad_norm: 0.0,
            epsilon: Epsilon::Linear {
                start: 1.0,
                end: 0.05,
                steps: 200_000,
            },
        }
    }
}

impl Validate for AdDqnConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: &str| Err(RlError::config(format!("agent.{key}: {why}")));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", "needs at least one layer, every size >= 1");
        }
        if !(self.lr > 0.0 && self.lr.is_finite() && self.adam_eps > 0.0) {
            return bad("lr", "lr and adam_eps must be positive numbers");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be >= 1");
        }
        if self.max_grad_norm.is_nan() || self.max_grad_norm < 0.0 {
            return bad("max_grad_norm", "must be >= 0 (0: no clipping)");
        }
        if matches!(self.target, TargetUpdate::Polyak { .. }) {
            return bad(
                "target",
                "AD-DQN copies its targets (hard or hard_episodes)",
            );
        }
        self.target.validate("target")?;
        self.epsilon.validate()
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Stats {
    aux_loss: Option<f32>,
    main_loss: Option<f32>,
    mean_q: f32,
}

/// The AD-DQN learner (the module docs' updates): the auxiliary-delay and the delayed Q-networks
/// with their targets and optimisers.
pub struct AdDqn {
    /// The hyper-parameters it was built with.
    pub cfg: AdDqnConfig,
    /// Q^τ(x^τ, ·), the auxiliary task, and its target.
    pub aux_q: QNetwork,
    /// The target copy Q̄^τ that both tasks bootstrap from.
    pub target_aux_q: QNetwork,
    /// Q^Δ(x, ·), the delayed task, and its target.
    pub q: QNetwork,
    /// The target copy Q̄^Δ, which picks the main task's next action.
    pub target_q: QNetwork,
    aux_opt: Adam,
    opt: Adam,
    actions: usize,
    last: Stats,
}

impl AdDqn {
    /// A learner for an env of `dims` (a discrete action space and a constant delay Δ), seeded;
    /// errors unless the action space is discrete and Δτ < Δ.
    pub fn for_env(dims: &EnvDims, cfg: AdDqnConfig, seed: u64) -> Result<Self, RlError> {
        let Space::Discrete(actions) = dims.space else {
            return Err(RlError::config(format!(
                "{}: AD-DQN needs a discrete action space",
                dims.name
            )));
        };
        let delta = dims.layout.actions_in_view();
        if cfg.aux_delay >= delta {
            return Err(RlError::config(format!(
                "agent.aux_delay: Δτ = {} must be below the env's delay Δ = {delta}",
                cfg.aux_delay
            )));
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let aux_dim = dims.state_dim + cfg.aux_delay * actions;
        let aux_q = QNetwork::new(aux_dim, actions, &cfg.hidden, false, &mut rng);
        let q = QNetwork::new(dims.view_dim, actions, &cfg.hidden, false, &mut rng);
        let adam = AdamConfig {
            eps: cfg.adam_eps,
            ..AdamConfig::lr(cfg.lr)
        };
        Ok(AdDqn {
            aux_opt: Adam::new(&aux_q, adam),
            opt: Adam::new(&q, adam),
            target_aux_q: aux_q.clone(),
            target_q: q.clone(),
            aux_q,
            q,
            actions,
            cfg,
            last: Stats::default(),
        })
    }

    /// One AD-DQN update on `batch`: the auxiliary or the main task, by a fair coin.
    pub fn learn(&mut self, batch: &Batch, rng: &mut impl rand::Rng) -> Vec<f64> {
        let n = self.actions;
        let (r, d, disc) = (
            batch.rewards.data(),
            batch.dones.data(),
            batch.discounts.data(),
        );
        let next_aux = self.target_aux_q.q_values(batch.next_aux_view());
        let aux_task = rng.random_bool(0.5);
        let (chosen, net, opt, input) = if aux_task {
            // y^τ = r + γ(1 − d) max_a' Q̄^τ(x^τ', a')
            let chosen = greedy(&next_aux, n);
            (chosen, &mut self.aux_q, &mut self.aux_opt, batch.aux_view())
        } else {
            // y^Δ = r + γ(1 − d) Q̄^τ(x^τ', argmax_a' Q̄^Δ(x', a'))
            let chosen = greedy(&self.target_q.q_values(batch.next_view()), n);
            (chosen, &mut self.q, &mut self.opt, batch.view())
        };
        let y: Vec<f32> = (0..batch.len())
            .map(|i| r[i] + disc[i] * (1.0 - d[i]) * next_aux[i * n + chosen[i]])
            .collect();
        let step = td_step(
            net,
            opt,
            input,
            &batch.discrete_actions(),
            y,
            self.cfg.loss,
            batch.weights.as_ref(),
            self.cfg.max_grad_norm,
        );
        self.last = if aux_task {
            Stats {
                aux_loss: Some(step.loss),
                main_loss: None,
                mean_q: step.mean_q,
            }
        } else {
            Stats {
                aux_loss: None,
                main_loss: Some(step.loss),
                mean_q: step.mean_q,
            }
        };
        step.td
    }
}

impl Policy for AdDqn {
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

impl OffPolicyLearner for AdDqn {
    fn columns(&self) -> Columns {
        Columns {
            view: true,
            aux_view: Some(self.cfg.aux_delay),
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
    fn learn(&mut self, batch: &Batch, _: UpdateContext, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        AdDqn::learn(self, batch, rng)
    }
    fn after_step(&mut self, clock: Clock, episode_ended: bool) {
        maybe_hard_copy(
            &mut self.target_q,
            &self.q,
            self.cfg.target,
            clock,
            episode_ended,
        );
        maybe_hard_copy(
            &mut self.target_aux_q,
            &self.aux_q,
            self.cfg.target,
            clock,
            episode_ended,
        );
    }
    fn set_lr_fraction(&mut self, f: f64) {
        self.opt.set_lr(self.cfg.lr * f);
        self.aux_opt.set_lr(self.cfg.lr * f);
    }
    fn metrics(&self, clock: Clock) -> Vec<(&'static str, f64)> {
        let mut m = vec![
            ("mean_q", self.last.mean_q as f64),
            ("epsilon", self.cfg.epsilon.at(clock)),
        ];
        if let Some(l) = self.last.aux_loss {
            m.push(("aux_loss", l as f64));
        }
        if let Some(l) = self.last.main_loss {
            m.push(("loss", l as f64));
        }
        m
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_net(dir, "aux_q", &self.aux_q)?;
        save_net(dir, "target_aux_q", &self.target_aux_q)?;
        save_net(dir, "q", &self.q)?;
        save_net(dir, "target_q", &self.target_q)?;
        save_opt(dir, "aux_opt", &self.aux_opt)?;
        save_opt(dir, "q_opt", &self.opt)?;
        Ok(())
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(dir, "aux_q", &mut self.aux_q)?;
        load_net(dir, "target_aux_q", &mut self.target_aux_q)?;
        load_net(dir, "q", &mut self.q)?;
        load_net(dir, "target_q", &mut self.target_q)?;
        self.aux_opt = load_opt(dir, "aux_opt", &self.aux_q)?;
        self.opt = load_opt(dir, "q_opt", &self.q)?;
        Ok(())
    }
}

fn build(
    spec: &envs::EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    crate::registry::off_policy(spec, trainer, agent, |dims, cfg: AdDqnConfig, seed| {
        Ok(Box::new(AdDqn::for_env(dims, cfg, seed)?))
    })
}

/// The registry entry `ad-dqn`.
pub static AD_DQN: Algorithm = Algorithm {
    name: "ad-dqn",
    paper: "Wu et al. 2024, Boosting reinforcement learning with strongly delayed feedback through auxiliary short delays (AD-RL, ICML; algorithms.md §12.2)",
    summary: "AD-DQN: Q^Δ on the long delay bootstraps from Q^τ of a short auxiliary delay Δτ (agent.aux_delay)",
    actions: Actions::Discrete,
    delays: CONSTANT_DELAYED,
    envs: &[],
    resolve: resolve_typed::<OffPolicyConfig, AdDqnConfig>,
    build,
};
