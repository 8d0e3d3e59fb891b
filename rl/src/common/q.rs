//! The parts of the DQN family (algorithms.md §1–§3, §12.2): Q-networks (optionally
//! dueling), the TD losses with per-sample values and weights, ε schedules and target
//! updates. The loss builder is generic over the float type (f32 to train, f64 for the
//! gradient-check suite).
//!
//! ```text
//! TD loss   L = mean_b w_b ℓ(Q_θ(x_b, a_b) − y_b),   ℓ = Huber(1) or the square
//! ```

use autograd::{Float, Graph, Tensor, Var};
use nn::heads::greedy;
use nn::{Activation, Linear, Mlp, MlpConfig, Module, hard_update, impl_module};
use rand::{Rng, RngExt};
use serde::{Deserialize, Serialize};

use crate::learner::Clock;
use crate::schedule::Linear as LinearSchedule;

/// The per-sample penalty ℓ of the TD error δ = Q(x, a) − y (see [`td_penalty`]); TOML `"huber"` or
/// `"mse"`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TdLoss {
    /// Huber with threshold 1: ½δ² for |δ| ≤ 1, |δ| − ½ beyond (the DQN paper's clipped error).
    Huber,
    /// The square δ².
    Mse,
    /// Keras's `loss="mse"` on full target vectors (`model.fit(x, y)` with y = Q(x, ·) except
    /// y_a at the taken action, the IB thesis's code): the mean of the squared errors over
    /// all |A| outputs, whose other errors are 0, so δ² / |A| per sample. The same minimiser
    /// as `mse`; the gradient is |A| times smaller, which matters for SGD, not for Adam.
    MseAllOutputs,
}

/// How a target network follows its online network; TOML `{ kind = "hard", period = 500 }`,
/// `{ kind = "hard_episodes", period = 1 }` or `{ kind = "polyak", tau = 0.005 }`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum TargetUpdate {
    /// Copy the online network every this many environment steps.
    Hard {
        /// Environment steps between copies (≥ 1).
        period: u64,
    },
    /// Copy it after every this many completed episodes (the Industrial Benchmark thesis).
    HardEpisodes {
        /// Completed episodes between copies (≥ 1).
        period: u64,
    },
    /// θ̄ ← τθ + (1 − τ)θ̄ after every update.
    Polyak {
        /// τ in (0, 1], the weight of the online parameters in each soft update.
        tau: f64,
    },
}

impl TargetUpdate {
    /// Checks the rule's parameters (periods ≥ 1, τ in (0, 1]); `key` names the TOML key in the
    /// error.
    pub fn validate(&self, key: &str) -> Result<(), crate::RlError> {
        let bad = |why: &str| Err(crate::RlError::config(format!("agent.{key}: {why}")));
        match *self {
            TargetUpdate::Hard { period } | TargetUpdate::HardEpisodes { period }
                if period == 0 =>
            {
                bad("period must be >= 1")
            }
            TargetUpdate::Polyak { tau } if !(tau > 0.0 && tau <= 1.0) => {
                bad("tau must be in (0, 1]")
            }
            _ => Ok(()),
        }
    }
    /// Is a hard copy due after this env step?
    pub fn hard_copy_due(&self, clock: Clock, episode_ended: bool) -> bool {
        match *self {
            TargetUpdate::Hard { period } => clock.step.is_multiple_of(period),
            TargetUpdate::HardEpisodes { period } => {
                episode_ended && clock.episode.is_multiple_of(period)
            }
            TargetUpdate::Polyak { .. } => false,
        }
    }
}

/// ε of ε-greedy exploration.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Epsilon {
    /// From `start` to `end` linearly over the first `steps` env steps.
    Linear {
        /// ε at step 0, in [0, 1].
        start: f64,
        /// ε from step `steps` on, in [0, 1].
        end: f64,
        /// Env steps of the linear decay.
        steps: u64,
    },
    /// ε = max(end, start · decay^k) after k completed episodes (the IB thesis).
    PerEpisode {
        /// ε before the first episode ends, in [0, 1].
        start: f64,
        /// The floor of ε, in [0, 1].
        end: f64,
        /// Factor in (0, 1] applied to ε per completed episode.
        decay: f64,
    },
}

