//! A safe, bounds-checked front end to the `gemm` crate's single-precision matrix product.
//!
//! `gemm::gemm` takes raw pointers and strides; this module is the only place in the crate that
//! calls it. Every matrix view is checked against its slice when it is built, so a product can
//! never read or write out of bounds. (The crate's only other `unsafe` code is the call of the
//! AVX2/FMA convolution kernels in `conv::kernels::direct`, after the CPU check.)
//!
//! Products run on the calling thread (`gemm::Parallelism::None`): the callers split the work
//! into fixed blocks themselves and spread the blocks over rayon, which keeps every sum in an
//! order that does not depend on the number of threads.
#![allow(unsafe_code)]

/// A read-only view of a dense matrix inside a slice: element `(r, c)` is
/// `data[r * row_stride + c * col_stride]`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct MatRef<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    row_stride: usize,
    col_stride: usize,
}

/// Panics unless a `rows x cols` row-major view with rows `row_stride` apart fits in `len`
/// elements (see [`MatRef::strided`]: a failure is a bug in this crate, not bad input).
fn check_strided(len: usize, rows: usize, cols: usize, row_stride: usize) {
    assert!(row_stride >= cols, "row stride {row_stride} < {cols} columns");
    assert!(
        extent(rows, cols, row_stride, 1) <= len,
        "{rows}x{cols} matrix (row stride {row_stride}) does not fit in {len} elements"
    );
}

impl<'a> MatRef<'a> {
    /// A `rows x cols` row-major matrix whose rows are `row_stride` elements apart
    /// (`row_stride >= cols`). Panics if the slice is too short: callers size their buffers
    /// from the same shapes, so a failure here is a bug in this crate, not bad input.
    pub(crate) fn strided(data: &'a [f32], rows: usize, cols: usize, row_stride: usize) -> Self {
        check_strided(data.len(), rows, cols, row_stride);
        Self { data, rows, cols, row_stride, col_stride: 1 }
    }

    /// A contiguous `rows x cols` row-major matrix.
    pub(crate) fn row_major(data: &'a [f32], rows: usize, cols: usize) -> Self {
        Self::strided(data, rows, cols, cols)
    }

    /// `rows` overlapping windows of `cols` consecutive elements, window `r` starting at
    /// `r * step` (`step` may be smaller than `cols`: the view is read-only, so rows may share
    /// elements). This is how a convolution reads its patches without an im2col copy.
    pub(crate) fn windows(data: &'a [f32], rows: usize, cols: usize, step: usize) -> Self {
        assert!(
            extent(rows, cols, step, 1) <= data.len(),
            "{rows} windows of {cols} (step {step}) do not fit in {} elements",
            data.len()
        );
        Self { data, rows, cols, row_stride: step, col_stride: 1 }
    }

    /// The transposed view (no copy).
    pub(crate) fn t(self) -> Self {
        Self { rows: self.cols, cols: self.rows, row_stride: self.col_stride, col_stride: self.row_stride, ..self }
    }
}

/// A writable view of a dense row-major matrix inside a slice.
#[derive(Debug)]
pub(crate) struct MatMut<'a> {
    data: &'a mut [f32],
    rows: usize,
    cols: usize,
    row_stride: usize,
}

impl<'a> MatMut<'a> {
    /// A `rows x cols` row-major matrix whose rows are `row_stride` elements apart.
    pub(crate) fn strided(data: &'a mut [f32], rows: usize, cols: usize, row_stride: usize) -> Self {
        check_strided(data.len(), rows, cols, row_stride);
        Self { data, rows, cols, row_stride }
    }

    /// A contiguous `rows x cols` row-major matrix.
    pub(crate) fn row_major(data: &'a mut [f32], rows: usize, cols: usize) -> Self {
        Self::strided(data, rows, cols, cols)
    }
}

/// Number of elements a strided matrix spans (0 for an empty matrix).
fn extent(rows: usize, cols: usize, row_stride: usize, col_stride: usize) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        (rows - 1) * row_stride + (cols - 1) * col_stride + 1
    }
}

/// `dst = lhs x rhs` (or `dst += lhs x rhs` when `accumulate`).
///
/// Panics on mismatched shapes (a bug in the caller: all shapes in this crate are derived from
/// one validated configuration).
pub(crate) fn sgemm(dst: MatMut<'_>, accumulate: bool, lhs: MatRef<'_>, rhs: MatRef<'_>) {
    sgemm_scaled(dst, accumulate, lhs, rhs, 1.0);
}

