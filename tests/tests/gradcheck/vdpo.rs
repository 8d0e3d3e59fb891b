//! VDPO's losses in f64 (algorithms.md §13): the closed-form Gaussian KL against the KL
//! computed independently by quadrature, its gradients by finite differences, the belief
//! head's masked MSE through the transformer, and the KL loss through the policy head alone
//! (the trunk frozen: its parameters get no gradient).

use autograd::{Graph, Tensor};
use delayrl_tests::{check_grad, check_module, rng, uniform};
use nn::Module;
use nn::heads::LogStd;
use rl::algorithms::vdpo::{DelayedModelConfig, DelayedTransformer, belief_loss, kl_loss};
use rl::common::sac::gaussian_kl;

use crate::losses::RELU_MARGIN;

/// KL(N(μ₁,σ₁) ‖ N(μ₂,σ₂)) = ∫ p log(p/q) by the trapezoid rule on ±12σ₁.
fn kl_by_quadrature(m1: f64, s1: f64, m2: f64, s2: f64) -> f64 {
    let n = 200_000;
    let (lo, hi) = (m1 - 12.0 * s1, m1 + 12.0 * s1);
    let h = (hi - lo) / n as f64;
    let logpdf = |x: f64, m: f64, s: f64| {
        -0.5 * ((x - m) / s).powi(2) - s.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln()
    };
    (0..=n)
        .map(|i| {
            let x = lo + i as f64 * h;
            let lp = logpdf(x, m1, s1);
            let w = if i == 0 || i == n { 0.5 } else { 1.0 };
            w * lp.exp() * (lp - logpdf(x, m2, s2))
        })
        .sum::<f64>()
        * h
}

#[test]
fn gaussian_kl_matches_quadrature_and_its_gradients_check() {
    let cases = [
        (0.3, -0.2, -0.5, 0.4),
        (1.5, 0.7, 1.2, -1.1),
        (-2.0, -1.5, 0.0, 0.0),
    ];
    for (m1, ls1, m2, ls2) in cases {
        let mut g = Graph::<f64>::inference();
        let v: Vec<_> = [m1, ls1, m2, ls2]
            .iter()
            .map(|&x| g.constant(Tensor::from_f64([1], &[x])))
            .collect();
        let kl = gaussian_kl(&mut g, v[0], v[1], v[2], v[3]);
        let got = g.data(kl)[0];
        let want = kl_by_quadrature(m1, f64::exp(ls1), m2, f64::exp(ls2));
        assert!(
            (got - want).abs() < 1e-8 * want.max(1.0),
            "KL {got} vs quadrature {want}"
        );
    }
    let mut r = rng(9700);
    let inputs: Vec<Tensor<f64>> = (0..4)
        .map(|_| uniform(&mut r, &[3, 2], -1.5, 1.5))
        .collect();
    check_grad(
        "Gaussian KL (closed form)",
        |g, v| gaussian_kl(g, v[0], v[1], v[2], v[3]),
        &inputs,
    );
}

const S: usize = 3;
const A: usize = 2;
const DELAY: usize = 4;
const B: usize = 2;

fn small() -> DelayedModelConfig {
    DelayedModelConfig {
        d_model: 8,
        layers: 2,
        heads: 2,
        d_ff: 6,
        dropout: 0.0,
        policy_hidden: vec![5],
        ..DelayedModelConfig::default()
    }
}

/// Masks of the valid positions: the second sample has 2 of its 4 actions in flight.
fn masks(width: usize, flat: bool) -> Tensor<f64> {
    let dims: Vec<usize> = if flat {
        vec![B * DELAY, width]
    } else {
        vec![B, DELAY, width]
    };
    Tensor::from_fn(dims, |k| {
        let pos = k / width;
        if pos >= DELAY && pos % DELAY >= 2 {
            0.0
        } else {
            1.0
        }
    })
}