impl Epsilon {
    /// ε at `clock`: by env steps for [`Epsilon::Linear`], by completed episodes for
    /// [`Epsilon::PerEpisode`].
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
    /// Checks that `start` and `end` lie in [0, 1] and `decay` in (0, 1].
    pub fn validate(&self) -> Result<(), crate::RlError> {
        let bad = |key: &str, why: &str| Err(crate::RlError::config(format!("agent.{key}: {why}")));
        let (start, end) = match *self {
            Epsilon::Linear { start, end, .. } => (start, end),
            Epsilon::PerEpisode { start, end, decay } => {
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
pub struct QNetwork<T: Float = f32> {
    /// The MLP from the input to one output per action (ReLU hidden layers, linear output); with a
    /// dueling head its last layer gives the advantages A(s, ·).
    pub trunk: Mlp<T>,
    /// Dueling: the value head V(s); the trunk's last layer is then the advantage head.
    pub value: Option<Linear<T>>,
}
impl_module!(QNetwork<T> { trunk, value });

impl<T: Float> QNetwork<T> {
    /// A Q-network `input` → `hidden` → `actions` (ReLU between layers, PyTorch's default init),
    /// with a value head V(s) on the last hidden features when `dueling`. An empty `hidden` is
    /// a linear Q-network (one layer, no ReLU), whose value head then sits on the input.
    pub fn new(
        input: usize,
        actions: usize,
        hidden: &[usize],
        dueling: bool,
        rng: &mut impl Rng,
    ) -> Self {
        let mut sizes = vec![input];
        sizes.extend_from_slice(hidden);
        sizes.push(actions);
        let trunk = MlpConfig::new(&sizes).hidden(Activation::Relu).build(rng);
        let last_hidden = *sizes.iter().rev().nth(1).unwrap();
        let value = dueling.then(|| Linear::new(last_hidden, 1, true, nn::Init::TorchDefault, rng));
        QNetwork { trunk, value }
    }
    /// x `[B, input]` -> Q `[B, actions]`
    pub fn forward<'a>(&'a self, g: &mut Graph<'a, T>, x: Var) -> Var {
        let Some(value) = &self.value else {
            return self.trunk.forward(g, x);
        };
        // the trunk's hidden layers, then both heads on the last hidden features:
        // Q = V + A − mean(A)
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
    /// The number of actions, the width of the output.
    pub fn actions(&self) -> usize {
        self.trunk.d_out()
    }
}

impl QNetwork {
    /// Q-values for a batch, no tape: `[B, actions]` flattened.
    pub fn q_values(&self, x: &Tensor) -> Vec<f32> {
        let mut g = Graph::inference();
        let xv = g.constant_ref(x);
        let q = self.forward(&mut g, xv);
        g.data(q).to_vec()
    }
    /// The greedy action for one input.
    pub fn greedy(&self, x: &[f32]) -> usize {
        let q = self.q_values(&Tensor::from_vec([1, x.len()], x.to_vec()));
        greedy(&q, self.actions())[0]
    }
}

/// The dueling combination Q = V + A − mean_a A (Wang et al. 2016), over the last axis.
pub fn dueling<T: Float>(g: &mut Graph<'_, T>, value: Var, advantage: Var) -> Var {
    let mean_adv = g.mean_last(advantage);
    let centred = g.sub(advantage, mean_adv);
    g.add(value, centred)
}

/// ε-greedy on `q` for one input.
pub fn epsilon_greedy(q: &QNetwork, x: &[f32], epsilon: f64, rng: &mut impl Rng) -> usize {
    if rng.random::<f64>() < epsilon {
        return rng.random_range(0..q.actions());
    }
    q.greedy(x)
}

/// Per-sample ℓ(δ): Huber with threshold 1 (½δ² inside, |δ| − ½ outside), δ², or δ² / |A|
/// (`q_all` `[.., |A|]`: the Q-values the errors come from, whose last axis counts |A|).
pub fn td_penalty<T: Float>(g: &mut Graph<'_, T>, td: Var, q_all: Var, loss: TdLoss) -> Var {
    match loss {
        TdLoss::Huber => {
            let a = g.abs(td);
            let quad = g.square(td);
            let quad = g.mul_scalar(quad, T::HALF);
            let lin = g.add_scalar(a, -T::HALF);
            let inside: Vec<bool> = g.data(a).iter().map(|&v| v <= T::ONE).collect();
            g.where_(&inside, quad, lin)
        }
        TdLoss::Mse => g.square(td),
        TdLoss::MseAllOutputs => {
            let n = g.shape(q_all).last();
            let sq = g.square(td);
            g.mul_scalar(sq, T::from_f64(1.0 / n as f64))
        }
    }
}

/// L = mean w ℓ(Q(x, a) − y) for the chosen `actions`; returns (loss, Q(x, a) − y `[B, 1]`,
/// Q(x, a)).
pub fn td_loss<'a, T: Float>(
    g: &mut Graph<'a, T>,
    q: &'a QNetwork<T>,
    x: Var,
    actions: &[usize],
    y: Var,
    loss: TdLoss,
    weights: Option<Var>,
) -> (Var, Var, Var) {
    let q_all = q.forward(g, x);
    let q_a = g.gather_last(q_all, actions);
    let td = g.sub(q_a, y);
    let per_sample = td_penalty(g, td, q_all, loss);
    (
        crate::common::sac::weighted_mean(g, per_sample, weights),
        td,
        q_a,
    )
}

/// What a TD step reports.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TdStep {
    /// The batch's loss L before the step.
    pub loss: f32,
    /// Mean of Q(x, a) over the batch, for the logs.
    pub mean_q: f32,
    /// |δ| per sample, for prioritised replay.
    pub td: Vec<f64>,
}

/// One optimiser step of `q` on the TD loss towards `targets`, with optional gradient-norm
/// clipping (0: off).
#[allow(clippy::too_many_arguments)]
pub fn td_step(
    q: &mut QNetwork,
    opt: &mut impl nn::Optimizer,
    x: &Tensor,
    actions: &[usize],
    targets: Vec<f32>,
    loss: TdLoss,
    weights: Option<&Tensor>,
    max_grad_norm: f64,
) -> TdStep {
    let b = actions.len();
    let (mut grads, report) = {
        let mut g = Graph::new();
        let xv = g.constant_ref(x);
        let y = g.constant(Tensor::from_vec([b, 1], targets));
        let w = weights.map(|w| g.constant_ref(w));
        let (l, td, q_a) = td_loss(&mut g, q, xv, actions, y, loss, w);
        let report = TdStep {
            loss: g.item(l),
            mean_q: g.data(q_a).iter().sum::<f32>() / b as f32,
            td: g.data(td).iter().map(|v| v.abs() as f64).collect(),
        };
        (g.backward(l), report)
    };
    if max_grad_norm > 0.0 {
        grads.clip_global_norm(max_grad_norm as f32);
    }
    opt.step(q, &grads);
    report
}

/// Copies `online` into `target` when a hard copy is due.
pub fn maybe_hard_copy<M: Module>(
    target: &mut M,
    online: &M,
    rule: TargetUpdate,
    clock: Clock,
    episode_ended: bool,
) {
    if rule.hard_copy_due(clock, episode_ended) {
        hard_update(target, online);
    }
}
