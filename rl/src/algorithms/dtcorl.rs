//! DT-CORL (Zhan et al.; algorithms.md §15): learn a delay-robust policy from a
//! **delay-free** dataset, knowing the deployment delay Δ. v1 is arXiv 2506.00131v1 (the
//! stored code), v2 the ICLR 2026 version; `variant` picks one.
//!
//! ```text
//! given     a pretrained transformer belief b (`delayrl belief train` on the dataset)
//! pool      synthetic transitions (ŝ_i, a_i, r_i, ŝ_{i+1}) from b run on dataset windows:
//!           ŝ_0 = s_k (true), ŝ_1..ŝ_Δ = b(s_k, a_k..a_{k+Δ−1}), one per step inside the window
//! loop      every gradient step, one CQL-SAC update (cql.rs, α fixed, no entropy in the
//!           backup) on the mixed batch  [256 real (s, a, r, s′)  ;  256 synthetic from the pool]
//!           every `regenerate_every` steps: `regeneration_windows` more windows into the pool,
//!           and — until `belief_train_until` — `belief_steps` more steps of the belief's own
//!           loss (masked MSE of its Δ forecasts) on dataset windows
//! act       on ŝ_t = b(x_t), the belief's forecast of the current state from the view
//! ```
//!
//! The critic and actor thus learn on the states the belief produces as well as on true
//! ones, so the policy meets at deployment the kind of input it trained on. States are
//! normalised by the dataset's statistics (the belief's forecasts too) before the networks.
//!
//! The reference's v1 code gets the CQL log-sum-exp wrong (§20 row 8); `CqlCore` computes it
//! as intended.
//!
//! **v2** (`variant = "v2"`; the ICLR 2026 version, algorithms.md §15 \[spec\]): the belief is
//! trained **jointly** with a policy-constrained actor-critic, one objective per step over a
//! batch of dataset windows k..k+Δ (t = k + Δ):
//!
//! ```text
//! ŝ_{k+1..k+Δ} = b(s_k, a_k..a_{k+Δ−1}),  x_t = ŝ_{k+Δ} (normalised as the networks' inputs)
//! L_b = masked MSE of the Δ forecasts (the belief's own loss)
//! L_Q = Σ_j mean (Q_j(x_t, a_t) − y)²,   y = r_t + γ(1 − d_t)[min_j Q̄_j(x_{t+1}, ã′) − α log π(ã′|x_{t+1})]
//!       with x_{t+1} = b(s_{k+1}, a_{k+1..k+Δ}) at its last position, ã′ ~ π(·|x_{t+1}), no gradient
//! L_π = mean [α log π(ã|x_t) − min_j Q_j(x_t, ã)] + λ mean ‖μ_π(x_t) − a_t‖²   (critics frozen)
//! one backward of L_b + L_Q + L_π: the belief gets all three gradients, the critics L_Q's,
//! the actor L_π's; then Polyak targets
//! ```
//!
//! v2 takes its networks, rates, α, τ, γ and batch size from `[agent.cql]` (its CQL-only keys
//! — `cql_alpha`, `cql_samples`, `cql_temperature` — are unused) and keeps no pool.
//!
//! The behaviour-cloning term is the Gaussian reduction of the paper's Wasserstein-type
//! constraint (the mean's squared distance to the data action; the variance terms are left to
//! the entropy term). λ = `bc_weight` (1 by default: the paper's value is not stated in the
//! material we have). η = `belief_rl_weight` scales how much of the critic's and actor's
//! gradients reach the belief: 1 is the joint objective above; the default is 0 (the belief
//! trained on its own loss beside them, on the same windows), because on Pendulum every η > 0
//! tried let the RL gradients swamp the belief's own (docs/offline.md). **A deviation from
//! the spec, measured, recorded in every run's config.**

use std::path::Path;
use std::sync::Arc;

use autograd::{Graph, Tensor};
use envs::{Action, AgentView};
use nn::optim::{Adam, AdamConfig, Optimizer};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::algorithms::cql::{CqlConfig, CqlCore};
use crate::belief::{self, Belief, BeliefKind};
use crate::common::offline::StateNorm;
use crate::common::{load_opt, save_opt};
use crate::dataset::Dataset;
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::offline::OfflineData;
use crate::registry::{Actions, Algorithm, CONSTANT_DELAYED, Validate};
use crate::replay::{ActionCoding, Batch, Columns, Replay};
use crate::trainer::EnvDims;

