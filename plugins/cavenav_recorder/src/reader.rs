//! Reading a dataset back: its description, its episode index, an episode's frames, and the
//! (image, LiDAR, label) samples a trainer consumes.

use std::path::{Path, PathBuf};

use cavenav_core::{Action, Dtype};

use crate::index::checksum;
use crate::writer::read_metadata;
use crate::{chunk, DatasetError, DatasetInfo, EpisodeFrames, EpisodeRecord};

/// A dataset on disk, opened for reading. Opening reads only the metadata; chunks are read
/// when an episode is loaded, so one broken chunk leaves the others readable.
#[derive(Clone, Debug)]
pub struct Dataset {
    dir: PathBuf,
    info: DatasetInfo,
    episodes: Vec<EpisodeRecord>,
    check_checksums: bool,
}

impl Dataset {
    /// Opens the dataset in `dir`: checks `meta/info.json` and reads `meta/episodes.jsonl`,
    /// ignoring a last line cut short by a crash (one without its final newline).
    ///
    /// The index's lines may come in any order and the episode numbers may have gaps: a
    /// recording with several environments appends each episode as it ends, and a crashed one
    /// leaves the numbers of the episodes that were running unused (a recording that finishes
    /// rewrites the index in order). [`Dataset::episodes`] are in episode order either way.
    pub fn open(dir: impl AsRef<Path>) -> Result<Self, DatasetError> {
        let dir = dir.as_ref().to_path_buf();
        let (info, episodes) = read_metadata(&dir)?;
        Ok(Self { dir, info, episodes, check_checksums: true })
    }

    /// Whether [`Dataset::load_episode`] checks each chunk against the checksum its index line
    /// holds (on by default; lines written before checksums existed have none to check). Off
    /// saves the CRC-32 pass over each chunk's bytes (see the crate README for its cost); the
    /// structure of every chunk is still checked.
    pub fn with_checksum_checks(mut self, check: bool) -> Self {
        self.check_checksums = check;
        self
    }

    /// The dataset directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The dataset's description.
    pub fn info(&self) -> &DatasetInfo {
        &self.info
    }

    /// The index: one record per complete episode, in episode order.
    pub fn episodes(&self) -> &[EpisodeRecord] {
        &self.episodes
    }

    /// Number of episodes.
    pub fn len(&self) -> usize {
        self.episodes.len()
    }

    /// True when the dataset has no episode.
    pub fn is_empty(&self) -> bool {
        self.episodes.is_empty()
    }

    /// Frames over all episodes, as the index counts them.
    pub fn total_frames(&self) -> u64 {
        self.episodes.iter().fold(0, |n, e| n.saturating_add(e.length))
    }

    /// Reads and checks the chunk of episode `i` (its position in [`Dataset::episodes`]).
    /// A missing, truncated, damaged (checksum) or inconsistent chunk is an error naming the
    /// file. A file larger than an episode of the record's length can be is refused before it
    /// is read.
    pub fn load_episode(&self, i: usize) -> Result<EpisodeFrames, DatasetError> {
        let record = self.episodes.get(i).ok_or_else(|| DatasetError::NoSuchEpisode {
            dir: self.dir.clone(),
            index: i,
            count: self.episodes.len(),
        })?;
        let path = self.dir.join(&record.chunk);
        let max = chunk::max_file_len(&self.info, record.length).ok_or_else(|| {
            DatasetError::chunk(&path, format!("an episode of {} frames is too large", record.length))
        })?;
        let bytes = cavenav_core::read_capped(&path, max).map_err(DatasetError::io(&path))?;
        if self.check_checksums
            && let Some(expected) = &record.checksum
        {
            let found = checksum(&bytes);
            if &found != expected {
                return Err(DatasetError::chunk(
                    &path,
                    format!("its checksum is {found}, the index says {expected}: the file is damaged"),
                ));
            }
        }
        chunk::decode(&bytes, &path, &self.info, record)
    }

