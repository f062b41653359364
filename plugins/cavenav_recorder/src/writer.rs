//! Writing a dataset, crash-safely.
//!
//! A chunk is written under a temporary name, synced, renamed into place and its directory
//! synced; only then is its line appended to `meta/episodes.jsonl` and the index synced. So the
//! index names only complete chunks, and a process killed at any point loses at most the
//! episodes being written (plus a complete chunk the index does not name yet: the next writer
//! overwrites it if its number comes next, else it stays on disk, unread). A line cut short by
//! a crash has no final newline: readers ignore it and the next writer cuts it off before
//! appending. [`DatasetWriter::stage_episode_at`] does the same steps without the syncs, so
//! that an episode is safe from a killed process as soon as it returns, and
//! [`DatasetWriter::sync`] makes the staged episodes durable afterwards.
//!
//! Episodes may be written out of order ([`DatasetWriter::write_episode_at`]): the index then
//! lists them in the order they were written, and [`DatasetWriter::finish`] rewrites it in
//! episode order (temporary file, rename). Readers accept an index in any order and with gaps
//! (see [`crate::Dataset`]), as a crash leaves it; a writer opening it continues after the
//! highest episode index, and sorts it when it finishes.

use std::collections::HashSet;
use std::fs::{self, File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

use cavenav_core::Outcome;

use crate::index::{checksum, Index, MAX_INDEX_BYTES, MAX_INFO_BYTES};
use crate::info::chunk_name;
use crate::{chunk, DatasetError, DatasetInfo, EpisodeFrames, EpisodeRecord};

/// Path of the metadata file under a dataset directory.
pub(crate) const INFO_FILE: &str = "meta/info.json";
/// Path of the episode index under a dataset directory.
pub(crate) const INDEX_FILE: &str = "meta/episodes.jsonl";
/// Temporary files start with this; a writer removes stale ones when it opens a dataset.
const TEMP_PREFIX: &str = ".tmp-";
/// Attempts at locking an index that another writer replaced in between.
const LOCK_ATTEMPTS: usize = 8;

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
    /// The first episode index this writer may use: after every one on disk when it opened.
    first_free: u64,
    /// After the highest episode index in the dataset.
    next_episode: u64,
    /// Episodes in the dataset.
    count: u64,
    /// Episode indices written by this writer.
    written: HashSet<u64>,
    /// The episode index of the index file's last line, and whether the file is in order.
    last_line: Option<u64>,
    in_order: bool,
    /// Set when an index write failed part-way: the index may end in a partial line, so no
    /// further line may follow it until a new writer repairs it.
    poisoned: bool,
    /// Chunks staged (renamed into place, indexed) but not yet synced to disk.
    unsynced: Vec<PathBuf>,
}

impl DatasetWriter {
    /// Opens the dataset in `dir`, creating it when `dir/meta/info.json` does not exist;
    /// an existing dataset is continued (new episodes get the numbers after the highest one)
    /// if it was recorded with the same description, else refused with the first difference.
    /// Temporary files a killed writer left are removed.
    pub fn create_or_append(dir: impl AsRef<Path>, info: &DatasetInfo) -> Result<Self, DatasetError> {
        let dir = dir.as_ref().to_path_buf();
        info.validate()?;
        for sub in ["meta", "data"] {
            let path = dir.join(sub);
            fs::create_dir_all(&path).map_err(DatasetError::io(&path))?;
        }
        let info_path = dir.join(INFO_FILE);
        let index_path = dir.join(INDEX_FILE);
        let mut index = lock_index(&index_path)?;
        for sub in ["meta", "data"] {
            remove_stale_temporaries(&dir.join(sub))?;
        }

        let existing = read_optional(&info_path, MAX_INFO_BYTES)?;
        let size = index.metadata().map_err(DatasetError::io(&index_path))?.len();
        if size > MAX_INDEX_BYTES {
            return Err(DatasetError::Io { path: index_path, source: too_large(size, MAX_INDEX_BYTES) });
        }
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
        let parsed = Index::parse(&text[..complete], &index_path)?;
        let last_line = text[..complete]
            .lines()
            .last()
            .and_then(|line| serde_json::from_str::<EpisodeRecord>(line).ok().map(|r| r.episode_index));
        Ok(Self {
            dir,
            info: info.clone(),
            index,
            first_free: parsed.next_index(),
            next_episode: parsed.next_index(),
            count: parsed.entries.len() as u64,
            written: HashSet::new(),
            last_line,
            in_order: parsed.in_order,
            poisoned: false,
            unsynced: Vec::new(),
        })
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
        self.count
    }

