//! The SUNRISE-SAC update (algorithms.md §5) against one SAC update, against N sequential SAC
//! updates, and side by side with PyTorch (benches/python/bench_sunrise_update.py, the
//! reference's per-member loop): f32, one thread, batch 256, 256-256 networks, Hopper shapes
//! (obs 11, act 3), N = 5, SUNRISE's settings (Adam 3e-4 everywhere, one actor and α step per
//! update, log-std clamped to [−20, 2]); batches pre-sampled (16 rotating) with their
//! bootstrap masks.
//!
//! - `sunrise_sac_update_n5`: `SunriseSac::learn` — the target pass and the backup weights
//!   over the 2N target critics, one critic step of all 2N critics, Polyak, one actor step of
//!   all N actors and one α step of all N temperatures; every layer one batched matmul.
//! - `sunrise_sac_update_n5_threads2`: the same on a 2-thread rayon pool (the members'
//!   products side by side, the same bits).
//! - `sac_update`: one `Sac::learn` at the same shapes and settings (the N = 1 unit of work).
//! - `sac_update_sequential_n5`: five independent `Sac` learners updated one after another on
//!   the batch (the same FLOPs as the ensemble, N separate networks).
//! - `ensemble_mlp_fwd_bwd_n5` / `mlp_fwd_bwd_x5`: a 14-256-256-1 critic's forward and
//!   backward at batch 256, as one ensemble of 5 and as 5 plain MLPs.
//! - `sunrise_ucb_act_n5`: one exploration action: N proposals, the 2N online critics at every
//!   proposal, mean + λ·std, argmax.
//!
//! ```text
//! cargo bench -p delayrl-benches --bench sunrise [-- --repeats 15] [--only NAME,NAME]
//! bash benches/python/run_sunrise_ab.sh        # interleaved with PyTorch
//! ```

use delayrl_benches::{bench, random_batches, repeats_arg, report};
use envs::AgentView;
use nn::heads::LogStd;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rl::algorithms::sac::{Sac, SacConfig};
use rl::algorithms::sunrise_sac::SunriseSac;
use rl::common::sunrise::SunriseConfig;
use rl::learner::{Clock, Mode, Policy, UpdateContext};
use rl::replay::Columns;
use rl::trainer::EnvDims;
use serde_json::json;

const OBS: usize = 11;
const ACT: usize = 3;
const N: usize = 5;

/// `--only NAME,NAME` runs just those workloads (for profiling one).
fn wanted(name: &str) -> bool {
    let args: Vec<String> = std::env::args().collect();
    match args.iter().position(|a| a == "--only") {
        Some(i) => args
            .get(i + 1)
            .is_some_and(|v| v.split(',').any(|w| w == name)),
        None => true,
    }
}

fn main() {
    let repeats = repeats_arg();
    let cfg = SacConfig {
        actor_lr: 3e-4,
        critic_lr: 3e-4,
        alpha_lr: 3e-4,
        policy_frequency: 1,
        log_std: LogStd::BPQL,
        ..SacConfig::default()
    };
    let ensemble = SunriseConfig::default();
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
        view: true,
        bootstrap: Some(ensemble.masks()),
        ..Columns::default()
    };
    let data = random_batches(OBS, ACT, None, 256, cols);
    let meta =
        json!({"obs_dim": OBS, "act_dim": ACT, "batch": 256, "members": N, "hidden": [256, 256]});
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let mut sunrise = SunriseSac::<Sac>::for_env(&dims, cfg.clone(), ensemble, 1).unwrap();
    let mut single = Sac::for_env(&dims, cfg.clone(), 2).unwrap();
    let mut members: Vec<Sac> = (0..N as u64)
        .map(|i| Sac::for_env(&dims, cfg.clone(), 10 + i).unwrap())
        .collect();
    let ctx = |update| UpdateContext {
        clock: Clock::default(),
        update,
    };
    let (mut k, mut u) = (0, 0);
    if wanted("sunrise_sac_update_n5") {
        let s = bench("sunrise_sac_update_n5", repeats, 0.5, || {
            k = (k + 1) % data.len();
            u += 1;
            std::hint::black_box(sunrise.learn(&data[k], u, &mut rng));
        });
        report(&s, meta.clone());
    }
    if wanted("sunrise_sac_update_n5_threads2") {
        // the same update on a 2-thread rayon pool: the members' products run side by side
        // (the same bits, tested in rl/tests/sunrise.rs); a sequential SAC has no such split
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let s = pool.install(|| {
            bench("sunrise_sac_update_n5_threads2", repeats, 0.5, || {
                k = (k + 1) % data.len();
                u += 1;
                std::hint::black_box(sunrise.learn(&data[k], u, &mut rng));
            })
        });
        report(&s, meta.clone());
    }
    if wanted("sac_update") {
        let s = bench("sac_update", repeats, 0.3, || {
            k = (k + 1) % data.len();
            u += 1;
            std::hint::black_box(single.learn(&data[k], ctx(u), &mut rng));
        });
        report(&s, meta.clone());
    }
    if wanted("sac_update_sequential_n5") {
        let s = bench("sac_update_sequential_n5", repeats, 0.5, || {
            k = (k + 1) % data.len();
            u += 1;
            for m in &mut members {
                std::hint::black_box(m.learn(&data[k], ctx(u), &mut rng));
            }
        });
        report(&s, meta.clone());
    }
    // the critic MLP alone, forward and backward w.r.t. its parameters: batched vs N plain
    {
        use autograd::Graph;
        use nn::{EnsembleMlp, MlpConfig};
        let cfg = MlpConfig::new(&[OBS + ACT, 256, 256, 1]);
        let ens: EnsembleMlp = EnsembleMlp::new(N, &cfg, &mut rng);
        let plain: Vec<nn::Mlp> = (0..N).map(|_| cfg.build(&mut rng)).collect();
        let x = nn::heads::standard_normal::<f32>([256, OBS + ACT], &mut rng);
        if wanted("ensemble_mlp_fwd_bwd_n5") {
            let s = bench("ensemble_mlp_fwd_bwd_n5", repeats, 0.3, || {
                let mut g = Graph::new();
                let xv = g.constant_ref(&x);
                let y = ens.forward(&mut g, xv);
                let l = g.sum(y);
                std::hint::black_box(g.backward(l));
            });
            report(&s, meta.clone());
        }
        if wanted("mlp_fwd_bwd_x5") {
            let s = bench("mlp_fwd_bwd_x5", repeats, 0.3, || {
                for m in &plain {
                    let mut g = Graph::new();
                    let xv = g.constant_ref(&x);
                    let y = m.forward(&mut g, xv);
                    let l = g.sum(y);
                    std::hint::black_box(g.backward(l));
                }
            });
            report(&s, meta.clone());
        }
    }
    let view = AgentView::of_state(
        &(0..OBS)
            .map(|i| (i as f32 * 0.37).sin())
            .collect::<Vec<_>>(),
    );
    if wanted("sunrise_ucb_act_n5") {
        let s = bench("sunrise_ucb_act_n5", repeats, 0.2, || {
            std::hint::black_box(sunrise.act(&view, Mode::Explore, Clock::default(), &mut rng));
        });
        report(&s, meta);
    }
}
