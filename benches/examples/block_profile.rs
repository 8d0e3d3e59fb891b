//! Runs only the transformer block forward+backward, for profiling (`perf record`).
//! `block_profile pre` profiles the pre-LN block; the default is post-LN, PyTorch's reference.
use autograd::{Graph, Tensor};
use nn::{Activation, AttentionMask, BlockConfig, EncoderBlock};
use rand::{RngExt, SeedableRng};
fn main() {
    let mut rng = rand::rngs::Xoshiro256PlusPlus::seed_from_u64(0);
    let cfg = BlockConfig {
        dropout: 0.0,
        activation: Activation::Relu,
        norm_first: std::env::args().nth(1).as_deref() == Some("pre"),
        ..BlockConfig::new(128, 4, 256)
    };
    let block: EncoderBlock = EncoderBlock::new(&cfg, &mut rng);
    let x = Tensor::<f32>::from_fn([64, 16, 128], |_| rng.random_range(-1.0..1.0));
    let y = Tensor::<f32>::from_fn([64, 16, 128], |_| rng.random_range(-1.0..1.0));
    let mut times = Vec::new();
    for _ in 0..300 {
        let t = std::time::Instant::now();
        let mut g = Graph::new();
        let xv = g.constant_ref(&x);
        let out = block.forward(&mut g, xv, AttentionMask::none(), None);
        let tv = g.constant_ref(&y);
        let l = g.mse(out, tv);
        std::hint::black_box(g.backward(l));
        times.push(t.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    println!(
        "median {:.0} us, min {:.0} us per step",
        times[times.len() / 2],
        times[0]
    );
}
