//! Thread-local free lists of element buffers, binned by exact length.
//!
//! Why: with the system allocator every activation or gradient buffer above the mmap threshold
//! (~128 KB) is a fresh mapping, page-faulted on every step; that made an MLP step 2x slower
//! (architecture.md §7). RL steps repeat the same shapes, so exact-length bins hit every time.
//! Every `Tensor` returns its buffer here when dropped, on whatever thread drops it.

/// Buffers shorter than this go straight to the allocator: its small-size caches are as fast.
const MIN_POOLED_LEN: usize = 64;

/// Free buffers of one element type, by length.
///
/// How much it keeps: per length, at most as many buffers as were ever live at once on this
/// thread, less those live now. That is exactly what a repeated step needs to find every
/// buffer in the pool, and the idle pool never holds more than the program itself once had
/// live. A single byte cap cannot do this: a step needs the sum over lengths of each length's
/// peak count, which exceeds its peak live bytes (forward activations and backward gradients
/// of different lengths peak at different times), so under any cap near the peak some
/// length missed every step, and under a fixed 1 GiB cap the paper-sized belief transformer
/// (Δ = 128, ~5 GB live) page-faulted its largest buffers afresh every step
/// (docs/benchmarks.md). Lengths a program stops using keep their buffers until
/// [`release_idle`]. Counts are per thread: a buffer dropped on another thread than the one
/// that took it is kept there only if that thread has room for its length.
pub struct Pool<T> {
    bins: Vec<Bin<T>>,
    retained_bytes: usize,
}

/// The buffers of one length.
struct Bin<T> {
    len: usize,
    free: Vec<Vec<T>>,
    /// taken from this pool and not yet given back
    live: usize,
    /// the most ever live at once
    max_live: usize,
}

impl<T> Default for Pool<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T> Pool<T> {
    /// An empty pool; `const` so that it can initialise a `thread_local!`.
    pub const fn new() -> Self {
        Pool {
            bins: Vec::new(),
            retained_bytes: 0,
        }
    }
    fn bin(&mut self, len: usize) -> &mut Bin<T> {
        let at = match self.bins.iter().position(|b| b.len == len) {
            Some(at) => at,
            None => {
                self.bins.push(Bin {
                    len,
                    free: Vec::new(),
                    live: 0,
                    max_live: 0,
                });
                self.bins.len() - 1
            }
        };
        &mut self.bins[at]
    }
    /// A buffer of `len` from its bin; `None` on a miss, after which the caller allocates.
    /// Either way the buffer counts as live from here on.
    fn take(&mut self, len: usize) -> Option<Vec<T>> {
        let bin = self.bin(len);
        bin.live += 1;
        bin.max_live = bin.max_live.max(bin.live);
        let v = bin.free.pop()?;
        self.retained_bytes -= len * std::mem::size_of::<T>();
        Some(v)
    }
    fn give(&mut self, v: Vec<T>) {
        let len = v.len();
        // a length never taken here has no bin, and no room: free it
        let Some(bin) = self.bins.iter_mut().find(|b| b.len == len) else {
            return;
        };
        bin.live = bin.live.saturating_sub(1);
        if bin.free.len() + bin.live >= bin.max_live {
            return; // more of this length than were ever live at once: free it
        }
        bin.free.push(v);
        self.retained_bytes += len * std::mem::size_of::<T>();
    }
    fn release_idle(&mut self) {
        for bin in &mut self.bins {
            bin.free.clear();
        }
        self.retained_bytes = 0;
    }
    /// Bytes currently held (for tests and diagnostics).
    pub fn retained_bytes(&self) -> usize {
        self.retained_bytes
    }
    /// The most this pool may hold: per length, the most buffers ever live at once.
    pub fn bound_bytes(&self) -> usize {
        let bytes = |b: &Bin<T>| b.max_live * b.len * std::mem::size_of::<T>();
        self.bins.iter().map(bytes).sum()
    }
}

use crate::Float;

