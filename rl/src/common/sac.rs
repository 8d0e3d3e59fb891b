//! The parts every SAC-family method is built from (algorithms.md §0.4 and §4): the
//! tanh-Gaussian actor, twin critics with targets, the learned temperature, and the losses.
//!
//! The methods differ only in which input feeds which network — SAC and A-SAC: the view
//! everywhere; BPQL: the actor on the view, the critics on the true state; AD-SAC: the
//! auxiliary view — so every function here takes the actor's input and the critics' input
//! separately, and the losses take optional per-sample weights (PER, SUNRISE). The loss
//! builders are generic over the float type: the learners run them in f32, the
//! gradient-check suite in f64.
//!
//! ```text
//! soft target   y = r^(n) + γ^n (1 − d) [min_j Q̄_j(c', ã') − α log π(ã'|p')],  ã' ~ π(·|p')
//! critic loss   L_Q = Σ_j mean_b w_b (Q_j(c, a) − y)²
//! actor loss    L_π = mean_b w_b [α log π(ã|p) − min_j Q_j(c, ã)],  ã ~ π(·|p) reparameterised
//! temperature   L_α = mean_b [−α (log π(ã|p) + H̄)],  log π a constant, H̄ = −|A|
//! ```
//! with p the actor's input and c the critics' input.

use autograd::{Float, Graph, Param, Tensor, Var};
use nn::heads::{TanhGaussian, standard_normal};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Activation, Init, Linear, Mlp, MlpConfig, impl_module};
use rand::Rng;

use crate::replay::Batch;

/// Trunk MLP with a mean head and a log-std head (the raw log-std; the head's `LogStd`
/// bounds it).
#[derive(Clone, Debug)]
pub struct GaussianActor<T: Float = f32> {
    /// ReLU MLP from the input through the `hidden` sizes (ReLU after the last layer too), shared
    /// by both heads.
    pub trunk: Mlp<T>,
    /// Linear head giving the mean μ `[B, A]` of the pre-tanh Gaussian.
    pub mean: Linear<T>,
    /// Linear head giving the raw, unbounded log-std `[B, A]`.
    pub log_std: Linear<T>,
}
impl_module!(GaussianActor<T> { trunk, mean, log_std });

impl<T: Float> GaussianActor<T> {
    /// An actor on `input` features with trunk sizes `hidden` and `action_dim` outputs per head,
    /// every layer initialised by `init`.
    pub fn new(
        input: usize,
        hidden: &[usize],
        action_dim: usize,
        init: Init,
        rng: &mut impl Rng,
    ) -> Self {
        let sizes: Vec<usize> = std::iter::once(input)
            .chain(hidden.iter().copied())
            .collect();
        let last = *sizes.last().unwrap();
        GaussianActor {
            trunk: MlpConfig::new(&sizes)
                .hidden(Activation::Relu)
                .output(Activation::Relu)
                .init(init)
                .build(rng),
            mean: Linear::new(last, action_dim, true, init, rng),
            log_std: Linear::new(last, action_dim, true, init, rng),
        }
    }
    /// (mean, raw log-std) of the pre-tanh Gaussian at `x` `[B, d]`.
    pub fn distribution<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> (Var, Var) {
        let h = self.trunk.forward(g, x);
        (self.mean.forward(g, h), self.log_std.forward(g, h))
    }
    /// A reparameterised action and its log-probability `[B, 1]`, noise `eps` `[B, A]`.
    pub fn sample<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        head: &TanhGaussian,
        x: Var,
        eps: Tensor<T>,
    ) -> (Var, Var) {
        let (mean, raw) = self.distribution(g, x);
        head.sample(g, mean, raw, eps)
    }
    /// The deterministic action c·tanh(μ) + b.
    pub fn mean_action<'a>(&'a self, g: &mut Graph<'a, T>, head: &TanhGaussian, x: Var) -> Var {
        let (mean, _) = self.distribution(g, x);
        head.deterministic(g, mean)
    }
}

/// Twin Q-networks on [input; action].
#[derive(Clone, Debug)]
pub struct TwinCritic<T: Float = f32> {
    /// The first critic, an MLP [input; action] → `hidden` → 1 (ReLU hidden layers).
    pub q1: Mlp<T>,
    /// The second critic, of the same shape and independently initialised.
    pub q2: Mlp<T>,
}
impl_module!(TwinCritic<T> { q1, q2 });

