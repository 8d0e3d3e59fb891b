//! The RL losses of `rl::common` in f64: SAC's critic,
//! actor and temperature losses, the soft Bellman target, BPQL's and AD-SAC's wiring of them
//! (actor and critics on different inputs), the DQN family's TD loss and DIDA's L1 imitation
//! loss. Parameters are checked by `check_module` (random directions), inputs element by
//! element.
//!
//! Every test point is drawn (seeded) until it is away from the kinks of the loss: ReLU
//! pre-activations at least `RELU_MARGIN` from 0, min(Q1, Q2) at least `TIE_MARGIN` from a
//! tie, Huber's |δ| at least `GAP_MARGIN` from 1, BPQL's clamped log-std at least
//! `GAP_MARGIN` from its bounds, all far outside the stencil's ±2h = 2e-4; and asserted.
//! The targets y, the noise ε and the temperature α are constants in every learner (built
//! without a tape), so y and the per-sample weights enter here as inputs like any other, ε
//! and α as constants.

use autograd::{Graph, Param, Tensor, Var};
use delayrl_tests::{away_from_zero, check_grad, check_module, module_grad_report, rng, uniform};
use nn::heads::{LogStd, TanhGaussian};
use nn::{Activation, Init, Mlp, MlpConfig, Module, impl_module};
use rand::RngExt;
use rand::rngs::Xoshiro256PlusPlus;
use rl::algorithms::dida::l1_loss;
use rl::common::q::{QNetwork, TdLoss, td_loss};
use rl::common::sac::{
    GaussianActor, TwinCritic, actor_loss, bellman_target, critic_loss, temperature_loss,
};

/// ReLU pre-activations at least this far from 0: 10× the stencil's reach.
pub(crate) const RELU_MARGIN: f64 = 2e-3;
/// min(Q1, Q2) at least this far from a tie: 50× the stencil's reach.
pub(crate) const TIE_MARGIN: f64 = 1e-2;
/// Huber's |δ| = 1 and the clamp bounds at least this far away.
pub(crate) const GAP_MARGIN: f64 = 0.05;
/// Draws before a test point counts as impossible.
const TRIES: usize = 200;

const ACTIONS: usize = 2;
const LOW: [f64; ACTIONS] = [-2.0, -1.0];
const HIGH: [f64; ACTIONS] = [2.0, 3.0];
const HIDDEN: [usize; 2] = [5, 4];
const BATCH: usize = 4;

/// The first value `draw` accepts, from up to `TRIES` seeded draws.
pub(crate) fn first<T>(
    what: &str,
    r: &mut Xoshiro256PlusPlus,
    mut draw: impl FnMut(&mut Xoshiro256PlusPlus) -> Option<T>,
) -> T {
    (0..TRIES)
        .find_map(|_| draw(r))
        .unwrap_or_else(|| panic!("{what}: no test point away from the kinks in {TRIES} draws"))
}

fn min_abs(v: &[f64]) -> f64 {
    v.iter().fold(f64::INFINITY, |m, x| m.min(x.abs()))
}

/// The smallest |pre-activation| of `mlp`'s ReLU layers at `x` (∞ without any).
pub(crate) fn relu_margin(mlp: &Mlp<f64>, x: &Tensor<f64>) -> f64 {
    assert!(mlp.norms.is_empty(), "relu_margin: no LayerNorm support");
    let mut g = Graph::inference();
    let mut h = g.constant(x.clone());
    let last = mlp.layers.len() - 1;
    let mut margin = f64::INFINITY;
    for (i, layer) in mlp.layers.iter().enumerate() {
        h = layer.forward(&mut g, h);
        let act = if i < last { mlp.hidden } else { mlp.output };
        if act == Activation::Relu {
            margin = margin.min(min_abs(g.data(h)));
        }
        h = act.apply(&mut g, h);
    }
    margin
}

/// Multiplies `mlp`'s last layer (weight and bias) by `k`.
pub(crate) fn scale_output(mlp: &mut Mlp<f64>, k: f64) {
    let last = mlp.layers.last_mut().unwrap();
    last.visit_mut(&mut |p| p.value.data_mut().iter_mut().for_each(|v| *v *= k));
}

fn concat(a: &Tensor<f64>, b: &Tensor<f64>) -> Tensor<f64> {
    let mut g = Graph::inference();
    let (av, bv) = (g.constant(a.clone()), g.constant(b.clone()));
    let c = g.concat_last(&[av, bv]);
    g.value(c).to_tensor()
}

