//! AD-SAC — Auxiliary-Delayed SAC (Wu et al., ICML 2024; algorithms.md §12.3).
//!
//! An auxiliary SAC on the short delay Δτ — actor π^τ(a|x^τ), twin critics Q^τ(x^τ, a) —
//! and a main actor π^Δ(a|x) on the long delay that has **no critic of its own**: it improves
//! against the auxiliary critic at the paired auxiliary view of the same trajectory, which
//! the replay supplies (x_t and x^τ_t from one row), so the delayed belief is sampled.
//!
//! ```text
//! critic  a^τ ~ π^τ(·|x^τ'),  a^Δ ~ π^Δ(·|x')
//!         y = R^(n) + γ^n (1 − d) min( Q̄^τ_1(x^τ', a^τ) − α^τ log π^τ(a^τ|x^τ'),
//!                                      Q̄^τ_2(x^τ', a^Δ) − α^Δ log π^Δ(a^Δ|x') )
//!         L_Q = Σ_j mean (Q^τ_j(x^τ, a) − y)²,  then θ̄ ← τθ + (1 − τ)θ̄
//! actors  every `policy_frequency` updates, that many steps, each by a fair coin either
//!         auxiliary  L = mean [α^τ log π^τ(ã|x^τ) − min_j Q^τ_j(x^τ, ã)],  ã ~ π^τ(·|x^τ)
//!         main       L = mean [α^Δ log π^Δ(ã|x) − min_j Q^τ_j(x^τ, ã)],    ã ~ π^Δ(·|x)
//!         and both temperatures step (fresh samples, H̄ = −|A|)
//! acting  π^Δ(x) (evaluation: its mean action)
//! ```
//!
//! Deviations from the reference code (algorithms.md §20): the main actor's min uses both
//! auxiliary critics (the code uses Q^τ_1 twice, #1); evaluation uses the mean action (#14;
//! `sampled_evaluation` restores the code's sampled one); ordinary n-step windows (the code
//! stores the 1-, 2- and 3-step tuples of every window in equal numbers). The code's
//! training-time acting — sample from both actors and execute the candidate the auxiliary
//! critic prefers, which reads the fresher x^τ — is the privileged protocol
//! `ad-sac-auxiliary-acting` (trainer.privileged_acting = true), executing the compared
//! sample with the **higher** value (#16, #20).

use std::path::Path;

use autograd::{Graph, Tensor};
use envs::{Action, AgentView, PrivilegedView};
use nn::heads::{LogStd, TanhGaussian, standard_normal};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Init, soft_update};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::algorithms::sac::SacConfig;
use crate::common::sac::{
    GaussianActor, Temperature, TwinCritic, act, actor_step, bellman_target, critic_step,
    fresh_log_prob, min_q,
};
use crate::common::{load_net, load_opt, save_net, save_opt};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, PrivilegedPolicy, UpdateContext};
use crate::registry::{Actions, Algorithm, CONSTANT_DELAYED, Validate, resolve_typed};
use crate::replay::{ActionCoding, Batch, Columns};
use crate::trainer::{EnvDims, OffPolicyConfig};

/// Defaults: the AD-RL code's MuJoCo settings (algorithms.md §12.3).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdSacConfig {
    /// Δτ < Δ (0 in deterministic envs; sweep {0, Δ/5, Δ/2} in stochastic ones).
    pub aux_delay: usize,
    /// Hidden sizes of every actor and critic (default `[256, 256]`, SAC's).
    pub hidden: Vec<usize>,
    /// Adam's learning rate for both actors (default 3e-4).
    pub actor_lr: f64,
    /// Adam's learning rate for the auxiliary critics (default 1e-3).
    pub critic_lr: f64,
    /// Adam's learning rate for both log α (default 1e-3).
    pub alpha_lr: f64,
    /// γ, the discount factor in [0, 1] (default 0.99).
    pub gamma: f64,
    /// τ of the Polyak update of the auxiliary target critics, in (0, 1] (default 0.005).
    pub tau: f64,
    /// Transitions per update (default 256).
    pub batch_size: usize,
    /// Actor steps: `policy_frequency` of them every `policy_frequency` updates.
    pub policy_frequency: u64,
    /// Learn both temperatures α^τ and α^Δ (true, the default) or keep them at `initial_alpha`.
    pub autotune: bool,
    /// The starting value of both temperatures (default 1).
    pub initial_alpha: f64,
    /// How the actors' raw log-std is bounded (default CleanRL's squash onto [−5, 2]).
    pub log_std: LogStd,
    /// Weight initialisation of every layer (default PyTorch's).
    pub init: Init,
    /// Evaluate with a sampled action, as the reference code does (§20 #14).
    pub sampled_evaluation: bool,
}

