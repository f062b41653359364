//! The validation split, mini-batches, the learning-rate schedule and one SGD epoch.

use std::collections::BTreeSet;

use cavenav_core::{derive_seed, Progress, SeedStream};
use cavenav_policy::{InputBatch, InputRows, PolicyError, PolicyNet, TrainConfig};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::{Frames, TrainError};

/// Samples per forward pass when measuring the validation set.
const EVAL_BATCH: usize = 64;
/// Points per epoch of the per-step loss curve (steps are averaged in windows).
const CURVE_POINTS_PER_EPOCH: usize = 200;

/// How the learning rate moves over a run's steps.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    /// The base rate at every step (the paper).
    #[default]
    Constant,
    /// From the base rate down to 0 along half a cosine, over all the run's steps.
    Cosine,
}

impl LrSchedule {
    /// The learning rate of step `step` (0-based) of `total`, from base rate `lr`.
    pub fn at(self, lr: f32, step: usize, total: usize) -> f32 {
        match self {
            Self::Constant => lr,
            Self::Cosine => {
                let t = step as f64 / total.max(1) as f64;
                (f64::from(lr) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())) as f32
            }
        }
    }

    /// Its name, as settings spell it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Constant => "constant",
            Self::Cosine => "cosine",
        }
    }
}

/// Frame indices of the training and validation sets.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Split {
    /// Training frames, in frame order.
    pub train: Vec<usize>,
    /// Validation frames, in frame order.
    pub val: Vec<usize>,
    /// Episodes held out.
    pub val_episodes: usize,
}

impl Split {
    /// Holds out `round(fraction * episodes)` whole episodes (at least one when `fraction > 0`,
    /// never all of them), chosen by a ChaCha shuffle seeded from `seed`.
    pub fn by_episode(frames: &Frames, fraction: f64, seed: u64) -> Self {
        let mut episodes = frames.episodes();
        let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, SeedStream::Training, 0));
        episodes.shuffle(&mut rng);
        let mut held = (episodes.len() as f64 * fraction).round() as usize;
        if fraction > 0.0 {
            held = held.max(1);
        }
        held = held.min(episodes.len().saturating_sub(1));
        let val_set: BTreeSet<u64> = episodes[..held].iter().copied().collect();
        let (val, train) = (0..frames.len()).partition(|&i| val_set.contains(&frames.episode_of[i]));
        Self { train, val, val_episodes: held }
    }

    /// Every frame trains; none is held out.
    pub fn all(frames: &Frames) -> Self {
        Self { train: (0..frames.len()).collect(), val: Vec::new(), val_episodes: 0 }
    }
}

/// Reusable buffers of one mini-batch.
pub struct Batch {
    rows: InputRows,
    /// The batch's labels, as action indices.
    pub labels: Vec<usize>,
}

impl Batch {
    /// Empty buffers for the frames' layout.
    pub fn for_frames(frames: &Frames) -> Self {
        Self { rows: frames.empty_rows(), labels: Vec::new() }
    }

    /// Gathers the frames `indices` (which must exist in `frames`).
    pub fn fill(&mut self, frames: &Frames, indices: &[usize]) -> Result<(), TrainError> {
        self.rows.clear();
        self.labels.clear();
        for &i in indices {
            frames.gather(i, &mut self.rows)?;
            self.labels.push(usize::from(frames.labels[i]));
        }
        Ok(())
    }

    /// The gathered inputs.
    pub fn input(&self) -> InputBatch<'_> {
        self.rows.batch()
    }
}

/// How one epoch trains.
#[derive(Clone, Debug, PartialEq)]
pub struct EpochPlan {
    /// This epoch, 1-based: its shuffle is `derive_seed(seed, Training, epoch)`.
    pub epoch: usize,
    /// Epochs of the whole run (for the learning-rate schedule).
    pub epochs: usize,
    /// Samples per SGD step (at least 1).
    pub batch: usize,
    /// The base learning rate.
    pub lr: f32,
    /// How the rate moves over the run.
    pub schedule: LrSchedule,
    /// Weight of each action class in the loss (empty: all 1).
    pub class_weights: Vec<f32>,
    /// Train on the first N frames of the epoch's shuffle only (`None`: all of them).
    pub samples: Option<usize>,
    /// Seed of the shuffles.
    pub seed: u64,
}

/// What one epoch measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpochMetrics {
    /// The epoch, 1-based.
    pub epoch: usize,
    /// SGD steps taken.
    pub steps: usize,
    /// Mean cross-entropy of the training batches, each before its update.
    pub train_loss: f64,
    /// Share of training samples predicted right, each before its batch's update.
    pub train_accuracy: f64,
    /// Mean cross-entropy on the validation set after the epoch (none without one).
    pub val_loss: Option<f64>,
    /// Share of validation samples predicted right after the epoch.
    pub val_accuracy: Option<f64>,
}

