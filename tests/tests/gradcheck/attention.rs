//! The fused multi-head attention op (`Graph::attention`): gradients of q, k and v against
//! finite differences, and values against the unfused composition (split heads, Q·Kᵀ, scale,
//! mask, softmax, ·V, merge heads), at shapes that exercise every path of its kernels:
//! self and cross, one head and several, head widths below, at and above the 16-lane block
//! (3, 16, 17), query counts that are and are not multiples of the 4-row block, a shared
//! causal mask, a per-head padding mask with a fully hidden query row, and q = k = v.

use autograd::{Graph, Tensor, Var};
use delayrl_tests::{check_grad, rng, uniform};

/// The same attention from the unfused ops; q `[B, Tq, H·dh]`, k and v `[B, Tk, H·dh]`.
fn unfused(
    g: &mut Graph<'_, f64>,
    (q, k, v): (Var, Var, Var),
    heads: usize,
    scale: f64,
    mask: Option<Var>,
) -> Var {
    let (q, k, v) = (
        g.split_heads(q, heads),
        g.split_heads(k, heads),
        g.split_heads(v, heads),
    );
    let scores = g.matmul_nt(q, k);
    let scores = g.mul_scalar(scores, scale);
    let scores = match mask {
        Some(m) => g.add(scores, m),
        None => scores,
    };
    let p = g.softmax_last(scores);
    let ctx = g.matmul(p, v);
    g.merge_heads(ctx, heads)
}

/// Which mask a case uses.
#[derive(Clone, Copy, Debug)]
enum Mask {
    None,
    /// `[Tq, Tk]`, key j hidden from query i when j > i.
    Causal,
    /// `[B·H, Tq, Tk]`: random hidden keys, and query 0 of head (0, 0) sees no key at all.
    Padding,
}

fn mask_tensor(
    kind: Mask,
    b: usize,
    h: usize,
    tq: usize,
    tk: usize,
    seed: u64,
) -> Option<Tensor<f64>> {
    let hidden = f64::NEG_INFINITY;
    match kind {
        Mask::None => None,
        Mask::Causal => Some(Tensor::from_fn([tq, tk], |e| {
            if e % tk > e / tk { hidden } else { 0.0 }
        })),
        Mask::Padding => {
            let mut r = rng(seed);
            let u = uniform(&mut r, &[b * h, tq, tk], 0.0, 1.0);
            Some(Tensor::from_fn([b * h, tq, tk], |e| {
                let fully_hidden_row = e < tk;
                if fully_hidden_row || u.data()[e] < 0.3 {
                    hidden
                } else {
                    0.0
                }
            }))
        }
    }
}

/// (batch, heads, Tq, Tk, dh, mask)
const CASES: [(usize, usize, usize, usize, usize, Mask); 7] = [
    (2, 2, 3, 3, 3, Mask::None),
    (1, 1, 5, 5, 2, Mask::Causal),
    (2, 3, 2, 4, 3, Mask::Padding),
    (1, 2, 5, 3, 16, Mask::None),
    (2, 1, 4, 6, 17, Mask::Padding),
    (1, 2, 6, 6, 4, Mask::Causal),
    (1, 1, 1, 1, 1, Mask::None),
];

#[test]
fn fused_attention_gradients() {
    for (case, &(b, h, tq, tk, dh, mask)) in CASES.iter().enumerate() {
        let mut r = rng(7000 + case as u64);
        let d = h * dh;
        let q = uniform(&mut r, &[b, tq, d], -1.0, 1.0);
        let k = uniform(&mut r, &[b, tk, d], -1.0, 1.0);
        let v = uniform(&mut r, &[b, tk, d], -1.0, 1.0);
        let m = mask_tensor(mask, b, h, tq, tk, 7100 + case as u64);
        let scale = 1.0 / (dh as f64).sqrt();
        check_grad(
            &format!("attention b{b} h{h} tq{tq} tk{tk} dh{dh} {mask:?}"),
            |g, x| {
                let m = m.clone().map(|m| g.constant(m));
                g.attention(x[0], x[1], x[2], h, scale, m)
            },
            &[q, k, v],
        );
    }
}

