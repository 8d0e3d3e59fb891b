//! The belief transformer's training step (forward + backward + AdamW) and its per-step
//! inference (one view → Δ forecasts) at the shapes of benches/python/bench_belief_transformer.py:
//! `belief_step vdpo|dfbt32|dfbt128|ci [repeats [steps]]`. Prints one JSON line (µs per call), with
//! the step's matmul floor: every GEMM of the step run back to back through faer, timed
//! interleaved with the steps (step, floor, step, floor, …).
use autograd::kernels::matmul::{GemmShape, MatOperand, gemm, record_gemms};
use autograd::{Graph, Tensor};
use nn::{AdamConfig, Module, Optimizer};
use rand::{RngExt, SeedableRng};
use rl::belief::{BeliefConfig, BeliefKind, Forecaster, Windows};

fn main() {
    let shape = std::env::args().nth(1).unwrap_or_else(|| "vdpo".into());
    let repeats: usize = std::env::args().nth(2).map_or(10, |r| r.parse().unwrap());
    // (layers, heads, d, ff, Δ, batch): the Python script's shapes; state 11, action 3
    let (layers, heads, d, ff, delay, batch) = match shape.as_str() {
        "vdpo" => (3, 1, 256, 256, 25, 256),
        "dfbt32" => (3, 1, 256, 256, 32, 256),
        "dfbt128" => (10, 4, 256, 256, 128, 256),
        "ci" => (2, 2, 64, 128, 32, 128),
        "pendulum5" => (2, 1, 64, 128, 5, 256),
        other => panic!("unknown shape {other}"),
    };
    let (sd, ad) = (11, 3);
    let cfg = BeliefConfig {
        kind: BeliefKind::Transformer,
        delay,
        state_dim: sd,
        action_dim: ad,
        ae_hidden: d,
        latent: d,
        d_model: d,
        layers,
        heads,
        d_ff: ff,
        dropout: 0.0,
        dynamics_hidden: vec![],
    };
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(0);
    let mut model: Forecaster = Forecaster::new(&cfg, &mut rng);
    let mut r = || rng.random::<f32>() - 0.5;
    let w = Windows {
        s0: Tensor::from_fn([batch, sd], |_| r()),
        prev: Tensor::from_fn([batch, sd], |_| r()),
        actions: Tensor::from_fn([batch, delay, ad], |_| r()),
        targets: Tensor::from_fn([batch, delay, sd], |_| r()),
        mask: Tensor::from_fn([batch, delay, sd], |_| 1.0),
        lengths: vec![delay; batch],
    };
    let mut opt = nn::Adam::new(&model, AdamConfig::adamw(1e-4, 1e-4));
    let mut step = || {
        let grads = {
            let mut g = Graph::new();
            let loss = model.loss(&mut g, &w, None);
            g.backward(loss)
        };
        opt.step(&mut model, &grads);
    };
    for _ in 0..2 {
        step();
    }
    // `belief_step SHAPE N steps`: N training steps and nothing else (for a profiler);
    // `belief_step SHAPE N bits`: then a hash of every weight's bits (to check that a change
    // to the kernels leaves training bit-identical)
    match std::env::args().nth(3).as_deref() {
        Some("steps") => {
            for _ in 0..repeats {
                step();
            }
            return;
        }
        Some("bits") => {
            for _ in 0..repeats {
                step();
            }
            let mut hash = 0xcbf2_9ce4_8422_2325u64; // FNV-1a over the weights' bits
            model.visit(&mut |p| {
                for x in p.value.data() {
                    hash = (hash ^ u64::from(x.to_bits())).wrapping_mul(0x0100_0000_01b3);
                }
            });
            println!(
                "{{\"shape\": \"{shape}\", \"steps\": {}, \"weights_fnv\": \"{hash:016x}\"}}",
                repeats + 2
            );
            return;
        }
        _ => {}
    }
    // the step's matmul floor: every product its tape ran through faer (recorded), plus the
    // attention's per-(sequence, head) products, which our fused kernel computes in direct
    // loops (forward Q·Kᵀ and P·V; backward dV = Pᵀ·dC, dP = dC·Vᵀ, dQ = dS·K, dK = dSᵀ·Q),
    // run back to back through faer alone at the same shapes
    let ((), gemms) = record_gemms(&mut step);
    let (t, dh) = (delay, d / heads);
    let mut attention = Vec::new();
    for _ in 0..layers * batch * heads {
        for (m, k, n, ta, tb) in [
            (t, dh, t, false, true),
            (t, t, dh, false, false),
            (t, t, dh, true, false),
            (t, dh, t, false, true),
            (t, t, dh, false, false),
            (t, t, dh, true, false),
        ] {
            attention.push(GemmShape { m, k, n, ta, tb });
        }
    }
    let (dense_pass, attention_pass) = (GemmPass::new(&gemms), GemmPass::new(&attention));
    let (mut train, mut dense, mut attn) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..repeats {
        let t = std::time::Instant::now();
        step();
        train.push(t.elapsed().as_secs_f64() * 1e6);
        let t = std::time::Instant::now();
        dense_pass.run();
        dense.push(t.elapsed().as_secs_f64() * 1e6);
        let t = std::time::Instant::now();
        attention_pass.run();
        attn.push(t.elapsed().as_secs_f64() * 1e6);
    }
    // per round: the step over its dense GEMMs alone, and over dense + attention products
    let over_dense: Vec<f64> = train.iter().zip(&dense).map(|(a, b)| a / b).collect();
    let over_all: Vec<f64> = (0..repeats)
        .map(|i| train[i] / (dense[i] + attn[i]))
        .collect();
    let gflop = |g: &[GemmShape]| g.iter().map(|g| g.flops()).sum::<u64>() as f64 / 1e9;
    let one_s = Tensor::from_fn([1, sd], |_| 0.1f32);
    let one_a = Tensor::from_fn([1, delay, ad], |i| (i as f32 * 0.01).sin());
    let mut infer = Vec::new();
    for k in 0..(repeats * 10).max(20) {
        let t = std::time::Instant::now();
        let mut g = Graph::inference();
        let (s, a) = (g.constant_ref(&one_s), g.constant_ref(&one_a));
        let out = model.forecast(&mut g, s, a, None);
        std::hint::black_box(g.data(out)[0]);
        if k >= 3 {
            infer.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    let stats = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        serde_json::json!({"median": v[v.len() / 2], "min": v[0]})
    };
    println!(
        "{}",
        serde_json::json!({
            "bench": "belief_transformer", "engine": "delayrl", "shape": shape,
            "threads": rayon::current_num_threads(), "params": model.num_params(),
            "train_step_us": stats(train), "infer_one_us": stats(infer),
            "dense_gemms": gemms.len(), "dense_gflop": gflop(&gemms),
            "dense_floor_us": stats(dense.clone()),
            "attention_products": attention.len(), "attention_gflop": gflop(&attention),
            "attention_faer_us": stats(attn),
            // what the buffer pool holds after the steps: about what one step's tape frees
            "pool_retained_mb": autograd::pool::retained_bytes::<f32>() as f64 / 1e6,
            "pool_bound_mb": autograd::pool::bound_bytes::<f32>() as f64 / 1e6,
            "train_over_dense_floor": stats(over_dense),
            "train_over_dense_plus_attention": stats(over_all),
        })
    );
}

/// One distinct product's operands and output.
type GemmBufs = (GemmShape, Vec<f32>, Vec<f32>, std::cell::RefCell<Vec<f32>>);

/// Products run back to back through faer, one operand set per distinct shape.
struct GemmPass {
    order: Vec<usize>,
    bufs: Vec<GemmBufs>,
}

impl GemmPass {
    fn new(gemms: &[GemmShape]) -> Self {
        let mut distinct: Vec<GemmShape> = gemms.to_vec();
        distinct.sort();
        distinct.dedup();
        let bufs = distinct
            .iter()
            .map(|g| {
                let a = (0..g.m * g.k).map(|i| (i % 7) as f32 * 0.1).collect();
                let b = (0..g.k * g.n).map(|i| (i % 5) as f32 * 0.1).collect();
                (*g, a, b, std::cell::RefCell::new(vec![0f32; g.m * g.n]))
            })
            .collect();
        let order = gemms
            .iter()
            .map(|g| distinct.binary_search(g).unwrap())
            .collect();
        GemmPass { order, bufs }
    }
    fn run(&self) {
        for &i in &self.order {
            let (g, a, b, c) = &self.bufs[i];
            let (ar, ac) = if g.ta { (g.k, g.m) } else { (g.m, g.k) };
            let (br, bc) = if g.tb { (g.n, g.k) } else { (g.k, g.n) };
            gemm(
                &mut c.borrow_mut(),
                false,
                MatOperand::new(a, ar, ac, g.ta),
                MatOperand::new(b, br, bc, g.tb),
                1.0,
            );
        }
    }
}
