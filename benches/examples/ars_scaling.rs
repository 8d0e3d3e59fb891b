//! ARS's rollouts on 1 and 2 threads: `ars_scaling [env [iterations [rounds]]]` (default
//! hopper, 30, 5). Each round trains the same seed from scratch for `iterations` iterations
//! (N = 8 directions, 16 episodes each) on a 1-thread and then a 2-thread rayon pool; the
//! two runs are bit-identical (the same M, tested in rl/tests/ars.rs), so they do exactly the
//! same work and the ratio of their times is the parallel speed-up. Evaluation is left out
//! (it is parallel the same way). Prints one JSON line: episodes/s and env steps/s per thread
//! count (median and best over rounds) and the speed-up per round.
use envs::EnvSpec;
use rl::algorithms::ars::{Ars, ArsConfig, ArsLoopConfig, Variant};
use rl::learner::Learner;

fn main() {
    let env = std::env::args().nth(1).unwrap_or_else(|| "hopper".into());
    let iterations: u64 = std::env::args().nth(2).map_or(30, |a| a.parse().unwrap());
    let rounds: usize = std::env::args().nth(3).map_or(5, |a| a.parse().unwrap());
    let spec = EnvSpec::parse(&env).unwrap();
    // returns (seconds, episodes, steps, M) of `iterations` iterations on `threads` threads
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| {
            let loop_cfg = ArsLoopConfig {
                total_steps: u64::MAX / 2,
                eval_every: u64::MAX / 2,
                eval_episodes: 1,
                seed: 1,
            };
            let cfg = ArsConfig {
                variant: Variant::V2T,
                top_directions: Some(4),
                shift: 1.0,
                ..ArsConfig::default()
            };
            let mut ars = Ars::new(&spec, loop_cfg, cfg).unwrap();
            let start = std::time::Instant::now();
            let mut done = 0;
            // one iteration per call: stop right after the `iterations`-th
            ars.run_until(u64::MAX / 4, &mut |_, ev| {
                if matches!(ev, rl::learner::Event::Step) {
                    done += 1;
                    if done == iterations {
                        return Err(rl::RlError::config("done"));
                    }
                }
                Ok(())
            })
            .unwrap_err();
            let secs = start.elapsed().as_secs_f64();
            let c = ars.clock();
            (secs, c.episode, c.step, ars.weights().to_vec())
        })
    };
    let (mut one, mut two, mut speedup) = (Vec::new(), Vec::new(), Vec::new());
    let mut work = (0, 0);
    for _ in 0..rounds {
        let a = run(1);
        let b = run(2);
        assert_eq!(a.3, b.3, "1 and 2 threads must learn the same M");
        work = (a.1, a.2);
        one.push(a.0);
        two.push(b.0);
        speedup.push(a.0 / b.0);
    }
    let stats = |v: &[f64], per: f64| {
        let mut r: Vec<f64> = v.iter().map(|t| per / t).collect();
        r.sort_by(f64::total_cmp);
        serde_json::json!({"median": r[r.len() / 2], "best": r[r.len() - 1]})
    };
    println!(
        "{}",
        serde_json::json!({
            "bench": "ars_scaling", "env": env, "iterations": iterations,
            "episodes": work.0, "steps": work.1,
            "episodes_per_s_1_thread": stats(&one, work.0 as f64),
            "episodes_per_s_2_threads": stats(&two, work.0 as f64),
            "steps_per_s_1_thread": stats(&one, work.1 as f64),
            "steps_per_s_2_threads": stats(&two, work.1 as f64),
            "speedup_per_round": speedup,
        })
    );
}
