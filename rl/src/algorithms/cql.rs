//! Conservative Q-Learning, SAC-based, as CORL's `cql.py` (Kumar et al. 2020; algorithms.md
//! §15), with the log-sum-exp the reference code intends (§20 row 8: over all 3 × n sampled
//! actions of each state, with the importance-sampling corrections).
//!
//! ```text
//! target     y = r + γ(1 − d) [min_j Q̄_j(x', ã') (− α log π(ã'|x') with backup_entropy)],  ã' ~ π(·|x')
//! penalty    for each critic j, with n samples each of
//!              u ~ U(box)                    corrected by − log p_U(u) = + Σ log(hi − lo)
//!              ã ~ π(·|x)   (detached)       corrected by − log π(ã|x)
//!              ã' ~ π(·|x') (detached)       corrected by − log π(ã'|x')
//!            all scored at x:  P_j = mean_b [T log Σ_{3n} exp((Q_j(x, a_k) − corr_k) / T) − Q_j(x, a_b)]
//! critic     L_Q = Σ_j mean_b (Q_j(x, a) − y)² + α_cql Σ_j P_j
//! actor      L_π = mean_b [α log π(ã|x) − min_j Q_j(x, ã)],  ã ~ π(·|x) reparameterised
//! α          L_α = mean_b [−α (log π(ã|x) + H̄)]   (automatic entropy, H̄ = −|A|)
//! targets    θ̄ ← τθ + (1 − τ)θ̄
//! ```
//!
//! Every loss is built on the weights before the step (CORL's order: α, actor, critics,
//! then the targets), so the penalty's and the target's policy samples come from the actor
//! before its update.
//!
//! Deviations from CORL, stated: its actor's log-std is `m · raw + o` with two extra learned
//! scalars (m = 1, o = −1 at start), ours the raw head clamped to [−20, 2] (a
//! reparameterisation of the same head's bias and scale); its critics' last layer is
//! orthogonal with gain 1e-2, ours orthogonal with the hidden layers' gain √2.
//!
//! x is the learner's input (`common::offline`): `cql` the state, `aug-cql` the augmented
//! state, `belief-cql` a frozen belief's forecast.

use std::path::Path;

use autograd::{Float, Graph, Tensor, Var};
use envs::{Action, AgentView};
use nn::LogStd;
use nn::heads::{TanhGaussian, standard_normal};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Init, Module};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, RngExt, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::common::offline::Input;
use crate::common::sac::{
    GaussianActor, SacNets, SacNetsMut, Temperature, TwinCritic, actor_step, soft_target,
    weighted_mean,
};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::registry::Validate;
use crate::replay::{ActionCoding, Batch, Columns};
use crate::trainer::EnvDims;

/// CQL's settings (`[agent]` of `cql`, `aug-cql`, `belief-cql`, and DT-CORL's `[agent.cql]`);
/// defaults: algorithms.md §15's table (CORL's locomotion settings).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CqlConfig {
    /// Hidden sizes of the actor's trunk (default `[256, 256, 256]`).
    pub actor_hidden: Vec<usize>,
    /// Hidden sizes of each critic (default `[256, 256, 256]`).
    pub critic_hidden: Vec<usize>,
    /// Adam's learning rate for the actor (default 3e-5).
    pub actor_lr: f64,
    /// Adam's learning rate for the twin critics (default 3e-4).
    pub critic_lr: f64,
    /// Adam's learning rate for log α (default 3e-5).
    pub alpha_lr: f64,
    /// α_cql, the penalty's weight.
    pub cql_alpha: f64,
    /// T of the log-sum-exp.
    pub cql_temperature: f64,
    /// n: samples of each of the three kinds per state.
    pub cql_samples: usize,
    /// Subtract α log π(ã'|x') in the target (CORL: off).
    pub backup_entropy: bool,
    /// Learn α (off: α stays `initial_alpha`).
    pub autotune: bool,
    /// α's starting value, positive (default 1).
    pub initial_alpha: f64,
    /// τ of the Polyak target update θ̄ ← τθ + (1 − τ)θ̄, in [0, 1] (default 5e-3).
    pub tau: f64,
    /// γ, the discount factor in [0, 1] (default 0.99).
    pub gamma: f64,
    /// Dataset transitions per update (default 256).
    pub batch_size: usize,
}

