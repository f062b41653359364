//! A batch of observations as the network reads them, and its predictions; and the one place
//! that turns observation features into a network's input rows ([`InputLayout`],
//! [`InputRows`]), used alike by the policy driver and by training.

use cavenav_core::{Action, Dtype, FeatureKind, FeatureSpec, FeatureValue};

use crate::{InputNormalization, ModelConfig, PolicyError};

/// Camera images of a batch, `[batch, height, width, channels]` row-major (HWC per image, the
/// layout cavenav's camera produces).
#[derive(Clone, Copy, Debug)]
pub enum ImageData<'a> {
    /// Raw pixels; divided by [`crate::InputNormalization::image_divisor`] on the way in.
    U8(&'a [u8]),
    /// Pixels already normalised (e.g. `/ 255`).
    F32(&'a [f32]),
}

impl ImageData<'_> {
    /// Number of values.
    pub fn len(&self) -> usize {
        match self {
            Self::U8(v) => v.len(),
            Self::F32(v) => v.len(),
        }
    }

    /// Whether there are no values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One batch of observations: the image input and the vector input of the same samples
/// (build one from features with [`InputRows`]).
#[derive(Clone, Copy, Debug)]
pub struct InputBatch<'a> {
    /// The image input, `[batch, height, width, channels]`.
    pub images: ImageData<'a>,
    /// The vector input, `[batch, values]`, already normalised: the vector features in the
    /// config's `inputs` order (for the paper, the LiDAR ranges / its normaliser), then, with
    /// [`crate::ModelConfig::previous_action`], the one-hot of the action applied at the
    /// previous tick (see [`push_previous_action`]).
    pub lidar: &'a [f32],
}

/// Appends the one-hot encoding of action label `previous` (`actions` values) to a vector
/// input row, for a [`crate::ModelConfig::previous_action`] network.
pub fn push_previous_action(row: &mut Vec<f32>, previous: usize, actions: usize) {
    row.extend((0..actions).map(|a| if a == previous { 1.0 } else { 0.0 }));
}

/// How a network's inputs are made from observation features: the spec of each input
/// feature, in the config's `inputs` order (name, shape, dtype, normaliser, kind, as the
/// sensors declare them), and where its values go.
///
/// The image feature fills the image input: `u8` images are kept raw (the network divides by
/// the spec's normaliser when it makes its tensors, so a training set of images stays bytes),
/// `f32` ones are divided on the way in. Every vector feature, divided by its normaliser (a `u8`
/// one converted to `f32`), is appended to the vector input in order, and the previous action's
/// one-hot last when the config reads it.
#[derive(Clone, Debug, PartialEq)]
pub struct InputLayout {
    specs: Vec<FeatureSpec>,
    image: usize,
    previous_action: bool,
    actions: usize,
    vector_len: usize,
}

impl InputLayout {
    /// The layout of `config` (validated) reading the features `specs` (in `inputs` order:
    /// same names, kinds and shapes as the config says; dtypes and normalisers as the
    /// sensors declare).
    pub fn new(config: &ModelConfig, specs: &[FeatureSpec]) -> Result<Self, PolicyError> {
        config.param_specs()?;
        let names: Vec<&str> = specs.iter().map(|s| s.name.as_str()).collect();
        if names != config.inputs {
            return Err(PolicyError::Input {
                what: "input features",
                expected: format!("{:?} (the config's `inputs`)", config.inputs),
                found: format!("{names:?}"),
            });
        }
        for spec in specs {
            spec.validate().map_err(|e| PolicyError::Config { name: config.name.clone(), why: e.to_string() })?;
            let expected = (config.input_kind(&spec.name), config.input_shape(&spec.name));
            if expected != (Some(spec.kind), Some(spec.shape.clone())) {
                return Err(PolicyError::Input {
                    what: "input feature",
                    expected: format!("`{}` as {:?} {:?} (the config)", spec.name, expected.0, expected.1),
                    found: format!("{:?} {:?}", spec.kind, spec.shape),
                });
            }
        }
        let image = specs
            .iter()
            .position(|s| s.kind == FeatureKind::Image)
            .ok_or_else(|| PolicyError::Config { name: config.name.clone(), why: "no image input".into() })?;
        Ok(Self {
            specs: specs.to_vec(),
            image,
            previous_action: config.previous_action,
            actions: config.actions,
            vector_len: config.vector_inputs(),
        })
    }