impl Default for AdSacConfig {
    fn default() -> Self {
        let s = SacConfig::default();
        AdSacConfig {
            aux_delay: 0,
            hidden: s.hidden,
            actor_lr: s.actor_lr,
            critic_lr: s.critic_lr,
            alpha_lr: s.alpha_lr,
            gamma: s.gamma,
            tau: s.tau,
            batch_size: s.batch_size,
            policy_frequency: s.policy_frequency,
            autotune: s.autotune,
            initial_alpha: s.initial_alpha,
            log_std: s.log_std,
            init: s.init,
            sampled_evaluation: false,
        }
    }
}

impl Validate for AdSacConfig {
    fn validate(&self) -> Result<(), RlError> {
        SacConfig {
            hidden: self.hidden.clone(),
            actor_lr: self.actor_lr,
            critic_lr: self.critic_lr,
            alpha_lr: self.alpha_lr,
            gamma: self.gamma,
            tau: self.tau,
            batch_size: self.batch_size,
            policy_frequency: self.policy_frequency,
            autotune: self.autotune,
            initial_alpha: self.initial_alpha,
            log_std: self.log_std,
            init: self.init,
        }
        .validate()
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Stats {
    critic_loss: f32,
    mean_q: f32,
    aux_actor_loss: Option<f32>,
    actor_loss: Option<f32>,
}

/// The AD-SAC learner (the module docs' updates): the auxiliary SAC on x^τ and the critic-less
/// delayed actor on x.
pub struct AdSac {
    /// The hyper-parameters it was built with.
    pub cfg: AdSacConfig,
    /// π^τ(a|x^τ), Q^τ(x^τ, a) and its target: the auxiliary SAC.
    pub aux_actor: GaussianActor,
    /// Q^τ_1, Q^τ_2 on (x^τ, a): the only critics, which both actors improve against.
    pub aux_critic: TwinCritic,
    /// Q̄^τ, the Polyak-averaged copy the target bootstraps from.
    pub target_aux_critic: TwinCritic,
    /// α^τ, the auxiliary actor's temperature.
    pub aux_temperature: Temperature,
    /// π^Δ(a|x), the delayed policy (no critic of its own).
    pub actor: GaussianActor,
    /// α^Δ, the delayed actor's temperature.
    pub temperature: Temperature,
    /// The tanh squashing onto the action box, shared by both actors.
    pub head: TanhGaussian,
    aux_actor_opt: Adam,
    critic_opt: Adam,
    actor_opt: Adam,
    last: Stats,
}

impl AdSac {
    /// A learner for an env of `dims` (a bounded action box, a constant delay Δ), seeded; errors
    /// unless Δτ < Δ.
    pub fn for_env(dims: &EnvDims, cfg: AdSacConfig, seed: u64) -> Result<Self, RlError> {
        let (low, high) = SacConfig::action_box(dims, "AD-SAC")?;
        let delta = dims.layout.actions_in_view();
        if cfg.aux_delay >= delta {
            return Err(RlError::config(format!(
                "agent.aux_delay: Δτ = {} must be below the env's delay Δ = {delta}",
                cfg.aux_delay
            )));
        }
        let a = low.len();
        let aux_dim = dims.state_dim + cfg.aux_delay * a;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let h = &cfg.hidden;
        let aux_actor = GaussianActor::new(aux_dim, h, a, cfg.init, &mut rng);
        let aux_critic = TwinCritic::new(aux_dim, a, h, cfg.init, &mut rng);
        let actor = GaussianActor::new(dims.view_dim, h, a, cfg.init, &mut rng);
        Ok(AdSac {
            aux_actor_opt: Adam::new(&aux_actor, AdamConfig::lr(cfg.actor_lr)),
            critic_opt: Adam::new(&aux_critic, AdamConfig::lr(cfg.critic_lr)),
            actor_opt: Adam::new(&actor, AdamConfig::lr(cfg.actor_lr)),
            aux_temperature: Temperature::new(cfg.initial_alpha, a, cfg.alpha_lr, cfg.autotune),
            temperature: Temperature::new(cfg.initial_alpha, a, cfg.alpha_lr, cfg.autotune),
            head: TanhGaussian::new(&low, &high, cfg.log_std),
            target_aux_critic: aux_critic.clone(),
            aux_actor,
            aux_critic,
            actor,
            cfg,
            last: Stats::default(),
        })
    }

    /// y = R + γ^n (1 − d) min(Q̄^τ_1(x^τ', a^τ) − α^τ log π^τ, Q̄^τ_2(x^τ', a^Δ) − α^Δ log π^Δ).
    fn critic_target(&self, batch: &Batch, rng: &mut impl rand::Rng) -> Tensor {
        let b = batch.len();
        let a = self.head.action_dim();
        let (alpha_tau, alpha) = (self.aux_temperature.alpha(), self.temperature.alpha());
        let mut g = Graph::inference();
        let aux_next = g.constant_ref(batch.next_aux_view());
        let next = g.constant_ref(batch.next_view());
        let (a_tau, logp_tau) =
            self.aux_actor
                .sample(&mut g, &self.head, aux_next, standard_normal([b, a], rng));
        let (a_delta, logp_delta) =
            self.actor
                .sample(&mut g, &self.head, next, standard_normal([b, a], rng));
        let q1_in = g.concat_last(&[aux_next, a_tau]);
        let q1 = self.target_aux_critic.q1.forward(&mut g, q1_in);
        let q2_in = g.concat_last(&[aux_next, a_delta]);
        let q2 = self.target_aux_critic.q2.forward(&mut g, q2_in);
        let e1 = g.mul_scalar(logp_tau, alpha_tau);
        let e2 = g.mul_scalar(logp_delta, alpha);
        let (v1, v2) = (g.sub(q1, e1), g.sub(q2, e2));
        let soft = g.minimum(v1, v2);
        let (r, d, disc) = (
            g.constant_ref(&batch.rewards),
            g.constant_ref(&batch.dones),
            g.constant_ref(&batch.discounts),
        );
        let y = bellman_target(&mut g, r, d, disc, soft);
        g.value(y).to_tensor()
    }

    /// One AD-SAC update on `batch` (the module docs' steps); returns |Q^τ_1 − y|.
    pub fn learn(
        &mut self,
        batch: &Batch,
        ctx: UpdateContext,
        rng: &mut impl rand::Rng,
    ) -> Vec<f64> {
        let (x, x_aux) = (batch.view(), batch.aux_view());
        // the auxiliary critics regress on the target built from both policies
        let y = self.critic_target(batch, rng);
        let critic = critic_step(
            &mut self.aux_critic,
            &mut self.critic_opt,
            x_aux,
            &batch.actions,
            &y,
            batch.weights.as_ref(),
        );
        soft_update(&mut self.target_aux_critic, &self.aux_critic, self.cfg.tau);
        let (mut aux_loss, mut main_loss) = (None, None);
        if ctx.update.is_multiple_of(self.cfg.policy_frequency) {
            for _ in 0..self.cfg.policy_frequency {
                if rng.random_bool(0.5) {
                    // auxiliary: α^τ log π^τ(ã|x^τ) − min Q^τ(x^τ, ã)
                    let alpha = self.aux_temperature.alpha();
                    let step = actor_step(
                        &mut self.aux_actor,
                        &mut self.aux_actor_opt,
                        &self.aux_critic,
                        &self.head,
                        x_aux,
                        x_aux,
                        alpha,
                        None,
                        rng,
                    );
                    aux_loss = Some(step.loss);
                } else {
                    // main: α^Δ log π^Δ(ã|x) − min Q^τ(x^τ, ã), the paired auxiliary view
                    let alpha = self.temperature.alpha();
                    let step = actor_step(
                        &mut self.actor,
                        &mut self.actor_opt,
                        &self.aux_critic,
                        &self.head,
                        x,
                        x_aux,
                        alpha,
                        None,
                        rng,
                    );
                    main_loss = Some(step.loss);
                }
                let lp_tau = fresh_log_prob(&self.aux_actor, &self.head, x_aux, rng);
                self.aux_temperature.step(&lp_tau);
                let lp = fresh_log_prob(&self.actor, &self.head, x, rng);
                self.temperature.step(&lp);
            }
        }
        self.last = Stats {
            critic_loss: critic.loss,
            mean_q: critic.mean_q,
            aux_actor_loss: aux_loss,
            actor_loss: main_loss,
        };
        critic.td
    }
}

impl Policy for AdSac {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let sample = mode == Mode::Explore || self.cfg.sampled_evaluation;
        Action::F32(act(&self.actor, &self.head, &view.augmented(), sample, rng))
    }
}

impl PrivilegedPolicy for AdSac {
    fn mode(&self) -> &'static str {
        "ad-sac-auxiliary-acting"
    }
    /// The reference code's training-time acting: a sample from each actor, the one the
    /// auxiliary critic values higher at the (fresher) auxiliary view is executed.
    fn act_privileged(
        &mut self,
        view: &AgentView,
        privileged: &PrivilegedView,
        mode: Mode,
        clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let Some(aux) = &privileged.aux_view else {
            return self.act(view, mode, clock, rng);
        };
        let a_tau = act(&self.aux_actor, &self.head, aux, true, rng);
        let a_delta = act(&self.actor, &self.head, &view.augmented(), true, rng);
        let x = Tensor::from_vec([2, aux.len()], [aux.clone(), aux.clone()].concat());
        let a = Tensor::from_vec([2, a_tau.len()], [a_tau.clone(), a_delta.clone()].concat());
        let q = min_q(&self.aux_critic, &x, &a);
        Action::F32(if q[0] > q[1] { a_tau } else { a_delta })
    }
}