impl Default for CqlConfig {
    /// algorithms.md §15's table (CORL's locomotion settings).
    fn default() -> Self {
        CqlConfig {
            actor_hidden: vec![256, 256, 256],
            critic_hidden: vec![256, 256, 256],
            actor_lr: 3e-5,
            critic_lr: 3e-4,
            alpha_lr: 3e-5,
            cql_alpha: 10.0,
            cql_temperature: 1.0,
            cql_samples: 10,
            backup_entropy: false,
            autotune: true,
            initial_alpha: 1.0,
            tau: 5e-3,
            gamma: 0.99,
            batch_size: 256,
        }
    }
}

impl Validate for CqlConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |k: &str, m: &str| Err(RlError::config(format!("agent.{k}: {m}")));
        for (k, h) in [
            ("actor_hidden", &self.actor_hidden),
            ("critic_hidden", &self.critic_hidden),
        ] {
            if h.is_empty() || h.contains(&0) {
                return bad(k, "one or more positive widths");
            }
        }
        for (k, v) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("alpha_lr", self.alpha_lr),
            ("cql_temperature", self.cql_temperature),
            ("initial_alpha", self.initial_alpha),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(k, "must be a positive number");
            }
        }
        if !(self.cql_alpha >= 0.0 && self.cql_alpha.is_finite()) {
            return bad("cql_alpha", "must be a number >= 0");
        }
        if self.cql_samples == 0 {
            return bad("cql_samples", "must be >= 1");
        }
        if !(0.0..=1.0).contains(&self.tau) {
            return bad("tau", "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&self.gamma) {
            return bad("gamma", "must be in [0, 1]");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be >= 1");
        }
        Ok(())
    }
}

/// The CQL critic loss (the module docs' L_Q): TD at (x, a) towards `y`, plus α_cql times
/// each critic's penalty over the out-of-data samples. `x_rep` `[B·3n, d]` repeats each
/// state 3n times, `a_ood` `[B·3n, |A|]` holds its samples (row b·3n + k), `corrections`
/// `[B·3n, 1]` their log-densities. Returns (loss, Q1 − y, mean penalty over the critics).
#[allow(clippy::too_many_arguments)]
pub fn cql_critic_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    critic: &'a TwinCritic<T>,
    x: Var,
    a: Var,
    y: Var,
    x_rep: Var,
    a_ood: Var,
    corrections: Var,
    samples_per_state: usize,
    cql_alpha: T,
    temperature: T,
) -> (Var, Var, Var) {
    let b = g.shape(x).dim(0);
    let (q1, q2) = critic.both(g, x, a);
    let (d1, d2) = (g.sub(q1, y), g.sub(q2, y));
    let (s1, s2) = (g.square(d1), g.square(d2));
    let (l1, l2) = (weighted_mean(g, s1, None), weighted_mean(g, s2, None));
    let td = g.add(l1, l2);
    let (o1, o2) = critic.both(g, x_rep, a_ood);
    let mut penalty = None;
    for (ood, q) in [(o1, q1), (o2, q2)] {
        let corrected = g.sub(ood, corrections);
        let rows = g.reshape(corrected, [b, samples_per_state]);
        let scaled = g.mul_scalar(rows, T::ONE / temperature);
        let lse = g.logsumexp_last(scaled);
        let lse = g.mul_scalar(lse, temperature);
        let gap = g.sub(lse, q);
        let p = g.mean(gap);
        penalty = Some(match penalty {
            None => p,
            Some(prev) => g.add(prev, p),
        });
    }
    let penalty = penalty.expect("two critics");
    let weighted = g.mul_scalar(penalty, cql_alpha);
    let loss = g.add(td, weighted);
    let mean_penalty = g.mul_scalar(penalty, T::from_f64(0.5));
    (loss, d1, mean_penalty)
}

/// The out-of-data samples of a batch (all without a tape): each state repeated 3n times,
/// its n uniform, n current-policy and n next-policy actions, and their log-densities.
pub struct OodSamples {
    /// Each state repeated 3n times, `[B·3n, d]`.
    pub x_rep: Tensor,
    /// Per state, its n uniform, n current-policy and n next-policy actions in that order,
    /// `[B·3n, |A|]`.
    pub actions: Tensor,
    /// The log-density of each sample under its proposal (log p_U, log π(ã|x), log π(ã'|x')),
    /// `[B·3n, 1]`, subtracted from Q before the log-sum-exp.
    pub corrections: Tensor,
}

