//! One gradient step of the offline learners (algorithms.md §15), side by side with CORL-style
//! PyTorch versions of the same updates (benches/python/bench_offline_updates.py): f32, one
//! thread, batch 256, Hopper shapes (obs 11, act 3, box [−1, 1]), states already normalised,
//! batches pre-sampled (16 rotating).
//!
//! - `cql_update`: `CqlCore::update` with CORL's locomotion settings: actor and twin critics
//!   3 × 256, 10 samples of each of the three kinds per state (the log-sum-exp over 30 actions
//!   per state, 7,680 critic rows besides the batch's 256), automatic α, policy rate 3e-5,
//!   critics 3e-4, α_cql 10.
//! - `iql_update`: `Iql::update`: V, twin Q and the policy 2 × 256, τ_e 0.7, β 3, cosine
//!   actor rate.
//! - `bc_update`: `Bc`'s regression step, 2 × 256.
//! - `cql_gemm_floor`, `iql_gemm_floor`, `bc_gemm_floor`: every matrix product of one such
//!   update alone, at its shapes (faer, back to back; the shapes are in the output, and
//!   bench_offline_updates.py times the same list with torch.mm): the floor no engine doing
//!   this update's arithmetic at that GEMM rate can pass.
//!
//! ```text
//! cargo bench -p delayrl-benches --bench offline [-- --repeats 15] [--only NAME,NAME]
//! bash benches/python/run_offline_ab.sh        # interleaved with PyTorch
//! ```

use autograd::Tensor;
use delayrl_benches::{bench, random_batches, repeats_arg, report};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rl::algorithms::bc::{Bc, BcConfig};
use rl::algorithms::cql::{CqlConfig, CqlCore};
use rl::algorithms::iql::{Iql, IqlConfig};
use rl::common::offline::{Input, InputKind, StateNorm};
use rl::learner::{Clock, OffPolicyLearner, UpdateContext};
use rl::replay::Columns;
use rl::trainer::EnvDims;
use serde_json::json;

const OBS: usize = 11;
const ACT: usize = 3;

fn wanted(name: &str) -> bool {
    let args: Vec<String> = std::env::args().collect();
    match args.iter().position(|a| a == "--only") {
        Some(i) => args
            .get(i + 1)
            .is_some_and(|v| v.split(',').any(|w| w == name)),
        None => true,
    }
}

/// C = A·B for A `[m, k]`, B `[k, n]` (faer, one thread), returned to keep it alive.
fn gemm(a: &Tensor, b: &Tensor) -> Tensor {
    let mut g = autograd::Graph::inference();
    let (x, y) = (g.constant_ref(a), g.constant_ref(b));
    let c = g.matmul(x, y);
    g.value(c).to_tensor()
}

