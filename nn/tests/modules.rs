//! Behaviour of the nn building blocks: names, cloning and target updates, initialiser
//! statistics, masks, heads and ensembles.

use autograd::{Graph, Tensor};
use nn::heads::{self, LogStd, TanhGaussian};
use nn::{
    Activation, AttentionMask, Dropout, EnsembleMlp, Init, Linear, Mlp, MlpConfig, Module,
    MultiHeadAttention, hard_update, impl_module, soft_update,
};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

fn rng(seed: u64) -> Xoshiro256PlusPlus {
    Xoshiro256PlusPlus::seed_from_u64(seed)
}

struct Critics {
    critic1: Mlp,
    critic2: Mlp,
}
impl_module!(f32: Critics { critic1, critic2 });

#[test]
fn parameters_have_stable_readable_names() {
    let mut r = rng(0);
    let c = Critics {
        critic1: MlpConfig::new(&[3, 4, 1]).build(&mut r),
        critic2: MlpConfig::new(&[3, 4, 1]).layer_norm(true).build(&mut r),
    };
    let names: Vec<String> = c.named_params().into_iter().map(|(n, _)| n).collect();
    assert_eq!(
        names,
        [
            "critic1.layer0.weight",
            "critic1.layer0.bias",
            "critic1.layer1.weight",
            "critic1.layer1.bias",
            "critic2.layer0.weight",
            "critic2.layer0.bias",
            "critic2.layer1.weight",
            "critic2.layer1.bias",
            "critic2.norm0.gamma",
            "critic2.norm0.beta",
        ]
    );
    assert_eq!(c.num_params(), 2 * (3 * 4 + 4 + 4 + 1) + 8);
    let twins: (Mlp, Mlp) = (c.critic1.clone(), c.critic2.clone());
    assert_eq!(twins.named_params()[0].0, "0.layer0.weight");
}

#[test]
fn clone_is_a_new_network_and_target_updates_are_exact() {
    let mut r = rng(1);
    let online: Mlp = MlpConfig::new(&[2, 3, 1]).build(&mut r);
    let mut target = online.clone();
    let (a, b) = (online.named_params(), target.named_params());
    for ((_, p), (_, q)) in a.iter().zip(&b) {
        assert_ne!(
            p.id(),
            q.id(),
            "a target network must not share parameter ids"
        );
        assert_eq!(p.value, q.value);
    }
    let other: Mlp = MlpConfig::new(&[2, 3, 1]).build(&mut r);
    let before: Vec<f32> = target.layers[0].weight.value.data().to_vec();
    soft_update(&mut target, &other, 0.25);
    for ((t, &o), &b) in target.layers[0]
        .weight
        .value
        .data()
        .iter()
        .zip(other.layers[0].weight.value.data())
        .zip(&before)
    {
        assert!((t - (0.25 * o + 0.75 * b)).abs() < 1e-7);
    }
    hard_update(&mut target, &other);
    assert_eq!(
        target.layers[1].bias.as_ref().unwrap().value,
        other.layers[1].bias.as_ref().unwrap().value
    );
}

#[test]
#[should_panic(expected = "soft_update: parameter layer0.weight: target [2, 3] vs online [2, 4]")]
fn target_update_checks_shapes() {
    let mut r = rng(2);
    let mut a: Mlp = MlpConfig::new(&[2, 3, 1]).build(&mut r);
    let b: Mlp = MlpConfig::new(&[2, 4, 1]).build(&mut r);
    soft_update(&mut a, &b, 0.5);
}

fn moments(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    (mean, x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n)
}