impl<T: Float> TwinCritic<T> {
    /// Two critics on `input` + `action_dim` features with hidden sizes `hidden`, each initialised
    /// by `init`.
    pub fn new(
        input: usize,
        action_dim: usize,
        hidden: &[usize],
        init: Init,
        rng: &mut impl Rng,
    ) -> Self {
        let sizes: Vec<usize> = std::iter::once(input + action_dim)
            .chain(hidden.iter().copied())
            .chain([1])
            .collect();
        TwinCritic {
            q1: MlpConfig::new(&sizes).init(init).build(rng),
            q2: MlpConfig::new(&sizes).init(init).build(rng),
        }
    }
    /// (Q1, Q2) at (x, a), each `[B, 1]`.
    pub fn both<'a>(&'a self, g: &mut Graph<'a, T>, x: Var, a: Var) -> (Var, Var) {
        let xa = g.concat_last(&[x, a]);
        (self.q1.forward(g, xa), self.q2.forward(g, xa))
    }
    /// min(Q1, Q2) at (x, a), `[B, 1]`.
    pub fn min<'a>(&'a self, g: &mut Graph<'a, T>, x: Var, a: Var) -> Var {
        let (q1, q2) = self.both(g, x, a);
        g.minimum(q1, q2)
    }
}

/// `mean_b w_b v_b` (plain mean without weights).
pub fn weighted_mean<T: Float>(g: &mut Graph<'_, T>, v: Var, weights: Option<Var>) -> Var {
    match weights {
        Some(w) => {
            let p = g.mul(v, w);
            g.mean(p)
        }
        None => g.mean(v),
    }
}

/// The soft Bellman target r + γ^n (1 − d) · next, with `next` = [min Q̄(c', ã') − α log π]
/// `[B, 1]`; `rewards`, `dones`, `discounts` are the batch's `[B, 1]` columns.
pub fn bellman_target<T: Float>(
    g: &mut Graph<'_, T>,
    rewards: Var,
    dones: Var,
    discounts: Var,
    next: Var,
) -> Var {
    let not_done = g.rsub_scalar(dones, T::ONE);
    let boot = g.mul(next, not_done);
    let boot = g.mul(boot, discounts);
    g.add(rewards, boot)
}

/// L_Q = mean w (Q1 − y)² + mean w (Q2 − y)² at the critics' input `x` and the batch's
/// actions `a`; returns (loss, Q1 − y) — the per-sample TD errors go to the priorities.
pub fn critic_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    critic: &'a TwinCritic<T>,
    x: Var,
    a: Var,
    y: Var,
    weights: Option<Var>,
) -> (Var, Var) {
    let (q1, q2) = critic.both(g, x, a);
    let (d1, d2) = (g.sub(q1, y), g.sub(q2, y));
    let (s1, s2) = (g.square(d1), g.square(d2));
    let (l1, l2) = (weighted_mean(g, s1, weights), weighted_mean(g, s2, weights));
    (g.add(l1, l2), d1)
}

/// L_π = mean w [α log π(ã|p) − min_j Q_j(c, ã)], ã ~ π(·|p) with noise `eps`; the critics
/// are frozen (gradients reach ã, not their parameters).
#[allow(clippy::too_many_arguments)]
pub fn actor_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    actor: &'a GaussianActor<T>,
    critic: &'a TwinCritic<T>,
    head: &TanhGaussian,
    actor_input: Var,
    critic_input: Var,
    eps: Tensor<T>,
    alpha: T,
    weights: Option<Var>,
) -> (Var, Var) {
    let (a, log_prob) = actor.sample(g, head, actor_input, eps);
    let q = g.frozen(|g| critic.min(g, critic_input, a));
    let ent = g.mul_scalar(log_prob, alpha);
    let diff = g.sub(ent, q);
    (weighted_mean(g, diff, weights), log_prob)
}

