//! DC/AC — Delay-Correcting Actor-Critic (Bouteiller, Ramstedt, Beltrame, Pal & Binas,
//! ICLR 2021, "Reinforcement learning with random delays"; algorithms.md §9).
//!
//! State-value critics V_{1,2}(x) on the augmented state x = (s, u, α, κ) — the received
//! observation, the K sent actions, and the delays as one-hots (constant delays: the plain
//! augmented state) — and a tanh-Gaussian actor π(a|x). Updates use sub-trajectories
//! x_0, …, x_K of the replay with **partial trajectory resampling**: the actions that could
//! not yet have influenced any received observation are replaced by fresh samples of the
//! current policy, which turns the off-policy window into an on-policy one.
//!
//! ```text
//! resample  x̃_0 = x_0;  ã_i ~ π(·|x̃_i);  x̃_{i+1} = x_{i+1} with its i + 1 newest actions
//!           replaced by ã_0 … ã_i  (our views hold the actions oldest first: the last slots)
//! horizon   n* + 1 = min{ i ≥ 1 : α(x_{i+1}) + β(x_{i+1}) ≤ i }, or the window's length m:
//!           x_{i+1}'s observation was produced by the action α + β slots back, one of the
//!           window's own once α + β ≤ i (constant delays: α + β = Δ)
//! target    v̂ = Σ_{i=0}^{n*} γ^i (c_r r_{i+1} − c_e log π(ã_i|x̃_i))
//!               + γ^{n*+1} (1 − d) min_j V̄_j(x̃_{n*+1}),  d: x̃_{n*+1} is terminal
//! critic    L_V = Σ_j mean (V_j(x_0) − v̂)²
//! actor     J = Σ_{i=0}^{n*} γ^i (−c_e log π(ã_i|x̃_i)) + γ^{n*+1} (1 − d) min_j V_j(x̃_{n*+1}),
//!           critics frozen, gradients through every resampled action;  L_π = −mean J
//! joint     L = λ L_π + (1 − λ) L_V, one Adam step over actor and critics; targets Polyak
//! ```
//!
//! The reference code (rlrd) adds the reward r_{n*+2} and the entropy term of step n*+1 for
//! samples whose n* is below the batch's largest, and masks the bootstrap with the window's
//! terminal flag even when x̃_{n*+1} is not the terminal state (§20 rows 13, 24, 25): we use
//! the exact sums above. Windows start at every row, the episode's first included (#26).

use std::path::Path;

use autograd::{Float, Graph, Tensor, Var};
use envs::{Action, AgentView};
use nn::heads::{LogStd, TanhGaussian, standard_normal};
use nn::optim::{Adam, AdamConfig, Optimizer};
use nn::{Init, Mlp, MlpConfig, impl_module, soft_update};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde::{Deserialize, Serialize};

use crate::RlError;
use crate::common::sac::{GaussianActor, act};
use crate::common::{load_net, load_opt, save_net, save_opt};
use crate::learner::{Clock, Mode, OffPolicyLearner, Policy, UpdateContext};
use crate::registry::{Actions, Algorithm, DELAYED, Validate, resolve_typed};
use crate::replay::{ActionCoding, Batch, Columns, Replay, ViewLayout, Windows};
use crate::trainer::{EnvDims, OffPolicyConfig};

/// Defaults: rlrd's DC/AC settings (algorithms.md §9).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DcacConfig {
    /// Hidden sizes of the actor's trunk and of each value network (default `[256, 256]`).
    pub hidden: Vec<usize>,
    /// Adam's learning rate for the joint actor-critic step (default 3e-4).
    pub lr: f64,
    /// γ, the discount factor in [0, 1] (default 0.99).
    pub gamma: f64,
    /// τ of the Polyak update of the target value networks, in (0, 1] (default 0.005).
    pub tau: f64,
    /// Windows per update (default 128).
    pub batch_size: usize,
    /// c_r: rewards are scaled by this in the value target.
    pub reward_scale: f64,
    /// c_e: the entropy terms' weight (the effective temperature is c_e / c_r = 0.2).
    pub entropy_scale: f64,
    /// λ in L = λ L_π + (1 − λ) L_V.
    pub loss_mix: f64,
    /// How the actor's raw log-std is bounded (default: clamped to [−20, 2]).
    pub log_std: LogStd,
    /// Weight initialisation of every layer (default PyTorch's).
    pub init: Init,
}

