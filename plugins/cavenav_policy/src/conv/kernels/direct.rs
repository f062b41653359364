//! Strided convolutions with 8 or 16 filters on x86-64 CPUs with AVX2 and FMA (the `fast`
//! model's two layers): computed directly from a zero-padded copy of a band of input rows,
//! with no patch matrix and no GEMM packing.
//!
//! In the padded band (`wp` pixels wide), kernel row `ky` of output pixel `(r, ox)` is the
//! `kernel * in_c` consecutive floats at `((r * stride + ky) * wp + ox * stride) * in_c`. The
//! forward pass keeps a few output pixels' `out_c` sums in registers and walks their kernel
//! rows; the weight gradient keeps a few taps' `out_c` sums in registers and walks the pixels.
//!
//! Each sum is a chain of fused multiply-adds in the order the im2col path's GEMM takes (taps
//! in patch order; pixels in raster order, in chains of [`CHAIN`] pixels whose sums are then
//! added), so for the `fast` model's layers both paths give the same bits (tested below; the
//! gemm crate takes other orders for a few tiny or very long products, where the two differ
//! by rounding only).

use rayon::prelude::*;

use super::{add_into, band_jobs, block_gradients, finish_band, pad_input_rows, with_scratch, BandJob};
use crate::conv::geometry::ConvGeometry;

/// Pixels summed in one chain by the weight gradient: a block's pixels are cut into chains of
/// 512 (the last one shorter) whose sums are then added. The gemm crate cuts the inner
/// dimension of the im2col path's products the same way when both outer ones are at most 64
/// (the `fast` model's first layer: 8 x 48 from 1,024 pixels), so both paths agree there.
const CHAIN: usize = 512;

/// Output pixels per forward micro-block and taps per weight-gradient micro-block, for 8 and
/// 16 filters: 8 accumulator registers of 8 floats either way.
const PIXELS_8: usize = 8;
const PIXELS_16: usize = 4;
const TAPS_8: usize = 12;
const TAPS_16: usize = 4;

/// Whether this module handles `g` on this CPU.
pub(crate) fn supports(g: &ConvGeometry) -> bool {
    g.stride > 1 && matches!(g.out_c, 8 | 16) && cpu_has_fma()
}

#[cfg(target_arch = "x86_64")]
fn cpu_has_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

#[cfg(not(target_arch = "x86_64"))]
fn cpu_has_fma() -> bool {
    false
}

/// Width, in pixels, of the padded input rows: every window's columns and the whole input row.
fn padded_width(g: &ConvGeometry) -> usize {
    ((g.out_w - 1) * g.stride + g.kernel).max(g.pad_left + g.in_w)
}

/// Padded input rows that output rows `oy0..oy0 + rows` read, written into `dst`.
fn pad_band(g: &ConvGeometry, x_b: &[f32], oy0: usize, rows: usize, dst: &mut [f32]) {
    pad_input_rows(g, x_b, oy0 * g.stride, band_height(g, rows), padded_width(g), dst);
}

/// Padded input rows read by `rows` output rows.
fn band_height(g: &ConvGeometry, rows: usize) -> usize {
    (rows - 1) * g.stride + g.kernel
}

/// Forward pass (see [`super::forward`]); `g` must be [`supports`]ed.
pub(crate) fn forward(
    g: &ConvGeometry,
    x: &[f32],
    w: &[f32],
    b: &[f32],
    relu: bool,
    out: &mut [f32],
    mask: Option<&mut [bool]>,
) {
    let (oc, ow) = (g.out_c, g.out_w);
    // About 256 output pixels per band: enough work per job, and bands to share out even
    // for a batch of one.
    let rows = 256usize.div_ceil(ow).clamp(1, g.out_h);
    let band_len = padded_width(g) * g.in_c;
    let jobs = band_jobs(out, mask, g.out_sample_len(), rows * ow * oc);
    jobs.into_par_iter().for_each(|BandJob { sample, band, out, mask }| {
        let x_b = &x[sample * g.in_sample_len()..][..g.in_sample_len()];
        let nr = out.len() / (ow * oc);
        with_scratch([band_height(g, nr) * band_len, out.len(), 0], |[padded, sums, _]| {
            pad_band(g, x_b, band * rows, nr, padded);
            sums_fma(g, padded, w, sums);
            finish_band(out, sums, b, relu, mask);
        });
    });
}

