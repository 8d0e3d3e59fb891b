//! Optimisers against closed forms derived in the tests, and save/load.

use std::path::PathBuf;

use autograd::{Grads, Graph, Param, Tensor};
use nn::optim::{Adam, AdamConfig, LrSchedule, Optimizer, RmsProp, RmsPropConfig, Sgd, SgdConfig};
use nn::{Mlp, MlpConfig, Module, NnError, load_json, load_module, save_json, save_module};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

/// Gradient of L = Σ cᵢθᵢ (constant c) for one parameter.
fn linear_loss_grads(p: &Param<f64>, c: &[f64]) -> Grads<f64> {
    let mut g = Graph::new();
    let v = g.param(p);
    let cv = g.constant(Tensor::from_f64([c.len()], c));
    let m = g.mul(v, cv);
    let l = g.sum(m);
    g.backward(l)
}

/// Gradient of L = ½Σθᵢ² (g = θ).
fn quadratic_grads(p: &Param<f64>) -> Grads<f64> {
    let mut g = Graph::new();
    let v = g.param(p);
    let s = g.square(v);
    let l = g.sum(s);
    let l = g.mul_scalar(l, 0.5);
    g.backward(l)
}

#[test]
fn adam_constant_gradient_closed_form() {
    // With a constant gradient c, bias correction makes m̂ = c and v̂ = c² at every t, so each
    // step moves θ by exactly lr·c/(|c| + ε). The tiny component (|c| = 1e-8 = ε) checks that
    // ε sits outside the square root: the step there is lr/2, not lr·1e-8/√(1e-16 + 1e-8).
    let c = [0.5, -3.0, 1e-8];
    let theta0 = [1.0, 2.0, -1.0];
    let mut p = Param::new(Tensor::from_f64([3], &theta0));
    let cfg = AdamConfig::lr(1e-2);
    let mut opt = Adam::new(&p, cfg);
    for t in 1..=5 {
        let grads = linear_loss_grads(&p, &c);
        opt.step(&mut p, &grads);
        for j in 0..3 {
            let want = theta0[j] - t as f64 * 1e-2 * c[j] / (c[j].abs() + 1e-8);
            assert!(
                (p.value.data()[j] - want).abs() < 1e-12,
                "t={t} j={j}: {} vs {want}",
                p.value.data()[j]
            );
        }
    }
    assert!((p.value.data()[2] - (-1.0 - 5.0 * 0.5e-2)).abs() < 1e-12);
}

#[test]
fn adam_two_quadratic_steps_by_hand() {
    let (lr, b1, b2, eps) = (0.1, 0.9, 0.999, 1e-8);
    let theta0 = 0.7f64;
    let mut p = Param::new(Tensor::from_f64([1], &[theta0]));
    let mut opt = Adam::new(&p, AdamConfig::lr(lr));
    let g = quadratic_grads(&p);
    opt.step(&mut p, &g);
    // step 1: m = (1−β₁)θ₀, v = (1−β₂)θ₀², m̂ = θ₀, v̂ = θ₀²
    let theta1 = theta0 - lr * theta0 / (theta0.abs() + eps);
    assert!((p.value.data()[0] - theta1).abs() < 1e-12);
    let g = quadratic_grads(&p);
    opt.step(&mut p, &g);
    let m2 = b1 * (1.0 - b1) * theta0 + (1.0 - b1) * theta1;
    let v2 = b2 * (1.0 - b2) * theta0 * theta0 + (1.0 - b2) * theta1 * theta1;
    let (mhat, vhat) = (m2 / (1.0 - b1 * b1), v2 / (1.0 - b2 * b2));
    let theta2 = theta1 - lr * mhat / (vhat.sqrt() + eps);
    assert!(
        (p.value.data()[0] - theta2).abs() < 1e-12,
        "{} vs {theta2}",
        p.value.data()[0]
    );
    // and in f32 within 1e-7 of the same hand-derived value
    let mut q = Param::new(Tensor::<f32>::from_f64([1], &[theta0]));
    let mut opt32 = Adam::new(&q, AdamConfig::lr(lr));
    for _ in 0..2 {
        let grads = {
            let mut g = Graph::new();
            let v = g.param(&q);
            let s = g.square(v);
            let l = g.sum(s);
            let l = g.mul_scalar(l, 0.5);
            g.backward(l)
        };
        opt32.step(&mut q, &grads);
    }
    assert!((q.value.data()[0] as f64 - theta2).abs() < 1e-7);
}

