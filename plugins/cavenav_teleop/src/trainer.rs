//! The paper's training press: one epoch over every frame recorded so far, shuffled, batch 1,
//! plain SGD, on a copy of the network, in a background thread.
//!
//! The frames are the network's inputs ([`cavenav_train::Frames`], through its
//! `InputLayout`), and an epoch is [`cavenav_train::train_epoch`]: the same code as
//! `cavenav train`, so a session trains on whatever features the network reads, a sensor
//! plugin's included. An epoch is deterministic: the same frames, weights, seed and round give
//! bit-identical weights.

use std::path::Path;
use std::sync::mpsc::{self, Receiver, TryRecvError};
use std::thread::JoinHandle;
use std::time::Instant;

use bevy_ecs::prelude::{Entity, Resource};
use cavenav_core::{Action, FeatureValue, Silent};
use cavenav_policy::{InputLayout, PolicyError, PolicyNet};
use cavenav_recorder::Dataset;
use cavenav_train::{train_epoch, EpochPlan, Frames, LrSchedule, Split, TrainError};

/// Every frame recorded for training so far (the paper's in-memory dataset), as the network's
/// inputs.
#[derive(Resource, Debug)]
pub struct TrainingSet {
    frames: Frames,
    layout: InputLayout,
    /// Per recorded agent: its episode, step and action at its last frame, for the next
    /// frame's previous action.
    last: Vec<(Entity, u64, u64, Action)>,
}

impl TrainingSet {
    /// No frame yet, for a network whose inputs `layout` describes; the images go to a
    /// temporary file in `dir` (the session's dataset folder) when it can hold one.
    pub fn new(layout: &InputLayout, dir: &Path) -> Result<Self, TrainError> {
        Ok(Self { frames: Frames::new(layout, Some(dir))?, layout: layout.clone(), last: Vec::new() })
    }

    /// Every readable frame of `dataset`, as `layout` reads them.
    pub fn load(dataset: &Dataset, layout: &InputLayout) -> Result<Self, TrainError> {
        let frames = Frames::load(std::slice::from_ref(dataset), layout, &Silent)?;
        Ok(Self { frames, layout: layout.clone(), last: Vec::new() })
    }

    /// The inputs' layout.
    pub fn layout(&self) -> &InputLayout {
        &self.layout
    }

