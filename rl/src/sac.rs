//! Soft Actor-Critic (Haarnoja et al. 2018) as the delayed-RL family's code has it
//! (CleanRL; algorithms.md §4 and §0.4):
//!
//! critic  y = r^(n) + γ^n (1 − d) [min_j Q̄_j(s', ã') − α log π(ã'|s')],  ã' ~ π(·|s')
//!         L_Q = Σ_j mean (Q_j(s, a) − y)²
//! actor   L_π = mean [α log π(ã|s) − min_j Q_j(s, ã)],  ã ~ π(·|s) reparameterised,
//!         critics frozen; every `policy_frequency` steps, that many actor updates
//! α       L_α = mean [−α (log π(ã|s) + H̄)] over log α, with a fresh no-grad sample, H̄ = −|A|
//! targets θ̄ ← τθ + (1 − τ)θ̄ after every critic update.

use autograd::{Graph, Tensor, Var};
use envs::{Action, EnvError, EnvSpec, Space};
use nn::heads::{LogStd, TanhGaussian, standard_normal};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Activation, Linear, Mlp, MlpConfig, impl_module, soft_update};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use std::path::Path;

use nn::serialize::{load_json, load_module, save_json, save_module};

use crate::RlError;
use crate::buffers::Batch;
use crate::trainer::{Clock, OffPolicyAgent};

/// Defaults: the delayed-RL family's (CleanRL) values, algorithms.md §4.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    pub hidden: Vec<usize>,
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub alpha_lr: f64,
    pub gamma: f64,
    pub tau: f64,
    pub batch_size: usize,
    /// Actor and α: `policy_frequency` updates every `policy_frequency` steps.
    pub policy_frequency: u64,
    /// Learn α (true) or keep it at `initial_alpha`.
    pub autotune: bool,
    pub initial_alpha: f64,
    pub log_std: LogStd,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            hidden: vec![256, 256],
            actor_lr: 3e-4,
            critic_lr: 1e-3,
            alpha_lr: 1e-3,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 256,
            policy_frequency: 2,
            autotune: true,
            initial_alpha: 1.0,
            log_std: LogStd::CLEANRL,
        }
    }
}

impl SacConfig {
    /// Every value in range, or the first one that is not, by its config key.
    pub fn validate(&self) -> Result<(), RlError> {
        let bad = |key: &str, why: &str| Err(RlError::config(format!("agent.{key}: {why}")));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", "needs at least one layer, every size >= 1");
        }
        for (key, lr) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("alpha_lr", self.alpha_lr),
        ] {
            if !(lr > 0.0 && lr.is_finite()) {
                return bad(key, "must be a positive number");
            }
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", "must be in (0, 1]");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be >= 1");
        }
        if self.policy_frequency == 0 {
            return bad("policy_frequency", "must be >= 1");
        }
        if !(self.initial_alpha > 0.0 && self.initial_alpha.is_finite()) {
            return bad("initial_alpha", "must be a positive number");
        }
        Ok(())
    }
}

/// Trunk MLP with a mean head and a log-std head.
#[derive(Clone, Debug)]
pub struct Actor {
    pub trunk: Mlp,
    pub mean: Linear,
    pub log_std: Linear,
}
impl_module!(f32: Actor { trunk, mean, log_std });

/// Twin Q-networks on [s; a].
#[derive(Clone, Debug)]
pub struct Critics {
    pub q1: Mlp,
    pub q2: Mlp,
}
impl_module!(f32: Critics { q1, q2 });

impl Critics {
    /// min(Q1, Q2) at (obs, act), `[B, 1]`.
    fn min_q<'a>(&'a self, g: &mut Graph<'a>, obs: Var, act: Var) -> Var {
        let sa = g.concat_last(&[obs, act]);
        let (q1, q2) = (self.q1.forward(g, sa), self.q2.forward(g, sa));
        g.minimum(q1, q2)
    }
}

pub struct Sac {
    pub cfg: SacConfig,
    pub actor: Actor,
    pub critics: Critics,
    pub critic_targets: Critics,
    pub log_alpha: autograd::Param,
    pub head: TanhGaussian,
    actor_opt: Adam,
    critic_opt: Adam,
    alpha_opt: Adam,
    target_entropy: f32,
    act_dim: usize,
    /// Losses of the latest update, for the logs.
    last: SacStats,
}

/// What the latest update did.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SacStats {
    pub critic_loss: f32,
    /// None when the update did not step the actor (policy frequency).
    pub actor_loss: Option<f32>,
    pub mean_q: f32,
}