    /// Every frame of every episode as a training [`Sample`], episode by episode (one episode
    /// in memory at a time). Needs a `u8` feature `camera` and an `f32` feature `lidar`.
    /// An episode whose chunk cannot be read yields one error and the iteration goes on with
    /// the next episode.
    pub fn samples(&self) -> Result<Samples<'_>, DatasetError> {
        for (name, dtype) in [(SAMPLE_IMAGE, Dtype::U8), (SAMPLE_LIDAR, Dtype::F32)] {
            let found = self.info.observations.iter().find(|s| s.name == name);
            if found.is_none_or(|s| s.dtype != dtype) {
                return Err(DatasetError::Invalid(format!(
                    "{} has no {} feature `{name}` to make samples from",
                    self.dir.display(),
                    dtype.name()
                )));
            }
        }
        Ok(Samples { dataset: self, next_episode: 0, current: None, next_frame: 0 })
    }
}

/// Name of the image feature of a [`Sample`].
const SAMPLE_IMAGE: &str = "camera";
/// Name of the LiDAR feature of a [`Sample`].
const SAMPLE_LIDAR: &str = "lidar";

/// One training example: what the driver saw and what it did.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// Position of the episode in the dataset.
    pub episode_index: u64,
    /// Tick within the episode.
    pub frame_index: i64,
    /// The camera image, `height x width x 3` bytes (the network sees `/ 255`).
    pub camera: Vec<u8>,
    /// The LiDAR ranges in cells (the network sees `/ normaliser` of the `lidar` spec).
    pub lidar: Vec<f32>,
    /// The action applied at this tick.
    pub action: Action,
    /// The expert's label, on DAgger data.
    pub expert_action: Option<Action>,
}

impl Sample {
    /// The label to learn: the expert's when there is one, else the applied action.
    pub fn target(&self) -> Action {
        self.expert_action.unwrap_or(self.action)
    }
}

/// Iterator over the samples of a dataset; see [`Dataset::samples`].
#[derive(Debug)]
pub struct Samples<'a> {
    dataset: &'a Dataset,
    next_episode: usize,
    current: Option<(u64, EpisodeFrames)>,
    next_frame: usize,
}