#[test]
fn adamw_decays_decoupled_and_adam_l2_adds_to_the_gradient() {
    // zero gradient: AdamW still shrinks θ by (1 − lr·λ) per step; Adam's L2 term becomes the
    // gradient λθ, whose normalised step is lr·sign(θ) on the first step.
    let (lr, wd) = (0.01, 0.1);
    let mut p = Param::new(Tensor::from_f64([2], &[2.0, -4.0]));
    let mut opt = Adam::new(&p, AdamConfig::adamw(lr, wd));
    for _ in 0..3 {
        let g = linear_loss_grads(&p, &[0.0, 0.0]);
        opt.step(&mut p, &g);
    }
    let f = (1.0 - lr * wd).powi(3);
    assert!(
        (p.value.data()[0] - 2.0 * f).abs() < 1e-12 && (p.value.data()[1] + 4.0 * f).abs() < 1e-12
    );
    let mut q = Param::new(Tensor::from_f64([2], &[2.0, -4.0]));
    let mut opt = Adam::new(
        &q,
        AdamConfig {
            weight_decay: wd,
            ..AdamConfig::lr(lr)
        },
    );
    let g = linear_loss_grads(&q, &[0.0, 0.0]);
    opt.step(&mut q, &g);
    assert!((q.value.data()[0] - (2.0 - lr * 0.2 / (0.2 + 1e-8))).abs() < 1e-12);
}

#[test]
fn sgd_momentum_and_nesterov_closed_forms() {
    // constant gradient c: buf_t = c(1 − μ^t)/(1 − μ); θ_t = θ₀ − lr Σ_s buf_s (plain momentum)
    // and θ₀ − lr Σ_s (c + μ buf_s) (Nesterov)
    let (lr, mu, c) = (0.1, 0.9, 2.0);
    for nesterov in [false, true] {
        let mut p = Param::new(Tensor::from_f64([1], &[1.0]));
        let mut opt = Sgd::new(&p, SgdConfig::lr(lr).momentum(mu).nesterov(nesterov));
        let mut want = 1.0;
        for t in 1..=4 {
            let g = linear_loss_grads(&p, &[c]);
            opt.step(&mut p, &g);
            let buf = c * (1.0 - mu.powi(t)) / (1.0 - mu);
            want -= lr * if nesterov { c + mu * buf } else { buf };
            assert!(
                (p.value.data()[0] - want).abs() < 1e-12,
                "nesterov={nesterov} t={t}"
            );
        }
    }
    // plain SGD with L2 decay: θ ← θ − lr(c + λθ)
    let mut p = Param::new(Tensor::from_f64([1], &[1.0]));
    let mut opt = Sgd::new(&p, SgdConfig::lr(0.5).weight_decay(0.2));
    let g = linear_loss_grads(&p, &[1.0]);
    opt.step(&mut p, &g);
    assert!((p.value.data()[0] - (1.0 - 0.5 * 1.2)).abs() < 1e-15);
}

#[test]
fn rmsprop_constant_gradient_closed_form() {
    // E[g²]_t = (1 − α^t)c², θ_t = θ_{t−1} − lr·c/(√E[g²]_t + ε)
    let (lr, alpha, c) = (0.01, 0.99f64, -1.5);
    let mut p = Param::new(Tensor::from_f64([1], &[0.0]));
    let mut opt = RmsProp::new(&p, RmsPropConfig::lr(lr));
    let mut want = 0.0;
    for t in 1..=3 {
        let g = linear_loss_grads(&p, &[c]);
        opt.step(&mut p, &g);
        want -= lr * c / (((1.0 - alpha.powi(t)) * c * c).sqrt() + 1e-8);
        assert!((p.value.data()[0] - want).abs() < 1e-12);
    }
}

#[test]
fn parameters_without_gradient_are_skipped() {
    let pair = (
        Param::new(Tensor::<f64>::from_f64([1], &[1.0])),
        Param::new(Tensor::<f64>::from_f64([1], &[1.0])),
    );
    let mut model = pair;
    let mut opt = Adam::new(&model, AdamConfig::lr(0.1));
    let grads = linear_loss_grads(&model.0, &[1.0]);
    opt.step(&mut model, &grads);
    assert!(model.0.value.data()[0] < 1.0);
    assert_eq!(model.1.value.data()[0], 1.0);
    assert_eq!((opt.steps(0), opt.steps(1)), (1, 0));
}

#[test]
fn lr_schedules() {
    assert_eq!(LrSchedule::Constant(3e-4).at(1_000_000), 3e-4);
    let s = LrSchedule::Linear {
        start: 1.0,
        end: 0.0,
        steps: 10,
    };
    assert_eq!((s.at(0), s.at(5), s.at(10), s.at(20)), (1.0, 0.5, 0.0, 0.0));
}

