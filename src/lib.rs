#![doc = include_str!("../README.md")]

pub mod assets;
pub mod cli;
pub mod draw;
pub mod plot;
pub mod report;
pub mod sim;
pub mod suites;
pub mod window;

use bevy_app::{PluginGroup, PluginGroupBuilder};

/// The plugins of a headless simulation: the tick, episodes, sensors, drivers, physics, judge.
///
/// Add your own sensor or driver plugins after it; they slot into [`cavenav_core::TickSystems`].
pub struct HeadlessPlugins;

impl PluginGroup for HeadlessPlugins {
    fn build(self) -> PluginGroupBuilder {
        PluginGroupBuilder::start::<Self>()
            .add(cavenav_core::CorePlugin)
            .add(cavenav_world::EpisodesPlugin)
            .add(cavenav_sensors::SensorsPlugin)
            .add(cavenav_drivers::DriversPlugin)
            .add(cavenav_physics::PhysicsPlugin)
            .add(cavenav_judge::JudgePlugin)
    }
}

/// The usual imports for scripting cavenav from Rust.
pub mod prelude {
    pub use crate::sim::{EvalRun, RunSpec};
    pub use crate::suites::{resolve_suite, SUITE_NAMES};
    pub use crate::HeadlessPlugins;
    pub use cavenav_core::prelude::*;
}