impl Iterator for Samples<'_> {
    type Item = Result<Sample, DatasetError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some((episode_index, frames)) = &self.current {
                let t = self.next_frame;
                if t < frames.len() {
                    self.next_frame += 1;
                    let sample = || -> Option<Sample> {
                        Some(Sample {
                            episode_index: *episode_index,
                            frame_index: frames.frame_index()[t],
                            camera: frames.u8_frame(SAMPLE_IMAGE, t)?.to_vec(),
                            lidar: frames.f32_frame(SAMPLE_LIDAR, t)?.to_vec(),
                            action: frames.actions()[t],
                            expert_action: frames.expert_actions().map(|e| e[t]),
                        })
                    };
                    // The features were checked by `samples()` and the frames by the decoder.
                    return sample().map(Ok);
                }
                self.current = None;
            }
            let i = self.next_episode;
            let record = self.dataset.episodes.get(i)?;
            self.next_episode += 1;
            self.next_frame = 0;
            match self.dataset.load_episode(i) {
                Ok(frames) => self.current = Some((record.episode_index, frames)),
                Err(e) => return Some(Err(e)),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{frames, meta, small_info};
    use crate::DatasetWriter;
    use std::fs;

    /// A dataset of three episodes (keys 0, 1, 2; lengths 2, 3, 4).
    fn three_episodes(info: &DatasetInfo) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        let mut writer = DatasetWriter::create_or_append(dir.path(), info).unwrap();
        for i in 0..3u8 {
            writer.write_episode(&meta(u64::from(i)), &frames(info, i, 2 + usize::from(i))).unwrap();
        }
        dir
    }

    #[test]
    fn episodes_read_back_exactly() {
        let info = small_info().with_expert_labels();
        let dir = three_episodes(&info);
        let dataset = Dataset::open(dir.path()).unwrap();
        assert_eq!(dataset.info(), &info);
        let record = &dataset.episodes()[1];
        assert_eq!((record.plan_index, record.seed, record.length), (1, 1001, 3));
        assert_eq!(record.suite.as_deref(), Some("test"));
        for i in 0..3 {
            assert_eq!(dataset.load_episode(i).unwrap(), frames(&info, i as u8, 2 + i));
        }
        let err = dataset.load_episode(3).unwrap_err();
        assert!(matches!(err, DatasetError::NoSuchEpisode { index: 3, count: 3, .. }), "{err}");
    }

    #[test]
    fn samples_walk_every_frame_with_the_expert_label_as_target() {
        let info = small_info().with_expert_labels();
        let dir = three_episodes(&info);
        let dataset = Dataset::open(dir.path()).unwrap();
        let samples: Vec<Sample> = dataset.samples().unwrap().map(Result::unwrap).collect();
        assert_eq!(samples.len(), 2 + 3 + 4);
        let s = &samples[2]; // episode 1, frame 0
        assert_eq!((s.episode_index, s.frame_index), (1, 0));
        assert_eq!(s.lidar, [1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(s.camera.len(), 8 * 6 * 3);
        assert_eq!((s.action, s.expert_action), (Action::Left, Some(Action::Right)));
        assert_eq!(s.target(), Action::Right);
    }

    #[test]
    fn a_truncated_or_missing_chunk_is_named_and_the_rest_stays_readable() {
        let info = small_info();
        let dir = three_episodes(&info);
        let chunk1 = dir.path().join("data/chunk-000001.safetensors");
        let bytes = fs::read(&chunk1).unwrap();
        fs::write(&chunk1, &bytes[..bytes.len() / 2]).unwrap();
        fs::remove_file(dir.path().join("data/chunk-000002.safetensors")).unwrap();

        let dataset = Dataset::open(dir.path()).unwrap();
        let err = dataset.load_episode(1).unwrap_err();
        assert!(matches!(err, DatasetError::BadChunk { .. }), "{err}");
        assert!(err.to_string().contains("chunk-000001.safetensors"), "{err}");
        let err = dataset.load_episode(2).unwrap_err();
        assert!(matches!(err, DatasetError::Io { .. }) && err.to_string().contains("chunk-000002"), "{err}");
        assert_eq!(dataset.load_episode(0).unwrap(), frames(&info, 0, 2));

        let results: Vec<_> = dataset.samples().unwrap().collect();
        assert_eq!(results.len(), 2 + 1 + 1, "two frames, then one error per broken episode");
        assert!(results[..2].iter().all(Result::is_ok));
        assert!(results[2..].iter().all(Result::is_err));
    }

    #[test]
    fn a_chunk_that_disagrees_with_the_index_is_refused() {
        let info = small_info();
        let dir = three_episodes(&info);
        // Swap two chunks: each is a valid file, but not the episode the index describes.
        let (a, b) =
            (dir.path().join("data/chunk-000000.safetensors"), dir.path().join("data/chunk-000001.safetensors"));
        let (bytes_a, bytes_b) = (fs::read(&a).unwrap(), fs::read(&b).unwrap());
        fs::write(&a, bytes_b).unwrap();
        fs::write(&b, bytes_a).unwrap();
        let dataset = Dataset::open(dir.path()).unwrap();
        let err = dataset.load_episode(0).unwrap_err();
        assert!(err.to_string().contains("chunk-000000") && err.to_string().contains("checksum"), "{err}");
        // Without the checksum check, the chunk's own copy of its index line gives it away.
        let err = dataset.with_checksum_checks(false).load_episode(0).unwrap_err();
        assert!(err.to_string().contains("chunk-000000") && err.to_string().contains("written as"), "{err}");
    }

    #[test]
    fn samples_need_camera_and_lidar() {
        let mut info = small_info();
        info.observations.remove(0);
        let dir = tempfile::tempdir().unwrap();
        drop(DatasetWriter::create_or_append(dir.path(), &info).unwrap());
        let err = Dataset::open(dir.path()).unwrap().samples().unwrap_err();
        assert!(err.to_string().contains("`camera`"), "{err}");
    }
}