/// L_α = mean [−exp(log α) (log π + H̄)] with log π a constant `[B, 1]`.
pub fn temperature_loss<T: Float>(
    g: &mut Graph<'_, T>,
    log_alpha: Var,
    log_prob: Var,
    target_entropy: T,
) -> Var {
    let alpha = g.exp(log_alpha);
    let c = g.add_scalar(log_prob, target_entropy);
    let prod = g.mul(alpha, c);
    let m = g.mean(prod);
    g.neg(m)
}

/// The learned temperature α = exp(log α) with its optimiser (or a fixed α).
#[derive(Clone, Debug)]
pub struct Temperature {
    /// log α, the trained parameter (α = exp(log α) stays positive).
    pub log_alpha: Param,
    /// Adam on log α (learning rate `lr` of [`Temperature::new`]).
    pub opt: Adam,
    /// H̄ = −|A|, the entropy target of L_α (the negative action dimension).
    pub target_entropy: f32,
    /// Whether α is learned; when false, [`Temperature::step`] does nothing and α stays at its
    /// initial value.
    pub autotune: bool,
    lr: f64,
}

impl Temperature {
    /// α starts at `initial`; H̄ = −|A| (algorithms.md §0.4).
    pub fn new(initial: f64, action_dim: usize, lr: f64, autotune: bool) -> Self {
        let log_alpha = Param::new(Tensor::scalar(initial.ln() as f32));
        Temperature {
            opt: Adam::new(&log_alpha, AdamConfig::lr(lr)),
            log_alpha,
            target_entropy: -(action_dim as f32),
            autotune,
            lr,
        }
    }
    /// α = exp(log α), the current entropy weight.
    pub fn alpha(&self) -> f32 {
        self.log_alpha.value.item().exp()
    }
    /// One step on L_α with the (constant) log-probabilities `log_prob` `[B, 1]`.
    pub fn step(&mut self, log_prob: &Tensor) {
        if !self.autotune {
            return;
        }
        let grads = {
            let mut g = Graph::new();
            let la = g.param(&self.log_alpha);
            let lp = g.constant_ref(log_prob);
            let loss = temperature_loss(&mut g, la, lp, self.target_entropy);
            g.backward(loss)
        };
        self.opt.step(&mut self.log_alpha, &grads);
    }
    /// Scales the learning rate to `f` times its configured value (the trainer's LR schedule).
    pub fn set_lr_fraction(&mut self, f: f64) {
        self.opt.set_lr(self.lr * f);
    }
    /// Writes log α and its optimiser as `{name}.json` and `{name}_opt.json`.
    pub fn save(&self, dir: &std::path::Path, name: &str) -> Result<(), crate::RlError> {
        super::save_net(dir, name, &self.log_alpha)?;
        super::save_opt(dir, &format!("{name}_opt"), &self.opt)
    }
    /// Reads log α and its optimiser back from what [`Temperature::save`] wrote under `name`.
    pub fn load(&mut self, dir: &std::path::Path, name: &str) -> Result<(), crate::RlError> {
        super::load_net(dir, name, &mut self.log_alpha)?;
        self.opt = super::load_opt(dir, &format!("{name}_opt"), &self.log_alpha)?;
        Ok(())
    }
}

/// The soft target y of a batch: ã' ~ π(·|`actor_next`), y = r + γ^n (1 − d)
/// [min_j Q̄_j(`critic_next`, ã') − α log π(ã'|`actor_next`)], without a tape.
#[allow(clippy::too_many_arguments)]
pub fn soft_target(
    actor: &GaussianActor,
    target_critic: &TwinCritic,
    head: &TanhGaussian,
    actor_next: &Tensor,
    critic_next: &Tensor,
    alpha: f32,
    batch: &Batch,
    rng: &mut impl Rng,
) -> Tensor {
    let mut g = Graph::inference();
    let (pn, cn) = (g.constant_ref(actor_next), g.constant_ref(critic_next));
    let eps = standard_normal([batch.len(), head.action_dim()], rng);
    let (a_next, logp_next) = actor.sample(&mut g, head, pn, eps);
    let q_next = target_critic.min(&mut g, cn, a_next);
    let ent = g.mul_scalar(logp_next, alpha);
    let soft = g.sub(q_next, ent);
    let (r, d, disc) = (
        g.constant_ref(&batch.rewards),
        g.constant_ref(&batch.dones),
        g.constant_ref(&batch.discounts),
    );
    let y = bellman_target(&mut g, r, d, disc, soft);
    g.value(y).to_tensor()
}

