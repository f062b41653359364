//! The general implementation (any stride): explicit im2col patch matrices for the forward
//! pass and the weight gradient, and patch gradients scattered back (col2im) for the input
//! gradient.

use std::ops::Range;

use rayon::prelude::*;

use super::{add_into, band_jobs, block_gradients, finish_band, with_scratch, BandJob};
use crate::conv::geometry::ConvGeometry;
use crate::sgemm::{sgemm, MatMut, MatRef};

/// Walks the patch of output pixel `(oy, ox)` as runs of consecutive floats:
/// `f(offset in the patch, offset in the sample's input or None for padding, length)`.
/// Runs are whole kernel rows where the window lies inside the image, else single pixels.
#[inline]
fn patch_runs(g: &ConvGeometry, oy: usize, ox: usize, mut f: impl FnMut(usize, Option<usize>, usize)) {
    let (k, s, c) = (g.kernel, g.stride, g.in_c);
    let kc = k * c;
    let ix0 = (ox * s) as isize - g.pad_left as isize;
    for ky in 0..k {
        let iy = (oy * s + ky) as isize - g.pad_top as isize;
        if iy < 0 || iy >= g.in_h as isize {
            f(ky * kc, None, kc);
            continue;
        }
        let row = iy as usize * g.in_w;
        if ix0 >= 0 && ix0 as usize + k <= g.in_w {
            f(ky * kc, Some((row + ix0 as usize) * c), kc);
        } else {
            for kx in 0..k {
                let ix = ix0 + kx as isize;
                let inside = ix >= 0 && ix < g.in_w as isize;
                f(ky * kc + kx * c, inside.then(|| (row + ix as usize) * c), c);
            }
        }
    }
}

/// `dst.copy_from_slice(src)` for one run of a patch (a kernel row, `kernel * in_c` floats, or
/// one pixel). With the length known at compile time, as it is here for the built-in models'
/// runs, the copy is a few vector moves; through libc's `memcpy` (a call per 12 or 32 floats)
/// it cost as much as the rest of im2col together.
#[inline(always)]
fn copy_run(dst: &mut [f32], src: &[f32]) {
    #[inline(always)]
    fn fixed<const N: usize>(dst: &mut [f32], src: &[f32]) {
        dst[..N].copy_from_slice(&src[..N]);
    }
    match dst.len() {
        3 => fixed::<3>(dst, src),
        8 => fixed::<8>(dst, src),
        12 => fixed::<12>(dst, src),
        16 => fixed::<16>(dst, src),
        24 => fixed::<24>(dst, src),
        32 => fixed::<32>(dst, src),
        64 => fixed::<64>(dst, src),
        _ => dst.copy_from_slice(src),
    }
}

/// Writes the patches of output rows `oy0..oy0 + rows` of one sample `x` (HWC) into `col`
/// (`[rows * out_w, patch_len]`, row-major). Padding reads as zero.
///
/// Where a kernel row is `kernel * in_c` = 12 or 32 floats (the built-in models' two layers),
/// the pixels whose window lies inside the image horizontally are copied kernel row by kernel
/// row with fixed-size copies (2.8x faster for the first layer than pixel by pixel); the edge
/// pixels, and other shapes, go pixel by pixel.
fn im2col(g: &ConvGeometry, x: &[f32], oy0: usize, rows: usize, col: &mut [f32]) {
    match g.kernel * g.in_c {
        12 => im2col_rows::<12>(g, x, oy0, rows, col),
        32 => im2col_rows::<32>(g, x, oy0, rows, col),
        _ => im2col_pixels(g, x, oy0, rows, col),
    }
}

/// [`im2col`] pixel by pixel, for any shape.
fn im2col_pixels(g: &ConvGeometry, x: &[f32], oy0: usize, rows: usize, col: &mut [f32]) {
    let patch = g.patch_len();
    for (p, dst) in col[..rows * g.out_w * patch].chunks_exact_mut(patch).enumerate() {
        im2col_pixel(g, x, oy0 + p / g.out_w, p % g.out_w, dst);
    }
}

