#![doc = include_str!("../README.md")]

pub mod colliders;
pub mod convert;
mod kinematics;
mod plugin;
mod world;

#[cfg(test)]
#[path = "../examples/support/winding_like.rs"]
mod test_maps;

pub use colliders::{CellRect, ColliderTag};
pub use kinematics::{integrate, wrap_heading};
pub use plugin::{
    PARALLEL_MIN_WORLDS, PhysicsPlugin, step_physics, sync_physics_worlds, write_back_poses,
};
pub use world::{PhysicsError, PhysicsWorld};

/// The usual imports for using the physics plugin.
pub mod prelude {
    pub use crate::{PhysicsError, PhysicsPlugin, PhysicsWorld, integrate};
}
