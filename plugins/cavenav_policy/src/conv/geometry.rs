//! Shapes of a 2-D convolution: padding rules, output size, and how the work is cut into blocks.

use serde::{Deserialize, Serialize};

use crate::PolicyError;

/// How the borders of the input are padded (Keras' `padding` argument).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Padding {
    /// Output size `ceil(in / stride)`. The total padding `max((out - 1) * stride + kernel - in, 0)`
    /// is split as TensorFlow does: `total / 2` before (top/left), the rest after. For the
    /// paper's 4x4 kernel at stride 1 that is 1 row/column before and 2 after.
    #[default]
    Same,
    /// No padding: output size `(in - kernel) / stride + 1`.
    Valid,
}

/// What follows the convolution inside the same op.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Activation {
    /// The raw convolution plus bias.
    #[default]
    Identity,
    /// `max(0, conv + bias)`, fused so that no pre-activation tensor is stored.
    Relu,
}

/// The hyper-parameters of one convolution (square kernel, equal strides).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Conv2dSpec {
    /// Kernel height and width.
    pub kernel: usize,
    /// Step between output pixels, in input pixels (both axes).
    pub stride: usize,
    /// Border rule.
    pub padding: Padding,
    /// Activation fused into the op.
    pub activation: Activation,
    /// Whether the backward pass computes the gradient of the input. Turn it off for a layer
    /// that reads the observation itself: nothing upstream needs that gradient.
    pub input_grad: bool,
}

/// The full shape of one convolution call: NHWC input `[batch, in_h, in_w, in_c]`, HWIO weights
/// `[kernel, kernel, in_c, out_c]`, NHWC output `[batch, out_h, out_w, out_c]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ConvGeometry {
    /// Samples in the batch.
    pub batch: usize,
    /// Input height.
    pub in_h: usize,
    /// Input width.
    pub in_w: usize,
    /// Input channels.
    pub in_c: usize,
    /// Output height.
    pub out_h: usize,
    /// Output width.
    pub out_w: usize,
    /// Output channels (filters).
    pub out_c: usize,
    /// Kernel height and width.
    pub kernel: usize,
    /// Stride on both axes.
    pub stride: usize,
    /// Padding rows above the input.
    pub pad_top: usize,
    /// Padding columns left of the input.
    pub pad_left: usize,
}

/// Output length and padding before, for one axis.
pub(crate) fn axis_output(input: usize, kernel: usize, stride: usize, padding: Padding) -> Option<(usize, usize)> {
    if input == 0 || kernel == 0 || stride == 0 {
        return None;
    }
    match padding {
        Padding::Same => {
            let out = input.div_ceil(stride);
            let total = ((out - 1) * stride + kernel).saturating_sub(input);
            Some((out, total / 2))
        }
        Padding::Valid => (input >= kernel).then(|| ((input - kernel) / stride + 1, 0)),
    }
}

/// Target size of one block's patch matrix, in floats (256 KiB: fits in L2 with its output).
const BLOCK_FLOATS: usize = 64 * 1024;

impl ConvGeometry {
    /// The geometry of `spec` applied to a `[batch, in_h, in_w, in_c]` input with `out_c` filters.
    pub fn new(
        batch: usize,
        (in_h, in_w, in_c): (usize, usize, usize),
        out_c: usize,
        spec: &Conv2dSpec,
    ) -> Result<Self, PolicyError> {
        let bad = |why: String| PolicyError::ConvShape(why);
        if in_c == 0 || out_c == 0 {
            return Err(bad(format!("zero channels (in {in_c}, out {out_c})")));
        }
        let (out_h, pad_top) = axis_output(in_h, spec.kernel, spec.stride, spec.padding).ok_or_else(|| {
            bad(format!("height {in_h} with kernel {} stride {} ({:?})", spec.kernel, spec.stride, spec.padding))
        })?;
        let (out_w, pad_left) = axis_output(in_w, spec.kernel, spec.stride, spec.padding).ok_or_else(|| {
            bad(format!("width {in_w} with kernel {} stride {} ({:?})", spec.kernel, spec.stride, spec.padding))
        })?;
        Ok(Self {
            batch,
            in_h,
            in_w,
            in_c,
            out_h,
            out_w,
            out_c,
            kernel: spec.kernel,
            stride: spec.stride,
            pad_top,
            pad_left,
        })
    }

