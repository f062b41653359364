//! Gradient slots: where the backward ops put a parameter's gradient until the optimiser
//! applies it.
//!
//! A dense layer's weight gradient is `X^T dY`, of rank at most the batch size. For the
//! paper's 65,600 x 128 fusion kernel and small batches, storing the factors `X` and `dY`
//! (and applying `W -= lr X^T dY` as one GEMM in the update) costs a fraction of writing the
//! 34 MB dense gradient and reading it back. So a slot holds an optional dense part plus any
//! number of such low-rank terms; together they are the gradient.

use std::sync::Arc;

use rayon::prelude::*;

use crate::sgemm::{sgemm_scaled, MatMut, MatRef};

/// Rows of the parameter updated per parallel task of a low-rank update.
const UPDATE_ROWS: usize = 2048;

/// One low-rank term: rows `row0..row0 + rows` of a `[_, cols]` gradient receive
/// `lhs^T x rhs`, with `lhs` `[rank, rows]` and `rhs` `[rank, cols]`.
#[derive(Debug)]
pub(crate) struct Factor {
    /// First parameter row the term covers.
    pub row0: usize,
    /// Number of parameter rows.
    pub rows: usize,
    /// `[rank, rows]` (a layer input: one row per sample).
    pub lhs: Vec<f32>,
    /// `[rank, cols]` (the output gradient: one row per sample).
    pub rhs: Arc<Vec<f32>>,
}

impl Factor {
    fn rank(&self) -> usize {
        self.lhs.len() / self.rows.max(1)
    }

    /// `w[row0.., :] += scale * lhs^T rhs`, parallel over fixed bands of rows (each element
    /// is computed by one GEMM, so the split does not change any bit).
    fn apply(&self, w: &mut [f32], cols: usize, scale: f32) {
        let rank = self.rank();
        let rhs = MatRef::row_major(&self.rhs, rank, cols);
        w[self.row0 * cols..(self.row0 + self.rows) * cols].par_chunks_mut(UPDATE_ROWS * cols).enumerate().for_each(
            |(band, dst)| {
                let (i0, n) = (band * UPDATE_ROWS, dst.len() / cols);
                let lhs = MatRef::strided(&self.lhs[i0..], rank, n, self.rows).t();
                sgemm_scaled(MatMut::row_major(dst, n, cols), true, lhs, rhs, scale);
            },
        );
    }
}

/// The accumulated gradient of one parameter: an optional dense part plus low-rank terms.
#[derive(Debug, Default)]
pub(crate) struct GradSlot {
    dense: Vec<f32>,
    /// Whether `dense` holds values since the last [`GradSlot::clear`]; when not, the next
    /// contribution overwrites instead of adding (so the buffer never needs zeroing).
    dense_filled: bool,
    factors: Vec<Factor>,
}

impl GradSlot {
    /// Adds `contribution(buffer, overwrite)` to the dense part: the closure must write its
    /// values into `buffer` when `overwrite` is true and add them when it is false.
    pub(crate) fn accumulate(&mut self, len: usize, contribution: impl FnOnce(&mut [f32], bool)) {
        if self.dense.len() != len {
            self.dense = vec![0.0; len];
            self.dense_filled = false;
        }
        contribution(&mut self.dense, !self.dense_filled);
        self.dense_filled = true;
    }

    /// Adds a dense gradient.
    pub(crate) fn add(&mut self, grad: &[f32]) {
        self.accumulate(grad.len(), |buf, overwrite| {
            if overwrite {
                buf.copy_from_slice(grad);
            } else {
                for (b, g) in buf.iter_mut().zip(grad) {
                    *b += g;
                }
            }
        });
    }

    /// Adds a low-rank term.
    pub(crate) fn add_factor(&mut self, factor: Factor) {
        self.factors.push(factor);
    }

    /// Whether anything was accumulated since the last clear.
    pub(crate) fn is_empty(&self) -> bool {
        !self.dense_filled && self.factors.is_empty()
    }

    /// The gradient as a dense `[len / cols, cols]` array, if any.
    pub(crate) fn to_dense(&self, len: usize, cols: usize) -> Option<Vec<f32>> {
        if self.is_empty() {
            return None;
        }
        let mut g = if self.dense_filled { self.dense.clone() } else { vec![0.0; len] };
        for f in &self.factors {
            f.apply(&mut g, cols, 1.0);
        }
        Some(g)
    }

    /// `w -= learning_rate * gradient`, then clears the slot. Returns `false` (and changes
    /// nothing) when the slot is empty.
    pub(crate) fn apply_sgd(&mut self, w: &mut [f32], cols: usize, learning_rate: f32) -> bool {
        const CHUNK: usize = 1 << 16;
        if self.is_empty() {
            return false;
        }
        if self.dense_filled {
            w.par_chunks_mut(CHUNK).zip(self.dense.par_chunks(CHUNK)).for_each(|(w, g)| {
                for (w, g) in w.iter_mut().zip(g) {
                    *w -= learning_rate * g;
                }
            });
        }
        for f in &self.factors {
            f.apply(w, cols, -learning_rate);
        }
        self.clear();
        true
    }

    /// Forgets the gradient (the dense buffer is kept; the factors' inputs go back to the pool).
    pub(crate) fn clear(&mut self) {
        self.dense_filled = false;
        for f in self.factors.drain(..) {
            crate::pool::F32.give(f.lhs);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_part_overwrites_after_clear_and_adds_otherwise() {
        let mut slot = GradSlot::default();
        assert!(slot.to_dense(2, 1).is_none());
        slot.add(&[1.0, 2.0]);
        slot.add(&[0.5, 0.5]);
        assert_eq!(slot.to_dense(2, 1).unwrap(), [1.5, 2.5]);
        slot.clear();
        assert!(slot.is_empty());
        slot.add(&[3.0, 4.0]);
        assert_eq!(slot.to_dense(2, 1).unwrap(), [3.0, 4.0], "stale values must not leak in");
    }

    #[test]
    fn low_rank_terms_add_to_the_dense_part_and_update_like_it() {
        // A [3 + 2, 2] gradient: rows 0..3 from a rank-2 term, rows 3..5 from a rank-2 term,
        // plus a dense part.
        let mut slot = GradSlot::default();
        slot.add(&[1.0; 10]);
        let dy = Arc::new(vec![1.0, 2.0, 3.0, 4.0]); // [2 samples, 2 cols]
        slot.add_factor(Factor { row0: 0, rows: 3, lhs: vec![1.0, 0.0, 2.0, 0.0, 1.0, 1.0], rhs: Arc::clone(&dy) });
        slot.add_factor(Factor { row0: 3, rows: 2, lhs: vec![1.0, 1.0, 0.0, 2.0], rhs: dy });
        // Row i, col j: 1 + sum_s lhs[s][i] * dy[s][j].
        let want = [2.0, 3.0, 4.0, 5.0, 6.0, 9.0, 2.0, 3.0, 8.0, 11.0];
        assert_eq!(slot.to_dense(10, 2).unwrap(), want);
        let mut w = vec![10.0f32; 10];
        assert!(slot.apply_sgd(&mut w, 2, 0.5));
        let expected: Vec<f32> = want.iter().map(|g| 10.0 - 0.5 * g).collect();
        assert_eq!(w, expected);
        assert!(slot.is_empty() && !slot.apply_sgd(&mut w, 2, 0.5));
    }
}