/// A path in a directory of its own: the tests run in parallel, and the round-trip test
/// checks that its directory holds no temporary file afterwards.
fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("delayrl-nn-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(name)
}

fn model(seed: u64, sizes: &[usize]) -> Mlp {
    MlpConfig::new(sizes)
        .layer_norm(true)
        .build(&mut Xoshiro256PlusPlus::seed_from_u64(seed))
}

fn outputs(m: &Mlp, x: &Tensor) -> Vec<f32> {
    let mut g = Graph::inference();
    let xv = g.constant(x.clone());
    let y = m.forward(&mut g, xv);
    g.data(y).to_vec()
}

#[test]
fn save_load_round_trip_is_bit_identical() {
    let a = model(1, &[4, 16, 16, 2]);
    let mut b = model(2, &[4, 16, 16, 2]);
    let x = Tensor::<f32>::from_fn([5, 4], |k| (k as f32 * 0.731).sin());
    assert_ne!(outputs(&a, &x), outputs(&b, &x));
    let path = tmp("round_trip.json");
    save_module(&a, &path).unwrap();
    load_module(&mut b, &path).unwrap();
    assert_eq!(
        outputs(&a, &x),
        outputs(&b, &x),
        "outputs must match bit for bit"
    );
    let leftovers: Vec<_> = std::fs::read_dir(path.parent().unwrap())
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains(".tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left behind");
}

#[test]
fn loading_reports_the_first_mismatch_by_name_and_changes_nothing() {
    let a = model(1, &[4, 16, 16, 2]);
    let path = tmp("mismatch.json");
    save_module(&a, &path).unwrap();
    let mut wrong = model(3, &[4, 16, 8, 2]);
    let before = outputs(&wrong, &Tensor::full([1, 4], 0.5));
    let err = load_module(&mut wrong, &path).unwrap_err();
    assert_eq!(
        err,
        NnError::Mismatch {
            name: "layer1.weight".into(),
            expected: "shape [16, 8]".into(),
            found: "shape [16, 16]".into()
        }
    );
    assert_eq!(
        err.to_string(),
        "layer1.weight: expected shape [16, 8], found shape [16, 16]"
    );
    assert_eq!(
        outputs(&wrong, &Tensor::full([1, 4], 0.5)),
        before,
        "a failed load must not modify the model"
    );
    let mut deeper = model(3, &[4, 16, 16, 16, 2]);
    let err = load_module(&mut deeper, &path).unwrap_err().to_string();
    assert!(
        err.contains("layer2.weight") || err.contains("norm"),
        "{err}"
    );
}