    /// The layout a config implies before any sensor declared its features: `camera` `u8` and
    /// `lidar` `f32` divided as `normalization` says, any other input `f32` divided by 1 (replace
    /// it with the real specs: [`crate::PolicyNet::set_inputs`]).
    pub fn assumed(config: &ModelConfig, normalization: &InputNormalization) -> Result<Self, PolicyError> {
        config.param_specs()?;
        let specs: Vec<FeatureSpec> = config
            .inputs
            .iter()
            .map(|name| {
                let kind = config.input_kind(name).unwrap_or(FeatureKind::Vector);
                let shape = config.input_shape(name).unwrap_or_default();
                let (dtype, normaliser) = match name.as_str() {
                    "camera" => (Dtype::U8, normalization.image_divisor),
                    "lidar" => (Dtype::F32, normalization.lidar_divisor),
                    _ => (Dtype::F32, 1.0),
                };
                FeatureSpec::new(name, shape, dtype, kind, normaliser)
            })
            .collect();
        Self::new(config, &specs)
    }

    /// The input features' specs, in order.
    pub fn specs(&self) -> &[FeatureSpec] {
        &self.specs
    }

    /// The image input's spec.
    pub fn image_spec(&self) -> &FeatureSpec {
        &self.specs[self.image]
    }

    /// The spec called `name`, if it is an input.
    pub fn spec(&self, name: &str) -> Option<&FeatureSpec> {
        self.specs.iter().find(|s| s.name == name)
    }

    /// Values of one sample's image input.
    pub fn image_len(&self) -> usize {
        self.image_spec().elements()
    }

    /// Values of one sample's vector input.
    pub fn vector_len(&self) -> usize {
        self.vector_len
    }

    /// True when the image input is kept as raw bytes ([`ImageData::U8`]).
    pub fn raw_image(&self) -> bool {
        self.image_spec().dtype == Dtype::U8
    }

    /// The normalisation these specs imply: the image's normaliser (applied to raw bytes) and
    /// the `lidar` feature's (or `fallback`'s without one).
    pub fn normalization(&self, fallback: &InputNormalization) -> InputNormalization {
        InputNormalization {
            image_divisor: self.image_spec().normaliser,
            lidar_divisor: self.spec("lidar").map_or(fallback.lidar_divisor, |s| s.normaliser),
        }
    }

    /// A copy whose raw image divides by `normalization.image_divisor` and whose `lidar`
    /// feature by `normalization.lidar_divisor`.
    pub(crate) fn with_normalization(&self, normalization: &InputNormalization) -> Self {
        let mut layout = self.clone();
        if layout.raw_image() {
            layout.specs[layout.image].normaliser = normalization.image_divisor;
        }
        for spec in layout.specs.iter_mut().filter(|s| s.name == "lidar") {
            spec.normaliser = normalization.lidar_divisor;
        }
        layout
    }

