//! Runs one walker with random actions for profiling: `cargo run --release -p delayrl-benches
//! --example walker_profile -- walker2d 20000` (under `perf record -g` to see where time goes).

use envs::EnvSpec;
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let spec = args.get(1).map_or("walker2d", |s| s.as_str());
    let steps: usize = args.get(2).map_or(20_000, |s| s.parse().expect("steps"));
    let mut env = EnvSpec::parse(spec).unwrap().build_env().unwrap();
    let space = env.action_space();
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    env.reset(Some(0));
    let start = std::time::Instant::now();
    for _ in 0..steps {
        let st = env.step(&space.sample(&mut rng)).unwrap();
        if st.terminated || st.truncated {
            env.reset(None);
        }
    }
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{spec}: {steps} steps in {secs:.2} s = {:.0} steps/s",
        steps as f64 / secs
    );
}
