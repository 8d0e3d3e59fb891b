//! Forward values against independent naive computations, and the error messages.
//! (Derivatives are proven by the gradient-check suite in `tests/`.)

use autograd::{Graph, Tensor};

fn t(dims: &[usize], f: impl Fn(usize) -> f64) -> Tensor<f64> {
    Tensor::from_fn(dims, f)
}

/// Naive triple loop for op(a)·op(b) on one matrix.
fn naive(a: &[f64], b: &[f64], m: usize, k: usize, n: usize, ta: bool, tb: bool) -> Vec<f64> {
    let mut c = vec![0.0; m * n];
    for i in 0..m {
        for j in 0..n {
            for p in 0..k {
                let av = if ta { a[p * m + i] } else { a[i * k + p] };
                let bv = if tb { b[j * k + p] } else { b[p * n + j] };
                c[i * n + j] += av * bv;
            }
        }
    }
    c
}

#[test]
fn matmul_matches_naive_in_every_layout() {
    let (m, k, n) = (5, 7, 3);
    for ta in [false, true] {
        for tb in [false, true] {
            let a = t(&[if ta { k } else { m }, if ta { m } else { k }], |i| {
                (i as f64 * 0.37).sin()
            });
            let b = t(&[if tb { n } else { k }, if tb { k } else { n }], |i| {
                (i as f64 * 0.11).cos()
            });
            let mut g = Graph::inference();
            let (av, bv) = (g.constant(a.clone()), g.constant(b.clone()));
            let c = g.matmul_t(av, bv, ta, tb);
            let want = naive(a.data(), b.data(), m, k, n, ta, tb);
            for (x, y) in g.data(c).iter().zip(&want) {
                assert!((x - y).abs() < 1e-12, "ta={ta} tb={tb}: {x} vs {y}");
            }
        }
    }
}

#[test]
fn batched_matmul_with_shared_rhs() {
    let a = t(&[3, 2, 4], |i| i as f64 * 0.1);
    let b = t(&[4, 5], |i| 1.0 - i as f64 * 0.05);
    let mut g = Graph::inference();
    let (av, bv) = (g.constant(a.clone()), g.constant(b.clone()));
    let c = g.matmul(av, bv);
    assert_eq!(g.shape(c).dims(), &[3, 2, 5]);
    for bi in 0..3 {
        let want = naive(
            &a.data()[bi * 8..(bi + 1) * 8],
            b.data(),
            2,
            4,
            5,
            false,
            false,
        );
        for (x, y) in g.data(c)[bi * 10..(bi + 1) * 10].iter().zip(&want) {
            assert!((x - y).abs() < 1e-12);
        }
    }
    // the eager Tensor::matmul agrees with the graph op
    assert_eq!(a.matmul(&b).data(), g.data(c));
}

#[test]
fn broadcasting_values() {
    // [3,1] - [1,4] -> [3,4] pairwise differences
    let mut g = Graph::<f64>::inference();
    let col = g.constant(t(&[3, 1], |i| i as f64));
    let row = g.constant(t(&[1, 4], |j| 10.0 * j as f64));
    let d = g.sub(col, row);
    assert_eq!(g.shape(d).dims(), &[3, 4]);
    for i in 0..3 {
        for j in 0..4 {
            assert_eq!(g.data(d)[i * 4 + j], i as f64 - 10.0 * j as f64);
        }
    }
    // general rank-4 pattern against explicit indexing
    let a = t(&[2, 1, 3, 1], |i| i as f64 + 1.0);
    let b = t(&[1, 4, 1, 2], |i| 0.5 * i as f64);
    let (av, bv) = (g.constant(a.clone()), g.constant(b.clone()));
    let p = g.mul(av, bv);
    assert_eq!(g.shape(p).dims(), &[2, 4, 3, 2]);
    let mut k = 0;
    for i0 in 0..2 {
        for i1 in 0..4 {
            for i2 in 0..3 {
                for i3 in 0..2 {
                    let want = a.data()[i0 * 3 + i2] * b.data()[i1 * 2 + i3];
                    assert_eq!(g.data(p)[k], want);
                    k += 1;
                }
            }
        }
    }
}

