//! Ensembles of the SAC and DQN networks (SUNRISE, algorithms.md §5–6): N members of one
//! architecture evaluated as one batched computation. Every layer is an `EnsembleLinear`, so
//! a layer is one batched matmul for all N members, and a tensor `[N, B, ·]` carries member
//! i's values in its i-th slice.
//!
//! Members share the computation and nothing else: their parameters are disjoint slices of
//! the stacked tensors and their losses add, so one backward pass gives every member the
//! gradient of its own loss, and one Adam over the stacked parameters is N independent
//! Adams (Adam is elementwise). `member(i)` copies member i out as the plain network it is;
//! a test checks that the batched forward equals the N plain ones.
//!
//! The loss builders take per-member, per-sample weights W `[N, B, 1]` — the bootstrap mask
//! times the backup weight, divided by the member's normaliser (`common::sunrise` builds
//! them) — and are generic over the float type: f32 to train, f64 for the gradient checks.
//!
//! ```text
//! critic  L_Q = Σ_i Σ_b W_ib [(Q_i1(c_b, a_b) − y_ib)² + (Q_i2(c_b, a_b) − y_ib)²]
//! actor   L_π = Σ_i Σ_b W_ib [α_i log π_i(ã_ib|p_b) − min_k Q_ik(c_b, ã_ib)],  ã_i ~ π_i(·|p)
//! α       L_α = −Σ_i Σ_b W_ib α_i (log π_i(ã_ib|p_b) + H̄),  log π a constant
//! TD      L   = Σ_i Σ_b W_ib ℓ(Q_i(x_b, a_b) − y_ib)
//! ```

use autograd::{Float, Graph, Tensor, Var};
use nn::heads::TanhGaussian;
use nn::{Activation, EnsembleLinear, EnsembleMlp, Init, MlpConfig, impl_module};
use rand::Rng;

use crate::common::q::{QNetwork, TdLoss, dueling, td_penalty};
use crate::common::sac::{GaussianActor, TwinCritic};

/// N tanh-Gaussian actors: an ensemble trunk with ensemble mean and log-std heads.
#[derive(Clone, Debug)]
pub struct EnsembleGaussianActor<T: Float = f32> {
    /// N stacked ReLU MLPs from the input through the `hidden` sizes (ReLU after the last layer
    /// too).
    pub trunk: EnsembleMlp<T>,
    /// N linear mean heads, μ_i `[N, B, A]`.
    pub mean: EnsembleLinear<T>,
    /// N linear raw log-std heads `[N, B, A]`.
    pub log_std: EnsembleLinear<T>,
}
impl_module!(EnsembleGaussianActor<T> { trunk, mean, log_std });

impl<T: Float> EnsembleGaussianActor<T> {
    /// `members` actors on `input` features, trunk sizes `hidden`, `action_dim` outputs per head,
    /// each member initialised independently by `init`.
    pub fn new(
        members: usize,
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
        let cfg = MlpConfig::new(&sizes)
            .hidden(Activation::Relu)
            .output(Activation::Relu)
            .init(init);
        EnsembleGaussianActor {
            trunk: EnsembleMlp::new(members, &cfg, rng),
            mean: EnsembleLinear::new(members, last, action_dim, init, rng),
            log_std: EnsembleLinear::new(members, last, action_dim, init, rng),
        }
    }
    /// N, the number of members.
    pub fn members(&self) -> usize {
        self.trunk.members()
    }
    /// (mean, raw log-std) `[N, B, A]` of every member at `x` (`[B, d]` shared or
    /// `[N, B, d]`).
    pub fn distribution<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> (Var, Var) {
        let h = self.trunk.forward(g, x);
        (self.mean.forward(g, h), self.log_std.forward(g, h))
    }
    /// Every member's reparameterised action `[N, B, A]` and log π `[N, B, 1]`, noise `eps`
    /// `[N, B, A]`.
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
    /// Every member's deterministic action c·tanh(μ_i) + b, `[N, B, A]`.
    pub fn mean_action<'a>(&'a self, g: &mut Graph<'a, T>, head: &TanhGaussian, x: Var) -> Var {
        let (mean, _) = self.distribution(g, x);
        head.deterministic(g, mean)
    }
    /// Member `i` as a plain `GaussianActor` (a copy).
    pub fn member(&self, i: usize) -> GaussianActor<T> {
        GaussianActor {
            trunk: self.trunk.member(i),
            mean: self.mean.member(i),
            log_std: self.log_std.member(i),
        }
    }
}

