//! The architecture of the fusion network as data: a serde config whose defaults are the paper.

use serde::{Deserialize, Serialize};

use crate::PolicyError;
use crate::conv::{Activation, Conv2dSpec, ConvGeometry, Padding};

/// The network's shape. Defaults (and [`ModelConfig::paper`]) are the authors' model: image
/// 64x64x3 -> Conv2D 8 (4x4, ReLU, same) -> Conv2D 16 (4x4, ReLU, same) -> flatten; LiDAR 20 ->
/// Dense 64 -> Dense 64 (ReLU); concatenate -> Dense 128, 64, 32, 16 (ReLU) -> Dense 3 (logits;
/// softmax in [`crate::PolicyNet::predict`]). 8,415,803 parameters.
///
/// Missing fields take the paper's values; unknown fields are an error.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelConfig {
    /// A label for people and file metadata.
    pub name: String,
    /// Camera image height (rows).
    pub image_height: usize,
    /// Camera image width (columns).
    pub image_width: usize,
    /// Camera image channels (3 = RGB).
    pub image_channels: usize,
    /// LiDAR rays per scan.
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
    /// Beyond the paper: the action applied at the previous tick, one-hot, joins the LiDAR
    /// branch's input (so that branch reads `lidar_rays + actions` values). It tells the network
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
        Self {
            name: "fast".into(),
            conv_stride: 2,
            previous_action: true,
            ..Self::paper()
        }
    }

    /// The built-in configs by name: `paper` and `fast`.
    pub const BUILTIN: &'static [&'static str] = &["paper", "fast"];

    /// The built-in config called `name`, if there is one.
    pub fn builtin(name: &str) -> Option<Self> {
        match name {
            "paper" => Some(Self::paper()),
            "fast" => Some(Self::fast()),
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

    /// The geometry of every convolution for one sample, in order.
    pub fn conv_geometries(&self) -> Result<Vec<ConvGeometry>, PolicyError> {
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
            None => self.image_height * self.image_width * self.image_channels,
        })
    }

    /// Values per sample of the vector input: the LiDAR rays, then the previous action one-hot
    /// when [`ModelConfig::previous_action`] is set.
    pub fn vector_inputs(&self) -> usize {
        self.lidar_rays + if self.previous_action { self.actions } else { 0 }
    }

    /// Width of the LiDAR features that join the concatenation.
    pub fn lidar_features(&self) -> usize {
        self.lidar_widths.last().copied().unwrap_or(self.vector_inputs())
    }

    /// Checks that the config describes a network; the error names the first problem.
    pub fn validate(&self) -> Result<(), PolicyError> {
        let positive = [
            ("image_height", self.image_height),
            ("image_width", self.image_width),
            ("image_channels", self.image_channels),
            ("lidar_rays", self.lidar_rays),
            ("conv_kernel", self.conv_kernel),
            ("conv_stride", self.conv_stride),
            ("actions", self.actions),
        ];
        if let Some((field, _)) = positive.iter().find(|(_, v)| *v == 0) {
            return Err(self.invalid(format!("`{field}` must be positive")));
        }
        for (field, widths) in [
            ("conv_filters", &self.conv_filters),
            ("lidar_widths", &self.lidar_widths),
            ("head_widths", &self.head_widths),
        ] {
            if let Some(i) = widths.iter().position(|w| *w == 0) {
                return Err(self.invalid(format!("`{field}[{i}]` is zero")));
            }
        }
        self.conv_geometries()?;
        Ok(())
    }

    /// Every parameter tensor, in the network's order (conv, LiDAR, head; weight before bias).
    pub fn param_specs(&self) -> Result<Vec<ParamSpec>, PolicyError> {
        self.validate()?;
        let mut specs = Vec::new();
        let mut push =
            |prefix: &str, i: usize, weight: Vec<usize>, fans: (usize, usize), out: usize| {
                specs.push(ParamSpec {
                    name: format!("{prefix}.{i}.weight"),
                    shape: weight,
                    fans: Some(fans),
                });
                specs.push(ParamSpec {
                    name: format!("{prefix}.{i}.bias"),
                    shape: vec![out],
                    fans: None,
                });
            };
        let k = self.conv_kernel;
        for (i, g) in self.conv_geometries()?.iter().enumerate() {
            push(
                "conv",
                i,
                vec![k, k, g.in_c, g.out_c],
                (k * k * g.in_c, k * k * g.out_c),
                g.out_c,
            );
        }
        let mut width = self.vector_inputs();
        for (i, &w) in self.lidar_widths.iter().enumerate() {
            push("lidar", i, vec![width, w], (width, w), w);
            width = w;
        }
        let mut width = self.image_features()? + self.lidar_features();
        for (i, &w) in self
            .head_widths
            .iter()
            .chain(std::iter::once(&self.actions))
            .enumerate()
        {
            push("head", i, vec![width, w], (width, w), w);
            width = w;
        }
        Ok(specs)
    }

    /// Number of trainable parameters.
    pub fn num_params(&self) -> Result<usize, PolicyError> {
        Ok(self
            .param_specs()?
            .iter()
            .map(|p| p.shape.iter().product::<usize>())
            .sum())
    }

    /// Floating-point operations per sample of the matrix products (2 per multiply-add;
    /// element-wise work not counted): the forward pass, and the backward pass (weight
    /// gradients of every layer, input gradients of every layer but the two that read the
    /// observation).
    pub fn flops_per_sample(&self) -> Result<FlopCount, PolicyError> {
        let mut forward = 0;
        let mut input_grads = 0;
        for (i, g) in self.conv_geometries()?.iter().enumerate() {
            let macs = g.forward_macs();
            forward += macs;
            input_grads += if i > 0 { macs } else { 0 };
        }
        let specs = self.param_specs()?;
        for spec in specs.iter().filter(|s| s.shape.len() == 2) {
            let macs = spec.shape[0] * spec.shape[1];
            forward += macs;
            input_grads += if spec.name == "lidar.0.weight" {
                0
            } else {
                macs
            };
        }
        Ok(FlopCount {
            forward: 2 * forward,
            backward: 2 * (forward + input_grads),
        })
    }

    fn invalid(&self, why: String) -> PolicyError {
        PolicyError::Config {
            name: self.name.clone(),
            why,
        }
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
        Self {
            image_divisor: 255.0,
            lidar_divisor: 13.3,
        }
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
        for (field, v) in [
            ("image_divisor", self.image_divisor),
            ("lidar_divisor", self.lidar_divisor),
        ] {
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
        let names: Vec<String> = c
            .param_specs()
            .unwrap()
            .into_iter()
            .map(|p| p.name)
            .collect();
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
            serde_json::from_str(r#"{"name": "small", "conv_stride": 2, "head_widths": [32]}"#)
                .unwrap();
        assert_eq!(
            (c.conv_stride, c.head_widths.as_slice(), c.actions),
            (2, &[32][..], 3)
        );
        // Stride 2 twice: 64 -> 32 -> 16, so 16 * 16 * 16 image features.
        assert_eq!(c.image_features().unwrap(), 4096);
        let err = serde_json::from_str::<ModelConfig>(r#"{"conv_filter": [8]}"#).unwrap_err();
        assert!(err.to_string().contains("unknown field"), "{err}");
        let round: ModelConfig = serde_json::from_str(&serde_json::to_string(&c).unwrap()).unwrap();
        assert_eq!(round, c);
    }

    #[test]
    fn invalid_configs_name_the_problem() {
        let mut c = ModelConfig {
            name: "bad".into(),
            ..ModelConfig::paper()
        };
        c.head_widths = vec![128, 0];
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("bad") && e.contains("head_widths[1]"), "{e}");
        let c = ModelConfig {
            conv_padding: Padding::Valid,
            conv_kernel: 40,
            ..ModelConfig::paper()
        };
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains("conv layer 1"), "{e}");
        let c = ModelConfig {
            actions: 0,
            ..ModelConfig::paper()
        };
        assert!(c.num_params().unwrap_err().to_string().contains("actions"));
    }

    #[test]
    fn normalisation_defaults_and_checks() {
        let n = InputNormalization::default();
        let mut r = [13.3f32, 0.0];
        n.normalize_lidar(&mut r);
        assert_eq!(r, [1.0, 0.0]);
        assert!(
            InputNormalization {
                lidar_divisor: 0.0,
                ..n
            }
            .validate()
            .is_err()
        );
        assert!(
            InputNormalization {
                image_divisor: f32::NAN,
                ..n
            }
            .validate()
            .is_err()
        );
    }
}