/// How far the twin critics at (x, a) are from a ReLU kink and from a min(Q1, Q2) tie.
pub(crate) fn critic_margins(
    critic: &TwinCritic<f64>,
    x: &Tensor<f64>,
    a: &Tensor<f64>,
) -> (f64, f64) {
    let xa = concat(x, a);
    let relu = relu_margin(&critic.q1, &xa).min(relu_margin(&critic.q2, &xa));
    let mut g = Graph::inference();
    let (xv, av) = (g.constant(x.clone()), g.constant(a.clone()));
    let (q1, q2) = critic.both(&mut g, xv, av);
    let gap = g
        .data(q1)
        .iter()
        .zip(g.data(q2))
        .fold(f64::INFINITY, |m, (p, q)| m.min((p - q).abs()));
    (relu, gap)
}

/// The actor's sampled action at (x, ε) and how far its trunk is from a ReLU kink and its
/// raw log-std from a clamp bound (∞ for the squash).
pub(crate) fn actor_point(
    actor: &GaussianActor<f64>,
    head: &TanhGaussian,
    x: &Tensor<f64>,
    eps: &Tensor<f64>,
) -> (Tensor<f64>, f64, f64) {
    let relu = relu_margin(&actor.trunk, x);
    let mut g = Graph::inference();
    let xv = g.constant(x.clone());
    let (_, raw) = actor.distribution(&mut g, xv);
    let clamp = match head.log_std {
        LogStd::Clamp { lo, hi } => g.data(raw).iter().fold(f64::INFINITY, |m, &u| {
            m.min((u - lo).abs()).min((u - hi).abs())
        }),
        LogStd::Squash { .. } => f64::INFINITY,
    };
    let (a, _) = actor.sample(&mut g, head, xv, eps.clone());
    (g.value(a).to_tensor(), relu, clamp)
}

fn weights(r: &mut Xoshiro256PlusPlus) -> Tensor<f64> {
    uniform(r, &[BATCH, 1], 0.5, 1.5)
}

// ------------------------------------------------------------------ critic loss

/// `critic_loss` w.r.t. both critics' parameters and the input, actions, targets (and
/// weights), for critics on an input of `input_dim`.
fn critic_loss_case(name: &str, input_dim: usize, weighted: bool, seed: u64) {
    let mut r = rng(seed);
    let mut critic =
        TwinCritic::<f64>::new(input_dim, ACTIONS, &HIDDEN, Init::TorchDefault, &mut r);
    let (x, a) = first(name, &mut r, |r| {
        let x = uniform(r, &[BATCH, input_dim], -1.0, 1.0);
        let a = uniform(r, &[BATCH, ACTIONS], -1.0, 1.0);
        (critic_margins(&critic, &x, &a).0 >= RELU_MARGIN).then_some((x, a))
    });
    assert!(
        critic_margins(&critic, &x, &a).0 >= RELU_MARGIN,
        "{name}: near a ReLU kink"
    );
    let y = uniform(&mut r, &[BATCH, 1], -1.0, 1.0);
    let mut inputs = vec![x, a, y];
    if weighted {
        inputs.push(weights(&mut r));
    }
    check_module(
        name,
        &mut critic,
        |m, g, v| {
            let w = weighted.then(|| v[3]);
            critic_loss(g, m, v[0], v[1], v[2], w).0
        },
        &inputs,
    );
}

#[test]
fn sac_critic_loss() {
    critic_loss_case("SAC critic loss", 3, false, 9000);
    critic_loss_case("SAC critic loss, weighted", 3, true, 9001);
}

#[test]
fn bpql_critic_loss() {
    // BPQL's β-critic is `critic_loss` at the true state s (here 3 numbers) while its actor
    // reads the augmented view (state + Δ·|A| = 7 numbers, `bpql_actor_loss`)
    critic_loss_case("BPQL β-critic loss on s", 3, false, 9010);
    critic_loss_case("BPQL β-critic loss on s, PER weights", 3, true, 9011);
}

