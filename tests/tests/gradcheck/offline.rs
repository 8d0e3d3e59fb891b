//! The offline learners' losses (algorithms.md §15) in f64: BC's regression, CQL's critic
//! loss with its conservative penalty (the log-sum-exp over 3n out-of-data samples per state
//! with their importance corrections), and IQL's expectile value loss, critic loss and
//! advantage-weighted actor loss. Test points stay away from every ReLU kink, and IQL's
//! residuals u from 0 (where the expectile weight switches).

use autograd::{Graph, Tensor};
use delayrl_tests::{check_module, module_grad_report, rng, uniform};
use nn::{Activation, Init, Mlp, MlpConfig};
use rl::algorithms::bc::bc_loss;
use rl::algorithms::cql::cql_critic_loss;
use rl::algorithms::iql::{IqlPolicy, awr_loss, expectile_loss, iql_critic_loss};
use rl::common::sac::TwinCritic;

use crate::losses::{RELU_MARGIN, critic_margins, first, relu_margin};

const B: usize = 4;
const S: usize = 3;
const ACTIONS: usize = 2;
const HIDDEN: [usize; 2] = [5, 4];
const SCALE: [f64; ACTIONS] = [2.0, 2.0];
const BIAS: [f64; ACTIONS] = [0.0, 1.0];
/// n samples of each kind per state: 3n rows per state.
const N: usize = 2;

/// Each row of `x` `[B, d]` repeated `k` times.
fn repeat_rows(x: &Tensor<f64>, k: usize) -> Tensor<f64> {
    let d = x.dims()[1];
    let mut v = Vec::new();
    for row in x.data().chunks_exact(d) {
        for _ in 0..k {
            v.extend_from_slice(row);
        }
    }
    Tensor::from_vec([x.dims()[0] * k, d], v)
}

#[test]
fn cql_critic_loss_with_its_penalty() {
    let mut r = rng(15_001);
    let mut critic = TwinCritic::<f64>::new(S, ACTIONS, &HIDDEN, Init::TorchDefault, &mut r);
    let (x, a, a_ood) = first("CQL critic loss", &mut r, |r| {
        let x = uniform(r, &[B, S], -1.0, 1.0);
        let a = uniform(r, &[B, ACTIONS], -1.0, 1.0);
        let a_ood = uniform(r, &[B * 3 * N, ACTIONS], -1.0, 1.0);
        let ok = critic_margins(&critic, &x, &a).0 >= RELU_MARGIN
            && critic_margins(&critic, &repeat_rows(&x, 3 * N), &a_ood).0 >= RELU_MARGIN;
        ok.then_some((x, a, a_ood))
    });
    let y = uniform(&mut r, &[B, 1], -1.0, 1.0);
    let corrections = uniform(&mut r, &[B * 3 * N, 1], -2.0, 0.5);
    let x_rep = repeat_rows(&x, 3 * N);
    // T ≠ 1 and α_cql ≠ 1, so a dropped temperature or weight shows
    check_module(
        "CQL critic loss",
        &mut critic,
        |m, g, v| cql_critic_loss(g, m, v[0], v[1], v[2], v[3], v[4], v[5], 3 * N, 2.5, 0.7).0,
        &[x, a, y, x_rep, a_ood, corrections],
    );
}

/// The penalty is what its formula says at one state, computed by hand from the critics.
#[test]
fn cql_penalty_matches_the_formula() {
    let mut r = rng(15_002);
    let critic = TwinCritic::<f64>::new(S, ACTIONS, &HIDDEN, Init::TorchDefault, &mut r);
    let x = uniform(&mut r, &[B, S], -1.0, 1.0);
    let a = uniform(&mut r, &[B, ACTIONS], -1.0, 1.0);
    let y = uniform(&mut r, &[B, 1], -1.0, 1.0);
    let a_ood = uniform(&mut r, &[B * 3 * N, ACTIONS], -1.0, 1.0);
    let corr = uniform(&mut r, &[B * 3 * N, 1], -2.0, 0.5);
    let x_rep = repeat_rows(&x, 3 * N);
    let temp = 0.7;
    let q = |xs: &Tensor<f64>, acts: &Tensor<f64>| -> (Vec<f64>, Vec<f64>) {
        let mut g = Graph::inference();
        let (xv, av) = (g.constant(xs.clone()), g.constant(acts.clone()));
        let (q1, q2) = critic.both(&mut g, xv, av);
        (g.data(q1).to_vec(), g.data(q2).to_vec())
    };
    let (q1, q2) = q(&x, &a);
    let (o1, o2) = q(&x_rep, &a_ood);
    let mut want = 0.0;
    for (qd, o) in [(&q1, &o1), (&q2, &o2)] {
        let mut p = 0.0;
        for b in 0..B {
            let k = 3 * N;
            let terms: Vec<f64> = (0..k)
                .map(|j| (o[b * k + j] - corr.data()[b * k + j]) / temp)
                .collect();
            let m = terms.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let lse = m + terms.iter().map(|t| (t - m).exp()).sum::<f64>().ln();
            p += temp * lse - qd[b];
        }
        want += p / B as f64;
    }
    let mut g = Graph::inference();
    let vars: Vec<_> = [&x, &a, &y, &x_rep, &a_ood, &corr]
        .iter()
        .map(|t| g.constant((*t).clone()))
        .collect();
    let (_, _, mean_penalty) = cql_critic_loss(
        &mut g,
        &critic,
        vars[0],
        vars[1],
        vars[2],
        vars[3],
        vars[4],
        vars[5],
        3 * N,
        1.0,
        temp,
    );
    let got = g.item(mean_penalty) * 2.0;
    assert!(
        (got - want).abs() < 1e-12,
        "CQL penalty: {got} from the loss, {want} by hand"
    );
}

