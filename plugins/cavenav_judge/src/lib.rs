//! The episode judge: decides when an episode ends and how, and keeps the tallies that
//! Monte-Carlo reports are built from.
//!
//! - [`JudgePlugin`] adds `judge_episodes` to [`cavenav_core::TickSystems::Judge`].
//! - [`EpisodeLog`] collects every [`cavenav_core::EpisodeEnded`] for headless runners.
//! - [`stats`] holds the Wilson interval and the per-suite summary used by reports.

mod judge;
pub mod stats;

pub use judge::{is_oscillating, judge_episodes, EpisodeLog, JudgePlugin};
pub use stats::{wilson_interval, SuiteSummary};
