//! The paper's training press: one epoch over every frame recorded so far, shuffled, batch 1,
//! plain SGD, on a copy of the network, in a background thread.
//!
//! The frames live in memory as recorded ([`TrainingSet`], append-only blocks shared with the
//! trainer, so a press copies no image). An epoch is deterministic: the same frames, weights,
//! seed and round give bit-identical weights.

use std::sync::mpsc::{self, Receiver, TryRecvError};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Instant;

use bevy_ecs::prelude::Resource;
use cavenav_core::{derive_seed, Action, SeedStream};
use cavenav_policy::{ImageData, InputBatch, PolicyError, PolicyNet, TrainConfig};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Frames per shared block.
const BLOCK_FRAMES: usize = 1024;

/// A run of frames: images as recorded (u8, HWC), LiDAR in cells, labels.
#[derive(Clone, Debug, Default)]
struct Block {
    images: Vec<u8>,
    lidar: Vec<f32>,
    labels: Vec<u8>,
}

/// Every frame recorded for training so far (the paper's in-memory dataset).
#[derive(Resource, Clone, Debug)]
pub struct TrainingSet {
    image_len: usize,
    rays: usize,
    full: Vec<Arc<Block>>,
    open: Block,
}

/// A frame does not have the set's shapes.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a frame of {image} image bytes and {rays} LiDAR rays does not fit a training set of {want_image} and {want_rays}")]
pub struct FrameShapeError {
    image: usize,
    rays: usize,
    want_image: usize,
    want_rays: usize,
}

impl TrainingSet {
    /// An empty set of frames with `image_len` image bytes and `rays` LiDAR ranges each.
    pub fn new(image_len: usize, rays: usize) -> Self {
        Self { image_len, rays, full: Vec::new(), open: Block::default() }
    }

    /// Appends a frame: the camera image, the LiDAR ranges (cells) and the applied action.
    pub fn push(&mut self, image: &[u8], lidar: &[f32], action: Action) -> Result<(), FrameShapeError> {
        if image.len() != self.image_len || lidar.len() != self.rays {
            return Err(FrameShapeError { image: image.len(), rays: lidar.len(), want_image: self.image_len, want_rays: self.rays });
        }
        self.open.images.extend_from_slice(image);
        self.open.lidar.extend_from_slice(lidar);
        self.open.labels.push(action.label());
        if self.open.labels.len() == BLOCK_FRAMES {
            self.full.push(Arc::new(std::mem::take(&mut self.open)));
        }
        Ok(())
    }

    /// Frames held.
    pub fn len(&self) -> usize {
        self.full.len() * BLOCK_FRAMES + self.open.labels.len()
    }

    /// True when no frame is held.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The frames so far, shared (the last, partly filled block is copied).
    pub fn snapshot(&self) -> TrainingSnapshot {
        let mut blocks = self.full.clone();
        if !self.open.labels.is_empty() {
            blocks.push(Arc::new(self.open.clone()));
        }
        TrainingSnapshot { image_len: self.image_len, rays: self.rays, blocks }
    }
}

/// The frames one training press trains on.
#[derive(Clone, Debug)]
pub struct TrainingSnapshot {
    image_len: usize,
    rays: usize,
    blocks: Vec<Arc<Block>>,
}

impl TrainingSnapshot {
    /// Frames in the snapshot.
    pub fn len(&self) -> usize {
        self.blocks.iter().map(|b| b.labels.len()).sum()
    }

    /// True when there is no frame.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Frame `i`: image, LiDAR (cells), label.
    fn frame(&self, i: usize) -> (&[u8], &[f32], u8) {
        let block = &self.blocks[i / BLOCK_FRAMES];
        let j = i % BLOCK_FRAMES;
        (
            &block.images[j * self.image_len..(j + 1) * self.image_len],
            &block.lidar[j * self.rays..(j + 1) * self.rays],
            block.labels[j],
        )
    }
}

/// How a training press trains.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TrainSettings {
    /// SGD learning rate (the paper: 0.01).
    pub learning_rate: f32,
    /// Seed of the shuffles: round `r` shuffles with `derive_seed(seed, Training, r)`.
    pub seed: u64,
}

