//! Matrix products through faer, on zero-copy row-major views; transposes are free views.

use std::sync::atomic::{AtomicU64, Ordering};

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use crate::{Float, Shape};

/// Products with at least this many flops (2·m·k·n) use both rayon threads; default: never.
/// On 2 cores two threads pay only from about 256³ (architecture.md §7), and sequential is
/// what keeps results independent of the thread count.
static PARALLEL_THRESHOLD_FLOPS: AtomicU64 = AtomicU64::new(u64::MAX);

/// Opt in to parallel matmul for products of at least `flops` (2·m·k·n); `u64::MAX` turns it off.
/// faer's parallel results are not bit-identical to sequential ones: leave it off where
/// reproducibility across thread counts matters.
pub fn set_matmul_parallel_threshold(flops: u64) {
    PARALLEL_THRESHOLD_FLOPS.store(flops, Ordering::Relaxed);
}

/// One product `gemm` ran: `C[m, n] = op(A)·op(B)` with A stored `[m, k]` (`[k, m]` when
/// `ta`) and B `[k, n]` (`[n, k]` when `tb`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct GemmShape {
    /// Rows of C (and of op(A)).
    pub m: usize,
    /// Inner dimension: columns of op(A), rows of op(B).
    pub k: usize,
    /// Columns of C (and of op(B)).
    pub n: usize,
    /// A was stored `[k, m]` and used transposed.
    pub ta: bool,
    /// B was stored `[n, k]` and used transposed.
    pub tb: bool,
}

impl GemmShape {
    /// Floating-point operations of the product, 2·m·k·n (a multiply and an add per term).
    pub fn flops(&self) -> u64 {
        2 * (self.m * self.k * self.n) as u64
    }
}

thread_local! {
    /// The products `gemm` runs on this thread while `record_gemms` is active.
    static RECORDED: std::cell::RefCell<Option<Vec<GemmShape>>> =
        const { std::cell::RefCell::new(None) };
}

/// Runs `f` and returns, with its result, every product `gemm` ran on this thread meanwhile,
/// in order: the GEMMs of a training step, to time them back to back through faer alone (the
/// step's matmul floor, benches/examples/belief_step.rs).
pub fn record_gemms<R>(f: impl FnOnce() -> R) -> (R, Vec<GemmShape>) {
    let before = RECORDED.with(|r| r.borrow_mut().replace(Vec::new()));
    let out = f();
    let shapes = RECORDED.with(|r| std::mem::replace(&mut *r.borrow_mut(), before));
    (out, shapes.unwrap_or_default())
}

/// One operand as stored: a row-major `rows × cols` slice, used as is or transposed.
#[derive(Clone, Copy)]
pub struct MatOperand<'s, T> {
    /// The stored matrix, row-major, `rows · cols` elements.
    pub data: &'s [T],
    /// Rows as stored, before any transposition.
    pub rows: usize,
    /// Columns as stored, before any transposition.
    pub cols: usize,
    /// Use the transpose of the stored matrix (a free view, no copy).
    pub transposed: bool,
}

impl<'s, T: Float> MatOperand<'s, T> {
    /// `data` holds the stored (un-transposed) matrix of `rows × cols`.
    pub fn new(data: &'s [T], rows: usize, cols: usize, transposed: bool) -> Self {
        debug_assert_eq!(data.len(), rows * cols);
        MatOperand {
            data,
            rows,
            cols,
            transposed,
        }
    }
    fn view(&self) -> MatRef<'s, T> {
        let v = MatRef::from_row_major_slice(self.data, self.rows, self.cols);
        if self.transposed { v.transpose() } else { v }
    }
}