#[test]
fn reductions_and_softmax_values() {
    let mut g = Graph::<f64>::inference();
    let x = g.constant(t(&[2, 3], |i| [1.0, 5.0, 3.0, -2.0, 0.0, 4.0][i]));
    let s0 = g.sum_axis(x, 0, false);
    assert_eq!(g.data(s0), &[-1.0, 5.0, 7.0]);
    let m1 = g.max_axis(x, 1, true);
    assert_eq!(
        (g.shape(m1).dims(), g.data(m1)),
        (&[2, 1][..], &[5.0, 4.0][..])
    );
    let mn = g.min_all(x);
    assert_eq!(g.item(mn), -2.0);
    let mean = g.mean(x);
    assert!((g.item(mean) - 11.0 / 6.0).abs() < 1e-15);
    let sm = g.softmax_last(x);
    let row_sums: Vec<f64> = g.data(sm).chunks(3).map(|r| r.iter().sum()).collect();
    assert!(row_sums.iter().all(|s| (s - 1.0).abs() < 1e-15));
    let lse = g.logsumexp_last(x);
    let want = (1f64.exp() + 5f64.exp() + 3f64.exp()).ln();
    assert!((g.data(lse)[0] - want).abs() < 1e-14);
    // large logits: no overflow
    let big = g.constant(t(&[1, 2], |i| 1000.0 + i as f64));
    let lsm = g.log_softmax_last(big);
    assert!((g.data(lsm)[1] + (1.0 + (-1f64).exp()).ln()).abs() < 1e-12);
    // a fully masked row gives zeros, not NaN
    let masked = g.constant(Tensor::full([1, 3], f64::NEG_INFINITY));
    let z = g.softmax_last(masked);
    assert_eq!(g.data(z), &[0.0, 0.0, 0.0]);
}

#[test]
fn index_ops_values() {
    let mut g = Graph::<f64>::inference();
    let q = g.constant(t(&[3, 4], |i| i as f64));
    let qa = g.gather_last(q, &[3, 0, 2]);
    assert_eq!(
        (g.shape(qa).dims(), g.data(qa)),
        (&[3, 1][..], &[3.0, 4.0, 10.0][..])
    );
    let rows = g.index_rows(q, &[2, 2, 0]);
    assert_eq!(&g.data(rows)[..4], &[8.0, 9.0, 10.0, 11.0]);
    let n = g.narrow_last(q, 1, 2);
    assert_eq!(g.data(n), &[1.0, 2.0, 5.0, 6.0, 9.0, 10.0]);
    let tr = g.transpose(q, 0, 1);
    assert_eq!(g.shape(tr).dims(), &[4, 3]);
    assert_eq!(&g.data(tr)[..3], &[0.0, 4.0, 8.0]);
    let c = g.concat(&[q, q], 0);
    assert_eq!(g.shape(c).dims(), &[6, 4]);
    let st = g.stack(&[q, q], 1);
    assert_eq!(g.shape(st).dims(), &[3, 2, 4]);
    let sh = g.split_heads(st, 2);
    let back = g.merge_heads(sh, 2);
    assert_eq!(g.data(back), g.data(st));
    let mask: Vec<bool> = (0..12).map(|k| k % 2 == 0).collect();
    let nq = g.neg(q);
    let w = g.where_(&mask, q, nq);
    assert_eq!(&g.data(w)[..4], &[0.0, -1.0, 2.0, -3.0]);
    let f = g.masked_fill(q, &mask, 9.0);
    assert_eq!(&g.data(f)[..4], &[9.0, 1.0, 9.0, 3.0]);
}

#[test]
fn clamp_softplus_gelu_values() {
    let mut g = Graph::<f64>::inference();
    let x = g.constant(t(&[4], |i| [-3.0, -0.5, 0.5, 40.0][i]));
    let c = g.clamp(x, -1.0, 1.0);
    assert_eq!(g.data(c), &[-1.0, -0.5, 0.5, 1.0]);
    let sp = g.softplus(x);
    assert!((g.data(sp)[0] - (1.0 + (-3f64).exp()).ln()).abs() < 1e-15);
    assert!((g.data(sp)[3] - 40.0).abs() < 1e-15);
    let ge = g.gelu_erf(x);
    // GELU(0.5) = 0.5·Φ(0.5), Φ(0.5) = 0.691462461274013
    assert!((g.data(ge)[2] - 0.5 * 0.691_462_461_274_013).abs() < 1e-12);
}

fn panic_message(f: impl FnOnce() + std::panic::UnwindSafe) -> String {
    let err = std::panic::catch_unwind(f).expect_err("expected a panic");
    err.downcast_ref::<String>()
        .cloned()
        .or_else(|| err.downcast_ref::<&str>().map(|s| s.to_string()))
        .unwrap()
}

