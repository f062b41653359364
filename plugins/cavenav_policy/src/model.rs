//! The CNN + MLP fusion network: parameters, initialisation, forward pass and prediction.

use dfdx::prelude::{Cpu, Merge, NoneTape, ReshapeTo, Tape, Tensor, TensorFromVec};
use dfdx::shapes::HasShape;
use rand::distr::{Distribution, Uniform};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::config::{InputNormalization, ModelConfig};
use crate::conv::{conv2d, conv2d_values, Activation, Shape4};
use crate::dense::{dense, dense_values, DenseSpec, Shape2};
use crate::input::{ImageData, InputBatch, InputLayout, Predictions};
use crate::param::Param;
use crate::pool;
use crate::PolicyError;

/// Images `[B, H, W, C]` as the network reads them (normalised, NHWC), on dfdx's CPU device.
pub type ImageTensor<T = NoneTape> = Tensor<Shape4, f32, Cpu, T>;
/// LiDAR scans `[B, rays]` as the network reads them (normalised).
pub type LidarTensor<T = NoneTape> = Tensor<Shape2, f32, Cpu, T>;
/// Action logits `[B, actions]`.
pub type LogitsTensor<T = NoneTape> = Tensor<Shape2, f32, Cpu, T>;

/// Pixels per parallel task of the image normalisation (a 64x64x3 image is 12,288).
const NORMALIZE_MIN_LEN: usize = 1 << 14;

/// A weight and its bias.
#[derive(Clone, Debug)]
struct Layer {
    weight: Param,
    bias: Param,
}

/// The network, its configuration and the input normalisation it was trained with.
///
/// Runs on dfdx's CPU device. Layouts: images NHWC (channels last), conv kernels HWIO
/// `[k, k, in, out]`, dense kernels `[in, out]` (both as Keras); the image features are
/// flattened in NHWC order and come first in the concatenation, the LiDAR features after them.
#[derive(Clone, Debug)]
pub struct PolicyNet {
    config: ModelConfig,
    normalization: InputNormalization,
    inputs: InputLayout,
    device: Cpu,
    conv: Vec<Layer>,
    lidar: Vec<Layer>,
    head: Vec<Layer>,
}

impl PolicyNet {
    /// A freshly initialised network: Glorot-uniform kernels (`U(-l, l)`,
    /// `l = sqrt(6 / (fan_in + fan_out))`, conv fans counted over the kernel window, as Keras),
    /// zero biases. Parameter `i` draws from ChaCha8 stream `i` of `seed`, so the same seed
    /// always gives the same weights, and changing one layer does not reshuffle the others.
    ///
    /// The input features are those [`InputLayout::assumed`] gives; a network that reads
    /// sensors' features gets their specs with [`PolicyNet::set_inputs`].
    pub fn init(config: &ModelConfig, seed: u64) -> Result<Self, PolicyError> {
        let specs = config.param_specs()?;
        let params = specs
            .into_iter()
            .enumerate()
            .map(|(i, spec)| {
                let len = spec.shape.iter().product();
                let values = match spec.fans {
                    None => vec![0.0; len],
                    Some((fan_in, fan_out)) => {
                        let limit = (6.0 / (fan_in + fan_out) as f64).sqrt() as f32;
                        let dist = Uniform::new_inclusive(-limit, limit).map_err(|e| PolicyError::Config {
                            name: config.name.clone(),
                            why: format!("Glorot limit {limit} of `{}`: {e}", spec.name),
                        })?;
                        let mut rng = ChaCha8Rng::seed_from_u64(seed);
                        rng.set_stream(i as u64);
                        dist.sample_iter(&mut rng).take(len).collect()
                    }
                };
                Param::new(spec.name, spec.shape, values)
            })
            .collect::<Result<Vec<_>, PolicyError>>()?;
        Self::from_params(config, InputNormalization::default(), None, params)
    }