/// N twin critics: member i's (Q_i1, Q_i2) are slice i of two ensemble MLPs on [c; a].
#[derive(Clone, Debug)]
pub struct EnsembleTwinCritic<T: Float = f32> {
    /// The first critic of every member: N stacked MLPs [c; a] → `hidden` → 1.
    pub q1: EnsembleMlp<T>,
    /// The second critic of every member, of the same shape.
    pub q2: EnsembleMlp<T>,
}
impl_module!(EnsembleTwinCritic<T> { q1, q2 });

impl<T: Float> EnsembleTwinCritic<T> {
    /// `members` twin critics on `input` + `action_dim` features with hidden sizes `hidden`,
    /// initialised by `init`.
    pub fn new(
        members: usize,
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
        let cfg = MlpConfig::new(&sizes).init(init);
        EnsembleTwinCritic {
            q1: EnsembleMlp::new(members, &cfg, rng),
            q2: EnsembleMlp::new(members, &cfg, rng),
        }
    }
    /// N, the number of members.
    pub fn members(&self) -> usize {
        self.q1.members()
    }
    /// (Q_·1, Q_·2) `[N, B, 1]` at (x, a). Each of x and a is `[B, ·]` (the same for every
    /// member) or `[N, B, ·]` (member i's in slice i, e.g. its own action); a shared one is
    /// broadcast when the other is per member.
    pub fn both<'a>(&'a self, g: &mut Graph<'a, T>, x: Var, a: Var) -> (Var, Var) {
        let (sx, sa) = (g.shape(x), g.shape(a));
        let (x, a) = match (sx.rank(), sa.rank()) {
            (2, 3) => (g.broadcast_to(x, [sa.dim(0), sx.dim(0), sx.dim(1)]), a),
            (3, 2) => (x, g.broadcast_to(a, [sx.dim(0), sa.dim(0), sa.dim(1)])),
            _ => (x, a),
        };
        let xa = g.concat_last(&[x, a]);
        (self.q1.forward(g, xa), self.q2.forward(g, xa))
    }
    /// min_k Q_ik at (x, a), `[N, B, 1]`.
    pub fn min<'a>(&'a self, g: &mut Graph<'a, T>, x: Var, a: Var) -> Var {
        let (q1, q2) = self.both(g, x, a);
        g.minimum(q1, q2)
    }
    /// Member `i` as a plain `TwinCritic` (a copy).
    pub fn member(&self, i: usize) -> TwinCritic<T> {
        TwinCritic {
            q1: self.q1.member(i),
            q2: self.q2.member(i),
        }
    }
}

/// N Q-networks, optionally dueling (Q_i = V_i + A_i − mean A_i), evaluated together.
#[derive(Clone, Debug)]
pub struct EnsembleQNetwork<T: Float = f32> {
    /// N stacked MLPs from the input to one output per action (ReLU hidden layers); with dueling
    /// heads their last layer gives the advantages A_i.
    pub trunk: EnsembleMlp<T>,
    /// Dueling: the value heads V_i; the trunk's last layer is then the advantage heads.
    pub value: Option<EnsembleLinear<T>>,
}
impl_module!(EnsembleQNetwork<T> { trunk, value });

impl<T: Float> EnsembleQNetwork<T> {
    /// `members` Q-networks `input` → `hidden` → `actions`, with value heads V_i on the last hidden
    /// features when `dueling` (the ensemble form of [`QNetwork::new`]).
    pub fn new(
        members: usize,
        input: usize,
        actions: usize,
        hidden: &[usize],
        dueling: bool,
        rng: &mut impl Rng,
    ) -> Self {
        let mut sizes = vec![input];
        sizes.extend_from_slice(hidden);
        sizes.push(actions);
        let cfg = MlpConfig::new(&sizes).hidden(Activation::Relu);
        let trunk = EnsembleMlp::new(members, &cfg, rng);
        let last_hidden = *sizes.iter().rev().nth(1).unwrap();
        let value =
            dueling.then(|| EnsembleLinear::new(members, last_hidden, 1, Init::TorchDefault, rng));
        EnsembleQNetwork { trunk, value }
    }
    /// N, the number of members.
    pub fn members(&self) -> usize {
        self.trunk.members()
    }
    /// The number of actions, the width of each member's output.
    pub fn actions(&self) -> usize {
        self.trunk.layers.last().unwrap().weight.value.dims()[2]
    }
    /// x `[B, input]` -> Q `[N, B, actions]`.
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> Var {
        let Some(value) = &self.value else {
            return self.trunk.forward(g, x);
        };
        // the trunk's hidden layers, then both heads on the last hidden features
        let n = self.trunk.layers.len();
        let mut h = x;
        for layer in &self.trunk.layers[..n - 1] {
            h = layer.forward(g, h);
            h = g.relu(h);
        }
        let adv = self.trunk.layers[n - 1].forward(g, h);
        let v = value.forward(g, h);
        dueling(g, v, adv)
    }
    /// Member `i` as a plain `QNetwork` (a copy).
    pub fn member(&self, i: usize) -> QNetwork<T> {
        QNetwork {
            trunk: self.trunk.member(i),
            value: self.value.as_ref().map(|v| v.member(i)),
        }
    }
}