#[test]
fn initialisers_have_the_documented_distributions() {
    let mut r = rng(3);
    let (d_in, d_out) = (200, 300);
    let n = (d_in * d_out) as f64;
    // PyTorch default: U(±1/√fan_in) -> var = 1/(3·fan_in)
    let w: Tensor<f64> = Init::TorchDefault.weight(&[d_in, d_out], &mut r);
    let bound = 1.0 / (d_in as f64).sqrt();
    assert!(w.data().iter().all(|v| v.abs() <= bound));
    let (m, v) = moments(w.data());
    let se = (1.0 / (3.0 * d_in as f64)) * (0.8 / n).sqrt() * 3.0;
    assert!(
        m.abs() < 4.0 * bound / (3.0 * n).sqrt() && (v - 1.0 / (3.0 * d_in as f64)).abs() < se,
        "mean {m}, var {v}"
    );
    // Kaiming-uniform with a = √5 is exactly the PyTorch default bound
    assert!((nn::init::kaiming_bound(d_in, 5f64.sqrt()) - bound).abs() < 1e-15);
    // Xavier: var = 2/(fan_in + fan_out)
    let w: Tensor<f64> = Init::XavierUniform.weight(&[d_in, d_out], &mut r);
    let (_, v) = moments(w.data());
    assert!(
        (v / (2.0 / (d_in + d_out) as f64) - 1.0).abs() < 0.03,
        "xavier var {v}"
    );
    // Normal(0, 0.02)
    let w: Tensor<f64> = Init::Normal { std: 0.02 }.weight(&[d_in, d_out], &mut r);
    let (m, v) = moments(w.data());
    assert!(m.abs() < 0.02 * 4.0 / n.sqrt() && (v.sqrt() / 0.02 - 1.0).abs() < 0.02);
    // orthogonal: WᵀW = gain²·I for a tall matrix, W Wᵀ = gain²·I for a wide one
    for (rows, cols) in [(7, 4), (4, 7), (5, 5)] {
        let w: Tensor<f64> = Init::Orthogonal { gain: 1.5 }.weight(&[rows, cols], &mut r);
        let d = w.data();
        let (inner, outer) = if rows >= cols {
            (cols, rows)
        } else {
            (rows, cols)
        };
        for i in 0..inner {
            for j in 0..inner {
                let dot: f64 = (0..outer)
                    .map(|k| {
                        if rows >= cols {
                            d[k * cols + i] * d[k * cols + j]
                        } else {
                            d[i * cols + k] * d[j * cols + k]
                        }
                    })
                    .sum();
                let want = if i == j { 2.25 } else { 0.0 };
                assert!(
                    (dot - want).abs() < 1e-12,
                    "orthogonal {rows}x{cols}: ({i},{j}) = {dot}"
                );
            }
        }
    }
    // seeded: the same seed gives the same weights
    let a: Tensor<f32> = Init::TorchDefault.weight(&[3, 3], &mut rng(9));
    let b: Tensor<f32> = Init::TorchDefault.weight(&[3, 3], &mut rng(9));
    assert_eq!(a, b);
}

#[test]
fn ensemble_call_equals_its_members_and_members_differ() {
    let mut r = rng(4);
    let ens: EnsembleMlp = EnsembleMlp::new(4, &MlpConfig::new(&[5, 8, 3]), &mut r);
    let x = Tensor::<f32>::from_fn([6, 5], |k| ((k * 13) % 7) as f32 * 0.2 - 0.6);
    let mut g = Graph::inference();
    let xv = g.constant(x.clone());
    let y = ens.forward(&mut g, xv);
    assert_eq!(g.shape(y).dims(), &[4, 6, 3]);
    let batched = g.data(y).to_vec();
    for i in 0..4 {
        let member = ens.member(i);
        let mut g = Graph::inference();
        let xv = g.constant(x.clone());
        let yi = member.forward(&mut g, xv);
        for (a, b) in g.data(yi).iter().zip(&batched[i * 18..(i + 1) * 18]) {
            assert!(
                (a - b).abs() <= 1e-6 * a.abs().max(1.0),
                "member {i}: {a} vs {b}"
            );
        }
    }
    let w = ens.layers[0].weight.value.data();
    assert_ne!(
        &w[..40],
        &w[40..80],
        "members must be initialised independently"
    );
}

#[test]
fn causal_and_padding_masks_hide_what_they_should() {
    let mut r = rng(5);
    let mha = MultiHeadAttention::<f64>::new(8, 2, Init::TorchDefault, &mut r);
    let run = |x: &Tensor<f64>, mask: AttentionMask<'_>| {
        let mut g = Graph::inference();
        let xv = g.constant(x.clone());
        let y = mha.forward(&mut g, xv, mask);
        g.data(y).to_vec()
    };
    let x = Tensor::<f64>::from_fn([2, 4, 8], |k| (k as f64 * 0.37).sin());
    // changing token 3 must not change outputs at positions 0..3 under a causal mask
    let mut x2 = x.clone();
    for j in 0..8 {
        x2.data_mut()[3 * 8 + j] += 1.0;
    }
    let (a, b) = (
        run(&x, AttentionMask::causal()),
        run(&x2, AttentionMask::causal()),
    );
    assert_eq!(&a[..24], &b[..24]);
    assert_ne!(&a[24..32], &b[24..32]);
    // a padded key changes nothing for anyone
    let pad = [false, false, false, true, false, false, false, false];
    let m = AttentionMask {
        causal: false,
        key_padding: Some(&pad),
    };
    let (a, b) = (run(&x, m), run(&x2, m));
    for k in 0..24 {
        assert!((a[k] - b[k]).abs() < 1e-15);
    }
}

