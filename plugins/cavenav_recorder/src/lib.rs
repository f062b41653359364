#![doc = include_str!("../README.md")]

mod chunk;
mod error;
mod frames;
mod index;
mod info;
mod reader;
mod recorder;
mod sink;
#[cfg(test)]
mod test_support;
mod writer;

pub use error::DatasetError;
pub use frames::{EpisodeFrames, FeatureColumn};
pub use info::{
    chunk_name, DatasetInfo, EpisodeRecord, ACTION, EPISODE_INDEX, EXPERT_ACTION, FRAME_INDEX, RESERVED_NAMES,
    SCHEMA_VERSION,
};
pub use reader::{Dataset, Sample, Samples};
pub use recorder::{
    hand_over_ended_episodes, record_observations, Recorder, RecorderPlugin, RecorderSummary, RecorderSystems,
    Recording,
};
pub use writer::{DatasetWriter, EpisodeMeta};

/// The usual imports for recording and reading datasets.
pub mod prelude {
    pub use crate::{Dataset, DatasetInfo, DatasetWriter, Recorder, RecorderPlugin, Recording};
}
