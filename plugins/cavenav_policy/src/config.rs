//! The architecture of the fusion network as data: a serde config whose defaults are the paper.

use std::collections::BTreeMap;

use cavenav_core::{FeatureKind, FeatureSpec};
use serde::{Deserialize, Serialize};

use crate::conv::{Activation, Conv2dSpec, ConvGeometry, Padding};
use crate::PolicyError;

/// The network's shape. Defaults (and [`ModelConfig::paper`]) are the authors' model: image
/// 64x64x3 -> Conv2D 8 (4x4, ReLU, same) -> Conv2D 16 (4x4, ReLU, same) -> flatten; LiDAR 20 ->
/// Dense 64 -> Dense 64 (ReLU); concatenate -> Dense 128, 64, 32, 16 (ReLU) -> Dense 3 (logits;
/// softmax in [`crate::PolicyNet::predict`]). 8,415,803 parameters.
///
/// **Inputs.** [`ModelConfig::inputs`] names the observation features the network reads (the
/// names of `cavenav_core::ObservationFeatures`): exactly one image feature, which the
/// convolutions read, and any number of vector features, concatenated in `inputs` order into
/// the vector branch (followed by the previous action when [`ModelConfig::previous_action`] is
/// set). The built-in `camera` takes its shape from `image_*` and `lidar` from `lidar_rays`;
/// any other feature's shape is in [`ModelConfig::input_shapes`], which
/// [`ModelConfig::resolve`] fills from the features' specs (a dataset's or an App's), so a
/// config file only lists names: `inputs = ["camera", "lidar", "beacon"]`.
///
/// Missing fields take the paper's values; unknown fields are an error.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// A label for people and file metadata.
    pub name: String,
    /// The observation features the network reads, by name, in order (see the type's docs).
    /// Default: the paper's `["camera", "lidar"]`.
    pub inputs: Vec<String>,
    /// Shape of each input other than `camera` and `lidar`, by name (filled by
    /// [`ModelConfig::resolve`]; a config file may leave it out).
    pub input_shapes: BTreeMap<String, InputShape>,
    /// Height (rows) of the image the convolutions read: the camera's, or the image input's.
    pub image_height: usize,
    /// Width (columns) of that image.
    pub image_width: usize,
    /// Channels of that image (3 = RGB).
    pub image_channels: usize,
    /// LiDAR rays per scan (the length of the `lidar` input; unused without one).
    pub lidar_rays: usize,
    /// Filters of each convolution of the image branch (may be empty: the raw image is flattened).
    pub conv_filters: Vec<usize>,
    /// Kernel height and width of every convolution.
    pub conv_kernel: usize,
    /// Stride of every convolution.
    pub conv_stride: usize,
    /// Padding of every convolution.
    pub conv_padding: Padding,
    /// Widths of the LiDAR branch's dense layers (may be empty: raw LiDAR joins the fusion).
    pub lidar_widths: Vec<usize>,
    /// Beyond the paper: the action applied at the previous tick, one-hot, joins the vector
    /// branch's input, after the vector features (so the paper's inputs give
    /// `lidar_rays + actions` values). It tells the network
    /// which way it was already turning, which the scripted expert also knows; without it a
    /// memoryless policy dithers left-right where the expert's choice is a close call.
    pub previous_action: bool,
    /// Widths of the hidden dense layers after the concatenation.
    pub head_widths: Vec<usize>,
    /// Number of actions (output logits).
    pub actions: usize,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self::paper()
    }
}

/// Kind and per-frame shape of an input feature other than the built-in `camera` and `lidar`
/// (as in its `cavenav_core::FeatureSpec`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputShape {
    /// Vector (joins the vector branch) or image (read by the convolutions).
    pub kind: FeatureKind,
    /// Shape of one frame's value.
    pub shape: Vec<usize>,
}