    /// Appends one sample to `rows`: `values` are the input features' values in order (as
    /// `cavenav_core::ObservationFeatures::extract` gives them), `previous` the action applied at
    /// the previous tick (used when the config reads it). Nothing is appended on an error,
    /// which names the feature.
    pub fn push(&self, rows: &mut InputRows, values: &[FeatureValue<'_>], previous: Action) -> Result<(), PolicyError> {
        if values.len() != self.specs.len() {
            return Err(PolicyError::Input {
                what: "input features of a sample",
                expected: format!("{} values ({:?})", self.specs.len(), self.names()),
                found: format!("{} values", values.len()),
            });
        }
        for (spec, value) in self.specs.iter().zip(values) {
            if value.dtype() != spec.dtype || value.len() != spec.elements() {
                return Err(PolicyError::Input {
                    what: "input feature",
                    expected: format!("`{}` as {} x {}", spec.name, spec.elements(), spec.dtype.name()),
                    found: format!("{} x {}", value.len(), value.dtype().name()),
                });
            }
        }
        match (&mut rows.images, values[self.image]) {
            (ImageRows::U8(out), FeatureValue::U8(v)) => out.extend_from_slice(v),
            (ImageRows::F32(out), FeatureValue::F32(v)) => {
                let divisor = self.image_spec().normaliser;
                out.extend(v.iter().map(|x| x / divisor));
            }
            _ => {
                return Err(PolicyError::Input {
                    what: "input rows",
                    expected: format!("rows made for image `{}`", self.image_spec().name),
                    found: "rows of another layout".into(),
                });
            }
        }
        for (spec, value) in self.specs.iter().zip(values).filter(|(s, _)| s.kind == FeatureKind::Vector) {
            // Divided, not multiplied by the inverse: the paper's LiDAR / 13.3 bit for bit.
            match *value {
                FeatureValue::F32(v) => rows.vector.extend(v.iter().map(|x| x / spec.normaliser)),
                FeatureValue::U8(v) => rows.vector.extend(v.iter().map(|&x| f32::from(x) / spec.normaliser)),
            }
        }
        if self.previous_action {
            push_previous_action(&mut rows.vector, usize::from(previous.label()), self.actions);
        }
        rows.len += 1;
        Ok(())
    }

    fn names(&self) -> Vec<&str> {
        self.specs.iter().map(|s| s.name.as_str()).collect()
    }
}

/// Image inputs of [`InputRows`].
#[derive(Clone, Debug, PartialEq)]
enum ImageRows {
    U8(Vec<u8>),
    F32(Vec<f32>),
}

/// Samples' inputs, back to back, as [`InputLayout::push`] appends them; [`InputRows::batch`]
/// lends them to the network. Reuse one across ticks or mini-batches ([`InputRows::clear`]).
#[derive(Clone, Debug, PartialEq)]
pub struct InputRows {
    images: ImageRows,
    vector: Vec<f32>,
    image_len: usize,
    vector_len: usize,
    len: usize,
}

impl InputRows {
    /// No sample yet, for `layout`.
    pub fn new(layout: &InputLayout) -> Self {
        Self::empty(layout.raw_image(), layout.image_len(), layout.vector_len())
    }

    /// No sample yet, with the sizes and image type of `self` (without copying its samples).
    pub fn empty_like(&self) -> Self {
        Self::empty(matches!(self.images, ImageRows::U8(_)), self.image_len, self.vector_len)
    }

    fn empty(raw_image: bool, image_len: usize, vector_len: usize) -> Self {
        let images = if raw_image { ImageRows::U8(Vec::new()) } else { ImageRows::F32(Vec::new()) };
        Self { images, vector: Vec::new(), image_len, vector_len, len: 0 }
    }