/// A buffer of `len` elements whose contents are stale: for kernels that write every element.
pub fn take_for_overwrite<T: Float>(len: usize) -> Vec<T> {
    if len >= MIN_POOLED_LEN
        && let Some(v) = T::pool().with(|p| p.borrow_mut().take(len))
    {
        return v;
    }
    vec![T::ZERO; len]
}

/// A buffer of `len` zeros.
pub fn take_zeroed<T: Float>(len: usize) -> Vec<T> {
    let mut v = take_for_overwrite(len);
    if len >= MIN_POOLED_LEN {
        v.fill(T::ZERO);
    }
    v
}

/// Hands a buffer back for reuse.
pub fn give_back<T: Float>(v: Vec<T>) {
    if v.len() >= MIN_POOLED_LEN && v.capacity() == v.len() {
        // `try_with`: during thread teardown the pool may already be gone; then just free.
        let _ = T::pool().try_with(|p| p.borrow_mut().give(v));
    }
}

/// Bytes this thread's pool of `T` currently retains.
pub fn retained_bytes<T: Float>() -> usize {
    T::pool().with(|p| p.borrow().retained_bytes())
}

/// The most this thread's pool of `T` may hold: per length, the most buffers of that length
/// ever live at once.
pub fn bound_bytes<T: Float>() -> usize {
    T::pool().with(|p| p.borrow().bound_bytes())
}

/// Frees every idle buffer of this thread's pool of `T` (after a one-off computation at
/// shapes the program will not use again, such as a large evaluation batch).
pub fn release_idle<T: Float>() {
    T::pool().with(|p| p.borrow_mut().release_idle());
}

#[cfg(test)]
mod tests {
    use super::Pool;

    /// Takes buffers of the given lengths (allocating on a miss), with `free_after[k]`
    /// buffers given back after the k-th take; returns the misses.
    fn step(pool: &mut Pool<f32>, lens: &[usize], free_after: &[usize]) -> usize {
        let mut misses = 0;
        let mut live: Vec<Vec<f32>> = Vec::new();
        for (&n, &free) in lens.iter().zip(free_after) {
            live.push(pool.take(n).unwrap_or_else(|| {
                misses += 1;
                vec![0.0; n]
            }));
            for _ in 0..free {
                let v = live.remove(0);
                pool.give(v);
            }
        }
        live.into_iter().for_each(|v| pool.give(v));
        misses
    }

    #[test]
    fn a_repeated_step_finds_every_buffer_after_the_first() {
        // lengths peak at different times: 3 × 1024 live early, 2 × 2048 late; the sum of
        // the per-length peaks (28 KB) exceeds the peak live bytes (20 KB)
        let lens = [1024, 1024, 1024, 2048, 2048];
        let free_after = [0, 0, 0, 2, 0];
        let mut pool = Pool::<f32>::new();
        assert_eq!(step(&mut pool, &lens, &free_after), 5);
        assert_eq!(pool.bound_bytes(), (3 * 1024 + 2 * 2048) * 4);
        assert_eq!(pool.retained_bytes(), pool.bound_bytes());
        for _ in 0..3 {
            assert_eq!(
                step(&mut pool, &lens, &free_after),
                0,
                "every buffer reused"
            );
            assert_eq!(pool.retained_bytes(), pool.bound_bytes(), "and none added");
        }
    }

    #[test]
    fn a_length_keeps_no_more_than_were_ever_live_at_once() {
        let mut pool = Pool::<f32>::new();
        step(&mut pool, &[512, 512], &[0, 0]);
        // buffers that did not come from the pool: kept only while there is room
        for _ in 0..5 {
            pool.give(vec![0.0; 512]);
        }
        pool.give(vec![0.0; 777]);
        assert_eq!(pool.retained_bytes(), 2 * 512 * 4);
        pool.release_idle();
        assert_eq!(pool.retained_bytes(), 0);
        assert_eq!(step(&mut pool, &[512, 512], &[0, 0]), 2);
    }
}