#[test]
fn ad_sac_auxiliary_critic_loss() {
    // AD-SAC's auxiliary critics regress at the auxiliary view x^τ (state + Δτ·|A| = 5)
    critic_loss_case("AD-SAC auxiliary critic loss on x^τ", 5, false, 9020);
    critic_loss_case(
        "AD-SAC auxiliary critic loss on x^τ, PER weights",
        5,
        true,
        9021,
    );
}

// ------------------------------------------------------------------ actor loss

/// The actor with the critics it does not own: only the actor's parameters are visited, so
/// `check_module` moves the actor alone and its finite differences are those of the whole
/// loss with the critics fixed.
struct ActorVsCritic {
    actor: GaussianActor<f64>,
    critic: TwinCritic<f64>,
}
impl_module!(f64: ActorVsCritic { actor });

/// Both, for the negative control: moving the critics too must break the check.
struct ActorAndCritic {
    actor: GaussianActor<f64>,
    critic: TwinCritic<f64>,
}
impl_module!(f64: ActorAndCritic { actor, critic });

/// What `actor_loss` is called with, besides the networks and the inputs.
struct ActorSpec {
    head: TanhGaussian,
    eps: Tensor<f64>,
    alpha: f64,
    /// One input for the actor and the critics (SAC), else x then c.
    shared: bool,
    /// The last input is the per-sample weights.
    weighted: bool,
}

impl ActorSpec {
    /// `actor_loss` with `v` the case's inputs: x, then c unless `shared`, then the weights.
    fn loss<'g>(
        &self,
        actor: &'g GaussianActor<f64>,
        critic: &'g TwinCritic<f64>,
        g: &mut Graph<'g, f64>,
        v: &[Var],
    ) -> Var {
        let c = if self.shared { v[0] } else { v[1] };
        let w = self.weighted.then(|| v[v.len() - 1]);
        let eps = self.eps.clone();
        actor_loss(g, actor, critic, &self.head, v[0], c, eps, self.alpha, w).0
    }
}

struct ActorCase {
    name: String,
    model: ActorVsCritic,
    spec: ActorSpec,
    inputs: Vec<Tensor<f64>>,
}

impl ActorCase {
    /// A seeded actor on `actor_dim` inputs and twin critics on `critic_dim` (`shared`: one
    /// input for both, as SAC), at a test point away from every kink.
    #[allow(clippy::too_many_arguments)]
    fn new(
        name: &str,
        actor_dim: usize,
        critic_dim: usize,
        shared: bool,
        log_std: LogStd,
        weighted: bool,
        clamp_high: bool,
        seed: u64,
    ) -> Self {
        assert!(!shared || actor_dim == critic_dim);
        let mut r = rng(seed);
        let head = TanhGaussian::new(&LOW, &HIGH, log_std);
        let mut actor =
            GaussianActor::<f64>::new(actor_dim, &HIDDEN, ACTIONS, Init::TorchDefault, &mut r);
        if clamp_high {
            // push the second action's raw log-std above the clamp's hi = 2: log σ = 2 there,
            // zero gradient through the clamp, which the finite differences must agree with
            actor.log_std.bias.as_mut().unwrap().value.data_mut()[1] = 3.0;
        }
        let mut critic =
            TwinCritic::<f64>::new(critic_dim, ACTIONS, &HIDDEN, Init::TorchDefault, &mut r);
        // Q at init is tiny (its gradient w.r.t. ã ~1e-2 against the entropy term's ~1): scaled
        // as a trained critic's, so the check weighs the path through ã as much as log π
        for q in [&mut critic.q1, &mut critic.q2] {
            scale_output(q, 10.0);
        }
        let away = |x: &Tensor<f64>, c: &Tensor<f64>, eps: &Tensor<f64>| {
            let (a, relu_a, clamp) = actor_point(&actor, &head, x, eps);
            let (relu_c, gap) = critic_margins(&critic, c, &a);
            relu_a.min(relu_c) >= RELU_MARGIN && gap >= TIE_MARGIN && clamp >= GAP_MARGIN
        };
        let (x, c, eps) = first(name, &mut r, |r| {
            let x = uniform(r, &[BATCH, actor_dim], -1.0, 1.0);
            let c = if shared {
                x.clone()
            } else {
                uniform(r, &[BATCH, critic_dim], -1.0, 1.0)
            };
            // σ = e² on a clamped dim: a smaller ε keeps u = μ + σε off tanh's saturation
            let eps = Tensor::from_fn([BATCH, ACTIONS], |k| {
                let e: f64 = r.random_range(-1.5..1.5);
                if clamp_high && k % ACTIONS == 1 {
                    0.2 * e
                } else {
                    e
                }
            });
            away(&x, &c, &eps).then_some((x, c, eps))
        });
        assert!(away(&x, &c, &eps), "{name}: test point near a kink");
        if clamp_high {
            let LogStd::Clamp { hi, .. } = log_std else {
                panic!("{name}: only a clamp has a bound to cross")
            };
            let mut g = Graph::inference();
            let xv = g.constant(x.clone());
            let (_, raw) = actor.distribution(&mut g, xv);
            assert!(
                g.data(raw).chunks(ACTIONS).all(|row| row[1] > hi),
                "{name}: the second raw log-std is not above the clamp"
            );
        }
        let mut inputs = vec![x];
        if !shared {
            inputs.push(c);
        }
        if weighted {
            inputs.push(weights(&mut r));
        }
        ActorCase {
            name: name.to_string(),
            model: ActorVsCritic { actor, critic },
            spec: ActorSpec {
                head,
                eps,
                alpha: 0.3,
                shared,
                weighted,
            },
            inputs,
        }
    }