    /// Assembles a network from parameters in [`ModelConfig::param_specs`] order (names and
    /// shapes must match; checked), reading the features `inputs` (by default those
    /// [`InputLayout::assumed`] gives under `normalization`).
    pub(crate) fn from_params(
        config: &ModelConfig,
        normalization: InputNormalization,
        inputs: Option<&[cavenav_core::FeatureSpec]>,
        params: Vec<Param>,
    ) -> Result<Self, PolicyError> {
        normalization.validate()?;
        let inputs = match inputs {
            Some(specs) => InputLayout::new(config, specs)?,
            None => InputLayout::assumed(config, &normalization)?,
        };
        let normalization = inputs.normalization(&normalization);
        let specs = config.param_specs()?;
        if specs.len() != params.len() {
            return Err(PolicyError::Config {
                name: config.name.clone(),
                why: format!("{} parameters for {} tensors", params.len(), specs.len()),
            });
        }
        for (spec, p) in specs.iter().zip(&params) {
            if spec.name != p.name() || spec.shape != p.shape() {
                return Err(PolicyError::Config {
                    name: config.name.clone(),
                    why: format!(
                        "parameter `{}` {:?} where `{}` {:?} belongs",
                        p.name(),
                        p.shape(),
                        spec.name,
                        spec.shape
                    ),
                });
            }
        }
        let mut it = params.into_iter();
        let mut take = |n: usize| -> Vec<Layer> {
            (0..n)
                .map(|_| Layer { weight: it.next().expect("counted above"), bias: it.next().expect("counted above") })
                .collect()
        };
        let conv = take(config.conv_filters.len());
        let lidar = take(config.lidar_widths.len());
        let head = take(config.head_widths.len() + 1);
        Ok(Self { config: config.clone(), normalization, inputs, device: Cpu::default(), conv, lidar, head })
    }

    /// The architecture.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// How observations are normalised for this network.
    pub fn normalization(&self) -> &InputNormalization {
        &self.normalization
    }

    /// Replaces the input normalisation (checked): the image input's normaliser (when it is
    /// raw bytes) and the `lidar` feature's.
    pub fn set_normalization(&mut self, normalization: InputNormalization) -> Result<(), PolicyError> {
        normalization.validate()?;
        self.inputs = self.inputs.with_normalization(&normalization);
        self.normalization = normalization;
        Ok(())
    }

    /// The observation features the network reads, with their normalisers.
    pub fn inputs(&self) -> &InputLayout {
        &self.inputs
    }

    /// Reads the features `specs` (in the config's `inputs` order, with the config's kinds and
    /// shapes), e.g. a dataset's: their dtypes and normalisers replace the assumed ones, and
    /// [`PolicyNet::normalization`] follows.
    pub fn set_inputs(&mut self, specs: &[cavenav_core::FeatureSpec]) -> Result<(), PolicyError> {
        let inputs = InputLayout::new(&self.config, specs)?;
        let normalization = inputs.normalization(&self.normalization);
        normalization.validate()?;
        self.inputs = inputs;
        self.normalization = normalization;
        Ok(())
    }

    /// The dfdx device the network runs on.
    pub fn device(&self) -> &Cpu {
        &self.device
    }

    /// Every parameter, in checkpoint order.
    pub fn params(&self) -> impl Iterator<Item = &Param> {
        self.layers().flat_map(|l| [&l.weight, &l.bias])
    }

    /// Every parameter, mutably.
    pub(crate) fn params_mut(&mut self) -> impl Iterator<Item = &mut Param> {
        self.conv.iter_mut().chain(&mut self.lidar).chain(&mut self.head).flat_map(|l| [&mut l.weight, &mut l.bias])
    }

    fn layers(&self) -> impl Iterator<Item = &Layer> {
        self.conv.iter().chain(&self.lidar).chain(&self.head)
    }

    /// Number of trainable parameters (8,415,803 for the paper).
    pub fn num_params(&self) -> usize {
        self.params().map(Param::len).sum()
    }

    /// Turns a batch of observations into the input tensors of [`PolicyNet::forward`]:
    /// images `[B, H, W, C]` (u8 divided by the image divisor) and LiDAR `[B, rays]`.
    pub fn input_tensors(&self, batch: &InputBatch<'_>) -> Result<(ImageTensor, LidarTensor), PolicyError> {
        let c = &self.config;
        let n = self.batch_len(batch)?;
        let mut pixels = Vec::with_capacity(batch.images.len());
        self.normalize_images(batch, &mut pixels);
        let images = self.device.try_tensor_from_vec(pixels, (n, c.image_height, c.image_width, c.image_channels))?;
        let lidar = self.device.try_tensor_from_vec(batch.lidar.to_vec(), (n, c.vector_inputs()))?;
        Ok((images, lidar))
    }