/// DT-CORL's settings (`[agent]` of `dtcorl`, plus `belief`, the model file); the module docs
/// describe both variants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DtCorlConfig {
    /// "v1" (the pool of belief-generated transitions) or "v2" (belief and actor-critic
    /// trained jointly).
    pub variant: String,
    /// v2: λ, the weight of the behaviour-cloning constraint.
    pub bc_weight: f64,
    /// v2: η, the share of the critic's and the actor's gradients that reaches the belief
    /// (x enters them as η x + (1 − η) stop-gradient(x): the same value). 1 is the spec's
    /// joint objective; the default 0 trains the belief on its own loss beside the
    /// actor-critic, on the same windows, because every η > 0 measured wrecked the belief on
    /// Pendulum at Δ = 8 (docs/offline.md: held-out MSE 0.002 → 20 at η = 1, → 0.09 at 0.005;
    /// at 0 it fell to 0.0005).
    pub belief_rl_weight: f64,
    /// The CQL-SAC core (v1: α fixed at 0.2, α_cql 1 on the mixed batch).
    pub cql: CqlConfig,
    /// Synthetic transitions per update, beside `cql.batch_size` real ones.
    pub synthetic_batch: usize,
    /// Every this many updates, regenerate ...
    pub regenerate_every: u64,
    /// ... this many more belief windows into the pool (also the pool's first fill).
    pub regeneration_windows: usize,
    /// The pool keeps at most this many transitions (oldest dropped).
    pub pool_capacity: usize,
    /// Belief steps per regeneration (0: one pass over the dataset at `belief_batch`) ...
    pub belief_steps: usize,
    /// ... until this update (then the belief is frozen).
    pub belief_train_until: u64,
    /// Adam's learning rate for the belief's own training (default 3e-4).
    pub belief_lr: f64,
    /// Dataset windows per belief step (default 256).
    pub belief_batch: usize,
    /// Every this-th episode of the dataset is held out: the belief's error is measured
    /// there (the `belief_mse` metric) and it never trains on them.
    pub holdout_every: usize,
    /// Held-out windows the error is measured on.
    pub eval_windows: usize,
}

impl Default for DtCorlConfig {
    fn default() -> Self {
        let cql = CqlConfig {
            autotune: false,
            initial_alpha: 0.2,
            backup_entropy: false,
            cql_alpha: 1.0,
            ..CqlConfig::default()
        };
        DtCorlConfig {
            variant: "v1".into(),
            bc_weight: 1.0,
            belief_rl_weight: 0.0,
            cql,
            synthetic_batch: 256,
            regenerate_every: 1_000,
            regeneration_windows: 1_000,
            pool_capacity: 1_000_000,
            belief_steps: 0,
            belief_train_until: 100_000,
            belief_lr: 3e-4,
            belief_batch: 256,
            holdout_every: 10,
            eval_windows: 500,
        }
    }
}

impl Validate for DtCorlConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |k: &str, m: String| Err(RlError::config(format!("agent.{k}: {m}")));
        if !matches!(self.variant.as_str(), "v1" | "v2") {
            return bad("variant", format!("\"{}\": \"v1\" or \"v2\"", self.variant));
        }
        if !(self.bc_weight >= 0.0 && self.bc_weight.is_finite()) {
            return bad("bc_weight", "must be a number >= 0".into());
        }
        if !(0.0..=1.0).contains(&self.belief_rl_weight) {
            return bad("belief_rl_weight", "must be in [0, 1]".into());
        }
        self.cql
            .validate()
            .map_err(|e| RlError::config(e.to_string().replace("agent.", "agent.cql.")))?;
        for (k, v) in [
            ("synthetic_batch", self.synthetic_batch),
            ("regeneration_windows", self.regeneration_windows),
            ("pool_capacity", self.pool_capacity),
            ("belief_batch", self.belief_batch),
            ("eval_windows", self.eval_windows),
        ] {
            if v == 0 {
                return bad(k, "must be >= 1".into());
            }
        }
        if self.regenerate_every == 0 {
            return bad("regenerate_every", "must be >= 1".into());
        }
        if self.holdout_every < 2 {
            return bad(
                "holdout_every",
                "must be >= 2 (1 would hold out every episode)".into(),
            );
        }
        if !(self.belief_lr > 0.0 && self.belief_lr.is_finite()) {
            return bad("belief_lr", "must be a positive number".into());
        }
        Ok(())
    }
}

