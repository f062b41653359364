//! What can stop training.

use cavenav_policy::PolicyError;

/// Why frames cannot be loaded or an epoch cannot run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Every episode of the data was skipped.
    #[error("{datasets} has no readable frame ({skipped} episodes skipped)")]
    NoFrames {
        /// The dataset folders, comma-separated.
        datasets: String,
        /// Episodes skipped as unreadable.
        skipped: usize,
    },
    /// The frames do not fit in memory.
    #[error("the data have {frames} frames: holding them takes {gigabytes:.1} GB of memory, which is not available")]
    OutOfMemory {
        /// Frames to hold.
        frames: u64,
        /// Memory they take.
        gigabytes: f64,
    },
    /// The temporary file that holds the frames' images failed.
    #[error("the training frames' temporary file in {dir}: cannot {what}: {source}")]
    Spool {
        /// Its folder.
        dir: String,
        /// What failed.
        what: String,
        /// The system's error.
        source: std::io::Error,
    },
    /// A frame without an action label.
    #[error("{chunk}: frame {frame} has no label")]
    NoLabel {
        /// The chunk file.
        chunk: String,
        /// The frame index.
        frame: i64,
    },
    /// A step's loss was NaN or infinite, at this step of the epoch (1-based).
    #[error("step {step} gave the non-finite loss {loss}")]
    NonFiniteLoss {
        /// The step.
        step: usize,
        /// The loss.
        loss: f32,
    },
    /// A weight became NaN or infinite during the epoch.
    #[error("parameter `{name}` became non-finite")]
    NonFiniteParameter {
        /// The parameter's name.
        name: String,
    },
    /// The network refused the inputs, or its arithmetic failed.
    #[error(transparent)]
    Policy(#[from] PolicyError),
}