    /// True when these rows were made for `layout`'s sizes and image type.
    pub fn fits(&self, layout: &InputLayout) -> bool {
        (self.image_len, self.vector_len, matches!(self.images, ImageRows::U8(_)))
            == (layout.image_len(), layout.vector_len(), layout.raw_image())
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when there is no sample.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Removes every sample, keeping the memory.
    pub fn clear(&mut self) {
        self.truncate(0);
    }

    /// Keeps the first `n` samples.
    pub fn truncate(&mut self, n: usize) {
        let n = n.min(self.len);
        match &mut self.images {
            ImageRows::U8(v) => v.truncate(n * self.image_len),
            ImageRows::F32(v) => v.truncate(n * self.image_len),
        }
        self.vector.truncate(n * self.vector_len);
        self.len = n;
    }

    /// Reserves room for `more` samples; false when the memory is not available.
    pub fn try_reserve(&mut self, more: usize) -> bool {
        let images = more.saturating_mul(self.image_len);
        let reserved = match &mut self.images {
            ImageRows::U8(v) => v.try_reserve_exact(images).is_ok(),
            ImageRows::F32(v) => v.try_reserve_exact(images).is_ok(),
        };
        reserved && self.vector.try_reserve_exact(more.saturating_mul(self.vector_len)).is_ok()
    }

    /// Bytes one sample takes.
    pub fn sample_bytes(&self) -> usize {
        let pixel = match self.images {
            ImageRows::U8(_) => 1,
            ImageRows::F32(_) => 4,
        };
        self.image_len * pixel + 4 * self.vector_len
    }

    /// Bytes of one sample's image (its values as [`InputRows::image_bytes`] gives them).
    pub fn image_sample_bytes(&self) -> usize {
        match self.images {
            ImageRows::U8(_) => self.image_len,
            ImageRows::F32(_) => 4 * self.image_len,
        }
    }

    /// The image values of every sample, back to back, as bytes: u8 pixels, or f32 values in
    /// the machine's byte order.
    pub fn image_bytes(&self) -> &[u8] {
        match &self.images {
            ImageRows::U8(v) => v,
            ImageRows::F32(v) => bytemuck::cast_slice(v),
        }
    }

    /// The vector values of every sample, `[len, vector values]`.
    pub fn vectors(&self) -> &[f32] {
        &self.vector
    }

    /// Appends one sample: `vector` (the layout's vector values, which it must hold) and an
    /// image that `image` writes, as [`InputRows::image_bytes`] holds it, into a buffer of
    /// [`InputRows::image_sample_bytes`]. Nothing is appended when `image` fails.
    pub fn push_with<E>(&mut self, vector: &[f32], image: impl FnOnce(&mut [u8]) -> Result<(), E>) -> Result<(), E> {
        debug_assert_eq!(vector.len(), self.vector_len, "vector values of a sample");
        let (a, b) = (self.len * self.image_len, (self.len + 1) * self.image_len);
        let written = match &mut self.images {
            ImageRows::U8(v) => {
                v.resize(b, 0);
                image(&mut v[a..b])
            }
            ImageRows::F32(v) => {
                v.resize(b, 0.0);
                image(bytemuck::cast_slice_mut(&mut v[a..b]))
            }
        };
        if written.is_err() {
            self.truncate(self.len);
            return written;
        }
        self.vector.extend_from_slice(vector);
        self.len += 1;
        Ok(())
    }

    /// The samples as the network's input batch.
    pub fn batch(&self) -> InputBatch<'_> {
        let images = match &self.images {
            ImageRows::U8(v) => ImageData::U8(v),
            ImageRows::F32(v) => ImageData::F32(v),
        };
        InputBatch { images, lidar: &self.vector }
    }
}

/// Action probabilities of a batch, `[batch, actions]` row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Predictions {
    actions: usize,
    probs: Vec<f32>,
}

impl Predictions {
    /// Softmax of `logits` (`[batch, actions]`), computed stably (max subtracted) per row.
    pub(crate) fn from_logits(logits: &[f32], actions: usize) -> Self {
        let mut probs = logits.to_vec();
        for row in probs.chunks_exact_mut(actions) {
            let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
            let mut sum = 0.0;
            for v in row.iter_mut() {
                *v = (*v - max).exp();
                sum += *v;
            }
            for v in row.iter_mut() {
                *v /= sum;
            }
        }
        Self { actions, probs }
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.probs.len() / self.actions
    }

    /// Whether the batch was empty.
    pub fn is_empty(&self) -> bool {
        self.probs.is_empty()
    }

    /// The probabilities of sample `i` (panics if `i >= len()`).
    pub fn row(&self, i: usize) -> &[f32] {
        &self.probs[i * self.actions..(i + 1) * self.actions]
    }

    /// The most probable action of sample `i` (the lowest index on ties).
    pub fn argmax(&self, i: usize) -> usize {
        argmax(self.row(i))
    }

    /// All probabilities, `[batch, actions]`.
    pub fn as_slice(&self) -> &[f32] {
        &self.probs
    }
}