    /// Floats in one input sample.
    pub fn in_sample_len(&self) -> usize {
        self.in_h * self.in_w * self.in_c
    }

    /// Floats in one output sample.
    pub fn out_sample_len(&self) -> usize {
        self.out_h * self.out_w * self.out_c
    }

    /// Length of one patch (a row of the im2col matrix): `kernel * kernel * in_c`.
    pub fn patch_len(&self) -> usize {
        self.kernel * self.kernel * self.in_c
    }

    /// Number of weights (`kernel * kernel * in_c * out_c`).
    pub fn weight_len(&self) -> usize {
        self.patch_len() * self.out_c
    }

    /// Multiply-accumulates of the forward pass of the whole batch.
    pub fn forward_macs(&self) -> usize {
        self.batch * self.out_h * self.out_w * self.patch_len() * self.out_c
    }

    /// Output rows computed per work block. Depends on the shape only, never on the thread
    /// count, so the fixed-order reductions over blocks are reproducible.
    pub(crate) fn out_rows_per_block(&self) -> usize {
        (BLOCK_FLOATS / (self.out_w * self.patch_len()).max(1)).clamp(1, self.out_h)
    }

    /// Number of output-row blocks per sample (the tests check that cases span several).
    #[cfg(test)]
    pub(crate) fn out_blocks(&self) -> usize {
        self.out_h.div_ceil(self.out_rows_per_block())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_padding_follows_tensorflow() {
        // Paper case: 64 px, kernel 4, stride 1 -> 64 out, pad 1 before (and 2 after).
        assert_eq!(axis_output(64, 4, 1, Padding::Same), Some((64, 1)));
        // Odd kernel: symmetric.
        assert_eq!(axis_output(10, 3, 1, Padding::Same), Some((10, 1)));
        // Stride 2, even input: out 32, total = 31*2+4-64 = 2 -> 1 before.
        assert_eq!(axis_output(64, 4, 2, Padding::Same), Some((32, 1)));
        // Stride 2, odd input: out 4, total = 3*2+3-7 = 2 -> 1 before.
        assert_eq!(axis_output(7, 3, 2, Padding::Same), Some((4, 1)));
        // Kernel 1 stride 2: no padding needed.
        assert_eq!(axis_output(8, 1, 2, Padding::Same), Some((4, 0)));
    }

    #[test]
    fn valid_padding_and_degenerate_shapes() {
        assert_eq!(axis_output(64, 4, 1, Padding::Valid), Some((61, 0)));
        assert_eq!(axis_output(64, 4, 2, Padding::Valid), Some((31, 0)));
        assert_eq!(axis_output(3, 4, 1, Padding::Valid), None);
        assert_eq!(axis_output(8, 0, 1, Padding::Same), None);
        assert_eq!(axis_output(8, 3, 0, Padding::Same), None);
    }

    #[test]
    fn geometry_rejects_impossible_shapes() {
        let spec = Conv2dSpec {
            kernel: 5,
            stride: 1,
            padding: Padding::Valid,
            activation: Activation::Relu,
            input_grad: true,
        };
        assert!(ConvGeometry::new(1, (4, 8, 3), 8, &spec).is_err());
        assert!(ConvGeometry::new(1, (8, 8, 0), 8, &spec).is_err());
        let g = ConvGeometry::new(2, (8, 9, 3), 4, &spec).unwrap();
        assert_eq!((g.out_h, g.out_w, g.patch_len()), (4, 5, 75));
    }
}
