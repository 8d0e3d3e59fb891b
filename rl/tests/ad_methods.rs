//! AD-DQN's and AD-SAC's targets (algorithms.md §12.2, §12.3) on constructed batches, against
//! independent computations; their losses (`td_loss`, `critic_loss`) are checked in the
//! gradient-check suite.
//!
//! The targets are not returned, so they are observed through what an update reports: the
//! loss in `metrics` and the |Q − y| that `learn` returns, on one-sample batches whose
//! Q(x, a) the test computes beforehand. The target networks differ from the online ones, and
//! each usual way of getting a target wrong gives, at one batch at least, a loss far from the
//! right one (asserted), so the checks can tell them apart.
//!
//! Planted errors (tried locally in rl/src/algorithms, one at a time, not committed), all
//! caught, with the first failing assertion:
//! * AD-DQN, main side: argmax from the online Q^Δ (double-DQN style) or from Q̄^τ (the
//!   auxiliary target): "main loss 4.969 != (Q^Δ − y^Δ)² = 10.50";
//! * AD-DQN, auxiliary side: argmax from Q̄^Δ: "auxiliary loss 13.73 != 7.261";
//! * AD-DQN: the (1 − d) mask dropped: "auxiliary loss 0.585 != 1.063" on a terminal batch;
//! * AD-SAC: the temperatures swapped (28.97 vs 40.39), a^τ on both sides (30.24), the online
//!   critics in the target (0.116), max for min (6.645), the (1 − d) mask dropped (14.19 vs
//!   0.0253 on a terminal batch).

use autograd::Tensor;
use envs::Space;
use nn::heads::{LogStd, TanhGaussian, standard_normal};
use nn::{Activation, Init, Linear, Mlp, Module};
use rand::rngs::Xoshiro256PlusPlus;
use rand::{RngExt, SeedableRng};
use rl::algorithms::ad_dqn::{AdDqn, AdDqnConfig};
use rl::algorithms::ad_sac::{AdSac, AdSacConfig};
use rl::common::q::{QNetwork, TdLoss};
use rl::common::sac::{GaussianActor, TwinCritic};
use rl::learner::{Clock, OffPolicyLearner, UpdateContext};
use rl::replay::{Batch, ViewLayout};
use rl::trainer::EnvDims;

const STATE: usize = 3;
/// Δ = Δo + Δa = 3, Δτ = 1.
const DELAY: usize = 3;
const AUX_DELAY: usize = 1;
const HIDDEN: [usize; 2] = [16, 8];