#[test]
fn shape_errors_name_the_op_and_both_shapes() {
    let cases: Vec<(String, &str)> = vec![
        (
            panic_message(|| {
                let mut g = Graph::<f32>::new();
                let a = g.constant(Tensor::zeros([256, 17]));
                let b = g.constant(Tensor::zeros([16, 256]));
                g.matmul(a, b);
            }),
            "matmul: lhs [256, 17] vs rhs [16, 256]: inner dims differ (17 vs 16)",
        ),
        (
            panic_message(|| {
                let mut g = Graph::<f32>::new();
                let a = g.constant(Tensor::zeros([3, 4]));
                let b = g.constant(Tensor::zeros([3]));
                g.add(a, b);
            }),
            "add: lhs [3, 4] vs rhs [3]: shapes do not broadcast",
        ),
        (
            panic_message(|| {
                let mut g = Graph::<f32>::new();
                let a = g.constant(Tensor::zeros([4, 1]));
                let b = g.constant(Tensor::zeros([4]));
                g.mse(a, b);
            }),
            "mse: pred [4, 1] vs target [4]: shapes must be equal",
        ),
        (
            panic_message(|| {
                let mut g = Graph::<f32>::new();
                let x = g.constant(Tensor::zeros([2, 3]));
                g.gather_last(x, &[1, 3]);
            }),
            "gather: index 3 (at position 1) out of range 0..3 for shape [2, 3]",
        ),
        (
            panic_message(|| {
                let mut g = Graph::<f32>::new();
                let x = g.constant(Tensor::zeros([2, 3]));
                let w = g.constant(Tensor::zeros([4, 5]));
                g.linear(x, w, None);
            }),
            "linear: input [2, 3] vs weight [4, 5]",
        ),
        (
            panic_message(|| {
                let mut g = Graph::<f32>::new();
                let x = g.constant(Tensor::zeros([2, 3]));
                g.sum_axis(x, 2, false);
            }),
            "sum: axis 2 out of range for shape [2, 3]",
        ),
        (
            panic_message(|| {
                let mut g = Graph::<f32>::new();
                let x = g.constant(Tensor::zeros([2, 3]));
                g.reshape(x, [4, 2]);
            }),
            "reshape: cannot reshape [2, 3] (6 elements) into [4, 2] (8 elements)",
        ),
        (
            panic_message(|| {
                let mut g = Graph::<f32>::new();
                let a = g.constant(Tensor::zeros([2, 3, 4]));
                let b = g.constant(Tensor::zeros([3, 4, 5]));
                g.matmul(a, b);
            }),
            "matmul: lhs [2, 3, 4] vs rhs [3, 4, 5]: batch sizes differ (2 vs 3)",
        ),
        (
            panic_message(|| {
                let g = Graph::<f32>::new();
                let mut other = Graph::<f32>::new();
                let v = other.constant(Tensor::zeros([1]));
                g.shape(v);
            }),
            "does not belong to this graph",
        ),
    ];
    for (msg, want) in cases {
        assert!(
            msg.contains(want),
            "message `{msg}` does not contain `{want}`"
        );
    }
}

#[test]
fn tensor_serde_round_trip_and_corrupt_input() {
    let x = t(&[2, 3], |i| i as f64 * 1.5);
    let s = serde_json::to_string(&x).unwrap();
    let y: Tensor<f64> = serde_json::from_str(&s).unwrap();
    assert_eq!(x, y);
    let bad = r#"{"shape":[2,3],"data":[1.0,2.0]}"#;
    let err = serde_json::from_str::<Tensor<f64>>(bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("needs 6 elements, file has 2"), "{err}");
    let bad_rank = r#"{"shape":[1,1,1,1,1],"data":[1.0]}"#;
    let err = serde_json::from_str::<Tensor<f64>>(bad_rank)
        .unwrap_err()
        .to_string();
    assert!(err.contains("rank 5"), "{err}");
}

#[test]
fn buffers_are_pooled_and_reused() {
    // after one step the same-sized buffers come back from the pool
    let run = || {
        let mut g = Graph::<f32>::new();
        let x = g.input(Tensor::full([64, 64], 0.5));
        let y = g.tanh(x);
        let s = g.sum(y);
        g.backward(s);
    };
    run();
    let held = autograd::pool::retained_bytes::<f32>();
    assert!(
        held >= 64 * 64 * 4,
        "nothing was returned to the pool ({held} bytes)"
    );
    run();
    assert_eq!(
        autograd::pool::retained_bytes::<f32>(),
        held,
        "a second identical step must reuse, not grow"
    );
}

