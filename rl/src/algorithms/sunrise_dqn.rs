//! SUNRISE for DQN (Lee, Laskin, Srinivas & Abbeel, ICML 2021; algorithms.md §6) on the
//! agent's view, and the SUNRISE version of DQN, Double DQN and A-DQN (`--ensemble sunrise`):
//! N Q-networks (each double, dueling and n-step as the base's config says) sharing one
//! replay, prioritised or not, with per-row bootstrap masks.
//!
//! ```text
//! store   m_i ~ Bernoulli(β) per member with every row (at least one set: the replay)
//! target  a*_i = argmax_a Q_i(x', a) (double; argmax Q̄_i without),  e_i = Q̄_i(x', a*_i)
//!         y_i = r^(n) + γ^n (1 − d) e_i
//! weight  σ̂ = std_i e_i,  w = sigmoid(−σ̂ T) + 0.5
//! loss    L = Σ_i Σ_b m_bi w_b IS_b ℓ(Q_i(x_b, a_b) − y_bi) / Z_i, each member's gradient
//!         norm clipped on its own; PER's priority: the members' mean |δ|
//! targets hard copies or Polyak averaging, as the base DQN
//! act     ε-greedy around argmax_a mean_i Q_i(x, a) + λ · std_i Q_i(x, a)
//!         (λ = 0: one member, drawn per episode, ε-greedy on its own Q)
//! eval    argmax_a mean_i Q_i(x, a)
//! ```
//!
//! Z_i is the member's normaliser (`common::sunrise`). The reference's members are
//! data-efficient Rainbow agents; here they are double / dueling / n-step Q-networks on PER:
//! distributional C51 and noisy nets are not implemented, so exploration keeps DQN's ε-greedy
//! around the UCB choice (the reference explores by noisy nets and UCB) and ℓ is DQN's Huber
//! or square instead of C51's cross-entropy. All N members are one batched computation
//! (`common::ensemble::EnsembleQNetwork`).

use std::path::Path;

use autograd::{Graph, Tensor};
use envs::{Action, AgentView, Space};
use nn::heads::greedy;
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::soft_update;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::RlError;
use crate::algorithms::dqn::DqnConfig;
use crate::common::ensemble::{EnsembleQNetwork, ensemble_td_loss};
use crate::common::q::{TargetUpdate, maybe_hard_copy};
use crate::common::sunrise::{
    SunriseConfig, argmax, backup_weights, episode_member, member_weights, ucb_scores,
};
use crate::common::{load_net, load_opt, save_net, save_opt};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::registry::{ALL_DELAYS, Actions, Algorithm};
use crate::replay::{ActionCoding, Batch, Columns};
use crate::trainer::{EnvDims, OffPolicyConfig};

/// What the latest update did, for the logs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Stats {
    loss: f32,
    mean_q: f32,
    mean_weight: f32,
}

/// The SUNRISE-DQN learner (the module docs' steps): N Q-networks evaluated as one ensemble, with
/// their targets and one optimiser.
pub struct SunriseDqn {
    /// The base DQN's hyper-parameters, shared by every member.
    pub cfg: DqnConfig,
    /// SUNRISE's settings: N, β of the masks, T, λ, weighting and normaliser.
    pub ensemble: SunriseConfig,
    /// Q_i(x, ·) of every member, and their targets Q̄_i.
    pub q: EnsembleQNetwork,
    /// Q̄_i(x, ·), the members' target networks.
    pub target_q: EnsembleQNetwork,
    /// One Adam over the stacked parameters: N independent Adams, Adam being elementwise.
    pub opt: Adam,
    /// The number of discrete actions.
    pub actions: usize,
    /// Seeds which member acts alone in each episode (λ = 0).
    member_seed: u64,
    last: Stats,
}