    /// The three claims: the critics get no gradient (and every actor tensor one); the
    /// actor's gradient and the inputs' are the finite differences of the whole loss with
    /// the critics fixed.
    fn check(self) {
        let ActorCase {
            name,
            mut model,
            spec,
            inputs,
        } = self;
        {
            let mut g = Graph::new();
            let v: Vec<Var> = inputs.iter().map(|t| g.input(t.clone())).collect();
            let loss = spec.loss(&model.actor, &model.critic, &mut g, &v);
            let grads = g.backward(loss);
            let mut frozen = 0;
            model.critic.visit(&mut |p| {
                frozen += 1;
                assert!(
                    grads.of(p).is_none(),
                    "{name}: a frozen critic parameter got a gradient"
                );
            });
            assert!(frozen > 0);
            model.actor.visit(&mut |p| {
                assert!(
                    grads.of(p).is_some(),
                    "{name}: an actor parameter got no gradient"
                );
            });
        }
        check_module(
            &name,
            &mut model,
            |m, g, v| spec.loss(&m.actor, &m.critic, g, v),
            &inputs,
        );
    }
}

// Planted errors these checks caught (tried locally, not committed):
// * the tanh Jacobian term's gradient dropped (log(c(1 − y²) + 1e-6) detached in
//   `TanhGaussian::sample`, the forward unchanged): "SAC actor loss (CLEANRL squash)" failed
//   with relative error 8.1e-2, and every other actor case here and in BPQL / AD-SAC with
//   3.6e-3 … 5.7e-2;
// * ã detached before the critics in `actor_loss` (no gradient through Q): 4.2e-3 … 1.3e-1
//   (8e-4 before the critics' output was scaled up, see `ActorCase::new`);
// * the critics not frozen in `actor_loss`: the finite differences (critics fixed) still
//   agree, as they must, but "a frozen critic parameter got a gradient" fails, and so does
//   `frozen_critic_is_not_part_of_the_actor_gradient`.
#[test]
fn sac_actor_loss() {
    for (log_std, tag) in [
        (LogStd::CLEANRL, "CLEANRL squash"),
        (LogStd::BPQL, "BPQL clamp"),
    ] {
        ActorCase::new(
            &format!("SAC actor loss ({tag})"),
            3,
            3,
            true,
            log_std,
            false,
            false,
            9100,
        )
        .check();
        ActorCase::new(
            &format!("SAC actor loss ({tag}), weighted"),
            3,
            3,
            true,
            log_std,
            true,
            false,
            9101,
        )
        .check();
    }
    ActorCase::new(
        "SAC actor loss (BPQL clamp, one dim clamped at hi)",
        3,
        3,
        true,
        LogStd::BPQL,
        false,
        true,
        9102,
    )
    .check();
}

#[test]
fn frozen_critic_is_not_part_of_the_actor_gradient() {
    // negative control: with the critics' parameters moved too, the finite differences see
    // Q change and the (critic-free) analytic gradient must miss it by far
    let ActorCase {
        model,
        spec,
        inputs,
        ..
    } = ActorCase::new(
        "SAC actor loss",
        3,
        3,
        true,
        LogStd::CLEANRL,
        false,
        false,
        9100,
    );
    let ActorVsCritic { actor, critic } = model;
    let mut both = ActorAndCritic { actor, critic };
    let err = module_grad_report(
        &mut both,
        |m, g, v| spec.loss(&m.actor, &m.critic, g, v),
        &inputs,
        11,
    );
    assert!(
        err > 1e-3,
        "moving the frozen critic went unnoticed (error {err:e})"
    );
}

