//! A batch of observations as the network reads them, and its predictions.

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

/// One batch of observations: images and LiDAR scans of the same samples.
#[derive(Clone, Copy, Debug)]
pub struct InputBatch<'a> {
    /// `[batch, height, width, channels]`.
    pub images: ImageData<'a>,
    /// `[batch, rays]`, already normalised (ranges / [`crate::InputNormalization::lidar_divisor`]);
    /// with [`crate::ModelConfig::previous_action`], `[batch, rays + actions]`: each scan followed
    /// by the one-hot of the action applied at the previous tick (see [`push_previous_action`]).
    pub lidar: &'a [f32],
}

/// Appends the one-hot encoding of action label `previous` (`actions` values) to a vector
/// input row, for a [`crate::ModelConfig::previous_action`] network.
pub fn push_previous_action(row: &mut Vec<f32>, previous: usize, actions: usize) {
    row.extend((0..actions).map(|a| if a == previous { 1.0 } else { 0.0 }));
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
}
