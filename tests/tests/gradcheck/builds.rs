//! The elementwise, broadcasting and layer-norm kernels run on the instruction set found at
//! run time (AVX2 + FMA here) or on baseline x86-64 (`autograd::kernels::elementwise` says
//! why the two agree). This runs one graph through both builds, forward and backward, in f32
//! where the vector code runs, and compares every value and gradient bit for bit. The widths
//! (37 and 8) cover full vectors and their tails; the broadcasts cover every pattern.

use autograd::{Graph, Tensor};
use delayrl_tests::{rng, uniform};

#[test]
fn elementwise_and_layer_norm_builds_agree_bit_for_bit() {
    let mut r = rng(8100);
    let to32 = |x: Tensor<f64>| Tensor::<f32>::from_fn(x.shape(), |i| x.data()[i] as f32);
    for d in [37usize, 8] {
        let x = to32(uniform(&mut r, &[3, 5, d], -2.0, 2.0));
        let row = to32(uniform(&mut r, &[d], 0.5, 1.5));
        let col = to32(uniform(&mut r, &[3, 5, 1], 0.5, 1.5));
        let mid = to32(uniform(&mut r, &[3, 1, d], -1.0, 1.0));
        let (gamma, beta) = (to32(uniform(&mut r, &[d], 0.5, 1.5)), row.clone());
        let cot = to32(uniform(&mut r, &[3, 5, d], -1.0, 1.0));
        let run = || {
            let mut g = Graph::<f32>::new();
            let (xv, rv, cv, mv) = (
                g.input(x.clone()),
                g.input(row.clone()),
                g.input(col.clone()),
                g.input(mid.clone()),
            );
            let (gv, bv) = (g.input(gamma.clone()), g.input(beta.clone()));
            let h = g.layer_norm_last(xv, gv, bv, 1e-5);
            let h = g.gelu(h);
            let h = g.mul(h, rv); // a row repeated over [.., d]
            let h = g.div(h, cv); // a column repeated along the last axis
            let h = g.add(h, mv); // the general pattern
            let t = g.tanh(h);
            let s = g.sigmoid(h);
            let p = g.softplus(h);
            let h = g.maximum(t, s);
            let h = g.minimum(h, p);
            let h = g.sub(h, xv); // same shapes
            let h = g.mul_scalar(h, 0.7);
            let h = g.gelu_erf(h);
            let out = g.data(h).to_vec();
            let c = g.constant(cot.clone());
            let prod = g.mul(h, c);
            let loss = g.sum(prod);
            let grads = g.backward(loss);
            let grad = |v| grads.of_input(v).unwrap().data().to_vec();
            (
                out,
                [grad(xv), grad(rv), grad(cv), grad(mv), grad(gv), grad(bv)],
            )
        };
        let dispatched = run();
        let baseline = autograd::kernels::with_baseline_kernels(run);
        assert!(dispatched.0 == baseline.0, "d = {d}: forward values differ");
        for (k, (a, b)) in dispatched.1.iter().zip(&baseline.1).enumerate() {
            assert!(
                a == b,
                "d = {d}: gradient of input {k} differs between builds"
            );
        }
    }
}