#[test]
fn corrupt_truncated_and_foreign_files_are_clear_errors() {
    let a = model(1, &[3, 4, 1]);
    let path = tmp("corrupt.json");
    save_module(&a, &path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    let mut b = model(2, &[3, 4, 1]);
    match load_module(&mut b, &path) {
        Err(NnError::Corrupt { message, .. }) => assert!(message.contains("EOF"), "{message}"),
        other => panic!("expected a corrupt-file error, got {other:?}"),
    }
    let text =
        String::from_utf8(bytes.clone())
            .unwrap()
            .replacen("\"version\":1", "\"version\":7", 1);
    std::fs::write(&path, text).unwrap();
    let err = load_module(&mut b, &path).unwrap_err().to_string();
    assert!(err.contains("format version 7 is not supported"), "{err}");
    let err = load_module::<f64, _>(&mut model_f64(), &path_with(&bytes, "f32.json"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("holds f32 parameters, the model is f64"),
        "{err}"
    );
    let err = load_module(&mut b, &tmp("does-not-exist.json")).unwrap_err();
    assert!(matches!(err, NnError::Io { .. }));
    // NaN cannot be saved (JSON has no NaN), and nothing is written
    let mut nan = model(1, &[3, 4, 1]);
    nan.layers[0].weight.value.data_mut()[0] = f32::NAN;
    let p = tmp("nan.json");
    assert_eq!(
        save_module(&nan, &p).unwrap_err(),
        NnError::NonFinite {
            name: "layer0.weight".into()
        }
    );
    assert!(!p.exists());
}

fn model_f64() -> Mlp<f64> {
    MlpConfig::new(&[3, 4, 1])
        .layer_norm(true)
        .build(&mut Xoshiro256PlusPlus::seed_from_u64(1))
}

fn path_with(bytes: &[u8], name: &str) -> PathBuf {
    let p = tmp(name);
    std::fs::write(&p, bytes).unwrap();
    p
}

#[test]
fn adam_state_resumes_bit_exactly() {
    let x = Tensor::<f32>::from_fn([8, 4], |k| (k as f32 * 0.37).cos());
    let y = Tensor::<f32>::from_fn([8, 2], |k| (k as f32 * 0.11).sin());
    let step = |m: &mut Mlp, opt: &mut Adam| {
        let grads = {
            let mut g = Graph::new();
            let xv = g.constant(x.clone());
            let out = m.forward(&mut g, xv);
            let t = g.constant(y.clone());
            let l = g.mse(out, t);
            g.backward(l)
        };
        opt.step(m, &grads);
    };
    let mut a = model(5, &[4, 8, 2]);
    let mut opt_a = Adam::new(&a, AdamConfig::lr(1e-2));
    for _ in 0..3 {
        step(&mut a, &mut opt_a);
    }
    let (mp, op) = (tmp("resume_model.json"), tmp("resume_adam.json"));
    save_module(&a, &mp).unwrap();
    save_json(&opt_a, &op).unwrap();
    for _ in 0..2 {
        step(&mut a, &mut opt_a);
    }
    let mut b = model(99, &[4, 8, 2]);
    load_module(&mut b, &mp).unwrap();
    let mut opt_b: Adam = load_json(&op).unwrap();
    opt_b.check_compatible(&b).unwrap();
    for _ in 0..2 {
        step(&mut b, &mut opt_b);
    }
    let (pa, pb) = (a.named_params(), b.named_params());
    for ((n, p), (_, q)) in pa.iter().zip(&pb) {
        assert_eq!(p.value, q.value, "{n} differs after resuming");
    }
    // optimiser state for another architecture is refused by name
    let other = model(1, &[4, 6, 2]);
    let err = opt_b.check_compatible(&other).unwrap_err().to_string();
    assert!(
        err.contains("Adam state for layer0.weight: expected [4, 6], found [4, 8]"),
        "{err}"
    );
}

/// A gradient that falls to 0 (a dead ReLU unit) lets Adam's moments decay geometrically;
/// they are flushed to 0 instead of crawling through the (very slow) subnormal range, and
/// the parameter still follows the unflushed recurrence (computed here in f64).
#[test]
fn adam_flushes_subnormal_moments_without_changing_the_trajectory() {
    let mut p = Param::new(Tensor::<f32>::from_vec([2], vec![0.5, 0.5]));
    let mut opt = Adam::new(&p, AdamConfig::lr(1e-3));
    let grads_of = |p: &Param<f32>, g0: f32| {
        let mut g = Graph::new();
        let v = g.param(p);
        let c = g.constant(Tensor::from_vec([2], vec![g0, 1.0]));
        let prod = g.mul(v, c);
        let l = g.sum(prod);
        g.backward(l)
    };
    // reference recurrence for element 0 in f64, without any flush
    let (b1, b2, lr, eps) = (0.9f64, 0.999f64, 1e-3f64, 1e-8f64);
    let (mut m, mut v, mut th) = (0.0f64, 0.0f64, 0.5f64);
    let steps = 90_000;
    for t in 1..=steps {
        let g0 = if t == 1 { 1.0 } else { 0.0 };
        let grads = grads_of(&p, g0 as f32);
        opt.step(&mut p, &grads);
        m = b1 * m + (1.0 - b1) * g0;
        v = b2 * v + (1.0 - b2) * g0 * g0;
        let (bc1, bc2) = (1.0 - b1.powi(t), 1.0 - b2.powi(t));
        th -= lr / bc1 * m / ((v / bc2).sqrt() + eps);
    }
    let state = serde_json::to_value(&opt).unwrap();
    for key in ["m", "v"] {
        for t in state[key].as_array().unwrap() {
            for x in t["data"].as_array().unwrap() {
                let x = x.as_f64().unwrap() as f32;
                assert!(x == 0.0 || x.is_normal(), "{key} holds the subnormal {x:e}");
            }
        }
    }
    // unflushed, element 0 would now hold m = 0.1·0.9^t (0 since t ≈ 900) and the subnormal
    // v = 1e-3 · 0.999^90000 ≈ 8e-43 (subnormal from t ≈ 80.6k to ≈ 96.8k): flushed to 0
    assert!((1e-3f64 * 0.999f64.powi(steps)) < f32::MIN_POSITIVE as f64);
    assert_eq!(state["m"][0]["data"][0].as_f64().unwrap(), 0.0);
    assert_eq!(state["v"][0]["data"][0].as_f64().unwrap(), 0.0);
    let ours = p.value.data()[0] as f64;
    assert!((ours - th).abs() <= 1e-6 * th.abs(), "{ours} vs {th}");
}
