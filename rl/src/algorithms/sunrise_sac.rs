//! SUNRISE for SAC (Lee, Laskin, Srinivas & Abbeel, ICML 2021; algorithms.md §5), and the
//! SUNRISE version of every SAC-family learner (`--ensemble sunrise`): N members of a base
//! method B — SAC on the view (with a delay, A-SAC) or BPQL — sharing one replay, each with
//! its own actor, twin critics, targets and temperature.
//!
//! ```text
//! store   m_i ~ Bernoulli(β) per member with every row (at least one set: the replay)
//! target  a'_i ~ π_i(·|p'),  y_i = r + γ^n (1 − d) [min_k Q̄_ik(c', a'_i) − α_i log π_i(a'_i|p')]
//! weight  σ̂ = std over i, k of Q̄_ik(c', a'_i),  w = sigmoid(−σ̂ T) + 0.5
//! critic  L_Q = Σ_i Σ_b m_bi w_b Σ_k (Q_ik(c_b, a_b) − y_bi)² / Z_i,  then θ̄ ← τθ + (1 − τ)θ̄
//! actor   every `policy_frequency` updates, that many steps of
//!         L_π = Σ_i Σ_b m_bi [α_i log π_i(ã_bi|p_b) − min_k Q_ik(c_b, ã_bi)] / Z_i (critics
//!         frozen), then L_α = −Σ_i Σ_b m_bi α_i (log π_i(ã_bi|p_b) + H̄) / Z_i on the same ã
//! act     a_j ~ π_j(·|x) for every member j, execute argmax_j mean + λ·std of Q_ik(x, a_j)
//!         over i, k (λ = 0: one member, drawn per episode, acts alone)
//! eval    the mean of the members' deterministic actions
//! ```
//!
//! p and c are the base method's actor and critic inputs (SAC: the view x for both; BPQL: x
//! for the actor, the true state s for the β-critics), Z_i the member's normaliser
//! (`common::sunrise`). The members are one batched computation (`common::ensemble`): every
//! layer of all N actors, or of all N first (second) critics, is one batched matmul.
//!
//! Choices where the paper and its code leave room, each written down:
//! - σ̂ and y come from the same next actions a'_i (one target pass, not two).
//! - One update per environment step (the reference does 1,000 env steps, then 1,000
//!   updates); the critic steps first and the actor against the stepped critic (CleanRL's
//!   order, as `SacCore`).
//! - UCB needs the critics at what the agent sees: with BPQL's β-critics, which read the
//!   true state, only λ = 0 is allowed (UCB would cross the firewall).

use std::marker::PhantomData;
use std::path::Path;

use autograd::{Graph, Param, Tensor};
use envs::{Action, AgentView};
use nn::heads::{TanhGaussian, standard_normal};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::soft_update;
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};

use crate::RlError;
use crate::algorithms::bpql::Bpql;
use crate::algorithms::sac::{Sac, SacConfig};
use crate::common::ensemble::{
    EnsembleGaussianActor, EnsembleTwinCritic, ensemble_actor_loss, ensemble_critic_loss,
    ensemble_temperature_loss,
};
use crate::common::sac::{SacFamily, SacInputs, bellman_target};
use crate::common::sunrise::{
    SunriseConfig, argmax, backup_weights, episode_member, member_weights, ucb_scores,
};
use crate::common::{load_net, load_opt, save_net, save_opt};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::registry::{ALL_DELAYS, Actions, Algorithm, CONSTANT_DELAYS};
use crate::replay::{ActionCoding, Batch, Columns};
use crate::trainer::{EnvDims, OffPolicyConfig};

/// What the latest update did, for the logs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Stats {
    critic_loss: f32,
    mean_q: f32,
    mean_weight: f32,
    actor_loss: Option<f32>,
}