    /// The number of samples in `batch`, checked: as many images as LiDAR scans, each of the
    /// config's size.
    fn batch_len(&self, batch: &InputBatch<'_>) -> Result<usize, PolicyError> {
        let c = &self.config;
        let rays = c.vector_inputs();
        let n = batch.lidar.len() / rays;
        if n == 0 || !batch.lidar.len().is_multiple_of(rays) {
            return Err(PolicyError::Input {
                what: "LiDAR batch",
                expected: format!("a positive multiple of {rays} values"),
                found: format!("{} values", batch.lidar.len()),
            });
        }
        let image_len = c.image_height * c.image_width * c.image_channels;
        if batch.images.len() != n * image_len {
            return Err(PolicyError::Input {
                what: "image batch",
                expected: format!(
                    "{n} x {}x{}x{} = {} values (to match {n} LiDAR scans)",
                    c.image_height,
                    c.image_width,
                    c.image_channels,
                    n * image_len
                ),
                found: format!("{} values", batch.images.len()),
            });
        }
        Ok(n)
    }

    /// The batch's images as the network reads them (u8 divided by the image divisor), in
    /// place of what `dst` held. Each of the 256 quotients is computed once, with the same
    /// division, and the pixels are looked up in parallel (nothing is zeroed first).
    fn normalize_images(&self, batch: &InputBatch<'_>, dst: &mut Vec<f32>) {
        match batch.images {
            ImageData::U8(px) => {
                let divisor = self.normalization.image_divisor;
                let quotient: [f32; 256] = std::array::from_fn(|v| f32::from(v as u8) / divisor);
                px.par_iter().with_min_len(NORMALIZE_MIN_LEN).map(|&v| quotient[usize::from(v)]).collect_into_vec(dst);
            }
            ImageData::F32(px) => {
                dst.clear();
                dst.extend_from_slice(px);
            }
        }
    }
    /// Logits `[B, actions]` of images `[B, H, W, C]` (normalised, NHWC) and LiDAR `[B, rays]`
    /// (normalised). Records the backward pass on the inputs' tape, if they carry one.
    pub fn forward<T: Tape<f32, Cpu> + Merge<T>>(
        &self,
        images: ImageTensor<T>,
        lidar: LidarTensor<T>,
    ) -> Result<LogitsTensor<T>, PolicyError> {
        let c = &self.config;
        let (n, h, w, ch) = *images.shape();
        if (h, w, ch) != (c.image_height, c.image_width, c.image_channels) {
            return Err(PolicyError::Input {
                what: "image tensor",
                expected: format!("[B, {}, {}, {}]", c.image_height, c.image_width, c.image_channels),
                found: format!("[{n}, {h}, {w}, {ch}]"),
            });
        }
        if *lidar.shape() != (n, c.vector_inputs()) {
            return Err(PolicyError::Input {
                what: "LiDAR tensor",
                expected: format!("[{n}, {}]", c.vector_inputs()),
                found: format!("{:?}", lidar.shape()),
            });
        }
        let mut x = images;
        for (i, layer) in self.conv.iter().enumerate() {
            x = conv2d(x, &layer.weight, &layer.bias, &c.conv_spec(i))?;
        }
        let (n, h, w, ch) = *x.shape();
        let image_features = x.try_reshape_like(&(n, h * w * ch))?;
        let mut l = lidar;
        for (i, layer) in self.lidar.iter().enumerate() {
            l = dense(
                vec![l],
                &layer.weight,
                &layer.bias,
                &DenseSpec { activation: Activation::Relu, input_grad: i > 0 },
            )?;
        }
        let spec = |i: usize| DenseSpec {
            activation: self.head_activation(i),
            // The fusion layer's inputs need gradients only if a branch has layers to train.
            input_grad: i > 0 || !self.conv.is_empty() || !self.lidar.is_empty(),
        };
        let mut y = dense(vec![image_features, l], &self.head[0].weight, &self.head[0].bias, &spec(0))?;
        for (i, layer) in self.head.iter().enumerate().skip(1) {
            y = dense(vec![y], &layer.weight, &layer.bias, &spec(i))?;
        }
        Ok(y)
    }