/// Draws `OodSamples` for states `x` and next states `x_next` `[B, d]`.
#[allow(clippy::too_many_arguments)]
pub fn ood_samples(
    actor: &GaussianActor,
    head: &TanhGaussian,
    low: &[f64],
    high: &[f64],
    x: &Tensor,
    x_next: &Tensor,
    n: usize,
    rng: &mut impl Rng,
) -> OodSamples {
    let (b, d, ad) = (x.dims()[0], x.dims()[1], low.len());
    // log p_U = −Σ_j log(hi_j − lo_j) (CORL's box [−1, 1]: log 0.5^|A|)
    let log_uniform: f64 = -low.iter().zip(high).map(|(l, h)| (h - l).ln()).sum::<f64>();
    // n samples per state from one pass of the actor's trunk: the rows' (μ, log σ) repeat,
    // only their noise differs (CORL repeats the states and runs the whole actor 10 times)
    let policy = |input: &Tensor, eps: Tensor| {
        let mut g = Graph::inference();
        let xv = g.constant_ref(input);
        let (mean, raw) = actor.distribution(&mut g, xv);
        let rows: Vec<usize> = (0..b).flat_map(|i| std::iter::repeat_n(i, n)).collect();
        let (mean, raw) = (g.index_rows(mean, &rows), g.index_rows(raw, &rows));
        let (a, lp) = head.sample(&mut g, mean, raw, eps);
        (g.data(a).to_vec(), g.data(lp).to_vec())
    };
    let uniform: Vec<f32> = (0..b * n * ad)
        .map(|k| rng.random_range(low[k % ad]..high[k % ad]) as f32)
        .collect();
    let (cur_a, cur_lp) = policy(x, standard_normal([b * n, ad], rng));
    let (next_a, next_lp) = policy(x_next, standard_normal([b * n, ad], rng));
    let k3 = 3 * n;
    let mut x_rep = Vec::with_capacity(b * k3 * d);
    let mut actions = Vec::with_capacity(b * k3 * ad);
    let mut corr = Vec::with_capacity(b * k3);
    for i in 0..b {
        let row = &x.data()[i * d..(i + 1) * d];
        for _ in 0..k3 {
            x_rep.extend_from_slice(row);
        }
        let span = |v: &[f32], w: usize| v[i * n * w..(i + 1) * n * w].to_vec();
        actions.extend(span(&uniform, ad));
        corr.extend(std::iter::repeat_n(log_uniform as f32, n));
        actions.extend(span(&cur_a, ad));
        corr.extend(span(&cur_lp, 1));
        actions.extend(span(&next_a, ad));
        corr.extend(span(&next_lp, 1));
    }
    OodSamples {
        x_rep: Tensor::from_vec([b * k3, d], x_rep),
        actions: Tensor::from_vec([b * k3, ad], actions),
        corrections: Tensor::from_vec([b * k3, 1], corr),
    }
}

