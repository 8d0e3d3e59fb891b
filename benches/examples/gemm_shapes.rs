//! faer matmul throughput at the shapes of the transformer-block benchmark (forward x·W, backward
//! dY·Wᵀ and Xᵀ·dY), one thread: the floor under `block_profile`.
use autograd::kernels::matmul::{MatOperand, gemm};
fn main() {
    // (m, k, n, ta, tb): C[m,n] = op(A) op(B), row-major storage
    let shapes = [
        ("fwd x·W 128->128", 1024, 128, 128, false, false),
        ("fwd x·W 128->384", 1024, 128, 384, false, false),
        ("fwd x·W 128->256", 1024, 128, 256, false, false),
        ("fwd x·W 256->128", 1024, 256, 128, false, false),
        ("bwd dX=dY·Wt 128<-128", 1024, 128, 128, false, true),
        ("bwd dX=dY·Wt 256<-128", 1024, 128, 256, false, true),
        ("bwd dX=dY·Wt 128<-256", 1024, 256, 128, false, true),
        ("bwd dW=Xt·dY 128x128", 128, 1024, 128, true, false),
        ("bwd dW=Xt·dY 128x256", 128, 1024, 256, true, false),
        ("bwd dW=Xt·dY 256x128", 256, 1024, 128, true, false),
    ];
    for (name, m, k, n, ta, tb) in shapes {
        let a: Vec<f32> = (0..m * k).map(|i| (i % 7) as f32 * 0.1).collect();
        let b: Vec<f32> = (0..k * n).map(|i| (i % 5) as f32 * 0.1).collect();
        let mut c = vec![0f32; m * n];
        let (ar, ac) = if ta { (k, m) } else { (m, k) };
        let (br, bc) = if tb { (n, k) } else { (k, n) };
        let run = |c: &mut [f32]| {
            gemm(
                c,
                false,
                MatOperand::new(&a, ar, ac, ta),
                MatOperand::new(&b, br, bc, tb),
                1.0,
            )
        };
        for _ in 0..20 {
            run(&mut c);
        }
        let reps = 300;
        let t = std::time::Instant::now();
        for _ in 0..reps {
            run(&mut c);
        }
        let us = t.elapsed().as_secs_f64() * 1e6 / reps as f64;
        let gf = 2.0 * (m * k * n) as f64 / us / 1e3;
        println!("{name:28} {us:8.1} us  {gf:6.1} GFLOP/s");
    }
}