/// Actions the network chooses between: `cavenav_core::Action`'s forward, left and right.
pub const ACTIONS: usize = cavenav_core::Action::ALL.len();
/// Largest `image_height` and `image_width` (the preset's camera allows 1024 too).
pub const MAX_IMAGE_SIDE: usize = 1024;
/// Largest `image_channels`.
pub const MAX_IMAGE_CHANNELS: usize = 64;
/// Largest `lidar_rays` (the preset's LiDAR allows 1024 too).
pub const MAX_LIDAR_RAYS: usize = 1024;
/// Largest `conv_kernel` and `conv_stride`.
pub const MAX_KERNEL: usize = 32;
/// Most layers in each of `conv_filters`, `lidar_widths` and `head_widths`, and most `inputs`.
pub const MAX_LAYERS: usize = 16;
/// Largest filter count or dense width of one layer.
pub const MAX_LAYER_WIDTH: usize = 65_536;
/// Largest number of values in one frame of an input listed in `input_shapes`.
pub const MAX_INPUT_VALUES: usize = 1 << 24;
/// Most trainable parameters a network may have: 2^28, 1 GiB of `f32` weights (the paper's
/// network has 8.4 million).
pub const MAX_PARAMS: usize = 1 << 28;

/// The paper's inputs, in order.
pub const PAPER_INPUTS: [&str; 2] = [CAMERA, LIDAR];
/// Name of the built-in camera feature.
const CAMERA: &str = "camera";
/// Name of the built-in LiDAR feature.
const LIDAR: &str = "lidar";

/// Name, shape and Glorot fans of one parameter tensor.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParamSpec {
    /// Checkpoint name, e.g. `conv.0.weight`, `head.4.bias`.
    pub name: String,
    /// Row-major shape: conv kernels `[k, k, in, out]`, dense kernels `[in, out]`, biases `[out]`.
    pub shape: Vec<usize>,
    /// `(fan_in, fan_out)` for Glorot initialisation; `None` for biases (initialised to zero).
    pub fans: Option<(usize, usize)>,
}

impl ModelConfig {
    /// The authors' network.
    pub fn paper() -> Self {
        Self {
            name: "paper".into(),
            inputs: PAPER_INPUTS.iter().map(|s| s.to_string()).collect(),
            input_shapes: BTreeMap::new(),
            image_height: 64,
            image_width: 64,
            image_channels: 3,
            lidar_rays: 20,
            conv_filters: vec![8, 16],
            conv_kernel: 4,
            conv_stride: 1,
            conv_padding: Padding::Same,
            lidar_widths: vec![64, 64],
            previous_action: false,
            head_widths: vec![128, 64, 32, 16],
            actions: 3,
        }
    }

    /// The pipeline's default: the paper's layers with stride-2 convolutions (64x64 -> 32x32 ->
    /// 16x16), so the fusion layer reads 4,096 image features instead of 65,536, and the previous
    /// action as an input (see [`ModelConfig::previous_action`]). About 13x fewer
    /// FLOPs than the paper's network, so thousands of evaluation episodes fit in minutes on a
    /// laptop CPU.
    pub fn fast() -> Self {
        Self { name: "fast".into(), conv_stride: 2, previous_action: true, ..Self::paper() }
    }

    /// Beyond the paper: `fast` reading the map memory's crop (`cavenav_memory`, 32 x 32 x 4) in
    /// place of the camera, with the LiDAR: the memory holds what the camera showed (free
    /// space, the goal) and what the agent saw before.
    pub fn memory() -> Self {
        Self {
            name: "memory".into(),
            inputs: vec!["memory".into(), LIDAR.into()],
            image_height: 32,
            image_width: 32,
            image_channels: 4,
            ..Self::fast()
        }
    }