    /// The episode index [`DatasetWriter::write_episode`] gives next: after the highest one in
    /// the dataset.
    pub fn next_index(&self) -> u64 {
        self.next_episode
    }

    /// Writes `frames` as the next episode (after the highest index in the dataset) and returns
    /// its index line.
    pub fn write_episode(&mut self, meta: &EpisodeMeta, frames: &EpisodeFrames) -> Result<EpisodeRecord, DatasetError> {
        self.write_episode_at(self.next_episode, meta, frames)
    }

    /// Writes `frames` as episode `episode_index` (chunk and index line) and returns its index
    /// line. The index must be one this writer may give: at least what
    /// [`DatasetWriter::next_index`] was when it opened, and not written yet. Episodes written
    /// out of order are put in order by [`DatasetWriter::finish`].
    pub fn write_episode_at(
        &mut self,
        episode_index: u64,
        meta: &EpisodeMeta,
        frames: &EpisodeFrames,
    ) -> Result<EpisodeRecord, DatasetError> {
        let record = self.stage_episode_at(episode_index, meta, frames)?;
        self.sync()?;
        Ok(record)
    }

    /// Writes episode `episode_index` as [`DatasetWriter::write_episode_at`] does, in the same
    /// order (chunk under a temporary name, renamed, then its index line), without waiting for
    /// the disk: once this returns the bytes are the operating system's, so a killed process
    /// keeps the episode; [`DatasetWriter::sync`] makes it survive a power loss too. (A power
    /// loss before the sync may keep the index line of a chunk the disk lost; readers then
    /// refuse that chunk by its checksum, naming it, and read the others.)
    pub fn stage_episode_at(
        &mut self,
        episode_index: u64,
        meta: &EpisodeMeta,
        frames: &EpisodeFrames,
    ) -> Result<EpisodeRecord, DatasetError> {
        if self.poisoned {
            return Err(DatasetError::Recorder(format!(
                "an earlier write to {} failed; open the dataset again to continue it",
                self.dir.join(INDEX_FILE).display()
            )));
        }
        if episode_index < self.first_free || episode_index >= i64::MAX as u64 || self.written.contains(&episode_index)
        {
            return Err(DatasetError::Invalid(format!(
                "episode index {episode_index} is taken (this writer gives {} and up, once each)",
                self.first_free
            )));
        }
        frames.check_against(&self.info)?;
        if frames.is_empty() {
            return Err(DatasetError::Invalid("an episode needs at least one frame".into()));
        }
        let mut record = EpisodeRecord {
            episode_index,
            plan_index: meta.plan_index,
            seed: meta.seed,
            length: frames.len() as u64,
            outcome: meta.outcome,
            driver: meta.driver.clone(),
            suite: meta.suite.clone(),
            chunk: chunk_name(episode_index),
            checksum: None,
        };
        let bytes = chunk::encode(frames, &record)?;
        let path = self.dir.join(&record.chunk);
        write_renamed(&path, |temp| fs::write(temp, &bytes).map_err(DatasetError::io(temp)))?;
        self.unsynced.push(path);
        record.checksum = Some(checksum(&bytes));

        let mut line = serde_json::to_string(&record).expect("an episode record serialises to JSON");
        line.push('\n');
        let index_path = self.dir.join(INDEX_FILE);
        if let Err(source) = self.index.write_all(line.as_bytes()) {
            self.poisoned = true;
            return Err(DatasetError::Io { path: index_path, source });
        }
        self.in_order &= self.last_line.is_none_or(|last| last < episode_index);
        self.last_line = Some(episode_index);
        self.next_episode = self.next_episode.max(episode_index + 1);
        self.count += 1;
        self.written.insert(episode_index);
        Ok(record)
    }

    /// Makes every staged episode durable: syncs their chunks, the data directory (their
    /// renames) and the index. A no-op when nothing is staged.
    pub fn sync(&mut self) -> Result<(), DatasetError> {
        if self.unsynced.is_empty() {
            return Ok(());
        }
        for path in &self.unsynced {
            File::open(path).and_then(|file| file.sync_all()).map_err(DatasetError::io(path))?;
        }
        sync_dir(&self.dir.join("data"))?;
        let index_path = self.dir.join(INDEX_FILE);
        if let Err(source) = self.index.sync_data() {
            self.poisoned = true;
            return Err(DatasetError::Io { path: index_path, source });
        }
        self.unsynced.clear();
        Ok(())
    }

