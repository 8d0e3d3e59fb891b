//! VDPO — Variational Delayed Policy Optimization (Wu, Zhan et al., NeurIPS 2024;
//! algorithms.md §13).
//!
//! Two interleaved steps: (i) TD learning of a **delay-free reference policy** π_ref(a|s) —
//! SAC on the true states hindsight supplies, 3-step — and (ii) **behaviour cloning** of
//! π_ref into the delayed policy π_Δ(a|x) by minimising a KL divergence. π_Δ is the policy
//! head of a two-head causal transformer over the view; its belief head forecasts the
//! states the view has not seen.
//!
//! ```text
//! tokens   e_i = W_sa [W_s s_{t−Δ} ; W_a a_{t−Δ+i}] + E_pos[i],      i = 0 .. c−1
//! trunk    h = LN_f( Blocks_causal( Drop( LN_0(e) ) ) )               3 pre-LN blocks
//! belief   ŝ_{t−Δ+i+1} = W_b h_i
//! policy   (μ_i, log σ_i) = MLP(h_i)                                   tanh-bounded log σ
//!
//! every update (every env step)
//!   reference SAC update on (s_k, a_k, R^(3), s_{k+3})                (common::sac::SacCore)
//!   L_b  = Σ_i m_i ‖ŝ_{t−Δ+i+1} − s_{t−Δ+i+1}‖² / (|S| Σ_i m_i)        trunk + belief head
//! every `kl_every` updates, `kl_iterations` times
//!   L_KL = mean_{i,j: m_i} KL( N(μ_ij, σ_ij) ‖ N(μ^ref_j, σ^ref_j)(s_{t−Δ+i+1}) )
//!          on the pre-tanh Gaussians, h_i without gradient (only the policy head learns),
//!          the reference statistics constants
//! acting   c = min(t, Δ) actions in flight: π_Δ at position c − 1; at t = 0 a random action
//! ```
//!
//! Both transformer losses share one Adam optimiser. Acting uses the view alone; the
//! reference code's training-time acting — execute whichever of π_ref(s_t) (privileged) and
//! π_Δ(x_t) has the **lower** Q(s_t, ·) — exists only as the privileged protocol
//! `vdpo-lower-q` (trainer.privileged_acting; algorithms.md §20 row 2).
//!
//! The transformer reads the masked start (`start=masked`: the first Δ views hold fewer real
//! actions) and i.i.d. staleness (the freshest state and the actions after it): being causal,
//! position i is the (i+1)-step forecast whatever the length.

use std::path::Path;

use autograd::{Float, Graph, Tensor, Var};
use envs::{Action, AgentView, PrivilegedView, StartPolicy};
use nn::heads::{LogStd, standard_normal};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Linear, impl_module};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{Rng, RngExt, SeedableRng};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use crate::RlError;
use crate::algorithms::sac::SacConfig;
use crate::belief::direct::{CausalTrunk, TRUNK_INIT, state_action_tokens};
use crate::belief::{masked_mse, view_input};
use crate::common::sac::{GaussianActor, SacCore, SacInputs, gaussian_kl, min_q};
use crate::common::{load_net, load_opt, save_net, save_opt};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, PrivilegedPolicy, UpdateContext};
use crate::registry::{Actions, Algorithm, CONSTANT_DELAYED, resolve_typed};
use crate::replay::{ActionCoding, Batch, Columns, Replay};
use crate::trainer::{EnvDims, OffPolicyConfig};

/// The delayed model and the cloning schedule (`[agent.delayed]`). Defaults: the VDPO code
/// (§13: width 256, 3 blocks, 1 head, dropout 0.1, lr 3e-4, KL every 1,000 steps × 1,000).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DelayedModelConfig {
    /// The transformer's width (default 256), a multiple of `heads`.
    pub d_model: usize,
    /// The number of pre-LN blocks (default 3).
    pub layers: usize,
    /// Attention heads per block (default 1).
    pub heads: usize,
    /// The feed-forward width inside each block (default 256).
    pub d_ff: usize,
    /// The dropout rate in [0, 1) on the tokens and inside the blocks (default 0.1).
    pub dropout: f64,
    /// The policy head's MLP.
    pub policy_hidden: Vec<usize>,
    /// One Adam for the belief and the KL losses.
    pub lr: f64,
    /// The cloning schedule: a KL phase every this many updates (default 1,000).
    pub kl_every: u64,
    /// KL steps per phase (default 1,000).
    pub kl_iterations: u64,
}