/// The synthetic transitions, struct-of-arrays (states normalised by the dataset's
/// statistics), a ring of at most `capacity` rows.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Pool {
    /// The states ŝ_i, row-major `[len, |S|]`.
    pub states: Vec<f32>,
    /// The actions a_i, row-major `[len, |A|]`.
    pub actions: Vec<f32>,
    /// The rewards r_i, one per row.
    pub rewards: Vec<f32>,
    /// The next states ŝ_{i+1}, row-major `[len, |S|]`.
    pub next_states: Vec<f32>,
    /// The dataset's terminal flag of the step (no bootstrap past it).
    pub dones: Vec<bool>,
    /// Where the next row goes once full.
    next: usize,
}

impl Pool {
    /// The number of transitions held (at most the capacity).
    pub fn len(&self) -> usize {
        self.rewards.len()
    }
    /// True before the first fill.
    pub fn is_empty(&self) -> bool {
        self.rewards.is_empty()
    }
    #[allow(clippy::too_many_arguments)]
    fn push(&mut self, s: &[f32], a: &[f32], r: f32, s2: &[f32], d: bool, capacity: usize) {
        if self.len() < capacity {
            self.states.extend_from_slice(s);
            self.actions.extend_from_slice(a);
            self.rewards.push(r);
            self.next_states.extend_from_slice(s2);
            self.dones.push(d);
        } else {
            let (i, sd, ad) = (self.next, s.len(), a.len());
            self.states[i * sd..(i + 1) * sd].copy_from_slice(s);
            self.actions[i * ad..(i + 1) * ad].copy_from_slice(a);
            self.rewards[i] = r;
            self.next_states[i * sd..(i + 1) * sd].copy_from_slice(s2);
            self.dones[i] = d;
            self.next = (self.next + 1) % capacity;
        }
    }
}

/// The DT-CORL learner: the belief and its optimiser, the CQL-SAC core, and (v1) the pool of
/// belief-generated transitions.
pub struct DtCorl {
    /// The hyper-parameters it was built with.
    pub cfg: DtCorlConfig,
    /// The transformer belief b, trained further until `belief_train_until` (v1) or jointly (v2).
    pub belief: Belief,
    /// Adam on the belief (learning rate `belief_lr`).
    pub belief_opt: Adam,
    /// The CQL-SAC networks on normalised states (v2 uses only its networks, not its update).
    pub core: CqlCore,
    /// v1's synthetic transitions (empty under v2).
    pub pool: Pool,
    norm: StateNorm,
    data: Arc<OfflineData>,
    /// Window starts the belief trains and generates on, and the held-out ones.
    train_starts: Vec<usize>,
    heldout: belief::Windows,
    delay: usize,
    gamma: f32,
    belief_mse: Option<f64>,
    /// The pretrained belief's error on the same held-out windows, before any training here:
    /// where `belief_mse` starts from.
    belief_mse_pretrained: f64,
    /// v2: starts k whose window k..k+Δ (Δ + 1 transitions) lies in one training episode.
    v2_starts: Vec<usize>,
    /// v2: belief-normalised z → the networks' input x = z·scale + shift.
    to_input: (Vec<f64>, Vec<f64>),
    /// v2: the last step's (L_b, L_Q, L_π).
    v2_losses: Option<[f32; 3]>,
}