#[test]
fn dropout_train_and_eval() {
    let d = Dropout::new(0.25);
    let x = Tensor::<f64>::full([1000], 1.0);
    let mut g = Graph::inference();
    let xv = g.constant(x);
    let eval = d.forward(&mut g, xv, None);
    assert_eq!(eval, xv, "evaluation mode is the identity");
    let mut r = rng(6);
    let t = d.forward(&mut g, xv, Some(&mut r));
    let vals = g.data(t);
    let zeros = vals.iter().filter(|&&v| v == 0.0).count();
    assert!(
        vals.iter()
            .all(|&v| v == 0.0 || (v - 1.0 / 0.75).abs() < 1e-12)
    );
    // 250 expected, sd ≈ 13.7
    assert!((zeros as f64 - 250.0).abs() < 55.0, "{zeros} zeros");
}

#[test]
fn tanh_gaussian_matches_the_change_of_variables_formula() {
    let head = TanhGaussian::new(&[-2.0, 0.0], &[2.0, 1.0], LogStd::CLEANRL);
    let (mean, raw, eps) = ([0.3, -0.4], [0.1, -0.7], [0.5, -1.2]);
    let mut g = Graph::<f64>::inference();
    let mv = g.constant(Tensor::from_f64([1, 2], &mean));
    let rv = g.constant(Tensor::from_f64([1, 2], &raw));
    let (a, lp) = head.sample(&mut g, mv, rv, Tensor::from_f64([1, 2], &eps));
    // independent scalar computation
    let (scale, bias) = ([2.0, 0.5], [0.0, 0.5]);
    let mut want_lp = 0.0;
    for j in 0..2 {
        let log_std: f64 = -5.0 + 0.5 * 7.0 * (f64::tanh(raw[j]) + 1.0);
        let std = log_std.exp();
        let u = mean[j] + std * eps[j];
        let y = u.tanh();
        let normal = -0.5 * ((u - mean[j]) / std).powi(2)
            - log_std
            - 0.5 * (2.0 * std::f64::consts::PI).ln();
        want_lp += normal - (scale[j] * (1.0 - y * y) + 1e-6).ln();
        assert!((g.data(a)[j] - (scale[j] * y + bias[j])).abs() < 1e-12);
    }
    assert!(
        (g.item(lp) - want_lp).abs() < 1e-10,
        "{} vs {want_lp}",
        g.item(lp)
    );
    let det = head.deterministic(&mut g, mv);
    assert!((g.data(det)[0] - 2.0 * 0.3f64.tanh()).abs() < 1e-12);
    // sampled actions stay inside the box
    let mut r = rng(7);
    let eps = heads::standard_normal::<f64>([500, 2], &mut r);
    let big = g.constant(Tensor::full([500, 2], 3.0));
    let (a, _) = head.sample(&mut g, big, big, eps);
    assert!(
        g.data(a)
            .chunks(2)
            .all(|p| p[0].abs() <= 2.0 && (0.0..=1.0).contains(&p[1]))
    );
}

#[test]
fn categorical_head() {
    let logits = [0.0f64, 0.0, 0.0, 0.0, 2.0, 1.0, 0.0, -1.0];
    let mut g = Graph::<f64>::inference();
    let l = g.constant(Tensor::from_f64([2, 4], &logits));
    let h = heads::categorical_entropy(&mut g, l);
    assert!(
        (g.data(h)[0] - 4f64.ln()).abs() < 1e-12,
        "uniform entropy is log n"
    );
    let lp = heads::categorical_log_prob(&mut g, l, &[1, 0]);
    let z: f64 = [2f64, 1.0, 0.0, -1.0].iter().map(|v| v.exp()).sum();
    assert!((g.data(lp)[1] - (2.0 - z.ln())).abs() < 1e-12);
    assert_eq!(heads::greedy(&logits, 4), vec![0, 0]);
    // sampling frequencies follow the softmax (chi-square, 3 dof, 1% critical value 11.34)
    let mut r = rng(8);
    let n = 20_000;
    let rows: Vec<f64> = (0..n).flat_map(|_| [2.0, 1.0, 0.0, -1.0]).collect();
    let s = heads::sample_categorical(&rows, 4, &mut r);
    let mut counts = [0f64; 4];
    s.iter().for_each(|&a| counts[a] += 1.0);
    let chi2: f64 = (0..4)
        .map(|j| {
            let e = n as f64 * [2f64, 1.0, 0.0, -1.0][j].exp() / z;
            (counts[j] - e).powi(2) / e
        })
        .sum();
    assert!(chi2 < 11.34, "chi-square {chi2}");
}

#[test]
fn linear_shapes_and_activation_identity() {
    let mut r = rng(9);
    let l = Linear::<f32>::new(3, 5, true, Init::TorchDefault, &mut r);
    assert_eq!((l.d_in(), l.d_out()), (3, 5));
    let mut g = Graph::inference();
    let x = g.constant(Tensor::zeros([2, 7, 3]));
    let y = l.forward(&mut g, x);
    assert_eq!(g.shape(y).dims(), &[2, 7, 5]);
    assert_eq!(Activation::Identity.apply(&mut g, y), y);
}
