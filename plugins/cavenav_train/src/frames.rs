//! The frames training learns from, held in memory as the network's inputs, and a cache that
//! lets a later load of grown datasets read only the episodes appended since.

use std::path::PathBuf;

use cavenav_core::{Action, FeatureSpec, FeatureValue, Progress};
use cavenav_policy::{InputLayout, InputRows, PolicyError};
use cavenav_recorder::Dataset;

use crate::TrainError;

/// Bits of a frame's episode key that hold the episode's index in its dataset (the dataset's
/// position among the loaded ones takes the bits above).
const EPISODE_KEY_BITS: u32 = 40;

/// The frames of the last load. A later load of the same datasets, of which only the last may
/// have grown (by appended episodes, as `collect` appends), possibly followed by more
/// datasets, reads just the new episodes: the frames are then the ones a fresh load would give,
/// in the same order, so training does not depend on the cache.
#[derive(Default)]
pub struct FrameCache {
    loaded: Option<Loaded>,
}

/// What a [`FrameCache`] holds.
struct Loaded {
    frames: Frames,
    layout: InputLayout,
    /// Each dataset's directory and the number of its episodes read, in load order.
    read: Vec<(PathBuf, usize)>,
}

impl FrameCache {
    /// Every readable frame of `datasets` as `layout` reads them. An episode whose chunk cannot
    /// be read (missing, truncated, inconsistent) or holds a non-finite value is skipped with a
    /// warning naming the file; no usable frame at all is an error.
    pub fn load(
        &mut self,
        datasets: &[Dataset],
        layout: &InputLayout,
        progress: &dyn Progress,
    ) -> Result<&Frames, TrainError> {
        let (mut frames, read) = match self.loaded.take() {
            Some(Loaded { frames, layout: cached, read }) if cached == *layout && extends(&read, datasets) => {
                (frames, read)
            }
            _ => (Frames::new(layout), Vec::new()),
        };
        let done = |d: usize| read.get(d).map_or(0, |r: &(PathBuf, usize)| r.1);
        let more: u64 = datasets
            .iter()
            .enumerate()
            .map(|(d, dataset)| dataset.episodes()[done(d)..].iter().map(|e| e.length).sum::<u64>())
            .sum();
        frames.reserve(more)?;
        progress.start("loading", more);
        let mut loaded = 0;
        for (d, dataset) in datasets.iter().enumerate() {
            // Episode keys are unique across datasets: the dataset's position in the high bits.
            frames.load_one(dataset, done(d), (d as u64) << EPISODE_KEY_BITS, layout, progress, &mut loaded)?;
        }
        progress.finish();
        let read = datasets.iter().map(|d| (d.dir().to_path_buf(), d.len())).collect();
        let episodes: usize = datasets.iter().map(Dataset::len).sum();
        if frames.labels.is_empty() {
            return Err(TrainError::NoFrames {
                datasets: datasets.iter().map(|d| d.dir().display().to_string()).collect::<Vec<_>>().join(", "),
                skipped: frames.skipped,
            });
        }
        if frames.skipped > 0 {
            progress.warn(&format!("{} of {episodes} episodes skipped (unreadable chunks)", frames.skipped));
        }
        Ok(&self.loaded.insert(Loaded { frames, layout: layout.clone(), read }).frames)
    }
}

/// Whether `datasets` are the ones `read` lists, in the same order, with every one but the
/// last read whole (the last may have grown since), possibly followed by more.
fn extends(read: &[(PathBuf, usize)], datasets: &[Dataset]) -> bool {
    read.len() <= datasets.len()
        && read.iter().zip(datasets).enumerate().all(|(i, ((dir, n), dataset))| {
            dir == dataset.dir() && (*n == dataset.len() || (i + 1 == read.len() && *n < dataset.len()))
        })
}

/// Frames as the network's inputs (see [`InputLayout`]: u8 images as recorded, vector
/// features divided by their normalisers, then the previous applied action one-hot when the
/// network reads it), their labels, and the episode of each frame.
#[derive(Clone, Debug)]
pub struct Frames {
    /// The network's input rows, one sample per frame.
    pub rows: InputRows,
    /// Each frame's label: the action to learn (the expert's, where the data have it).
    pub labels: Vec<u8>,
    /// Each frame's episode key (unique across the datasets loaded together).
    pub episode_of: Vec<u64>,
    /// Episodes whose chunk could not be read or held a non-finite value.
    pub skipped: usize,
}

impl Frames {
    /// No frame yet, for `layout`.
    pub fn new(layout: &InputLayout) -> Self {
        Self { rows: InputRows::new(layout), labels: Vec::new(), episode_of: Vec::new(), skipped: 0 }
    }