/// Weight and bias gradients (see [`super::backward_params`]); `g` must be [`supports`]ed.
/// Blocks as the im2col path's: `out_rows_per_block` rows of one sample each.
pub(crate) fn backward_params(g: &ConvGeometry, x: &[f32], dpre: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let band_len = padded_width(g) * g.in_c;
    block_gradients(g, x, dpre, (g.out_rows_per_block(), g.weight_len()), |x_b, oy0, rows, dy, part_w| {
        with_scratch([band_height(g, rows) * band_len, 0, 0], |[padded, _, _]| {
            pad_band(g, x_b, oy0, rows, padded);
            weight_grad_fma(g, padded, dy, part_w);
        });
    })
}

/// Calls the AVX2/FMA forward kernel for `g`'s filter count.
#[allow(unsafe_code, unused_unsafe)]
fn sums_fma(g: &ConvGeometry, padded: &[f32], w: &[f32], sums: &mut [f32]) {
    assert!(supports(g), "direct convolution called without AVX2 and FMA, or for {} filters", g.out_c);
    // SAFETY: `supports` checked that this CPU has AVX2 and FMA, the only requirement of
    // these `#[target_feature]` functions (plain functions off x86-64, where `supports` is
    // false); their bodies are safe code.
    unsafe {
        match g.out_c {
            8 => sums_band::<8, PIXELS_8>(g, padded, w, sums),
            _ => sums_band::<16, PIXELS_16>(g, padded, w, sums),
        }
    }
}

/// Calls the AVX2/FMA weight-gradient kernel for `g`'s filter count.
#[allow(unsafe_code, unused_unsafe)]
fn weight_grad_fma(g: &ConvGeometry, padded: &[f32], dy: &[f32], dw: &mut [f32]) {
    assert!(supports(g), "direct convolution called without AVX2 and FMA, or for {} filters", g.out_c);
    // SAFETY: as in `sums_fma`.
    unsafe {
        match g.out_c {
            8 => weight_grad_band::<8, TAPS_8>(g, padded, dy, dw),
            _ => weight_grad_band::<16, TAPS_16>(g, padded, dy, dw),
        }
    }
}

/// The pre-activation sums of every output pixel of a band (`[rows, out_w, OC]`), `P`
/// pixels at a time, the rest of each row one by one.
#[cfg_attr(target_arch = "x86_64", target_feature(enable = "avx2,fma"))]
fn sums_band<const OC: usize, const P: usize>(g: &ConvGeometry, padded: &[f32], w: &[f32], sums: &mut [f32]) {
    let (s, c, ow) = (g.stride, g.in_c, g.out_w);
    let row_len = padded_width(g) * c;
    for (r, out_row) in sums.chunks_exact_mut(ow * OC).enumerate() {
        let mut ox = 0;
        while ox < ow {
            let at = r * s * row_len + ox * s * c;
            let dst = &mut out_row[ox * OC..];
            if ox + P <= ow {
                pixel_sums::<OC, P>(g, &padded[at..], row_len, w, dst);
                ox += P;
            } else {
                pixel_sums::<OC, 1>(g, &padded[at..], row_len, w, dst);
                ox += 1;
            }
        }
    }
}