/// N members of the SAC-family method `B`.
pub struct SunriseSac<B: SacFamily> {
    /// The base method's SAC hyper-parameters, shared by every member.
    pub cfg: SacConfig,
    /// SUNRISE's settings: N, β of the masks, T, λ, weighting and normaliser.
    pub ensemble: SunriseConfig,
    /// π_i(a|p) of every member.
    pub actor: EnsembleGaussianActor,
    /// (Q_i1, Q_i2)(c, a) of every member, and their targets.
    pub critic: EnsembleTwinCritic,
    /// (Q̄_i1, Q̄_i2), the members' Polyak-averaged target critics.
    pub target_critic: EnsembleTwinCritic,
    /// log α_i of every member, `[N, 1, 1]`.
    pub log_alpha: Param,
    /// The tanh squashing onto the action box and the log-std bound, shared by every member.
    pub head: TanhGaussian,
    /// H̄ = −|A|.
    pub target_entropy: f32,
    actor_opt: Adam,
    critic_opt: Adam,
    alpha_opt: Adam,
    /// Seeds which member acts alone in each episode (λ = 0).
    member_seed: u64,
    last: Stats,
    base: PhantomData<fn() -> B>,
}

impl<B: SacFamily> SunriseSac<B> {
    /// A learner for an env of `dims` (a bounded action box) with `ensemble.members` members of
    /// `B`, seeded; errors when λ > 0 but `B`'s critics do not read the view (BPQL).
    pub fn for_env(
        dims: &EnvDims,
        cfg: SacConfig,
        ensemble: SunriseConfig,
        seed: u64,
    ) -> Result<Self, RlError> {
        let name = format!("sunrise-{}", B::NAME);
        let (low, high) = SacConfig::action_box(dims, &name)?;
        if !B::CRITICS_ON_VIEW && ensemble.ucb_lambda != 0.0 {
            return Err(RlError::config(format!(
                "{name}: agent.ensemble.ucb_lambda = {} needs critics on what the agent sees; \
                 {}'s critics read the true state, which a delayed agent never sees when it \
                 acts (set ucb_lambda = 0: one member per episode)",
                ensemble.ucb_lambda,
                B::NAME
            )));
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let (n, act_dim) = (ensemble.members, low.len());
        let (p_dim, c_dim) = B::input_dims(dims);
        let actor = EnsembleGaussianActor::new(n, p_dim, &cfg.hidden, act_dim, cfg.init, &mut rng);
        let critic = EnsembleTwinCritic::new(n, c_dim, act_dim, &cfg.hidden, cfg.init, &mut rng);
        let log_alpha = Param::new(Tensor::full([n, 1, 1], (cfg.initial_alpha as f32).ln()));
        Ok(SunriseSac {
            actor_opt: Adam::new(&actor, AdamConfig::lr(cfg.actor_lr)),
            critic_opt: Adam::new(&critic, AdamConfig::lr(cfg.critic_lr)),
            alpha_opt: Adam::new(&log_alpha, AdamConfig::lr(cfg.alpha_lr)),
            head: TanhGaussian::new(&low, &high, cfg.log_std),
            target_entropy: -(act_dim as f32),
            target_critic: critic.clone(),
            member_seed: rng.random(),
            cfg,
            ensemble,
            actor,
            critic,
            log_alpha,
            last: Stats::default(),
            base: PhantomData,
        })
    }

    /// N, the number of members.
    pub fn members(&self) -> usize {
        self.ensemble.members
    }

    /// α_i of every member.
    pub fn alphas(&self) -> Vec<f32> {
        self.log_alpha
            .value
            .data()
            .iter()
            .map(|v| v.exp())
            .collect()
    }

    /// One SUNRISE update on `batch` (the module docs' steps, in order); returns each
    /// sample's |Q_·1 − y| averaged over the members, for prioritised replay.
    pub fn learn(&mut self, batch: &Batch, update: u64, rng: &mut impl rand::Rng) -> Vec<f64> {
        let x = B::inputs(batch);
        let masks = batch
            .masks
            .as_ref()
            .expect("SUNRISE's replay stores bootstrap masks");
        let normalise = self.ensemble.normalise;

        // target y_i and the 2N estimates Q̄_ik(c', a'_i) that σ̂ is taken over
        let (y, target_q1, target_q2) = self.soft_targets(batch, x, rng);
        let w = backup_weights(&[&target_q1, &target_q2], batch.len(), &self.ensemble, rng);

        // critic: the masked, weighted squared errors of every member
        let critic_w = member_weights(masks, Some(&w), batch.weights.as_ref(), normalise);
        let (critic_loss, mean_q, td) = self.critic_step(x, &batch.actions, &y, &critic_w);
        soft_update(&mut self.target_critic, &self.critic, self.cfg.tau);

        // actor and α: masked, not weighted (the reference's configuration)
        let mut actor_loss = None;
        if update.is_multiple_of(self.cfg.policy_frequency) {
            let actor_w = member_weights(masks, None, None, normalise);
            for _ in 0..self.cfg.policy_frequency {
                actor_loss = Some(self.actor_and_alpha_step(x, &actor_w, rng));
            }
        }
        self.last = Stats {
            critic_loss,
            mean_q,
            mean_weight: w.iter().sum::<f32>() / w.len() as f32,
            actor_loss,
        };
        td
    }

    /// y_i = r + γ^n (1 − d)[min_k Q̄_ik(c', a'_i) − α_i log π_i(a'_i|p')] `[N, B, 1]` with
    /// a'_i ~ π_i(·|p'), and the target critics' values Q̄_i1, Q̄_i2 there (`[N, B, 1]` data).
    fn soft_targets(
        &self,
        batch: &Batch,
        x: SacInputs,
        rng: &mut impl rand::Rng,
    ) -> (Tensor, Vec<f32>, Vec<f32>) {
        let (n, b) = (self.members(), batch.len());
        let mut g = Graph::inference();
        let (p_next, c_next) = (g.constant_ref(x.actor_next), g.constant_ref(x.critic_next));
        let eps = standard_normal([n, b, self.head.action_dim()], rng);
        let (a_next, logp_next) = self.actor.sample(&mut g, &self.head, p_next, eps);
        let (q1, q2) = self.target_critic.both(&mut g, c_next, a_next);
        let q_min = g.minimum(q1, q2);
        let alpha = g.constant(Tensor::from_vec([n, 1, 1], self.alphas()));
        let ent = g.mul(logp_next, alpha);
        let soft = g.sub(q_min, ent);
        let (r, d, disc) = (
            g.constant_ref(&batch.rewards),
            g.constant_ref(&batch.dones),
            g.constant_ref(&batch.discounts),
        );
        let y = bellman_target(&mut g, r, d, disc, soft);
        (
            g.value(y).to_tensor(),
            g.data(q1).to_vec(),
            g.data(q2).to_vec(),
        )
    }

    /// One critic step on L_Q with weights W `[N, B, 1]`; returns (loss, mean Q_·1, the
    /// members' mean |Q_·1 − y| per sample).
    fn critic_step(
        &mut self,
        x: SacInputs,
        actions: &Tensor,
        y: &Tensor,
        w: &Tensor,
    ) -> (f32, f32, Vec<f64>) {
        let (n, b) = (self.members(), actions.dims()[0]);
        let (grads, loss, mean_q, td) = {
            let mut g = Graph::new();
            let (c, a, yv, wv) = (
                g.constant_ref(x.critic),
                g.constant_ref(actions),
                g.constant_ref(y),
                g.constant_ref(w),
            );
            let (loss, d1) = ensemble_critic_loss(&mut g, &self.critic, c, a, yv, wv);
            let (d1, yd) = (g.data(d1), y.data());
            let mean_q = d1.iter().zip(yd).map(|(d, y)| d + y).sum::<f32>() / (n * b) as f32;
            let td: Vec<f64> = (0..b)
                .map(|s| (0..n).map(|i| d1[i * b + s].abs() as f64).sum::<f64>() / n as f64)
                .collect();
            let l = g.item(loss);
            (g.backward(loss), l, mean_q, td)
        };
        self.critic_opt.step(&mut self.critic, &grads);
        (loss, mean_q, td)
    }

    /// One actor step on L_π, then one α step on L_α with the same samples' log π; returns
    /// L_π.
    fn actor_and_alpha_step(&mut self, x: SacInputs, w: &Tensor, rng: &mut impl rand::Rng) -> f32 {
        let (n, b) = (self.members(), x.actor.dims()[0]);
        let (grads, loss, log_prob) = {
            let mut g = Graph::new();
            let (p, c, wv) = (
                g.constant_ref(x.actor),
                g.constant_ref(x.critic),
                g.constant_ref(w),
            );
            let alpha = g.constant(Tensor::from_vec([n, 1, 1], self.alphas()));
            let eps = standard_normal([n, b, self.head.action_dim()], rng);
            let (loss, log_prob) = ensemble_actor_loss(
                &mut g,
                &self.actor,
                &self.critic,
                &self.head,
                p,
                c,
                eps,
                alpha,
                wv,
            );
            let l = g.item(loss);
            let lp = g.value(log_prob).to_tensor();
            (g.backward(loss), l, lp)
        };
        self.actor_opt.step(&mut self.actor, &grads);
        if self.cfg.autotune {
            let grads = {
                let mut g = Graph::new();
                let la = g.param(&self.log_alpha);
                let (lp, wv) = (g.constant_ref(&log_prob), g.constant_ref(w));
                let loss = ensemble_temperature_loss(&mut g, la, lp, self.target_entropy, wv);
                g.backward(loss)
            };
            self.alpha_opt.step(&mut self.log_alpha, &grads);
        }
        loss
    }

    /// Every member's action at one input: sampled, or deterministic; `[N, A]` data.
    fn member_actions(&self, input: &[f32], explore: bool, rng: &mut impl rand::Rng) -> Vec<f32> {
        let mut g = Graph::inference();
        let x = g.constant(Tensor::from_vec([1, input.len()], input.to_vec()));
        let a = if explore {
            let eps = standard_normal([self.members(), 1, self.head.action_dim()], rng);
            self.actor.sample(&mut g, &self.head, x, eps).0
        } else {
            self.actor.mean_action(&mut g, &self.head, x)
        };
        g.data(a).to_vec()
    }

    /// UCB: the proposal a_j with the largest mean + λ·std over the 2N online critics at
    /// (x, a_j); `proposals` `[N, A]` data.
    pub fn ucb_choice(&self, input: &[f32], proposals: &[f32]) -> usize {
        let (n, a) = (self.members(), self.head.action_dim());
        let mut g = Graph::inference();
        let x = g.constant(Tensor::from_vec([1, input.len()], input.to_vec()));
        let x = g.broadcast_to(x, [n, input.len()]);
        let acts = g.constant(Tensor::from_vec([n, a], proposals.to_vec()));
        // every critic at every proposal: [N critics, N proposals, 1]
        let (q1, q2) = self.critic.both(&mut g, x, acts);
        let estimates: Vec<Vec<f32>> = [g.data(q1), g.data(q2)]
            .iter()
            .flat_map(|q| q.chunks(n).map(<[f32]>::to_vec))
            .collect();
        argmax(&ucb_scores(&estimates, self.ensemble.ucb_lambda))
    }
}

impl<B: SacFamily> Policy for SunriseSac<B> {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let (n, a) = (self.members(), self.head.action_dim());
        let x = view.augmented();
        let acts = self.member_actions(&x, mode == Mode::Explore, rng);
        let chosen = match mode {
            // evaluation: the mean of the members' deterministic actions
            Mode::Greedy => (0..a)
                .map(|j| (0..n).map(|i| acts[i * a + j]).sum::<f32>() / n as f32)
                .collect(),
            Mode::Explore => {
                let j = if self.ensemble.ucb_lambda == 0.0 {
                    episode_member(self.member_seed, clock.episode, n)
                } else {
                    self.ucb_choice(&x, &acts)
                };
                acts[j * a..(j + 1) * a].to_vec()
            }
        };
        Action::F32(chosen)
    }
}