impl Default for DelayedModelConfig {
    fn default() -> Self {
        DelayedModelConfig {
            d_model: 256,
            layers: 3,
            heads: 1,
            d_ff: 256,
            dropout: 0.1,
            policy_hidden: vec![256, 256],
            lr: 3e-4,
            kl_every: 1_000,
            kl_iterations: 1_000,
        }
    }
}

impl DelayedModelConfig {
    fn validate(&self) -> Result<(), RlError> {
        let bad = |k: &str, m: &str| Err(RlError::config(format!("agent.delayed.{k}: {m}")));
        for (k, v) in [
            ("d_model", self.d_model),
            ("layers", self.layers),
            ("heads", self.heads),
            ("d_ff", self.d_ff),
        ] {
            if v == 0 {
                return bad(k, "must be positive");
            }
        }
        if !self.d_model.is_multiple_of(self.heads) {
            return bad("heads", "must divide d_model");
        }
        if !(0.0..1.0).contains(&self.dropout) {
            return bad("dropout", "must be in [0, 1)");
        }
        if self.policy_hidden.is_empty() || self.policy_hidden.contains(&0) {
            return bad("policy_hidden", "needs at least one layer, every size >= 1");
        }
        if !(self.lr > 0.0 && self.lr.is_finite()) {
            return bad("lr", "must be a positive number");
        }
        if self.kl_every == 0 {
            return bad("kl_every", "must be >= 1");
        }
        Ok(())
    }
}

/// The two-head causal transformer π_Δ / belief (the module docs' equations).
#[derive(Clone, Debug)]
pub struct DelayedTransformer<T: Float = f32> {
    /// W_s, the state embedding.
    pub state_embed: Linear<T>,
    /// W_a, the action embedding.
    pub action_embed: Linear<T>,
    /// W_sa, the token projection of [W_s s ; W_a a].
    pub token: Linear<T>,
    /// The causal trunk (learned positions, LN_0, dropout, the blocks, LN_f) over at most Δ tokens.
    pub trunk: CausalTrunk<T>,
    /// W_b: the belief head.
    pub belief_head: Linear<T>,
    /// The policy head: MLP → mean and raw log-std.
    pub policy_head: GaussianActor<T>,
}
impl_module!(DelayedTransformer<T> { state_embed, action_embed, token, trunk, belief_head, policy_head });

impl<T: Float> DelayedTransformer<T> {
    /// A transformer of `cfg`'s shape for delay Δ = `delay` (its longest token sequence) and the
    /// env's state and action sizes, initialised N(0, 0.02) with zero biases (§13).
    pub fn new(
        cfg: &DelayedModelConfig,
        delay: usize,
        state_dim: usize,
        action_dim: usize,
        rng: &mut impl Rng,
    ) -> Self {
        // N(0, 0.02) weights, zero biases (§13)
        let (init, d) = (TRUNK_INIT, cfg.d_model);
        let state_embed = Linear::new(state_dim, d, true, init, rng);
        let action_embed = Linear::new(action_dim, d, true, init, rng);
        let token = Linear::new(2 * d, d, true, init, rng);
        let trunk = CausalTrunk::new(d, cfg.layers, cfg.heads, cfg.d_ff, cfg.dropout, delay, rng);
        DelayedTransformer {
            state_embed,
            action_embed,
            token,
            trunk,
            belief_head: Linear::new(d, state_dim, true, init, rng),
            policy_head: GaussianActor::new(d, &cfg.policy_hidden, action_dim, init, rng),
        }
    }

