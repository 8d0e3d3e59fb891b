//! Thread-local free lists of element buffers, binned by exact length.
//!
//! Why: with the system allocator every activation or gradient buffer above the mmap threshold
//! (~128 KB) is a fresh mapping, page-faulted on every step; that made an MLP step 2x slower
//! (architecture.md §7). RL steps repeat the same shapes, so exact-length bins hit every time.
//! Every `Tensor` returns its buffer here when dropped, on whatever thread drops it.

/// Buffers shorter than this go straight to the allocator: its small-size caches are as fast.
const MIN_POOLED_LEN: usize = 64;
/// Most bytes one thread keeps per element type; past it, returned buffers are freed. A
/// belief transformer's step at batch 256 (benches/examples/belief_step.rs) frees more than
/// the former 256 MB cap each step, so its largest buffers were fresh, page-faulted mappings
/// every step; 1 GiB holds a whole step. What a thread keeps is what its last step used.
const MAX_RETAINED_BYTES: usize = 1 << 30;

/// Free buffers of one element type, by length.
pub struct Pool<T> {
    bins: Vec<(usize, Vec<Vec<T>>)>,
    retained_bytes: usize,
}

impl<T> Default for Pool<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T> Pool<T> {
    pub const fn new() -> Self {
        Pool {
            bins: Vec::new(),
            retained_bytes: 0,
        }
    }
    fn take(&mut self, len: usize) -> Option<Vec<T>> {
        let bin = self.bins.iter_mut().find(|(l, _)| *l == len)?;
        let v = bin.1.pop()?;
        self.retained_bytes -= len * std::mem::size_of::<T>();
        Some(v)
    }
    fn give(&mut self, v: Vec<T>) {
        let len = v.len();
        let bytes = len * std::mem::size_of::<T>();
        if self.retained_bytes + bytes > MAX_RETAINED_BYTES {
            return;
        }
        self.retained_bytes += bytes;
        match self.bins.iter_mut().find(|(l, _)| *l == len) {
            Some(bin) => bin.1.push(v),
            None => self.bins.push((len, vec![v])),
        }
    }
    /// Bytes currently held (for tests and diagnostics).
    pub fn retained_bytes(&self) -> usize {
        self.retained_bytes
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