/// What a critic step reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CriticStep {
    /// The critic loss L_Q (sum over both critics) before the step.
    pub loss: f32,
    /// Mean of Q1(c, a) over the batch, for the logs.
    pub mean_q: f32,
    /// |Q1 − y| per sample.
    pub td: Vec<f64>,
}

/// One optimiser step of the twin critics on L_Q at (`input`, the batch's actions) towards
/// `y`, weighted by `weights`.
pub fn critic_step(
    critic: &mut TwinCritic,
    opt: &mut Adam,
    input: &Tensor,
    actions: &Tensor,
    y: &Tensor,
    weights: Option<&Tensor>,
) -> CriticStep {
    let (grads, report) = {
        let mut g = Graph::new();
        let (x, a, yv) = (
            g.constant_ref(input),
            g.constant_ref(actions),
            g.constant_ref(y),
        );
        let w = weights.map(|w| g.constant_ref(w));
        let (loss, td) = critic_loss(&mut g, critic, x, a, yv, w);
        let b = g.shape(td).dim(0) as f32;
        let td_v: Vec<f64> = g.data(td).iter().map(|v| v.abs() as f64).collect();
        let mean_q = g
            .data(td)
            .iter()
            .zip(y.data())
            .map(|(d, y)| d + y)
            .sum::<f32>()
            / b;
        let report = CriticStep {
            loss: g.item(loss),
            mean_q,
            td: td_v,
        };
        (g.backward(loss), report)
    };
    opt.step(critic, &grads);
    report
}

/// What an actor step reports: its loss and the log-probabilities of its sample (a
/// constant, for methods whose L_α reuses them).
#[derive(Clone, Debug)]
pub struct ActorStep {
    /// The actor loss L_π before the step.
    pub loss: f32,
    /// log π(ã|p) of the step's reparameterised sample, `[B, 1]`.
    pub log_prob: Tensor,
}

/// One optimiser step of the actor on L_π (the actor at `actor_input`, the frozen critics
/// at `critic_input`).
#[allow(clippy::too_many_arguments)]
pub fn actor_step(
    actor: &mut GaussianActor,
    opt: &mut Adam,
    critic: &TwinCritic,
    head: &TanhGaussian,
    actor_input: &Tensor,
    critic_input: &Tensor,
    alpha: f32,
    weights: Option<&Tensor>,
    rng: &mut impl Rng,
) -> ActorStep {
    let b = actor_input.dims()[0];
    let (grads, report) = {
        let mut g = Graph::new();
        let (p, c) = (g.constant_ref(actor_input), g.constant_ref(critic_input));
        let w = weights.map(|w| g.constant_ref(w));
        let eps = standard_normal([b, head.action_dim()], rng);
        let (loss, log_prob) = actor_loss(&mut g, actor, critic, head, p, c, eps, alpha, w);
        let report = ActorStep {
            loss: g.item(loss),
            log_prob: g.value(log_prob).to_tensor(),
        };
        (g.backward(loss), report)
    };
    opt.step(actor, &grads);
    report
}

/// log π of a fresh sample at `input`, without a tape (what L_α uses).
pub fn fresh_log_prob(
    actor: &GaussianActor,
    head: &TanhGaussian,
    input: &Tensor,
    rng: &mut impl Rng,
) -> Tensor {
    let mut g = Graph::inference();
    let x = g.constant_ref(input);
    let eps = standard_normal([input.dims()[0], head.action_dim()], rng);
    let (_, logp) = actor.sample(&mut g, head, x, eps);
    g.value(logp).to_tensor()
}

/// The action for one input: deterministic (evaluation) or sampled (exploration).
pub fn act(
    actor: &GaussianActor,
    head: &TanhGaussian,
    input: &[f32],
    explore: bool,
    rng: &mut impl Rng,
) -> Vec<f32> {
    let mut g = Graph::inference();
    let x = g.constant(Tensor::from_vec([1, input.len()], input.to_vec()));
    let a = if explore {
        let eps = standard_normal([1, head.action_dim()], rng);
        actor.sample(&mut g, head, x, eps).0
    } else {
        actor.mean_action(&mut g, head, x)
    };
    g.data(a).to_vec()
}

