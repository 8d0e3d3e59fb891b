//! SUNRISE's ensemble losses (`rl::common::ensemble`, algorithms.md §5–6) in f64: the masked,
//! weighted critic loss of N twin critics, the masked actor and temperature losses of N
//! actors, and the masked TD loss of N Q-networks. The per-member weights W `[N, B, 1]` (the
//! bootstrap mask times the backup weight over the member's normaliser) are an input here, with
//! masked-out entries exactly 0, so the checks cover the masking as well as the weighting.
//! Test points are kept away from every kink as in `losses.rs`, member by member.

use autograd::{Graph, Param, Tensor, Var};
use delayrl_tests::{check_module, rng, uniform};
use nn::heads::{LogStd, TanhGaussian};
use nn::{EnsembleMlp, Init, Module, impl_module};
use rand::RngExt;
use rand::rngs::Xoshiro256PlusPlus;
use rl::common::ensemble::{
    EnsembleGaussianActor, EnsembleQNetwork, EnsembleTwinCritic, ensemble_actor_loss,
    ensemble_critic_loss, ensemble_td_loss, ensemble_temperature_loss,
};
use rl::common::q::TdLoss;

use crate::losses::{
    GAP_MARGIN, RELU_MARGIN, TIE_MARGIN, actor_point, critic_margins, first, relu_margin,
};

const N: usize = 3;
const B: usize = 4;
const ACTIONS: usize = 2;
const LOW: [f64; ACTIONS] = [-2.0, -1.0];
const HIGH: [f64; ACTIONS] = [2.0, 3.0];
const HIDDEN: [usize; 2] = [5, 4];

/// W `[N, B, 1]` = m_bi w_b / Σ_b m_bi with a seeded mask that leaves each member at least
/// one sample and masks out at least one entry.
fn member_weights(r: &mut Xoshiro256PlusPlus) -> Tensor<f64> {
    loop {
        let m: Vec<f64> = (0..N * B)
            .map(|_| if r.random_bool(0.6) { 1.0 } else { 0.0 })
            .collect();
        let counts: Vec<f64> = (0..N).map(|i| m[i * B..(i + 1) * B].iter().sum()).collect();
        if counts.contains(&0.0) || !m.contains(&0.0) {
            continue;
        }
        let w: Vec<f64> = (0..B).map(|_| r.random_range(0.5..1.0)).collect();
        return Tensor::from_fn([N, B, 1], |k| m[k] * w[k % B] / counts[k / B]);
    }
}

fn slice(t: &Tensor<f64>, i: usize) -> Tensor<f64> {
    let d = t.dims();
    let per = d[1] * d[2];
    Tensor::from_vec([d[1], d[2]], t.data()[i * per..(i + 1) * per].to_vec())
}

/// Multiplies the last layer of `mlp` by `k` (a trained critic's scale, see `losses.rs`).
fn scale_output(mlp: &mut EnsembleMlp<f64>, k: f64) {
    let last = mlp.layers.last_mut().unwrap();
    last.visit_mut(&mut |p| p.value.data_mut().iter_mut().for_each(|v| *v *= k));
}

#[test]
fn ensemble_critic_loss_masked_and_weighted() {
    let mut r = rng(9800);
    let mut critic =
        EnsembleTwinCritic::<f64>::new(N, 3, ACTIONS, &HIDDEN, Init::TorchDefault, &mut r);
    let away = |x: &Tensor<f64>, a: &Tensor<f64>| {
        (0..N).all(|i| critic_margins(&critic.member(i), x, a).0 >= RELU_MARGIN)
    };
    let (x, a) = first("SUNRISE critic loss", &mut r, |r| {
        let x = uniform(r, &[B, 3], -1.0, 1.0);
        let a = uniform(r, &[B, ACTIONS], -1.0, 1.0);
        away(&x, &a).then_some((x, a))
    });
    assert!(away(&x, &a), "SUNRISE critic loss: near a ReLU kink");
    let y = uniform(&mut r, &[N, B, 1], -1.0, 1.0);
    let w = member_weights(&mut r);
    check_module(
        "SUNRISE critic loss",
        &mut critic,
        |m, g, v| ensemble_critic_loss(g, m, v[0], v[1], v[2], v[3]).0,
        &[x, a, y, w],
    );
}

/// The actors with the critics they do not own (only the actors move in the check).
struct ActorsVsCritics {
    actor: EnsembleGaussianActor<f64>,
    critic: EnsembleTwinCritic<f64>,
}
impl_module!(f64: ActorsVsCritics { actor });