    /// Closes the writer: when the index lists its episodes out of order (written so, or left
    /// so by a crash), rewrites it in episode order, atomically (temporary file, rename).
    /// Returns the number of episodes in the dataset. Dropping a writer instead leaves the
    /// index as it is, which readers accept.
    pub fn finish(mut self) -> Result<u64, DatasetError> {
        if !self.poisoned {
            self.sync()?;
        }
        if self.poisoned || self.in_order {
            return Ok(self.count);
        }
        let index_path = self.dir.join(INDEX_FILE);
        let text =
            cavenav_core::read_capped_to_string(&index_path, MAX_INDEX_BYTES).map_err(DatasetError::io(&index_path))?;
        let sorted = Index::parse(&text, &index_path)?.sorted_text();
        // The lock stays on the old file until this writer is dropped, just after: a writer that
        // opens the new one meanwhile is one that may go on (see `lock_index`).
        write_atomically(&index_path, |temp| fs::write(temp, &sorted).map_err(DatasetError::io(temp)))?;
        Ok(self.count)
    }
}

/// Opens and locks the index at `path`, making sure the lock is on the file at the path (a
/// finishing writer may have replaced it between the open and the lock).
fn lock_index(path: &Path) -> Result<File, DatasetError> {
    for _ in 0..LOCK_ATTEMPTS {
        let index =
            OpenOptions::new().read(true).append(true).create(true).open(path).map_err(DatasetError::io(path))?;
        index.try_lock().map_err(|e| match e {
            fs::TryLockError::WouldBlock => DatasetError::Locked { path: path.to_path_buf() },
            fs::TryLockError::Error(source) => DatasetError::Io { path: path.to_path_buf(), source },
        })?;
        if cavenav_core::same_file(&index, path) {
            return Ok(index);
        }
    }
    Err(DatasetError::Io { path: path.to_path_buf(), source: std::io::Error::other("the index kept being replaced") })
}

fn too_large(len: u64, max: u64) -> std::io::Error {
    std::io::Error::new(std::io::ErrorKind::InvalidData, format!("the file holds {len} bytes; at most {max} are read"))
}

