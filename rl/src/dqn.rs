//! DQN (Mnih et al. 2015) and Double DQN (van Hasselt et al. 2016), algorithms.md §1–§3.
//!
//! Target  y = r^(n) + γ^n (1 − d) · Q̄(s', a*),
//!   a* = argmax_a Q̄(s', a)   (DQN)   or   argmax_a Q_θ(s', a)   (Double DQN: the online
//!   network chooses, the target network scores);
//! loss    mean_i w_i · ℓ(Q_θ(s_i, a_i) − y_i), ℓ = Huber(1) or squared error, w_i the PER
//!   importance weights (1 without PER); |δ_i| goes back to the replay as priority.
//! Targets come from hard copies every `target_period` steps, or Polyak averaging.

use autograd::{Graph, Tensor};
use nn::heads::greedy;
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Activation, Linear, Mlp, MlpConfig, Module, hard_update, impl_module, soft_update};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use std::path::Path;

use nn::serialize::{load_json, load_module, save_json, save_module};

use crate::RlError;
use crate::buffers::Batch;
use crate::schedule::Linear as LinearSchedule;
use crate::trainer::{Clock, OffPolicyAgent};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TdLoss {
    Huber,
    Mse,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetUpdate {
    /// Copy the online network every this many environment steps.
    Hard { period: u64 },
    /// Copy it after every this many completed episodes (the Industrial Benchmark thesis).
    HardEpisodes { period: u64 },
    /// θ̄ ← τθ + (1 − τ)θ̄ after every update.
    Polyak { tau: f64 },
}

/// ε of ε-greedy exploration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Epsilon {
    /// From `start` to `end` linearly over the first `steps` env steps.
    Linear { start: f64, end: f64, steps: u64 },
    /// ε = max(end, start · decay^k) after k completed episodes (the IB thesis).
    PerEpisode { start: f64, end: f64, decay: f64 },
}

impl Epsilon {
    pub fn at(&self, clock: Clock) -> f64 {
        match *self {
            Epsilon::Linear { start, end, steps } => {
                LinearSchedule { start, end, steps }.at(clock.step)
            }
            Epsilon::PerEpisode { start, end, decay } => {
                (start * decay.powf(clock.episode as f64)).max(end)
            }
        }
    }
}

/// Defaults: the settings verified on CartPole in algorithms.md §21.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DqnConfig {
    /// Hidden layer sizes of the Q-network.
    pub hidden: Vec<usize>,
    pub lr: f64,
    pub gamma: f64,
    pub batch_size: usize,
    pub loss: TdLoss,
    pub target: TargetUpdate,
    /// Double DQN target.
    pub double: bool,
    /// Dueling head: Q = V + A − mean(A).
    pub dueling: bool,
    /// Global gradient-norm clip (0: off).
    pub max_grad_norm: f64,
    pub epsilon: Epsilon,
}

impl Default for DqnConfig {
    fn default() -> Self {
        DqnConfig {
            hidden: vec![120, 84],
            lr: 5e-4,
            gamma: 0.99,
            batch_size: 128,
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
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", "needs at least one layer, every size >= 1");
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad("lr", "must be a positive number");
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
        match self.target {
            TargetUpdate::Hard { period } | TargetUpdate::HardEpisodes { period }
                if period == 0 =>
            {
                return bad("target.period", "must be >= 1");
            }
            TargetUpdate::Polyak { tau } if !(tau > 0.0 && tau <= 1.0) => {
                return bad("target.tau", "must be in (0, 1]");
            }
            _ => {}
        }
        let (start, end) = match self.epsilon {
            Epsilon::Linear { start, end, .. } => (start, end),
            Epsilon::PerEpisode {
                start, end, decay, ..
            } => {
                if !(decay > 0.0 && decay <= 1.0) {
                    return bad("epsilon.decay", "must be in (0, 1]");
                }
                (start, end)
            }
        };
        if !(0.0..=1.0).contains(&start) || !(0.0..=1.0).contains(&end) {
            return bad("epsilon", "start and end must be in [0, 1]");
        }
        Ok(())
    }
}

/// A Q-network: an MLP trunk, optionally with a dueling head.
#[derive(Clone, Debug)]
pub struct QNetwork {
    pub trunk: Mlp,
    /// Dueling: the value head V(s); the trunk's last layer is then the advantage head.
    pub value: Option<Linear>,
}
impl_module!(f32: QNetwork { trunk, value });

impl QNetwork {
    pub fn new(
        obs_dim: usize,
        actions: usize,
        hidden: &[usize],
        dueling: bool,
        rng: &mut impl Rng,
    ) -> Self {
        let mut sizes = vec![obs_dim];
        sizes.extend_from_slice(hidden);
        sizes.push(actions);
        let trunk = MlpConfig::new(&sizes).hidden(Activation::Relu).build(rng);
        let last_hidden = *sizes.iter().rev().nth(1).unwrap();
        let value = dueling.then(|| Linear::new(last_hidden, 1, true, nn::Init::TorchDefault, rng));
        QNetwork { trunk, value }
    }
    /// obs `[B, obs_dim]` -> Q `[B, actions]`
    pub fn forward<'a>(&'a self, g: &mut Graph<'a>, obs: autograd::Var) -> autograd::Var {
        let Some(value) = &self.value else {
            return self.trunk.forward(g, obs);
        };
        // run the trunk's hidden layers, then both heads on the last hidden features
        let n = self.trunk.layers.len();
        let mut h = obs;
        for layer in &self.trunk.layers[..n - 1] {
            h = layer.forward(g, h);
            h = g.relu(h);
        }
        let adv = self.trunk.layers[n - 1].forward(g, h);
        let v = value.forward(g, h);
        let mean_adv = g.mean_last(adv);
        let centred = g.sub(adv, mean_adv);
        g.add(v, centred)
    }
    /// Q-values for a batch of observations, no tape.
    pub fn q_values(&self, obs: &Tensor) -> Vec<f32> {
        let mut g = Graph::inference();
        let x = g.constant_ref(obs);
        let q = self.forward(&mut g, x);
        g.data(q).to_vec()
    }
}

