//! Writing a dataset, crash-safely.
//!
//! A chunk is written under a temporary name, synced, renamed into place and its directory
//! synced; only then is its line appended to `meta/episodes.jsonl` and the index synced. So the
//! index names only complete chunks, and a process killed at any point loses at most the
//! episode being written (plus a complete chunk the index does not name yet, which the next
//! writer overwrites). A line cut short by a crash has no final newline: readers ignore it and
//! the next writer cuts it off before appending.

use std::fs::{self, File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use cavenav_core::Outcome;

use crate::info::chunk_name;
use crate::{chunk, DatasetError, DatasetInfo, EpisodeFrames, EpisodeRecord};

/// Path of the metadata file under a dataset directory.
pub(crate) const INFO_FILE: &str = "meta/info.json";
/// Path of the episode index under a dataset directory.
pub(crate) const INDEX_FILE: &str = "meta/episodes.jsonl";
/// Temporary files start with this; a writer removes stale ones when it opens a dataset.
const TEMP_PREFIX: &str = ".tmp-";

/// What the writer needs to know about an episode besides its frames.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EpisodeMeta {
    /// Index of the episode in its plan.
    pub plan_index: u64,
    /// The episode seed.
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Who drove: the driver's registered name.
    pub driver: String,
    /// The plan's suite, if known.
    pub suite: Option<String>,
}

/// Appends episodes to a dataset directory. Holds an exclusive lock on the dataset's index for
/// its lifetime, so two writers never interleave.
#[derive(Debug)]
pub struct DatasetWriter {
    dir: PathBuf,
    info: DatasetInfo,
    index: File,
    next_episode: u64,
    /// Set when an index write failed part-way: the index may end in a partial line, so no
    /// further line may follow it until a new writer repairs it.
    poisoned: bool,
}

impl DatasetWriter {
    /// Opens the dataset in `dir`, creating it when `dir/meta/info.json` does not exist;
    /// an existing dataset is continued (new episodes get the next chunk numbers) if it was
    /// recorded with the same description, else refused with the first difference.
    pub fn create_or_append(dir: impl AsRef<Path>, info: &DatasetInfo) -> Result<Self, DatasetError> {
        let dir = dir.as_ref().to_path_buf();
        info.validate()?;
        for sub in ["meta", "data"] {
            let path = dir.join(sub);
            fs::create_dir_all(&path).map_err(DatasetError::io(&path))?;
        }
        let info_path = dir.join(INFO_FILE);
        let index_path = dir.join(INDEX_FILE);
        let mut index = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&index_path)
            .map_err(DatasetError::io(&index_path))?;
        index.try_lock().map_err(|e| match e {
            fs::TryLockError::WouldBlock => DatasetError::Locked { path: index_path.clone() },
            fs::TryLockError::Error(source) => DatasetError::Io { path: index_path.clone(), source },
        })?;
        for sub in ["meta", "data"] {
            remove_stale_temporaries(&dir.join(sub))?;
        }

        let existing = read_optional(&info_path)?;
        let mut text = String::new();
        index.read_to_string(&mut text).map_err(DatasetError::io(&index_path))?;
        match existing {
            Some(existing) => {
                let existing = DatasetInfo::from_json(&existing, &info_path)?;
                if let Some(mismatch) = info.mismatch(&existing) {
                    return Err(DatasetError::Mismatch { path: info_path, mismatch });
                }
            }
            None if !text.is_empty() => {
                return Err(DatasetError::BadInfo {
                    path: info_path,
                    message: "missing, but the episode index has entries".into(),
                });
            }
            None => {
                write_atomically(&info_path, |temp| fs::write(temp, info.to_json()).map_err(DatasetError::io(temp)))?
            }
        }

        let complete = text.rfind('\n').map_or(0, |i| i + 1);
        if complete < text.len() {
            // A line cut short by a crash: its chunk may be complete, but it is not indexed.
            index.set_len(complete as u64).map_err(DatasetError::io(&index_path))?;
            index.sync_all().map_err(DatasetError::io(&index_path))?;
        }
        let records = parse_index(&text[..complete], &index_path)?;
        Ok(Self { dir, info: info.clone(), index, next_episode: records.len() as u64, poisoned: false })
    }

    /// The dataset directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The dataset's description.
    pub fn info(&self) -> &DatasetInfo {
        &self.info
    }

    /// Episodes in the dataset, including those written before this writer opened it.
    pub fn episodes(&self) -> u64 {
        self.next_episode
    }

    /// Writes `frames` as the next episode and returns its index line.
    pub fn write_episode(&mut self, meta: &EpisodeMeta, frames: &EpisodeFrames) -> Result<EpisodeRecord, DatasetError> {
        if self.poisoned {
            return Err(DatasetError::Recorder(format!(
                "an earlier write to {} failed; open the dataset again to continue it",
                self.dir.join(INDEX_FILE).display()
            )));
        }
        frames.check_against(&self.info)?;
        if frames.is_empty() {
            return Err(DatasetError::Invalid("an episode needs at least one frame".into()));
        }
        let record = EpisodeRecord {
            episode_index: self.next_episode,
            plan_index: meta.plan_index,
            seed: meta.seed,
            length: frames.len() as u64,
            outcome: meta.outcome,
            driver: meta.driver.clone(),
            suite: meta.suite.clone(),
            chunk: chunk_name(self.next_episode),
        };
        write_atomically(&self.dir.join(&record.chunk), |temp| chunk::write(frames, &record, temp))?;

        let mut line = serde_json::to_string(&record).expect("an episode record serialises to JSON");
        line.push('\n');
        let index_path = self.dir.join(INDEX_FILE);
        let appended = self.index.write_all(line.as_bytes()).and_then(|()| self.index.sync_data());
        if let Err(source) = appended {
            self.poisoned = true;
            return Err(DatasetError::Io { path: index_path, source });
        }
        self.next_episode += 1;
        Ok(record)
    }
}

