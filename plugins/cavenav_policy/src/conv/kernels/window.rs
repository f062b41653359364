//! The stride-1 implementation: implicit patches read through overlapping matrix views.
//!
//! A band of `rows` output rows needs `rows + kernel - 1` input rows, zero-padded to the width
//! `wp = out_w + kernel - 1`. In that padded band, the patch row of kernel row `ky` for
//! "extended" output position `p = r * wp + ox` starts at float `(r + ky) * wp * in_c + p * in_c`
//! and runs `kernel * in_c` floats: a matrix with row step `in_c`. So
//! `out_ext = sum_ky windows_ky x W[ky]` (`W[ky]` is the `[kernel * in_c, out_c]` slice of the
//! HWIO kernel), where positions `ox >= out_w` wrap into the next row and are discarded.
//! The weight gradient is `W[ky] += windows_ky^T x dY_ext` (wrap positions of `dY_ext` zero),
//! and the input gradient is the same "valid" correlation of the zero-padded output gradient
//! with the flipped, transposed kernel.

use rayon::prelude::*;

use super::{band_jobs, block_gradients, finish_pixel, pad_input_rows, with_scratch, BandJob};
use crate::conv::geometry::ConvGeometry;
use crate::sgemm::{sgemm, MatMut, MatRef};

/// Extended rows per GEMM: about 512, so a band's operands stay in L2.
const TARGET_ROWS: usize = 512;

/// Output (or input) rows per band for a padded width `width`.
fn band_rows(width: usize, limit: usize) -> usize {
    TARGET_ROWS.div_ceil(width).clamp(1, limit)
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
    let (k, c, oc, ow) = (g.kernel, g.in_c, g.out_c, g.out_w);
    let (wp, kc) = (ow + k - 1, k * c);
    let rows = band_rows(wp, g.out_h);
    let jobs = band_jobs(out, mask, g.out_sample_len(), rows * ow * oc);
    jobs.into_par_iter().for_each(|BandJob { sample, band, out, mut mask }| {
        let x_b = &x[sample * g.in_sample_len()..][..g.in_sample_len()];
        let nr = out.len() / (ow * oc);
        let m = (nr - 1) * wp + ow;
        with_scratch([(nr + k - 1) * wp * c, m * oc, 0], |[padded, acc, _]| {
            pad_input_rows(g, x_b, band * rows, nr + k - 1, wp, padded);
            for ky in 0..k {
                sgemm(
                    MatMut::row_major(acc, m, oc),
                    ky > 0,
                    MatRef::windows(&padded[ky * wp * c..], m, kc, c),
                    MatRef::row_major(&w[ky * kc * oc..], kc, oc),
                );
            }
            for r in 0..nr {
                for ox in 0..ow {
                    let at = (r * ow + ox) * oc;
                    let px_mask = mask.as_deref_mut().map(|m| &mut m[at..at + oc]);
                    finish_pixel(&mut out[at..at + oc], &acc[(r * wp + ox) * oc..][..oc], b, relu, px_mask);
                }
            }
        });
    });
}

/// Weight and bias gradients (see [`super::backward_params`]).
pub(crate) fn backward_params(g: &ConvGeometry, x: &[f32], dpre: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let (k, c, oc, ow) = (g.kernel, g.in_c, g.out_c, g.out_w);
    let (wp, kc) = (ow + k - 1, k * c);
    let rows = band_rows(wp, g.out_h);
    block_gradients(g, x, dpre, (rows, k * kc * oc), |x_b, oy0, nr, dy, part_w| {
        let m = (nr - 1) * wp + ow;
        with_scratch([(nr + k - 1) * wp * c, m * oc, 0], |[padded, grad, _]| {
            pad_input_rows(g, x_b, oy0, nr + k - 1, wp, padded);
            // The output gradient in the extended layout, zero at wrap-around positions.
            for r in 0..nr {
                grad[r * wp * oc..][..ow * oc].copy_from_slice(&dy[r * ow * oc..][..ow * oc]);
                if r + 1 < nr {
                    grad[(r * wp + ow) * oc..(r + 1) * wp * oc].fill(0.0);
                }
            }
            for (ky, dw) in part_w.chunks_exact_mut(kc * oc).enumerate() {
                sgemm(
                    MatMut::row_major(dw, kc, oc),
                    false,
                    MatRef::windows(&padded[ky * wp * c..], m, kc, c).t(),
                    MatRef::row_major(grad, m, oc),
                );
            }
        });
    })
}

/// Input gradient, added into `dx` (see [`super::backward_input`]).
///
/// `dx[iy, ix] = sum_{ky', kx'} Q[iy + ky', ix + kx'] x Wf[ky', kx']`, where `Q` is the output
/// gradient padded by `kernel - 1 - pad` before (top/left) and `Wf[ky', kx'][co][ci] =
/// W[k-1-ky'][k-1-kx'][ci][co]`: a stride-1 "valid" correlation, done like the forward pass.
pub(crate) fn backward_input(g: &ConvGeometry, w: &[f32], dpre: &[f32], dx: &mut [f32]) {
    let (k, c, oc, ow, iw) = (g.kernel, g.in_c, g.out_c, g.out_w, g.in_w);
    let (wq, ko) = (iw + k - 1, k * oc);
    let (q_top, q_left) = (k - 1 - g.pad_top, k - 1 - g.pad_left);
    let mut wf = vec![0.0f32; k * ko * c];
    for ky in 0..k {
        for kx in 0..k {
            for co in 0..oc {
                for ci in 0..c {
                    wf[((ky * k + kx) * oc + co) * c + ci] = w[(((k - 1 - ky) * k + (k - 1 - kx)) * c + ci) * oc + co];
                }
            }
        }
    }
    let rows = band_rows(wq, g.in_h);
    dx.par_chunks_mut(g.in_sample_len()).enumerate().for_each(|(bi, dx_b)| {
        let dpre_b = bi * g.out_sample_len();
        dx_b.par_chunks_mut(rows * iw * c).enumerate().for_each(|(band, dx_band)| {
            let iy0 = band * rows;
            let nr = dx_band.len() / (iw * c);
            let m = (nr - 1) * wq + iw;
            with_scratch([(nr + k - 1) * wq * oc, m * c, 0], |[q, acc, _]| {
                for (r, row) in q.chunks_exact_mut(wq * oc).enumerate() {
                    let oy = (iy0 + r) as isize - q_top as isize;
                    if oy < 0 || oy >= g.out_h as isize {
                        row.fill(0.0);
                        continue;
                    }
                    let (left, rest) = row.split_at_mut(q_left * oc);
                    let (mid, right) = rest.split_at_mut(ow * oc);
                    left.fill(0.0);
                    mid.copy_from_slice(&dpre[dpre_b + oy as usize * ow * oc..][..mid.len()]);
                    right.fill(0.0);
                }
                for ky in 0..k {
                    sgemm(
                        MatMut::row_major(acc, m, c),
                        ky > 0,
                        MatRef::windows(&q[ky * wq * oc..], m, ko, oc),
                        MatRef::row_major(&wf[ky * ko * c..], ko, c),
                    );
                }
                for r in 0..nr {
                    let dst = &mut dx_band[r * iw * c..][..iw * c];
                    for (d, s) in dst.iter_mut().zip(&acc[r * wq * c..]) {
                        *d += s;
                    }
                }
            });
        });
    });
}