#[test]
fn bc_loss_gradient() {
    let mut r = rng(15_003);
    let sizes = [S, HIDDEN[0], HIDDEN[1], ACTIONS];
    let mut actor: Mlp<f64> = MlpConfig::new(&sizes)
        .hidden(Activation::Relu)
        .output(Activation::Tanh)
        .build(&mut r);
    let x = first("BC loss", &mut r, |r| {
        let x = uniform(r, &[B, S], -1.0, 1.0);
        (relu_margin(&actor, &x) >= RELU_MARGIN).then_some(x)
    });
    let a = uniform(&mut r, &[B, ACTIONS], -1.0, 3.0);
    check_module(
        "BC loss",
        &mut actor,
        |m, g, v| bc_loss(g, m, &SCALE, &BIAS, v[0], v[1]),
        &[x, a],
    );
}

#[test]
fn iql_expectile_value_loss() {
    let mut r = rng(15_004);
    let mut value: Mlp<f64> = MlpConfig::new(&[S, HIDDEN[0], HIDDEN[1], 1]).build(&mut r);
    let (x, q) = first("IQL value loss", &mut r, |r| {
        let x = uniform(r, &[B, S], -1.0, 1.0);
        let q = uniform(r, &[B, 1], -1.0, 1.0);
        let mut g = Graph::inference();
        let xv = g.constant(x.clone());
        let v = value.forward(&mut g, xv);
        // residuals on both sides of 0 (both expectile weights), none near it
        let u: Vec<f64> = g.data(v).iter().zip(q.data()).map(|(v, q)| q - v).collect();
        let ok = relu_margin(&value, &x) >= RELU_MARGIN
            && u.iter().all(|u| u.abs() > 0.05)
            && u.iter().any(|&u| u < 0.0)
            && u.iter().any(|&u| u > 0.0);
        ok.then_some((x, q))
    });
    check_module(
        "IQL expectile loss",
        &mut value,
        |m, g, v| expectile_loss(g, m, v[0], v[1], 0.7).0,
        &[x, q],
    );
}

#[test]
fn iql_critic_and_awr_losses() {
    let mut r = rng(15_005);
    let mut critic = TwinCritic::<f64>::new(S, ACTIONS, &HIDDEN, Init::TorchDefault, &mut r);
    let (x, a) = first("IQL critic loss", &mut r, |r| {
        let x = uniform(r, &[B, S], -1.0, 1.0);
        let a = uniform(r, &[B, ACTIONS], -1.0, 1.0);
        (critic_margins(&critic, &x, &a).0 >= RELU_MARGIN).then_some((x, a))
    });
    let y = uniform(&mut r, &[B, 1], -1.0, 1.0);
    check_module(
        "IQL critic loss",
        &mut critic,
        |m, g, v| iql_critic_loss(g, m, v[0], v[1], v[2]).0,
        &[x.clone(), a.clone(), y],
    );
    let mut policy = IqlPolicy::<f64>::new(S, &HIDDEN, ACTIONS, &mut r);
    policy
        .log_std
        .value
        .data_mut()
        .copy_from_slice(&[-0.3, 0.4]);
    assert!(
        relu_margin(&policy.mean, &x) >= RELU_MARGIN,
        "IQL AWR loss: the policy's trunk is near a ReLU kink at this point"
    );
    let w = uniform(&mut r, &[B, 1], 0.1, 3.0);
    let a_data = uniform(&mut r, &[B, ACTIONS], -1.5, 2.5);
    check_module(
        "IQL AWR loss",
        &mut policy,
        |m, g, v| awr_loss(g, m, &SCALE, &BIAS, v[0], v[1], v[2]),
        &[x, a_data, w],
    );
}