#[test]
fn parameter_clone_gets_a_fresh_id() {
    let p = autograd::Param::new(Tensor::<f32>::zeros([2]));
    let q = p.clone();
    assert_ne!(p.id(), q.id());
    assert_eq!(p.value, q.value);
}

#[test]
fn f32_exp_kernel_is_accurate_over_its_range() {
    use autograd::Float;
    let mut worst = 0f64;
    for i in 0..400_000 {
        let x = -87.0f32 + i as f32 * (175.0 / 400_000.0);
        if x > 88.72 {
            break;
        }
        let (a, b) = (x.exp_kernel() as f64, (x as f64).exp());
        worst = worst.max(((a - b) / b).abs());
    }
    assert!(worst < 3e-7, "worst relative error {worst:e}");
    assert_eq!(f32::NEG_INFINITY.exp_kernel(), 0.0);
    assert_eq!((-1000.0f32).exp_kernel(), 0.0);
    assert_eq!(0.0f32.exp_kernel(), 1.0);
    assert!(f32::NAN.exp_kernel().is_nan());
    assert_eq!(89.0f32.exp_kernel(), f32::INFINITY);
    assert!(88.72f32.exp_kernel().is_finite());
    assert!((-87.3f32).exp_kernel() > 0.0);
}

/// The f32 tanh of GELU's hot loop against f64 tanh: absolute error ≤ 3e-7 everywhere (what
/// 1 + tanh u and 1 − tanh² u need), relative error ≤ 1e-6 near 0, odd, ±1 in the tails, NaN
/// kept.
#[test]
fn f32_tanh_kernel_is_accurate_over_its_range() {
    use autograd::Float;
    let (mut worst_abs, mut worst_rel_small) = (0.0f64, 0.0f64);
    let mut x = -12.0f32;
    while x <= 12.0 {
        let (a, b) = (x.tanh_kernel() as f64, (x as f64).tanh());
        worst_abs = worst_abs.max((a - b).abs());
        if x.abs() < 0.3 && x != 0.0 {
            worst_rel_small = worst_rel_small.max(((a - b) / b).abs());
        }
        assert_eq!(x.tanh_kernel(), -(-x).tanh_kernel(), "odd at {x}");
        x += 1.37e-4;
    }
    assert!(worst_abs < 3e-7, "worst absolute error {worst_abs:e}");
    assert!(
        worst_rel_small < 1e-6,
        "worst relative error near 0 {worst_rel_small:e}"
    );
    assert_eq!(1e-30f32.tanh_kernel(), 1e-30);
    assert_eq!(100.0f32.tanh_kernel(), 1.0);
    assert_eq!((-100.0f32).tanh_kernel(), -1.0);
    assert!(f32::NAN.tanh_kernel().is_nan());
}

#[test]
fn record_gemms_lists_the_products_of_a_forward_and_backward_pass_in_order() {
    use autograd::kernels::matmul::{GemmShape, record_gemms};
    // y = sum(x · W), x [4, 3] a constant, W [3, 2] a parameter: forward x·W [4,3]×[3,2];
    // backward dW = xᵀ·dY [3,4]×[4,2] only (x needs no gradient)
    let w = autograd::Param::new(t(&[3, 2], |i| i as f64 * 0.1));
    let x = t(&[4, 3], |i| (i as f64).sin());
    let (_, shapes) = record_gemms(|| {
        let mut g = Graph::new();
        let (xv, wv) = (g.constant(x.clone()), g.param(&w));
        let y = g.matmul(xv, wv);
        let loss = g.sum(y);
        g.backward(loss)
    });
    let gemm = |m, k, n, ta, tb| GemmShape { m, k, n, ta, tb };
    assert_eq!(
        shapes,
        [gemm(4, 3, 2, false, false), gemm(3, 4, 2, true, false)]
    );
    // nothing is recorded outside, and a nested recording does not steal the outer one's
    let (_, outer) = record_gemms(|| {
        let _ = x.matmul(&w.value);
        let (_, inner) = record_gemms(|| x.matmul(&w.value));
        assert_eq!(inner.len(), 1);
        let _ = x.matmul(&w.value);
    });
    assert_eq!(outer.len(), 2);
}
