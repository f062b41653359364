#![doc = include_str!("../README.md")]

pub mod colliders;
pub mod convert;
mod kinematics;
mod plugin;
mod world;

/// Maps for this crate's unit tests: the world's own winding generator.
#[cfg(test)]
mod test_maps {
    /// The paper preset's winding map of `seed`.
    pub fn winding_like_map(seed: u64) -> cavenav_core::CaveMap {
        cavenav_world::Generator::Winding.generate(&cavenav_core::Preset::paper(), seed).expect("a winding map")
    }
}

pub use colliders::{CellRect, ColliderTag};
pub use kinematics::{integrate, wrap_heading};
pub use plugin::{step_physics, sync_physics_worlds, write_back_poses, PhysicsPlugin, PARALLEL_MIN_WORLDS};
pub use world::{PhysicsError, PhysicsWorld};

/// The usual imports for using the physics plugin.
pub mod prelude {
    pub use crate::{integrate, PhysicsError, PhysicsPlugin, PhysicsWorld};
}