impl Sac {
    pub fn new(
        obs_dim: usize,
        low: &[f64],
        high: &[f64],
        cfg: SacConfig,
        rng: &mut impl Rng,
    ) -> Self {
        let act_dim = low.len();
        let h = &cfg.hidden;
        let trunk_sizes: Vec<usize> = std::iter::once(obs_dim).chain(h.iter().copied()).collect();
        let last = *h.last().unwrap_or(&obs_dim);
        let actor = Actor {
            trunk: MlpConfig::new(&trunk_sizes)
                .hidden(Activation::Relu)
                .output(Activation::Relu)
                .build(rng),
            mean: Linear::new(last, act_dim, true, nn::Init::TorchDefault, rng),
            log_std: Linear::new(last, act_dim, true, nn::Init::TorchDefault, rng),
        };
        let q_sizes: Vec<usize> = std::iter::once(obs_dim + act_dim)
            .chain(h.iter().copied())
            .chain([1])
            .collect();
        let critics = Critics {
            q1: MlpConfig::new(&q_sizes).build(rng),
            q2: MlpConfig::new(&q_sizes).build(rng),
        };
        let critic_targets = critics.clone();
        let log_alpha = autograd::Param::new(Tensor::scalar((cfg.initial_alpha).ln() as f32));
        Sac {
            actor_opt: Adam::new(&actor, AdamConfig::lr(cfg.actor_lr)),
            critic_opt: Adam::new(&critics, AdamConfig::lr(cfg.critic_lr)),
            alpha_opt: Adam::new(&log_alpha, AdamConfig::lr(cfg.alpha_lr)),
            head: TanhGaussian::new(low, high, cfg.log_std),
            target_entropy: -(act_dim as f32),
            cfg,
            actor,
            critics,
            critic_targets,
            log_alpha,
            act_dim,
            last: SacStats::default(),
        }
    }

    pub fn alpha(&self) -> f32 {
        self.log_alpha.value.item().exp()
    }

    /// (action, log π) for `obs` `[B, d]`, reparameterised with noise `eps` `[B, A]`.
    fn sample<'a>(&'a self, g: &mut Graph<'a>, obs: Var, eps: Tensor) -> (Var, Var) {
        let h = self.actor.trunk.forward(g, obs);
        let mean = self.actor.mean.forward(g, h);
        let raw = self.actor.log_std.forward(g, h);
        self.head.sample(g, mean, raw, eps)
    }

    /// Critic step; returns |Q1 − y| per sample.
    pub fn update_critics(
        &mut self,
        batch: &Batch,
        weights: Option<&Tensor>,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64> {
        let b = batch.indices.len();
        let alpha = self.alpha();
        // y = r + γ^n (1 − d) [min Q̄(s', ã') − α log π(ã'|s')], all without a tape
        let y = {
            let mut g = Graph::inference();
            let next = g.constant_ref(&batch.next_obs);
            let (a_next, logp_next) =
                self.sample(&mut g, next, standard_normal([b, self.act_dim], rng));
            let q_next = self.critic_targets.min_q(&mut g, next, a_next);
            let ent = g.mul_scalar(logp_next, alpha);
            let soft = g.sub(q_next, ent);
            let r = g.constant_ref(&batch.rewards);
            let not_done = g.constant(batch.dones.map(|d| 1.0 - d));
            let disc = g.constant_ref(&batch.discounts);
            let boot = g.mul(soft, not_done);
            let boot = g.mul(boot, disc);
            let y = g.add(r, boot);
            g.value(y).to_tensor()
        };
        let (grads, td) = {
            let mut g = Graph::new();
            let obs = g.constant_ref(&batch.obs);
            let act = g.constant_ref(&batch.actions);
            let sa = g.concat_last(&[obs, act]);
            let (q1, q2) = (
                self.critics.q1.forward(&mut g, sa),
                self.critics.q2.forward(&mut g, sa),
            );
            let yv = g.constant(y);
            let (d1, d2) = (g.sub(q1, yv), g.sub(q2, yv));
            let td: Vec<f64> = g.data(d1).iter().map(|v| v.abs() as f64).collect();
            self.last.mean_q = g.data(q1).iter().sum::<f32>() / b as f32;
            let (s1, s2) = (g.square(d1), g.square(d2));
            let (s1, s2) = match weights {
                Some(w) => {
                    let w = g.constant_ref(w);
                    (g.mul(s1, w), g.mul(s2, w))
                }
                None => (s1, s2),
            };
            let (l1, l2) = (g.mean(s1), g.mean(s2));
            let loss = g.add(l1, l2);
            self.last.critic_loss = g.item(loss);
            (g.backward(loss), td)
        };
        self.critic_opt.step(&mut self.critics, &grads);
        soft_update(&mut self.critic_targets, &self.critics, self.cfg.tau);
        td
    }

    /// Actor step, then (if autotuned) the temperature step.
    pub fn update_actor_and_alpha(&mut self, batch: &Batch, rng: &mut Xoshiro256PlusPlus) {
        let b = batch.indices.len();
        let alpha = self.alpha();
        let (grads, actor_loss) = {
            let mut g = Graph::new();
            let obs = g.constant_ref(&batch.obs);
            let (a, logp) = self.sample(&mut g, obs, standard_normal([b, self.act_dim], rng));
            let critics = &self.critics;
            let q = g.frozen(|g| critics.min_q(g, obs, a)); // gradients reach ã, not the critics
            let ent = g.mul_scalar(logp, alpha);
            let diff = g.sub(ent, q);
            let loss = g.mean(diff);
            let value = g.item(loss);
            (g.backward(loss), value)
        };
        self.last.actor_loss = Some(actor_loss);
        self.actor_opt.step(&mut self.actor, &grads);
        if self.cfg.autotune {
            // a fresh sample without a tape: log π enters L_α as a constant
            let logp = {
                let mut g = Graph::inference();
                let obs = g.constant_ref(&batch.obs);
                let (_, logp) = self.sample(&mut g, obs, standard_normal([b, self.act_dim], rng));
                g.value(logp).to_tensor()
            };
            let target_entropy = self.target_entropy;
            let grads = {
                let mut g = Graph::new();
                let la = g.param(&self.log_alpha);
                let alpha_v = g.exp(la);
                let c = g.constant(logp.map(|l| l + target_entropy));
                let prod = g.mul(alpha_v, c);
                let m = g.mean(prod);
                let loss = g.neg(m);
                g.backward(loss)
            };
            self.alpha_opt.step(&mut self.log_alpha, &grads);
        }
    }

    /// The deterministic (evaluation) or sampled (exploration) action for one observation.
    pub fn action(&self, obs: &[f32], explore: bool, rng: &mut Xoshiro256PlusPlus) -> Vec<f32> {
        let mut g = Graph::inference();
        let x = g.constant(Tensor::from_vec([1, obs.len()], obs.to_vec()));
        let a = if explore {
            self.sample(&mut g, x, standard_normal([1, self.act_dim], rng))
                .0
        } else {
            let h = self.actor.trunk.forward(&mut g, x);
            let mean = self.actor.mean.forward(&mut g, h);
            self.head.deterministic(&mut g, mean)
        };
        g.data(a).to_vec()
    }
}