/// v2's joint objective (the module docs' L_b + L_Q + L_π) on windows `w` (from s_k over Δ
/// actions); `a_t` `[B, |A|]` the data actions at t = k + Δ, `y` `[B, 1]` the critics'
/// targets, `eps` the actor's noise. `to_input` maps the belief's normalised forecast to the
/// networks' input. Returns (total, L_b, L_Q, L_π).
#[allow(clippy::too_many_arguments)]
pub fn v2_loss<'a, T: autograd::Float>(
    g: &mut Graph<'a, T>,
    model: &'a belief::Forecaster<T>,
    critic: &'a crate::common::sac::TwinCritic<T>,
    actor: &'a crate::common::sac::GaussianActor<T>,
    head: &nn::heads::TanhGaussian,
    w: &belief::Windows<T>,
    to_input: (&[f64], &[f64]),
    a_t: autograd::Var,
    y: autograd::Var,
    eps: Tensor<T>,
    alpha: T,
    bc_weight: T,
    rl_weight: T,
    train_rng: Option<&mut dyn rand::Rng>,
) -> (autograd::Var, autograd::Var, autograd::Var, autograd::Var) {
    use crate::common::sac::weighted_mean;
    let (b, delay, sd) = (w.lengths.len(), w.actions.dims()[1], w.s0.dims()[1]);
    let (s0, acts) = (g.constant(w.s0.clone()), g.constant(w.actions.clone()));
    let pred = model.forecast(g, s0, acts, train_rng);
    let l_b = belief::masked_mse(g, pred, &w.targets, &w.mask);
    // x_t: the forecast of s_{k+Δ}, in the networks' normalisation
    let z = g.narrow(pred, 1, delay - 1, 1);
    let z = g.reshape(z, [b, sd]);
    let scale = g.constant(Tensor::from_fn([sd], |j| T::from_f64(to_input.0[j])));
    let shift = g.constant(Tensor::from_fn([sd], |j| T::from_f64(to_input.1[j])));
    let x = g.mul(z, scale);
    let x = g.add(x, shift);
    // η x + (1 − η) sg(x): x's value, η of the RL gradients into the belief
    let x = if rl_weight == T::ONE {
        x
    } else {
        let kept = g.mul_scalar(x, rl_weight);
        let held = g.detach(x);
        let held = g.mul_scalar(held, T::ONE - rl_weight);
        g.add(kept, held)
    };
    // critics on the belief state
    let (q1, q2) = critic.both(g, x, a_t);
    let (d1, d2) = (g.sub(q1, y), g.sub(q2, y));
    let (s1, s2) = (g.square(d1), g.square(d2));
    let (m1, m2) = (weighted_mean(g, s1, None), weighted_mean(g, s2, None));
    let l_q = g.add(m1, m2);
    // the constrained actor: soft policy improvement plus λ‖μ_π − a‖²
    let (a_pi, log_prob) = actor.sample(g, head, x, eps);
    let q = g.frozen(|g| critic.min(g, x, a_pi));
    let ent = g.mul_scalar(log_prob, alpha);
    let improve = g.sub(ent, q);
    let improve = g.mean(improve);
    let mu = actor.mean_action(g, head, x);
    let gap = g.sub(mu, a_t);
    let gap2 = g.square(gap);
    let bc = g.mean(gap2);
    let bc = g.mul_scalar(bc, bc_weight);
    let l_pi = g.add(improve, bc);
    let total = g.add(l_b, l_q);
    let total = g.add(total, l_pi);
    (total, l_b, l_q, l_pi)
}

