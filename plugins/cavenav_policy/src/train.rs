//! One step of supervised training: cross-entropy on the action labels, plain SGD.

use dfdx::losses::cross_entropy_with_logits_loss;
use dfdx::prelude::{Backward, NoneTape, TensorFromVec, Trace};
use dfdx::shapes::HasShape;
use serde::{Deserialize, Serialize};

use crate::input::{argmax, InputBatch};
use crate::model::PolicyNet;
use crate::PolicyError;

/// Optimiser settings. Defaults are the paper's: SGD, learning rate 0.01, no momentum, every
/// sample weighted alike.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Step size of `w -= learning_rate * grad`.
    pub learning_rate: f32,
    /// Weight of each action class in the cross-entropy (empty: all 1). A batch's loss is
    /// `sum_i w[label_i] * ce_i / sum_i w[label_i]`, so the weights only shift the balance
    /// between classes, not the loss's scale.
    pub class_weights: Vec<f32>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self { learning_rate: 0.01, class_weights: Vec::new() }
    }
}

/// Checks [`TrainConfig::class_weights`] for a network of `actions` outputs: none, or one
/// positive finite number per action.
pub fn check_class_weights(weights: &[f32], actions: usize) -> Result<(), PolicyError> {
    if !weights.is_empty() && (weights.len() != actions || weights.iter().any(|w| !(w.is_finite() && *w > 0.0))) {
        return Err(PolicyError::Input {
            what: "class weights",
            expected: format!("{actions} positive finite numbers, one per action"),
            found: format!("{weights:?}"),
        });
    }
    Ok(())
}

/// What one training step measured (before its update).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepStats {
    /// Mean cross-entropy over the batch.
    pub loss: f32,
    /// Samples whose most probable action (lowest index on ties) was the label.
    pub correct: usize,
    /// Samples in the batch.
    pub samples: usize,
}

impl PolicyNet {
    /// One SGD step on a batch: forward, mean categorical cross-entropy against `labels`
    /// (action indices, one per sample), backward, `w -= lr * grad` for every parameter.
    ///
    /// A NaN or infinite loss is returned as [`PolicyError::NonFiniteLoss`] and the weights
    /// are left untouched. Deterministic: the same weights and batch give bit-identical
    /// weights, whatever the number of threads.
    pub fn train_step(
        &mut self,
        batch: &InputBatch<'_>,
        labels: &[usize],
        config: &TrainConfig,
    ) -> Result<StepStats, PolicyError> {
        let lr = config.learning_rate;
        if !(lr.is_finite() && lr > 0.0) {
            return Err(PolicyError::Input {
                what: "learning rate",
                expected: "a positive finite number".into(),
                found: lr.to_string(),
            });
        }
        let (images, lidar) = self.input_tensors(batch)?;
        let samples = lidar.shape().0;
        let actions = self.config().actions;
        if labels.len() != samples {
            return Err(PolicyError::Input {
                what: "labels",
                expected: format!("{samples} labels"),
                found: format!("{}", labels.len()),
            });
        }
        if let Some(bad) = labels.iter().find(|a| **a >= actions) {
            return Err(PolicyError::Input {
                what: "labels",
                expected: format!("action indices below {actions}"),
                found: format!("action {bad}"),
            });
        }
        let weights = &config.class_weights;
        check_class_weights(weights, actions)?;
        for p in self.params() {
            p.clear_grad();
        }

        let logits = self.forward(images.leaky_traced(), lidar.leaky_traced())?;
        let values = logits.retaped::<NoneTape>().as_vec();
        let correct = values.chunks_exact(actions).zip(labels).filter(|(row, label)| argmax(row) == **label).count();
        // One-hot targets, scaled by the class weights (normalised over the batch): the
        // cross-entropy is linear in the targets.
        let weight = |label: usize| weights.get(label).copied().unwrap_or(1.0);
        let scale = samples as f32 / labels.iter().map(|&l| weight(l)).sum::<f32>();
        let mut one_hot = vec![0.0f32; samples * actions];
        for (row, &label) in one_hot.chunks_exact_mut(actions).zip(labels) {
            row[label] = weight(label) * scale;
        }
        let targets = self.device().try_tensor_from_vec(one_hot, (samples, actions))?;
        let loss = cross_entropy_with_logits_loss(logits, targets);
        let loss_value = loss.retaped::<NoneTape>().as_vec()[0];
        if !loss_value.is_finite() {
            return Err(PolicyError::NonFiniteLoss { loss: loss_value });
        }
        loss.try_backward()?;

        if let Some(p) = self.params().find(|p| !p.has_grad()) {
            return Err(PolicyError::MissingGradient(p.name().to_string()));
        }
        for p in self.params_mut() {
            p.sgd_update(lr);
        }
        Ok(StepStats { loss: loss_value, correct, samples })
    }
}