/// The sums of `P` consecutive output pixels of one row, whose first window starts at
/// `padded[0]`, into `dst[..P * OC]`.
#[inline(always)]
fn pixel_sums<const OC: usize, const P: usize>(
    g: &ConvGeometry,
    padded: &[f32],
    row_len: usize,
    w: &[f32],
    dst: &mut [f32],
) {
    let (step, kc) = (g.stride * g.in_c, g.kernel * g.in_c);
    let mut acc = [[0.0f32; OC]; P];
    for (ky, w_row) in w.chunks_exact(kc * OC).enumerate() {
        let row = &padded[ky * row_len..];
        let taps: [&[f32]; P] = std::array::from_fn(|i| &row[i * step..][..kc]);
        for (j, wv) in w_row.chunks_exact(OC).enumerate() {
            let wv: &[f32; OC] = wv.try_into().expect("chunks of OC");
            // Index loops: with iterators LLVM loads every pixel's tap before the first
            // multiply-add and runs out of vector registers.
            for i in 0..P {
                let xv = taps[i][j];
                for c in 0..OC {
                    acc[i][c] = xv.mul_add(wv[c], acc[i][c]);
                }
            }
        }
    }
    for (d, a) in dst.chunks_exact_mut(OC).zip(&acc) {
        d.copy_from_slice(a);
    }
}

/// The weight gradient of one block (`[kernel, kernel, in_c, OC]`, overwritten): per kernel
/// row, `J` taps at a time (the rest one by one), each over all the block's pixels.
#[cfg_attr(target_arch = "x86_64", target_feature(enable = "avx2,fma"))]
fn weight_grad_band<const OC: usize, const J: usize>(g: &ConvGeometry, padded: &[f32], dy: &[f32], dw: &mut [f32]) {
    let kc = g.kernel * g.in_c;
    let row_len = padded_width(g) * g.in_c;
    let pixels = dy.len() / OC;
    for (ky, dw_row) in dw.chunks_exact_mut(kc * OC).enumerate() {
        let mut j = 0;
        while j < kc {
            let taps = if j + J <= kc { J } else { 1 };
            for (n, p0) in (0..pixels).step_by(CHAIN).enumerate() {
                let p1 = (p0 + CHAIN).min(pixels);
                let first = n == 0;
                let dst = &mut dw_row[j * OC..];
                let band = &padded[ky * row_len + j..];
                if taps == J {
                    tap_sums::<OC, J>(g, band, row_len, &dy[p0 * OC..p1 * OC], p0, first, dst);
                } else {
                    tap_sums::<OC, 1>(g, band, row_len, &dy[p0 * OC..p1 * OC], p0, first, dst);
                }
            }
            j += taps;
        }
    }
}