/// One epoch of SGD on `net` over the seeded shuffle of the frames `train`, then validation
/// on `val`. `curve` receives `(fractional epoch, mean loss)` points, about 200 per epoch;
/// `progress` hears the steps. On an error the weights keep the steps done so far.
pub fn train_epoch(
    net: &mut PolicyNet,
    frames: &Frames,
    split: &Split,
    plan: &EpochPlan,
    curve: &mut Vec<(f64, f64)>,
    progress: &dyn Progress,
) -> Result<EpochMetrics, TrainError> {
    let mut order = split.train.clone();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(derive_seed(plan.seed, SeedStream::Training, plan.epoch as u64)));
    order.truncate(plan.samples.unwrap_or(usize::MAX));
    let batch_size = plan.batch.max(1);
    let steps = order.len().div_ceil(batch_size);
    let window = steps.div_ceil(CURVE_POINTS_PER_EPOCH);
    progress.start(&format!("epoch {}", plan.epoch), steps as u64);
    let mut optimiser = TrainConfig { learning_rate: plan.lr, class_weights: plan.class_weights.clone() };
    let total_steps = steps * plan.epochs;
    let (mut batch, mut loss_sum, mut correct, mut seen) = (Batch::for_frames(frames), 0.0f64, 0usize, 0usize);
    let mut window_sum = (0.0f64, 0usize);
    for (step, indices) in order.chunks(batch_size).enumerate() {
        batch.fill(frames, indices).inspect_err(|_| progress.finish())?;
        optimiser.learning_rate = plan.schedule.at(plan.lr, (plan.epoch - 1) * steps + step, total_steps);
        let stats = net.train_step(&batch.input(), &batch.labels, &optimiser).map_err(|e| {
            progress.finish();
            match e {
                PolicyError::NonFiniteLoss { loss } => TrainError::NonFiniteLoss { step: step + 1, loss },
                other => TrainError::Policy(other),
            }
        })?;
        loss_sum += f64::from(stats.loss) * stats.samples as f64;
        correct += stats.correct;
        seen += stats.samples;
        window_sum = (window_sum.0 + f64::from(stats.loss), window_sum.1 + 1);
        if window_sum.1 == window || step + 1 == steps {
            let x = (plan.epoch - 1) as f64 + (step + 1) as f64 / steps as f64;
            curve.push((x, window_sum.0 / window_sum.1 as f64));
            window_sum = (0.0, 0);
        }
        let status = (step % 16 == 0).then(|| format!("loss {:.4}", loss_sum / seen as f64));
        progress.update(step as u64 + 1, status.as_deref());
    }
    progress.finish();
    if let Some(p) = net.params().find(|p| p.values().iter().any(|v| !v.is_finite())) {
        return Err(TrainError::NonFiniteParameter { name: p.name().to_string() });
    }
    let (val_loss, val_accuracy) = match validate(net, frames, &split.val)? {
        Some((loss, accuracy)) => (Some(loss), Some(accuracy)),
        None => (None, None),
    };
    let n = order.len().max(1) as f64;
    Ok(EpochMetrics {
        epoch: plan.epoch,
        steps,
        train_loss: loss_sum / n,
        train_accuracy: correct as f64 / n,
        val_loss,
        val_accuracy,
    })
}

