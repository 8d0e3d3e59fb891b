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
//! - `cql_gemm_floor`: the critic's GEMMs of one CQL update alone (faer, the same shapes:
//!   forward, weight gradients and input gradients of both critics at 7,936 rows, and the
//!   actor's at 2 × 2,560 + 256 rows): the floor no engine doing this update's arithmetic at
//!   this GEMM rate can pass.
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
    if wanted("cql_gemm_floor") {
        // every GEMM of one CQL update at its shapes: for a layer [m, i] → [m, o]: the forward
        // [m,i]·[i,o], the weight gradient [i,m]·[m,o] and (above the first layer) the input
        // gradient [m,o]·[o,i]; critics: 2 × (256 + 7,680) rows with a forward-only target pass
        // at 256 rows; actor: 2 × 2,560 sampling rows and 2 × 256 (target, loss) rows
        let layers = |d_in: usize, d_out: usize| -> Vec<(usize, usize)> {
            vec![(d_in, 256), (256, 256), (256, 256), (256, d_out)]
        };
        let mut shapes: Vec<(usize, usize, usize)> = Vec::new(); // (m, k, n)
        for _critic in 0..2 {
            for (idx, &(i, o)) in layers(OBS + ACT, 1).iter().enumerate() {
                let m = 256 + 7_680;
                shapes.push((m, i, o)); // forward
                shapes.push((i, m, o)); // weight gradient
                if idx > 0 {
                    shapes.push((m, o, i)); // input gradient
                }
                shapes.push((256, i, o)); // the target critic's forward
                shapes.push((256, i, o)); // the actor loss's critic forward ...
                shapes.push((256, o, i)); // ... and its input gradient
            }
        }
        for (i, o) in layers(OBS, 2 * ACT) {
            shapes.push((2 * 2_560 + 256, i, o)); // the sampling passes and the target's
            shapes.push((256, i, o)); // the actor loss's forward ...
            shapes.push((i, 256, o)); // ... weight gradient ...
            shapes.push((256, o, i)); // ... and input gradient
        }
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
        let s = bench("cql_gemm_floor", repeats, 1.0, || {
            for (a, b) in &ops {
                std::hint::black_box(gemm(a, b));
            }
        });
        report(&s, json!({"gflop": flops / 1e9, "gemms": shapes.len()}));
    }
}