#[test]
fn ensemble_actor_loss_masked() {
    for (shared, seed) in [(true, 9810), (false, 9811)] {
        let name = if shared {
            "SUNRISE-SAC actor loss"
        } else {
            "SUNRISE-BPQL actor loss (critics on s)"
        };
        let mut r = rng(seed);
        let head = TanhGaussian::new(&LOW, &HIGH, LogStd::BPQL);
        let actor =
            EnsembleGaussianActor::<f64>::new(N, 3, &HIDDEN, ACTIONS, Init::TorchDefault, &mut r);
        let c_dim = if shared { 3 } else { 4 };
        let mut critic =
            EnsembleTwinCritic::<f64>::new(N, c_dim, ACTIONS, &HIDDEN, Init::TorchDefault, &mut r);
        scale_output(&mut critic.q1, 10.0);
        scale_output(&mut critic.q2, 10.0);
        let away = |x: &Tensor<f64>, c: &Tensor<f64>, eps: &Tensor<f64>| {
            (0..N).all(|i| {
                let (a, relu_a, clamp) = actor_point(&actor.member(i), &head, x, &slice(eps, i));
                let (relu_c, gap) = critic_margins(&critic.member(i), c, &a);
                relu_a.min(relu_c) >= RELU_MARGIN && gap >= TIE_MARGIN && clamp >= GAP_MARGIN
            })
        };
        let (x, c, eps) = first(name, &mut r, |r| {
            let x = uniform(r, &[B, 3], -1.0, 1.0);
            let c = if shared {
                x.clone()
            } else {
                uniform(r, &[B, c_dim], -1.0, 1.0)
            };
            let eps = uniform(r, &[N, B, ACTIONS], -1.5, 1.5);
            away(&x, &c, &eps).then_some((x, c, eps))
        });
        assert!(away(&x, &c, &eps), "{name}: near a kink");
        let alpha = Tensor::from_vec([N, 1, 1], vec![0.3, 0.05, 1.2]);
        let w = member_weights(&mut r);
        let mut model = ActorsVsCritics { actor, critic };
        let mut inputs = vec![x, w];
        if !shared {
            inputs.push(c);
        }
        check_module(
            name,
            &mut model,
            |m, g, v: &[Var]| {
                let c = if shared { v[0] } else { v[2] };
                let al = g.constant(alpha.clone());
                ensemble_actor_loss(
                    g,
                    &m.actor,
                    &m.critic,
                    &head,
                    v[0],
                    c,
                    eps.clone(),
                    al,
                    v[1],
                )
                .0
            },
            &inputs,
        );
    }
}

#[test]
fn ensemble_temperature_loss_wrt_every_log_alpha() {
    let mut r = rng(9820);
    let mut log_alpha = Param::new(Tensor::from_vec([N, 1, 1], vec![0.2f64.ln(), 0.7, -3.0]));
    let log_prob = uniform(&mut r, &[N, B, 1], -4.0, 1.0);
    let w = member_weights(&mut r);
    check_module(
        "SUNRISE temperature loss",
        &mut log_alpha,
        |p, g, v| {
            let la = g.param(p);
            ensemble_temperature_loss(g, la, v[0], -2.0, v[1])
        },
        &[log_prob, w],
    );
}

#[test]
fn ensemble_td_loss_masked() {
    let mut seed = 9830;
    for dueling in [false, true] {
        for loss in [TdLoss::Huber, TdLoss::Mse, TdLoss::MseAllOutputs] {
            seed += 1;
            let name = format!("SUNRISE-DQN TD loss (dueling {dueling}, {loss:?})");
            let mut r = rng(seed);
            let mut q = EnsembleQNetwork::<f64>::new(N, 4, 3, &[6, 5], dueling, &mut r);
            let actions = [0, 2, 1, 2];
            let x = first(&name, &mut r, |r| {
                let x = uniform(r, &[B, 4], -1.0, 1.0);
                (0..N)
                    .all(|i| relu_margin(&q.member(i).trunk, &x) >= RELU_MARGIN)
                    .then_some(x)
            });
            // targets with |δ| on both sides of Huber's 1 and away from it
            let q_a: Vec<f64> = {
                let mut g = Graph::inference();
                let xv = g.constant(x.clone());
                let qv = q.forward(&mut g, xv);
                let idx: Vec<usize> = (0..N).flat_map(|_| actions).collect();
                let qa = g.gather_last(qv, &idx);
                g.data(qa).to_vec()
            };
            let deltas = [0.4, -0.8, 1.5, -2.2];
            let y = Tensor::from_fn([N, B, 1], |k| {
                q_a[k] - deltas[k % B] * (1.0 + 0.1 * (k / B) as f64)
            });
            let w = member_weights(&mut r);
            check_module(
                &name,
                &mut q,
                |m, g, v| ensemble_td_loss(g, m, v[0], &actions, v[1], loss, v[2]).0,
                &[x, y, w],
            );
        }
    }
}