/// A planted error — the advantage weights dropped from the actor loss — is caught: the
/// checker compares against finite differences of the *correct* loss.
#[test]
fn a_planted_wrong_awr_gradient_fails() {
    let mut r = rng(15_006);
    let mut policy = IqlPolicy::<f64>::new(S, &HIDDEN, ACTIONS, &mut r);
    let x = uniform(&mut r, &[B, S], -1.0, 1.0);
    let a_data = uniform(&mut r, &[B, ACTIONS], -1.5, 2.5);
    let w = uniform(&mut r, &[B, 1], 0.1, 3.0);
    let err = module_grad_report(
        &mut policy,
        |m, g, v| {
            // forward: the right loss; backward: the weights detached into a constant 1
            let right = awr_loss(g, m, &SCALE, &BIAS, v[0], v[1], v[2]);
            let ones = g.constant(Tensor::full([B, 1], 1.0));
            let wrong = awr_loss(g, m, &SCALE, &BIAS, v[0], v[1], ones);
            let d = g.sub(right, wrong);
            let d = g.detach(d);
            g.add(wrong, d)
        },
        &[x, a_data, w],
        11,
    );
    assert!(
        err > 1e-3,
        "the planted wrong gradient passed (error {err:.3e})"
    );
}

/// DT-CORL v2's joint objective (belief loss + critic loss on the belief's state + the
/// BC-constrained actor loss). The critics are frozen inside the actor term — a deliberate
/// stop-gradient — so the objective is checked in two parts: the whole of it over the
/// belief's and the actor's parameters (critics held fixed), and L_Q over the critics'.
#[test]
fn dtcorl_v2_joint_loss() {
    use nn::heads::{LogStd, TanhGaussian};
    use rl::algorithms::dtcorl::v2_loss;
    use rl::belief::{BeliefConfig, BeliefKind, Forecaster, Windows};
    use rl::common::sac::GaussianActor;

    #[derive(Clone, Debug)]
    struct BeliefAndActor<T: autograd::Float = f64> {
        belief: Forecaster<T>,
        actor: GaussianActor<T>,
    }
    nn::impl_module!(BeliefAndActor<T> { belief, actor });

    const DELAY: usize = 3;
    let mut r = rng(15_007);
    let cfg = BeliefConfig {
        kind: BeliefKind::Transformer,
        delay: DELAY,
        state_dim: S,
        action_dim: ACTIONS,
        ae_hidden: 5,
        latent: 4,
        d_model: 8,
        layers: 1,
        heads: 2,
        d_ff: 6,
        dropout: 0.0,
        dynamics_hidden: vec![6],
    };
    let mut nets = BeliefAndActor {
        belief: Forecaster::<f64>::new(&cfg, &mut r),
        actor: GaussianActor::new(S, &HIDDEN, ACTIONS, Init::TorchDefault, &mut r),
    };
    let mut critic = TwinCritic::<f64>::new(S, ACTIONS, &HIDDEN, Init::TorchDefault, &mut r);
    let head = TanhGaussian::new(&[-2.0, -1.0], &[2.0, 3.0], LogStd::CLEANRL);
    let w = Windows {
        s0: uniform(&mut r, &[B, S], -1.0, 1.0),
        prev: uniform(&mut r, &[B, S], -1.0, 1.0),
        actions: uniform(&mut r, &[B, DELAY, ACTIONS], -1.0, 1.0),
        targets: uniform(&mut r, &[B, DELAY, S], -1.0, 1.0),
        mask: Tensor::from_fn([B, DELAY, S], |_| 1.0),
        lengths: vec![DELAY; B],
    };
    let a_t = uniform(&mut r, &[B, ACTIONS], -1.5, 2.5);
    let y = uniform(&mut r, &[B, 1], -1.0, 1.0);
    let eps = uniform(&mut r, &[B, ACTIONS], -1.0, 1.0);
    let to_input = (vec![1.3, 0.7, 1.1], vec![0.2, -0.1, 0.05]);
    // the nets a check holds fixed are borrowed for every graph's lifetime: leaked copies
    let fixed_critic: &'static TwinCritic<f64> = Box::leak(Box::new(critic.clone()));
    let fixed_nets: &'static BeliefAndActor = Box::leak(Box::new(nets.clone()));
    let head: &'static TanhGaussian = Box::leak(Box::new(head));
    let w: &'static Windows<f64> = Box::leak(Box::new(w));
    // 1. everything, over the belief's and the actor's parameters
    let err = module_grad_report(
        &mut nets,
        |m, g, v| {
            v2_loss(
                g,
                &m.belief,
                fixed_critic,
                &m.actor,
                head,
                w,
                (&to_input.0, &to_input.1),
                v[0],
                v[1],
                eps.clone(),
                0.3,
                1.7,
                1.0,
                None,
            )
            .0
        },
        &[a_t.clone(), y.clone()],
        11,
    );
    assert!(
        err <= delayrl_tests::TOLERANCE,
        "v2 objective over belief and actor: {err:.3e}"
    );
    // 2. L_Q over the critics' parameters (the belief and actor fixed)
    let err = module_grad_report(
        &mut critic,
        |m, g, v| {
            v2_loss(
                g,
                &fixed_nets.belief,
                m,
                &fixed_nets.actor,
                head,
                w,
                (&to_input.0, &to_input.1),
                v[0],
                v[1],
                eps.clone(),
                0.3,
                1.7,
                1.0,
                None,
            )
            .2
        },
        &[a_t, y],
        11,
    );
    assert!(err <= delayrl_tests::TOLERANCE, "v2 critic loss: {err:.3e}");
}