    /// h `[B, T, d]` from the observed states `[B, |S|]` and the actions in flight
    /// `[B, T, |A|]` (left-aligned; positions past a sample's count are never read by the
    /// earlier ones: causal attention).
    pub fn trunk<'a>(
        &'a self,
        g: &mut Graph<'a, T>,
        observed: Var,
        actions: Var,
        train_rng: Option<&mut dyn rand::Rng>,
    ) -> Var {
        let ws = self.state_embed.forward(g, observed);
        let wa = self.action_embed.forward(g, actions);
        let e = state_action_tokens(g, ws, wa);
        let e = self.token.forward(g, e);
        self.trunk.forward(g, e, train_rng)
    }

    /// π_Δ at every position: (mean, log σ) `[B·T, |A|]` of the pre-tanh Gaussian.
    pub fn policy<'a>(&'a self, g: &mut Graph<'a, T>, h: Var, log_std: LogStd) -> (Var, Var) {
        let s = g.shape(h);
        let flat = g.reshape(h, [s.dim(0) * s.dim(1), s.dim(2)]);
        let (mean, raw) = self.policy_head.distribution(g, flat);
        (mean, log_std.apply(g, raw))
    }
}

/// L_b: the belief head's masked MSE against the unseen true states (`mask` `[B, T, |S|]`).
pub fn belief_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    model: &'a DelayedTransformer<T>,
    observed: Var,
    actions: Var,
    unseen: &Tensor<T>,
    mask: &Tensor<T>,
    train_rng: Option<&mut dyn rand::Rng>,
) -> Var {
    let h = model.trunk(g, observed, actions, train_rng);
    let s_hat = model.belief_head.forward(g, h);
    masked_mse(g, s_hat, unseen, mask)
}

/// L_KL: mean over valid positions and action dimensions of KL(π_Δ,i ‖ π_ref(s_{t−Δ+i+1}))
/// on the pre-tanh Gaussians, the trunk frozen (`ref_mean`, `ref_log_std`, `mask`
/// `[B·T, |A|]`, constants).
#[allow(clippy::too_many_arguments)]
pub fn kl_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    model: &'a DelayedTransformer<T>,
    log_std: LogStd,
    observed: Var,
    actions: Var,
    ref_mean: &Tensor<T>,
    ref_log_std: &Tensor<T>,
    mask: &Tensor<T>,
) -> Var {
    // h_i without gradient: only the policy head learns from the KL
    let h = g.frozen(|g| model.trunk(g, observed, actions, None));
    let h = g.detach(h);
    let (mean, ls) = model.policy(g, h, log_std);
    let (rm, rls) = (
        g.constant(ref_mean.clone()),
        g.constant(ref_log_std.clone()),
    );
    let kl = gaussian_kl(g, mean, ls, rm, rls);
    let m = g.constant(mask.clone());
    let masked = g.mul(kl, m);
    let total = g.sum(masked);
    let count = mask.data().iter().map(|v| v.to_f64()).sum::<f64>().max(1.0);
    g.mul_scalar(total, T::from_f64(1.0 / count))
}

/// The transformer's inputs for a batch: the observed states, the real actions of each view
/// left-aligned `[B, Δ, |A|]`, and the unseen states' masks.
struct Tokens {
    observed: Tensor,
    actions: Tensor,
    /// `[B, Δ, |S|]` and `[B·Δ, |A|]` masks of the valid positions.
    state_mask: Tensor,
    action_mask: Tensor,
}