/// The file's text (at most `max_bytes`), or `None` when it does not exist.
fn read_optional(path: &Path, max_bytes: u64) -> Result<Option<String>, DatasetError> {
    match cavenav_core::read_capped_to_string(path, max_bytes) {
        Ok(text) => Ok(Some(text)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(DatasetError::Io { path: path.to_path_buf(), source }),
    }
}

/// Parses complete index lines (see [`Index::parse`]): the records, in episode order.
pub(crate) fn parse_index(text: &str, path: &Path) -> Result<Vec<EpisodeRecord>, DatasetError> {
    Ok(Index::parse(text, path)?.entries.into_iter().map(|e| e.record).collect())
}

/// Reads the dataset's info and complete index lines, as [`crate::Dataset::open`] does.
pub(crate) fn read_metadata(dir: &Path) -> Result<(DatasetInfo, Vec<EpisodeRecord>), DatasetError> {
    let info_path = dir.join(INFO_FILE);
    let text = cavenav_core::read_capped_to_string(&info_path, MAX_INFO_BYTES).map_err(DatasetError::io(&info_path))?;
    let info = DatasetInfo::from_json(&text, &info_path)?;
    let index_path = dir.join(INDEX_FILE);
    let index = read_optional(&index_path, MAX_INDEX_BYTES)?.unwrap_or_default();
    let complete = index.rfind('\n').map_or(0, |i| i + 1);
    Ok((info, parse_index(&index[..complete], &index_path)?))
}

/// Creates `path` so that it is either absent, its old contents or complete: `write` makes a
/// temporary file in the same directory, which is synced, renamed, and the directory synced.
fn write_atomically(path: &Path, write: impl FnOnce(&Path) -> Result<(), DatasetError>) -> Result<(), DatasetError> {
    let parent = path.parent().unwrap_or(Path::new("."));
    write_renamed(path, |temp| {
        write(temp)?;
        File::open(temp).and_then(|file| file.sync_all()).map_err(DatasetError::io(temp))
    })?;
    sync_dir(parent)
}

/// Creates `path` so that a killed process leaves it absent or complete: `write` makes a
/// temporary file in the same directory, which is renamed into place (nothing is synced).
fn write_renamed(path: &Path, write: impl FnOnce(&Path) -> Result<(), DatasetError>) -> Result<(), DatasetError> {
    let parent = path.parent().unwrap_or(Path::new("."));
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    let temp = parent.join(format!("{TEMP_PREFIX}{name}"));
    write(&temp)?;
    fs::rename(&temp, path).map_err(DatasetError::io(path))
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
    fn episodes_written_out_of_order_are_put_in_order_at_finish() {
        let info = small_info();
        let (ordered, shuffled) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
        let mut writer = DatasetWriter::create_or_append(ordered.path(), &info).unwrap();
        for i in 0..3 {
            writer.write_episode(&meta(i), &frames(&info, i as u8, 2)).unwrap();
        }
        assert_eq!(writer.finish().unwrap(), 3);
        let mut writer = DatasetWriter::create_or_append(shuffled.path(), &info).unwrap();
        for i in [2, 0, 1] {
            writer.write_episode_at(i, &meta(i), &frames(&info, i as u8, 2)).unwrap();
        }
        let lines = index_lines(shuffled.path());
        assert!(lines[0].starts_with(r#"{"episode_index":2,"#), "appended as written: {lines:?}");
        // Readers take it in any order, before the writer finishes.
        let order: Vec<u64> =
            Dataset::open(shuffled.path()).unwrap().episodes().iter().map(|r| r.episode_index).collect();
        assert_eq!(order, [0, 1, 2]);
        let err = writer.write_episode_at(1, &meta(1), &frames(&info, 1, 2)).unwrap_err();
        assert!(err.to_string().contains("index 1 is taken"), "{err}");
        assert_eq!(writer.finish().unwrap(), 3);
        assert_eq!(index_lines(shuffled.path()), index_lines(ordered.path()), "sorted at finish");
        assert!(fs::read_dir(shuffled.path().join("meta")).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .starts_with('.')));
    }

    #[test]
    fn after_a_crash_the_index_has_gaps_and_a_writer_goes_on_after_the_highest() {
        let dir = tempfile::tempdir().unwrap();
        let info = small_info();
        let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        for i in [0, 3, 1] {
            writer.write_episode_at(i, &meta(i), &frames(&info, i as u8, 2)).unwrap();
        }
        drop(writer); // as a crash leaves it: out of order, episode 2 missing
        let dataset = Dataset::open(dir.path()).unwrap();
        let order: Vec<u64> = dataset.episodes().iter().map(|r| r.episode_index).collect();
        assert_eq!(order, [0, 1, 3]);
        assert_eq!(dataset.load_episode(2).unwrap(), frames(&info, 3, 2), "position 2 is episode 3");

        let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        assert_eq!((writer.episodes(), writer.next_index()), (3, 4));
        assert!(writer.write_episode_at(2, &meta(2), &frames(&info, 2, 2)).is_err(), "below the first free index");
        let record = writer.write_episode(&meta(9), &frames(&info, 9, 2)).unwrap();
        assert_eq!(record.chunk, "data/chunk-000004.safetensors");
        writer.finish().unwrap();
        let indices: Vec<u64> = index_lines(dir.path())
            .iter()
            .map(|l| serde_json::from_str::<EpisodeRecord>(l).unwrap().episode_index)
            .collect();
        assert_eq!(indices, [0, 1, 3, 4], "the next writer sorts what the crash left");
    }

    #[test]
    fn a_damaged_chunk_fails_its_checksum_unless_checks_are_off() {
        let dir = tempfile::tempdir().unwrap();
        let info = small_info();
        let mut writer = DatasetWriter::create_or_append(dir.path(), &info).unwrap();
        let record = writer.write_episode(&meta(0), &frames(&info, 5, 3)).unwrap();
        drop(writer);
        let sum = record.checksum.clone().unwrap();
        assert!(sum.starts_with("crc32:") && sum.len() == 14, "{sum}");
        let chunk = dir.path().join(&record.chunk);
        let mut bytes = fs::read(&chunk).unwrap();
        assert_eq!(crate::index::checksum(&bytes), sum);
        // Flip one bit of one camera pixel: the chunk still decodes, only the checksum tells.
        let (header_len, header) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
        let (start, _) = header.info("camera").unwrap().data_offsets;
        bytes[8 + header_len + start + 5] ^= 0x01;
        fs::write(&chunk, &bytes).unwrap();
        let err = Dataset::open(dir.path()).unwrap().load_episode(0).unwrap_err();
        assert!(matches!(err, DatasetError::BadChunk { .. }), "{err}");
        assert!(err.to_string().contains("chunk-000000") && err.to_string().contains("checksum"), "{err}");
        let unchecked = Dataset::open(dir.path()).unwrap().with_checksum_checks(false);
        assert_ne!(unchecked.load_episode(0).unwrap(), frames(&info, 5, 3), "without the check the damage goes unseen");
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