#[test]
fn bpql_actor_loss() {
    // the actor on the augmented view x (state 3 + Δ = 2 actions of 2 = 7), the frozen
    // β-critic on the true state s (3): separate inputs, both checked element by element
    for (log_std, tag) in [
        (LogStd::BPQL, "BPQL clamp"),
        (LogStd::CLEANRL, "CLEANRL squash"),
    ] {
        ActorCase::new(
            &format!("BPQL actor loss ({tag})"),
            7,
            3,
            false,
            log_std,
            false,
            false,
            9200,
        )
        .check();
    }
    ActorCase::new(
        "BPQL actor loss (BPQL clamp, one dim clamped at hi)",
        7,
        3,
        false,
        LogStd::BPQL,
        false,
        true,
        9201,
    )
    .check();
}

#[test]
fn ad_sac_main_actor_loss() {
    // the main actor on x (state 3 + Δ = 2 actions = 7), the frozen auxiliary critics on
    // the paired auxiliary view x^τ (state 3 + Δτ = 1 action = 5)
    ActorCase::new(
        "AD-SAC main actor loss",
        7,
        5,
        false,
        LogStd::CLEANRL,
        false,
        false,
        9300,
    )
    .check();
    // and the auxiliary actor: x^τ for both
    ActorCase::new(
        "AD-SAC auxiliary actor loss",
        5,
        5,
        true,
        LogStd::CLEANRL,
        false,
        false,
        9301,
    )
    .check();
}

// ------------------------------------------------------------------ temperature, target

#[test]
fn temperature_loss_wrt_log_alpha() {
    // log α is a parameter, as in `Temperature::step`; log π a constant there, an input here
    let mut r = rng(9400);
    for (log_alpha, target) in [(0.2f64.ln(), -2.0), (0.7, -1.0), (-3.0, -6.0)] {
        let mut la = Param::new(Tensor::scalar(log_alpha));
        let lp = uniform(&mut r, &[BATCH, 1], -4.0, 1.0);
        check_module(
            "temperature loss",
            &mut la,
            |p, g, v| {
                let la = g.param(p);
                temperature_loss(g, la, v[0], target)
            },
            &[lp],
        );
    }
}

#[test]
fn bellman_target_as_a_function() {
    let mut r = rng(9500);
    let rewards = uniform(&mut r, &[BATCH, 1], -1.0, 1.0);
    let dones = Tensor::from_f64([BATCH, 1], &[0.0, 1.0, 0.0, 0.0]);
    // γ^n per row (n-step windows of different lengths)
    let discounts = Tensor::from_f64([BATCH, 1], &[0.99, 0.99, 0.9801, 0.970299]);
    let next = uniform(&mut r, &[BATCH, 1], -2.0, 2.0);
    check_grad(
        "bellman_target",
        |g, v| bellman_target(g, v[0], v[1], v[2], v[3]),
        &[rewards, dones, discounts, next],
    );
}

// ------------------------------------------------------------------ TD loss