impl<B: SacFamily> OffPolicyLearner for SunriseSac<B> {
    fn columns(&self) -> Columns {
        Columns {
            bootstrap: Some(self.ensemble.masks()),
            ..B::columns()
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
        SunriseSac::learn(self, batch, ctx.update, rng)
    }
    fn set_lr_fraction(&mut self, f: f64) {
        self.actor_opt.set_lr(self.cfg.actor_lr * f);
        self.critic_opt.set_lr(self.cfg.critic_lr * f);
        self.alpha_opt.set_lr(self.cfg.alpha_lr * f);
    }
    fn metrics(&self, _: Clock) -> Vec<(&'static str, f64)> {
        let alphas = self.alphas();
        let mut m = vec![
            ("critic_loss", self.last.critic_loss as f64),
            ("mean_q", self.last.mean_q as f64),
            ("backup_weight", self.last.mean_weight as f64),
            (
                "alpha",
                alphas.iter().sum::<f32>() as f64 / alphas.len() as f64,
            ),
        ];
        if let Some(l) = self.last.actor_loss {
            m.push(("actor_loss", l as f64));
        }
        m
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_net(dir, "actor", &self.actor)?;
        save_net(dir, "critic", &self.critic)?;
        save_net(dir, "target_critic", &self.target_critic)?;
        save_net(dir, "log_alpha", &self.log_alpha)?;
        save_opt(dir, "actor_opt", &self.actor_opt)?;
        save_opt(dir, "critic_opt", &self.critic_opt)?;
        save_opt(dir, "log_alpha_opt", &self.alpha_opt)
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(dir, "actor", &mut self.actor)?;
        load_net(dir, "critic", &mut self.critic)?;
        load_net(dir, "target_critic", &mut self.target_critic)?;
        load_net(dir, "log_alpha", &mut self.log_alpha)?;
        self.actor_opt = load_opt(dir, "actor_opt", &self.actor)?;
        self.critic_opt = load_opt(dir, "critic_opt", &self.critic)?;
        self.alpha_opt = load_opt(dir, "log_alpha_opt", &self.log_alpha)?;
        Ok(())
    }
}

fn build<B: SacFamily>(
    spec: &envs::EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    let (base, ensemble) = crate::registry::split_ensemble::<SunriseConfig>(agent)?;
    crate::registry::off_policy(spec, trainer, &base, |dims, cfg: SacConfig, seed| {
        Ok(Box::new(SunriseSac::<B>::for_env(
            dims, cfg, ensemble, seed,
        )?))
    })
}

type Resolve = fn(&toml::Table, &toml::Table) -> Result<(toml::Table, toml::Table), RlError>;
const RESOLVE: Resolve =
    crate::registry::resolve_ensemble::<OffPolicyConfig, SacConfig, SunriseConfig>;

/// The registry entry `sunrise-sac`.
pub static SUNRISE_SAC: Algorithm = Algorithm {
    name: "sunrise-sac",
    paper: "Lee, Laskin, Srinivas & Abbeel 2021, SUNRISE: A simple unified framework for ensemble learning in deep RL (ICML; algorithms.md §5)",
    summary: "SUNRISE-SAC: N SAC members, bootstrap masks, weighted Bellman backups, UCB acting",
    actions: Actions::Continuous,
    delays: ALL_DELAYS,
    envs: &[],
    resolve: RESOLVE,
    build: build::<Sac>,
};

/// The registry entry `sunrise-a-sac`: the same learner on the augmented state.
pub static SUNRISE_A_SAC: Algorithm = Algorithm {
    name: "sunrise-a-sac",
    paper: "SUNRISE (Lee et al. 2021, §5) over the augmented-state baseline A-SAC (§8)",
    summary: "a-sac --ensemble sunrise: SUNRISE members on the augmented state",
    actions: Actions::Continuous,
    delays: ALL_DELAYS,
    envs: &[],
    resolve: RESOLVE,
    build: build::<Sac>,
};

/// The registry entry `sunrise-bpql` (λ = 0 only).
pub static SUNRISE_BPQL: Algorithm = Algorithm {
    name: "sunrise-bpql",
    paper: "SUNRISE (Lee et al. 2021, §5) over BPQL (Kim et al. 2023, §11)",
    summary: "bpql --ensemble sunrise: SUNRISE members with β-critics on true states (λ = 0)",
    actions: Actions::Continuous,
    delays: CONSTANT_DELAYS,
    envs: &[],
    resolve: RESOLVE,
    build: build::<Bpql>,
};