/// The output columns whose window lies inside the image horizontally (`ox * stride >=
/// pad_left` and `ox * stride + kernel <= in_w + pad_left`); possibly empty.
fn inner_columns(g: &ConvGeometry) -> Range<usize> {
    let lo = g.pad_left.div_ceil(g.stride).min(g.out_w);
    let last = (g.in_w + g.pad_left).checked_sub(g.kernel).map(|room| room / g.stride);
    lo..last.map_or(0, |last| (last + 1).min(g.out_w)).max(lo)
}

/// [`im2col`] for kernel rows of `KC` floats: per output row, the edge pixels one by one and
/// the inner ones one kernel row at a time.
fn im2col_rows<const KC: usize>(g: &ConvGeometry, x: &[f32], oy0: usize, rows: usize, col: &mut [f32]) {
    let (s, c, patch) = (g.stride, g.in_c, g.patch_len());
    let inner = inner_columns(g);
    for r in 0..rows {
        let oy = oy0 + r;
        let row_col = &mut col[r * g.out_w * patch..][..g.out_w * patch];
        for ox in (0..inner.start).chain(inner.end..g.out_w) {
            im2col_pixel(g, x, oy, ox, &mut row_col[ox * patch..][..patch]);
        }
        for ky in 0..g.kernel {
            let dsts = row_col[inner.start * patch..inner.end * patch]
                .chunks_exact_mut(patch)
                .map(|p| &mut p[ky * KC..][..KC]);
            match input_row(g, oy, ky, &inner) {
                Some(start) => {
                    for (i, d) in dsts.enumerate() {
                        d.copy_from_slice(&x[start + i * s * c..][..KC]);
                    }
                }
                None => dsts.for_each(|d| d.fill(0.0)),
            }
        }
    }
}

/// Where kernel row `ky` of output pixel `(oy, inner.start)` starts in the sample's input, or
/// `None` when that input row is padding or there is no inner pixel.
fn input_row(g: &ConvGeometry, oy: usize, ky: usize, inner: &Range<usize>) -> Option<usize> {
    if inner.is_empty() {
        return None;
    }
    let iy = (oy * g.stride + ky).checked_sub(g.pad_top).filter(|&iy| iy < g.in_h)?;
    Some((iy * g.in_w + inner.start * g.stride - g.pad_left) * g.in_c)
}

/// The patch of output pixel `(oy, ox)` into `dst` (`patch_len` floats).
#[inline]
fn im2col_pixel(g: &ConvGeometry, x: &[f32], oy: usize, ox: usize, dst: &mut [f32]) {
    patch_runs(g, oy, ox, |at, src, len| {
        let seg = &mut dst[at..at + len];
        match src {
            Some(i) => copy_run(seg, &x[i..i + len]),
            None => seg.fill(0.0),
        }
    });
}

/// Adds the patch rows of one sample's `col` (`[out_h * out_w, patch_len]`) back onto the
/// input pixels they were read from (the adjoint of [`im2col`]); padding taps are dropped.
/// Every input pixel receives its terms in the same order (output pixels in raster order)
/// on the kernel-row path as pixel by pixel, so the sums are the same to the bit.
fn col2im(g: &ConvGeometry, col: &[f32], dx: &mut [f32]) {
    match g.kernel * g.in_c {
        12 => col2im_rows::<12>(g, col, dx),
        32 => col2im_rows::<32>(g, col, dx),
        _ => col2im_pixels(g, col, dx),
    }
}

/// [`col2im`] pixel by pixel, for any shape.
fn col2im_pixels(g: &ConvGeometry, col: &[f32], dx: &mut [f32]) {
    let patch = g.patch_len();
    for (p, src) in col[..g.out_h * g.out_w * patch].chunks_exact(patch).enumerate() {
        col2im_pixel(g, src, p / g.out_w, p % g.out_w, dx);
    }
}