fn main() {
    let repeats = repeats_arg();
    let dims = EnvDims {
        name: "hopper".into(),
        space: envs::Space::Box {
            low: vec![-1.0; ACT],
            high: vec![1.0; ACT],
        },
        view_dim: OBS,
        state_dim: OBS,
        layout: rl::replay::ViewLayout::Constant {
            obs_delay: 0,
            action_delay: 0,
        },
    };
    let cols = Columns {
        state: true,
        ..Columns::default()
    };
    let data = random_batches(OBS, ACT, None, 256, cols);
    let input = || {
        Input::new(
            InputKind::State,
            &dims,
            StateNorm {
                mean: vec![0.0; OBS],
                std: vec![1.0; OBS],
            },
            None,
        )
        .unwrap()
    };
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let mut k = 0;
    if wanted("cql_update") {
        let cfg = CqlConfig::default();
        let mut core = CqlCore::new(OBS, &[-1.0; ACT], &[1.0; ACT], cfg.clone(), &mut rng);
        let meta = json!({"obs_dim": OBS, "act_dim": ACT, "batch": 256, "hidden": cfg.critic_hidden, "cql_samples": cfg.cql_samples, "parameters": core.parameter_count()});
        let s = bench("cql_update", repeats, 1.0, || {
            k = (k + 1) % data.len();
            let b = &data[k];
            core.update(b, b.state(), b.next_state(), &mut rng);
        });
        report(&s, meta);
    }
    if wanted("iql_update") {
        let cfg = IqlConfig::default();
        let mut iql = Iql::new(&dims, cfg.clone(), input(), 1, 1_000_000).unwrap();
        let meta = json!({"obs_dim": OBS, "act_dim": ACT, "batch": 256, "hidden": cfg.hidden});
        let mut u = 0;
        let s = bench("iql_update", repeats, 0.5, || {
            k = (k + 1) % data.len();
            u += 1;
            let b = &data[k];
            iql.update(b, b.state(), b.next_state(), u);
        });
        report(&s, meta);
    }
    if wanted("bc_update") {
        let cfg = BcConfig::default();
        let mut bc = Bc::new(&dims, cfg.clone(), input(), 1).unwrap();
        let meta = json!({"obs_dim": OBS, "act_dim": ACT, "batch": 256, "hidden": cfg.hidden});
        let ctx = UpdateContext {
            clock: Clock::default(),
            update: 0,
        };
        let s = bench("bc_update", repeats, 0.3, || {
            k = (k + 1) % data.len();
            std::hint::black_box(bc.learn(&data[k], ctx, &mut rng));
        });
        report(&s, meta);
    }
    // The GEMM floors: every matrix product of one update at its shapes, (m, k, n) for
    // [m, k]·[k, n] — per layer [m, i] → [m, o] the forward (m, i, o), the weight gradient
    // (i, m, o) and, above the first layer, the input gradient (m, o, i).
    let fwd_bwd = |shapes: &mut Vec<(usize, usize, usize)>, m: usize, layers: &[(usize, usize)]| {
        for (idx, &(i, o)) in layers.iter().enumerate() {
            shapes.push((m, i, o));
            shapes.push((i, m, o));
            if idx > 0 {
                shapes.push((m, o, i));
            }
        }
    };
    let fwd = |shapes: &mut Vec<(usize, usize, usize)>, m: usize, layers: &[(usize, usize)]| {
        shapes.extend(layers.iter().map(|&(i, o)| (m, i, o)));
    };
    let mlp = |d_in: usize, hidden: usize, depth: usize, d_out: usize| -> Vec<(usize, usize)> {
        let mut l = vec![(d_in, hidden)];
        l.extend(std::iter::repeat_n((hidden, hidden), depth - 1));
        l.push((hidden, d_out));
        l
    };
    if wanted("cql_gemm_floor") {
        // critics: 2 × (256 + 7,680) rows forward and backward, the target's forward at 256,
        // the actor loss's forward and input gradient at 256; actor: the target's and the two
        // sampling passes' forwards (256 rows each: the n samples share a trunk pass) and the
        // loss's forward and backward
        let (critic, actor) = (mlp(OBS + ACT, 256, 3, 1), mlp(OBS, 256, 3, 2 * ACT));
        let mut shapes = Vec::new();
        for _ in 0..2 {
            fwd_bwd(&mut shapes, 256 + 7_680, &critic);
            fwd(&mut shapes, 256, &critic);
            for (idx, &(i, o)) in critic.iter().enumerate() {
                shapes.push((256, i, o));
                if idx > 0 {
                    shapes.push((256, o, i));
                }
            }
        }
        fwd(&mut shapes, 3 * 256, &actor);
        fwd_bwd(&mut shapes, 256, &actor);
        floor("cql_gemm_floor", &shapes, repeats);
    }
    if wanted("iql_gemm_floor") {
        // the target critics' and V(x')'s forwards; V, both critics and the policy forward and
        // backward, all at 256 rows
        let (q, v, pi) = (
            mlp(OBS + ACT, 256, 2, 1),
            mlp(OBS, 256, 2, 1),
            mlp(OBS, 256, 2, ACT),
        );
        let mut shapes = Vec::new();
        fwd(&mut shapes, 256, &q);
        fwd(&mut shapes, 256, &q);
        fwd(&mut shapes, 256, &v);
        fwd_bwd(&mut shapes, 256, &v);
        fwd_bwd(&mut shapes, 256, &q);
        fwd_bwd(&mut shapes, 256, &q);
        fwd_bwd(&mut shapes, 256, &pi);
        floor("iql_gemm_floor", &shapes, repeats);
    }
    if wanted("bc_gemm_floor") {
        let mut shapes = Vec::new();
        fwd_bwd(&mut shapes, 256, &mlp(OBS, 256, 2, ACT));
        floor("bc_gemm_floor", &shapes, repeats);
    }
}

/// Times the GEMMs `shapes` back to back (faer, one thread) and reports their GFLOP.
fn floor(name: &str, shapes: &[(usize, usize, usize)], repeats: usize) {
    let ops: Vec<(Tensor, Tensor)> = shapes
        .iter()
        .map(|&(m, k, n)| {
            (
                Tensor::from_fn([m, k], |i| ((i % 7) as f32 - 3.0) * 0.01),
                Tensor::from_fn([k, n], |i| ((i % 5) as f32 - 2.0) * 0.01),
            )
        })
        .collect();
    let flops: f64 = shapes
        .iter()
        .map(|&(m, k, n)| 2.0 * (m * k * n) as f64)
        .sum();
    let s = bench(name, repeats, 0.5, || {
        for (a, b) in &ops {
            std::hint::black_box(gemm(a, b));
        }
    });
    report(
        &s,
        json!({"gflop": flops / 1e9, "gemms": shapes.len(), "shapes": shapes}),
    );
}