fn metric(m: &[(&'static str, f64)], key: &str) -> Option<f64> {
    m.iter().find(|(k, _)| *k == key).map(|&(_, v)| v)
}

fn uniform(r: &mut Xoshiro256PlusPlus, n: usize, lo: f32, hi: f32) -> Vec<f32> {
    (0..n).map(|_| r.random_range(lo..hi)).collect()
}

fn row(v: &[f32]) -> Tensor {
    Tensor::from_vec([1, v.len()], v.to_vec())
}

/// A one-sample batch: (x, x^τ, a, r, x', x^τ', d, γ^n).
struct Sample {
    view: Vec<f32>,
    aux_view: Vec<f32>,
    action: Vec<f32>,
    reward: f32,
    next_view: Vec<f32>,
    next_aux_view: Vec<f32>,
    done: bool,
    discount: f32,
}

impl Sample {
    fn batch(&self) -> Batch {
        Batch {
            slots: vec![0],
            actions: row(&self.action),
            rewards: row(&[self.reward]),
            dones: row(&[f32::from(u8::from(self.done))]),
            discounts: row(&[self.discount]),
            weights: None,
            view: Some(row(&self.view)),
            next_view: Some(row(&self.next_view)),
            state: None,
            next_state: None,
            aux_view: Some(row(&self.aux_view)),
            next_aux_view: Some(row(&self.next_aux_view)),
            delays: None,
            next_delays: None,
            masks: None,
            features: None,
            next_features: None,
            unseen_states: None,
            unseen_counts: None,
        }
    }
    fn bootstrap(&self) -> f32 {
        self.discount * (1.0 - f32::from(u8::from(self.done)))
    }
}

/// |a − b| small against the values' size.
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-5 * a.abs().max(b.abs()).max(1.0)
}

/// |a − b| large against the tolerance of `close`: an alternative the test can tell apart.
fn apart(a: f64, b: f64) -> bool {
    (a - b).abs() >= 1e-3 * a.abs().max(b.abs()).max(1.0)
}

// ------------------------------------------------------------------ AD-DQN

const N: usize = 3;

fn ad_dqn() -> AdDqn {
    let dims = EnvDims {
        view_dim: STATE + DELAY * N,
        state_dim: STATE,
        space: Space::Discrete(N),
        name: "test".into(),
        layout: ViewLayout::Constant {
            obs_delay: 1,
            action_delay: DELAY - 1,
        },
    };
    let cfg = AdDqnConfig {
        aux_delay: AUX_DELAY,
        hidden: HIDDEN.to_vec(),
        loss: TdLoss::Mse,
        batch_size: 1,
        max_grad_norm: 0.0,
        ..AdDqnConfig::default()
    };
    let mut agent = AdDqn::for_env(&dims, cfg, 3).unwrap();
    // targets that differ from the online networks
    let mut r = Xoshiro256PlusPlus::seed_from_u64(4);
    agent.target_aux_q = QNetwork::new(STATE + AUX_DELAY * N, N, &HIDDEN, false, &mut r);
    agent.target_q = QNetwork::new(STATE + DELAY * N, N, &HIDDEN, false, &mut r);
    // with values as large as trained ones
    scale_output(&mut agent.target_aux_q.trunk, 10.0);
    scale_output(&mut agent.target_q.trunk, 10.0);
    agent
}

fn argmax(q: &[f32]) -> usize {
    (0..q.len()).fold(0, |b, i| if q[i] > q[b] { i } else { b })
}

/// What the AD-DQN test expects of one batch, computed before the update.
struct DqnExpect {
    /// Q^τ(x^τ, a) − y^τ and Q^Δ(x, a) − y^Δ.
    aux_td: f32,
    main_td: f32,
    /// Wrong targets for the main side: the auxiliary one (max Q̄^τ), the online Q^Δ's
    /// argmax, the online Q^τ's values.
    wrong_main: Vec<f32>,
    /// Wrong targets for the auxiliary side: the online Q^τ's max, Q̄^Δ's argmax.
    wrong_aux: Vec<f32>,
}

fn dqn_expect(agent: &AdDqn, s: &Sample) -> DqnExpect {
    let a = s.action[0] as usize;
    let next_aux_bar = agent.target_aux_q.q_values(&row(&s.next_aux_view));
    let next_aux_online = agent.aux_q.q_values(&row(&s.next_aux_view));
    let next_bar = agent.target_q.q_values(&row(&s.next_view));
    let next_online = agent.q.q_values(&row(&s.next_view));
    let y = |v: f32| s.reward + s.bootstrap() * v;
    // y^τ = r + γ(1 − d) max_a' Q̄^τ(x^τ', a')
    let y_tau = y(next_aux_bar[argmax(&next_aux_bar)]);
    // y^Δ = r + γ(1 − d) Q̄^τ(x^τ', argmax_a' Q̄^Δ(x', a'))
    let y_delta = y(next_aux_bar[argmax(&next_bar)]);
    let q_aux = agent.aux_q.q_values(&row(&s.aux_view))[a];
    let q_main = agent.q.q_values(&row(&s.view))[a];
    DqnExpect {
        aux_td: q_aux - y_tau,
        main_td: q_main - y_delta,
        wrong_main: vec![
            q_main - y_tau,
            q_main - y(next_aux_bar[argmax(&next_online)]),
            q_main - y(next_aux_online[argmax(&next_bar)]),
            q_main - y(next_bar[argmax(&next_bar)]),
        ],
        wrong_aux: vec![
            q_aux - y(next_aux_online[argmax(&next_aux_online)]),
            q_aux - y_delta,
        ],
    }
}

fn dqn_sample(r: &mut Xoshiro256PlusPlus, done: bool) -> Sample {
    // inputs wide enough for the greedy actions to vary
    Sample {
        view: uniform(r, STATE + DELAY * N, -3.0, 3.0),
        aux_view: uniform(r, STATE + AUX_DELAY * N, -3.0, 3.0),
        action: vec![r.random_range(0..N) as f32],
        reward: r.random_range(-1.0..1.0),
        next_view: uniform(r, STATE + DELAY * N, -3.0, 3.0),
        next_aux_view: uniform(r, STATE + AUX_DELAY * N, -3.0, 3.0),
        done,
        discount: 0.99,
    }
}

/// Marks the wrong TD errors a right one `right` is told apart from (by the squared loss).
fn tell_apart(right: f32, wrong: &[f32], told: &mut [bool]) {
    for (t, &w) in told.iter_mut().zip(wrong) {
        *t |= apart(f64::from(right * right), f64::from(w * w));
    }
}

#[test]
fn ad_dqn_targets_follow_the_coin() {
    let mut r = Xoshiro256PlusPlus::seed_from_u64(10);
    let (mut told_main, mut told_aux) = (vec![false; 4], vec![false; 2]);
    for k in 0..8 {
        let s = dqn_sample(&mut r, k % 4 == 3);
        let batch = s.batch();
        let (mut aux_seen, mut main_seen) = (0, 0);
        for seed in 0..64 {
            if aux_seen >= 2 && main_seen >= 2 {
                break;
            }
            let mut agent = ad_dqn();
            let e = dqn_expect(&agent, &s);
            if !s.done {
                tell_apart(e.main_td, &e.wrong_main, &mut told_main);
                tell_apart(e.aux_td, &e.wrong_aux, &mut told_aux);
            }
            // the coin is the update's first draw
            let mut coin = Xoshiro256PlusPlus::seed_from_u64(seed);
            let td = agent.learn(&batch, &mut coin);
            let m = agent.metrics(Clock::default());
            let done = s.done;
            match (metric(&m, "aux_loss"), metric(&m, "loss")) {
                (Some(loss), None) => {
                    aux_seen += 1;
                    assert!(
                        close(loss, f64::from(e.aux_td.powi(2))),
                        "batch {k} (done={done}): auxiliary loss {loss} != (Q^τ − y^τ)² = {}",
                        e.aux_td.powi(2)
                    );
                    assert!(close(td[0], f64::from(e.aux_td.abs())), "batch {k}");
                }
                (None, Some(loss)) => {
                    main_seen += 1;
                    assert!(
                        close(loss, f64::from(e.main_td.powi(2))),
                        "batch {k} (done={done}): main loss {loss} != (Q^Δ − y^Δ)² = {}",
                        e.main_td.powi(2)
                    );
                    assert!(close(td[0], f64::from(e.main_td.abs())), "batch {k}");
                }
                other => panic!("one of aux_loss / loss per update, got {other:?}"),
            }
        }
        assert!(
            aux_seen >= 2 && main_seen >= 2,
            "the coin never fell both ways"
        );
    }
    // every wrong target was far from the right one at some batch
    assert!(
        told_main.iter().chain(&told_aux).all(|&t| t),
        "{told_main:?} {told_aux:?}"
    );
}

// ------------------------------------------------------------------ AD-SAC

const A: usize = 2;
const LOW: [f64; A] = [-2.0, -1.0];
const HIGH: [f64; A] = [2.0, 3.0];

fn scale_output(m: &mut Mlp, k: f32) {
    m.layers
        .last_mut()
        .unwrap()
        .visit_mut(&mut |p| p.value.data_mut().iter_mut().for_each(|v| *v *= k));
}

fn ad_sac(shift: f32) -> AdSac {
    let dims = EnvDims {
        view_dim: STATE + DELAY * A,
        state_dim: STATE,
        space: Space::Box {
            low: LOW.to_vec(),
            high: HIGH.to_vec(),
        },
        name: "test".into(),
        layout: ViewLayout::Constant {
            obs_delay: 1,
            action_delay: DELAY - 1,
        },
    };
    let cfg = AdSacConfig {
        aux_delay: AUX_DELAY,
        hidden: HIDDEN.to_vec(),
        batch_size: 1,
        policy_frequency: 2,
        ..AdSacConfig::default()
    };
    let mut agent = AdSac::for_env(&dims, cfg, 5).unwrap();
    let mut r = Xoshiro256PlusPlus::seed_from_u64(6);
    // target critics unlike the online ones, with values as large as a trained critic's, and
    // two different temperatures
    let mut target = TwinCritic::new(
        STATE + AUX_DELAY * A,
        A,
        &HIDDEN,
        Init::TorchDefault,
        &mut r,
    );
    scale_output(&mut target.q1, 10.0);
    scale_output(&mut target.q2, 10.0);
    // Q̄_2 is about 4 below Q̄_1 at these points: `shift` moves it so that either side of
    // the min can be the smaller
    let out = target.q2.layers.last_mut().unwrap();
    out.bias.as_mut().unwrap().value.data_mut()[0] += shift;
    agent.target_aux_critic = target;
    agent.aux_temperature.log_alpha.value = Tensor::scalar(0.3f32.ln());
    agent.temperature.log_alpha.value = Tensor::scalar(0.05f32.ln());
    agent
}

/// x W + b in f64 from f32 parameters.
fn linear(l: &Linear, x: &[f64]) -> Vec<f64> {
    let (d_in, d_out) = (l.d_in(), l.d_out());
    assert_eq!(x.len(), d_in);
    let w = l.weight.value.data();
    (0..d_out)
        .map(|j| {
            let b = l
                .bias
                .as_ref()
                .map_or(0.0, |b| f64::from(b.value.data()[j]));
            b + (0..d_in)
                .map(|i| x[i] * f64::from(w[i * d_out + j]))
                .sum::<f64>()
        })
        .collect()
}

fn mlp(m: &Mlp, x: &[f64]) -> Vec<f64> {
    let mut h = x.to_vec();
    for (i, l) in m.layers.iter().enumerate() {
        h = linear(l, &h);
        match if i + 1 < m.layers.len() {
            m.hidden
        } else {
            m.output
        } {
            Activation::Identity => {}
            Activation::Relu => h.iter_mut().for_each(|v| *v = v.max(0.0)),
            other => panic!("no {other:?}"),
        }
    }
    h
}

/// ã = c tanh(μ + σε) + b and log π(ã|x) (algorithms.md §0.4).
fn sample(actor: &GaussianActor, head: &TanhGaussian, x: &[f64], eps: &[f32]) -> (Vec<f64>, f64) {
    let h = mlp(&actor.trunk, x);
    let (mu, raw) = (linear(&actor.mean, &h), linear(&actor.log_std, &h));
    let mut a = Vec::new();
    let mut log_prob = 0.0;
    for j in 0..A {
        let log_std = match head.log_std {
            LogStd::Squash { lo, hi } => lo + 0.5 * (hi - lo) * (raw[j].tanh() + 1.0),
            LogStd::Clamp { lo, hi } => raw[j].clamp(lo, hi),
        };
        let e = f64::from(eps[j]);
        let y = (mu[j] + log_std.exp() * e).tanh();
        log_prob += -0.5 * e * e
            - log_std
            - 0.5 * (2.0 * std::f64::consts::PI).ln()
            - (head.scale[j] * (1.0 - y * y) + 1e-6).ln();
        a.push(head.scale[j] * y + head.bias[j]);
    }
    (a, log_prob)
}

fn q(net: &Mlp, x: &[f64], a: &[f64]) -> f64 {
    mlp(net, &[x, a].concat())[0]
}

fn f64s(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| f64::from(x)).collect()
}