/// min_j Q_j(x, a) for a batch, without a tape.
pub fn min_q(critic: &TwinCritic, x: &Tensor, a: &Tensor) -> Vec<f32> {
    let mut g = Graph::inference();
    let (xv, av) = (g.constant_ref(x), g.constant_ref(a));
    let q = critic.min(&mut g, xv, av);
    g.data(q).to_vec()
}

/// The inputs of one SAC update: what the actor reads at the sample and at its bootstrap
/// state, and what the critics read there. SAC / A-SAC: the view everywhere; DFBT-SAC and
/// D-SAC: the belief's forecast for the actor, the true state for the critics; VDPO's
/// reference: the true state everywhere.
#[derive(Clone, Copy, Debug)]
pub struct SacInputs<'b> {
    /// The actor's input at the sampled transition, `[B, p]`.
    pub actor: &'b Tensor,
    /// The actor's input at the bootstrap (next) state, `[B, p]`, for the soft target.
    pub actor_next: &'b Tensor,
    /// The critics' input at the sampled transition, `[B, c]` (without the action).
    pub critic: &'b Tensor,
    /// The critics' input at the bootstrap state, `[B, c]`.
    pub critic_next: &'b Tensor,
}

/// What a SAC-family method is to an ensemble of it (SUNRISE, `--ensemble sunrise`): which
/// inputs its actor and critics read, from the replay and when acting. SAC / A-SAC read the
/// view everywhere; BPQL's critics read the true state, which the acting agent never sees.
pub trait SacFamily: Send + 'static {
    /// Its registry name.
    const NAME: &'static str;
    /// Can its critics be evaluated at what the agent sees when it acts (UCB exploration)?
    const CRITICS_ON_VIEW: bool;
    /// The sizes of (actor input, critic input) on an env.
    fn input_dims(dims: &crate::trainer::EnvDims) -> (usize, usize);
    /// The replay columns its inputs come from.
    fn columns() -> crate::replay::Columns;
    /// The inputs of an update on `batch`.
    fn inputs(batch: &Batch) -> SacInputs<'_>;
}

/// What the latest update did, for the logs.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SacStats {
    /// The critic loss L_Q of the update.
    pub critic_loss: f32,
    /// Mean of Q1(c, a) over the batch.
    pub mean_q: f32,
    /// None when the update did not step the actor (policy frequency).
    pub actor_loss: Option<f32>,
}

/// SAC's networks, optimisers and update (CleanRL's schedule, algorithms.md §4), on
/// separately chosen actor and critic inputs: the one SAC core every SAC-family learner with
/// that schedule is built from.
///
/// ```text
/// critic  y = r^(n) + γ^n (1 − d) [min_j Q̄_j(c', ã') − α log π(ã'|p')],  ã' ~ π(·|p')
///         L_Q = Σ_j mean w (Q_j(c, a) − y)²,  then θ̄ ← τθ + (1 − τ)θ̄
/// actor   every `policy_frequency` updates, that many steps of
///         L_π = mean [α log π(ã|p) − min_j Q_j(c, ã)],  ã ~ π(·|p), critics frozen,
///         each followed by L_α on a fresh no-grad sample
/// ```
pub struct SacCore {
    /// The SAC hyper-parameters (learning rates, τ, policy frequency, temperature, network sizes).
    pub cfg: crate::algorithms::sac::SacConfig,
    /// The tanh-Gaussian policy π(·|p).
    pub actor: GaussianActor,
    /// The twin critics Q_1, Q_2 on (c, a).
    pub critic: TwinCritic,
    /// Q̄_1, Q̄_2: the Polyak-averaged copies that the soft target bootstraps from.
    pub target_critic: TwinCritic,
    /// The entropy weight α and its optimiser.
    pub temperature: Temperature,
    /// The tanh squashing onto the action box (scale c and offset b) and the log-std bound.
    pub head: TanhGaussian,
    /// Adam on the actor (learning rate `cfg.actor_lr`).
    pub actor_opt: Adam,
    /// Adam on both critics (learning rate `cfg.critic_lr`).
    pub critic_opt: Adam,
    /// What the latest update did, for [`SacCore::metrics`].
    pub last: SacStats,
}

