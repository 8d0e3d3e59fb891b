//! Matmul (2-D, batched 3-D, a shared rank-2 side, all four transpose flags) and fused linear.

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