impl Default for DcacConfig {
    fn default() -> Self {
        DcacConfig {
            hidden: vec![256, 256],
            lr: 3e-4,
            gamma: 0.99,
            tau: 0.005,
            batch_size: 128,
            reward_scale: 5.0,
            entropy_scale: 1.0,
            loss_mix: 0.2,
            log_std: LogStd::BPQL,
            init: Init::TorchDefault,
        }
    }
}

impl Validate for DcacConfig {
    fn validate(&self) -> Result<(), RlError> {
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
        if !(self.tau > 0.0 && self.tau <= 1.0) {
            return bad("tau", "must be in (0, 1]");
        }
        if self.batch_size == 0 {
            return bad("batch_size", "must be >= 1");
        }
        if !self.reward_scale.is_finite() {
            return bad("reward_scale", "must be a finite number");
        }
        if !(self.entropy_scale >= 0.0 && self.entropy_scale.is_finite()) {
            return bad("entropy_scale", "must be a finite number >= 0");
        }
        if !(0.0..=1.0).contains(&self.loss_mix) {
            return bad("loss_mix", "must be in [0, 1]");
        }
        Ok(())
    }
}

/// Twin state-value networks V_{1,2}(x).
#[derive(Clone, Debug)]
pub struct ValueCritic<T: Float = f32> {
    /// The first value network, an MLP x → `hidden` → 1 (ReLU hidden layers).
    pub v1: Mlp<T>,
    /// The second value network, of the same shape and independently initialised.
    pub v2: Mlp<T>,
}
impl_module!(ValueCritic<T> { v1, v2 });

impl<T: Float> ValueCritic<T> {
    /// Two value networks on `input` features with hidden sizes `hidden`, initialised by `init`.
    pub fn new(input: usize, hidden: &[usize], init: Init, rng: &mut impl rand::Rng) -> Self {
        let sizes: Vec<usize> = std::iter::once(input)
            .chain(hidden.iter().copied())
            .chain([1])
            .collect();
        ValueCritic {
            v1: MlpConfig::new(&sizes).init(init).build(rng),
            v2: MlpConfig::new(&sizes).init(init).build(rng),
        }
    }
    /// min(V1, V2) at x, `[B, 1]`.
    pub fn min<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> Var {
        let (a, b) = (self.v1.forward(g, x), self.v2.forward(g, x));
        g.minimum(a, b)
    }
}

/// What one DC/AC update is made of: the actor and the critics, stepped by one optimiser.
#[derive(Clone, Debug)]
pub struct DcacModel<T: Float = f32> {
    /// The tanh-Gaussian policy π(a|x).
    pub actor: GaussianActor<T>,
    /// The twin value critics V_{1,2}(x).
    pub critic: ValueCritic<T>,
}
impl_module!(DcacModel<T> { actor, critic });

/// Where the pieces of a view sit: the state, the K actions, the delay one-hots.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewParts {
    /// |S|, the width of the state part at the front of the view.
    pub state: usize,
    /// K, the number of action slots after the state (oldest first).
    pub actions: usize,
    /// |A|, the width of one action slot.
    pub action_dim: usize,
    /// The width of the delay one-hots at the end of the view (0 under constant delays).
    pub extra: usize,
}

/// Per sample: n* + 1 (the bootstrap step) and whether x̃_{n*+1} is terminal.
pub fn horizons(w: &Windows) -> Vec<(usize, bool)> {
    (0..w.lengths.len())
        .map(|b| {
            let m = w.lengths[b];
            // the smallest i ≥ 1 whose x_{i+1} observes an action of the window
            let n1 = (1..m)
                .find(|&i| {
                    let [alpha, _, beta] = w.delays[i + 1][b];
                    (alpha + beta) as usize <= i
                })
                .unwrap_or(m);
            (n1, w.dones[b] && n1 == m)
        })
        .collect()
}

