//! BPQL — Belief-Projection-based Q-Learning (Kim, Kim, Kim & Kim, NeurIPS 2023;
//! algorithms.md §11).
//!
//! The "β-critic" Q_β(s, a) learns on the **true** states the replay supplies in hindsight;
//! the actor π(a|x) acts on the augmented state. Q_β is the projection of the augmented
//! state's Q onto functions of s: the belief b(s|x) is never modelled, the replay samples it.
//!
//! ```text
//! critic  y = r + γ(1 − d)[min_j Q̄_β,j(s', ã') − α log π(ã'|x')],  ã' ~ π(·|x')
//!         L_Q = Σ_j mean (Q_β,j(s, a) − y)²
//! actor   L_π = mean [α log π(ã|x) − min_j Q_β,j(s, ã)],  ã ~ π(·|x), critics frozen
//! α       L_α = mean [−α (log π(ã|x) + H̄)] on the actor step's own sample, H̄ = −|A|
//! then    θ̄ ← τθ + (1 − τ)θ̄
//! ```
//!
//! One critic, one actor and one α step per update (BPQL's schedule is 50 updates every 50
//! steps from step 1,000, inside a 10,000-step random phase: rl/presets/bpql/default.toml).
//! s and x come from the same row: s is the state the action of decision d met, x_d what the
//! agent saw then.

use std::path::Path;

use envs::{Action, AgentView};
use nn::heads::TanhGaussian;
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::soft_update;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

use crate::RlError;
use crate::algorithms::sac::SacConfig;
use crate::common::sac::{
    GaussianActor, SacFamily, SacInputs, Temperature, TwinCritic, act, actor_step, critic_step,
    soft_target,
};
use crate::common::{load_net, load_opt, save_net, save_opt};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::registry::{Actions, Algorithm, CONSTANT_DELAYS, resolve_typed};
use crate::replay::{ActionCoding, Batch, Columns};
use crate::trainer::{EnvDims, OffPolicyConfig};

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Stats {
    critic_loss: f32,
    mean_q: f32,
    actor_loss: f32,
}

/// The BPQL learner (the module docs' update): the actor on the augmented state x, the β-critic on
/// the true state s.
pub struct Bpql {
    /// BPQL's settings have SAC's shape (rl/presets/bpql/default.toml gives BPQL's values).
    pub cfg: SacConfig,
    /// π(a|x) on the augmented state.
    pub actor: GaussianActor,
    /// Q_β(s, a) on the true state, and its target.
    pub beta_critic: TwinCritic,
    /// Q̄_β, the Polyak-averaged copy the target bootstraps from.
    pub target_beta_critic: TwinCritic,
    /// α and its optimiser.
    pub temperature: Temperature,
    /// The tanh squashing onto the action box and the log-std bound.
    pub head: TanhGaussian,
    actor_opt: Adam,
    critic_opt: Adam,
    last: Stats,
}

impl Bpql {
    /// A learner for an env of `dims` (a bounded action box), seeded: the actor reads the view, the
    /// β-critic the true state.
    pub fn for_env(dims: &EnvDims, cfg: SacConfig, seed: u64) -> Result<Self, RlError> {
        let (low, high) = SacConfig::action_box(dims, "BPQL")?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let act_dim = low.len();
        let (x_dim, s_dim) = <Self as SacFamily>::input_dims(dims);
        let actor = GaussianActor::new(x_dim, &cfg.hidden, act_dim, cfg.init, &mut rng);
        let beta_critic = TwinCritic::new(s_dim, act_dim, &cfg.hidden, cfg.init, &mut rng);
        Ok(Bpql {
            actor_opt: Adam::new(&actor, AdamConfig::lr(cfg.actor_lr)),
            critic_opt: Adam::new(&beta_critic, AdamConfig::lr(cfg.critic_lr)),
            temperature: Temperature::new(cfg.initial_alpha, act_dim, cfg.alpha_lr, cfg.autotune),
            head: TanhGaussian::new(&low, &high, cfg.log_std),
            target_beta_critic: beta_critic.clone(),
            cfg,
            actor,
            beta_critic,
            last: Stats::default(),
        })
    }