#[cfg(test)]
mod tests {
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;
    use crate::config::ModelConfig;
    use crate::input::ImageData;

    fn tiny() -> ModelConfig {
        ModelConfig {
            name: "toy".into(),
            image_height: 6,
            image_width: 6,
            image_channels: 1,
            lidar_rays: 3,
            conv_filters: vec![4],
            conv_kernel: 3,
            lidar_widths: vec![8],
            head_widths: vec![16],
            actions: 3,
            ..ModelConfig::paper()
        }
    }

    /// Class `c`: LiDAR ray `c` reads far, and image column band `c` is bright.
    fn toy_batch(n: usize, rng: &mut ChaCha8Rng) -> (Vec<u8>, Vec<f32>, Vec<usize>) {
        let (mut images, mut lidar, mut labels) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..n {
            let c = rng.random_range(0..3usize);
            for _y in 0..6 {
                for x in 0..6 {
                    let bright = x / 2 == c;
                    images.push(if bright { 200 + rng.random_range(0..50u8) } else { rng.random_range(0..50u8) });
                }
            }
            for ray in 0..3 {
                lidar.push(if ray == c { 0.9 } else { 0.1 } + rng.random_range(-0.05..0.05f32));
            }
            labels.push(c);
        }
        (images, lidar, labels)
    }

    #[test]
    fn loss_falls_on_a_separable_toy_problem() {
        let mut net = PolicyNet::init(&tiny(), 11).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let cfg = TrainConfig { learning_rate: 0.1, ..Default::default() };
        let mut losses = Vec::new();
        let mut last_correct = 0;
        for _ in 0..40 {
            let (images, lidar, labels) = toy_batch(8, &mut rng);
            let stats =
                net.train_step(&InputBatch { images: ImageData::U8(&images), lidar: &lidar }, &labels, &cfg).unwrap();
            assert_eq!(stats.samples, 8);
            losses.push(stats.loss);
            last_correct = stats.correct;
        }
        let first = losses[0];
        let last: f32 = losses[losses.len() - 10..].iter().sum::<f32>() / 10.0;
        assert!((first - 3f32.ln()).abs() < 0.3, "starts near ln 3: {first}");
        assert!(last < 0.1 * first, "loss must fall: {first} -> {last}");
        assert!(last_correct >= 7, "final batch accuracy {last_correct}/8");
    }

    #[test]
    fn one_step_matches_the_sgd_rule() {
        // With a single step, w' = w - lr * grad: check it on the output bias, whose gradient
        // is mean(softmax - one_hot) over the batch.
        let mut net = PolicyNet::init(&tiny(), 1).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (images, lidar, labels) = toy_batch(4, &mut rng);
        let batch = InputBatch { images: ImageData::U8(&images), lidar: &lidar };
        let probs = net.predict(&batch).unwrap();
        let lr = 0.5;
        let stats = net.train_step(&batch, &labels, &TrainConfig { learning_rate: lr, ..Default::default() }).unwrap();
        let want_loss: f32 = labels.iter().enumerate().map(|(i, &l)| -probs.row(i)[l].ln()).sum::<f32>() / 4.0;
        assert!((stats.loss - want_loss).abs() < 1e-5, "{} vs {want_loss}", stats.loss);
        let bias = net.params().find(|p| p.name() == "head.1.bias").unwrap();
        for a in 0..3 {
            let g: f32 = (0..4).map(|i| probs.row(i)[a] - f32::from(labels[i] == a)).sum::<f32>() / 4.0;
            assert!((bias.values()[a] - (-lr * g)).abs() < 1e-5, "bias[{a}] {} vs {}", bias.values()[a], -lr * g);
        }
    }