impl DtCorl {
    /// A learner for an env of `dims` (a bounded action box) at deployment delay `delay`, on the
    /// transformer `belief` and the offline `data`, seeded; errors on a belief of another kind, a
    /// dataset that leaves no training or held-out episode, or (v2) no window of Δ + 1 steps. Under
    /// v1 it fills the pool first.
    pub fn new(
        dims: &EnvDims,
        cfg: DtCorlConfig,
        belief: Belief,
        data: Arc<OfflineData>,
        delay: usize,
        seed: u64,
    ) -> Result<Self, RlError> {
        let (low, high) = crate::algorithms::sac::SacConfig::action_box(dims, "dtcorl")?;
        if belief.cfg.kind != BeliefKind::Transformer {
            return Err(RlError::config(format!(
                "agent.belief: dtcorl uses a transformer belief, this one is {}",
                belief.cfg.kind.name()
            )));
        }
        let d = &data.data;
        let (train_starts, held) = belief::split(d, cfg.holdout_every);
        if train_starts.is_empty() || held.is_empty() {
            return Err(RlError::config(format!(
                "--dataset: its {} episodes leave no training or no held-out episode (agent.holdout_every = {})",
                d.episodes().len(),
                cfg.holdout_every
            )));
        }
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let picks: Vec<usize> = (0..cfg.eval_windows)
            .map(|_| held[rng.random_range(0..held.len())])
            .collect();
        let heldout = belief::windows(d, &belief.norm, &picks, belief.cfg.delay);
        let belief_mse_pretrained = belief::forecast_error(&belief, &heldout, 0).model;
        let core = CqlCore::new(dims.state_dim, &low, &high, cfg.cql.clone(), &mut rng);
        let held_set: std::collections::HashSet<usize> = held.iter().copied().collect();
        let v2_starts: Vec<usize> = d
            .window_starts(delay + 1)
            .into_iter()
            .filter(|k| !held_set.contains(k))
            .collect();
        if cfg.variant == "v2" && v2_starts.is_empty() {
            return Err(RlError::config(format!(
                "--dataset: no training episode holds a window of Δ + 1 = {} steps",
                delay + 1
            )));
        }
        // x = (ŝ − m) / σ with ŝ = z σ_b + m_b: x = z σ_b/σ + (m_b − m)/σ
        let to_input = {
            let (bm, bs) = (&belief.norm.mean, &belief.norm.std);
            let (m, sd) = (&data.state_mean, &data.state_std);
            (
                (0..bm.len()).map(|j| (bs[j] / sd[j]) as f64).collect(),
                (0..bm.len())
                    .map(|j| ((bm[j] - m[j]) / sd[j]) as f64)
                    .collect(),
            )
        };
        let mut out = DtCorl {
            belief_opt: Adam::new(&belief.model, AdamConfig::lr(cfg.belief_lr)),
            gamma: cfg.cql.gamma as f32,
            norm: StateNorm {
                mean: data.state_mean.clone(),
                std: data.state_std.clone(),
            },
            cfg,
            belief,
            core,
            pool: Pool::default(),
            data,
            train_starts,
            heldout,
            delay,
            belief_mse: None,
            belief_mse_pretrained,
            v2_starts,
            to_input,
            v2_losses: None,
        };
        // v1: the pool's first fill, from its own stream (the loop's starts after it)
        if out.cfg.variant == "v1" {
            out.regenerate(&mut rng);
        }
        Ok(out)
    }

    fn normalised(&self, s: &[f32]) -> Vec<f32> {
        s.iter()
            .zip(&self.norm.mean)
            .zip(&self.norm.std)
            .map(|((v, m), d)| (v - m) / d)
            .collect()
    }

    /// `regeneration_windows` windows of Δ steps from random training starts, forecast by
    /// the belief; every step inside a window becomes a synthetic transition.
    fn regenerate(&mut self, rng: &mut impl Rng) {
        let d = &self.data.data;
        let starts: Vec<usize> = (0..self.cfg.regeneration_windows)
            .map(|_| self.train_starts[rng.random_range(0..self.train_starts.len())])
            .collect();
        let w = belief::windows::<f32>(d, &self.belief.norm, &starts, self.delay);
        let pred = self.belief.forecast_windows(&w);
        let (sd, ad, delay) = (d.obs_dim, d.act_dim, self.delay);
        let p = pred.data();
        for (k, &i) in starts.iter().enumerate() {
            // ŝ_0 is the true s_i; ŝ_m (m ≥ 1) the forecast at position m − 1
            let state_at = |m: usize| -> Vec<f32> {
                if m == 0 {
                    d.observation(i).to_vec()
                } else {
                    let at = (k * delay + m - 1) * sd;
                    self.belief.norm.invert(&p[at..at + sd])
                }
            };
            for m in 0..w.lengths[k] {
                let row = i + m;
                let (s, s2) = (
                    self.normalised(&state_at(m)),
                    self.normalised(&state_at(m + 1)),
                );
                self.pool.push(
                    &s,
                    &d.actions[row * ad..(row + 1) * ad],
                    d.rewards[row],
                    &s2,
                    d.terminals[row],
                    self.cfg.pool_capacity,
                );
            }
        }
    }