/// The file's text, or `None` when it does not exist.
fn read_optional(path: &Path) -> Result<Option<String>, DatasetError> {
    match fs::read_to_string(path) {
        Ok(text) => Ok(Some(text)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(DatasetError::Io { path: path.to_path_buf(), source }),
    }
}

/// Parses complete index lines (each ends in `\n`), checking that they number the episodes
/// 0, 1, 2, ... and name their own chunks.
pub(crate) fn parse_index(text: &str, path: &Path) -> Result<Vec<EpisodeRecord>, DatasetError> {
    let mut records = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let bad = |message: String| DatasetError::BadIndexLine { path: path.to_path_buf(), line: i + 1, message };
        let record: EpisodeRecord = serde_json::from_str(line).map_err(|e| bad(e.to_string()))?;
        if record.episode_index != i as u64 {
            return Err(bad(format!("episode_index {} where {i} was expected", record.episode_index)));
        }
        if record.chunk != chunk_name(record.episode_index) {
            return Err(bad(format!(
                "chunk {:?} where {:?} was expected",
                record.chunk,
                chunk_name(record.episode_index)
            )));
        }
        if record.length == 0 {
            return Err(bad("an episode of length 0".into()));
        }
        records.push(record);
    }
    Ok(records)
}

/// Creates `path` so that it is either absent, its old contents or complete: `write` makes a
/// temporary file in the same directory, which is synced, renamed, and the directory synced.
fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<(), DatasetError>) -> Result<(), DatasetError> {
    let parent = path.parent().unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let temp = parent.join(format!("{TEMP_PREFIX}{name}"));
    write(&temp)?;
    File::open(&temp).and_then(|file| file.sync_all()).map_err(DatasetError::io(&temp))?;
    fs::rename(&temp, path).map_err(DatasetError::io(path))?;
    sync_dir(parent)
}

