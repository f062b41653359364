//! The frames training learns from, as the network's inputs (their images in a temporary
//! file), and a cache that lets a later load of grown datasets read only the episodes appended
//! since.

use std::path::{Path, PathBuf};

use cavenav_core::{Action, FeatureSpec, FeatureValue, Progress};
use cavenav_policy::{InputLayout, InputRows};
use cavenav_recorder::Dataset;

use crate::spool::Spool;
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
        let loaded = load(self.loaded.take(), datasets, layout, progress)?;
        Ok(&self.loaded.insert(loaded).frames)
    }
}

/// The frames of `datasets`, read afresh or by extending `cached`'s (see [`FrameCache::load`]).
fn load(
    cached: Option<Loaded>,
    datasets: &[Dataset],
    layout: &InputLayout,
    progress: &dyn Progress,
) -> Result<Loaded, TrainError> {
    let (mut frames, read) = match cached {
        Some(Loaded { frames, layout: cached, read }) if cached == *layout && extends(&read, datasets) => {
            (frames, read)
        }
        _ => (Frames::new(layout, datasets.first().map(Dataset::dir))?, Vec::new()),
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
    Ok(Loaded { frames, layout: layout.clone(), read })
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
/// network reads it), their labels, and the episode of each frame. The images, nearly all of
/// the bytes, are kept in an anonymous temporary file and read back batch by batch
/// ([`Frames::gather`]), so memory does not grow with them: beside the first dataset when its
/// folder is writable, else in the system's temporary folder (`TMPDIR`).
#[derive(Debug)]
pub struct Frames {
    /// Empty rows of the layout, for batches and episodes to fill.
    empty: InputRows,
    images: Spool,
    vectors: Vec<f32>,
    vector_len: usize,
    /// Each frame's label: the action to learn (the expert's, where the data have it).
    pub labels: Vec<u8>,
    /// Each frame's episode key (unique across the datasets loaded together).
    pub episode_of: Vec<u64>,
    /// Episodes whose chunk could not be read or held a non-finite value.
    pub skipped: usize,
}

impl Frames {
    /// No frame yet, for `layout`, with the images' file in `dir` when it can hold one, else
    /// in the system's temporary folder.
    pub fn new(layout: &InputLayout, dir: Option<&Path>) -> Result<Self, TrainError> {
        let empty = InputRows::new(layout);
        let images = Spool::create(dir, empty.image_sample_bytes())?;
        let vector_len = layout.vector_len();
        Ok(Self {
            empty,
            images,
            vectors: Vec::new(),
            vector_len,
            labels: Vec::new(),
            episode_of: Vec::new(),
            skipped: 0,
        })
    }

    /// Every readable frame of `datasets` as `layout` reads them (see [`FrameCache::load`]).
    pub fn load(datasets: &[Dataset], layout: &InputLayout, progress: &dyn Progress) -> Result<Self, TrainError> {
        load(None, datasets, layout, progress).map(|loaded| loaded.frames)
    }

    /// A copy (its images in a file of their own, beside these).
    pub fn try_clone(&self) -> Result<Self, TrainError> {
        Ok(Self {
            empty: self.empty.clone(),
            images: self.images.try_clone()?,
            vectors: self.vectors.clone(),
            labels: self.labels.clone(),
            episode_of: self.episode_of.clone(),
            ..*self
        })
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
    ) -> Result<(), TrainError> {
        let mut rows = self.empty.empty_like();
        layout.push(&mut rows, values, previous)?;
        self.append(&rows, &[label.label()], episode)
    }

    /// Appends the frames `rows` (of this layout) of one episode, with their labels.
    fn append(&mut self, rows: &InputRows, labels: &[u8], episode: u64) -> Result<(), TrainError> {
        debug_assert_eq!(rows.len(), labels.len());
        self.images.append(rows.image_bytes())?;
        self.vectors.extend_from_slice(rows.vectors());
        self.labels.extend_from_slice(labels);
        self.episode_of.extend(std::iter::repeat_n(episode, labels.len()));
        Ok(())
    }

    /// Empty rows of these frames' layout, for [`Frames::gather`] to fill.
    pub fn empty_rows(&self) -> InputRows {
        self.empty.empty_like()
    }

    /// Appends frame `i` (which must exist) to `rows` (of these frames' layout, see
    /// [`Frames::empty_rows`]).
    pub fn gather(&self, i: usize, rows: &mut InputRows) -> Result<(), TrainError> {
        let n = self.vector_len;
        rows.push_with(&self.vectors[i * n..(i + 1) * n], |buf| self.images.read(i, buf))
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
        let (mut rows, mut labels) = (self.empty_rows(), Vec::new());
        'episodes: for (i, record) in dataset.episodes().iter().enumerate().skip(from) {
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
            rows.clear();
            labels.clear();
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
                    self.skipped += 1;
                    let chunk = dataset.dir().join(&record.chunk);
                    progress.warn(&format!(
                        "skipping episode {} ({}): frame {frame_index} has {problem}",
                        record.episode_index,
                        chunk.display(),
                    ));
                    continue 'episodes;
                }
                // The action applied at the previous frame: the reset value at an episode's start.
                let before = if previous.0 + 1 == frame_index { previous.1 } else { Action::default() };
                let target = episode.target(t).ok_or_else(|| TrainError::NoLabel {
                    chunk: dataset.dir().join(&record.chunk).display().to_string(),
                    frame: frame_index,
                })?;
                layout.push(&mut rows, &values, before)?;
                labels.push(target.label());
                previous = (frame_index, episode.actions()[t]);
            }
            self.append(&rows, &labels, key_base + record.episode_index)?;
        }
        Ok(())
    }

    /// Reserves memory for `more` frames' labels and vectors, or says how much that takes.
    fn reserve(&mut self, more: u64) -> Result<(), TrainError> {
        let total = usize::try_from(more).unwrap_or(usize::MAX);
        self.images.plan(total);
        let vector = total.saturating_mul(self.vector_len);
        let bytes = vector.saturating_mul(4).saturating_add(total.saturating_mul(9));
        let reserved = self.vectors.try_reserve_exact(vector).is_ok()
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

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use cavenav_core::{Dtype, FeatureKind};
    use cavenav_policy::{ImageData, ModelConfig};

    /// A 1 x 1 x 2 image of `image` values divided by `normaliser`, and a 1-value vector.
    pub(crate) fn tiny_layout(image: Dtype, normaliser: f32) -> InputLayout {
        let config = ModelConfig {
            image_height: 1,
            image_width: 1,
            image_channels: 2,
            lidar_rays: 1,
            conv_filters: vec![],
            ..ModelConfig::paper()
        };
        let specs = [
            FeatureSpec::new("camera", vec![1, 1, 2], image, FeatureKind::Image, normaliser),
            FeatureSpec::new("lidar", vec![1], Dtype::F32, FeatureKind::Vector, 1.0),
        ];
        InputLayout::new(&config, &specs).unwrap()
    }

    #[test]
    fn f32_images_come_back_from_the_file_as_pushed() {
        let layout = tiny_layout(Dtype::F32, 2.0);
        let dir = tempfile::tempdir().unwrap();
        let mut frames = Frames::new(&layout, Some(dir.path())).unwrap();
        for t in 0..3 {
            let (image, lidar) = ([t as f32, -1.5], [10.0 + t as f32]);
            frames
                .push(&layout, &[FeatureValue::F32(&image), FeatureValue::F32(&lidar)], Action::Left, Action::Right, 7)
                .unwrap();
        }
        let copy = frames.try_clone().unwrap();
        let mut rows = copy.empty_rows();
        copy.gather(2, &mut rows).unwrap();
        frames.gather(0, &mut rows).unwrap();
        let batch = rows.batch();
        // Images divided by their normaliser on the way in; the vector is the LiDAR value.
        assert!(matches!(batch.images, ImageData::F32(v) if v == [1.0, -0.75, 0.0, -0.75]), "{batch:?}");
        assert_eq!(batch.lidar, [12.0, 10.0]);
        assert_eq!((copy.episodes(), copy.labels), (vec![7], vec![2, 2, 2]));
    }
}
