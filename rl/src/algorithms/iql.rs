//! Implicit Q-Learning (Kostrikov, Nair & Levine 2022), as CORL's `iql.py` (algorithms.md
//! §15): no action outside the dataset is ever queried.
//!
//! ```text
//! value    u = min_j Q̄_j(x, a) − V(x),   L_V = mean_b |τ_e − 1(u < 0)| u²        (expectile τ_e)
//! critic   y = r + γ(1 − d) V(x'),        L_Q = ½ Σ_j mean_b (Q_j(x, a) − y)²
//! targets  θ̄ ← τθ + (1 − τ)θ̄
//! actor    w = min(exp(β u), w_max),       L_π = −mean_b w_b log π(a_b|x_b)       (advantage-weighted regression)
//! ```
//!
//! u and V(x') come from the value network before its step (CORL's order: V, Q, targets,
//! actor). The policy is Gaussian with mean c·tanh(MLP(x)) + b and a state-independent
//! log-std (clamped to [−20, 2]); its log-density is that of the untransformed Gaussian at the
//! data action, as CORL's. The actor's learning rate follows a cosine from its value to 0
//! over the run's gradient steps (`cosine_lr`; CORL: T_max = the run's steps).
//!
//! x is the learner's input (`common::offline`): `iql` the state, `aug-iql` the augmented
//! state, `belief-iql` a frozen belief's forecast.

use std::path::Path;

use autograd::{Float, Graph, Param, Tensor, Var};
use envs::{Action, AgentView};
use nn::heads::standard_normal;
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Activation, Init, Mlp, MlpConfig, impl_module};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::common::offline::Input;
use crate::common::sac::{TwinCritic, min_q};
use crate::common::{load_net, load_opt, save_net, save_opt};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::registry::Validate;
use crate::replay::{ActionCoding, Batch, Columns};
use crate::trainer::EnvDims;

/// IQL's settings (`[agent]` of `iql`, `aug-iql`, `belief-iql`); defaults: CORL's locomotion
/// settings (algorithms.md §15).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IqlConfig {
    /// Hidden sizes of the policy, the value network and each critic (default `[256, 256]`).
    pub hidden: Vec<usize>,
    /// Adam's learning rate for the policy, the start of its cosine schedule (default 3e-4).
    pub actor_lr: f64,
    /// Adam's learning rate for the twin critics (default 3e-4).
    pub critic_lr: f64,
    /// Adam's learning rate for the value network V (default 3e-4).
    pub value_lr: f64,
    /// τ_e, the value's expectile (locomotion: 0.7).
    pub expectile: f64,
    /// β, the inverse temperature of the advantage weights.
    pub beta: f64,
    /// The advantage weights' clip.
    pub max_weight: f64,
    /// The actor's rate follows a cosine to 0 over the run's gradient steps (CORL's
    /// CosineAnnealingLR with T_max = the run's steps); off: constant.
    pub cosine_lr: bool,
    /// τ of the Polyak target update θ̄ ← τθ + (1 − τ)θ̄, in [0, 1] (default 5e-3).
    pub tau: f64,
    /// γ, the discount factor in [0, 1] (default 0.99).
    pub gamma: f64,
    /// Dataset transitions per update (default 256).
    pub batch_size: usize,
}

impl Default for IqlConfig {
    /// CORL's locomotion settings (algorithms.md §15).
    fn default() -> Self {
        IqlConfig {
            hidden: vec![256, 256],
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            value_lr: 3e-4,
            expectile: 0.7,
            beta: 3.0,
            max_weight: 100.0,
            cosine_lr: true,
            tau: 5e-3,
            gamma: 0.99,
            batch_size: 256,
        }
    }
}