/// `td_loss` w.r.t. the Q-network's parameters, the inputs, targets (and weights), at a
/// point whose TD errors are the given `deltas` (up to rounding).
fn td_case(name: &str, dueling: bool, loss: TdLoss, weighted: bool, seed: u64) {
    let mut r = rng(seed);
    const B: usize = 6;
    let mut q = QNetwork::<f64>::new(4, 3, &[6, 5], dueling, &mut r);
    let actions = [0, 2, 1, 2, 0, 1];
    let x = first(name, &mut r, |r| {
        let x = uniform(r, &[B, 4], -1.0, 1.0);
        (relu_margin(&q.trunk, &x) >= RELU_MARGIN).then_some(x)
    });
    assert!(
        relu_margin(&q.trunk, &x) >= RELU_MARGIN,
        "{name}: near a ReLU kink"
    );
    // |δ| on both sides of Huber's 1
    let deltas = [0.4, -0.8, 1.5, -2.2, 0.9, -1.3];
    let q_a: Vec<f64> = {
        let mut g = Graph::inference();
        let xv = g.constant(x.clone());
        let qv = q.forward(&mut g, xv);
        let qa = g.gather_last(qv, &actions);
        g.data(qa).to_vec()
    };
    let y = Tensor::from_fn([B, 1], |i| q_a[i] - deltas[i]);
    let mut inputs = vec![x, y];
    if weighted {
        inputs.push(uniform(&mut r, &[B, 1], 0.5, 1.5));
    }
    {
        let mut g = Graph::inference();
        let (xv, yv) = (g.constant(inputs[0].clone()), g.constant(inputs[1].clone()));
        let (_, td, _) = td_loss(&mut g, &q, xv, &actions, yv, loss, None);
        let td = g.data(td);
        assert!(
            td.iter().all(|d| (d.abs() - 1.0).abs() >= GAP_MARGIN),
            "{name}: a TD error near Huber's |δ| = 1: {td:?}"
        );
        assert!(td.iter().any(|d| d.abs() < 1.0) && td.iter().any(|d| d.abs() > 1.0));
    }
    check_module(
        name,
        &mut q,
        |m, g, v| {
            let w = weighted.then(|| v[2]);
            td_loss(g, m, v[0], &actions, v[1], loss, w).0
        },
        &inputs,
    );
}

#[test]
fn dqn_td_loss() {
    let mut seed = 9600;
    for dueling in [false, true] {
        for loss in [TdLoss::Huber, TdLoss::Mse, TdLoss::MseAllOutputs] {
            for weighted in [false, true] {
                let name = format!(
                    "TD loss ({loss:?}, {}, {})",
                    if dueling { "dueling" } else { "plain" },
                    if weighted { "weighted" } else { "unweighted" }
                );
                td_case(&name, dueling, loss, weighted, seed);
                seed += 1;
            }
        }
    }
}

// ------------------------------------------------------------------ DIDA's L1 loss

// Planted errors (tried locally in rl/src/algorithms/dida.rs, not committed): a mean instead of
// the sum ("0.465 != Σ|π − label| = 5.579") and a squared instead of an absolute error
// ("3.397 != 5.579") fail the value check; the finite differences alone would pass both.
#[test]
fn dida_l1_loss() {
    // L = Σ_b Σ_j |π_θ(x_b)_j − label_bj| with π_θ DIDA's MLP (ReLU hidden, linear output),
    // at labels every |π − label| of which is at least `GAP_MARGIN` from the kink of |·|,
    // on both sides of it
    const B: usize = 6;
    const D: usize = 7;
    let name = "DIDA L1 loss";
    let mut r = rng(9900);
    let mut net: Mlp<f64> = MlpConfig::new(&[D, 6, 5, ACTIONS])
        .hidden(Activation::Relu)
        .build(&mut r);
    let x = first(name, &mut r, |r| {
        let x = uniform(r, &[B, D], -1.0, 1.0);
        (relu_margin(&net, &x) >= RELU_MARGIN).then_some(x)
    });
    assert!(
        relu_margin(&net, &x) >= RELU_MARGIN,
        "{name}: near a ReLU kink"
    );
    let out = {
        let mut g = Graph::inference();
        let xv = g.constant(x.clone());
        let o = net.forward(&mut g, xv);
        g.value(o).to_tensor()
    };
    let delta = away_from_zero(&mut r, &[B, ACTIONS], GAP_MARGIN, 1.0);
    assert!(delta.data().iter().any(|&d| d > 0.0) && delta.data().iter().any(|&d| d < 0.0));
    let labels = Tensor::from_fn([B, ACTIONS], |k| out.data()[k] - delta.data()[k]);
    // the value: a sum over the batch and the action dims, not a mean
    let value = {
        let mut g = Graph::inference();
        let (xv, yv) = (g.constant(x.clone()), g.constant(labels.clone()));
        let l = l1_loss(&mut g, &net, xv, yv);
        g.item(l)
    };
    let want: f64 = delta.data().iter().map(|d| d.abs()).sum();
    assert!(
        (value - want).abs() < 1e-12 * want,
        "{name}: {value} != Σ|π − label| = {want}"
    );
    check_module(
        name,
        &mut net,
        |m, g, v| l1_loss(g, m, v[0], v[1]),
        &[x, labels],
    );
}
