//! The arithmetic of the convolution on plain slices, in two implementations:
//!
//! - [`window`] for stride 1 (the paper's case): no im2col matrix at all. The input is
//!   zero-padded band by band, and a band's patches are read as overlapping rows of one strided
//!   matrix view (row `p` starts `in_c` floats after row `p - 1`), multiplied by one kernel row
//!   `ky` at a time. Each padded image row then carries `kernel - 1` wrap-around outputs that
//!   are simply not copied out.
//! - [`direct`] for strides above 1 with 8 or 16 filters on x86-64 CPUs with AVX2 and FMA
//!   (the `fast` model): sums taken straight from a zero-padded band of the input, in
//!   registers, with no patch matrix; the same bits as [`im2col`].
//! - [`im2col`] for any stride: explicit patch matrices, scattered back (col2im) for the input
//!   gradient. The input gradient of strided layers always goes this way.
//!
//! Layouts: input and output NHWC, weights HWIO (`[ky][kx][ci][co]`, i.e. a
//! `[k * k * in_c, out_c]` row-major matrix whose rows match a patch `[(ky * k + kx) * in_c + ci]`).
//!
//! Work is cut into blocks (a sample and a band of rows) whose size depends on the shape only.
//! Each block runs on one thread with single-threaded GEMMs; sums across blocks (weight and
//! bias gradients) are taken in block order afterwards, so results are bit-identical whatever
//! the number of threads.

pub(crate) mod direct;
pub(crate) mod im2col;
pub(crate) mod window;

use std::cell::RefCell;

use rayon::prelude::*;

use super::geometry::ConvGeometry;

/// Forward pass: `out = act(conv(x, w) + b)` for the whole batch; with `mask`, also records
/// which outputs are positive (for the ReLU's backward pass).
pub(crate) fn forward(
    g: &ConvGeometry,
    x: &[f32],
    w: &[f32],
    b: &[f32],
    relu: bool,
    out: &mut [f32],
    mask: Option<&mut [bool]>,
) {
    if g.stride == 1 {
        window::forward(g, x, w, b, relu, out, mask);
    } else if direct::supports(g) {
        direct::forward(g, x, w, b, relu, out, mask);
    } else {
        im2col::forward(g, x, w, b, relu, out, mask);
    }
}

/// One unit of forward work: output rows `band * rows..` of sample `sample`.
struct BandJob<'a> {
    sample: usize,
    band: usize,
    out: &'a mut [f32],
    mask: Option<&'a mut [bool]>,
}

/// Cuts the NHWC output (and its mask) into bands of `band_len` floats that never straddle
/// two samples.
fn band_jobs<'a>(
    out: &'a mut [f32],
    mask: Option<&'a mut [bool]>,
    sample_len: usize,
    band_len: usize,
) -> Vec<BandJob<'a>> {
    let mut jobs = Vec::new();
    let mut masks = mask.map(|m| m.chunks_mut(sample_len));
    for (sample, out_b) in out.chunks_mut(sample_len).enumerate() {
        let mut mask_bands = masks.as_mut().and_then(Iterator::next).map(|m| m.chunks_mut(band_len));
        for (band, out) in out_b.chunks_mut(band_len).enumerate() {
            let mask = mask_bands.as_mut().and_then(Iterator::next);
            jobs.push(BandJob { sample, band, out, mask });
        }
    }
    jobs
}

/// Epilogue of a band whose pre-activation sums `sums` are laid out as `out` (pixel after
/// pixel): [`finish_pixel`] for each.
fn finish_band(out: &mut [f32], sums: &[f32], bias: &[f32], relu: bool, mut mask: Option<&mut [bool]>) {
    let oc = bias.len();
    for (p, (dst, src)) in out.chunks_exact_mut(oc).zip(sums.chunks_exact(oc)).enumerate() {
        let px_mask = mask.as_deref_mut().map(|m| &mut m[p * oc..][..oc]);
        finish_pixel(dst, src, bias, relu, px_mask);
    }
}

/// Epilogue of one output pixel: `act(v + bias)`, and its positivity into the mask.
#[inline]
fn finish_pixel(dst: &mut [f32], src: &[f32], bias: &[f32], relu: bool, mask: Option<&mut [bool]>) {
    bias_act(dst, src, bias, relu);
    if let Some(m) = mask {
        for (m, v) in m.iter_mut().zip(dst.iter()) {
            *m = *v > 0.0;
        }
    }
}

/// Writes padded input rows `py0..py0 + rows` (padded-row indices: row `py` is input row
/// `py - pad_top`) of one sample (`[in_h, in_w, in_c]`) into `dst`
/// (`[rows, wp, in_c]`): `pad_left` zero pixels, the input row, zeros to the padded width.
pub(crate) fn pad_input_rows(g: &ConvGeometry, x_b: &[f32], py0: usize, rows: usize, wp: usize, dst: &mut [f32]) {
    let c = g.in_c;
    let row_len = g.in_w * c;
    for (r, row) in dst.chunks_exact_mut(wp * c).take(rows).enumerate() {
        let iy = (py0 + r) as isize - g.pad_top as isize;
        if iy < 0 || iy >= g.in_h as isize {
            row.fill(0.0);
            continue;
        }
        let (left, rest) = row.split_at_mut(g.pad_left * c);
        let (mid, right) = rest.split_at_mut(row_len);
        left.fill(0.0);
        mid.copy_from_slice(&x_b[iy as usize * row_len..][..row_len]);
        right.fill(0.0);
    }
}