/// Index of the largest value (the first one on ties; NaN never wins).
pub(crate) fn argmax(row: &[f32]) -> usize {
    let mut best = 0;
    for (i, v) in row.iter().enumerate() {
        if *v > row[best] {
            best = i;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn softmax_rows_sum_to_one_and_survive_large_logits() {
        let p = Predictions::from_logits(&[0.0, 0.0, 0.0, 1000.0, 0.0, -1000.0], 3);
        assert_eq!(p.len(), 2);
        for i in 0..2 {
            assert!((p.row(i).iter().sum::<f32>() - 1.0).abs() < 1e-6);
        }
        assert!((p.row(0)[1] - 1.0 / 3.0).abs() < 1e-6);
        assert_eq!(p.argmax(1), 0);
        assert_eq!(p.argmax(0), 0, "ties go to the lowest index");
    }

    fn layout(previous_action: bool) -> InputLayout {
        let config = ModelConfig {
            image_height: 1,
            image_width: 2,
            image_channels: 1,
            lidar_rays: 2,
            conv_filters: vec![],
            previous_action,
            ..ModelConfig::paper()
        }
        .with_inputs(&["lidar", "camera", "count"]);
        let specs = [
            FeatureSpec::new("lidar", vec![2], Dtype::F32, FeatureKind::Vector, 2.0),
            FeatureSpec::new("camera", vec![1, 2, 1], Dtype::U8, FeatureKind::Image, 255.0),
            FeatureSpec::new("count", vec![1], Dtype::U8, FeatureKind::Vector, 4.0),
        ];
        let (config, _) = config.resolve(&specs).unwrap();
        InputLayout::new(&config, &specs).unwrap()
    }

    #[test]
    fn samples_lay_out_vectors_in_order_with_the_previous_action_last() {
        let layout = layout(true);
        let mut rows = InputRows::new(&layout);
        let (lidar, camera, count) = ([4.0f32, 1.0], [7u8, 9], [2u8]);
        let values = [FeatureValue::F32(&lidar), FeatureValue::U8(&camera), FeatureValue::U8(&count)];
        layout.push(&mut rows, &values, Action::Right).unwrap();
        layout.push(&mut rows, &values, Action::Forward).unwrap();
        assert_eq!(rows.len(), 2);
        let batch = rows.batch();
        assert!(matches!(batch.images, ImageData::U8(px) if px == [7, 9, 7, 9]), "raw bytes: {batch:?}");
        assert_eq!(batch.lidar, [2.0, 0.5, 0.5, 0.0, 0.0, 1.0, 2.0, 0.5, 0.5, 1.0, 0.0, 0.0]);
        // A wrong value appends nothing and names the feature.
        let short = [FeatureValue::F32(&lidar[..1]), FeatureValue::U8(&camera), FeatureValue::U8(&count)];
        let e = layout.push(&mut rows, &short, Action::Left).unwrap_err().to_string();
        assert!(e.contains("`lidar`") && rows.len() == 2, "{e}");
        // A sample rebuilt from the bytes and values of another is the same; a failed image
        // appends nothing.
        let mut copy = InputRows::new(&layout);
        let (bytes, n) = (rows.image_sample_bytes(), rows.vectors().len() / rows.len());
        let image = |buf: &mut [u8]| {
            buf.copy_from_slice(&rows.image_bytes()[bytes..]);
            Ok::<_, ()>(())
        };
        copy.push_with(&rows.vectors()[n..], image).unwrap();
        assert!(copy.push_with(&rows.vectors()[..n], |_| Err(())).is_err());
        assert_eq!((copy.len(), copy.batch().lidar), (1, &rows.batch().lidar[6..]));
        assert!(matches!(copy.batch().images, ImageData::U8([7, 9])));
        rows.truncate(1);
        assert_eq!(rows.batch().lidar.len(), 6);
        let other = self::layout(false);
        assert!(!InputRows::new(&other).fits(&layout), "another vector width");
    }
}