fn tokens(batch: &Batch, state_dim: usize, action_dim: usize, delay: usize) -> Tokens {
    let view = batch.view();
    let counts = batch.unseen_counts.as_ref().expect("declared");
    let (b, w) = (batch.len(), view.dims()[1]);
    let mut observed = Vec::with_capacity(b * state_dim);
    let mut actions = vec![0.0f32; b * delay * action_dim];
    let mut state_mask = vec![0.0f32; b * delay * state_dim];
    let mut action_mask = vec![0.0f32; b * delay * action_dim];
    for (i, &c) in counts.iter().enumerate() {
        let row = &view.data()[i * w..(i + 1) * w];
        observed.extend_from_slice(&row[..state_dim]);
        // the view's last c action slots are the real ones (the masked start pads first)
        let real = &row[w - c * action_dim..];
        actions[i * delay * action_dim..(i * delay + c) * action_dim].copy_from_slice(real);
        state_mask[i * delay * state_dim..(i * delay + c) * state_dim].fill(1.0);
        action_mask[i * delay * action_dim..(i * delay + c) * action_dim].fill(1.0);
    }
    Tokens {
        observed: Tensor::from_vec([b, state_dim], observed),
        actions: Tensor::from_vec([b, delay, action_dim], actions),
        state_mask: Tensor::from_vec([b, delay, state_dim], state_mask),
        action_mask: Tensor::from_vec([b * delay, action_dim], action_mask),
    }
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Stats {
    belief_loss: f32,
    kl_loss: Option<f32>,
}

/// The VDPO learner (the module docs' steps): the delay-free reference SAC and the delayed two-head
/// transformer.
pub struct Vdpo {
    /// π_ref and its critics, on true states.
    pub reference: SacCore,
    /// π_Δ and the belief.
    pub delayed: DelayedTransformer,
    /// The delayed model's shape and cloning schedule (`[agent.delayed]`).
    pub model_cfg: DelayedModelConfig,
    delayed_opt: Adam,
    delay: usize,
    state_dim: usize,
    last: Stats,
}

impl Vdpo {
    /// A learner for an env of `dims` (a bounded action box) with observation delay Δ = `delay`,
    /// seeded.
    pub fn for_env(
        dims: &EnvDims,
        delay: usize,
        cfg: SacConfig,
        model_cfg: DelayedModelConfig,
        seed: u64,
    ) -> Result<Self, RlError> {
        let (low, high) = SacConfig::action_box(dims, "VDPO")?;
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let s = dims.state_dim;
        let reference = SacCore::new(s, s, &low, &high, cfg, &mut rng);
        let delayed = DelayedTransformer::new(&model_cfg, delay, s, low.len(), &mut rng);
        Ok(Vdpo {
            delayed_opt: Adam::new(&delayed, AdamConfig::lr(model_cfg.lr)),
            reference,
            delayed,
            model_cfg,
            delay,
            state_dim: s,
            last: Stats::default(),
        })
    }

    fn action_dim(&self) -> usize {
        self.reference.head.action_dim()
    }

    /// One step of L_b on `batch`.
    fn belief_step(&mut self, batch: &Batch, rng: &mut Xoshiro256PlusPlus) -> f32 {
        let tk = tokens(batch, self.state_dim, self.action_dim(), self.delay);
        let (loss, grads) = {
            let mut g = Graph::new();
            let (o, a) = (g.constant_ref(&tk.observed), g.constant_ref(&tk.actions));
            let l = belief_loss(
                &mut g,
                &self.delayed,
                o,
                a,
                batch.unseen_states(),
                &tk.state_mask,
                Some(rng),
            );
            (g.item(l), g.backward(l))
        };
        self.delayed_opt.step(&mut self.delayed, &grads);
        loss
    }

    /// One step of L_KL on `batch`: π_ref's statistics at every unseen state are constants.
    fn kl_step(&mut self, batch: &Batch) -> f32 {
        let (b, ad, sd) = (batch.len(), self.action_dim(), self.state_dim);
        let tk = tokens(batch, sd, ad, self.delay);
        let (ref_mean, ref_log_std) = {
            let mut g = Graph::inference();
            let unseen = batch.unseen_states().clone().reshape([b * self.delay, sd]);
            let s = g.constant(unseen);
            let (mean, raw) = self.reference.actor.distribution(&mut g, s);
            let ls = self.reference.head.log_std.apply(&mut g, raw);
            (g.value(mean).to_tensor(), g.value(ls).to_tensor())
        };
        let (loss, grads) = {
            let mut g = Graph::new();
            let (o, a) = (g.constant_ref(&tk.observed), g.constant_ref(&tk.actions));
            let l = kl_loss(
                &mut g,
                &self.delayed,
                self.reference.head.log_std,
                o,
                a,
                &ref_mean,
                &ref_log_std,
                &tk.action_mask,
            );
            (g.item(l), g.backward(l))
        };
        self.delayed_opt.step(&mut self.delayed, &grads);
        loss
    }

    /// π_Δ's action at a view: the freshest state and the real actions after it; position
    /// c − 1; a random action when none is in flight (t = 0).
    pub fn act_delayed(&self, view: &AgentView, explore: bool, rng: &mut impl Rng) -> Vec<f32> {
        let ad = self.action_dim();
        let (observed, actions) = view_input(view, ad);
        let c = actions.len() / ad;
        let head = &self.reference.head;
        if c == 0 {
            return (0..ad)
                .map(|j| (head.bias[j] + head.scale[j] * rng.random_range(-1.0..1.0)) as f32)
                .collect();
        }
        let mut g = Graph::inference();
        let o = g.constant(Tensor::from_vec([1, observed.len()], observed.to_vec()));
        let a = g.constant(Tensor::from_vec([1, c, ad], actions.to_vec()));
        let h = self.delayed.trunk(&mut g, o, a, None);
        let h = g.narrow(h, 1, c - 1, 1);
        let h = g.reshape(h, [1, self.model_cfg.d_model]);
        let (mean, raw) = self.delayed.policy_head.distribution(&mut g, h);
        let action = if explore {
            head.sample(&mut g, mean, raw, standard_normal([1, ad], rng))
                .0
        } else {
            head.deterministic(&mut g, mean)
        };
        g.data(action).to_vec()
    }
}

impl Policy for Vdpo {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        Action::F32(self.act_delayed(view, mode == Mode::Explore, rng))
    }
}

