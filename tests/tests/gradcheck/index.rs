//! Shape and indexing ops, and the fused losses.

use autograd::Tensor;
use delayrl_tests::{check_grad, rng, uniform};
use rand::RngExt;

#[test]
fn reshape_squeeze_unsqueeze() {
    let x = uniform(&mut rng(1000), &[2, 3, 2], -1.0, 1.0);
    check_grad(
        "reshape",
        |g, v| g.reshape(v[0], [3, 4]),
        std::slice::from_ref(&x),
    );
    check_grad(
        "reshape to rank 4",
        |g, v| g.reshape(v[0], [1, 2, 6, 1]),
        std::slice::from_ref(&x),
    );
    check_grad(
        "unsqueeze+squeeze",
        |g, v| {
            let u = g.unsqueeze(v[0], 1);
            let e = g.exp(u);
            g.squeeze(e, 1)
        },
        &[x],
    );
    // reshape followed by a fan-out: both consumers' gradients must reach x
    let y = uniform(&mut rng(1001), &[6], -1.0, 1.0);
    check_grad(
        "reshape fan-out",
        |g, v| {
            let r = g.reshape(v[0], [2, 3]);
            let t = g.tanh(r);
            let s = g.reshape(v[0], [3, 2]);
            let m = g.matmul(t, s);
            g.mul(m, m)
        },
        &[y],
    );
}

#[test]
fn permute_transpose() {
    let cases: &[(&[usize], &[usize])] = &[
        (&[3, 4], &[1, 0]),
        (&[2, 3, 4], &[2, 0, 1]),
        (&[2, 3, 4], &[0, 2, 1]),
        (&[2, 3, 2, 2], &[0, 2, 1, 3]),
        (&[2, 1, 3, 2], &[3, 2, 1, 0]),
    ];
    for (i, &(s, p)) in cases.iter().enumerate() {
        let x = uniform(&mut rng(1100 + i as u64), s, -1.0, 1.0);
        check_grad(&format!("permute {p:?}"), |g, v| g.permute(v[0], p), &[x]);
    }
    let x = uniform(&mut rng(1110), &[2, 3, 4], -1.0, 1.0);
    check_grad("transpose(0, 2)", |g, v| g.transpose(v[0], 0, 2), &[x]);
}

#[test]
fn concat_stack() {
    let mut r = rng(1200);
    for axis in 0..3 {
        let mut dims = [2, 3, 2];
        let a = uniform(&mut r, &dims, -1.0, 1.0);
        dims[axis] = 1;
        let b = uniform(&mut r, &dims, -1.0, 1.0);
        dims[axis] = 3;
        let c = uniform(&mut r, &dims, -1.0, 1.0);
        check_grad(
            &format!("concat(axis {axis})"),
            |g, v| g.concat(&[v[0], v[1], v[2]], axis),
            &[a, b, c],
        );
    }
    let a = uniform(&mut r, &[3, 2], -1.0, 1.0);
    let b = uniform(&mut r, &[3, 4], -1.0, 1.0);
    check_grad(
        "concat_last with a repeated input",
        |g, v| g.concat_last(&[v[0], v[1], v[0]]),
        &[a, b],
    );
    for axis in 0..3 {
        let a = uniform(&mut r, &[2, 3], -1.0, 1.0);
        let b = uniform(&mut r, &[2, 3], -1.0, 1.0);
        check_grad(
            &format!("stack(axis {axis})"),
            |g, v| g.stack(&[v[0], v[1]], axis),
            &[a, b],
        );
    }
}

#[test]
fn narrow() {
    let x = uniform(&mut rng(1300), &[3, 4, 5], -1.0, 1.0);
    for (axis, start, len) in [(0, 1, 2), (1, 0, 1), (2, 2, 3), (2, 0, 5)] {
        check_grad(
            &format!("narrow(axis {axis}, {start}..{})", start + len),
            |g, v| g.narrow(v[0], axis, start, len),
            std::slice::from_ref(&x),
        );
    }
    check_grad("narrow_last", |g, v| g.narrow_last(v[0], 1, 2), &[x]);
}