/// The critic loss Σ_j (Q^τ_j(x^τ, a) − y)² the AD-SAC test expects, and wrong variants.
fn sac_expect(
    agent: &AdSac,
    s: &Sample,
    eps_tau: &[f32],
    eps_delta: &[f32],
) -> (f64, f64, Vec<f64>) {
    let (next_aux, next) = (f64s(&s.next_aux_view), f64s(&s.next_view));
    let (alpha_tau, alpha) = (
        f64::from(agent.aux_temperature.alpha()),
        f64::from(agent.temperature.alpha()),
    );
    // a^τ ~ π^τ(·|x^τ'), a^Δ ~ π^Δ(·|x'), the noise in this order
    let (a_tau, lp_tau) = sample(&agent.aux_actor, &agent.head, &next_aux, eps_tau);
    let (a_delta, lp_delta) = sample(&agent.actor, &agent.head, &next, eps_delta);
    let bar = &agent.target_aux_critic;
    let on = &agent.aux_critic;
    let soft1 = q(&bar.q1, &next_aux, &a_tau) - alpha_tau * lp_tau;
    let soft2 = q(&bar.q2, &next_aux, &a_delta) - alpha * lp_delta;
    let boot = f64::from(s.bootstrap());
    let y = |v: f64| f64::from(s.reward) + boot * v;
    let x_aux = f64s(&s.aux_view);
    let a = f64s(&s.action);
    let (q1, q2) = (q(&on.q1, &x_aux, &a), q(&on.q2, &x_aux, &a));
    let loss = |y: f64| (q1 - y).powi(2) + (q2 - y).powi(2);
    let right = y(soft1.min(soft2));
    let wrong = vec![
        // the temperatures swapped
        y((q(&bar.q1, &next_aux, &a_tau) - alpha * lp_tau)
            .min(q(&bar.q2, &next_aux, &a_delta) - alpha_tau * lp_delta)),
        // the auxiliary policy on both sides (plain SAC on x^τ)
        y(soft1.min(q(&bar.q2, &next_aux, &a_tau) - alpha_tau * lp_tau)),
        // the main policy on both sides
        y((q(&bar.q1, &next_aux, &a_delta) - alpha * lp_delta).min(soft2)),
        // the policies crossed over the critics
        y((q(&bar.q1, &next_aux, &a_delta) - alpha * lp_delta)
            .min(q(&bar.q2, &next_aux, &a_tau) - alpha_tau * lp_tau)),
        // the online critics
        y((q(&on.q1, &next_aux, &a_tau) - alpha_tau * lp_tau)
            .min(q(&on.q2, &next_aux, &a_delta) - alpha * lp_delta)),
        // max for min
        y(soft1.max(soft2)),
        // no entropy terms
        y(q(&bar.q1, &next_aux, &a_tau).min(q(&bar.q2, &next_aux, &a_delta))),
    ];
    (
        loss(right),
        (q1 - right).abs(),
        wrong.into_iter().map(loss).collect(),
    )
}

