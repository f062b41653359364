//! Reusable buffers for the big temporaries that live from a forward pass to its backward
//! pass (copies of layer inputs, ReLU masks, per-block partial gradients).
//!
//! Allocating and freeing tens of megabytes per training step makes the C allocator hand
//! memory back to the OS and fault it in again, which costs more than the copies themselves.
//! Buffers come back with stale contents: every caller overwrites what it reads. The pool is
//! bounded (count and bytes), so it never holds more than a few steps' worth of memory.

use std::sync::{Mutex, PoisonError};

/// At most this many idle buffers per element type.
const MAX_BUFFERS: usize = 32;
/// At most this many idle bytes per element type.
const MAX_BYTES: usize = 256 << 20;

/// A pool of `Vec<T>` buffers.
pub(crate) struct Pool<T> {
    idle: Mutex<Vec<Vec<T>>>,
}

/// Buffers of `f32`.
pub(crate) static F32: Pool<f32> = Pool::new();
/// Buffers of `bool` (ReLU masks).
pub(crate) static BOOL: Pool<bool> = Pool::new();

impl<T: Copy + Default> Pool<T> {
    const fn new() -> Self {
        Self { idle: Mutex::new(Vec::new()) }
    }

    /// The smallest idle buffer that can hold `len` elements without reallocating.
    fn best_fit(&self, len: usize) -> Option<Vec<T>> {
        let mut idle = self.idle.lock().unwrap_or_else(PoisonError::into_inner);
        let best = idle.iter().enumerate().filter(|(_, b)| b.capacity() >= len).min_by_key(|(_, b)| b.capacity());
        best.map(|(i, _)| i).map(|i| idle.swap_remove(i))
    }

    /// A buffer of exactly `len` elements with unspecified contents.
    pub(crate) fn take(&self, len: usize) -> Vec<T> {
        match self.best_fit(len) {
            Some(mut buf) => {
                buf.resize(len, T::default());
                buf
            }
            None => vec![T::default(); len],
        }
    }

    /// An empty buffer that can take `capacity` elements without reallocating, for a caller
    /// that fills it by pushing (no element is written twice).
    pub(crate) fn take_empty(&self, capacity: usize) -> Vec<T> {
        let mut buf = self.best_fit(capacity).unwrap_or_default();
        buf.clear();
        buf.reserve_exact(capacity);
        buf
    }

    /// Returns a buffer for reuse (dropped if the pool is full).
    pub(crate) fn give(&self, buf: Vec<T>) {
        if buf.capacity() == 0 {
            return;
        }
        let mut idle = self.idle.lock().unwrap_or_else(PoisonError::into_inner);
        let bytes: usize = idle.iter().map(|b| b.capacity()).sum::<usize>() * size_of::<T>();
        if idle.len() < MAX_BUFFERS && bytes + buf.capacity() * size_of::<T>() <= MAX_BYTES {
            idle.push(buf);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buffers_are_reused_with_the_requested_length() {
        let pool: Pool<f32> = Pool::new();
        let mut a = pool.take(1000);
        a[0] = 7.0;
        let ptr = a.as_ptr();
        pool.give(a);
        let b = pool.take(600);
        assert_eq!((b.len(), b.as_ptr()), (600, ptr), "the idle buffer is reused, not reallocated");
        let c = pool.take(10);
        assert_eq!(c.len(), 10);
        pool.give(b);
        let d = pool.take_empty(500);
        assert_eq!((d.len(), d.as_ptr()), (0, ptr), "an empty buffer, the idle one reused");
        assert!(d.capacity() >= 500);
        assert!(pool.take_empty(2000).capacity() >= 2000);
    }
}