/// `dst = scale * lhs x rhs` (or `dst += scale * lhs x rhs` when `accumulate`).
pub(crate) fn sgemm_scaled(dst: MatMut<'_>, accumulate: bool, lhs: MatRef<'_>, rhs: MatRef<'_>, scale: f32) {
    assert_eq!(lhs.rows, dst.rows, "lhs rows vs dst rows");
    assert_eq!(rhs.cols, dst.cols, "rhs cols vs dst cols");
    assert_eq!(lhs.cols, rhs.rows, "inner dimensions");
    if dst.rows == 0 || dst.cols == 0 {
        return;
    }
    if lhs.cols == 0 {
        if !accumulate {
            for r in 0..dst.rows {
                dst.data[r * dst.row_stride..r * dst.row_stride + dst.cols].fill(0.0);
            }
        }
        return;
    }
    let (m, n, k) = (dst.rows, dst.cols, lhs.cols);
    // SAFETY: every view was checked at construction to lie inside its slice for its shape
    // and strides (all non-negative), and the shapes agree (asserted above), so `gemm` reads
    // and writes only inside `lhs.data`, `rhs.data` and `dst.data`. `dst` is a unique borrow,
    // so it cannot alias the inputs, and a row-major view with `row_stride >= cols` maps each
    // element to a distinct address.
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.data.as_mut_ptr(),
            1,
            dst.row_stride as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.col_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr(),
            rhs.col_stride as isize,
            rhs.row_stride as isize,
            1.0,
            scale,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f32> {
        let mut c = vec![0.0; m * n];
        for i in 0..m {
            for j in 0..n {
                c[i * n + j] = (0..k).map(|p| a[i * k + p] * b[p * n + j]).sum();
            }
        }
        c
    }

    fn pseudo_random(len: usize, seed: u32) -> Vec<f32> {
        let mut s = seed.wrapping_mul(2_654_435_761).wrapping_add(1);
        (0..len)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                (s % 2001) as f32 / 1000.0 - 1.0
            })
            .collect()
    }

    #[test]
    fn product_transposes_and_accumulation_match_naive() {
        let (m, k, n) = (37, 19, 23);
        let a = pseudo_random(m * k, 1);
        let b = pseudo_random(k * n, 2);
        let want = naive(&a, &b, m, k, n);

        let mut c = vec![5.0; m * n];
        sgemm(MatMut::row_major(&mut c, m, n), false, MatRef::row_major(&a, m, k), MatRef::row_major(&b, k, n));
        for (x, y) in c.iter().zip(&want) {
            assert!((x - y).abs() < 1e-4, "{x} vs {y}");
        }

        // (B^T A^T)^T = A B: multiply transposed views of transposed copies.
        let at: Vec<f32> = (0..k * m).map(|i| a[(i % m) * k + i / m]).collect();
        let mut c2 = vec![1.0; m * n];
        sgemm(MatMut::row_major(&mut c2, m, n), true, MatRef::row_major(&at, k, m).t(), MatRef::row_major(&b, k, n));
        for (x, y) in c2.iter().zip(&want) {
            assert!((x - (y + 1.0)).abs() < 1e-4, "{x} vs {y} + 1");
        }
    }

    #[test]
    fn overlapping_windows_multiply_like_a_copied_patch_matrix() {
        // A 1-D "convolution": rows are windows of 3 starting every 2 elements.
        let data: Vec<f32> = (0..9).map(|v| v as f32).collect();
        let kernel = [1.0, 10.0, 100.0];
        let mut out = vec![0.0; 4];
        sgemm(
            MatMut::row_major(&mut out, 4, 1),
            false,
            MatRef::windows(&data, 4, 3, 2),
            MatRef::row_major(&kernel, 3, 1),
        );
        let want: Vec<f32> = (0..4).map(|r| (0..3).map(|j| data[2 * r + j] * kernel[j]).sum()).collect();
        assert_eq!(out, want);
    }

    #[test]
    #[should_panic(expected = "do not fit")]
    fn windows_past_the_end_are_refused() {
        let a = vec![0.0; 8];
        let _ = MatRef::windows(&a, 4, 3, 2);
    }

    #[test]
    #[should_panic(expected = "does not fit")]
    fn short_slice_is_refused() {
        let a = vec![0.0; 5];
        let _ = MatRef::row_major(&a, 2, 3);
    }
}