    /// The built-in configs by name: `paper`, `fast` and `memory`.
    pub const BUILTIN: &'static [&'static str] = &["paper", "fast", "memory"];

    /// The built-in config called `name`, if there is one.
    pub fn builtin(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "fast" => Some(Self::fast()),
            "memory" => Some(Self::memory()),
            _ => None,
        }
    }

    /// The convolution spec of layer `index` (the first one needs no input gradient).
    pub fn conv_spec(&self, index: usize) -> Conv2dSpec {
        Conv2dSpec {
            kernel: self.conv_kernel,
            stride: self.conv_stride,
            padding: self.conv_padding,
            activation: Activation::Relu,
            input_grad: index > 0,
        }
    }

    /// The geometry of every convolution for one sample, in order. Errors when a size is out
    /// of its bounds (see [`ModelConfig::validate`]).
    pub fn conv_geometries(&self) -> Result<Vec<ConvGeometry>, PolicyError> {
        self.check_sizes()?;
        self.geometries_of_valid()
    }

    /// [`ModelConfig::conv_geometries`] of a config whose sizes are in bounds.
    fn geometries_of_valid(&self) -> Result<Vec<ConvGeometry>, PolicyError> {
        let mut shape = (self.image_height, self.image_width, self.image_channels);
        let mut out = Vec::with_capacity(self.conv_filters.len());
        for (i, &filters) in self.conv_filters.iter().enumerate() {
            let g = ConvGeometry::new(1, shape, filters, &self.conv_spec(i))
                .map_err(|e| self.invalid(format!("conv layer {i}: {e}")))?;
            shape = (g.out_h, g.out_w, g.out_c);
            out.push(g);
        }
        Ok(out)
    }

    /// Length of the flattened image features (NHWC order).
    pub fn image_features(&self) -> Result<usize, PolicyError> {
        Ok(match self.conv_geometries()?.last() {
            Some(g) => g.out_sample_len(),
            None => self.image_height.saturating_mul(self.image_width).saturating_mul(self.image_channels),
        })
    }

    /// The same config reading `inputs` (names, in order; shapes of new names are filled by
    /// [`ModelConfig::resolve`]).
    pub fn with_inputs<S: AsRef<str>>(mut self, inputs: &[S]) -> Self {
        self.inputs = inputs.iter().map(|s| s.as_ref().to_string()).collect();
        self.input_shapes.retain(|name, _| self.inputs.contains(name));
        self
    }

    /// Kind of input `name`: `None` when it is not an input or its shape is not known yet.
    pub fn input_kind(&self, name: &str) -> Option<FeatureKind> {
        if !self.inputs.iter().any(|i| i == name) {
            return None;
        }
        match name {
            CAMERA => Some(FeatureKind::Image),
            LIDAR => Some(FeatureKind::Vector),
            _ => self.input_shapes.get(name).map(|s| s.kind),
        }
    }

    /// Shape of one frame of input `name`: `None` when it is not an input or its shape is not
    /// known yet.
    pub fn input_shape(&self, name: &str) -> Option<Vec<usize>> {
        self.input_kind(name)?;
        match name {
            CAMERA => Some(vec![self.image_height, self.image_width, self.image_channels]),
            LIDAR => Some(vec![self.lidar_rays]),
            _ => self.input_shapes.get(name).map(|s| s.shape.clone()),
        }
    }

    /// The image input's name (the first one, if the config is invalid and has several).
    pub fn image_input(&self) -> Option<&str> {
        self.inputs_of(FeatureKind::Image).next()
    }

    /// The vector inputs' names, in the order they are concatenated.
    pub fn vector_input_names(&self) -> impl Iterator<Item = &str> + '_ {
        self.inputs_of(FeatureKind::Vector)
    }

    /// The names of the inputs of `kind` (known so far), in `inputs` order.
    fn inputs_of(&self, kind: FeatureKind) -> impl Iterator<Item = &str> + '_ {
        self.inputs.iter().map(String::as_str).filter(move |name| self.input_kind(name) == Some(kind))
    }

    /// Values per sample of the vector input: the vector features in `inputs` order (the
    /// LiDAR's rays for the paper), then the previous action one-hot when
    /// [`ModelConfig::previous_action`] is set.
    pub fn vector_inputs(&self) -> usize {
        let features: usize = self
            .vector_input_names()
            .filter_map(|name| self.input_shape(name))
            .map(|shape| shape.iter().fold(1usize, |n, &d| n.saturating_mul(d)))
            .fold(0usize, usize::saturating_add);
        features.saturating_add(if self.previous_action { self.actions } else { 0 })
    }

    /// Matches the config's inputs with `available` features (a dataset's observations, an
    /// App's `ObservationFeatures`): every input must be there, `camera` and `lidar` with the
    /// config's shapes, an image input with `image_*`, any other input with the shape
    /// recorded in [`ModelConfig::input_shapes`] (recorded here when absent). Returns the
    /// config with the shapes recorded, and the inputs' specs in `inputs` order. The errors
    /// name the feature and both shapes.
    pub fn resolve<'a>(
        &self,
        available: impl IntoIterator<Item = &'a FeatureSpec>,
    ) -> Result<(ModelConfig, Vec<FeatureSpec>), PolicyError> {
        let available: Vec<&FeatureSpec> = available.into_iter().collect();
        let mut config = self.clone();
        let mut specs = Vec::with_capacity(self.inputs.len());
        for name in &self.inputs {
            let Some(spec) = available.iter().find(|s| &s.name == name) else {
                let names: Vec<&str> = available.iter().map(|s| s.name.as_str()).collect();
                return Err(self.invalid(format!(
                    "it reads the feature `{name}`, which is not among the features available ({})",
                    names.join(", ")
                )));
            };
            match self.input_kind(name).zip(self.input_shape(name)) {
                Some((kind, shape)) if (kind, &shape) != (spec.kind, &spec.shape) => {
                    return Err(self.invalid(format!(
                        "it reads `{name}` as {kind:?} {shape:?}, but the feature `{name}` is {:?} {:?}",
                        spec.kind, spec.shape
                    )));
                }
                Some(_) => {}
                None => {
                    let shape = InputShape { kind: spec.kind, shape: spec.shape.clone() };
                    config.input_shapes.insert(name.clone(), shape);
                }
            }
            specs.push((*spec).clone());
        }
        config.validate_resolved()?;
        Ok((config, specs))
    }

    /// Width of the LiDAR features that join the concatenation.
    pub fn lidar_features(&self) -> usize {
        self.lidar_widths.last().copied().unwrap_or(self.vector_inputs())
    }

    /// Checks that the config describes a network; the error names the first problem. Inputs
    /// whose shapes are not known yet pass (see [`ModelConfig::resolve`]); building a network
    /// needs them.
    ///
    /// Every size is bounded before anything is allocated from it: [`MAX_IMAGE_SIDE`],
    /// [`MAX_IMAGE_CHANNELS`], [`MAX_LIDAR_RAYS`], [`MAX_KERNEL`], [`MAX_LAYERS`] layers (and
    /// inputs) of at most [`MAX_LAYER_WIDTH`], [`MAX_INPUT_VALUES`] per extra input, and, once
    /// resolved, [`MAX_PARAMS`] parameters in all. `actions` must be [`ACTIONS`] (3).
    pub fn validate(&self) -> Result<(), PolicyError> {
        self.check_sizes()?;
        self.validate_inputs()?;
        self.geometries_of_valid()?;
        Ok(())
    }

    /// The bounds of [`ModelConfig::validate`] on each size, layer list and `actions`.
    fn check_sizes(&self) -> Result<(), PolicyError> {
        let sizes = [
            ("image_height", self.image_height, MAX_IMAGE_SIDE),
            ("image_width", self.image_width, MAX_IMAGE_SIDE),
            ("image_channels", self.image_channels, MAX_IMAGE_CHANNELS),
            ("lidar_rays", self.lidar_rays, MAX_LIDAR_RAYS),
            ("conv_kernel", self.conv_kernel, MAX_KERNEL),
            ("conv_stride", self.conv_stride, MAX_KERNEL),
        ];
        if let Some((field, v, max)) = sizes.iter().find(|(_, v, max)| !(1..=*max).contains(v)) {
            return Err(self.invalid(format!("`{field}` is {v}; it must be 1..={max}")));
        }
        if self.actions != ACTIONS {
            return Err(self.invalid(format!(
                "`actions` is {}, but the network chooses between exactly {ACTIONS} actions (forward, left, right)",
                self.actions
            )));
        }
        if self.inputs.len() > MAX_LAYERS {
            return Err(self.invalid(format!("`inputs` lists {} features; at most {MAX_LAYERS}", self.inputs.len())));
        }
        for (field, widths) in [
            ("conv_filters", &self.conv_filters),
            ("lidar_widths", &self.lidar_widths),
            ("head_widths", &self.head_widths),
        ] {
            if widths.len() > MAX_LAYERS {
                return Err(self.invalid(format!("`{field}` has {} layers; at most {MAX_LAYERS}", widths.len())));
            }
            if let Some(i) = widths.iter().position(|w| !(1..=MAX_LAYER_WIDTH).contains(w)) {
                return Err(self.invalid(format!("`{field}[{i}]` is {}; it must be 1..={MAX_LAYER_WIDTH}", widths[i])));
            }
        }
        Ok(())
    }

    /// Every parameter tensor, in the network's order (conv, LiDAR, head; weight before bias).
    /// Needs a resolved config (every input's shape known).
    pub fn param_specs(&self) -> Result<Vec<ParamSpec>, PolicyError> {
        self.validate_resolved()?;
        self.specs_of_valid()
    }

    /// [`ModelConfig::param_specs`] of a config whose sizes passed [`ModelConfig::validate`]
    /// (which bounds them so no product below overflows).
    fn specs_of_valid(&self) -> Result<Vec<ParamSpec>, PolicyError> {
        let mut specs = Vec::new();
        let mut push = |prefix: &str, i: usize, weight: Vec<usize>, fans: (usize, usize), out: usize| {
            specs.push(ParamSpec { name: format!("{prefix}.{i}.weight"), shape: weight, fans: Some(fans) });
            specs.push(ParamSpec { name: format!("{prefix}.{i}.bias"), shape: vec![out], fans: None });
        };
        let k = self.conv_kernel;
        for (i, g) in self.conv_geometries()?.iter().enumerate() {
            push("conv", i, vec![k, k, g.in_c, g.out_c], (k * k * g.in_c, k * k * g.out_c), g.out_c);
        }
        let mut width = self.vector_inputs();
        for (i, &w) in self.lidar_widths.iter().enumerate() {
            push("lidar", i, vec![width, w], (width, w), w);
            width = w;
        }
        let mut width = self.image_features()? + self.lidar_features();
        for (i, &w) in self.head_widths.iter().chain(std::iter::once(&self.actions)).enumerate() {
            push("head", i, vec![width, w], (width, w), w);
            width = w;
        }
        Ok(specs)
    }

    /// Number of trainable parameters.
    pub fn num_params(&self) -> Result<usize, PolicyError> {
        Ok(self.param_specs()?.iter().map(|p| p.shape.iter().product::<usize>()).sum())
    }

    /// Floating-point operations per sample of the matrix products (2 per multiply-add;
    /// element-wise work not counted): the forward pass, and the backward pass (weight
    /// gradients of every layer, input gradients of every layer but the two that read the
    /// observation).
    pub fn flops_per_sample(&self) -> Result<FlopCount, PolicyError> {
        let specs = self.param_specs()?;
        let mut forward = 0;
        let mut input_grads = 0;
        for (i, g) in self.conv_geometries()?.iter().enumerate() {
            let macs = g.forward_macs();
            forward += macs;
            input_grads += if i > 0 { macs } else { 0 };
        }
        for spec in specs.iter().filter(|s| s.shape.len() == 2) {
            let macs = spec.shape[0] * spec.shape[1];
            forward += macs;
            input_grads += if spec.name == "lidar.0.weight" { 0 } else { macs };
        }
        Ok(FlopCount { forward: 2 * forward, backward: 2 * (forward + input_grads) })
    }

    /// True when every input's shape is known (the built-ins', or recorded in
    /// [`ModelConfig::input_shapes`]); see [`ModelConfig::resolve`].
    pub fn is_resolved(&self) -> bool {
        self.inputs.iter().all(|name| self.input_kind(name).is_some())
    }

    /// Checks `inputs` and `input_shapes` (see [`ModelConfig::validate`]): names once each,
    /// shapes only for inputs other than the built-ins; once resolved, exactly one image input
    /// with the `image_*` shape and a non-empty vector input.
    fn validate_inputs(&self) -> Result<(), PolicyError> {
        if self.inputs.is_empty() {
            return Err(self.invalid("`inputs` names no feature".into()));
        }
        for (i, name) in self.inputs.iter().enumerate() {
            if self.inputs[..i].contains(name) {
                return Err(self.invalid(format!("input `{name}` is listed twice")));
            }
        }
        for (name, shape) in &self.input_shapes {
            if name == CAMERA || name == LIDAR {
                return Err(
                    self.invalid(format!("`input_shapes` cannot hold `{name}`: its shape is `image_*` / `lidar_rays`"))
                );
            }
            if !self.inputs.contains(name) {
                return Err(self.invalid(format!("`input_shapes` holds `{name}`, which is not an input")));
            }
            if shape.shape.is_empty() || shape.shape.contains(&0) {
                return Err(self.invalid(format!("input `{name}` has the empty shape {:?}", shape.shape)));
            }
            let values = shape.shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d));
            if shape.shape.len() > 3 || values.is_none_or(|n| n > MAX_INPUT_VALUES) {
                return Err(self.invalid(format!(
                    "input `{name}` has the shape {:?}; at most 3 axes and {MAX_INPUT_VALUES} values are allowed",
                    shape.shape
                )));
            }
        }
        let images: Vec<&str> = self.inputs_of(FeatureKind::Image).collect();
        if images.len() > 1 || (self.is_resolved() && images.is_empty()) {
            return Err(self.invalid(format!(
                "the network reads exactly one image feature (the convolutions' input), not {images:?}"
            )));
        }
        let wanted = [self.image_height, self.image_width, self.image_channels];
        if let Some(image) = images.first()
            && let Some(shape) = self.input_shape(image)
            && shape != wanted
        {
            return Err(self.invalid(format!("image input `{image}` is {shape:?} but `image_*` say {wanted:?}")));
        }
        if self.is_resolved() && self.vector_inputs() == 0 {
            return Err(
                self.invalid("the vector branch reads nothing: add a vector feature or `previous_action`".into())
            );
        }
        Ok(())
    }

    /// [`ModelConfig::validate`], every input's shape known, and at most [`MAX_PARAMS`]
    /// parameters.
    fn validate_resolved(&self) -> Result<(), PolicyError> {
        self.validate()?;
        if let Some(name) = self.inputs.iter().find(|name| self.input_kind(name).is_none()) {
            return Err(self.invalid(format!(
                "the shape of input `{name}` is unknown: resolve the config against the features \
                 (ModelConfig::resolve, which `cavenav train` does with the dataset's)"
            )));
        }
        let count = self.specs_of_valid()?.iter().try_fold(0usize, |total, spec| {
            spec.shape.iter().try_fold(1usize, |n, &d| n.checked_mul(d)).and_then(|n| total.checked_add(n))
        });
        match count {
            Some(n) if n <= MAX_PARAMS => Ok(()),
            Some(n) => Err(self.invalid(format!("the network would have {n} parameters; at most {MAX_PARAMS}"))),
            None => Err(self.invalid("the network's parameter count overflows".into())),
        }
    }

    fn invalid(&self, why: String) -> PolicyError {
        PolicyError::Config { name: self.name.clone(), why }
    }
}