impl Default for TrainSettings {
    fn default() -> Self {
        Self { learning_rate: 0.01, seed: 0 }
    }
}

/// What one training press did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EpochReport {
    /// The round (1 for the first press of a session).
    pub round: u32,
    /// Frames trained on.
    pub frames: usize,
    /// Mean cross-entropy of the steps, each before its update.
    pub mean_loss: f64,
    /// Share of frames predicted right, each before its update.
    pub accuracy: f64,
    /// Wall-clock seconds it took (not part of any output that must be reproducible).
    pub seconds: f64,
}

/// One epoch over `data` in the order of round `round`: batch 1, SGD. The network's own input
/// normalisation scales the LiDAR. On an error (a non-finite loss) the weights keep the
/// steps done so far; the caller discards the copy.
pub fn train_epoch(
    net: &mut PolicyNet,
    data: &TrainingSnapshot,
    settings: TrainSettings,
    round: u32,
) -> Result<EpochReport, PolicyError> {
    let started = Instant::now();
    let mut order: Vec<usize> = (0..data.len()).collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(derive_seed(settings.seed, SeedStream::Training, u64::from(round))));
    let divisor = net.normalization().lidar_divisor;
    let config = TrainConfig { learning_rate: settings.learning_rate, ..Default::default() };
    let (mut loss, mut correct, mut lidar) = (0.0f64, 0usize, vec![0.0f32; data.rays]);
    for &i in &order {
        let (image, ranges, label) = data.frame(i);
        for (out, r) in lidar.iter_mut().zip(ranges) {
            *out = r / divisor;
        }
        let batch = InputBatch { images: ImageData::U8(image), lidar: &lidar };
        let stats = net.train_step(&batch, &[usize::from(label)], &config)?;
        loss += f64::from(stats.loss);
        correct += stats.correct;
    }
    let n = order.len().max(1) as f64;
    Ok(EpochReport {
        round,
        frames: order.len(),
        mean_loss: loss / n,
        accuracy: correct as f64 / n,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// A finished press: the new weights, or why there are none.
pub type TrainingResult = Result<(PolicyNet, EpochReport), PolicyError>;

/// At most one training press at a time, on a thread of its own.
#[derive(Debug, Default)]
pub struct BackgroundTrainer {
    job: Option<Job>,
}

#[derive(Debug)]
struct Job {
    round: u32,
    frames: usize,
    result: Receiver<TrainingResult>,
    thread: JoinHandle<()>,
}

impl BackgroundTrainer {
    /// No press running.
    pub fn new() -> Self {
        Self::default()
    }

    /// The round and frame count of the press running, if any.
    pub fn running(&self) -> Option<(u32, usize)> {
        self.job.as_ref().map(|j| (j.round, j.frames))
    }

    /// Starts round `round` on a copy of `net`. Returns false (and starts nothing) when a
    /// press is already running.
    pub fn start(&mut self, round: u32, net: &PolicyNet, data: TrainingSnapshot, settings: TrainSettings) -> bool {
        if self.job.is_some() {
            return false;
        }
        let mut net = net.clone();
        let frames = data.len();
        let (send, result) = mpsc::channel();
        let thread = std::thread::Builder::new()
            .name(format!("cavenav-train-{round}"))
            .spawn(move || {
                let outcome = train_epoch(&mut net, &data, settings, round).map(|report| (net, report));
                // The session may be gone; then nobody wants the weights.
                let _ = send.send(outcome);
            });
        match thread {
            Ok(thread) => {
                self.job = Some(Job { round, frames, result, thread });
                true
            }
            Err(e) => {
                tracing::error!("cannot start the training thread: {e}");
                false
            }
        }
    }

    /// The finished press, if it is done (never blocks).
    pub fn try_finish(&mut self) -> Option<(u32, TrainingResult)> {
        let job = self.job.as_ref()?;
        let result = match job.result.try_recv() {
            Ok(result) => result,
            Err(TryRecvError::Empty) => return None,
            Err(TryRecvError::Disconnected) => Err(PolicyError::Input {
                what: "training thread",
                expected: "a result".into(),
                found: "it stopped without one (it panicked)".into(),
            }),
        };
        let job = self.job.take()?;
        let _ = job.thread.join();
        Some((job.round, result))
    }

    /// Waits for the press running, if any.
    pub fn wait(&mut self) -> Option<(u32, TrainingResult)> {
        let job = self.job.take()?;
        let result = job.result.recv().unwrap_or_else(|_| {
            Err(PolicyError::Input {
                what: "training thread",
                expected: "a result".into(),
                found: "it stopped without one (it panicked)".into(),
            })
        });
        let _ = job.thread.join();
        Some((job.round, result))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_policy::ModelConfig;

    fn tiny() -> ModelConfig {
        ModelConfig {
            name: "tiny".into(),
            image_height: 4,
            image_width: 4,
            lidar_rays: 3,
            conv_filters: vec![2],
            conv_kernel: 2,
            lidar_widths: vec![4],
            head_widths: vec![4],
            ..ModelConfig::paper()
        }
    }

    fn data(n: usize) -> TrainingSet {
        let mut set = TrainingSet::new(4 * 4 * 3, 3);
        for i in 0..n {
            let image: Vec<u8> = (0..48).map(|p| ((p * 7 + i * 13) % 256) as u8).collect();
            let lidar = [i as f32 % 5.0, 2.0, 12.4];
            set.push(&image, &lidar, Action::ALL[i % 3]).unwrap();
        }
        set
    }

    #[test]
    fn the_set_spans_blocks_and_refuses_wrong_shapes() {
        let set = data(BLOCK_FRAMES + 5);
        let snap = set.snapshot();
        assert_eq!((set.len(), snap.len()), (BLOCK_FRAMES + 5, BLOCK_FRAMES + 5));
        let (_, lidar, label) = snap.frame(BLOCK_FRAMES + 1);
        assert_eq!((lidar[0], label), (((BLOCK_FRAMES + 1) % 5) as f32, ((BLOCK_FRAMES + 1) % 3) as u8));
        let mut set = set;
        assert!(set.push(&[0; 3], &[0.0; 3], Action::Left).is_err());
    }

    #[test]
    fn an_epoch_is_deterministic_and_learns() {
        let snap = data(60).snapshot();
        let settings = TrainSettings { learning_rate: 0.05, seed: 3 };
        let run = || {
            let mut net = PolicyNet::init(&tiny(), 1).unwrap();
            let first = train_epoch(&mut net, &snap, settings, 1).unwrap();
            let mut last = first;
            for round in 2..=15 {
                last = train_epoch(&mut net, &snap, settings, round).unwrap();
            }
            let weights: Vec<u32> = net.params().flat_map(|p| p.values().iter().map(|v| v.to_bits())).collect();
            (first, last, weights)
        };
        let (first, last, a) = run();
        let (_, _, b) = run();
        assert_eq!(a, b, "same data, seed and rounds: same weights");
        assert_eq!(first.frames, 60);
        assert!(last.mean_loss < first.mean_loss, "{} -> {}", first.mean_loss, last.mean_loss);
    }

    #[test]
    fn background_training_matches_the_foreground() {
        let snap = data(20).snapshot();
        let settings = TrainSettings::default();
        let net = PolicyNet::init(&tiny(), 2).unwrap();
        let mut expected = net.clone();
        train_epoch(&mut expected, &snap, settings, 1).unwrap();
        let mut trainer = BackgroundTrainer::new();
        assert!(trainer.start(1, &net, snap.clone(), settings));
        assert!(!trainer.start(2, &net, snap, settings), "one press at a time");
        assert_eq!(trainer.running().map(|r| r.0), Some(1));
        let (round, result) = trainer.wait().unwrap();
        let (trained, report) = result.unwrap();
        assert_eq!((round, report.round, report.frames), (1, 1, 20));
        let bits = |n: &PolicyNet| n.params().flat_map(|p| p.values().iter().map(|v| v.to_bits())).collect::<Vec<_>>();
        assert_eq!(bits(&trained), bits(&expected));
        assert!(trainer.running().is_none() && trainer.try_finish().is_none());
    }
}