/// `sum_p x_p[tap] * dy_p` for `J` consecutive taps over the pixels `p0..` of `dy`
/// (`[pixels, OC]`), where `padded[0]` is the first tap of pixel 0. Written into `dst[..J * OC]`
/// when `first`, else added to it.
#[inline(always)]
fn tap_sums<const OC: usize, const J: usize>(
    g: &ConvGeometry,
    padded: &[f32],
    row_len: usize,
    dy: &[f32],
    p0: usize,
    first: bool,
    dst: &mut [f32],
) {
    let (s, c, ow) = (g.stride, g.in_c, g.out_w);
    let mut acc = [[0.0f32; OC]; J];
    let (mut r, mut ox) = (p0 / ow, p0 % ow);
    for d in dy.chunks_exact(OC) {
        let d: &[f32; OC] = d.try_into().expect("chunks of OC");
        let xs: &[f32; J] = padded[r * s * row_len + ox * s * c..][..J].try_into().expect("J taps");
        for (acc, xv) in acc.iter_mut().zip(xs) {
            for (a, dc) in acc.iter_mut().zip(d) {
                *a = xv.mul_add(*dc, *a);
            }
        }
        ox += 1;
        if ox == ow {
            (r, ox) = (r + 1, 0);
        }
    }
    for (dst, a) in dst.chunks_exact_mut(OC).zip(&acc) {
        if first {
            dst.copy_from_slice(a);
        } else {
            add_into(dst, a);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conv::kernels::im2col;
    use crate::conv::{Activation, Conv2dSpec, Padding};
    use crate::ModelConfig;

    /// Values that round differently when summed in another order.
    fn wavy(len: usize, phase: f32) -> Vec<f32> {
        (0..len).map(|i| (i as f32 * 0.37 + phase).sin()).collect()
    }

    /// One path's outputs: activations, ReLU mask, weight and bias gradients.
    type Outputs = (Vec<f32>, Vec<bool>, Vec<f32>, Vec<f32>);

    /// The outputs of the direct path, then of the im2col path, for `g`.
    fn both_paths(g: &ConvGeometry) -> [Outputs; 2] {
        let x = wavy(g.batch * g.in_sample_len(), 0.0);
        let w = wavy(g.weight_len(), 1.0);
        let b = wavy(g.out_c, 2.0);
        let dy = wavy(g.batch * g.out_sample_len(), 3.0);
        let run = |direct: bool| {
            let (mut out, mut mask) = (vec![0.0; dy.len()], vec![false; dy.len()]);
            let (dw, db) = if direct {
                forward(g, &x, &w, &b, true, &mut out, Some(&mut mask));
                backward_params(g, &x, &dy)
            } else {
                im2col::forward(g, &x, &w, &b, true, &mut out, Some(&mut mask));
                im2col::backward_params(g, &x, &dy)
            };
            (out, mask, dw, db)
        };
        [run(true), run(false)]
    }

    fn same_bits(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(a, b)| a.to_bits() == b.to_bits())
    }

    fn close(a: &[f32], b: &[f32]) -> bool {
        a.len() == b.len() && a.iter().zip(b).all(|(a, b)| (a - b).abs() <= 1e-4 * b.abs().max(1.0))
    }

    #[test]
    fn fast_model_layers_give_the_im2col_paths_bits() {
        let config = ModelConfig::fast();
        for (layer, one) in config.conv_geometries().expect("fast config").iter().enumerate() {
            let g = ConvGeometry { batch: 3, ..*one };
            if !supports(&g) {
                eprintln!("no AVX2+FMA on this CPU: nothing to compare");
                return;
            }
            let [(out, mask, dw, db), (out_ref, mask_ref, dw_ref, db_ref)] = both_paths(&g);
            assert!(same_bits(&out, &out_ref) && mask == mask_ref, "layer {layer}: forward");
            assert!(same_bits(&dw, &dw_ref) && same_bits(&db, &db_ref), "layer {layer}: gradients");
        }
    }

    #[test]
    fn other_shapes_match_the_im2col_path() {
        let mut checked = 0;
        for (kernel, stride, in_c) in [(4, 2, 3), (4, 2, 8), (3, 2, 5), (5, 3, 2), (2, 2, 16)] {
            for out_c in [8, 16] {
                for padding in [Padding::Same, Padding::Valid] {
                    // Rows with remainder pixels, single pixels, blocks longer than a chain.
                    for (in_h, in_w) in [(5, 7), (16, 16), (23, 41), (64, 64)] {
                        let spec =
                            Conv2dSpec { kernel, stride, padding, activation: Activation::Relu, input_grad: true };
                        let Ok(g) = ConvGeometry::new(2, (in_h, in_w, in_c), out_c, &spec) else { continue };
                        if !supports(&g) {
                            return;
                        }
                        let [(out, mask, dw, db), (out_ref, mask_ref, dw_ref, db_ref)] = both_paths(&g);
                        let what = format!("k {kernel} s {stride} c {in_c}->{out_c} {padding:?} {in_h}x{in_w}");
                        assert!(close(&out, &out_ref), "forward: {what}");
                        let masks_differ =
                            mask.iter().zip(&mask_ref).zip(&out_ref).any(|((a, b), v)| a != b && v.abs() > 1e-4);
                        assert!(!masks_differ, "mask: {what}");
                        assert!(close(&dw, &dw_ref) && close(&db, &db_ref), "gradients: {what}");
                        checked += 1;
                    }
                }
            }
        }
        assert!(checked > 50, "only {checked} geometries checked");
    }
}