#[test]
fn fused_attention_gradients_when_q_k_v_are_one_tensor() {
    // self-attention without projections: all three gradients land in one slot
    let mut r = rng(7200);
    let x = uniform(&mut r, &[2, 4, 6], -1.0, 1.0);
    check_grad(
        "attention(x, x, x), causal",
        |g, v| {
            let m = g.constant(mask_tensor(Mask::Causal, 2, 2, 4, 4, 0).unwrap());
            g.attention(v[0], v[0], v[0], 2, 0.5, Some(m))
        },
        &[x],
    );
}

#[test]
fn fused_attention_equals_the_unfused_composition() {
    for (case, &(b, h, tq, tk, dh, mask)) in CASES.iter().enumerate() {
        let mut r = rng(7300 + case as u64);
        let d = h * dh;
        let q = uniform(&mut r, &[b, tq, d], -2.0, 2.0);
        let k = uniform(&mut r, &[b, tk, d], -2.0, 2.0);
        let v = uniform(&mut r, &[b, tk, d], -2.0, 2.0);
        let m = mask_tensor(mask, b, h, tq, tk, 7400 + case as u64);
        let scale = 1.0 / (dh as f64).sqrt();
        let mut g = Graph::inference();
        let qkv = (g.constant(q), g.constant(k), g.constant(v));
        let mv = m.map(|m| g.constant(m));
        let fused = g.attention(qkv.0, qkv.1, qkv.2, h, scale, mv);
        let reference = unfused(&mut g, qkv, h, scale, mv);
        assert_eq!(g.shape(fused), g.shape(reference));
        for (i, (a, e)) in g.data(fused).iter().zip(g.data(reference)).enumerate() {
            assert!(
                (a - e).abs() <= 1e-12 * (1.0 + e.abs()),
                "case {case}: element {i}: fused {a} vs unfused {e}"
            );
        }
        if matches!(mask, Mask::Padding) {
            // query 0 of sequence 0 sees no key in head 0: its context is exactly zero
            assert!(g.data(fused)[..dh].iter().all(|&c| c == 0.0));
        }
    }
}

#[test]
fn fused_attention_f32_is_deterministic_and_close_to_f64() {
    // the f32 path runs the vectorised kernels; two runs agree bit for bit, and the values
    // agree with the f64 op to f32 precision
    let mut r = rng(7500);
    let (b, h, t, dh) = (3, 4, 16, 32);
    let q = uniform(&mut r, &[b, t, h * dh], -1.0, 1.0);
    let k = uniform(&mut r, &[b, t, h * dh], -1.0, 1.0);
    let v = uniform(&mut r, &[b, t, h * dh], -1.0, 1.0);
    let to32 = |x: &Tensor<f64>| Tensor::<f32>::from_fn(x.shape(), |i| x.data()[i] as f32);
    let run32 = || {
        let mut g = Graph::<f32>::inference();
        let (qv, kv, vv) = (
            g.constant(to32(&q)),
            g.constant(to32(&k)),
            g.constant(to32(&v)),
        );
        let out = g.attention(qv, kv, vv, h, 0.25, None);
        g.data(out).to_vec()
    };
    let (first, second) = (run32(), run32());
    assert_eq!(first, second);
    let mut g = Graph::<f64>::inference();
    let (qv, kv, vv) = (
        g.constant(q.clone()),
        g.constant(k.clone()),
        g.constant(v.clone()),
    );
    let out = g.attention(qv, kv, vv, h, 0.25, None);
    for (a, e) in first.iter().zip(g.data(out)) {
        assert!((*a as f64 - e).abs() < 1e-5, "{a} vs {e}");
    }
}

#[test]
#[should_panic(expected = "attention: mask [3, 3] vs q [2, 4, 6]")]
fn fused_attention_rejects_a_wrong_mask_shape_by_name() {
    let mut g = Graph::<f64>::inference();
    let x = g.constant(Tensor::zeros([2, 4, 6]));
    let m = g.constant(Tensor::zeros([3, 3]));
    g.attention(x, x, x, 2, 1.0, Some(m));
}

/// The output of an f32 attention and the gradients of Σ out ⊙ cot by q, k and v.
type Outputs = (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>);