    /// The activation of head layer `i`: ReLU, except none on the last one (the logits).
    fn head_activation(&self, i: usize) -> Activation {
        if i + 1 == self.head.len() {
            Activation::Identity
        } else {
            Activation::Relu
        }
    }

    /// Action probabilities (softmax of the logits) of a batch, without recording a tape.
    pub fn predict(&self, batch: &InputBatch<'_>) -> Result<Predictions, PolicyError> {
        Ok(Predictions::from_logits(&self.logits(batch)?, self.config.actions))
    }

    /// Logits `[B, actions]` (row-major) of a batch of observations: [`PolicyNet::forward`]
    /// without a tape, on plain buffers. The same kernels run in the same order, so the bits
    /// are the same (tested), without dfdx tensors, zeroed outputs or copies of each layer's
    /// input, which cost a quarter of a batch's inference.
    pub fn logits(&self, batch: &InputBatch<'_>) -> Result<Vec<f32>, PolicyError> {
        let c = &self.config;
        let n = self.batch_len(batch)?;
        let mut x = pool::F32.take_empty(batch.images.len());
        self.normalize_images(batch, &mut x);
        let mut shape = (c.image_height, c.image_width, c.image_channels);
        for (i, layer) in self.conv.iter().enumerate() {
            let (y, next) = conv2d_values(&x, n, shape, &layer.weight, &layer.bias, &c.conv_spec(i))?;
            pool::F32.give(std::mem::replace(&mut x, y));
            shape = next;
        }
        let mut l = batch.lidar.to_vec();
        for layer in &self.lidar {
            let width = l.len() / n;
            l = dense_values(&[(&l, width)], n, &layer.weight, &layer.bias, Activation::Relu)?;
        }
        let features = [(x.as_slice(), shape.0 * shape.1 * shape.2), (l.as_slice(), l.len() / n)];
        let head0 = &self.head[0];
        let mut y = dense_values(&features, n, &head0.weight, &head0.bias, self.head_activation(0))?;
        pool::F32.give(x);
        for (i, layer) in self.head.iter().enumerate().skip(1) {
            let width = y.len() / n;
            y = dense_values(&[(&y, width)], n, &layer.weight, &layer.bias, self.head_activation(i))?;
        }
        Ok(y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn tiny_config() -> ModelConfig {
        ModelConfig {
            name: "tiny".into(),
            image_height: 6,
            image_width: 5,
            image_channels: 2,
            lidar_rays: 4,
            conv_filters: vec![3, 2],
            conv_kernel: 3,
            conv_stride: 1,
            lidar_widths: vec![5],
            head_widths: vec![6],
            actions: 3,
            ..ModelConfig::paper()
        }
    }

    #[test]
    fn network_can_live_in_an_ecs_resource() {
        fn assert_send_sync<T: Send + Sync + 'static>() {}
        assert_send_sync::<PolicyNet>();
    }

    #[test]
    fn paper_network_has_8_415_803_parameters() {
        let net = PolicyNet::init(&ModelConfig::paper(), 0).unwrap();
        assert_eq!(net.num_params(), 8_415_803);
    }

    #[test]
    fn init_is_deterministic_glorot_with_zero_biases() {
        let c = tiny_config();
        let (a, b, other) =
            (PolicyNet::init(&c, 5).unwrap(), PolicyNet::init(&c, 5).unwrap(), PolicyNet::init(&c, 6).unwrap());
        for ((pa, pb), po) in a.params().zip(b.params()).zip(other.params()) {
            assert_eq!(pa.values(), pb.values(), "{}", pa.name());
            if pa.name().ends_with("bias") {
                assert!(pa.values().iter().all(|v| *v == 0.0));
            } else {
                assert_ne!(pa.values(), po.values(), "{}: seeds must matter", pa.name());
            }
        }
        // The paper's fusion kernel: U(-l, l) with l = sqrt(6 / (65600 + 128)).
        let net = PolicyNet::init(&ModelConfig::paper(), 1).unwrap();
        let fusion = net.params().find(|p| p.name() == "head.0.weight").unwrap();
        let limit = (6.0f32 / (65_600.0 + 128.0)).sqrt();
        let max = fusion.values().iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(max <= limit && max > 0.99 * limit, "max |w| {max} vs limit {limit}");
        let mean = fusion.values().iter().map(|v| f64::from(*v)).sum::<f64>() / fusion.len() as f64;
        assert!(mean.abs() < 0.01 * f64::from(limit), "mean {mean}");
    }

    #[test]
    fn predict_gives_probabilities_and_checks_inputs() {
        let c = tiny_config();
        let net = PolicyNet::init(&c, 3).unwrap();
        let images: Vec<u8> = (0..2 * 6 * 5 * 2).map(|i| (i * 7 % 256) as u8).collect();
        let lidar = vec![0.5f32; 8];
        let p = net.predict(&InputBatch { images: ImageData::U8(&images), lidar: &lidar }).unwrap();
        assert_eq!(p.len(), 2);
        assert!((p.row(1).iter().sum::<f32>() - 1.0).abs() < 1e-5);
        // u8 input == f32 input / 255.
        let f: Vec<f32> = images.iter().map(|&v| f32::from(v) / 255.0).collect();
        assert_eq!(p, net.predict(&InputBatch { images: ImageData::F32(&f), lidar: &lidar }).unwrap());
        // A batch's rows equal single-sample predictions.
        let one = net.predict(&InputBatch { images: ImageData::U8(&images[60..]), lidar: &lidar[4..] }).unwrap();
        for (a, b) in one.row(0).iter().zip(p.row(1)) {
            assert!((a - b).abs() < 1e-6);
        }
        let short = net.predict(&InputBatch { images: ImageData::U8(&images[1..]), lidar: &lidar });
        assert!(matches!(short, Err(PolicyError::Input { what: "image batch", .. })));
        let ragged = net.predict(&InputBatch { images: ImageData::U8(&images), lidar: &lidar[1..] });
        assert!(matches!(ragged, Err(PolicyError::Input { what: "LiDAR batch", .. })));
    }

    #[test]
    fn plain_buffer_logits_are_the_tape_free_forward_pass_bit_for_bit() {
        // Stale pooled buffers full of NaN: an output the kernels forgot to write shows.
        let stale: Vec<Vec<f32>> = (0..8).map(|i| vec![f32::NAN; 1 << (12 + i)]).collect();
        stale.into_iter().for_each(|b| pool::F32.give(b));
        let configs = [
            tiny_config(),
            ModelConfig { conv_stride: 2, conv_filters: vec![4, 8, 16], ..tiny_config() },
            ModelConfig { conv_padding: crate::Padding::Valid, ..tiny_config() },
            ModelConfig { conv_filters: vec![], lidar_widths: vec![], head_widths: vec![], ..tiny_config() },
            ModelConfig::fast(),
        ];
        let mut rng = ChaCha8Rng::seed_from_u64(9);
        for (i, c) in configs.iter().enumerate() {
            let net = PolicyNet::init(c, 4).unwrap();
            let image_len = c.image_height * c.image_width * c.image_channels;
            for n in [1, 3, 64] {
                let images: Vec<u8> = (0..n * image_len).map(|_| rand::Rng::random(&mut rng)).collect();
                let lidar: Vec<f32> =
                    (0..n * c.vector_inputs()).map(|_| rand::Rng::random_range(&mut rng, 0.0..1.0)).collect();
                let batch = InputBatch { images: ImageData::U8(&images), lidar: &lidar };
                let (im, li) = net.input_tensors(&batch).unwrap();
                let expected = net.forward::<NoneTape>(im, li).unwrap().as_vec();
                let got = net.logits(&batch).unwrap();
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&expected), "config {i} (`{}`), batch {n}", c.name);
            }
        }
    }

    #[test]
    fn other_architectures_run_from_the_same_code() {
        for c in [
            ModelConfig { conv_stride: 2, conv_filters: vec![4, 4, 4], head_widths: vec![8], ..tiny_config() },
            ModelConfig { conv_filters: vec![], lidar_widths: vec![], head_widths: vec![], ..tiny_config() },
            ModelConfig { conv_padding: crate::Padding::Valid, ..tiny_config() },
        ] {
            let net = PolicyNet::init(&c, 0).unwrap();
            assert_eq!(net.num_params(), c.num_params().unwrap());
            let images = vec![100u8; 6 * 5 * 2];
            let p = net.predict(&InputBatch { images: ImageData::U8(&images), lidar: &[0.1, 0.2, 0.3, 0.4] }).unwrap();
            assert_eq!(p.row(0).len(), c.actions);
        }
    }
}
