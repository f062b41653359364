//! Everything that can go wrong with a dataset; every error names the file it is about.

use std::path::{Path, PathBuf};

use cavenav_core::FeatureError;

/// A dataset could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    /// A file or directory could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// `meta/info.json` is not valid JSON or lacks a field.
    #[error("{} is not valid dataset metadata: {message}", path.display())]
    BadInfo {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// `meta/info.json` has a schema version this code does not read.
    #[error("{} has schema version {found}; this cavenav reads version {supported}", path.display())]
    SchemaVersion {
        /// The file.
        path: PathBuf,
        /// The version in the file.
        found: u64,
        /// The version this code reads and writes.
        supported: u32,
    },
    /// Appending to a dataset recorded with other features or settings.
    #[error(
        "{} was recorded with other settings: {mismatch}; record into a new directory",
        path.display()
    )]
    Mismatch {
        /// The existing `meta/info.json`.
        path: PathBuf,
        /// The first difference, both values shown.
        mismatch: String,
    },
    /// A complete line of `meta/episodes.jsonl` is malformed.
    #[error("{}, line {line}: {message}", path.display())]
    BadIndexLine {
        /// The index file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// A chunk file is truncated, corrupt or does not match the metadata.
    #[error("{} is not a readable chunk: {problem}", path.display())]
    BadChunk {
        /// The chunk file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// Another writer holds the dataset.
    #[error("{} is being written by another process", path.display())]
    Locked {
        /// The locked index file.
        path: PathBuf,
    },
    /// No episode with this position.
    #[error("{} has {count} episodes; there is no episode {index}", dir.display())]
    NoSuchEpisode {
        /// The dataset directory.
        dir: PathBuf,
        /// The position asked for.
        index: usize,
        /// Episodes in the dataset.
        count: usize,
    },
    /// A dataset description or an episode's frames are inconsistent (a bug in the caller).
    #[error("invalid dataset description: {0}")]
    Invalid(String),
    /// An observation feature is malformed or could not be read.
    #[error(transparent)]
    Feature(#[from] FeatureError),
    /// The recorder's features differ from the App's, or it was used after it finished.
    #[error("recorder: {0}")]
    Recorder(String),
}

impl DatasetError {
    /// Wraps an I/O error with the path it is about.
    pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DatasetError + '_ {
        move |source| DatasetError::Io { path: path.to_path_buf(), source }
    }

    /// A chunk problem.
    pub(crate) fn chunk(path: &Path, problem: impl Into<String>) -> DatasetError {
        DatasetError::BadChunk { path: path.to_path_buf(), problem: problem.into() }
    }
}