/// `c (+)= alpha · op(a) · op(b)` with `c` row-major `m × n`; `accumulate` false overwrites
/// (stale contents allowed), true adds (faer's `Accum::Add`, same speed).
pub fn gemm<T: Float>(
    c: &mut [T],
    accumulate: bool,
    a: MatOperand<'_, T>,
    b: MatOperand<'_, T>,
    alpha: T,
) {
    let av = a.view();
    let bv = b.view();
    let (m, k, n) = (av.nrows(), av.ncols(), bv.ncols());
    debug_assert_eq!(k, bv.nrows());
    let flops = 2 * (m as u64) * (k as u64) * (n as u64);
    RECORDED.with(|r| {
        if let Some(v) = r.borrow_mut().as_mut() {
            v.push(GemmShape {
                m,
                k,
                n,
                ta: a.transposed,
                tb: b.transposed,
            });
        }
    });
    let par = if flops >= PARALLEL_THRESHOLD_FLOPS.load(Ordering::Relaxed) {
        Par::rayon(0)
    } else {
        Par::Seq
    };
    let accum = if accumulate {
        Accum::Add
    } else {
        Accum::Replace
    };
    if k == 0 {
        // faer handles k = 0, but make the Replace semantics explicit: an empty sum is zero.
        if !accumulate {
            c.fill(T::ZERO);
        }
        return;
    }
    matmul(
        MatMut::from_row_major_slice_mut(c, m, n),
        accum,
        av,
        bv,
        alpha,
        par,
    );
}

/// Shapes of a (possibly batched, possibly transposed) product, checked once.
/// `a`: `[m,k]` or `[B,m,k]` (`[k,m]`/`[B,k,m]` when `ta`), likewise `b`; a rank-2 side, or a
/// batch of 1, is shared across the other side's batch.
#[derive(Clone, Copy, Debug)]
pub struct MatmulPlan {
    /// Number of matrix products: the larger batch size of the two operands (1 if both are rank 2).
    pub batch: usize,
    /// Whether `a` holds one matrix per batch item; false if a single matrix is shared by all
    /// (see [`offsets`](MatmulPlan::offsets)).
    pub a_batched: bool,
    /// Whether `b` holds one matrix per batch item; false if a single matrix is shared by all.
    pub b_batched: bool,
    /// Rows of each output matrix (of op(a)).
    pub m: usize,
    /// Inner dimension, shared by op(a) and op(b).
    pub k: usize,
    /// Columns of each output matrix (of op(b)).
    pub n: usize,
    /// `[m, n]`, or `[batch, m, n]` if either operand is rank 3.
    pub out_shape: Shape,
}

impl MatmulPlan {
    /// Checks the shapes of `op(a)·op(b)` (`ta` / `tb`: transpose that side) and plans it. Panics,
    /// naming `op` and both shapes, unless both operands are rank 2 or 3, their inner dims agree
    /// and their batch sizes are equal or one of them is 1.
    #[track_caller]
    pub fn new(op: &str, a: Shape, b: Shape, ta: bool, tb: bool) -> Self {
        let bad = |why: &str| -> ! { panic!("{op}: lhs {a} vs rhs {b}: {why}") };
        if !(2..=3).contains(&a.rank()) || !(2..=3).contains(&b.rank()) {
            bad("operands must be rank 2 or rank 3 (batched)");
        }
        let (ab, ar, ac) = mat_dims(a);
        let (bb, br, bc) = mat_dims(b);
        let (m, ka) = if ta { (ac, ar) } else { (ar, ac) };
        let (kb, n) = if tb { (bc, br) } else { (br, bc) };
        if ka != kb {
            bad(&format!(
                "inner dims differ ({ka} vs {kb}{})",
                if ta || tb {
                    ", after transposition"
                } else {
                    ""
                }
            ));
        }
        if ab != bb && ab != 1 && bb != 1 {
            bad(&format!("batch sizes differ ({ab} vs {bb})"));
        }
        let batch = ab.max(bb);
        let out_shape = if a.rank() == 3 || b.rank() == 3 {
            Shape::new(&[batch, m, n])
        } else {
            Shape::new(&[m, n])
        };
        MatmulPlan {
            batch,
            a_batched: ab > 1 || (a.rank() == 3 && batch == 1),
            b_batched: bb > 1 || (b.rank() == 3 && batch == 1),
            m,
            k: ka,
            n,
            out_shape,
        }
    }
    /// Element offsets of batch item `bi` in a, b and the output.
    pub fn offsets(&self, bi: usize) -> (usize, usize, usize) {
        let ao = if self.a_batched {
            bi * self.m * self.k
        } else {
            0
        };
        let bo = if self.b_batched {
            bi * self.k * self.n
        } else {
            0
        };
        (ao, bo, bi * self.m * self.n)
    }
}

fn mat_dims(s: Shape) -> (usize, usize, usize) {
    let d = s.dims();
    if d.len() == 3 {
        (d[0], d[1], d[2])
    } else {
        (1, d[0], d[1])
    }
}