    /// Appends `agent`'s frame at step `step` of episode `episode`: its feature values (in the
    /// layout's order) and the action applied, which is its label.
    pub fn push(
        &mut self,
        agent: Entity,
        (episode, step): (u64, u64),
        values: &[FeatureValue<'_>],
        action: Action,
    ) -> Result<(), TrainError> {
        let slot = self.last.iter().position(|l| l.0 == agent);
        let previous = match slot.map(|i| self.last[i]) {
            Some((_, e, s, a)) if e == episode && s + 1 == step => a,
            _ => Action::default(),
        };
        let key = u64::MAX - episode;
        self.frames.push(&self.layout, values, previous, action, key)?;
        let entry = (agent, episode, step, action);
        match slot {
            Some(i) => self.last[i] = entry,
            None => self.last.push(entry),
        }
        Ok(())
    }

    /// Frames held.
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// True when no frame is held.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// The frames so far, for a training press (a copy: recording goes on meanwhile).
    pub fn snapshot(&self) -> Result<Frames, TrainError> {
        self.frames.try_clone()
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

/// One epoch over `frames` in the order of round `round`: batch 1, SGD, every frame trains. On
/// an error (a non-finite loss) the weights keep the steps done so far; the caller discards
/// the copy.
pub fn train_press(
    net: &mut PolicyNet,
    frames: &Frames,
    settings: TrainSettings,
    round: u32,
) -> Result<EpochReport, TrainError> {
    let started = Instant::now();
    let plan = EpochPlan {
        epoch: round.max(1) as usize,
        epochs: round.max(1) as usize,
        batch: 1,
        lr: settings.learning_rate,
        schedule: LrSchedule::Constant,
        class_weights: Vec::new(),
        samples: None,
        seed: settings.seed,
    };
    let metrics = train_epoch(net, frames, &Split::all(frames), &plan, &mut Vec::new(), &Silent)?;
    Ok(EpochReport {
        round,
        frames: frames.len(),
        mean_loss: metrics.train_loss,
        accuracy: metrics.train_accuracy,
        seconds: started.elapsed().as_secs_f64(),
    })
}

/// A finished press: the new weights, or why there are none.
pub type TrainingResult = Result<(PolicyNet, EpochReport), TrainError>;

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

/// The press's thread stopped without a result.
fn lost() -> TrainError {
    TrainError::Policy(PolicyError::Input {
        what: "training thread",
        expected: "a result".into(),
        found: "it stopped without one (it panicked)".into(),
    })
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
    pub fn start(&mut self, round: u32, net: &PolicyNet, frames: Frames, settings: TrainSettings) -> bool {
        if self.job.is_some() {
            return false;
        }
        let mut net = net.clone();
        let count = frames.len();
        let (send, result) = mpsc::channel();
        let thread = std::thread::Builder::new().name(format!("cavenav-train-{round}")).spawn(move || {
            let outcome = train_press(&mut net, &frames, settings, round).map(|report| (net, report));
            // The session may be gone; then nobody wants the weights.
            let _ = send.send(outcome);
        });
        match thread {
            Ok(thread) => {
                self.job = Some(Job { round, frames: count, result, thread });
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
            Err(TryRecvError::Disconnected) => Err(lost()),
        };
        let job = self.job.take()?;
        let _ = job.thread.join();
        Some((job.round, result))
    }

    /// Waits for the press running, if any.
    pub fn wait(&mut self) -> Option<(u32, TrainingResult)> {
        let job = self.job.take()?;
        let result = job.result.recv().unwrap_or_else(|_| Err(lost()));
        let _ = job.thread.join();
        Some((job.round, result))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_core::{Dtype, FeatureKind, FeatureSpec};
    use cavenav_policy::ModelConfig;

    fn tiny() -> PolicyNet {
        let config = ModelConfig {
            name: "tiny".into(),
            image_height: 4,
            image_width: 4,
            lidar_rays: 3,
            conv_filters: vec![2],
            conv_kernel: 2,
            lidar_widths: vec![4],
            head_widths: vec![4],
            ..ModelConfig::paper()
        };
        let mut net = PolicyNet::init(&config, 1).unwrap();
        let specs = [
            FeatureSpec::new("camera", vec![4, 4, 3], Dtype::U8, FeatureKind::Image, 255.0),
            FeatureSpec::new("lidar", vec![3], Dtype::F32, FeatureKind::Vector, 12.4),
        ];
        net.set_inputs(&specs).unwrap();
        net
    }

    fn data(net: &PolicyNet, n: usize) -> TrainingSet {
        let mut set = TrainingSet::new(net.inputs(), &std::env::temp_dir()).unwrap();
        for i in 0..n {
            let image: Vec<u8> = (0..48).map(|p| ((p * 7 + i * 13) % 256) as u8).collect();
            let lidar = [i as f32 % 5.0, 2.0, 12.4];
            let values = [FeatureValue::U8(&image), FeatureValue::F32(&lidar)];
            set.push(Entity::PLACEHOLDER, (0, i as u64), &values, Action::ALL[i % 3]).unwrap();
        }
        set
    }

    #[test]
    fn frames_keep_the_previous_action_within_an_episode_and_refuse_wrong_shapes() {
        let net = tiny();
        let mut set = data(&net, 5);
        assert_eq!(set.len(), 5);
        assert_eq!(set.snapshot().unwrap().labels, [0, 1, 2, 0, 1]);
        assert!(set.push(Entity::PLACEHOLDER, (0, 5), &[FeatureValue::U8(&[0; 3])], Action::Left).is_err());
    }

    #[test]
    fn a_press_is_deterministic_and_learns() {
        let base = tiny();
        let frames = data(&base, 60).snapshot().unwrap();
        let settings = TrainSettings { learning_rate: 0.05, seed: 3 };
        let run = || {
            let mut net = base.clone();
            let first = train_press(&mut net, &frames, settings, 1).unwrap();
            let mut last = first;
            for round in 2..=15 {
                last = train_press(&mut net, &frames, settings, round).unwrap();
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
        let net = tiny();
        let frames = data(&net, 20).snapshot().unwrap();
        let settings = TrainSettings::default();
        let mut expected = net.clone();
        train_press(&mut expected, &frames, settings, 1).unwrap();
        let mut trainer = BackgroundTrainer::new();
        assert!(trainer.start(1, &net, frames.try_clone().unwrap(), settings));
        assert!(!trainer.start(2, &net, frames, settings), "one press at a time");
        assert_eq!(trainer.running().map(|r| r.0), Some(1));
        let (round, result) = trainer.wait().unwrap();
        let (trained, report) = result.unwrap();
        assert_eq!((round, report.round, report.frames), (1, 1, 20));
        let bits = |n: &PolicyNet| n.params().flat_map(|p| p.values().iter().map(|v| v.to_bits())).collect::<Vec<_>>();
        assert_eq!(bits(&trained), bits(&expected));
        assert!(trainer.running().is_none() && trainer.try_finish().is_none());
    }
}