/// Floating-point operations of one sample (see [`ModelConfig::flops_per_sample`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FlopCount {
    /// Forward pass.
    pub forward: usize,
    /// Backward pass.
    pub backward: usize,
}

/// How raw observations are scaled before they enter the network.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputNormalization {
    /// u8 pixels are divided by this (255: images in [0, 1]).
    pub image_divisor: f32,
    /// LiDAR ranges in cells are divided by this. The paper's 133 px is 13.3 cells (their rays
    /// reach 12.4 cells, so inputs stay below 1).
    pub lidar_divisor: f32,
}

impl Default for InputNormalization {
    fn default() -> Self {
        Self { image_divisor: 255.0, lidar_divisor: 13.3 }
    }
}

impl InputNormalization {
    /// Normalises LiDAR ranges (cells) in place.
    pub fn normalize_lidar(&self, ranges: &mut [f32]) {
        for r in ranges {
            *r /= self.lidar_divisor;
        }
    }

    /// Checks that both divisors are finite and positive.
    pub fn validate(&self) -> Result<(), PolicyError> {
        for (field, v) in [("image_divisor", self.image_divisor), ("lidar_divisor", self.lidar_divisor)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(PolicyError::Input {
                    what: "input normalisation",
                    expected: format!("a positive `{field}`"),
                    found: v.to_string(),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_config_has_the_papers_parameter_count() {
        let c = ModelConfig::paper();
        assert_eq!(c.image_features().unwrap(), 65_536);
        assert_eq!(c.image_features().unwrap() + c.lidar_features(), 65_600);
        assert_eq!(c.num_params().unwrap(), 8_415_803);
        let names: Vec<String> = c.param_specs().unwrap().into_iter().map(|p| p.name).collect();
        assert_eq!(names[0], "conv.0.weight");
        assert_eq!(names.last().unwrap(), "head.4.bias");
        assert_eq!(names.len(), 2 * (2 + 2 + 5));
        // conv 64*64*(48*8 + 128*16), LiDAR 20*64 + 64*64, head 65600*128 + 128*64 + 64*32 + 32*16 + 16*3.
        let macs = 64 * 64 * (48 * 8 + 128 * 16)
            + (20 * 64 + 64 * 64)
            + (65_600 * 128 + 128 * 64 + 64 * 32 + 32 * 16 + 16 * 3);
        let flops = c.flops_per_sample().unwrap();
        assert_eq!(flops.forward, 2 * macs);
        assert_eq!(flops.backward, 2 * (2 * macs - 64 * 64 * 48 * 8 - 20 * 64));
    }

    #[test]
    fn serde_defaults_to_the_paper_and_rejects_unknown_fields() {
        let c: ModelConfig = serde_json::from_str("{}").unwrap();
        assert_eq!(c, ModelConfig::paper());
        let c: ModelConfig =
            serde_json::from_str(r#"{"name": "small", "conv_stride": 2, "head_widths": [32]}"#).unwrap();
        assert_eq!((c.conv_stride, c.head_widths.as_slice(), c.actions), (2, &[32][..], 3));
        // Stride 2 twice: 64 -> 32 -> 16, so 16 * 16 * 16 image features.
        assert_eq!(c.image_features().unwrap(), 4096);
        let err = serde_json::from_str::<ModelConfig>(r#"{"conv_filter": [8]}"#).unwrap_err();
        assert!(err.to_string().contains("unknown field"), "{err}");
        let round: ModelConfig = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        assert_eq!(round, c);
    }

    #[test]
    fn invalid_configs_name_the_problem() {
        let mut c = ModelConfig { name: "bad".into(), ..ModelConfig::paper() };
        c.head_widths = vec![128, 0];
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("bad") && e.contains("head_widths[1]"), "{e}");
        let c = ModelConfig {
            conv_padding: Padding::Valid,
            image_height: 40,
            image_width: 40,
            conv_kernel: 30,
            ..ModelConfig::paper()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("conv layer 1"), "{e}");
        let c = ModelConfig { actions: 0, ..ModelConfig::paper() };
        assert!(c.num_params().unwrap_err().to_string().contains("actions"));
    }

    #[test]
    fn counts_and_sizes_are_bounded_before_use() {
        let check = |c: ModelConfig, needle: &str| {
            let e = c.param_specs().unwrap_err().to_string();
            assert!(e.contains(needle), "{needle}: {e}");
        };
        // The network chooses between forward, left and right: 2 or 100 logits fit nothing.
        for actions in [2, 100] {
            check(ModelConfig { actions, ..ModelConfig::paper() }, "exactly 3 actions");
        }
        check(ModelConfig { head_widths: vec![usize::MAX], ..ModelConfig::paper() }, "head_widths[0]");
        check(ModelConfig { conv_filters: vec![8; 17], ..ModelConfig::paper() }, "at most 16");
        check(ModelConfig { image_width: 1 << 40, ..ModelConfig::paper() }, "`image_width`");
        check(ModelConfig { conv_kernel: usize::MAX, ..ModelConfig::paper() }, "`conv_kernel`");
        // Each layer within bounds, but the whole over MAX_PARAMS: 65,536 x 65,600 weights.
        check(ModelConfig { head_widths: vec![65_536], ..ModelConfig::paper() }, "parameters; at most");
        let mut huge = ModelConfig::paper().with_inputs(&["camera", "lidar", "beacon"]);
        huge.input_shapes
            .insert("beacon".into(), InputShape { kind: FeatureKind::Vector, shape: vec![1 << 40, 1 << 40] });
        let e = huge.validate().unwrap_err().to_string();
        assert!(e.contains("`beacon`") && e.contains("values"), "{e}");
        ModelConfig::paper().validate().unwrap();
    }

    #[test]
    fn normalisation_defaults_and_checks() {
        let n = InputNormalization::default();
        let mut r = [13.3f32, 0.0];
        n.normalize_lidar(&mut r);
        assert_eq!(r, [1.0, 0.0]);
        assert!(InputNormalization { lidar_divisor: 0.0, ..n }.validate().is_err());
        assert!(InputNormalization { image_divisor: f32::NAN, ..n }.validate().is_err());
    }

    fn beacon_spec(len: usize) -> FeatureSpec {
        FeatureSpec::new("beacon", vec![len], cavenav_core::Dtype::F32, FeatureKind::Vector, 1.0)
    }

    fn paper_features() -> Vec<FeatureSpec> {
        let preset = cavenav_core::Preset::paper();
        cavenav_core::ObservationFeatures::builtin(&preset).specs().cloned().collect()
    }

    #[test]
    fn inputs_resolve_against_features_and_widen_the_vector_branch() {
        let mut available = paper_features();
        available.push(beacon_spec(4));
        let config = ModelConfig::fast().with_inputs(&["camera", "lidar", "beacon"]);
        config.validate().unwrap();
        assert!(!config.is_resolved());
        assert!(config.param_specs().unwrap_err().to_string().contains("`beacon` is unknown"));
        let (resolved, specs) = config.resolve(&available).unwrap();
        assert_eq!(specs.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), ["camera", "lidar", "beacon"]);
        assert_eq!(resolved.vector_inputs(), 20 + 4 + 3);
        let lidar0 = resolved.param_specs().unwrap().into_iter().find(|p| p.name == "lidar.0.weight").unwrap();
        assert_eq!(lidar0.shape, [27, 64]);
        // Resolving again is a no-op; a feature of another shape is refused, naming both.
        assert_eq!(resolved.resolve(&available).unwrap().0, resolved);
        *available.last_mut().unwrap() = beacon_spec(5);
        let e = resolved.resolve(&available).unwrap_err().to_string();
        assert!(e.contains("`beacon` as Vector [4]") && e.contains("Vector [5]"), "{e}");
        // The paper's config reads a subset of what a dataset offers.
        let (paper, specs) = ModelConfig::paper().resolve(&available).unwrap();
        assert_eq!((paper, specs.len()), (ModelConfig::paper(), 2));
        let e = config.resolve(&paper_features()).unwrap_err().to_string();
        assert!(e.contains("`beacon`, which is not among the features available (camera, lidar)"), "{e}");
    }

    #[test]
    fn input_lists_need_one_image_and_unique_names() {
        let e = ModelConfig::paper().with_inputs(&["lidar"]).validate().unwrap_err().to_string();
        assert!(e.contains("exactly one image"), "{e}");
        let e = ModelConfig::paper().with_inputs(&["camera", "camera"]).validate().unwrap_err().to_string();
        assert!(e.contains("twice"), "{e}");
        let no_vector = ModelConfig { previous_action: false, ..ModelConfig::paper() }.with_inputs(&["camera"]);
        assert!(no_vector.validate().unwrap_err().to_string().contains("vector branch reads nothing"));
        let camera_only = ModelConfig { previous_action: true, ..ModelConfig::paper() }.with_inputs(&["camera"]);
        assert_eq!(camera_only.vector_inputs(), 3, "the previous action alone feeds the vector branch");
        // Old configs (no `inputs`) read the paper's sensors.
        let old: ModelConfig = serde_json::from_str(r#"{"name": "old", "lidar_rays": 10}"#).unwrap();
        assert_eq!(old.inputs, PAPER_INPUTS);
    }
}