    /// Appends one frame: its feature values (in `layout`'s order), the action applied at the
    /// frame before (the reset action at an episode's start), its label and episode key.
    pub fn push(
        &mut self,
        layout: &InputLayout,
        values: &[FeatureValue<'_>],
        previous: Action,
        label: Action,
        episode: u64,
    ) -> Result<(), PolicyError> {
        layout.push(&mut self.rows, values, previous)?;
        self.labels.push(label.label());
        self.episode_of.push(episode);
        Ok(())
    }

    /// Appends the frames of one dataset's episodes from position `from` on; they get the keys
    /// `key_base + index`.
    fn load_one(
        &mut self,
        dataset: &Dataset,
        from: usize,
        key_base: u64,
        layout: &InputLayout,
        progress: &dyn Progress,
        loaded: &mut u64,
    ) -> Result<(), TrainError> {
        for (i, record) in dataset.episodes().iter().enumerate().skip(from) {
            let episode = match dataset.load_episode(i) {
                Ok(episode) => episode,
                Err(e) => {
                    *loaded += record.length;
                    progress.update(*loaded, None);
                    self.skipped += 1;
                    progress.warn(&format!("skipping an episode: {e}"));
                    continue;
                }
            };
            *loaded += episode.len() as u64;
            progress.update(*loaded, None);
            let first = self.len();
            let mut values: Vec<FeatureValue<'_>> = Vec::with_capacity(layout.specs().len());
            let mut previous = (i64::MIN, Action::default());
            for t in 0..episode.len() {
                let frame_index = episode.frame_index()[t];
                values.clear();
                values.extend(layout.specs().iter().filter_map(|spec| episode.value(&spec.name, t)));
                let problem = if values.len() != layout.specs().len() {
                    Some("a feature of the model is missing".to_string())
                } else {
                    non_finite(layout.specs(), &values).map(|(name, k, v)| format!("{name}[{k}] = {v}"))
                };
                if let Some(problem) = problem {
                    self.truncate(first);
                    self.skipped += 1;
                    let chunk = dataset.dir().join(&record.chunk);
                    progress.warn(&format!(
                        "skipping episode {} ({}): frame {frame_index} has {problem}",
                        record.episode_index,
                        chunk.display(),
                    ));
                    break;
                }
                // The action applied at the previous frame: the reset value at an episode's start.
                let before = if previous.0 + 1 == frame_index { previous.1 } else { Action::default() };
                let target = episode.target(t).ok_or_else(|| TrainError::NoLabel {
                    chunk: dataset.dir().join(&record.chunk).display().to_string(),
                    frame: frame_index,
                })?;
                self.push(layout, &values, before, target, key_base + record.episode_index)?;
                previous = (frame_index, episode.actions()[t]);
            }
        }
        Ok(())
    }

    /// Reserves room for `more` frames, or says how much memory that takes.
    fn reserve(&mut self, more: u64) -> Result<(), TrainError> {
        let total = usize::try_from(more).unwrap_or(usize::MAX);
        let bytes = total.saturating_mul(self.rows.sample_bytes() + 9);
        let reserved = self.rows.try_reserve(total)
            && self.labels.try_reserve_exact(total).is_ok()
            && self.episode_of.try_reserve_exact(total).is_ok();
        if !reserved {
            return Err(TrainError::OutOfMemory { frames: more, gigabytes: bytes as f64 / 1e9 });
        }
        Ok(())
    }

    /// Frames held.
    pub fn len(&self) -> usize {
        self.labels.len()
    }

    /// True when no frame is held.
    pub fn is_empty(&self) -> bool {
        self.labels.is_empty()
    }

    /// Keeps the first `n` frames.
    fn truncate(&mut self, n: usize) {
        self.rows.truncate(n);
        self.labels.truncate(n);
        self.episode_of.truncate(n);
    }

    /// The episodes that have frames, ascending.
    pub fn episodes(&self) -> Vec<u64> {
        let mut episodes = self.episode_of.clone();
        episodes.dedup();
        episodes.sort_unstable();
        episodes.dedup();
        episodes
    }
}

/// The first non-finite float among `values` (of the features `specs`): name, index, value.
fn non_finite<'a>(specs: &'a [FeatureSpec], values: &[FeatureValue<'_>]) -> Option<(&'a str, usize, f32)> {
    specs.iter().zip(values).find_map(|(spec, value)| match value {
        FeatureValue::F32(v) => v.iter().position(|x| !x.is_finite()).map(|k| (spec.name.as_str(), k, v[k])),
        FeatureValue::U8(_) => None,
    })
}