/// The DC/AC objective on windows, as one graph: returns (L, L_π, L_V).
///
/// `views` are x_0 … x_K, `rewards[i]` r_{i+1} `[B, 1]`, `eps[i]` the resampling noise of
/// step i, `horizon` (n* + 1, terminal) per sample. The target critics enter as constants.
#[allow(clippy::too_many_arguments)]
pub fn dcac_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    model: &'a DcacModel<T>,
    target: &'a ValueCritic<T>,
    head: &TanhGaussian,
    parts: ViewParts,
    views: &[Var],
    rewards: &[Var],
    eps: Vec<Tensor<T>>,
    horizon: &[(usize, bool)],
    cfg: &DcacConfig,
) -> (Var, Var, Var) {
    let b = horizon.len();
    let deepest = horizon.iter().map(|h| h.0).max().unwrap_or(1);
    let column = |g: &mut Graph<'a, T>, f: &dyn Fn(usize) -> f64| {
        g.constant(Tensor::from_fn([b, 1], |ix| T::from_f64(f(ix))))
    };
    // resample ã_0 … ã_{n*} along the window
    let mut x_tilde = views[0];
    let mut resampled: Vec<Var> = Vec::new();
    let mut entropy = None; // Σ_i γ^i [i ≤ n*] log π(ã_i|x̃_i)
    let mut boot_x = None; // x̃_{n*+1}, selected per sample
    for (i, e) in eps.into_iter().enumerate().take(deepest) {
        let (a_i, logp_i) = model.actor.sample(g, head, x_tilde, e);
        resampled.push(a_i);
        let w = column(g, &|s| {
            if i < horizon[s].0 {
                cfg.gamma.powi(i as i32)
            } else {
                0.0
            }
        });
        let term = g.mul(logp_i, w);
        entropy = Some(match entropy {
            None => term,
            Some(acc) => g.add(acc, term),
        });
        // x̃_{i+1}: x_{i+1} with its i + 1 newest actions replaced by ã_0 … ã_i
        let x_next = views[i + 1];
        let keep = parts.state + (parts.actions - (i + 1)) * parts.action_dim;
        let mut pieces = vec![g.narrow_last(x_next, 0, keep)];
        pieces.extend_from_slice(&resampled);
        if parts.extra > 0 {
            let at = parts.state + parts.actions * parts.action_dim;
            pieces.push(g.narrow_last(x_next, at, parts.extra));
        }
        x_tilde = g.concat_last(&pieces);
        let pick = column(g, &|s| if horizon[s].0 == i + 1 { 1.0 } else { 0.0 });
        let chosen = g.mul(x_tilde, pick);
        boot_x = Some(match boot_x {
            None => chosen,
            Some(acc) => g.add(acc, chosen),
        });
    }
    let entropy = entropy.expect("every window has a step");
    let boot_x = boot_x.expect("every window has a step");
    let boot_w = column(g, &|s| {
        let (n1, done) = horizon[s];
        if done { 0.0 } else { cfg.gamma.powi(n1 as i32) }
    });
    let ce = T::from_f64(cfg.entropy_scale);
    // actor: J = γ^{n*+1}(1 − d) min V(x̃_{n*+1}) − c_e Σ γ^i log π_i, critics frozen
    let v_boot = g.frozen(|g| model.critic.min(g, boot_x));
    let boot = g.mul(v_boot, boot_w);
    let ent = g.mul_scalar(entropy, ce);
    let j = g.sub(boot, ent);
    let j_mean = g.mean(j);
    let actor_loss = g.neg(j_mean);
    // target: v̂ = Σ γ^i c_r r_{i+1} − c_e Σ γ^i log π_i + γ^{n*+1}(1 − d) min V̄(x̃_{n*+1})
    let mut ret = None;
    for (i, &r) in rewards.iter().enumerate().take(deepest) {
        let w = column(g, &|s| {
            if i < horizon[s].0 {
                cfg.reward_scale * cfg.gamma.powi(i as i32)
            } else {
                0.0
            }
        });
        let term = g.mul(r, w);
        ret = Some(match ret {
            None => term,
            Some(acc) => g.add(acc, term),
        });
    }
    let boot_const = g.detach(boot_x);
    let v_bar = g.frozen(|g| target.min(g, boot_const));
    let v_bar = g.mul(v_bar, boot_w);
    let ent_const = g.detach(ent);
    let v_hat = g.sub(ret.expect("a step"), ent_const);
    let v_hat = g.add(v_hat, v_bar);
    let v_hat = g.detach(v_hat);
    // critics on the original x_0
    let (v1, v2) = (
        model.critic.v1.forward(g, views[0]),
        model.critic.v2.forward(g, views[0]),
    );
    let (d1, d2) = (g.sub(v1, v_hat), g.sub(v2, v_hat));
    let (s1, s2) = (g.square(d1), g.square(d2));
    let (l1, l2) = (g.mean(s1), g.mean(s2));
    let critic_loss = g.add(l1, l2);
    // L = λ L_π + (1 − λ) L_V
    let la = g.mul_scalar(actor_loss, T::from_f64(cfg.loss_mix));
    let lc = g.mul_scalar(critic_loss, T::from_f64(1.0 - cfg.loss_mix));
    (g.add(la, lc), actor_loss, critic_loss)
}