    /// `steps` steps of the belief's own loss on training windows; returns the held-out MSE.
    fn train_belief(&mut self, steps: usize, rng: &mut Xoshiro256PlusPlus) -> f64 {
        let d = &self.data.data;
        for _ in 0..steps {
            let picks: Vec<usize> = (0..self.cfg.belief_batch)
                .map(|_| self.train_starts[rng.random_range(0..self.train_starts.len())])
                .collect();
            let batch = belief::windows::<f32>(d, &self.belief.norm, &picks, self.belief.cfg.delay);
            let grads = {
                let mut g = Graph::new();
                let loss = self.belief.model.loss(&mut g, &batch, Some(rng));
                g.backward(loss)
            };
            self.belief_opt.step(&mut self.belief.model, &grads);
        }
        belief::forecast_error(&self.belief, &self.heldout, 0).model
    }

    /// The mixed batch: the real rows' normalised (s, s′) stacked over the pool's samples.
    fn mixed(&self, real: &Batch, rng: &mut impl Rng) -> (Batch, Tensor, Tensor) {
        let (sd, ad) = (self.data.data.obs_dim, self.data.data.act_dim);
        let (nr, ns) = (real.len(), self.cfg.synthetic_batch);
        let norm_rows = |t: &Tensor| -> Vec<f32> {
            t.data()
                .chunks_exact(sd)
                .flat_map(|r| self.normalised(r))
                .collect()
        };
        let mut x = norm_rows(real.state());
        let mut x2 = norm_rows(real.next_state());
        let mut actions = real.actions.data().to_vec();
        let mut rewards = real.rewards.data().to_vec();
        let mut dones = real.dones.data().to_vec();
        let mut discounts = real.discounts.data().to_vec();
        for _ in 0..ns {
            let j = rng.random_range(0..self.pool.len());
            x.extend_from_slice(&self.pool.states[j * sd..(j + 1) * sd]);
            x2.extend_from_slice(&self.pool.next_states[j * sd..(j + 1) * sd]);
            actions.extend_from_slice(&self.pool.actions[j * ad..(j + 1) * ad]);
            rewards.push(self.pool.rewards[j]);
            dones.push(if self.pool.dones[j] { 1.0 } else { 0.0 });
            discounts.push(self.gamma);
        }
        let n = nr + ns;
        let batch = plain_batch(n, ad, actions, rewards, dones, discounts);
        (
            batch,
            Tensor::from_vec([n, sd], x),
            Tensor::from_vec([n, sd], x2),
        )
    }

    /// One v2 step (the module docs' joint objective).
    fn update_v2(&mut self, rng: &mut Xoshiro256PlusPlus) {
        let d = &self.data.data;
        let (b, delay, ad) = (self.cfg.cql.batch_size, self.delay, d.act_dim);
        let starts: Vec<usize> = (0..b)
            .map(|_| self.v2_starts[rng.random_range(0..self.v2_starts.len())])
            .collect();
        let w = belief::windows::<f32>(d, &self.belief.norm, &starts, delay);
        let next: Vec<usize> = starts.iter().map(|k| k + 1).collect();
        let w_next = belief::windows::<f32>(d, &self.belief.norm, &next, delay);
        let rows: Vec<usize> = starts.iter().map(|k| k + delay).collect();
        let a_t: Vec<f32> = rows.iter().flat_map(|&i| d.action(i).to_vec()).collect();
        let batch = plain_batch(
            b,
            ad,
            a_t,
            rows.iter().map(|&i| d.rewards[i]).collect(),
            rows.iter()
                .map(|&i| if d.terminals[i] { 1.0 } else { 0.0 })
                .collect(),
            vec![self.gamma; b],
        );
        // x_{t+1}: the belief's forecast of s_{k+Δ+1} from s_{k+1}, without a tape
        let z_next = self.belief.forecast_windows(&w_next);
        let sd = d.obs_dim;
        let (scale, shift) = (&self.to_input.0, &self.to_input.1);
        let x_next = Tensor::from_fn([b, sd], |k| {
            let (i, j) = (k / sd, k % sd);
            let z = z_next.data()[(i * delay + delay - 1) * sd + j] as f64;
            (z * scale[j] + shift[j]) as f32
        });
        let alpha = self.core.temperature.alpha();
        let backup_alpha = if self.cfg.cql.backup_entropy {
            alpha
        } else {
            0.0
        };
        let y = crate::common::sac::soft_target(
            &self.core.actor,
            &self.core.target_critic,
            &self.core.head,
            &x_next,
            &x_next,
            backup_alpha,
            &batch,
            rng,
        );
        let eps = nn::heads::standard_normal([b, ad], rng);
        let (grads, losses) = {
            let mut g = Graph::new();
            let (av, yv) = (g.constant_ref(&batch.actions), g.constant_ref(&y));
            let (total, l_b, l_q, l_pi) = v2_loss(
                &mut g,
                &self.belief.model,
                &self.core.critic,
                &self.core.actor,
                &self.core.head,
                &w,
                (scale, shift),
                av,
                yv,
                eps,
                alpha,
                self.cfg.bc_weight as f32,
                self.cfg.belief_rl_weight as f32,
                Some(rng),
            );
            let losses = [g.item(l_b), g.item(l_q), g.item(l_pi)];
            (g.backward(total), losses)
        };
        self.belief_opt.step(&mut self.belief.model, &grads);
        self.core.critic_opt.step(&mut self.core.critic, &grads);
        self.core.actor_opt.step(&mut self.core.actor, &grads);
        nn::soft_update(
            &mut self.core.target_critic,
            &self.core.critic,
            self.cfg.cql.tau,
        );
        self.v2_losses = Some(losses);
    }
}