impl Validate for IqlConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |k: &str, m: &str| Err(RlError::config(format!("agent.{k}: {m}")));
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return bad("hidden", "one or more positive widths");
        }
        for (k, v) in [
            ("actor_lr", self.actor_lr),
            ("critic_lr", self.critic_lr),
            ("value_lr", self.value_lr),
            ("max_weight", self.max_weight),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(k, "must be a positive number");
            }
        }
        if !(self.expectile > 0.0 && self.expectile < 1.0) {
            return bad("expectile", "must be in (0, 1)");
        }
        if !(self.beta >= 0.0 && self.beta.is_finite()) {
            return bad("beta", "must be a number >= 0");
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

const HALF_LOG_2PI: f64 = 0.918_938_533_204_672_7;
const LOG_STD_MIN: f64 = -20.0;
const LOG_STD_MAX: f64 = 2.0;

/// The policy: mean c·tanh(MLP(x)) + b, log-std a free vector.
#[derive(Clone, Debug)]
pub struct IqlPolicy<T: Float = f32> {
    /// The mean's MLP x → `hidden` → |A| (ReLU hidden layers, tanh output), before the scale c and
    /// centre b.
    pub mean: Mlp<T>,
    /// The state-independent raw log-std, one per action dimension (starts at 0; clamped to [−20,
    /// 2] when used).
    pub log_std: Param<T>,
}
impl_module!(IqlPolicy<T> { mean, log_std });

impl<T: Float> IqlPolicy<T> {
    /// A policy on `input` features with hidden sizes `hidden` and `action_dim` outputs
    /// (PyTorch-default init).
    pub fn new(input: usize, hidden: &[usize], action_dim: usize, rng: &mut impl Rng) -> Self {
        let sizes: Vec<usize> = std::iter::once(input)
            .chain(hidden.iter().copied())
            .chain([action_dim])
            .collect();
        IqlPolicy {
            mean: MlpConfig::new(&sizes)
                .hidden(Activation::Relu)
                .output(Activation::Tanh)
                .init(Init::TorchDefault)
                .build(rng),
            log_std: Param::new(Tensor::zeros([action_dim])),
        }
    }
    /// The mean action c·tanh(MLP(x)) + b `[B, A]`.
    pub fn mean_action<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        scale: &[f64],
        bias: &[f64],
        x: Var,
    ) -> Var {
        crate::algorithms::bc::bc_action(g, &self.mean, scale, bias, x)
    }
    /// log π(a|x) `[B, 1]` of the Gaussian at actions `a` `[B, A]`.
    pub fn log_prob<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        scale: &[f64],
        bias: &[f64],
        x: Var,
        a: Var,
    ) -> Var {
        let mu = self.mean_action(g, scale, bias, x);
        let raw = g.param(&self.log_std);
        let log_std = g.clamp(raw, T::from_f64(LOG_STD_MIN), T::from_f64(LOG_STD_MAX));
        // log N(a; μ, σ) = −½((a − μ)/σ)² − log σ − ½ log 2π, summed over the dimensions
        let neg = g.neg(log_std);
        let inv_std = g.exp(neg);
        let diff = g.sub(a, mu);
        let z = g.mul(diff, inv_std);
        let z2 = g.square(z);
        let quad = g.affine(z2, T::from_f64(-0.5), T::from_f64(-HALF_LOG_2PI));
        let lp = g.sub(quad, log_std);
        g.sum_last(lp)
    }
}

/// L_V = mean |τ_e − 1(u < 0)| u², u = `q_target` − V(x): the expectile regression of V
/// onto the target critics' min (a constant `[B, 1]`); the weight is constant in u
/// almost everywhere. Returns (L_V, u).
pub fn expectile_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    value: &'a Mlp<T>,
    x: Var,
    q_target: Var,
    expectile: f64,
) -> (Var, Var) {
    let v = value.forward(g, x);
    let u = g.sub(q_target, v);
    let w: Vec<T> = g
        .data(u)
        .iter()
        .map(|&d| {
            T::from_f64(if d < T::ZERO {
                1.0 - expectile
            } else {
                expectile
            })
        })
        .collect();
    let shape = g.shape(u);
    let w = g.constant(Tensor::from_vec(shape, w));
    let u2 = g.square(u);
    let wu = g.mul(w, u2);
    (g.mean(wu), u)
}