/// [`col2im`] for kernel rows of `KC` floats, as [`im2col_rows`]: per output row, the left
/// edge pixels, the inner ones a kernel row at a time, then the right edge pixels.
fn col2im_rows<const KC: usize>(g: &ConvGeometry, col: &[f32], dx: &mut [f32]) {
    let (s, c, patch) = (g.stride, g.in_c, g.patch_len());
    let inner = inner_columns(g);
    for oy in 0..g.out_h {
        let row_col = &col[oy * g.out_w * patch..][..g.out_w * patch];
        for ox in 0..inner.start {
            col2im_pixel(g, &row_col[ox * patch..][..patch], oy, ox, dx);
        }
        for ky in 0..g.kernel {
            let Some(start) = input_row(g, oy, ky, &inner) else { continue };
            let srcs = row_col[inner.start * patch..inner.end * patch].chunks_exact(patch);
            for (i, src) in srcs.enumerate() {
                add_into(&mut dx[start + i * s * c..][..KC], &src[ky * KC..][..KC]);
            }
        }
        for ox in inner.end..g.out_w {
            col2im_pixel(g, &row_col[ox * patch..][..patch], oy, ox, dx);
        }
    }
}

/// Adds the patch `src` of output pixel `(oy, ox)` onto the input pixels it was read from.
#[inline]
fn col2im_pixel(g: &ConvGeometry, src: &[f32], oy: usize, ox: usize, dx: &mut [f32]) {
    patch_runs(g, oy, ox, |at, dst, len| {
        if let Some(i) = dst {
            add_into(&mut dx[i..i + len], &src[at..at + len]);
        }
    });
}

/// Forward pass (see [`super::forward`]).
pub(crate) fn forward(
    g: &ConvGeometry,
    x: &[f32],
    w: &[f32],
    b: &[f32],
    relu: bool,
    out: &mut [f32],
    mask: Option<&mut [bool]>,
) {
    let rows = g.out_rows_per_block();
    let (patch, oc) = (g.patch_len(), g.out_c);
    let weights = MatRef::row_major(w, patch, oc);
    let jobs = band_jobs(out, mask, g.out_sample_len(), rows * g.out_w * oc);
    jobs.into_par_iter().for_each(|BandJob { sample, band, out, mask }| {
        let x_b = &x[sample * g.in_sample_len()..][..g.in_sample_len()];
        let pixels = out.len() / oc;
        with_scratch([pixels * patch, pixels * oc, 0], |[col, acc, _]| {
            im2col(g, x_b, band * rows, pixels / g.out_w, col);
            sgemm(MatMut::row_major(acc, pixels, oc), false, MatRef::row_major(col, pixels, patch), weights);
            finish_band(out, acc, b, relu, mask);
        });
    });
}

/// Weight and bias gradients (see [`super::backward_params`]). The per-block partial weight
/// gradients are taken transposed (`[out_c, patch_len]`): the gemm crate vectorises the
/// destination's contiguous axis, which is then the long one (48 or 128 taps), not the 8 or 16
/// filters. They are transposed back once after the fixed-order sum.
pub(crate) fn backward_params(g: &ConvGeometry, x: &[f32], dpre: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let (patch, oc) = (g.patch_len(), g.out_c);
    let (dw_t, db) =
        block_gradients(g, x, dpre, (g.out_rows_per_block(), patch * oc), |x_b, oy0, rows, grad, part_wt| {
            let pixels = rows * g.out_w;
            with_scratch([pixels * patch, 0, 0], |[col, _, _]| {
                im2col(g, x_b, oy0, rows, col);
                sgemm(
                    MatMut::row_major(part_wt, oc, patch),
                    false,
                    MatRef::row_major(grad, pixels, oc).t(),
                    MatRef::row_major(col, pixels, patch),
                );
            });
        });
    let mut dw = vec![0.0f32; patch * oc];
    for (co, row) in dw_t.chunks_exact(patch).enumerate() {
        for (p, &v) in row.iter().enumerate() {
            dw[p * oc + co] = v;
        }
    }
    (dw, db)
}