impl SunriseDqn {
    /// A learner for an env of `dims` (a discrete action space) with `ensemble.members` members,
    /// seeded; errors unless the action space is discrete.
    pub fn for_env(
        dims: &EnvDims,
        cfg: DqnConfig,
        ensemble: SunriseConfig,
        seed: u64,
    ) -> Result<Self, RlError> {
        let Space::Discrete(actions) = dims.space else {
            return Err(RlError::config(format!(
                "{}: sunrise-dqn needs a discrete action space",
                dims.name
            )));
        };
        // the ensemble keeps its one stacked Adam: the base DQN's other options do not apply
        if cfg.optimizer != crate::algorithms::dqn::DqnOptimizer::Adam {
            return Err(RlError::config(
                "agent.optimizer: sunrise-dqn trains its ensemble with Adam only",
            ));
        }
        if cfg.sequential != 1 {
            return Err(RlError::config(
                "agent.sequential: sunrise-dqn samples single transitions (sequential = 1)",
            ));
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let q = EnsembleQNetwork::new(
            ensemble.members,
            dims.view_dim,
            actions,
            &cfg.hidden,
            cfg.dueling,
            &mut rng,
        );
        let opt = Adam::new(
            &q,
            AdamConfig {
                eps: cfg.adam_eps,
                ..AdamConfig::lr(cfg.lr)
            },
        );
        Ok(SunriseDqn {
            target_q: q.clone(),
            member_seed: rng.random(),
            cfg,
            ensemble,
            q,
            opt,
            actions,
            last: Stats::default(),
        })
    }

    /// N, the number of members.
    pub fn members(&self) -> usize {
        self.ensemble.members
    }

    /// One SUNRISE-DQN update on `batch` (the module docs' steps, in order); returns each
    /// sample's |δ| averaged over the members, PER's priority.
    pub fn learn(&mut self, batch: &Batch, rng: &mut impl rand::Rng) -> Vec<f64> {
        let (n, b, k) = (self.members(), batch.len(), self.actions);
        let masks = batch
            .masks
            .as_ref()
            .expect("SUNRISE's replay stores bootstrap masks");

        // e_i = Q̄_i(x', a*_i), a*_i from the online (double) or target network of member i
        let next_target = self.target_q.q_values(batch.next_view());
        let next_choice = if self.cfg.double {
            greedy(&self.q.q_values(batch.next_view()), k)
        } else {
            greedy(&next_target, k)
        };
        let estimates: Vec<f32> = (0..n * b)
            .map(|ib| next_target[ib * k + next_choice[ib]])
            .collect();
        // y_i = r + γ^n (1 − d) e_i
        let (r, d, disc) = (
            batch.rewards.data(),
            batch.dones.data(),
            batch.discounts.data(),
        );
        let y: Vec<f32> = (0..n * b)
            .map(|ib| {
                let s = ib % b;
                r[s] + disc[s] * (1.0 - d[s]) * estimates[ib]
            })
            .collect();
        let y = Tensor::from_vec([n, b, 1], y);
        // w = sigmoid(−σ̂ T) + 0.5, σ̂ the std over members; W = m w IS / Z
        let w = backup_weights(&[&estimates], b, &self.ensemble, rng);
        let weights = member_weights(
            masks,
            Some(&w),
            batch.weights.as_ref(),
            self.ensemble.normalise,
        );

        let actions = batch.discrete_actions();
        let (mut grads, loss, mean_q, td) = {
            let mut g = Graph::new();
            let (x, yv, wv) = (
                g.constant_ref(batch.view()),
                g.constant_ref(&y),
                g.constant_ref(&weights),
            );
            let (loss, td, q_a) =
                ensemble_td_loss(&mut g, &self.q, x, &actions, yv, self.cfg.loss, wv);
            let td = g.data(td);
            let td: Vec<f64> = (0..b)
                .map(|s| (0..n).map(|i| td[i * b + s].abs() as f64).sum::<f64>() / n as f64)
                .collect();
            let mean_q = g.data(q_a).iter().sum::<f32>() / (n * b) as f32;
            let l = g.item(loss);
            (g.backward(loss), l, mean_q, td)
        };
        if self.cfg.max_grad_norm > 0.0 {
            grads.clip_norm_per_member(self.cfg.max_grad_norm as f32, n);
        }
        self.opt.step(&mut self.q, &grads);
        if let TargetUpdate::Polyak { tau } = self.cfg.target {
            soft_update(&mut self.target_q, &self.q, tau);
        }
        self.last = Stats {
            loss,
            mean_q,
            mean_weight: w.iter().sum::<f32>() / b as f32,
        };
        td
    }

    /// The action mean_i Q_i + λ std_i Q_i picks at one input (λ = 0: the mean's argmax).
    pub fn ucb_action(&self, input: &[f32], lambda: f64) -> usize {
        let (n, k) = (self.members(), self.actions);
        let q = self
            .q
            .q_values(&Tensor::from_vec([1, input.len()], input.to_vec()));
        let per_member: Vec<Vec<f32>> = q.chunks(k).map(<[f32]>::to_vec).collect();
        debug_assert_eq!(per_member.len(), n);
        argmax(&ucb_scores(&per_member, lambda))
    }
}

impl Policy for SunriseDqn {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let x = view.augmented();
        let a = match mode {
            Mode::Greedy => self.ucb_action(&x, 0.0),
            Mode::Explore => {
                if rng.random::<f64>() < self.cfg.epsilon.at(clock) {
                    rng.random_range(0..self.actions)
                } else if self.ensemble.ucb_lambda == 0.0 {
                    let i = episode_member(self.member_seed, clock.episode, self.members());
                    let k = self.actions;
                    let q = self.q.q_values(&Tensor::from_vec([1, x.len()], x.clone()));
                    greedy(&q[i * k..(i + 1) * k], k)[0]
                } else {
                    self.ucb_action(&x, self.ensemble.ucb_lambda)
                }
            }
        };
        Action::Discrete(a)
    }
}