/// The CQL-SAC networks and update (the module docs' steps), on inputs chosen by the caller
/// (DT-CORL's v1 runs it on mixed real and belief batches).
pub struct CqlCore {
    /// The hyper-parameters it was built with.
    pub cfg: CqlConfig,
    /// The tanh-Gaussian policy π(·|x) (PyTorch-default init).
    pub actor: GaussianActor,
    /// The twin critics Q_1, Q_2 on (x, a) (orthogonal init, gain √2).
    pub critic: TwinCritic,
    /// Q̄_1, Q̄_2: the Polyak-averaged copies the target bootstraps from.
    pub target_critic: TwinCritic,
    /// α and its optimiser.
    pub temperature: Temperature,
    /// The tanh squashing onto the action box; log-std clamped to [−20, 2].
    pub head: TanhGaussian,
    /// Adam on the actor (learning rate `cfg.actor_lr`).
    pub actor_opt: Adam,
    /// Adam on both critics (learning rate `cfg.critic_lr`).
    pub critic_opt: Adam,
    /// The action box's lower bounds, one per action dimension (the uniform proposal's support).
    pub low: Vec<f64>,
    /// The action box's upper bounds, one per action dimension.
    pub high: Vec<f64>,
    last: Vec<(&'static str, f64)>,
}

impl CqlCore {
    /// A core on `input`-wide inputs with the action box `low`..`high`.
    pub fn new(
        input: usize,
        low: &[f64],
        high: &[f64],
        cfg: CqlConfig,
        rng: &mut impl Rng,
    ) -> Self {
        let ad = low.len();
        let actor = GaussianActor::new(input, &cfg.actor_hidden, ad, Init::TorchDefault, rng);
        let critic = TwinCritic::new(
            input,
            ad,
            &cfg.critic_hidden,
            Init::Orthogonal {
                gain: std::f64::consts::SQRT_2,
            },
            rng,
        );
        CqlCore {
            actor_opt: Adam::new(&actor, AdamConfig::lr(cfg.actor_lr)),
            critic_opt: Adam::new(&critic, AdamConfig::lr(cfg.critic_lr)),
            temperature: Temperature::new(cfg.initial_alpha, ad, cfg.alpha_lr, cfg.autotune),
            head: TanhGaussian::new(low, high, LogStd::BPQL),
            target_critic: critic.clone(),
            low: low.to_vec(),
            high: high.to_vec(),
            cfg,
            actor,
            critic,
            last: Vec::new(),
        }
    }

    /// One CQL update on inputs `x`, `x_next` `[B, d]` and the batch's actions, rewards,
    /// flags and discounts.
    pub fn update(&mut self, batch: &Batch, x: &Tensor, x_next: &Tensor, rng: &mut impl Rng) {
        let cfg = &self.cfg;
        let alpha = self.temperature.alpha();
        // 1. what the critic step needs, from the actor before its step
        let backup_alpha = if cfg.backup_entropy { alpha } else { 0.0 };
        let y = soft_target(
            &self.actor,
            &self.target_critic,
            &self.head,
            x_next,
            x_next,
            backup_alpha,
            batch,
            rng,
        );
        let ood = ood_samples(
            &self.actor,
            &self.head,
            &self.low,
            &self.high,
            x,
            x_next,
            cfg.cql_samples,
            rng,
        );
        // 2. actor on L_π (critics before their step), then α on the same sample
        let actor = actor_step(
            &mut self.actor,
            &mut self.actor_opt,
            &self.critic,
            &self.head,
            x,
            x,
            alpha,
            None,
            rng,
        );
        self.temperature.step(&actor.log_prob);
        // 3. critics on TD + α_cql · penalty
        let (grads, loss, penalty, mean_q) = {
            let mut g = Graph::new();
            let (xv, av, yv) = (
                g.constant_ref(x),
                g.constant_ref(&batch.actions),
                g.constant_ref(&y),
            );
            let (xr, ar, cr) = (
                g.constant(ood.x_rep),
                g.constant(ood.actions),
                g.constant(ood.corrections),
            );
            let (loss, td, penalty) = cql_critic_loss(
                &mut g,
                &self.critic,
                xv,
                av,
                yv,
                xr,
                ar,
                cr,
                3 * cfg.cql_samples,
                cfg.cql_alpha as f32,
                cfg.cql_temperature as f32,
            );
            let n = batch.len() as f32;
            let mean_q = g
                .data(td)
                .iter()
                .zip(y.data())
                .map(|(d, y)| d + y)
                .sum::<f32>()
                / n;
            let (l, p) = (g.item(loss), g.item(penalty));
            (g.backward(loss), l, p, mean_q)
        };
        self.critic_opt.step(&mut self.critic, &grads);
        // 4. targets
        nn::soft_update(&mut self.target_critic, &self.critic, self.cfg.tau);
        self.last = vec![
            ("critic_loss", loss as f64),
            ("cql_penalty", penalty as f64),
            ("mean_q", mean_q as f64),
            ("actor_loss", actor.loss as f64),
            ("alpha", self.temperature.alpha() as f64),
        ];
    }

    /// The action at one input: sampled or c·tanh(μ) + b.
    pub fn act(&self, x: &[f32], explore: bool, rng: &mut impl Rng) -> Vec<f32> {
        crate::common::sac::act(&self.actor, &self.head, x, explore, rng)
    }

