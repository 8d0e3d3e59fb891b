//! Environment throughput: steps per second, one thread, uniformly random actions, reset at
//! each episode end (the method of ../shared/baselines/bench_envs.py). Compare side by side
//! with benches/python/envs_gym.py (Gymnasium) and ../shared/baselines/bench_envs.py.
//!
//!     cargo bench -p delayrl-benches --bench envs [-- --repeats 15]

use delayrl_benches::{bench, repeats_arg, report};
use envs::{Env, EnvSpec};
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use serde_json::json;

/// Times one step (with a reset at each episode end) and reports steps per second.
fn bench_steps(name: &str, spec: &str, repeats: usize, mut step: impl FnMut()) {
    let s = bench(
        &format!("{name}_{}", spec.replace([':', '='], "_")),
        repeats,
        0.2,
        &mut step,
    );
    report(
        &s,
        json!({"env": spec, "steps_per_s": 1e6 / s.median_us, "steps_per_s_best": 1e6 / s.min_us}),
    );
}

fn main() {
    let repeats = repeats_arg();
    // the environments themselves
    for spec in [
        "acrobot",
        "cartpole",
        "pendulum",
        "lqr",
        "ib",
        "ib:actions=discrete",
        "hopper",
        "walker2d",
        "halfcheetah",
    ] {
        let mut env: Box<dyn Env> = EnvSpec::parse(spec).unwrap().build_env().unwrap();
        let space = env.action_space();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        env.reset(Some(0));
        bench_steps("env_step", spec, repeats, || {
            let st = env.step(&space.sample(&mut rng)).unwrap();
            if st.terminated || st.truncated {
                env.reset(None);
            }
        });
    }
    // the same env behind the delay layer (views, queue and hindsight transitions per step)
    for spec in ["pendulum:delay=0", "pendulum:delay=10", "acrobot:delay=10"] {
        let mut env = EnvSpec::parse(spec).unwrap().build_delayed().unwrap();
        let space = env.action_space().clone();
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
        env.reset(Some(0));
        bench_steps("delayed_step", spec, repeats, || {
            let st = env.step(&space.sample(&mut rng)).unwrap();
            if st.terminated || st.truncated {
                env.reset(None);
            }
        });
    }
}
