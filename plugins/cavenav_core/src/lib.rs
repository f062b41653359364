//! Shared vocabulary of cavenav: the components every plugin reads and writes, the system sets
//! that order a tick, the messages raised between plugins, the settings loaded from presets, and
//! the seed streams that make every run reproducible.
//!
//! This crate has few dependencies on purpose: a third-party sensor or driver plugin depends on
//! it (and on `bevy_ecs`/`bevy_app`) and nothing else.

mod components;
mod drivers;
mod features;
mod files;
mod map;
mod memory;
mod messages;
mod mines;
mod plugin;
mod progress;
mod seeds;
mod sensor;
mod settings;

pub use components::*;
pub use drivers::{set_driver, Driver, DriverAppExt, DriverEntry, Drivers, SensorReadback, UnknownDriver};
pub use features::*;
pub use files::{read_capped, read_capped_to_string, same_file};
pub use map::{CaveMap, Cell, MapError};
pub use memory::{ExplorerSettings, MemorySettings};
pub use messages::{EpisodeEnded, Outcome};
pub use plugin::{CorePlugin, SimTick, TickSystems};
pub use progress::{Progress, Silent};
pub use seeds::{derive_seed, episode_rng, SeedStream};
pub use sensor::{
    builtin_overlays, draw_lidar_rays, OverlayCanvas, OverlayFn, SensorAppExt, SensorOverlays, LIDAR_RAY_RGB,
};
pub use settings::*;

/// The usual imports for writing a cavenav plugin.
pub mod prelude {
    pub use crate::{
        Action, Agent, Camera, CaveMap, Cell, Contacts, CorePlugin, Driver, DriverAppExt, Dtype, Environment, Episode,
        EpisodeEnded, FeatureKind, FeatureSpec, FeatureValue, Goal, InEnv, Lidar, ObservationFeatures, Outcome,
        OverlayCanvas, Pose, Preset, SensorAppExt, SimTick, TickSystems,
    };
}
