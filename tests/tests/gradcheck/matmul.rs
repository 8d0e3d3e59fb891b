//! Matmul (2-D, batched 3-D, a shared rank-2 side, all four transpose flags) and fused linear.

use autograd::{Graph, Tensor};
use delayrl_tests::{check_grad, rng, uniform};

/// (lhs as stored, rhs as stored, ta, tb)
const CASES: &[(&[usize], &[usize], bool, bool)] = &[
    (&[3, 4], &[4, 5], false, false),
    (&[1, 4], &[4, 1], false, false),
    (&[4, 3], &[4, 5], true, false),
    (&[3, 4], &[5, 4], false, true),
    (&[4, 3], &[5, 4], true, true),
    (&[2, 3, 4], &[2, 4, 5], false, false),
    (&[2, 4, 3], &[2, 5, 4], true, true),
    (&[2, 3, 4], &[2, 5, 4], false, true),
    (&[2, 4, 3], &[2, 4, 5], true, false),
    (&[2, 3, 4], &[4, 5], false, false),
    (&[3, 4], &[2, 4, 5], false, false),
    (&[1, 3, 4], &[3, 4, 2], false, false),
    (&[3, 2, 4], &[2, 4], false, true),
    (&[2, 2], &[2, 2], false, false),
];

#[test]
fn matmul_all_layouts() {
    for (i, &(sa, sb, ta, tb)) in CASES.iter().enumerate() {
        let mut r = rng(800 + i as u64);
        let a = uniform(&mut r, sa, -1.0, 1.0);
        let b = uniform(&mut r, sb, -1.0, 1.0);
        check_grad(
            &format!("matmul_t(ta={ta}, tb={tb})"),
            |g, v| g.matmul_t(v[0], v[1], ta, tb),
            &[a, b],
        );
    }
}

#[test]
fn matmul_named_variants() {
    let mut r = rng(850);
    let a = uniform(&mut r, &[3, 4], -1.0, 1.0);
    let b = uniform(&mut r, &[5, 4], -1.0, 1.0);
    let c = uniform(&mut r, &[3, 5], -1.0, 1.0);
    check_grad("matmul_nt", |g, v| g.matmul_nt(v[0], v[1]), &[a.clone(), b]);
    check_grad("matmul_tn", |g, v| g.matmul_tn(v[0], v[1]), &[a.clone(), c]);
    // the same Var on both sides: x·xᵀ
    check_grad("matmul_nt(x, x)", |g, v| g.matmul_nt(v[0], v[0]), &[a]);
}

#[test]
fn linear() {
    let cases: &[(&[usize], usize, bool)] = &[
        (&[3, 4], 5, true),
        (&[3, 4], 5, false),
        (&[4], 2, true),
        (&[2, 3, 4], 3, true),
        (&[1, 1], 1, true),
    ];
    for (i, &(sx, d_out, bias)) in cases.iter().enumerate() {
        let mut r = rng(900 + i as u64);
        let d_in = *sx.last().unwrap();
        let x = uniform(&mut r, sx, -1.0, 1.0);
        let w = uniform(&mut r, &[d_in, d_out], -1.0, 1.0);
        let b = uniform(&mut r, &[d_out], -1.0, 1.0);
        if bias {
            check_grad(
                "linear",
                |g, v| g.linear(v[0], v[1], Some(v[2])),
                &[x, w, b],
            );
        } else {
            check_grad(
                "linear (no bias)",
                |g, v| g.linear(v[0], v[1], None),
                &[x, w],
            );
        }
    }
}