    /// One BPQL update on `batch` (the module docs' steps, in order); returns |Q_β,1 − y|.
    pub fn learn(&mut self, batch: &Batch, rng: &mut impl rand::Rng) -> Vec<f64> {
        let SacInputs {
            actor: x,
            actor_next: x_next,
            critic: s,
            critic_next: s_next,
        } = Self::inputs(batch);
        let alpha = self.temperature.alpha();
        // β-critic: y = r + γ(1 − d)[min Q̄_β(s', ã') − α log π(ã'|x')], ã' ~ π(·|x')
        let y = soft_target(
            &self.actor,
            &self.target_beta_critic,
            &self.head,
            x_next,
            s_next,
            alpha,
            batch,
            rng,
        );
        let critic = critic_step(
            &mut self.beta_critic,
            &mut self.critic_opt,
            s,
            &batch.actions,
            &y,
            batch.weights.as_ref(),
        );
        // actor: mean [α log π(ã|x) − min Q_β(s, ã)], ã ~ π(·|x)
        let actor = actor_step(
            &mut self.actor,
            &mut self.actor_opt,
            &self.beta_critic,
            &self.head,
            x,
            s,
            alpha,
            None,
            rng,
        );
        // α on the same sample's log-probabilities
        self.temperature.step(&actor.log_prob);
        soft_update(
            &mut self.target_beta_critic,
            &self.beta_critic,
            self.cfg.tau,
        );
        self.last = Stats {
            critic_loss: critic.loss,
            mean_q: critic.mean_q,
            actor_loss: actor.loss,
        };
        critic.td
    }
}

impl Policy for Bpql {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        Action::F32(act(
            &self.actor,
            &self.head,
            &view.augmented(),
            mode == Mode::Explore,
            rng,
        ))
    }
}

/// BPQL: the actor on the view x, the β-critic on the true state s from hindsight.
impl SacFamily for Bpql {
    const NAME: &'static str = "bpql";
    const CRITICS_ON_VIEW: bool = false;
    fn input_dims(dims: &EnvDims) -> (usize, usize) {
        (dims.view_dim, dims.state_dim)
    }
    fn columns() -> Columns {
        Columns {
            view: true,
            state: true,
            ..Columns::default()
        }
    }
    fn inputs(batch: &Batch) -> SacInputs<'_> {
        SacInputs {
            actor: batch.view(),
            actor_next: batch.next_view(),
            critic: batch.state(),
            critic_next: batch.next_state(),
        }
    }
}

impl OffPolicyLearner for Bpql {
    fn columns(&self) -> Columns {
        <Self as SacFamily>::columns()
    }
    fn action_coding(&self) -> ActionCoding {
        ActionCoding::Continuous {
            dim: self.head.action_dim(),
        }
    }
    fn gamma(&self) -> f64 {
        self.cfg.gamma
    }
    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }
    fn learn(&mut self, batch: &Batch, _: UpdateContext, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        Bpql::learn(self, batch, rng)
    }
    fn set_lr_fraction(&mut self, f: f64) {
        self.actor_opt.set_lr(self.cfg.actor_lr * f);
        self.critic_opt.set_lr(self.cfg.critic_lr * f);
        self.temperature.set_lr_fraction(f);
    }
    fn metrics(&self, _: Clock) -> Vec<(&'static str, f64)> {
        vec![
            ("critic_loss", self.last.critic_loss as f64),
            ("mean_q", self.last.mean_q as f64),
            ("actor_loss", self.last.actor_loss as f64),
            ("alpha", self.temperature.alpha() as f64),
        ]
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_net(dir, "actor", &self.actor)?;
        save_net(dir, "beta_critic", &self.beta_critic)?;
        save_net(dir, "target_beta_critic", &self.target_beta_critic)?;
        save_opt(dir, "actor_opt", &self.actor_opt)?;
        save_opt(dir, "critic_opt", &self.critic_opt)?;
        self.temperature.save(dir, "log_alpha")
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(dir, "actor", &mut self.actor)?;
        load_net(dir, "beta_critic", &mut self.beta_critic)?;
        load_net(dir, "target_beta_critic", &mut self.target_beta_critic)?;
        self.actor_opt = load_opt(dir, "actor_opt", &self.actor)?;
        self.critic_opt = load_opt(dir, "critic_opt", &self.beta_critic)?;
        self.temperature.load(dir, "log_alpha")
    }
}

fn build(
    spec: &envs::EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    crate::registry::off_policy(spec, trainer, agent, |dims, cfg: SacConfig, seed| {
        Ok(Box::new(Bpql::for_env(dims, cfg, seed)?))
    })
}

/// The registry entry `bpql`.
pub static BPQL: Algorithm = Algorithm {
    name: "bpql",
    paper: "Kim et al. 2023, Belief projection-based reinforcement learning for environments with delayed feedback (NeurIPS; algorithms.md §11)",
    summary: "BPQL: the β-critic on true states from hindsight, the actor on the augmented state",
    actions: Actions::Continuous,
    delays: CONSTANT_DELAYS,
    envs: &[],
    resolve: resolve_typed::<OffPolicyConfig, SacConfig>,
    build,
};