#[test]
fn ad_sac_critic_target_mixes_the_two_policies() {
    let mut r = Xoshiro256PlusPlus::seed_from_u64(20);
    let mut told = [false; 7];
    for trial in 0..12 {
        let s = Sample {
            view: uniform(&mut r, STATE + DELAY * A, -3.0, 3.0),
            aux_view: uniform(&mut r, STATE + AUX_DELAY * A, -3.0, 3.0),
            action: (0..A)
                .map(|j| r.random_range(LOW[j] as f32..HIGH[j] as f32))
                .collect(),
            reward: r.random_range(-1.0..1.0),
            next_view: uniform(&mut r, STATE + DELAY * A, -3.0, 3.0),
            next_aux_view: uniform(&mut r, STATE + AUX_DELAY * A, -3.0, 3.0),
            // a 3-step sample: the target discounts by the batch's γ^n
            done: trial % 4 == 3,
            discount: 0.99f32.powi(3),
        };
        let mut agent = ad_sac(if trial % 2 == 0 { 0.0 } else { 8.0 });
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(100 + trial);
        let mut noise = rng.clone();
        let eps_tau: Tensor = standard_normal([1, A], &mut noise);
        let eps_delta: Tensor = standard_normal([1, A], &mut noise);
        let (want, want_td, wrong) = sac_expect(&agent, &s, eps_tau.data(), eps_delta.data());
        if !s.done {
            for (t, &w) in told.iter_mut().zip(&wrong) {
                *t |= apart(want, w);
            }
        }
        // update 1 with policy_frequency 2: a critic step only
        let ctx = UpdateContext {
            clock: Clock::default(),
            update: 1,
        };
        let td = agent.learn(&s.batch(), ctx, &mut rng);
        let m = agent.metrics(Clock::default());
        assert!(metric(&m, "actor_loss").is_none() && metric(&m, "aux_actor_loss").is_none());
        let got = metric(&m, "critic_loss").unwrap();
        assert!(
            close(got, want),
            "trial {trial} (done={}): critic loss {got} != {want}; wrong targets give {wrong:?}",
            s.done
        );
        assert!(
            close(td[0], want_td),
            "trial {trial}: |Q1 − y| {} != {want_td}",
            td[0]
        );
    }
    // every wrong target was far from the right one at some batch
    assert!(told.iter().all(|&t| t), "{told:?}");
}
