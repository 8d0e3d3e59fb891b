//! Runs only the transformer block forward+backward, for profiling (`perf record`).
//! `block_profile pre` profiles the pre-LN block; the default is post-LN, PyTorch's reference.
use delayrl_benches::encoder_block;
use rand::SeedableRng;
fn main() {
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(0);
    let norm_first = std::env::args().nth(1).as_deref() == Some("pre");
    let block = encoder_block::new(norm_first, &mut rng);
    let x = encoder_block::random_input(&mut rng);
    let y = encoder_block::random_input(&mut rng);
    let mut times = Vec::new();
    for _ in 0..300 {
        let t = std::time::Instant::now();
        std::hint::black_box(encoder_block::fwd_bwd(&block, &x, &y));
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "median {:.0} us, min {:.0} us per step",
        times[times.len() / 2],
        times[0]
    );
}
