#![doc = include_str!("../README.md")]

mod epoch;
mod error;
mod frames;
mod spool;

pub use epoch::{train_epoch, validate, Batch, EpochMetrics, EpochPlan, LrSchedule, Split};
pub use error::TrainError;
pub use frames::{FrameCache, Frames};