#[test]
fn gather() {
    let mut r = rng(1400);
    // Q(s, a): one action per row
    let q = uniform(&mut r, &[4, 3], -1.0, 1.0);
    let actions = [2, 0, 2, 1];
    check_grad(
        "gather_last (Q(s,a))",
        |g, v| g.gather_last(v[0], &actions),
        &[q],
    );
    // along axis 0 and 1 of a rank-3 tensor, with repeated indices (gradients accumulate)
    let x = uniform(&mut r, &[2, 3, 2], -1.0, 1.0);
    let idx0: Vec<usize> = (0..3 * 3 * 2).map(|k| (k * 7 + 1) % 2).collect(); // [3, 3, 2]
    check_grad(
        "gather(axis 0)",
        |g, v| g.gather(v[0], 0, &idx0),
        std::slice::from_ref(&x),
    );
    let idx1: Vec<usize> = (0..2 * 4 * 2).map(|k| (k * 5) % 3).collect(); // [2, 4, 2]
    check_grad(
        "gather(axis 1)",
        |g, v| g.gather(v[0], 1, &idx1),
        std::slice::from_ref(&x),
    );
    let idx2: Vec<usize> = (0..2 * 3).map(|k| k % 2).collect(); // [2, 3, 1]
    check_grad("gather(axis 2)", |g, v| g.gather(v[0], 2, &idx2), &[x]);
}

#[test]
fn index_select() {
    let mut r = rng(1500);
    let table = uniform(&mut r, &[5, 3], -1.0, 1.0);
    check_grad(
        "index_rows (mini-batch rows)",
        |g, v| g.index_rows(v[0], &[4, 0, 4, 2]),
        &[table],
    );
    let x = uniform(&mut r, &[2, 4, 3], -1.0, 1.0);
    check_grad(
        "index_select(axis 1)",
        |g, v| g.index_select(v[0], 1, &[3, 3, 0]),
        std::slice::from_ref(&x),
    );
    check_grad(
        "index_select(axis 2)",
        |g, v| g.index_select(v[0], 2, &[1]),
        &[x],
    );
}

#[test]
fn where_masked_fill() {
    let mut r = rng(1600);
    for dims in [&[6][..], &[2, 3], &[2, 2, 2]] {
        let n: usize = dims.iter().product();
        let mask: Vec<bool> = (0..n).map(|_| r.random_bool(0.5)).collect();
        let a = uniform(&mut r, dims, -1.0, 1.0);
        let b = uniform(&mut r, dims, -1.0, 1.0);
        check_grad("where", |g, v| g.where_(&mask, v[0], v[1]), &[a.clone(), b]);
        check_grad("masked_fill", |g, v| g.masked_fill(v[0], &mask, 3.0), &[a]);
    }
}

#[test]
fn heads_and_broadcast_to() {
    let x = uniform(&mut rng(1700), &[2, 3, 4], -1.0, 1.0);
    check_grad(
        "split_heads",
        |g, v| g.split_heads(v[0], 2),
        std::slice::from_ref(&x),
    );
    check_grad(
        "merge_heads(split_heads)",
        |g, v| {
            let s = g.split_heads(v[0], 4);
            let t = g.tanh(s);
            g.merge_heads(t, 4)
        },
        &[x],
    );
    let r = uniform(&mut rng(1701), &[1, 3], -1.0, 1.0);
    check_grad("broadcast_to", |g, v| g.broadcast_to(v[0], [2, 2, 3]), &[r]);
}

#[test]
fn one_hot_is_a_constant() {
    let mut g = autograd::Graph::<f64>::new();
    let oh = g.one_hot(&[2, 0], 3);
    assert_eq!(g.value(oh).data(), &[0.0, 0.0, 1.0, 1.0, 0.0, 0.0]);
    // used as a selector it routes the gradient like gather
    let q = uniform(&mut rng(1800), &[2, 3], -1.0, 1.0);
    check_grad(
        "sum_last(q * one_hot)",
        |g, v| {
            let oh = g.one_hot(&[2, 0], 3);
            let m = g.mul(v[0], oh);
            g.sum_last(m)
        },
        &[q],
    );
}

#[test]
fn mse_huber() {
    let mut r = rng(1900);
    for dims in [&[5][..], &[3, 2], &[2, 2, 2]] {
        let p = uniform(&mut r, dims, -2.0, 2.0);
        let t = uniform(&mut r, dims, -2.0, 2.0);
        check_grad("mse", |g, v| g.mse(v[0], v[1]), &[p.clone(), t.clone()]);
        // keep |p − t| at least 0.05 from ±delta, where Huber switches branch
        let delta = 1.0;
        let t2 = Tensor::from_fn(p.shape(), |k| {
            let d = p.data()[k] - t.data()[k];
            if (d.abs() - delta).abs() < 0.05 {
                p.data()[k] - 1.5 * d
            } else {
                t.data()[k]
            }
        });
        check_grad("huber", |g, v| g.huber(v[0], v[1], delta), &[p, t2]);
    }
}