/// What one update did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct DqnStats {
    pub loss: f32,
    pub mean_q: f32,
    /// |δ_i| per sample, for prioritised replay.
    pub td_errors: Vec<f64>,
}

pub struct Dqn {
    pub cfg: DqnConfig,
    pub q: QNetwork,
    pub q_target: QNetwork,
    pub opt: Adam,
    pub actions: usize,
    /// (loss, mean Q) of the latest update, for the logs.
    last: (f32, f32),
}

impl Dqn {
    pub fn new(obs_dim: usize, actions: usize, cfg: DqnConfig, rng: &mut impl Rng) -> Self {
        let q = QNetwork::new(obs_dim, actions, &cfg.hidden, cfg.dueling, rng);
        let q_target = q.clone();
        let opt = Adam::new(&q, AdamConfig::lr(cfg.lr));
        Dqn {
            cfg,
            q,
            q_target,
            opt,
            actions,
            last: (0.0, 0.0),
        }
    }

    /// ε-greedy action for one observation.
    pub fn act(&self, obs: &[f32], epsilon: f64, rng: &mut impl Rng) -> usize {
        if rng.random::<f64>() < epsilon {
            return rng.random_range(0..self.actions);
        }
        let q = self
            .q
            .q_values(&Tensor::from_vec([1, obs.len()], obs.to_vec()));
        greedy(&q, self.actions)[0]
    }

    /// One gradient step on `batch` (with PER importance weights if given).
    pub fn update(&mut self, batch: &Batch, weights: Option<&Tensor>) -> DqnStats {
        let b = batch.indices.len();
        let n = self.actions;
        // y = r + γ^n (1 − d) Q̄(s', a*), a* from the target (DQN) or online (Double DQN) net
        let next_target = self.q_target.q_values(&batch.next_obs);
        let next_choice = if self.cfg.double {
            greedy(&self.q.q_values(&batch.next_obs), n)
        } else {
            greedy(&next_target, n)
        };
        let targets: Vec<f32> = (0..b)
            .map(|i| {
                let bootstrap = next_target[i * n + next_choice[i]];
                let (r, d, disc) = (
                    batch.rewards.data()[i],
                    batch.dones.data()[i],
                    batch.discounts.data()[i],
                );
                r + disc * (1.0 - d) * bootstrap
            })
            .collect();
        let actions = batch.discrete_actions();
        let (grads, stats) = {
            let mut g = Graph::new();
            let obs = g.constant_ref(&batch.obs);
            let q_all = self.q.forward(&mut g, obs);
            let q = g.gather_last(q_all, &actions); // Q_θ(s, a)  [B, 1]
            let y = g.constant(Tensor::from_vec([b, 1], targets));
            let td = g.sub(q, y);
            let td_errors: Vec<f64> = g.data(td).iter().map(|&v| v.abs() as f64).collect();
            let per_sample = match self.cfg.loss {
                // Huber with δ = 1: ½δ² inside, |δ| − ½ outside
                TdLoss::Huber => {
                    let a = g.abs(td);
                    let quad = g.square(td);
                    let quad = g.mul_scalar(quad, 0.5);
                    let lin = g.add_scalar(a, -0.5);
                    let inside: Vec<bool> = g.data(a).iter().map(|&v| v <= 1.0).collect();
                    g.where_(&inside, quad, lin)
                }
                TdLoss::Mse => g.square(td),
            };
            let weighted = match weights {
                Some(w) => {
                    let w = g.constant_ref(w);
                    g.mul(per_sample, w)
                }
                None => per_sample,
            };
            let loss = g.mean(weighted);
            let stats = DqnStats {
                loss: g.item(loss),
                mean_q: g.data(q).iter().sum::<f32>() / b as f32,
                td_errors,
            };
            (g.backward(loss), stats)
        };
        let mut grads = grads;
        if self.cfg.max_grad_norm > 0.0 {
            grads.clip_global_norm(self.cfg.max_grad_norm as f32);
        }
        self.opt.step(&mut self.q, &grads);
        if let TargetUpdate::Polyak { tau } = self.cfg.target {
            soft_update(&mut self.q_target, &self.q, tau);
        }
        stats
    }