impl PrivilegedPolicy for Vdpo {
    fn mode(&self) -> &'static str {
        "vdpo-lower-q"
    }
    /// The reference code's training-time acting: a sample of π_ref at the true current
    /// state and one of π_Δ; the one with the lower Q(s_t, ·) is executed (§13, §20 row 2).
    fn act_privileged(
        &mut self,
        view: &AgentView,
        privileged: &PrivilegedView,
        _: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let s = &privileged.state;
        let a_ref = self.reference.act(s, true, rng);
        let a_delta = self.act_delayed(view, true, rng);
        let x = Tensor::from_vec([2, s.len()], [s.clone(), s.clone()].concat());
        let a = Tensor::from_vec([2, a_ref.len()], [a_ref.clone(), a_delta.clone()].concat());
        let q = min_q(&self.reference.critic, &x, &a);
        Action::F32(if q[0] < q[1] { a_ref } else { a_delta })
    }
}

impl OffPolicyLearner for Vdpo {
    fn columns(&self) -> Columns {
        Columns {
            view: true,
            state: true,
            unseen_states: true,
            ..Columns::default()
        }
    }
    fn action_coding(&self) -> ActionCoding {
        ActionCoding::Continuous {
            dim: self.action_dim(),
        }
    }
    fn gamma(&self) -> f64 {
        self.reference.cfg.gamma
    }
    fn batch_size(&self) -> usize {
        self.reference.cfg.batch_size
    }
    /// The reference SAC update and one belief step on the same batch.
    fn learn(
        &mut self,
        batch: &Batch,
        ctx: UpdateContext,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Vec<f64> {
        let inputs = SacInputs {
            actor: batch.state(),
            actor_next: batch.next_state(),
            critic: batch.state(),
            critic_next: batch.next_state(),
        };
        let td = self.reference.update(batch, inputs, ctx.update, rng);
        self.last.belief_loss = self.belief_step(batch, rng);
        td
    }
    /// `learn`, then every `kl_every` updates the behaviour-cloning phase on fresh batches.
    fn update(&mut self, replay: &mut Replay, ctx: UpdateContext, rng: &mut Xoshiro256PlusPlus) {
        let batch = replay.sample(self.batch_size(), rng);
        let td = OffPolicyLearner::learn(self, &batch, ctx, rng);
        replay.update_priorities(&batch.slots, &td);
        self.last.kl_loss = None;
        if (ctx.update + 1).is_multiple_of(self.model_cfg.kl_every) {
            let mut total = 0.0;
            for _ in 0..self.model_cfg.kl_iterations {
                let b = replay.sample(self.batch_size(), rng);
                total += self.kl_step(&b);
            }
            self.last.kl_loss = Some(total / self.model_cfg.kl_iterations.max(1) as f32);
        }
    }
    fn set_lr_fraction(&mut self, f: f64) {
        self.reference.set_lr_fraction(f);
        self.delayed_opt.set_lr(self.model_cfg.lr * f);
    }
    fn metrics(&self, _: Clock) -> Vec<(&'static str, f64)> {
        let mut m = self.reference.metrics();
        m.push(("belief_loss", self.last.belief_loss as f64));
        if let Some(k) = self.last.kl_loss {
            m.push(("kl_loss", k as f64));
        }
        m
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        self.reference.save(dir, "reference_")?;
        save_net(dir, "delayed_model", &self.delayed)?;
        save_opt(dir, "delayed_opt", &self.delayed_opt)
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        self.reference.load(dir, "reference_")?;
        load_net(dir, "delayed_model", &mut self.delayed)?;
        self.delayed_opt = load_opt(dir, "delayed_opt", &self.delayed)?;
        Ok(())
    }
    fn privileged(&mut self) -> Option<&mut dyn PrivilegedPolicy> {
        Some(self)
    }
}

/// `[agent]` is the reference SAC's table plus `[agent.delayed]`.
fn resolve(trainer: &Table, agent: &Table) -> Result<(Table, Table), RlError> {
    let mut sac = agent.clone();
    let delayed = match sac.remove("delayed") {
        None => Table::new(),
        Some(Value::Table(t)) => t,
        Some(other) => {
            return Err(RlError::config(format!(
                "agent.delayed = {other}: a table of the delayed model's settings"
            )));
        }
    };
    let (trainer, mut agent) = resolve_typed::<OffPolicyConfig, SacConfig>(trainer, &sac)?;
    let m: DelayedModelConfig = crate::registry::typed(&delayed, "[agent.delayed]")?;
    m.validate()?;
    agent.insert(
        "delayed".into(),
        Value::Table(Table::try_from(&m).expect("a config is a table")),
    );
    Ok((trainer, agent))
}

fn build(
    spec: &envs::EnvSpec,
    trainer: &Table,
    agent: &Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    if spec.delay.action_delay > 0 || spec.delay.obs_delay == 0 {
        return Err(RlError::config(format!(
            "{}: VDPO needs an observation delay (delay=N) and no action delay (its belief forecasts the unseen states)",
            spec.name
        )));
    }
    if spec.delay.start != StartPolicy::Masked {
        return Err(RlError::config(format!(
            "{}: VDPO's transformer reads the padding mask of the first Δ steps: add start=masked",
            spec.name
        )));
    }
    let mut sac = agent.clone();
    let delayed = match sac.remove("delayed") {
        Some(Value::Table(t)) => t,
        _ => Table::new(),
    };
    let model_cfg: DelayedModelConfig = crate::registry::typed(&delayed, "[agent.delayed]")?;
    let delay = spec.delay.obs_delay;
    crate::registry::off_policy(spec, trainer, &sac, |dims, cfg: SacConfig, seed| {
        Ok(Box::new(Vdpo::for_env(dims, delay, cfg, model_cfg, seed)?))
    })
}

/// The registry entry `vdpo`.
pub static VDPO: Algorithm = Algorithm {
    name: "vdpo",
    paper: "Wu, Zhan et al. 2024, Variational delayed policy optimization (NeurIPS; algorithms.md §13)",
    summary: "VDPO: delay-free reference SAC on hindsight (3-step), cloned by KL into a two-head causal transformer acting on the view",
    actions: Actions::Continuous,
    delays: CONSTANT_DELAYED,
    envs: &[],
    resolve,
    build,
};