fn f32_attention(
    q: &Tensor<f32>,
    k: &Tensor<f32>,
    v: &Tensor<f32>,
    cot: &Tensor<f32>,
    heads: usize,
    scale: f32,
    mask: Option<Tensor<f32>>,
) -> Outputs {
    let mut g = Graph::<f32>::new();
    let (qv, kv, vv) = (g.input(q.clone()), g.input(k.clone()), g.input(v.clone()));
    let mv = mask.map(|m| g.constant(m));
    let out = g.attention(qv, kv, vv, heads, scale, mv);
    let values = g.data(out).to_vec();
    let c = g.constant(cot.clone());
    let prod = g.mul(out, c);
    let loss = g.sum(prod);
    let grads = g.backward(loss);
    let grad = |x| grads.of_input(x).unwrap().data().to_vec();
    (values, grad(qv), grad(kv), grad(vv))
}

/// The attention kernels run on the instruction set found at run time (AVX2 here) or on
/// baseline x86-64; both builds must give the same bits, forward and backward, in f32 where
/// the vector code runs. Shapes cover full 16-lane blocks and 4-row blocks and their tails.
#[test]
fn fused_attention_builds_agree_bit_for_bit() {
    let mut r = rng(7600);
    for (b, h, tq, tk, dh, mask) in [
        (3, 4, 16, 16, 32, Mask::Causal),
        (2, 3, 5, 7, 17, Mask::Padding),
    ] {
        let d = h * dh;
        let to32 = |x: Tensor<f64>| Tensor::<f32>::from_fn(x.shape(), |i| x.data()[i] as f32);
        let q = to32(uniform(&mut r, &[b, tq, d], -1.0, 1.0));
        let k = to32(uniform(&mut r, &[b, tk, d], -1.0, 1.0));
        let v = to32(uniform(&mut r, &[b, tk, d], -1.0, 1.0));
        let cot = to32(uniform(&mut r, &[b, tq, d], -1.0, 1.0));
        let m = mask_tensor(mask, b, h, tq, tk, 7700).map(to32);
        let run = || f32_attention(&q, &k, &v, &cot, h, 0.3, m.clone());
        let dispatched = run();
        let baseline = autograd::kernels::with_baseline_kernels(run);
        assert!(
            dispatched == baseline,
            "b{b} h{h} tq{tq} tk{tk} dh{dh}: builds differ"
        );
    }
}

/// The kernels skip the keys a mask hides (−inf: exact zeros of the softmax). Skipping must
/// change no bit: the same attention with every −inf replaced by −1e30 (finite, so no key is
/// skipped, and its probability still underflows to exactly 0) gives the same values and
/// gradients. Covers a shared causal mask and per-head causal + padding masks, at lengths that
/// leave partial 4-row and 16-lane blocks at the span edges, in both builds.
#[test]
fn skipping_masked_keys_changes_no_bit() {
    let mut r = rng(7800);
    for (b, h, t, dh, per_head) in [(3, 2, 40, 20, false), (2, 3, 37, 17, true)] {
        let d = h * dh;
        let to32 = |x: Tensor<f64>| Tensor::<f32>::from_fn(x.shape(), |i| x.data()[i] as f32);
        let q = to32(uniform(&mut r, &[b, t, d], -2.0, 2.0));
        let k = to32(uniform(&mut r, &[b, t, d], -2.0, 2.0));
        let v = to32(uniform(&mut r, &[b, t, d], -1.0, 1.0));
        let cot = to32(uniform(&mut r, &[b, t, d], -1.0, 1.0));
        let u = uniform(&mut r, &[b * h, t, t], 0.0, 1.0);
        // causal; per head also hides random keys (never key 0, so no query sees nothing)
        let hidden = |e: usize| {
            let (i, j) = ((e / t) % t, e % t);
            j > i || (per_head && j > 0 && u.data()[e] < 0.25)
        };
        let mask = |fill: f32| {
            let shape: &[usize] = if per_head { &[b * h, t, t] } else { &[t, t] };
            Tensor::<f32>::from_fn(shape, |e| if hidden(e) { fill } else { 0.0 })
        };
        let run = |m: Tensor<f32>| f32_attention(&q, &k, &v, &cot, h, 0.4, Some(m));
        let skipped = run(mask(f32::NEG_INFINITY));
        let visited = run(mask(-1e30));
        assert!(
            skipped == visited,
            "b{b} h{h} t{t} dh{dh} per_head {per_head}: skipping hidden keys changed the result"
        );
        let baseline = autograd::kernels::with_baseline_kernels(|| run(mask(f32::NEG_INFINITY)));
        assert!(skipped == baseline, "b{b} h{h} t{t}: builds differ");
    }
}