impl OffPolicyAgent for Sac {
    fn act(
        &mut self,
        obs: &[f32],
        _clock: Clock,
        explore: bool,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        Action::F32(self.action(obs, explore, rng))
    }
    fn encode_action(&self, a: &Action) -> Vec<f32> {
        a.to_f64().iter().map(|&v| v as f32).collect()
    }
    fn action_dim(&self) -> usize {
        self.act_dim
    }
    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }
    fn gamma(&self) -> f64 {
        self.cfg.gamma
    }
    fn update(
        &mut self,
        batch: &Batch,
        weights: Option<&Tensor>,
        clock: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64> {
        self.last.actor_loss = None;
        let td = self.update_critics(batch, weights, rng);
        // "policy frequency": every k steps, k actor (and α) updates (delayed-RL family's code)
        if clock.step.is_multiple_of(self.cfg.policy_frequency) {
            for _ in 0..self.cfg.policy_frequency {
                self.update_actor_and_alpha(batch, rng);
            }
        }
        td
    }
    fn set_lr_fraction(&mut self, f: f64) {
        self.actor_opt.set_lr(self.cfg.actor_lr * f);
        self.critic_opt.set_lr(self.cfg.critic_lr * f);
        self.alpha_opt.set_lr(self.cfg.alpha_lr * f);
    }
    fn metrics(&self, _clock: Clock) -> Vec<(&'static str, f64)> {
        let mut m = vec![
            ("critic_loss", self.last.critic_loss as f64),
            ("mean_q", self.last.mean_q as f64),
            ("alpha", self.alpha() as f64),
        ];
        if let Some(l) = self.last.actor_loss {
            m.push(("actor_loss", l as f64));
        }
        m
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_module(&self.actor, &dir.join("actor.json"))?;
        save_module(&self.critics, &dir.join("critics.json"))?;
        save_module(&self.critic_targets, &dir.join("critic_targets.json"))?;
        save_module(&self.log_alpha, &dir.join("log_alpha.json"))?;
        save_json(&self.actor_opt, &dir.join("actor_opt.json"))?;
        save_json(&self.critic_opt, &dir.join("critic_opt.json"))?;
        save_json(&self.alpha_opt, &dir.join("alpha_opt.json"))?;
        Ok(())
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_module(&mut self.actor, &dir.join("actor.json"))?;
        load_module(&mut self.critics, &dir.join("critics.json"))?;
        load_module(&mut self.critic_targets, &dir.join("critic_targets.json"))?;
        load_module(&mut self.log_alpha, &dir.join("log_alpha.json"))?;
        self.actor_opt = load_json(&dir.join("actor_opt.json"))?;
        self.actor_opt.check_compatible(&self.actor)?;
        self.critic_opt = load_json(&dir.join("critic_opt.json"))?;
        self.critic_opt.check_compatible(&self.critics)?;
        self.alpha_opt = load_json(&dir.join("alpha_opt.json"))?;
        self.alpha_opt.check_compatible(&self.log_alpha)?;
        Ok(())
    }
}

/// A SAC agent for `spec`'s box action space and augmented observation.
pub fn sac_for(spec: &EnvSpec, cfg: SacConfig, seed: u64) -> Result<Sac, EnvError> {
    let (obs_dim, space, name) = crate::trainer::agent_dims(spec)?;
    let Space::Box { low, high } = space else {
        return Err(EnvError::InvalidConfig {
            env: name,
            message: "SAC needs a continuous (box) action space".into(),
        });
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
    Ok(Sac::new(obs_dim, &low, &high, cfg, &mut rng))
}