    #[test]
    fn non_finite_loss_is_an_error_and_changes_nothing() {
        let mut net = PolicyNet::init(&tiny(), 3).unwrap();
        let before: Vec<Vec<f32>> = net.params().map(|p| p.values().to_vec()).collect();
        let images = vec![0u8; 36];
        let lidar = [f32::NAN, 0.0, 0.0];
        let err = net
            .train_step(&InputBatch { images: ImageData::U8(&images), lidar: &lidar }, &[0], &TrainConfig::default())
            .unwrap_err();
        assert!(matches!(err, PolicyError::NonFiniteLoss { .. }), "{err}");
        let after: Vec<Vec<f32>> = net.params().map(|p| p.values().to_vec()).collect();
        assert_eq!(before, after);
    }

    #[test]
    fn bad_labels_and_learning_rates_are_errors() {
        let mut net = PolicyNet::init(&tiny(), 3).unwrap();
        let images = vec![0u8; 72];
        let lidar = [0.5f32; 6];
        let batch = InputBatch { images: ImageData::U8(&images), lidar: &lidar };
        let cfg = TrainConfig::default();
        assert!(matches!(net.train_step(&batch, &[0], &cfg), Err(PolicyError::Input { what: "labels", .. })));
        assert!(matches!(net.train_step(&batch, &[0, 3], &cfg), Err(PolicyError::Input { what: "labels", .. })));
        let nan = TrainConfig { learning_rate: f32::NAN, ..Default::default() };
        assert!(matches!(net.train_step(&batch, &[0, 1], &nan), Err(PolicyError::Input { what: "learning rate", .. })));
    }

    #[test]
    fn class_weights_shift_the_balance_between_classes() {
        // The same input, labelled 0 three times and 1 once: unweighted, the net learns to say
        // 0; with class 1 weighted 6 (6 > 3), it learns to say 1. Equal weights change nothing.
        let images = vec![100u8; 4 * 36];
        let lidar = [0.5f32; 12];
        let batch = InputBatch { images: ImageData::U8(&images), lidar: &lidar };
        let labels = [0, 0, 0, 1];
        let train = |class_weights: Vec<f32>| {
            let mut net = PolicyNet::init(&tiny(), 5).unwrap();
            let cfg = TrainConfig { learning_rate: 0.2, class_weights };
            for _ in 0..60 {
                net.train_step(&batch, &labels, &cfg).unwrap();
            }
            net
        };
        let said = |net: &PolicyNet| crate::input::argmax(net.predict(&batch).unwrap().row(0));
        let plain = train(Vec::new());
        assert_eq!(said(&plain), 0);
        assert_eq!(said(&train(vec![1.0, 6.0, 1.0])), 1);
        let equal = train(vec![2.0, 2.0, 2.0]);
        let values = |net: &PolicyNet| net.params().map(|p| p.values().to_vec()).collect::<Vec<_>>();
        assert_eq!(values(&plain), values(&equal), "equal weights are no weights");
        let mut net = PolicyNet::init(&tiny(), 5).unwrap();
        for bad in [vec![1.0, 2.0], vec![1.0, 0.0, 1.0], vec![1.0, f32::NAN, 1.0]] {
            let cfg = TrainConfig { class_weights: bad, ..Default::default() };
            assert!(matches!(
                net.train_step(&batch, &labels, &cfg),
                Err(PolicyError::Input { what: "class weights", .. })
            ));
        }
    }

    #[test]
    fn training_is_bit_identical_across_thread_counts() {
        // Big enough that convolutions span several blocks and the fusion layer several chunks.
        let config = ModelConfig {
            name: "mid".into(),
            image_height: 32,
            image_width: 32,
            lidar_widths: vec![16],
            head_widths: vec![8],
            ..ModelConfig::paper()
        };
        let run = |threads: usize| -> Vec<Vec<f32>> {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut net = PolicyNet::init(&config, 9).unwrap();
                let mut rng = ChaCha8Rng::seed_from_u64(10);
                for _ in 0..2 {
                    let images: Vec<u8> = (0..3 * 32 * 32 * 3).map(|_| rng.random()).collect();
                    let lidar: Vec<f32> = (0..3 * 20).map(|_| rng.random()).collect();
                    let batch = InputBatch { images: ImageData::U8(&images), lidar: &lidar };
                    net.train_step(&batch, &[0, 1, 2], &TrainConfig::default()).unwrap();
                }
                net.params().map(|p| p.values().to_vec()).collect()
            })
        };
        let one = run(1);
        assert_eq!(one, run(2));
        assert_eq!(one, run(3));
    }
}