/// L_Q = ½ Σ_j mean (Q_j(x, a) − y)² (CORL averages its two critics' MSEs); returns
/// (loss, Q1 − y).
pub fn iql_critic_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    critic: &'a TwinCritic<T>,
    x: Var,
    a: Var,
    y: Var,
) -> (Var, Var) {
    let (loss, td) = crate::common::sac::critic_loss(g, critic, x, a, y, None);
    (g.mul_scalar(loss, T::from_f64(0.5)), td)
}

/// L_π = −mean w log π(a|x) with constant advantage weights `w` `[B, 1]`.
pub fn awr_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    policy: &'a IqlPolicy<T>,
    scale: &[f64],
    bias: &[f64],
    x: Var,
    a: Var,
    w: Var,
) -> Var {
    let lp = policy.log_prob(g, scale, bias, x, a);
    let wl = g.mul(w, lp);
    let m = g.mean(wl);
    g.neg(m)
}

/// The IQL learner (the module docs' updates): the value network, the twin critics with targets,
/// the advantage-weighted policy and their optimisers.
pub struct Iql {
    /// The hyper-parameters it was built with.
    pub cfg: IqlConfig,
    /// What the networks read (state, augmented state or belief forecast) and its normaliser.
    pub input: Input,
    /// π(a|x), the Gaussian policy trained by advantage-weighted regression.
    pub policy: IqlPolicy,
    /// V(x), the MLP x → `hidden` → 1 fitted by expectile regression.
    pub value: Mlp,
    /// The twin critics Q_1, Q_2 on (x, a).
    pub critic: TwinCritic,
    /// Q̄_1, Q̄_2: the Polyak-averaged copies whose min V regresses onto.
    pub target_critic: TwinCritic,
    /// Adam on the policy (its rate follows the cosine schedule when `cosine_lr`).
    pub actor_opt: Adam,
    /// Adam on V (learning rate `cfg.value_lr`).
    pub value_opt: Adam,
    /// Adam on both critics (learning rate `cfg.critic_lr`).
    pub critic_opt: Adam,
    /// The cosine schedule's length (the run's steps; 0: a constant rate).
    cosine_steps: u64,
    scale: Vec<f64>,
    bias: Vec<f64>,
    low: Vec<f64>,
    high: Vec<f64>,
    last: Vec<(&'static str, f64)>,
}

impl Iql {
    /// `total_steps`: the run's gradient steps (the cosine schedule's length).
    pub fn new(
        dims: &EnvDims,
        cfg: IqlConfig,
        input: Input,
        seed: u64,
        total_steps: u64,
    ) -> Result<Self, RlError> {
        let (low, high) = crate::algorithms::sac::SacConfig::action_box(dims, "iql")?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let (d, ad) = (input.dim(), low.len());
        let policy = IqlPolicy::new(d, &cfg.hidden, ad, &mut rng);
        let sizes: Vec<usize> = std::iter::once(d)
            .chain(cfg.hidden.iter().copied())
            .chain([1])
            .collect();
        let value: Mlp = MlpConfig::new(&sizes)
            .init(Init::TorchDefault)
            .build(&mut rng);
        let critic = TwinCritic::new(d, ad, &cfg.hidden, Init::TorchDefault, &mut rng);
        Ok(Iql {
            actor_opt: Adam::new(&policy, AdamConfig::lr(cfg.actor_lr)),
            value_opt: Adam::new(&value, AdamConfig::lr(cfg.value_lr)),
            critic_opt: Adam::new(&critic, AdamConfig::lr(cfg.critic_lr)),
            target_critic: critic.clone(),
            cosine_steps: if cfg.cosine_lr { total_steps } else { 0 },
            scale: low.iter().zip(&high).map(|(l, h)| 0.5 * (h - l)).collect(),
            bias: low.iter().zip(&high).map(|(l, h)| 0.5 * (h + l)).collect(),
            low,
            high,
            cfg,
            input,
            policy,
            value,
            critic,
            last: Vec::new(),
        })
    }