#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Stats {
    actor_loss: f32,
    critic_loss: f32,
    mean_horizon: f32,
}

/// The DC/AC learner (the module docs' update): actor and value critics with one optimiser, and the
/// target critics.
pub struct Dcac {
    /// The hyper-parameters it was built with.
    pub cfg: DcacConfig,
    /// The actor and the critics, stepped together.
    pub model: DcacModel,
    /// V̄_{1,2}, the Polyak-averaged copies the value target bootstraps from.
    pub target_critic: ValueCritic,
    /// The tanh squashing onto the action box and the log-std bound.
    pub head: TanhGaussian,
    opt: Adam,
    parts: ViewParts,
    last: Stats,
}

impl Dcac {
    /// A learner for an env of `dims` (a bounded action box, a total delay of at least 1), seeded.
    pub fn for_env(dims: &EnvDims, cfg: DcacConfig, seed: u64) -> Result<Self, RlError> {
        let (low, high) = crate::algorithms::sac::SacConfig::action_box(dims, "DC/AC")?;
        let k = dims.layout.actions_in_view();
        if k == 0 {
            return Err(RlError::config(format!(
                "{}: DC/AC corrects for delays; it needs a total delay of at least 1",
                dims.name
            )));
        }
        let a = low.len();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let actor = GaussianActor::new(dims.view_dim, &cfg.hidden, a, cfg.init, &mut rng);
        let critic = ValueCritic::new(dims.view_dim, &cfg.hidden, cfg.init, &mut rng);
        let model = DcacModel { actor, critic };
        let parts = ViewParts {
            state: dims.state_dim,
            actions: k,
            action_dim: a,
            extra: match dims.layout {
                ViewLayout::Constant { .. } => 0,
                ViewLayout::Random { buffer_len } => 2 * buffer_len,
            },
        };
        Ok(Dcac {
            opt: Adam::new(&model, AdamConfig::lr(cfg.lr)),
            target_critic: model.critic.clone(),
            head: TanhGaussian::new(&low, &high, cfg.log_std),
            model,
            parts,
            cfg,
            last: Stats::default(),
        })
    }