/// Mean cross-entropy and accuracy of `net` on the frames `indices`; `None` when empty.
pub fn validate(net: &PolicyNet, frames: &Frames, indices: &[usize]) -> Result<Option<(f64, f64)>, TrainError> {
    if indices.is_empty() {
        return Ok(None);
    }
    let (mut batch, mut loss, mut correct) = (Batch::for_frames(frames), 0.0f64, 0usize);
    for chunk in indices.chunks(EVAL_BATCH) {
        batch.fill(frames, chunk)?;
        let probs = net.predict(&batch.input())?;
        for (i, &label) in batch.labels.iter().enumerate() {
            loss -= f64::from(probs.row(i)[label].max(f32::MIN_POSITIVE)).ln();
            correct += usize::from(probs.argmax(i) == label);
        }
    }
    let n = indices.len() as f64;
    Ok(Some((loss / n, correct as f64 / n)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_core::{Action, Dtype, FeatureValue};
    use cavenav_policy::{ImageData, InputLayout, ModelConfig};

    /// A 1 x 1 x 2 image and a 1-value vector per frame: image `[t, episode]`, vector `t`.
    fn layout() -> InputLayout {
        crate::frames::tests::tiny_layout(Dtype::U8, 255.0)
    }

    fn frames(episodes: &[(u64, usize)]) -> Frames {
        let layout = layout();
        let mut f = Frames::new(&layout, None).unwrap();
        for &(episode, len) in episodes {
            for t in 0..len {
                let (image, lidar) = ([t as u8, episode as u8], [t as f32]);
                let values = [FeatureValue::U8(&image), FeatureValue::F32(&lidar)];
                f.push(&layout, &values, Action::Forward, Action::ALL[t % 3], episode).unwrap();
            }
        }
        f
    }

    #[test]
    fn the_cosine_schedule_falls_from_the_rate_to_zero() {
        let lr = |step| LrSchedule::Cosine.at(0.02, step, 100);
        assert_eq!(lr(0), 0.02);
        assert!((lr(50) - 0.01).abs() < 1e-7, "{}", lr(50));
        assert!(lr(99) > 0.0 && lr(99) < 1e-4, "{}", lr(99));
        assert!((1..100).all(|s| lr(s) < lr(s - 1)), "falls at every step");
        assert!((0..100).all(|s| LrSchedule::Constant.at(0.02, s, 100) == 0.02));
    }

    #[test]
    fn split_holds_out_whole_episodes_deterministically() {
        let f = frames(&[(0, 5), (1, 3), (2, 4), (3, 6), (4, 2), (5, 1), (6, 7), (7, 2), (8, 3), (9, 4)]);
        let a = Split::by_episode(&f, 0.2, 7);
        assert_eq!(a.val_episodes, 2);
        assert_eq!(a.train.len() + a.val.len(), f.len());
        let held: BTreeSet<u64> = a.val.iter().map(|&i| f.episode_of[i]).collect();
        assert_eq!(held.len(), 2);
        assert!(a.train.iter().all(|&i| !held.contains(&f.episode_of[i])), "no episode on both sides");
        assert_eq!(a, Split::by_episode(&f, 0.2, 7), "same seed, same split");
        let others: Vec<BTreeSet<u64>> =
            (0..8).map(|s| Split::by_episode(&f, 0.2, s).val.iter().map(|&i| f.episode_of[i]).collect()).collect();
        assert!(others.iter().any(|o| *o != held), "the seed chooses the held-out episodes");
    }

    #[test]
    fn split_keeps_a_training_episode_and_honours_zero() {
        let f = frames(&[(0, 3), (1, 3)]);
        let s = Split::by_episode(&f, 0.9, 1);
        assert_eq!((s.val_episodes, s.train.len(), s.val.len()), (1, 3, 3));
        let s = Split::by_episode(&frames(&[(4, 3)]), 0.5, 1);
        assert_eq!((s.val_episodes, s.train.len()), (0, 3), "one episode: all of it trains");
        let s = Split::by_episode(&f, 0.0, 1);
        assert!(s.val.is_empty() && s.train.len() == 6);
        assert_eq!(Split::all(&f), s);
    }

    #[test]
    fn batches_gather_the_frames_asked_for() {
        let f = frames(&[(3, 2), (5, 2)]);
        let mut b = Batch::for_frames(&f);
        b.fill(&f, &[3, 0]).unwrap();
        let input = b.input();
        assert!(matches!(input.images, ImageData::U8(px) if px == [1, 5, 0, 3]), "{input:?}");
        assert_eq!(input.lidar, [1.0, 0.0]);
        assert_eq!(b.labels, [1, 0]);
        b.fill(&f, &[1]).unwrap();
        assert_eq!((b.input().images.len(), b.labels.len()), (2, 1), "buffers are reset");
    }

    #[test]
    fn an_epoch_is_deterministic_and_learns() {
        let f = frames(&[(0, 20), (1, 20), (2, 20)]);
        let config = ModelConfig {
            image_height: 1,
            image_width: 1,
            image_channels: 2,
            lidar_rays: 1,
            conv_filters: vec![],
            lidar_widths: vec![4],
            head_widths: vec![8],
            ..ModelConfig::paper()
        };
        let split = Split::all(&f);
        let run = || {
            let mut net = PolicyNet::init(&config, 1).unwrap();
            net.set_inputs(layout().specs()).unwrap();
            let mut curve = Vec::new();
            let metrics: Vec<EpochMetrics> = (1..=30)
                .map(|epoch| {
                    let plan = EpochPlan {
                        epoch,
                        epochs: 30,
                        batch: 1,
                        lr: 0.05,
                        schedule: LrSchedule::Constant,
                        class_weights: Vec::new(),
                        samples: None,
                        seed: 3,
                    };
                    train_epoch(&mut net, &f, &split, &plan, &mut curve, &cavenav_core::Silent).unwrap()
                })
                .collect();
            let weights: Vec<u32> = net.params().flat_map(|p| p.values().iter().map(|v| v.to_bits())).collect();
            (metrics, weights, curve)
        };
        let (metrics, a, curve) = run();
        assert_eq!(run().1, a, "same frames, seed and epochs: same weights");
        assert_eq!(metrics[0].steps, 60);
        assert!(curve.len() >= 30, "{} curve points", curve.len());
        let (first, last) = (metrics[0].train_loss, metrics[29].train_loss);
        assert!(last < first, "{first} -> {last}");
    }
}