/// N linear layers in one op (ensembles): a shared input `[B, d_in]` (its gradient sums the
/// members') and a per-member input `[N, B, d_in]`, with and without biases; and the result
/// equals N separate `linear` calls.
#[test]
fn ensemble_linear() {
    let cases: &[(&[usize], usize, usize, bool)] = &[
        (&[3, 4], 2, 5, true),
        (&[3, 4], 3, 2, false),
        (&[2, 3, 4], 2, 5, true),
        (&[3, 1, 2], 3, 1, true),
    ];
    for (i, &(sx, members, d_out, bias)) in cases.iter().enumerate() {
        let mut r = rng(960 + i as u64);
        let d_in = *sx.last().unwrap();
        let x = uniform(&mut r, sx, -1.0, 1.0);
        let w = uniform(&mut r, &[members, d_in, d_out], -1.0, 1.0);
        let b = uniform(&mut r, &[members, 1, d_out], -1.0, 1.0);
        let mut inputs = vec![x.clone(), w.clone()];
        if bias {
            inputs.push(b.clone());
        }
        check_grad(
            "ensemble_linear",
            |g, v| g.ensemble_linear(v[0], v[1], bias.then(|| v[2])),
            &inputs,
        );
        // member m is `linear` with W_m, b_m on its input
        let mut g = Graph::inference();
        let (xv, wv, bv) = (
            g.constant(x.clone()),
            g.constant(w.clone()),
            g.constant(b.clone()),
        );
        let y = g.ensemble_linear(xv, wv, bias.then_some(bv));
        let rows = if sx.len() == 2 { sx[0] } else { sx[1] };
        let slice = |t: &Tensor<f64>, m: usize, dims: [usize; 2]| {
            let n = dims[0] * dims[1];
            Tensor::from_vec(dims, t.data()[m * n..(m + 1) * n].to_vec())
        };
        for m in 0..members {
            let xi = if sx.len() == 2 {
                x.clone()
            } else {
                slice(&x, m, [rows, d_in])
            };
            let mut h = Graph::inference();
            let (xv, wv) = (h.constant(xi), h.constant(slice(&w, m, [d_in, d_out])));
            let bv = h.constant(Tensor::from_vec(
                [d_out],
                b.data()[m * d_out..(m + 1) * d_out].to_vec(),
            ));
            let yi = h.linear(xv, wv, bias.then_some(bv));
            let got = &g.data(y)[m * rows * d_out..(m + 1) * rows * d_out];
            for (a, e) in got.iter().zip(h.data(yi)) {
                assert!((a - e).abs() < 1e-12, "member {m}: {a} vs {e}");
            }
        }
    }
}

/// A linear layer over `[constant | x | constant | y]` (a critic's observation beside its
/// action): only the parts that take a gradient get one, straight from their rows of the
/// weight. Checked with the concatenation also used elsewhere (its own gradient adds to the
/// parts), batched 3-D input, and a concatenation along another axis (the general path).
#[test]
fn linear_over_a_concatenation_with_constant_parts() {
    let mut r = rng(1450);
    let obs = uniform(&mut r, &[4, 5], -1.0, 1.0);
    let other = uniform(&mut r, &[4, 2], -1.0, 1.0);
    let inputs = [
        uniform(&mut r, &[4, 3], -1.0, 1.0),
        uniform(&mut r, &[4, 1], -1.0, 1.0),
        uniform(&mut r, &[11, 6], -0.8, 0.8),
        uniform(&mut r, &[6], -0.3, 0.3),
        uniform(&mut r, &[11, 2], -0.8, 0.8),
    ];
    check_grad(
        "linear([obs | x | other | y]) twice, plus tanh of the concatenation",
        |g, v| {
            let (c1, c2) = (g.constant(obs.clone()), g.constant(other.clone()));
            let sa = g.concat_last(&[c1, v[0], c2, v[1]]);
            let q1 = g.linear(sa, v[2], Some(v[3]));
            let q2 = g.linear(sa, v[4], None);
            let t = g.tanh(sa);
            let (s1, s2, s3) = (g.sum(q1), g.sum(q2), g.sum(t));
            let s = g.add(s1, s2);
            g.add(s, s3)
        },
        &inputs,
    );
    let seq_obs = uniform(&mut r, &[2, 3, 5], -1.0, 1.0);
    check_grad(
        "linear([obs | x]) on [B, T, d]",
        |g, v| {
            let c = g.constant(seq_obs.clone());
            let sa = g.concat_last(&[c, v[0]]);
            g.linear(sa, v[1], Some(v[2]))
        },
        &[
            uniform(&mut r, &[2, 3, 2], -1.0, 1.0),
            uniform(&mut r, &[7, 4], -0.8, 0.8),
            uniform(&mut r, &[4], -0.3, 0.3),
        ],
    );
    let rows_obs = uniform(&mut r, &[2, 3], -1.0, 1.0);
    check_grad(
        "linear over a concatenation of rows (axis 0)",
        |g, v| {
            let c = g.constant(rows_obs.clone());
            let x = g.concat(&[c, v[0]], 0);
            g.linear(x, v[1], None)
        },
        &[
            uniform(&mut r, &[2, 3], -1.0, 1.0),
            uniform(&mut r, &[3, 4], -0.8, 0.8),
        ],
    );
}
