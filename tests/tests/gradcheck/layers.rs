//! Module-level gradient checks of every `nn` layer: parameters by random directions,
//! inputs element by element (see `delayrl_tests::module_grad_report`).

use autograd::Tensor;
use delayrl_tests::{check_module, module_grad_report, rng, uniform};
use nn::heads::{self, LogStd, TanhGaussian};
use nn::{
    Activation, AttentionMask, BlockConfig, EncoderBlock, EnsembleMlp, GruCell, Init, LayerNorm,
    Linear, Mlp, MlpConfig, Module, MultiHeadAttention,
};
use rand::RngExt;

#[test]
fn linear_and_mlp() {
    let mut r = rng(5000);
    let mut lin = Linear::<f64>::new(4, 3, true, Init::TorchDefault, &mut r);
    let x = uniform(&mut r, &[5, 4], -1.0, 1.0);
    check_module(
        "Linear",
        &mut lin,
        |m, g, v| m.forward(g, v[0]),
        std::slice::from_ref(&x),
    );
    let mut nobias = Linear::<f64>::new(4, 2, false, Init::XavierUniform, &mut r);
    check_module(
        "Linear without bias",
        &mut nobias,
        |m, g, v| m.forward(g, v[0]),
        std::slice::from_ref(&x),
    );
    for (act, ln) in [
        (Activation::Tanh, false),
        (Activation::Gelu, true),
        (Activation::Elu(1.0), false),
    ] {
        let mut mlp: Mlp<f64> = MlpConfig::new(&[4, 6, 5, 2])
            .hidden(act)
            .layer_norm(ln)
            .build(&mut r);
        check_module(
            &format!("Mlp({act:?}, layer_norm={ln})"),
            &mut mlp,
            |m, g, v| m.forward(g, v[0]),
            std::slice::from_ref(&x),
        );
    }
}

#[test]
fn layer_norm_module() {
    let mut r = rng(5100);
    let mut ln = LayerNorm::<f64>::new(6);
    // move γ, β off their initial 1 / 0 so the check sees general values
    ln.gamma.value = uniform(&mut r, &[6], 0.5, 1.5);
    ln.beta.value = uniform(&mut r, &[6], -0.5, 0.5);
    let x = uniform(&mut r, &[2, 3, 6], -2.0, 2.0);
    check_module("LayerNorm", &mut ln, |m, g, v| m.forward(g, v[0]), &[x]);
}

#[test]
fn attention_with_causal_and_padding_masks() {
    let mut r = rng(5200);
    let (b, t, d, h) = (2, 4, 6, 2);
    let mut mha = MultiHeadAttention::<f64>::new(d, h, Init::TorchDefault, &mut r);
    let x = uniform(&mut r, &[b, t, d], -1.0, 1.0);
    check_module(
        "self-attention, no mask",
        &mut mha,
        |m, g, v| m.forward(g, v[0], AttentionMask::none()),
        std::slice::from_ref(&x),
    );
    check_module(
        "self-attention, causal",
        &mut mha,
        |m, g, v| m.forward(g, v[0], AttentionMask::causal()),
        std::slice::from_ref(&x),
    );
    let pad: Vec<bool> = vec![false, false, true, true, false, false, false, true];
    let both = AttentionMask {
        causal: true,
        key_padding: Some(&pad),
    };
    check_module(
        "self-attention, causal + key padding",
        &mut mha,
        |m, g, v| m.forward(g, v[0], both),
        std::slice::from_ref(&x),
    );
    let mem = uniform(&mut r, &[b, 3, d], -1.0, 1.0);
    let pad2 = vec![false, true, false, false, false, true];
    let kp = AttentionMask {
        causal: false,
        key_padding: Some(&pad2),
    };
    check_module(
        "cross-attention, key padding",
        &mut mha,
        |m, g, v| m.cross(g, v[0], v[1], kp),
        &[x, mem],
    );
}

#[test]
fn encoder_block() {
    let mut r = rng(5300);
    let cfg = BlockConfig {
        dropout: 0.0,
        ..BlockConfig::new(8, 2, 12)
    };
    let mut block = EncoderBlock::<f64>::new(&cfg, &mut r);
    let x = uniform(&mut r, &[2, 3, 8], -1.0, 1.0);
    check_module(
        "pre-LN encoder block (causal)",
        &mut block,
        |m, g, v| m.forward(g, v[0], AttentionMask::causal(), None),
        std::slice::from_ref(&x),
    );
    let post = BlockConfig {
        norm_first: false,
        activation: Activation::Relu,
        ..cfg
    };
    let mut block = EncoderBlock::<f64>::new(&post, &mut r);
    check_module(
        "post-LN encoder block (ReLU, no mask)",
        &mut block,
        |m, g, v| m.forward(g, v[0], AttentionMask::none(), None),
        &[x],
    );
}