impl SacCore {
    /// The actor reads `actor_input` values, the critics `critic_input` (plus the action).
    pub fn new(
        actor_input: usize,
        critic_input: usize,
        low: &[f64],
        high: &[f64],
        cfg: crate::algorithms::sac::SacConfig,
        rng: &mut impl Rng,
    ) -> Self {
        let act_dim = low.len();
        let actor = GaussianActor::new(actor_input, &cfg.hidden, act_dim, cfg.init, rng);
        let critic = TwinCritic::new(critic_input, act_dim, &cfg.hidden, cfg.init, rng);
        SacCore {
            actor_opt: Adam::new(&actor, AdamConfig::lr(cfg.actor_lr)),
            critic_opt: Adam::new(&critic, AdamConfig::lr(cfg.critic_lr)),
            temperature: Temperature::new(cfg.initial_alpha, act_dim, cfg.alpha_lr, cfg.autotune),
            head: TanhGaussian::new(low, high, cfg.log_std),
            target_critic: critic.clone(),
            cfg,
            actor,
            critic,
            last: SacStats::default(),
        }
    }

    /// α, the current entropy weight.
    pub fn alpha(&self) -> f32 {
        self.temperature.alpha()
    }

    /// One update (the type docs' steps, in order); returns |Q1 − y| per sample.
    pub fn update(
        &mut self,
        batch: &Batch,
        x: SacInputs,
        update: u64,
        rng: &mut impl Rng,
    ) -> Vec<f64> {
        let alpha = self.alpha();
        let y = soft_target(
            &self.actor,
            &self.target_critic,
            &self.head,
            x.actor_next,
            x.critic_next,
            alpha,
            batch,
            rng,
        );
        let critic = critic_step(
            &mut self.critic,
            &mut self.critic_opt,
            x.critic,
            &batch.actions,
            &y,
            batch.weights.as_ref(),
        );
        nn::soft_update(&mut self.target_critic, &self.critic, self.cfg.tau);
        let mut actor_loss = None;
        if update.is_multiple_of(self.cfg.policy_frequency) {
            for _ in 0..self.cfg.policy_frequency {
                let alpha = self.alpha();
                let step = actor_step(
                    &mut self.actor,
                    &mut self.actor_opt,
                    &self.critic,
                    &self.head,
                    x.actor,
                    x.critic,
                    alpha,
                    None,
                    rng,
                );
                actor_loss = Some(step.loss);
                let log_prob = fresh_log_prob(&self.actor, &self.head, x.actor, rng);
                self.temperature.step(&log_prob);
            }
        }
        self.last = SacStats {
            critic_loss: critic.loss,
            mean_q: critic.mean_q,
            actor_loss,
        };
        critic.td
    }

    /// The action at one actor input: sampled (exploration) or c·tanh(μ) + b.
    pub fn act(&self, input: &[f32], explore: bool, rng: &mut impl Rng) -> Vec<f32> {
        act(&self.actor, &self.head, input, explore, rng)
    }

    /// Scales the actor, critic and temperature learning rates to `f` times their configured
    /// values.
    pub fn set_lr_fraction(&mut self, f: f64) {
        self.actor_opt.set_lr(self.cfg.actor_lr * f);
        self.critic_opt.set_lr(self.cfg.critic_lr * f);
        self.temperature.set_lr_fraction(f);
    }

