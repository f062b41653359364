//! The general implementation (any stride): explicit im2col patch matrices for the forward
//! pass and the weight gradient, and a gather through the transposed kernel for the input
//! gradient.

use rayon::prelude::*;

use super::{BandJob, band_jobs, finish_pixel, partials_buffer, reduce_partials, with_scratch};
use crate::conv::geometry::ConvGeometry;
use crate::sgemm::{MatMut, MatRef, sgemm};

/// Writes the patches of output rows `oy0..oy0 + rows` of one sample `x` (HWC) into `col`
/// (`[rows * out_w, patch_len]`, row-major). Padding reads as zero.
fn im2col(g: &ConvGeometry, x: &[f32], oy0: usize, rows: usize, col: &mut [f32]) {
    let (k, s, c) = (g.kernel, g.stride, g.in_c);
    let patch = g.patch_len();
    let kc = k * c;
    let row_len = g.in_w * c;
    for r in 0..rows {
        let oy = oy0 + r;
        for ox in 0..g.out_w {
            let dst = &mut col[(r * g.out_w + ox) * patch..][..patch];
            let ix0 = (ox * s) as isize - g.pad_left as isize;
            for ky in 0..k {
                let seg = &mut dst[ky * kc..(ky + 1) * kc];
                let iy = (oy * s + ky) as isize - g.pad_top as isize;
                if iy < 0 || iy >= g.in_h as isize {
                    seg.fill(0.0);
                    continue;
                }
                let row = &x[iy as usize * row_len..][..row_len];
                if ix0 >= 0 && ix0 as usize + k <= g.in_w {
                    let start = ix0 as usize * c;
                    seg.copy_from_slice(&row[start..start + kc]);
                } else {
                    for kx in 0..k {
                        let ix = ix0 + kx as isize;
                        let px = &mut seg[kx * c..(kx + 1) * c];
                        if ix < 0 || ix >= g.in_w as isize {
                            px.fill(0.0);
                        } else {
                            px.copy_from_slice(&row[ix as usize * c..][..c]);
                        }
                    }
                }
            }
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

/// Weight and bias gradients (see [`super::backward_params`]).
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
            with_scratch([pixels * patch, pixels * oc, 0], |[col, grad, _]| {
                im2col(g, x_b, oy0, n_rows, col);
                grad.copy_from_slice(&dpre[first..][..grad.len()]);
                let (part_w, part_b) = part.split_at_mut(patch * oc);
                sgemm(
                    MatMut::row_major(part_w, patch, oc),
                    false,
                    MatRef::row_major(col, pixels, patch).t(),
                    MatRef::row_major(grad, pixels, oc),
                );
                for px in grad.chunks_exact(oc) {
                    for (acc, v) in part_b.iter_mut().zip(px) {
                        *acc += v;
                    }
                }
            });
        });
    reduce_partials(partials, patch * oc, oc)
}

/// Input gradient, added into `dx` (see [`super::backward_input`]). Each input pixel gathers
/// the output gradients it contributed to and multiplies them by the transposed kernel, so
/// blocks of input rows are independent.
pub(crate) fn backward_input(g: &ConvGeometry, w: &[f32], dpre: &[f32], dx: &mut [f32]) {
    let (k, ci, oc) = (g.kernel, g.in_c, g.out_c);
    let gpatch = k * k * oc;
    // Transposed kernel: wt[(ky * k + kx) * oc + co][c] = w[ky][kx][c][co].
    let mut wt = vec![0.0f32; gpatch * ci];
    for kk in 0..k * k {
        for c in 0..ci {
            for co in 0..oc {
                wt[(kk * oc + co) * ci + c] = w[(kk * ci + c) * oc + co];
            }
        }
    }
    let rows = g.in_rows_per_block();
    dx.par_chunks_mut(g.in_sample_len())
        .enumerate()
        .for_each(|(bi, dx_b)| {
            let dpre_base = bi * g.out_sample_len();
            dx_b.par_chunks_mut(rows * g.in_w * ci)
                .enumerate()
                .for_each(|(blk, dx_blk)| {
                    let iy0 = blk * rows;
                    let n_rows = dx_blk.len() / (g.in_w * ci);
                    let pixels = n_rows * g.in_w;
                    with_scratch([pixels * gpatch, 0, 0], |[gathered, _, _]| {
                        for r in 0..n_rows {
                            for ix in 0..g.in_w {
                                let dst = &mut gathered[(r * g.in_w + ix) * gpatch..][..gpatch];
                                for (tap, seg) in dst.chunks_exact_mut(oc).enumerate() {
                                    match source_pixel(g, iy0 + r, ix, tap / k, tap % k) {
                                        Some((oy, ox)) => seg.copy_from_slice(
                                            &dpre[dpre_base + (oy * g.out_w + ox) * oc..][..oc],
                                        ),
                                        None => seg.fill(0.0),
                                    }
                                }
                            }
                        }
                        sgemm(
                            MatMut::row_major(dx_blk, pixels, ci),
                            true,
                            MatRef::row_major(gathered, pixels, gpatch),
                            MatRef::row_major(&wt, gpatch, ci),
                        );
                    });
                });
        });
}

/// The output pixel that read input pixel `(iy, ix)` through kernel tap `(ky, kx)`, if any.
#[inline]
fn source_pixel(
    g: &ConvGeometry,
    iy: usize,
    ix: usize,
    ky: usize,
    kx: usize,
) -> Option<(usize, usize)> {
    let s = g.stride;
    let ny = (iy + g.pad_top).checked_sub(ky)?;
    let nx = (ix + g.pad_left).checked_sub(kx)?;
    if ny % s != 0 || nx % s != 0 {
        return None;
    }
    let (oy, ox) = (ny / s, nx / s);
    (oy < g.out_h && ox < g.out_w).then_some((oy, ox))
}