impl EnsembleQNetwork {
    /// Every member's Q-values for a batch, no tape: `[N, B, actions]` flattened.
    pub fn q_values(&self, x: &Tensor) -> Vec<f32> {
        let mut g = Graph::inference();
        let xv = g.constant_ref(x);
        let q = self.forward(&mut g, xv);
        g.data(q).to_vec()
    }
}

/// Σ v ⊙ W over every member and sample (W `[N, B, 1]`, v broadcast against it).
pub fn weighted_sum<T: Float>(g: &mut Graph<'_, T>, v: Var, w: Var) -> Var {
    let p = g.mul(v, w);
    g.sum(p)
}

/// L_Q = Σ_i Σ_b W_ib [(Q_i1 − y_ib)² + (Q_i2 − y_ib)²] at the critics' input `x` and the
/// batch's actions `a` (both `[B, ·]`), targets `y` `[N, B, 1]`; returns (loss, Q_·1 − y).
pub fn ensemble_critic_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    critic: &'a EnsembleTwinCritic<T>,
    x: Var,
    a: Var,
    y: Var,
    w: Var,
) -> (Var, Var) {
    let (q1, q2) = critic.both(g, x, a);
    let (d1, d2) = (g.sub(q1, y), g.sub(q2, y));
    let (s1, s2) = (g.square(d1), g.square(d2));
    let s = g.add(s1, s2);
    (weighted_sum(g, s, w), d1)
}

/// L_π = Σ_i Σ_b W_ib [α_i log π_i(ã_i|p) − min_k Q_ik(c, ã_i)], ã_i ~ π_i(·|p) with noise
/// `eps` `[N, B, A]`, α `[N, 1, 1]` a constant; the critics are frozen (gradients reach ã,
/// not their parameters). Returns (loss, log π `[N, B, 1]`).
#[allow(clippy::too_many_arguments)]
pub fn ensemble_actor_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    actor: &'a EnsembleGaussianActor<T>,
    critic: &'a EnsembleTwinCritic<T>,
    head: &TanhGaussian,
    actor_input: Var,
    critic_input: Var,
    eps: Tensor<T>,
    alpha: Var,
    w: Var,
) -> (Var, Var) {
    let (a, log_prob) = actor.sample(g, head, actor_input, eps);
    let q = g.frozen(|g| critic.min(g, critic_input, a));
    let ent = g.mul(log_prob, alpha);
    let diff = g.sub(ent, q);
    (weighted_sum(g, diff, w), log_prob)
}

/// L_α = −Σ_i Σ_b W_ib exp(log α_i) (log π_ib + H̄), log α `[N, 1, 1]`, log π a constant
/// `[N, B, 1]`.
pub fn ensemble_temperature_loss<T: Float>(
    g: &mut Graph<'_, T>,
    log_alpha: Var,
    log_prob: Var,
    target_entropy: T,
    w: Var,
) -> Var {
    let alpha = g.exp(log_alpha);
    let c = g.add_scalar(log_prob, target_entropy);
    let prod = g.mul(alpha, c);
    let s = weighted_sum(g, prod, w);
    g.neg(s)
}

/// L = Σ_i Σ_b W_ib ℓ(Q_i(x_b, a_b) − y_ib) for the batch's `actions` (one per sample),
/// targets `y` `[N, B, 1]`; returns (loss, Q_·(x, a) − y `[N, B, 1]`, Q_·(x, a)).
pub fn ensemble_td_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    q: &'a EnsembleQNetwork<T>,
    x: Var,
    actions: &[usize],
    y: Var,
    loss: TdLoss,
    w: Var,
) -> (Var, Var, Var) {
    let q_all = q.forward(g, x);
    let n = g.shape(q_all).dim(0);
    let idx: Vec<usize> = (0..n).flat_map(|_| actions.iter().copied()).collect();
    let q_a = g.gather_last(q_all, &idx);
    let td = g.sub(q_a, y);
    let per_sample = td_penalty(g, td, q_all, loss);
    (weighted_sum(g, per_sample, w), td, q_a)
}