/// Weight and bias gradients `(dw [k, k, in_c, out_c], db [out_c])` from `dpre`, the
/// gradient of the pre-activation (`[batch, out_h, out_w, out_c]`).
pub(crate) fn backward_params(g: &ConvGeometry, x: &[f32], dpre: &[f32]) -> (Vec<f32>, Vec<f32>) {
    if g.stride == 1 {
        window::backward_params(g, x, dpre)
    } else if direct::supports(g) {
        direct::backward_params(g, x, dpre)
    } else {
        im2col::backward_params(g, x, dpre)
    }
}

/// Input gradient from `dpre`, **added** into `dx` (`[batch, in_h, in_w, in_c]`).
pub(crate) fn backward_input(g: &ConvGeometry, w: &[f32], dpre: &[f32], dx: &mut [f32]) {
    if g.stride == 1 {
        window::backward_input(g, w, dpre, dx);
    } else {
        im2col::backward_input(g, w, dpre, dx);
    }
}

/// The ReLU's backward pass: `dout` where the output was positive, else 0 (a pooled buffer).
pub(crate) fn mask_gradient(dout: &[f32], mask: &[bool]) -> Vec<f32> {
    const CHUNK: usize = 1 << 14;
    let mut dpre = crate::pool::F32.take(dout.len());
    dpre.par_chunks_mut(CHUNK).zip(dout.par_chunks(CHUNK)).zip(mask.par_chunks(CHUNK)).for_each(|((d, g), m)| {
        for ((d, g), keep) in d.iter_mut().zip(g).zip(m) {
            *d = if *keep { *g } else { 0.0 };
        }
    });
    dpre
}

thread_local! {
    /// Per-thread scratch buffers, reused across calls.
    static SCRATCH: RefCell<[Vec<f32>; 3]> = const { RefCell::new([Vec::new(), Vec::new(), Vec::new()]) };
}

/// Runs `f` with three scratch buffers of exactly the given lengths. Their contents are stale:
/// callers overwrite every element they read.
fn with_scratch<R>(lens: [usize; 3], f: impl FnOnce([&mut [f32]; 3]) -> R) -> R {
    SCRATCH.with(|cell| {
        let mut guard = cell.borrow_mut();
        let [a, b, c] = &mut *guard;
        for (buf, &len) in [&mut *a, &mut *b, &mut *c].into_iter().zip(&lens) {
            if buf.len() < len {
                buf.resize(len, 0.0);
            }
        }
        f([&mut a[..lens[0]], &mut b[..lens[1]], &mut c[..lens[2]]])
    })
}

/// Weight and bias gradients summed over blocks of `rows` output rows of one sample each:
/// `block(x_b, oy0, nr, dy, part_w)` writes the weight gradient of output rows
/// `oy0..oy0 + nr` of sample `x_b`, whose pre-activation gradient is `dy`, into `part_w`
/// (`weights` floats); the bias gradient is added here. The blocks run in parallel and are
/// summed in block order: `(dw, db)`.
fn block_gradients(
    g: &ConvGeometry,
    x: &[f32],
    dpre: &[f32],
    (rows, weights): (usize, usize),
    block: impl Fn(&[f32], usize, usize, &[f32], &mut [f32]) + Sync,
) -> (Vec<f32>, Vec<f32>) {
    let blocks = g.out_h.div_ceil(rows);
    let oc = g.out_c;
    let part_len = weights + oc;
    let mut partials = partials_buffer(g.batch * blocks * part_len);
    partials.par_chunks_mut(part_len).enumerate().for_each(|(job, part)| {
        let (bi, blk) = (job / blocks, job % blocks);
        let oy0 = blk * rows;
        let nr = rows.min(g.out_h - oy0);
        let x_b = &x[bi * g.in_sample_len()..][..g.in_sample_len()];
        let first = bi * g.out_sample_len() + oy0 * g.out_w * oc;
        let dy = &dpre[first..][..nr * g.out_w * oc];
        let (part_w, part_b) = part.split_at_mut(weights);
        block(x_b, oy0, nr, dy, part_w);
        for px in dy.chunks_exact(oc) {
            add_into(part_b, px);
        }
    });
    reduce_partials(partials, weights, oc)
}

/// A zeroed pooled buffer of `len` floats for per-block partial gradients.
fn partials_buffer(len: usize) -> Vec<f32> {
    let mut buf = crate::pool::F32.take(len);
    buf.fill(0.0);
    buf
}

/// Sums per-block partial gradients (`[blocks][weights ++ biases]`) in block order, in
/// parallel over parameters only: `(dw, db)`. The partials go back to the pool.
fn reduce_partials(partials: Vec<f32>, weights: usize, biases: usize) -> (Vec<f32>, Vec<f32>) {
    const CHUNK: usize = 256;
    let part_len = weights + biases;
    let mut total = vec![0.0f32; part_len];
    total.par_chunks_mut(CHUNK).enumerate().for_each(|(ci, dst)| {
        for part in partials.chunks_exact(part_len) {
            add_into(dst, &part[ci * CHUNK..]);
        }
    });
    crate::pool::F32.give(partials);
    let db = total.split_off(weights);
    (total, db)
}

/// `dst[i] += src[i]` over the shorter of the two.
#[inline]
fn add_into(dst: &mut [f32], src: &[f32]) {
    for (d, v) in dst.iter_mut().zip(src) {
        *d += v;
    }
}

/// `act(v + bias)` for one output pixel's channels.
#[inline]
fn bias_act(dst: &mut [f32], src: &[f32], bias: &[f32], relu: bool) {
    for ((d, s), b) in dst.iter_mut().zip(src).zip(bias) {
        let y = s + b;
        *d = if relu && y <= 0.0 { 0.0 } else { y };
    }
}