/// A batch of only the columns every update reads (DT-CORL's mixed and v2 batches have no
/// replay slots: nothing writes priorities back).
fn plain_batch(
    n: usize,
    ad: usize,
    actions: Vec<f32>,
    rewards: Vec<f32>,
    dones: Vec<f32>,
    discounts: Vec<f32>,
) -> Batch {
    Batch {
        slots: vec![usize::MAX; n],
        actions: Tensor::from_vec([n, ad], actions),
        rewards: Tensor::from_vec([n, 1], rewards),
        dones: Tensor::from_vec([n, 1], dones),
        discounts: Tensor::from_vec([n, 1], discounts),
        weights: None,
        view: None,
        next_view: None,
        state: None,
        next_state: None,
        aux_view: None,
        next_aux_view: None,
        delays: None,
        next_delays: None,
        masks: None,
        features: None,
        next_features: None,
        unseen_states: None,
        unseen_counts: None,
    }
}

impl Policy for DtCorl {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let s_hat = self.belief.current_state(view);
        let x = self.normalised(&s_hat);
        Action::F32(self.core.act(&x, mode == Mode::Explore, rng))
    }
}

impl OffPolicyLearner for DtCorl {
    fn columns(&self) -> Columns {
        Columns {
            state: true,
            ..Columns::default()
        }
    }
    fn action_coding(&self) -> ActionCoding {
        ActionCoding::Continuous {
            dim: self.core.low.len(),
        }
    }
    fn gamma(&self) -> f64 {
        self.cfg.cql.gamma
    }
    fn batch_size(&self) -> usize {
        self.cfg.cql.batch_size
    }
    fn learn(&mut self, _: &Batch, _: UpdateContext, _: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        unreachable!("DT-CORL samples its own mixed batches (update)")
    }
    fn update(&mut self, replay: &mut Replay, ctx: UpdateContext, rng: &mut Xoshiro256PlusPlus) {
        if self.cfg.variant == "v2" {
            // the belief trains every step; its held-out error is measured as v1's is
            if ctx.update > 0 && ctx.update.is_multiple_of(self.cfg.regenerate_every) {
                self.belief_mse =
                    Some(belief::forecast_error(&self.belief, &self.heldout, 0).model);
            }
            self.update_v2(rng);
            return;
        }
        if ctx.update > 0 && ctx.update.is_multiple_of(self.cfg.regenerate_every) {
            if ctx.update <= self.cfg.belief_train_until {
                let steps = match self.cfg.belief_steps {
                    0 => self.train_starts.len().div_ceil(self.cfg.belief_batch),
                    n => n,
                };
                self.belief_mse = Some(self.train_belief(steps, rng));
            }
            self.regenerate(rng);
        }
        let real = replay.sample(self.cfg.cql.batch_size, rng);
        let (batch, x, x2) = self.mixed(&real, rng);
        self.core.update(&batch, &x, &x2, rng);
    }
    fn metrics(&self, _: Clock) -> Vec<(&'static str, f64)> {
        let mut m = match self.v2_losses {
            Some([b, q, pi]) => vec![
                ("belief_loss", b as f64),
                ("critic_loss", q as f64),
                ("actor_loss", pi as f64),
            ],
            None => {
                let mut m = self.core.metrics();
                m.push(("pool_size", self.pool.len() as f64));
                m
            }
        };
        if let Some(e) = self.belief_mse {
            m.push(("belief_mse", e));
        }
        m.push(("belief_mse_pretrained", self.belief_mse_pretrained));
        m
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        self.core.save(dir, "")?;
        self.belief.save(&dir.join("belief.safetensors"), &[])?;
        save_opt(dir, "belief_opt", &self.belief_opt)?;
        crate::checkpoint::save_json(&self.norm, &dir.join("state_norm.json"))?;
        crate::checkpoint::save_json(
            &(self.pool.next, self.belief_mse),
            &dir.join("pool_state.json"),
        )?;
        if self.pool.is_empty() {
            // v2 keeps no pool
            return Ok(());
        }
        pool_dataset(&self.pool, self.data.data.obs_dim, self.data.data.act_dim)
            .save(&dir.join("pool.safetensors"))
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        self.core.load(dir, "")?;
        self.belief = Belief::load(&dir.join("belief.safetensors"))?;
        self.belief_opt = load_opt(dir, "belief_opt", &self.belief.model)?;
        self.norm = crate::checkpoint::load_json(&dir.join("state_norm.json"))?;
        let (next, mse): (usize, Option<f64>) =
            crate::checkpoint::load_json(&dir.join("pool_state.json"))?;
        let path = dir.join("pool.safetensors");
        let p = if path.exists() {
            Dataset::load(&path)?
        } else {
            Dataset::new(
                self.data.data.obs_dim,
                self.data.data.act_dim,
                Default::default(),
            )
        };
        self.pool = Pool {
            states: p.observations,
            actions: p.actions,
            rewards: p.rewards,
            next_states: p.next_observations,
            dones: p.terminals,
            next,
        };
        self.belief_mse = mse;
        self.v2_losses = None;
        Ok(())
    }
}