#[test]
fn gru_cell() {
    let mut r = rng(5400);
    let mut gru = GruCell::<f64>::new(3, 4, &mut r);
    let x = uniform(&mut r, &[2, 3], -1.0, 1.0);
    let h = uniform(&mut r, &[2, 4], -1.0, 1.0);
    check_module(
        "GRU cell",
        &mut gru,
        |m, g, v| m.forward(g, v[0], v[1]),
        &[x.clone(), h],
    );
    // two steps unrolled: gradients through the recurrence
    check_module(
        "GRU cell, 2 steps",
        &mut gru,
        |m, g, v| {
            let h0 = g.constant(Tensor::zeros([2, 4]));
            let h1 = m.forward(g, v[0], h0);
            m.forward(g, v[0], h1)
        },
        &[x],
    );
}

#[test]
fn tanh_gaussian_and_categorical_heads() {
    let mut r = rng(5500);
    let eps = Tensor::from_fn([3, 2], |_| r.random_range(-1.5..1.5));
    for log_std in [LogStd::CLEANRL, LogStd::BPQL] {
        let head = TanhGaussian::new(&[-2.0, -1.0], &[2.0, 3.0], log_std);
        let mut actor: Mlp<f64> = MlpConfig::new(&[3, 5, 4])
            .hidden(Activation::Tanh)
            .build(&mut r);
        let obs = uniform(&mut r, &[3, 3], -1.0, 1.0);
        let e = eps.clone();
        check_module(
            &format!("tanh-Gaussian actor log-prob ({log_std:?})"),
            &mut actor,
            |m, g, v| {
                let out = m.forward(g, v[0]);
                let mean = g.narrow_last(out, 0, 2);
                let raw = g.narrow_last(out, 2, 2);
                let (a, lp) = head.sample(g, mean, raw, e.clone());
                let sa = g.sum_last(a);
                g.concat_last(&[sa, lp])
            },
            &[obs],
        );
    }
    let mut lin = Linear::<f64>::new(3, 4, true, Init::TorchDefault, &mut r);
    let obs = uniform(&mut r, &[5, 3], -1.0, 1.0);
    check_module(
        "categorical log-prob and entropy",
        &mut lin,
        |m, g, v| {
            let logits = m.forward(g, v[0]);
            let lp = heads::categorical_log_prob(g, logits, &[0, 3, 1, 2, 3]);
            let h = heads::categorical_entropy(g, logits);
            g.concat_last(&[lp, h])
        },
        std::slice::from_ref(&obs),
    );
    check_module(
        "diagonal Gaussian log-prob and entropy",
        &mut lin,
        |m, g, v| {
            let out = m.forward(g, v[0]);
            let mean = g.narrow_last(out, 0, 2);
            let log_std = g.narrow_last(out, 2, 2);
            let x = g.constant(Tensor::from_fn([5, 2], |k| 0.3 * k as f64 - 1.0));
            let lp = heads::gaussian_log_prob(g, mean, log_std, x);
            let h = heads::gaussian_entropy(g, log_std);
            g.concat_last(&[lp, h])
        },
        &[obs],
    );
}

#[test]
fn ensemble_call() {
    let mut r = rng(5600);
    let mut ens: EnsembleMlp<f64> = EnsembleMlp::new(
        3,
        &MlpConfig::new(&[4, 5, 2]).hidden(Activation::Tanh),
        &mut r,
    );
    let shared = uniform(&mut r, &[6, 4], -1.0, 1.0);
    check_module(
        "ensemble, shared input",
        &mut ens,
        |m, g, v| m.forward(g, v[0]),
        &[shared],
    );
    let per_member = uniform(&mut r, &[3, 6, 4], -1.0, 1.0);
    check_module(
        "ensemble, per-member input",
        &mut ens,
        |m, g, v| m.forward(g, v[0]),
        &[per_member],
    );
}

#[test]
fn module_harness_detects_a_wrong_parameter_gradient() {
    // detach inside the forward hides the weight's second use from backward
    let mut r = rng(5700);
    let mut lin = Linear::<f64>::new(3, 3, false, Init::TorchDefault, &mut r);
    let x = uniform(&mut r, &[2, 3], -1.0, 1.0);
    let err = module_grad_report(
        &mut lin,
        |m, g, v| {
            let y = m.forward(g, v[0]);
            let w = g.param(&m.weight);
            let wd = g.detach(w);
            g.matmul(y, wd)
        },
        &[x],
        3,
    );
    assert!(
        err > 1e-2,
        "the module harness missed a wrong gradient (error {err:e})"
    );
    let _ = lin.num_params();
}
