//! Composites the RL code is built from: an MLP regression, softmax cross-entropy, SAC's
//! tanh-squashed Gaussian log-probability, and causal scaled dot-product attention.

use autograd::{Graph, Tensor, Var};
use delayrl_tests::{check_grad, rng, uniform};

/// x -> relu(x W0 + b0) -> tanh(· W1 + b1) -> · W2 + b2, MSE against y.
fn mlp_mse(g: &mut Graph<'_, f64>, v: &[Var], y: &Tensor<f64>) -> Var {
    let h0 = g.linear(v[0], v[1], Some(v[2]));
    let h0 = g.relu(h0);
    let h1 = g.linear(h0, v[3], Some(v[4]));
    let h1 = g.tanh(h1);
    let out = g.linear(h1, v[5], Some(v[6]));
    let t = g.constant(y.clone());
    g.mse(out, t)
}

#[test]
fn three_layer_mlp_mse() {
    let mut r = rng(2000);
    let sizes = [3, 5, 4, 2];
    let batch = 4;
    let mut inputs = vec![uniform(&mut r, &[batch, sizes[0]], -1.0, 1.0)];
    for w in sizes.windows(2) {
        inputs.push(uniform(&mut r, &[w[0], w[1]], -0.8, 0.8));
        inputs.push(uniform(&mut r, &[w[1]], -0.3, 0.3));
    }
    let y = uniform(&mut r, &[batch, sizes[3]], -1.0, 1.0);
    // relu kinks: make sure no hidden pre-activation sits within 1e-3 of zero at this point
    {
        let mut g = Graph::inference();
        let v: Vec<Var> = inputs.iter().map(|t| g.constant(t.clone())).collect();
        let h0 = g.linear(v[0], v[1], Some(v[2]));
        assert!(
            g.data(h0).iter().all(|z| z.abs() > 1e-3),
            "test point too close to a relu kink"
        );
    }
    check_grad("3-layer MLP + MSE", |g, v| mlp_mse(g, v, &y), &inputs);
}

#[test]
fn softmax_cross_entropy() {
    let mut r = rng(2100);
    for (batch, classes) in [(4, 3), (1, 5), (6, 2)] {
        let logits = uniform(&mut r, &[batch, classes], -3.0, 3.0);
        let labels: Vec<usize> = (0..batch).map(|i| (i * 7 + 1) % classes).collect();
        check_grad(
            "softmax cross-entropy",
            |g, v| {
                let lp = g.log_softmax_last(v[0]);
                let picked = g.gather_last(lp, &labels);
                let m = g.mean(picked);
                g.neg(m)
            },
            &[logits],
        );
    }
}

/// SAC's tanh-Gaussian policy log-probability (algorithms.md §0.4, CleanRL parameterisation):
/// log_std = lo + ½(hi − lo)(tanh(raw) + 1); u = μ + σε; a = tanh(u)·scale + bias;
/// log π(a) = Σ_j [−½ε_j² − log σ_j − ½ log 2π − log(scale(1 − tanh² u_j) + 1e-6)].
fn tanh_gaussian_log_prob(
    g: &mut Graph<'_, f64>,
    mean: Var,
    raw_log_std: Var,
    eps: &Tensor<f64>,
) -> Var {
    let (lo, hi, scale) = (-5.0, 2.0, 2.0);
    let t = g.tanh(raw_log_std);
    let log_std = g.affine(t, 0.5 * (hi - lo), lo + 0.5 * (hi - lo));
    let std = g.exp(log_std);
    let e = g.constant(eps.clone());
    let noise = g.mul(std, e);
    let u = g.add(mean, noise);
    let z = g.sub(u, mean);
    let z = g.div(z, std);
    let z2 = g.square(z);
    let gauss = g.affine(z2, -0.5, -0.5 * (2.0 * std::f64::consts::PI).ln());
    let gauss = g.sub(gauss, log_std);
    let a = g.tanh(u);
    let a2 = g.square(a);
    let jac = g.affine(a2, -scale, scale + 1e-6);
    let log_jac = g.log(jac);
    let lp = g.sub(gauss, log_jac);
    g.sum_last(lp)
}

#[test]
fn tanh_squashed_gaussian_log_prob() {
    let mut r = rng(2200);
    for (batch, act) in [(3, 2), (1, 6), (5, 1)] {
        let mean = uniform(&mut r, &[batch, act], -1.0, 1.0);
        let raw = uniform(&mut r, &[batch, act], -1.0, 1.0);
        let eps = uniform(&mut r, &[batch, act], -1.5, 1.5);
        check_grad(
            "tanh-Gaussian log-prob",
            |g, v| tanh_gaussian_log_prob(g, v[0], v[1], &eps),
            &[mean, raw],
        );
    }
}

/// The additive causal mask `[T, T]`: 0 on and below the diagonal, −inf above.
fn causal_mask(t: usize) -> Tensor<f64> {
    Tensor::from_fn([t, t], |k| {
        if k % t > k / t {
            f64::NEG_INFINITY
        } else {
            0.0
        }
    })
}

/// softmax(Q Kᵀ/√d + mask) V, Q, K, V: [B·H, T, d].
fn attention(g: &mut Graph<'_, f64>, q: Var, k: Var, v: Var) -> Var {
    let (t, d) = (g.shape(q).dim(1), g.shape(q).dim(2));
    let scores = g.matmul_nt(q, k);
    let scores = g.mul_scalar(scores, 1.0 / (d as f64).sqrt());
    let mask = g.constant(causal_mask(t));
    let scores = g.add(scores, mask);
    let p = g.softmax_last(scores);
    g.matmul(p, v)
}

#[test]
fn causal_scaled_dot_product_attention() {
    let mut r = rng(2300);
    for (bh, t, d) in [(2, 3, 4), (1, 5, 2), (3, 1, 3)] {
        let q = uniform(&mut r, &[bh, t, d], -1.0, 1.0);
        let k = uniform(&mut r, &[bh, t, d], -1.0, 1.0);
        let v = uniform(&mut r, &[bh, t, d], -1.0, 1.0);
        check_grad(
            "causal attention",
            |g, x| attention(g, x[0], x[1], x[2]),
            &[q, k, v],
        );
    }
}

#[test]
fn multi_head_self_attention_block() {
    // x [B, T, D] -> projections -> split heads -> causal attention -> merge -> output proj
    let mut r = rng(2400);
    let (b, t, dm, heads) = (2, 3, 4, 2);
    let mut inputs = vec![uniform(&mut r, &[b, t, dm], -1.0, 1.0)];
    for _ in 0..4 {
        inputs.push(uniform(&mut r, &[dm, dm], -0.7, 0.7));
    }
    check_grad(
        "multi-head causal self-attention",
        |g, v| {
            let q = g.linear(v[0], v[1], None);
            let k = g.linear(v[0], v[2], None);
            let val = g.linear(v[0], v[3], None);
            let (q, k, val) = (
                g.split_heads(q, heads),
                g.split_heads(k, heads),
                g.split_heads(val, heads),
            );
            let o = attention(g, q, k, val);
            let o = g.merge_heads(o, heads);
            g.linear(o, v[4], None)
        },
        &inputs,
    );
}
