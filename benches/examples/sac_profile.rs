//! Runs SAC full updates for perf profiling.
use rand::SeedableRng;
use rand::rngs::Xoshiro256PlusPlus;
use rl::buffers::{ReplayBuffer, Transition};
use rl::sac::{Sac, SacConfig};
fn main() {
    let obs: usize = std::env::args().nth(1).map_or(17, |s| s.parse().unwrap());
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(0);
    let mut sac = Sac::new(obs, &[-1.0; 6], &[1.0; 6], SacConfig::default(), &mut rng);
    let mut buf = ReplayBuffer::new(256, obs, 6);
    for i in 0..256 {
        buf.push(&Transition {
            obs: vec![(i as f32).sin(); obs],
            action: vec![0.1; 6],
            reward: 0.5,
            next_obs: vec![(i as f32).cos(); obs],
            terminated: false,
            discount: 0.99,
        });
    }
    let b = buf.gather((0..256).collect());
    let t = std::time::Instant::now();
    for _ in 0..400 {
        sac.update_critics(&b, None, &mut rng);
        sac.update_actor_and_alpha(&b, &mut rng);
    }
    eprintln!(
        "{:.1} us per update",
        t.elapsed().as_secs_f64() / 400.0 * 1e6
    );
}
