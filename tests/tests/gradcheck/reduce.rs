//! Reductions over all elements and over each axis (keepdim or not), logsumexp, softmax,
//! log-softmax.

use autograd::{Graph, Var};
use delayrl_tests::{check_grad, distinct, rng, uniform};

const SHAPES: &[&[usize]] = &[&[5], &[2, 3], &[2, 3, 4], &[1, 3, 1], &[2, 1, 2, 3]];

#[test]
fn sum_mean_all() {
    for (i, s) in SHAPES.iter().enumerate() {
        let x = uniform(&mut rng(500 + i as u64), s, -2.0, 2.0);
        check_grad("sum", |g, v| g.sum(v[0]), std::slice::from_ref(&x));
        check_grad("mean", |g, v| g.mean(v[0]), &[x]);
    }
}

#[test]
fn max_min_all() {
    for (i, s) in SHAPES.iter().enumerate() {
        let x = distinct(&mut rng(510 + i as u64), s);
        check_grad("max_all", |g, v| g.max_all(v[0]), std::slice::from_ref(&x));
        check_grad("min_all", |g, v| g.min_all(v[0]), &[x]);
    }
}

type AxisOp = fn(&mut Graph<'_, f64>, Var, usize, bool) -> Var;

fn each_axis(name: &str, f: AxisOp, distinct_values: bool) {
    for (i, s) in SHAPES.iter().enumerate() {
        for axis in 0..s.len() {
            for keepdim in [true, false] {
                let mut r = rng(600 + 10 * i as u64 + axis as u64);
                let x = if distinct_values {
                    distinct(&mut r, s)
                } else {
                    uniform(&mut r, s, -2.0, 2.0)
                };
                check_grad(
                    &format!("{name}(axis {axis}, keepdim {keepdim})"),
                    |g, v| f(g, v[0], axis, keepdim),
                    &[x],
                );
            }
        }
    }
}

#[test]
fn sum_axis() {
    each_axis("sum_axis", |g, x, a, k| g.sum_axis(x, a, k), false);
}
#[test]
fn mean_axis() {
    each_axis("mean_axis", |g, x, a, k| g.mean_axis(x, a, k), false);
}
#[test]
fn max_axis() {
    each_axis("max_axis", |g, x, a, k| g.max_axis(x, a, k), true);
}
#[test]
fn min_axis() {
    each_axis("min_axis", |g, x, a, k| g.min_axis(x, a, k), true);
}
#[test]
fn last_axis_helpers() {
    let x = uniform(&mut rng(650), &[3, 4], -2.0, 2.0);
    check_grad(
        "sum_last",
        |g, v| g.sum_last(v[0]),
        std::slice::from_ref(&x),
    );
    check_grad(
        "mean_last",
        |g, v| g.mean_last(v[0]),
        std::slice::from_ref(&x),
    );
    let d = distinct(&mut rng(651), &[3, 4]);
    check_grad("max_last", |g, v| g.max_last(v[0]), &[d]);
}

fn softmax_family(name: &str, f: fn(&mut Graph<'_, f64>, Var, usize) -> Var) {
    for (i, s) in SHAPES.iter().enumerate() {
        for axis in 0..s.len() {
            // spread of ±4 exercises the max-subtraction path
            let x = uniform(&mut rng(700 + 10 * i as u64 + axis as u64), s, -4.0, 4.0);
            check_grad(
                &format!("{name}(axis {axis})"),
                |g, v| f(g, v[0], axis),
                &[x],
            );
        }
    }
}
#[test]
fn softmax() {
    softmax_family("softmax", |g, x, a| g.softmax(x, a));
}
#[test]
fn log_softmax() {
    softmax_family("log_softmax", |g, x, a| g.log_softmax(x, a));
}
#[test]
fn logsumexp() {
    softmax_family("logsumexp", |g, x, a| g.logsumexp(x, a));
    let x = uniform(&mut rng(760), &[2, 3, 4], -4.0, 4.0);
    check_grad(
        "logsumexp_squeezed",
        |g, v| g.logsumexp_squeezed(v[0], 1),
        &[x],
    );
}
#[test]
fn softmax_with_masked_entries() {
    // −inf entries (a causal or padding mask) get zero probability and zero gradient
    let x = uniform(&mut rng(770), &[3, 4], -2.0, 2.0);
    let mask: Vec<bool> = (0..12).map(|k| k % 4 > k / 4).collect();
    check_grad(
        "softmax_last after masked_fill(−inf)",
        |g, v| {
            let m = g.masked_fill(v[0], &mask, f64::NEG_INFINITY);
            g.softmax_last(m)
        },
        &[x],
    );
}

#[test]
fn layer_norm_last() {
    for (i, dims) in [&[4][..], &[3, 5], &[2, 3, 4], &[2, 1]].iter().enumerate() {
        let mut r = rng(790 + i as u64);
        let d = *dims.last().unwrap();
        let x = uniform(&mut r, dims, -2.0, 2.0);
        let gamma = uniform(&mut r, &[d], 0.5, 1.5);
        let beta = uniform(&mut r, &[d], -0.5, 0.5);
        check_grad(
            "layer_norm_last",
            |g, v| g.layer_norm_last(v[0], v[1], v[2], 1e-5),
            &[x, gamma, beta],
        );
    }
}
