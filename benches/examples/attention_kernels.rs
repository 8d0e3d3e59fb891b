//! The fused attention's four product kernels alone, at the belief transformers' shapes,
//! each beside the same products through faer (one GEMM per sequence and head), interleaved:
//! `attention_kernels [batch tq dh heads repeats]` (default 256 32 256 1 20). Prints GFLOP/s.
//! With `ONLY=row_dots|weighted_rows|weighted_rows_transposed` it runs that kernel `repeats`
//! times and nothing else (for a profiler).
use autograd::kernels::attention::{
    AttentionDims, KeySpans, row_dots, weighted_rows, weighted_rows_transposed,
};
use autograd::kernels::matmul::{MatOperand, gemm};

fn main() {
    let arg = |i: usize, d: usize| std::env::args().nth(i).map_or(d, |a| a.parse().unwrap());
    let (batch, t, dh, heads, repeats) =
        (arg(1, 256), arg(2, 32), arg(3, 256), arg(4, 1), arg(5, 20));
    let dims = AttentionDims {
        batch,
        heads,
        tq: t,
        tk: t,
        dh,
    };
    let width = heads * dh;
    // whole spans (no mask): the kernels' rate on full products, comparable with faer's
    let spans = KeySpans::default();
    let tok: Vec<f32> = (0..batch * t * width)
        .map(|i| ((i % 13) as f32 - 6.0) * 0.01)
        .collect();
    let w: Vec<f32> = (0..dims.head_matrices_len())
        .map(|i| ((i % 7) as f32) * 0.01)
        .collect();
    let mut scores = vec![0f32; dims.head_matrices_len()];
    let mut out = vec![0f32; batch * t * width];
    let flop = 2.0 * (batch * heads * t * t * dh) as f64;
    let time = |f: &mut dyn FnMut()| {
        let s = std::time::Instant::now();
        f();
        flop / s.elapsed().as_secs_f64() / 1e9
    };
    let mut rows: Vec<[f64; 4]> = Vec::new();
    let (mut ah, mut bh, mut ch) = (vec![0f32; t * dh], vec![0f32; t * dh], vec![0f32; t * t]);
    let only = std::env::var("ONLY").ok();
    if let Some(k) = only.as_deref() {
        for _ in 0..repeats {
            match k {
                "row_dots" => row_dots(dims, &spans, &tok, &tok, &mut scores),
                "weighted_rows" => weighted_rows(dims, &spans, &w, &tok, &mut out, true),
                _ => weighted_rows_transposed(dims, &spans, &w, &tok, &mut out, true),
            }
        }
        return;
    }
    for _ in 0..repeats {
        let a = time(&mut || row_dots(dims, &spans, &tok, &tok, &mut scores));
        let b = time(&mut || weighted_rows(dims, &spans, &w, &tok, &mut out, true));
        let c = time(&mut || weighted_rows_transposed(dims, &spans, &w, &tok, &mut out, true));
        // faer: Q·Kᵀ per sequence and head on contiguous head copies (the copies not timed)
        let d = time(&mut || {
            for _ in 0..batch * heads {
                gemm(
                    &mut ch,
                    false,
                    MatOperand::new(&ah, t, dh, false),
                    MatOperand::new(&bh, t, dh, true),
                    1.0,
                );
            }
        });
        std::hint::black_box((&scores, &out, &mut ah, &mut bh));
        rows.push([a, b, c, d]);
    }
    let med = |k: usize| {
        let mut v: Vec<f64> = rows.iter().map(|r| r[k]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "GFLOP/s (median of {repeats}): row_dots {:.1}, weighted_rows {:.1}, weighted_rows_transposed {:.1}, faer QKᵀ {:.1}",
        med(0),
        med(1),
        med(2),
        med(3)
    );
}