    /// One DC/AC update on sampled windows (the module docs' steps).
    pub fn learn_windows(&mut self, w: &Windows, rng: &mut impl rand::Rng) {
        let b = w.lengths.len();
        let horizon = horizons(w);
        let a = self.head.action_dim();
        let eps: Vec<Tensor> = (0..self.parts.actions)
            .map(|_| standard_normal([b, a], rng))
            .collect();
        let (grads, stats) = {
            let mut g = Graph::new();
            let views: Vec<Var> = w.views.iter().map(|v| g.constant_ref(v)).collect();
            let rewards: Vec<Var> = w
                .rewards
                .iter()
                .map(|r| g.constant(Tensor::from_vec([b, 1], r.clone())))
                .collect();
            let (loss, la, lc) = dcac_loss(
                &mut g,
                &self.model,
                &self.target_critic,
                &self.head,
                self.parts,
                &views,
                &rewards,
                eps,
                &horizon,
                &self.cfg,
            );
            let stats = Stats {
                actor_loss: g.item(la),
                critic_loss: g.item(lc),
                mean_horizon: horizon.iter().map(|h| h.0 as f32).sum::<f32>() / b as f32,
            };
            (g.backward(loss), stats)
        };
        self.opt.step(&mut self.model, &grads);
        soft_update(&mut self.target_critic, &self.model.critic, self.cfg.tau);
        self.last = stats;
    }
}

impl Policy for Dcac {
    fn act(
        &mut self,
        view: &AgentView,
        mode: Mode,
        _: Clock,
        rng: &mut Xoshiro256PlusPlus,
    ) -> Action {
        let x = view.augmented();
        Action::F32(act(
            &self.model.actor,
            &self.head,
            &x,
            mode == Mode::Explore,
            rng,
        ))
    }
}

impl OffPolicyLearner for Dcac {
    fn columns(&self) -> Columns {
        Columns {
            window: Some(self.parts.actions),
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
    fn learn(&mut self, _: &Batch, _: UpdateContext, _: &mut Xoshiro256PlusPlus) -> Vec<f64> {
        unreachable!("DC/AC samples sub-trajectories (update), not flat batches")
    }
    fn update(&mut self, replay: &mut Replay, _: UpdateContext, rng: &mut Xoshiro256PlusPlus) {
        let w = replay.sample_windows(self.cfg.batch_size, rng);
        self.learn_windows(&w, rng);
    }
    fn set_lr_fraction(&mut self, f: f64) {
        self.opt.set_lr(self.cfg.lr * f);
    }
    fn metrics(&self, _: Clock) -> Vec<(&'static str, f64)> {
        vec![
            ("actor_loss", self.last.actor_loss as f64),
            ("critic_loss", self.last.critic_loss as f64),
            ("mean_horizon", self.last.mean_horizon as f64),
        ]
    }
    fn save(&self, dir: &Path) -> Result<(), RlError> {
        save_net(dir, "model", &self.model)?;
        save_net(dir, "target_critic", &self.target_critic)?;
        save_opt(dir, "opt", &self.opt)
    }
    fn load(&mut self, dir: &Path) -> Result<(), RlError> {
        load_net(dir, "model", &mut self.model)?;
        load_net(dir, "target_critic", &mut self.target_critic)?;
        self.opt = load_opt(dir, "opt", &self.model)?;
        Ok(())
    }
}

fn build(
    spec: &envs::EnvSpec,
    trainer: &toml::Table,
    agent: &toml::Table,
) -> Result<Box<dyn crate::learner::Learner>, RlError> {
    crate::registry::off_policy(spec, trainer, agent, |dims, cfg: DcacConfig, seed| {
        Ok(Box::new(Dcac::for_env(dims, cfg, seed)?))
    })
}

/// The registry entry `dcac`.
pub static DCAC: Algorithm = Algorithm {
    name: "dcac",
    paper: "Bouteiller, Ramstedt et al. 2021, Reinforcement learning with random delays (DC/AC, ICLR; algorithms.md §9)",
    summary: "DC/AC: state-value critics on sub-trajectories with partial trajectory resampling and a per-sample horizon n*; random or constant delays",
    actions: Actions::Continuous,
    delays: DELAYED,
    envs: &[],
    resolve: resolve_typed::<OffPolicyConfig, DcacConfig>,
    build,
};