impl OffPolicyLearner for SunriseDqn {
    fn columns(&self) -> Columns {
        Columns {
            view: true,
            bootstrap: Some(self.ensemble.masks()),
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
        SunriseDqn::learn(self, batch, rng)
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
            ("backup_weight", self.last.mean_weight as f64),
            ("epsilon", self.cfg.epsilon.at(clock)),
        ]
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_net(dir, "q", &self.q)?;
        save_net(dir, "q_target", &self.target_q)?;
        save_opt(dir, "q_opt", &self.opt)
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(dir, "q", &mut self.q)?;
        load_net(dir, "q_target", &mut self.target_q)?;
        self.opt = load_opt(dir, "q_opt", &self.q)?;
        Ok(())
    }
}

fn build(
    spec: &envs::EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    let (base, ensemble) = crate::registry::split_ensemble::<SunriseConfig>(agent)?;
    crate::registry::off_policy(spec, trainer, &base, |dims, cfg: DqnConfig, seed| {
        Ok(Box::new(SunriseDqn::for_env(dims, cfg, ensemble, seed)?))
    })
}

type Resolve = fn(&toml::Table, &toml::Table) -> Result<(toml::Table, toml::Table), RlError>;
const RESOLVE: Resolve =
    crate::registry::resolve_ensemble::<OffPolicyConfig, DqnConfig, SunriseConfig>;

/// The registry entry `sunrise-dqn`.
pub static SUNRISE_DQN: Algorithm = Algorithm {
    name: "sunrise-dqn",
    paper: "Lee, Laskin, Srinivas & Abbeel 2021, SUNRISE (ICML; algorithms.md §6), members double/dueling/n-step DQN on PER (no C51, no noisy nets)",
    summary: "SUNRISE-DQN: N Q-networks, bootstrap masks, weighted backups, UCB over actions",
    actions: Actions::Discrete,
    delays: ALL_DELAYS,
    envs: &[],
    resolve: RESOLVE,
    build,
};

/// The registry entry `sunrise-ddqn`: the same learner, whose double-Q targets come from
/// `double = true` (set by its presets).
pub static SUNRISE_DDQN: Algorithm = Algorithm {
    name: "sunrise-ddqn",
    paper: "SUNRISE (Lee et al. 2021, §6) over Double DQN (van Hasselt et al. 2016, §2)",
    summary: "ddqn --ensemble sunrise: SUNRISE members with double-Q targets",
    actions: Actions::Discrete,
    delays: ALL_DELAYS,
    envs: &[],
    resolve: RESOLVE,
    build,
};

/// The registry entry `sunrise-a-dqn`: the same learner on the augmented state.
pub static SUNRISE_A_DQN: Algorithm = Algorithm {
    name: "sunrise-a-dqn",
    paper: "SUNRISE (Lee et al. 2021, §6) over the augmented-state baseline A-DQN (§8)",
    summary: "a-dqn --ensemble sunrise: SUNRISE members on the augmented state",
    actions: Actions::Discrete,
    delays: ALL_DELAYS,
    envs: &[],
    resolve: RESOLVE,
    build,
};