    /// The actor's rate at update k: ½ (1 + cos(π k / T)) of its value (CORL's
    /// CosineAnnealingLR to 0, stepped after every update).
    fn actor_lr(&self, update: u64) -> f64 {
        let t = self.cosine_steps;
        if t == 0 {
            return self.cfg.actor_lr;
        }
        let k = update.min(t) as f64;
        self.cfg.actor_lr * 0.5 * (1.0 + (std::f64::consts::PI * k / t as f64).cos())
    }

    /// One update (the module docs' steps, in order).
    pub fn update(&mut self, batch: &Batch, x: &Tensor, x_next: &Tensor, update: u64) {
        let cfg = &self.cfg;
        // V(x') and min Q̄(x, a) before any step
        let v_next = {
            let mut g = Graph::inference();
            let xv = g.constant_ref(x_next);
            let v = self.value.forward(&mut g, xv);
            g.value(v).to_tensor()
        };
        let q_target = Tensor::from_vec(
            [batch.len(), 1],
            min_q(&self.target_critic, x, &batch.actions),
        );
        // 1. value: expectile regression onto min Q̄
        let (grads, v_loss, adv) = {
            let mut g = Graph::new();
            let (xv, qv) = (g.constant_ref(x), g.constant_ref(&q_target));
            let (loss, u) = expectile_loss(&mut g, &self.value, xv, qv, cfg.expectile);
            // u = min Q̄ − V(x) with V before its step: the actor's advantage
            let adv: Vec<f32> = g.data(u).to_vec();
            let l = g.item(loss);
            (g.backward(loss), l, adv)
        };
        self.value_opt.step(&mut self.value, &grads);
        // 2. critics onto r + γ(1 − d) V(x')
        let y = {
            let mut g = Graph::inference();
            let (r, d, disc, vn) = (
                g.constant_ref(&batch.rewards),
                g.constant_ref(&batch.dones),
                g.constant_ref(&batch.discounts),
                g.constant(v_next),
            );
            let y = crate::common::sac::bellman_target(&mut g, r, d, disc, vn);
            g.value(y).to_tensor()
        };
        let (grads, q_loss, mean_q) = {
            let mut g = Graph::new();
            let (xv, av, yv) = (
                g.constant_ref(x),
                g.constant_ref(&batch.actions),
                g.constant_ref(&y),
            );
            let (loss, td) = iql_critic_loss(&mut g, &self.critic, xv, av, yv);
            let n = batch.len() as f32;
            let mean_q = g
                .data(td)
                .iter()
                .zip(y.data())
                .map(|(d, y)| d + y)
                .sum::<f32>()
                / n;
            let l = g.item(loss);
            (g.backward(loss), l, mean_q)
        };
        self.critic_opt.step(&mut self.critic, &grads);
        // 3. targets
        nn::soft_update(&mut self.target_critic, &self.critic, cfg.tau);
        // 4. actor: advantage-weighted regression, weights exp(β u) clipped
        let w = Tensor::from_vec(
            [batch.len(), 1],
            adv.iter()
                .map(|&u| ((cfg.beta * u as f64).exp().min(cfg.max_weight)) as f32)
                .collect(),
        );
        let (grads, pi_loss) = {
            let mut g = Graph::new();
            let (xv, av, wv) = (
                g.constant_ref(x),
                g.constant_ref(&batch.actions),
                g.constant_ref(&w),
            );
            let loss = awr_loss(&mut g, &self.policy, &self.scale, &self.bias, xv, av, wv);
            let l = g.item(loss);
            (g.backward(loss), l)
        };
        let lr = self.actor_lr(update);
        self.actor_opt.set_lr(lr);
        self.actor_opt.step(&mut self.policy, &grads);
        self.last = vec![
            ("value_loss", v_loss as f64),
            ("critic_loss", q_loss as f64),
            ("mean_q", mean_q as f64),
            ("actor_loss", pi_loss as f64),
            (
                "mean_advantage",
                adv.iter().map(|&u| u as f64).sum::<f64>() / adv.len() as f64,
            ),
        ];
    }
}

impl Policy for Iql {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let x = self.input.act_input(view);
        let mut g = Graph::inference();
        let xv = g.constant(Tensor::from_vec([1, x.len()], x));
        let mu = self.policy.mean_action(&mut g, &self.scale, &self.bias, xv);
        let mut a = g.data(mu).to_vec();
        if mode == Mode::Explore {
            let eps = standard_normal::<f32>([1, a.len()], rng);
            let ls = self.policy.log_stds();
            for (j, v) in a.iter_mut().enumerate() {
                let s = ls[j].exp() * eps.data()[j];
                *v = (*v + s).clamp(self.low[j] as f32, self.high[j] as f32);
            }
        }
        Action::F32(a)
    }
}