/// The pool in the dataset file format (each transition its own episode), for checkpoints.
fn pool_dataset(pool: &Pool, sd: usize, ad: usize) -> Dataset {
    let mut d = Dataset::new(sd, ad, Default::default());
    d.info.kind = "dtcorl-pool".into();
    for i in 0..pool.len() {
        d.push(
            &pool.states[i * sd..(i + 1) * sd],
            &pool.actions[i * ad..(i + 1) * ad],
            pool.rewards[i],
            &pool.next_states[i * sd..(i + 1) * sd],
            pool.dones[i],
            !pool.dones[i],
            true,
        );
    }
    d
}

fn build(
    spec: &envs::EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    let dims = crate::trainer::agent_dims(spec)?;
    let belief = crate::common::offline::load_belief(agent, spec, &dims, "dtcorl")?;
    let mut own = agent.clone();
    own.remove("belief");
    let delay = spec.delay.obs_delay;
    crate::offline::build(spec, trainer, &own, |dims, c: DtCorlConfig, data, cfg| {
        Ok(Box::new(DtCorl::new(
            dims,
            c,
            belief,
            data.clone(),
            delay,
            cfg.seed ^ 0x0D7C_0E10,
        )?))
    })
}

/// The registry entry `dtcorl`.
pub static DTCORL: Algorithm = Algorithm {
    name: "dtcorl",
    paper: "Zhan et al. 2025, DT-CORL: delay-transformer belief, policy-constrained offline RL (v1; algorithms.md §15)",
    summary: "offline (--dataset): CQL-SAC on real + belief-generated transitions, acting on the belief's ŝ_t",
    actions: Actions::Continuous,
    delays: CONSTANT_DELAYED,
    envs: &[],
    resolve: crate::common::offline::resolve::<DtCorlConfig, true>,
    build,
};