/// Makes a rename in `dir` durable (a no-op where directories cannot be opened, as on Windows).
fn sync_dir(dir: &Path) -> Result<(), DatasetError> {
    #[cfg(unix)]
    File::open(dir).and_then(|d| d.sync_all()).map_err(DatasetError::io(dir))?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// Removes temporary files a killed writer left behind (the caller holds the dataset's lock).
fn remove_stale_temporaries(data: &Path) -> Result<(), DatasetError> {
    for entry in fs::read_dir(data).map_err(DatasetError::io(data))? {
        let entry = entry.map_err(DatasetError::io(data))?;
        if entry.file_name().to_string_lossy().starts_with(TEMP_PREFIX) {
            let path = entry.path();
            fs::remove_file(&path).map_err(DatasetError::io(&path))?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_support::{frames, meta, small_info, small_preset};
    use crate::Dataset;

    fn index_lines(dir: &Path) -> Vec<String> {
        fs::read_to_string(dir.join(INDEX_FILE)).unwrap().lines().map(String::from).collect()
    }

    #[test]
    fn appending_continues_the_numbering() {
        let dir = tempfile::tempdir().unwrap();
        let info = small_info();
        let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        for i in 0..2 {
            let record = writer.write_episode(&meta(i), &frames(&info, i as u8, 3 + i as usize)).unwrap();
            assert_eq!(record.episode_index, i);
        }
        drop(writer);

        // A second session on the same directory appends: chunk 2, index line 3.
        let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        assert_eq!(writer.episodes(), 2);
        let record = writer.write_episode(&meta(0), &frames(&info, 9, 4)).unwrap();
        assert_eq!((record.episode_index, record.plan_index), (2, 0));
        assert_eq!(record.chunk, "data/chunk-000002.safetensors");
        drop(writer);

        assert_eq!(index_lines(dir.path()).len(), 3);
        let dataset = Dataset::open(dir.path()).unwrap();
        assert_eq!(dataset.len(), 3);
        assert_eq!(dataset.total_frames(), 3 + 4 + 4);
        assert_eq!(dataset.load_episode(2).unwrap(), frames(&info, 9, 4));
    }

    #[test]
    fn other_features_or_schema_are_refused_and_nothing_changes() {
        let dir = tempfile::tempdir().unwrap();
        let info = small_info();
        let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        writer.write_episode(&meta(0), &frames(&info, 1, 2)).unwrap();
        drop(writer);
        let before = fs::read(dir.path().join(INDEX_FILE)).unwrap();

        let mut preset = small_preset();
        preset.lidar.rays = 24;
        let other = DatasetInfo::from_features(&preset, &cavenav_core::ObservationFeatures::builtin(&preset));
        let err = DatasetWriter::create_or_append(dir.path(), &other).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, DatasetError::Mismatch { .. }), "{msg}");
        assert!(msg.contains("meta/info.json") && msg.contains("`lidar`: shape is [24] here but [5]"), "{msg}");

        let err = DatasetWriter::create_or_append(dir.path(), &info.clone().with_expert_labels()).unwrap_err();
        assert!(err.to_string().contains("label list"), "{err}");

        let info_path = dir.path().join(INFO_FILE);
        let text = fs::read_to_string(&info_path).unwrap();
        fs::write(&info_path, text.replace("\"schema_version\": 1", "\"schema_version\": 7")).unwrap();
        let err = DatasetWriter::create_or_append(dir.path(), &info).unwrap_err();
        assert!(matches!(err, DatasetError::SchemaVersion { found: 7, supported: 1, .. }), "{err}");
        assert_eq!(fs::read(dir.path().join(INDEX_FILE)).unwrap(), before, "a refused open changes nothing");
    }

    #[test]
    fn a_second_writer_is_locked_out() {
        let dir = tempfile::tempdir().unwrap();
        let info = small_info();
        let _first = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        let err = DatasetWriter::create_or_append(dir.path(), &info).unwrap_err();
        assert!(matches!(err, DatasetError::Locked { .. }), "{err}");
        assert!(err.to_string().contains("episodes.jsonl"), "{err}");
    }

    #[test]
    fn a_partial_index_line_is_ignored_then_cut_off() {
        let dir = tempfile::tempdir().unwrap();
        let info = small_info();
        let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        for i in 0..2 {
            writer.write_episode(&meta(i), &frames(&info, i as u8, 2)).unwrap();
        }
        drop(writer);
        // A crash in the middle of the third line: its chunk is complete, the line is not.
        let index = dir.path().join(INDEX_FILE);
        let mut file = OpenOptions::new().append(true).open(&index).unwrap();
        file.write_all(br#"{"episode_index":2,"plan_ind"#).unwrap();
        drop(file);
        assert_eq!(Dataset::open(dir.path()).unwrap().len(), 2, "readers ignore the partial line");

        let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        assert_eq!(writer.episodes(), 2);
        writer.write_episode(&meta(2), &frames(&info, 2, 2)).unwrap();
        drop(writer);
        let lines = index_lines(dir.path());
        assert_eq!(lines.len(), 3);
        assert!(lines[2].starts_with(r#"{"episode_index":2,"plan_index":2,"#), "{}", lines[2]);
        assert_eq!(Dataset::open(dir.path()).unwrap().len(), 3);
    }

    #[test]
    fn a_corrupt_complete_line_is_named() {
        let dir = tempfile::tempdir().unwrap();
        let info = small_info();
        let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        writer.write_episode(&meta(0), &frames(&info, 0, 2)).unwrap();
        drop(writer);
        let index = dir.path().join(INDEX_FILE);
        let mut file = OpenOptions::new().append(true).open(&index).unwrap();
        file.write_all(b"not json\n").unwrap();
        drop(file);
        let err = Dataset::open(dir.path()).unwrap_err();
        assert!(matches!(err, DatasetError::BadIndexLine { line: 2, .. }), "{err}");
        let err = DatasetWriter::create_or_append(dir.path(), &info).unwrap_err();
        assert!(err.to_string().contains("episodes.jsonl, line 2"), "{err}");
    }

    #[test]
    fn stale_temporaries_are_removed_and_bad_frames_refused() {
        let dir = tempfile::tempdir().unwrap();
        let info = small_info();
        drop(DatasetWriter::create_or_append(dir.path(), &info).unwrap());
        let stale = dir.path().join("data/.tmp-chunk-000000.safetensors");
        fs::write(&stale, b"half a chunk").unwrap();
        let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        assert!(!stale.exists());

        let err = writer.write_episode(&meta(0), &frames(&info, 0, 0)).unwrap_err();
        assert!(err.to_string().contains("at least one frame"), "{err}");
        let expert = info.clone().with_expert_labels();
        assert!(writer.write_episode(&meta(0), &frames(&expert, 0, 2)).is_err());
        assert_eq!(writer.episodes(), 0);
    }

    #[test]
    fn the_same_episodes_give_the_same_bytes() {
        let info = small_info();
        let dirs = [tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap()];
        for dir in &dirs {
            let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
            for i in 0..3 {
                writer.write_episode(&meta(i), &frames(&info, i as u8, 5)).unwrap();
            }
        }
        for file in [INFO_FILE, INDEX_FILE, "data/chunk-000000.safetensors", "data/chunk-000002.safetensors"] {
            let a = fs::read(dirs[0].path().join(file)).unwrap();
            let b = fs::read(dirs[1].path().join(file)).unwrap();
            assert!(a == b, "{file} differs");
        }
    }
}