/// Input gradient, added into `dx` (see [`super::backward_input`]): per sample, the patch
/// gradients `dpre x w^T` (`[pixels, patch_len]`, only the taps the forward pass read, so
/// no work is spent on the zeros a stride leaves between them), then [`col2im`].
pub(crate) fn backward_input(g: &ConvGeometry, w: &[f32], dpre: &[f32], dx: &mut [f32]) {
    let (patch, oc) = (g.patch_len(), g.out_c);
    let pixels = g.out_h * g.out_w;
    let weights_t = MatRef::row_major(w, patch, oc).t();
    dx.par_chunks_mut(g.in_sample_len()).enumerate().for_each(|(bi, dx_b)| {
        let dy = &dpre[bi * g.out_sample_len()..][..g.out_sample_len()];
        with_scratch([pixels * patch, 0, 0], |[dcol, _, _]| {
            sgemm(MatMut::row_major(dcol, pixels, patch), false, MatRef::row_major(dy, pixels, oc), weights_t);
            col2im(g, dcol, dx_b);
        });
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::{Activation, Conv2dSpec, Padding};

    #[test]
    fn kernel_row_paths_match_pixel_by_pixel() {
        // Kernel rows of 12 and 32 floats (the fast path) over strides, paddings and sizes that
        // put the image's edges, and windows wider than the image, in every position.
        let mut checked = 0;
        for (kernel, in_c) in [(4, 3), (3, 4), (2, 6), (4, 8), (2, 16)] {
            for stride in [2, 3] {
                for padding in [Padding::Same, Padding::Valid] {
                    for (in_h, in_w) in [(1, 1), (2, 5), (5, 2), (7, 6), (9, 11), (16, 16)] {
                        let spec =
                            Conv2dSpec { kernel, stride, padding, activation: Activation::Identity, input_grad: true };
                        let Ok(g) = ConvGeometry::new(1, (in_h, in_w, in_c), 1, &spec) else { continue };
                        let x: Vec<f32> = (0..g.in_sample_len()).map(|i| i as f32 + 1.0).collect();
                        let patch = g.patch_len();
                        for (oy0, rows) in [(0, g.out_h), (g.out_h / 2, g.out_h - g.out_h / 2)] {
                            let mut fast = vec![f32::NAN; rows * g.out_w * patch];
                            im2col(&g, &x, oy0, rows, &mut fast);
                            let mut slow = vec![f32::NAN; fast.len()];
                            im2col_pixels(&g, &x, oy0, rows, &mut slow);
                            assert!(
                                fast.iter().zip(&slow).all(|(a, b)| a.to_bits() == b.to_bits()),
                                "k {kernel}, c {in_c}, s {stride}, {padding:?}, {in_h}x{in_w}, rows {oy0}+{rows}"
                            );
                            checked += 1;
                        }
                        // The adjoint: terms that round differently in another order.
                        let col: Vec<f32> = (0..g.out_h * g.out_w * patch).map(|i| (i as f32 * 0.37).sin()).collect();
                        let (mut fast, mut slow) = (vec![1.0f32; x.len()], vec![1.0f32; x.len()]);
                        col2im(&g, &col, &mut fast);
                        col2im_pixels(&g, &col, &mut slow);
                        assert!(
                            fast.iter().zip(&slow).all(|(a, b)| a.to_bits() == b.to_bits()),
                            "col2im: k {kernel}, c {in_c}, s {stride}, {padding:?}, {in_h}x{in_w}"
                        );
                    }
                }
            }
        }
        assert!(checked > 80, "only {checked} geometries checked");
    }
}
