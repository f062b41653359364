#![doc = include_str!("../README.md")]

pub mod assets;
mod background;
pub mod bench;
pub mod collect;
pub mod draw;
pub mod envs;
mod error;
pub mod eval;
pub mod lofo;
pub mod pipeline;
#[cfg(feature = "plots")]
pub mod plot;
pub mod render;
pub mod report;
mod sensors;
pub mod sim;
pub mod suites;
pub mod train;

pub use bench::{bench, BenchDriver, BenchReport, BenchSpec};
pub use collect::{collect, collect_with, CollectReport, CollectSpec, Teacher, DEFAULT_COLLECT_SEED};
pub use envs::{EnvOptions, EnvState, Envs, EpisodeChoice, FeatureOut, Rewards};
pub use error::{Context, Error, Result};
pub use eval::{evaluate, evaluate_with, DriverChoice, EvalSpec, Reflexes};
pub use lofo::{lofo, LofoReport, LofoSpec};
pub use pipeline::{pipeline, Counts, PipelineReport, PipelineSpec};
pub use render::{render, RenderReport, RenderSpec};
pub use report::{EvalReport, Shard, SuiteReport};
pub use sensors::SensorChoice;
pub use sim::{EvalRun, HeadlessPlugins, RunSpec};
pub use train::{train, train_cached, TrainReport, TrainSpec};

pub use cavenav_core::{Progress, Silent};
pub use cavenav_train::{FrameCache, LrSchedule};

/// Runs `work` on a worker of rayon's global pool (here, when this thread is one already), as
/// the CLI runs its commands: the systems' parallel loops then share the work among the
/// workers directly instead of each being handed in from outside the pool while the caller
/// sleeps (at 256 environments, a step of [`Envs`] took about a sixth longer from outside).
/// For callers outside the pool: Python, other Rust programs.
pub fn on_pool<R: Send>(work: impl FnOnce() -> R + Send) -> R {
    if rayon::current_thread_index().is_some() {
        work()
    } else {
        rayon::scope(|_| work())
    }
}

/// The usual imports for scripting cavenav from Rust.
pub mod prelude {
    pub use crate::suites::{resolve_suite, SUITE_NAMES};
    pub use crate::{
        collect, evaluate, pipeline, train, CollectSpec, DriverChoice, EvalReport, EvalRun, EvalSpec, HeadlessPlugins,
        PipelineSpec, Progress, RunSpec, Silent, TrainSpec,
    };
    pub use cavenav_core::prelude::*;
}