    /// The latest update's `critic_loss`, `cql_penalty`, `mean_q`, `actor_loss` and `alpha` (empty
    /// before the first).
    pub fn metrics(&self) -> Vec<(&'static str, f64)> {
        self.last.clone()
    }

    /// Writes the networks and optimisers into `dir`, their names prefixed by `prefix`
    /// ([`SacNets`]'s files).
    pub fn save(&self, dir: &Path, prefix: &str) -> Result<(), RlError> {
        SacNets {
            actor: &self.actor,
            critic: &self.critic,
            target_critic: &self.target_critic,
            actor_opt: &self.actor_opt,
            critic_opt: &self.critic_opt,
            temperature: &self.temperature,
        }
        .save(dir, prefix)
    }

    /// Reads what [`CqlCore::save`] wrote under `prefix`, checking every name and shape.
    pub fn load(&mut self, dir: &Path, prefix: &str) -> Result<(), RlError> {
        SacNetsMut {
            actor: &mut self.actor,
            critic: &mut self.critic,
            target_critic: &mut self.target_critic,
            actor_opt: &mut self.actor_opt,
            critic_opt: &mut self.critic_opt,
            temperature: &mut self.temperature,
        }
        .load(dir, prefix)
    }

    /// Parameters of the actor and critics (benchmarks report them).
    pub fn parameter_count(&self) -> usize {
        self.actor.num_params() + self.critic.num_params()
    }
}

/// CQL on one input (`cql`, `aug-cql`, `belief-cql`).
pub struct Cql {
    /// What the networks read (state, augmented state or belief forecast) and its normaliser.
    pub input: Input,
    /// The CQL-SAC networks and update.
    pub core: CqlCore,
}

impl Cql {
    /// A learner for an env of `dims` (a bounded action box) reading `input`, seeded; errors on an
    /// action space that is not a bounded box.
    pub fn new(dims: &EnvDims, cfg: CqlConfig, input: Input, seed: u64) -> Result<Self, RlError> {
        let (low, high) = crate::algorithms::sac::SacConfig::action_box(dims, "cql")?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        Ok(Cql {
            core: CqlCore::new(input.dim(), &low, &high, cfg, &mut rng),
            input,
        })
    }
}

impl Policy for Cql {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let x = self.input.act_input(view);
        Action::F32(self.core.act(&x, mode == Mode::Explore, rng))
    }
}

impl OffPolicyLearner for Cql {
    fn columns(&self) -> Columns {
        self.input.columns()
    }
    fn action_coding(&self) -> ActionCoding {
        ActionCoding::Continuous {
            dim: self.core.low.len(),
        }
    }
    fn gamma(&self) -> f64 {
        self.core.cfg.gamma
    }
    fn batch_size(&self) -> usize {
        self.core.cfg.batch_size
    }
    fn features_batch(&mut self, views: &[AgentView]) -> Vec<Vec<f32>> {
        self.input.features(views)
    }
    fn learn(&mut self, batch: &Batch, _: UpdateContext, rng: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        let (x, x_next) = self.input.batch(batch);
        self.core.update(batch, &x, &x_next, rng);
        Vec::new()
    }
    fn metrics(&self, _: Clock) -> Vec<(&'static str, f64)> {
        self.core.metrics()
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        self.core.save(dir, "")?;
        self.input.save(dir)
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        self.core.load(dir, "")?;
        self.input.load(dir)
    }
}

crate::offline_family! {
    CqlConfig,
    |dims, c: CqlConfig, input, cfg| {
        Ok(Box::new(Cql::new(dims, c, input, cfg.seed)?))
    };
    CQL: State,
        "cql",
        "Kumar, Zhou, Tucker & Levine 2020, Conservative Q-Learning (CORL's SAC-based CQL; algorithms.md §15)",
        "CQL from a dataset (--dataset): trains on true states, acts on the newest state that arrived";
    AUG_CQL: Augmented,
        "aug-cql",
        "Augmented-CQL, the DT-CORL baseline (algorithms.md §15)",
        "CQL on augmented states x = (s_{t-Δ}, a_{t-Δ..t-1}) built from dataset windows";
    BELIEF_CQL: Belief,
        "belief-cql",
        "Belief-CQL, the DT-CORL baseline (algorithms.md §15)",
        "CQL on ŝ_t = b(x_t), a frozen pretrained belief (agent.belief)";
}