impl OffPolicyLearner for AdSac {
    fn columns(&self) -> Columns {
        Columns {
            view: true,
            aux_view: Some(self.cfg.aux_delay),
            ..Columns::default()
        }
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
    fn learn(
        &mut self,
        batch: &Batch,
        ctx: UpdateContext,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64> {
        AdSac::learn(self, batch, ctx, rng)
    }
    fn set_lr_fraction(&mut self, f: f64) {
        self.aux_actor_opt.set_lr(self.cfg.actor_lr * f);
        self.actor_opt.set_lr(self.cfg.actor_lr * f);
        self.critic_opt.set_lr(self.cfg.critic_lr * f);
        self.aux_temperature.set_lr_fraction(f);
        self.temperature.set_lr_fraction(f);
    }
    fn metrics(&self, _: Clock) -> Vec<(&'static str, f64)> {
        let mut m = vec![
            ("critic_loss", self.last.critic_loss as f64),
            ("mean_q", self.last.mean_q as f64),
            ("alpha", self.temperature.alpha() as f64),
            ("aux_alpha", self.aux_temperature.alpha() as f64),
        ];
        if let Some(l) = self.last.actor_loss {
            m.push(("actor_loss", l as f64));
        }
        if let Some(l) = self.last.aux_actor_loss {
            m.push(("aux_actor_loss", l as f64));
        }
        m
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_net(dir, "aux_actor", &self.aux_actor)?;
        save_net(dir, "aux_critic", &self.aux_critic)?;
        save_net(dir, "target_aux_critic", &self.target_aux_critic)?;
        save_net(dir, "actor", &self.actor)?;
        save_opt(dir, "aux_actor_opt", &self.aux_actor_opt)?;
        save_opt(dir, "critic_opt", &self.critic_opt)?;
        save_opt(dir, "actor_opt", &self.actor_opt)?;
        self.aux_temperature.save(dir, "aux_log_alpha")?;
        self.temperature.save(dir, "log_alpha")
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(dir, "aux_actor", &mut self.aux_actor)?;
        load_net(dir, "aux_critic", &mut self.aux_critic)?;
        load_net(dir, "target_aux_critic", &mut self.target_aux_critic)?;
        load_net(dir, "actor", &mut self.actor)?;
        self.aux_actor_opt = load_opt(dir, "aux_actor_opt", &self.aux_actor)?;
        self.critic_opt = load_opt(dir, "critic_opt", &self.aux_critic)?;
        self.actor_opt = load_opt(dir, "actor_opt", &self.actor)?;
        self.aux_temperature.load(dir, "aux_log_alpha")?;
        self.temperature.load(dir, "log_alpha")
    }
    fn privileged(&mut self) -> Option<&mut dyn PrivilegedPolicy> {
        Some(self)
    }
}

fn build(
    spec: &envs::EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    crate::registry::off_policy(spec, trainer, agent, |dims, cfg: AdSacConfig, seed| {
        Ok(Box::new(AdSac::for_env(dims, cfg, seed)?))
    })
}

/// The registry entry `ad-sac`.
pub static AD_SAC: Algorithm = Algorithm {
    name: "ad-sac",
    paper: "Wu et al. 2024, Boosting reinforcement learning with strongly delayed feedback through auxiliary short delays (AD-RL, ICML; algorithms.md §12.3)",
    summary: "AD-SAC: the delayed actor improves against an auxiliary short-delay SAC's critic at the paired view (agent.aux_delay = Δτ)",
    actions: Actions::Continuous,
    delays: CONSTANT_DELAYED,
    envs: &[],
    resolve: resolve_typed::<OffPolicyConfig, AdSacConfig>,
    build,
};