    /// Hard target copy when a period boundary is reached (call once per env step).
    pub fn after_step(&mut self, clock: Clock, episode_ended: bool) {
        let copy = match self.cfg.target {
            TargetUpdate::Hard { period } => period > 0 && clock.step.is_multiple_of(period),
            TargetUpdate::HardEpisodes { period } => {
                episode_ended && period > 0 && clock.episode.is_multiple_of(period)
            }
            TargetUpdate::Polyak { .. } => false,
        };
        if copy {
            hard_update(&mut self.q_target, &self.q);
        }
    }

    /// Number of trainable scalars.
    pub fn num_params(&self) -> usize {
        self.q.num_params()
    }
}

impl OffPolicyAgent for Dqn {
    fn act(
        &mut self,
        obs: &[f32],
        clock: Clock,
        explore: bool,
        rng: &mut rand::rngs::Xoshiro256PlusPlus,
    ) -> envs::Action {
        let eps = if explore {
            self.cfg.epsilon.at(clock)
        } else {
            0.0
        };
        envs::Action::Discrete(Dqn::act(self, obs, eps, rng))
    }
    fn encode_action(&self, a: &envs::Action) -> Vec<f32> {
        match a {
            envs::Action::Discrete(i) => vec![*i as f32],
            other => panic!("DQN needs discrete actions, got {other}"),
        }
    }
    fn action_dim(&self) -> usize {
        1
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
        _clock: Clock,
        _rng: &mut rand::rngs::Xoshiro256PlusPlus,
    ) -> Vec<f64> {
        let stats = Dqn::update(self, batch, weights);
        self.last = (stats.loss, stats.mean_q);
        stats.td_errors
    }
    fn after_step(&mut self, clock: Clock, episode_ended: bool) {
        Dqn::after_step(self, clock, episode_ended)
    }
    fn set_lr_fraction(&mut self, fraction: f64) {
        self.opt.set_lr(self.cfg.lr * fraction);
    }
    fn metrics(&self, clock: Clock) -> Vec<(&'static str, f64)> {
        vec![
            ("loss", self.last.0 as f64),
            ("mean_q", self.last.1 as f64),
            ("epsilon", self.cfg.epsilon.at(clock)),
        ]
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_module(&self.q, &dir.join("q.json"))?;
        save_module(&self.q_target, &dir.join("q_target.json"))?;
        save_json(&self.opt, &dir.join("q_opt.json"))?;
        Ok(())
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_module(&mut self.q, &dir.join("q.json"))?;
        load_module(&mut self.q_target, &dir.join("q_target.json"))?;
        self.opt = load_json(&dir.join("q_opt.json"))?;
        self.opt.check_compatible(&self.q)?;
        Ok(())
    }
}

/// A DQN agent for `spec`'s discrete action space and augmented observation.
pub fn dqn_for(spec: &envs::EnvSpec, cfg: DqnConfig, seed: u64) -> Result<Dqn, envs::EnvError> {
    let (obs_dim, space, name) = crate::trainer::agent_dims(spec)?;
    let envs::Space::Discrete(actions) = space else {
        return Err(envs::EnvError::InvalidConfig {
            env: name,
            message: "DQN needs a discrete action space".into(),
        });
    };
    let mut rng = <rand::rngs::Xoshiro256PlusPlus as rand::SeedableRng>::seed_from_u64(seed);
    Ok(Dqn::new(obs_dim, actions, cfg, &mut rng))
}
