//! The general implementation (any stride): explicit im2col patch matrices for the forward
//! pass and the weight gradient, and patch gradients scattered back (col2im) for the input
//! gradient.

use rayon::prelude::*;

use super::{BandJob, add_into, band_jobs, finish_pixel, partials_buffer, reduce_partials, with_scratch};
use crate::conv::geometry::ConvGeometry;
use crate::sgemm::{MatMut, MatRef, sgemm};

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
fn im2col(g: &ConvGeometry, x: &[f32], oy0: usize, rows: usize, col: &mut [f32]) {
    let patch = g.patch_len();
    for r in 0..rows {
        for ox in 0..g.out_w {
            let dst = &mut col[(r * g.out_w + ox) * patch..][..patch];
            patch_runs(g, oy0 + r, ox, |at, src, len| {
                let seg = &mut dst[at..at + len];
                match src {
                    Some(i) => copy_run(seg, &x[i..i + len]),
                    None => seg.fill(0.0),
                }
            });
        }
    }
}

/// Adds the patch rows of one sample's `col` (`[out_h * out_w, patch_len]`) back onto the
/// input pixels they were read from (the adjoint of [`im2col`]); padding taps are dropped.
fn col2im(g: &ConvGeometry, col: &[f32], dx: &mut [f32]) {
    let patch = g.patch_len();
    for oy in 0..g.out_h {
        for ox in 0..g.out_w {
            let src = &col[(oy * g.out_w + ox) * patch..][..patch];
            patch_runs(g, oy, ox, |at, dst, len| {
                if let Some(i) = dst {
                    add_into(&mut dx[i..i + len], &src[at..at + len]);
                }
            });
        }
    }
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
    jobs.into_par_iter().for_each(
        |BandJob {
             sample,
             band,
             out,
             mut mask,
         }| {
            let x_b = &x[sample * g.in_sample_len()..][..g.in_sample_len()];
            let pixels = out.len() / oc;
            with_scratch([pixels * patch, pixels * oc, 0], |[col, acc, _]| {
                im2col(g, x_b, band * rows, pixels / g.out_w, col);
                sgemm(
                    MatMut::row_major(acc, pixels, oc),
                    false,
                    MatRef::row_major(col, pixels, patch),
                    weights,
                );
                for p in 0..pixels {
                    let px_mask = mask.as_deref_mut().map(|m| &mut m[p * oc..(p + 1) * oc]);
                    finish_pixel(
                        &mut out[p * oc..(p + 1) * oc],
                        &acc[p * oc..(p + 1) * oc],
                        b,
                        relu,
                        px_mask,
                    );
                }
            });
        },
    );
}

/// Weight and bias gradients (see [`super::backward_params`]). The per-block partial weight
/// gradients are taken transposed (`[out_c, patch_len]`): the gemm crate vectorises the
/// destination's contiguous axis, which is then the long one (48 or 128 taps), not the 8 or 16
/// filters. They are transposed back once after the fixed-order sum.
pub(crate) fn backward_params(g: &ConvGeometry, x: &[f32], dpre: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let rows = g.out_rows_per_block();
    let blocks = g.out_blocks();
    let (patch, oc) = (g.patch_len(), g.out_c);
    let part_len = patch * oc + oc;
    let mut partials = partials_buffer(g.batch * blocks * part_len);
    partials
        .par_chunks_mut(part_len)
        .enumerate()
        .for_each(|(job, part)| {
            let (bi, blk) = (job / blocks, job % blocks);
            let oy0 = blk * rows;
            let n_rows = rows.min(g.out_h - oy0);
            let pixels = n_rows * g.out_w;
            let x_b = &x[bi * g.in_sample_len()..][..g.in_sample_len()];
            let first = bi * g.out_sample_len() + oy0 * g.out_w * oc;
            let grad = &dpre[first..][..pixels * oc];
            with_scratch([pixels * patch, 0, 0], |[col, _, _]| {
                im2col(g, x_b, oy0, n_rows, col);
                let (part_wt, part_b) = part.split_at_mut(patch * oc);
                sgemm(
                    MatMut::row_major(part_wt, oc, patch),
                    false,
                    MatRef::row_major(grad, pixels, oc).t(),
                    MatRef::row_major(col, pixels, patch),
                );
                for px in grad.chunks_exact(oc) {
                    add_into(part_b, px);
                }
            });
        });
    let (dw_t, db) = reduce_partials(partials, patch * oc, oc);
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
    dx.par_chunks_mut(g.in_sample_len())
        .enumerate()
        .for_each(|(bi, dx_b)| {
            let dy = &dpre[bi * g.out_sample_len()..][..g.out_sample_len()];
            with_scratch([pixels * patch, 0, 0], |[dcol, _, _]| {
                sgemm(
                    MatMut::row_major(dcol, pixels, patch),
                    false,
                    MatRef::row_major(dy, pixels, oc),
                    weights_t,
                );
                col2im(g, dcol, dx_b);
            });
        });
}