    /// The latest update's `critic_loss`, `mean_q`, `alpha` and (when the actor stepped)
    /// `actor_loss`.
    pub fn metrics(&self) -> Vec<(&'static str, f64)> {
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

    /// Writes the networks and optimisers into `dir`, their names prefixed by `prefix`.
    pub fn save(&self, dir: &std::path::Path, prefix: &str) -> Result<(), crate::RlError> {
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

    /// Reads what `save` wrote (same prefix).
    pub fn load(&mut self, dir: &std::path::Path, prefix: &str) -> Result<(), crate::RlError> {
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
}

/// A SAC-style learner's networks and optimisers as checkpoint files (`{prefix}actor.json`,
/// `{prefix}critic.json`, …): what `SacCore` and CQL's core (`algorithms::cql`) save.
pub struct SacNets<'a> {
    /// The policy network, saved as `{prefix}actor.json`.
    pub actor: &'a GaussianActor,
    /// The twin critics, `{prefix}critic.json`.
    pub critic: &'a TwinCritic,
    /// The target critics, `{prefix}target_critic.json`.
    pub target_critic: &'a TwinCritic,
    /// The actor's optimiser, `{prefix}actor_opt.json`.
    pub actor_opt: &'a Adam,
    /// The critics' optimiser, `{prefix}critic_opt.json`.
    pub critic_opt: &'a Adam,
    /// The temperature, `{prefix}log_alpha.json` and `{prefix}log_alpha_opt.json`.
    pub temperature: &'a Temperature,
}

impl SacNets<'_> {
    /// Writes every network and optimiser into `dir`, each file name prefixed by `prefix`.
    pub fn save(&self, dir: &std::path::Path, prefix: &str) -> Result<(), crate::RlError> {
        use crate::common::{save_net, save_opt};
        save_net(dir, &format!("{prefix}actor"), self.actor)?;
        save_net(dir, &format!("{prefix}critic"), self.critic)?;
        save_net(dir, &format!("{prefix}target_critic"), self.target_critic)?;
        save_opt(dir, &format!("{prefix}actor_opt"), self.actor_opt)?;
        save_opt(dir, &format!("{prefix}critic_opt"), self.critic_opt)?;
        self.temperature.save(dir, &format!("{prefix}log_alpha"))
    }
}

/// `SacNets` to read back into (every name and shape checked).
pub struct SacNetsMut<'a> {
    /// Where `{prefix}actor.json` is read into.
    pub actor: &'a mut GaussianActor,
    /// Where `{prefix}critic.json` is read into.
    pub critic: &'a mut TwinCritic,
    /// Where `{prefix}target_critic.json` is read into.
    pub target_critic: &'a mut TwinCritic,
    /// Replaced by `{prefix}actor_opt.json` (checked against the actor).
    pub actor_opt: &'a mut Adam,
    /// Replaced by `{prefix}critic_opt.json` (checked against the critics).
    pub critic_opt: &'a mut Adam,
    /// Where `{prefix}log_alpha.json` and its optimiser are read into.
    pub temperature: &'a mut Temperature,
}

impl SacNetsMut<'_> {
    /// Reads what [`SacNets::save`] wrote under `prefix` from `dir`; errors on a missing file or a
    /// name or shape mismatch.
    pub fn load(self, dir: &std::path::Path, prefix: &str) -> Result<(), crate::RlError> {
        use crate::common::{load_net, load_opt};
        load_net(dir, &format!("{prefix}actor"), self.actor)?;
        load_net(dir, &format!("{prefix}critic"), self.critic)?;
        load_net(dir, &format!("{prefix}target_critic"), self.target_critic)?;
        *self.actor_opt = load_opt(dir, &format!("{prefix}actor_opt"), &*self.actor)?;
        *self.critic_opt = load_opt(dir, &format!("{prefix}critic_opt"), &*self.critic)?;
        self.temperature.load(dir, &format!("{prefix}log_alpha"))
    }
}

/// KL(N(μ₁, σ₁) ‖ N(μ₂, σ₂)) elementwise, from means and log-stds:
/// log(σ₂/σ₁) + (σ₁² + (μ₁ − μ₂)²) / (2σ₂²) − ½ (VDPO's behaviour cloning, §13).
pub fn gaussian_kl<T: Float>(
    g: &mut Graph<'_, T>,
    mean1: Var,
    log_std1: Var,
    mean2: Var,
    log_std2: Var,
) -> Var {
    let log_ratio = g.sub(log_std2, log_std1);
    let two_ls1 = g.mul_scalar(log_std1, T::from_f64(2.0));
    let var1 = g.exp(two_ls1);
    let dm = g.sub(mean1, mean2);
    let dm2 = g.square(dm);
    let num = g.add(var1, dm2);
    // 1 / (2σ₂²) = ½ exp(−2 log σ₂)
    let m2ls2 = g.mul_scalar(log_std2, T::from_f64(-2.0));
    let inv = g.exp(m2ls2);
    let frac = g.mul(num, inv);
    let frac = g.mul_scalar(frac, T::from_f64(0.5));
    let kl = g.add(log_ratio, frac);
    g.add_scalar(kl, T::from_f64(-0.5))
}