impl IqlPolicy {
    fn log_stds(&self) -> Vec<f32> {
        self.log_std
            .value
            .data()
            .iter()
            .map(|v| v.clamp(LOG_STD_MIN as f32, LOG_STD_MAX as f32))
            .collect()
    }
}

impl OffPolicyLearner for Iql {
    fn columns(&self) -> Columns {
        self.input.columns()
    }
    fn action_coding(&self) -> ActionCoding {
        ActionCoding::Continuous {
            dim: self.low.len(),
        }
    }
    fn gamma(&self) -> f64 {
        self.cfg.gamma
    }
    fn batch_size(&self) -> usize {
        self.cfg.batch_size
    }
    fn features_batch(&mut self, views: &[AgentView]) -> Vec<Vec<f32>> {
        self.input.features(views)
    }
    fn learn(&mut self, batch: &Batch, ctx: UpdateContext, _: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        let (x, x_next) = self.input.batch(batch);
        self.update(batch, &x, &x_next, ctx.update);
        Vec::new()
    }
    fn metrics(&self, _: Clock) -> Vec<(&'static str, f64)> {
        self.last.clone()
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_net(dir, "actor", &self.policy)?;
        save_net(dir, "value", &self.value)?;
        save_net(dir, "critic", &self.critic)?;
        save_net(dir, "target_critic", &self.target_critic)?;
        save_opt(dir, "actor_opt", &self.actor_opt)?;
        save_opt(dir, "value_opt", &self.value_opt)?;
        save_opt(dir, "critic_opt", &self.critic_opt)?;
        self.input.save(dir)
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(dir, "actor", &mut self.policy)?;
        load_net(dir, "value", &mut self.value)?;
        load_net(dir, "critic", &mut self.critic)?;
        load_net(dir, "target_critic", &mut self.target_critic)?;
        self.actor_opt = load_opt(dir, "actor_opt", &self.policy)?;
        self.value_opt = load_opt(dir, "value_opt", &self.value)?;
        self.critic_opt = load_opt(dir, "critic_opt", &self.critic)?;
        self.input.load(dir)
    }
}

crate::offline_family! {
    IqlConfig,
    |dims, c: IqlConfig, input, cfg| {
        Ok(Box::new(Iql::new(dims, c, input, cfg.seed, cfg.total_steps)?))
    };
    IQL: State,
        "iql",
        "Kostrikov, Nair & Levine 2022, Implicit Q-Learning (CORL's IQL; algorithms.md §15)",
        "IQL from a dataset (--dataset): trains on true states, acts on the newest state that arrived";
    AUG_IQL: Augmented,
        "aug-iql",
        "Augmented-IQL, the DT-CORL baseline (algorithms.md §15)",
        "IQL on augmented states x = (s_{t-Δ}, a_{t-Δ..t-1}) built from dataset windows";
    BELIEF_IQL: Belief,
        "belief-iql",
        "Belief-IQL, the DT-CORL baseline (algorithms.md §15)",
        "IQL on ŝ_t = b(x_t), a frozen pretrained belief (agent.belief)";
}