/// min |pre-activation| of the policy head's ReLU trunk at the trunk outputs.
fn policy_margin(m: &DelayedTransformer<f64>, obs: &Tensor<f64>, actions: &Tensor<f64>) -> f64 {
    let mut g = Graph::inference();
    let (o, a) = (g.constant(obs.clone()), g.constant(actions.clone()));
    let h = m.trunk(&mut g, o, a, None);
    let mut x = g.reshape(h, [B * DELAY, 8]);
    let mut worst = f64::INFINITY;
    for l in &m.policy_head.trunk.layers {
        let pre = l.forward(&mut g, x);
        worst = g.data(pre).iter().fold(worst, |w, v| w.min(v.abs()));
        x = g.relu(pre);
    }
    worst
}

#[test]
fn vdpo_belief_loss_through_the_transformer() {
    let mut r = rng(9710);
    let obs = uniform(&mut r, &[B, S], -1.0, 1.0);
    let actions = uniform(&mut r, &[B, DELAY, A], -1.0, 1.0);
    let unseen = uniform(&mut r, &[B, DELAY, S], -1.0, 1.0);
    let mask = masks(S, false);
    let mut model: DelayedTransformer<f64> =
        DelayedTransformer::new(&small(), DELAY, S, A, &mut rng(9711));
    check_module(
        "VDPO belief loss (masked MSE of the belief head)",
        &mut model,
        |m, g, v| belief_loss(g, m, v[0], v[1], &unseen, &mask, None),
        &[obs, actions],
    );
}

#[test]
fn vdpo_kl_loss_moves_the_policy_head_only() {
    for seed in 0..200u64 {
        let mut r = rng(9720 + seed);
        let obs = uniform(&mut r, &[B, S], -1.0, 1.0);
        let actions = uniform(&mut r, &[B, DELAY, A], -1.0, 1.0);
        let ref_mean = uniform(&mut r, &[B * DELAY, A], -1.0, 1.0);
        let ref_log_std = uniform(&mut r, &[B * DELAY, A], -1.5, 0.5);
        let mask = masks(A, true);
        let mut model: DelayedTransformer<f64> =
            DelayedTransformer::new(&small(), DELAY, S, A, &mut rng(9820 + seed));
        if policy_margin(&model, &obs, &actions) < RELU_MARGIN {
            continue;
        }
        // the trunk gets no gradient: every parameter outside the policy head is zero
        {
            let mut g = Graph::new();
            let (o, a) = (g.constant(obs.clone()), g.constant(actions.clone()));
            let l = kl_loss(
                &mut g,
                &model,
                LogStd::CLEANRL,
                o,
                a,
                &ref_mean,
                &ref_log_std,
                &mask,
            );
            let grads = g.backward(l);
            let mut trunk_grads = 0;
            model.trunk.visit(&mut |p| {
                if let Some(gp) = grads.of(p) {
                    assert!(
                        gp.data().iter().all(|&x| x == 0.0),
                        "a trunk parameter got a KL gradient"
                    );
                }
                trunk_grads += 1;
            });
            assert!(trunk_grads > 0);
        }
        // the policy head's gradients by finite differences (the head alone is moved)
        struct Head<'m> {
            model: &'m mut DelayedTransformer<f64>,
        }
        impl Module<f64> for Head<'_> {
            fn visit<'s>(&'s self, f: &mut dyn FnMut(&'s autograd::Param<f64>)) {
                self.model.policy_head.visit(f)
            }
            fn visit_mut(&mut self, f: &mut dyn FnMut(&mut autograd::Param<f64>)) {
                self.model.policy_head.visit_mut(f)
            }
            fn visit_named<'s>(
                &'s self,
                p: &str,
                f: &mut dyn FnMut(&str, &'s autograd::Param<f64>),
            ) {
                self.model.policy_head.visit_named(p, f)
            }
        }
        let mut head = Head { model: &mut model };
        check_module(
            "VDPO KL loss (policy head, trunk frozen)",
            &mut head,
            |m, g, _| {
                let (o, a) = (g.constant(obs.clone()), g.constant(actions.clone()));
                kl_loss(
                    g,
                    m.model,
                    LogStd::CLEANRL,
                    o,
                    a,
                    &ref_mean,
                    &ref_log_std,
                    &mask,
                )
            },
            &[],
        );
        return;
    }
    panic!("no test point away from the ReLU kinks in 200 draws");
}
