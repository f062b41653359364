//! A 2-D convolution as a dfdx op with a real backward pass (dfdx 0.13 has none on stable Rust).
//!
//! Layout (documented once, used everywhere in this crate): activations are **NHWC**
//! (`[batch, height, width, channels]`, channels last, as Keras), kernels are **HWIO**
//! (`[kernel, kernel, in_channels, out_channels]`, Keras' `Conv2D.kernel`), biases `[out]`.
//! Flattening an NHWC activation therefore gives Keras' order, and Keras weights load as they are.
//!
//! Forward: patches x kernel as GEMMs over bands of output rows (at stride 1 the patches are
//! read in place through overlapping matrix views; strided layers with 8 or 16 filters are
//! summed directly in vector registers on CPUs with AVX2 and FMA, see `kernels`); ReLU and
//! bias are fused. Backward: the weight and bias gradients (patches^T x output gradient,
//! summed over bands in a fixed order) and, when asked, the input gradient (the output
//! gradient correlated with the flipped kernel). The GEMMs go through the `gemm` crate; bands
//! run in parallel on rayon.

mod geometry;
mod kernels;
#[cfg(test)]
mod tests;

pub use geometry::{Activation, Conv2dSpec, ConvGeometry, Padding};

use dfdx::prelude::{Cpu, PutTape, ReshapeTo, SplitTape, Tape, Tensor, TensorFromVec};
use dfdx::shapes::HasShape;

use crate::param::{lock, Param};
use crate::pool;
use crate::PolicyError;

/// A runtime-shaped 4-D tensor shape: `[batch, height, width, channels]` for activations.
pub type Shape4 = (usize, usize, usize, usize);
/// The shape of one sample's activation: `[height, width, channels]`.
pub type SampleShape = (usize, usize, usize);

/// `act(conv2d(x, weight) + bias)` with the layouts above.
///
/// - `x`: `[batch, in_h, in_w, in_c]`, carrying the tape (if any);
/// - `weight`: a `[kernel, kernel, in_c, out_c]` parameter, `bias`: `[out_c]`; their gradients
///   are **added** into their slots by the backward pass;
/// - returns `[batch, out_h, out_w, out_c]`.
///
/// With a `NoneTape` nothing is kept for a backward pass.
pub fn conv2d<T: Tape<f32, Cpu>>(
    x: Tensor<Shape4, f32, Cpu, T>,
    weight: &Param,
    bias: &Param,
    spec: &Conv2dSpec,
) -> Result<Tensor<Shape4, f32, Cpu, T>, PolicyError> {
    let (batch, in_h, in_w, in_c) = *x.shape();
    let geom = geometry_of(batch, (in_h, in_w, in_c), weight, bias, spec)?;
    let relu = spec.activation == Activation::Relu;

    let (x, mut tape) = x.try_contiguous()?.split_tape();
    let dev = x.device().clone();
    let mut x_data = pool::F32.take(batch * geom.in_sample_len());
    x.copy_into(&mut x_data);

    let mut out = vec![0.0f32; batch * geom.out_sample_len()];
    let mut mask = (T::OWNS_TAPE && relu).then(|| pool::BOOL.take(out.len()));
    kernels::forward(&geom, &x_data, weight.values(), bias.values(), relu, &mut out, mask.as_deref_mut());
    let out = dev.try_tensor_from_vec(out, (batch, geom.out_h, geom.out_w, geom.out_c))?;

    if !T::OWNS_TAPE {
        pool::F32.give(x_data);
        return Ok(out.put_tape(tape));
    }
    let (x_ghost, out_ghost) = (x.ghost(), out.ghost());
    let (w_values, w_grad, b_grad) = (weight.shared_values(), weight.shared_grad(), bias.shared_grad());
    let input_grad = spec.input_grad;
    drop(x);
    tape.add_backward_op(move |grads| {
        // Borrow the output gradient by moving it out, and put it back at the end.
        let dout = std::mem::take(&mut **grads.get_or_alloc_mut(&out_ghost)?);
        let dpre = mask.as_deref().map(|m| kernels::mask_gradient(&dout, m));
        let g = dpre.as_deref().unwrap_or(&dout);
        let (dw, db) = kernels::backward_params(&geom, &x_data, g);
        lock(&w_grad).add(&dw);
        lock(&b_grad).add(&db);
        if input_grad {
            kernels::backward_input(&geom, &w_values, g, grads.get_or_alloc_mut(&x_ghost)?);
        }
        **grads.get_or_alloc_mut(&out_ghost)? = dout;
        pool::F32.give(x_data);
        dpre.into_iter().for_each(|d| pool::F32.give(d));
        mask.into_iter().for_each(|m| pool::BOOL.give(m));
        Ok(())
    });
    Ok(out.put_tape(tape))
}

/// [`conv2d`] on plain buffers, for inference: `x` holds `batch` samples of `in_shape`
/// (`[in_h, in_w, in_c]`, NHWC); returns the output and its sample shape. The same kernels as
/// [`conv2d`] without a tape, so the same bits, with no tensors and no copy of the input.
pub(crate) fn conv2d_values(
    x: &[f32],
    batch: usize,
    in_shape: SampleShape,
    weight: &Param,
    bias: &Param,
    spec: &Conv2dSpec,
) -> Result<(Vec<f32>, SampleShape), PolicyError> {
    let geom = geometry_of(batch, in_shape, weight, bias, spec)?;
    if x.len() != batch * geom.in_sample_len() {
        return Err(PolicyError::ConvShape(format!("{} input values for {batch} samples of {in_shape:?}", x.len())));
    }
    // Every output is written by the kernels (tested), so a pooled buffer needs no zeroing.
    let mut out = pool::F32.take(batch * geom.out_sample_len());
    let relu = spec.activation == Activation::Relu;
    kernels::forward(&geom, x, weight.values(), bias.values(), relu, &mut out, None);
    Ok((out, (geom.out_h, geom.out_w, geom.out_c)))
}

/// The geometry of a convolution of `[batch, in_shape]` by `weight` and `bias`, whose shapes
/// are checked against `spec` and the input's channels.
fn geometry_of(
    batch: usize,
    (in_h, in_w, in_c): SampleShape,
    weight: &Param,
    bias: &Param,
    spec: &Conv2dSpec,
) -> Result<ConvGeometry, PolicyError> {
    let k = spec.kernel;
    let &[kh, kw, w_in, out_c] = weight.shape() else {
        return Err(PolicyError::ConvShape(format!(
            "kernel `{}` has shape {:?}, expected 4 axes",
            weight.name(),
            weight.shape()
        )));
    };
    if (kh, kw, w_in) != (k, k, in_c) {
        return Err(PolicyError::ConvShape(format!(
            "kernel `{}` is [{kh}, {kw}, {w_in}, {out_c}], expected [{k}, {k}, {in_c}, _]",
            weight.name()
        )));
    }
    if bias.shape() != [out_c] {
        return Err(PolicyError::ConvShape(format!(
            "bias `{}` has shape {:?} for {out_c} filters",
            bias.name(),
            bias.shape()
        )));
    }
    ConvGeometry::new(batch, (in_h, in_w, in_c), out_c, spec)
}
