//! Components carried by the entities of an environment.
//!
//! Each environment is three entities: the environment itself ([`Environment`], [`CaveMap`],
//! [`Episode`]), its agent ([`Agent`], [`Pose`], [`Action`], [`Driver`], [`Lidar`], [`Camera`],
//! [`Contacts`]) and its goal ([`Goal`]). Agent and goal point at their environment with
//! [`InEnv`].

use bevy_ecs::prelude::*;
use glam::{UVec2, Vec2};
use serde::{Deserialize, Serialize};

/// Marks an environment entity: one map, one agent, one goal, one episode at a time.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct Environment {
    /// Position of this environment among those of the App (0..N), fixed for its lifetime.
    pub slot: u32,
}

/// The environment an agent or goal belongs to.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct InEnv(pub Entity);

/// Marks the agent entity of an environment.
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct Agent;

/// Where the goal of an environment is: one cell of its map (the map marks it [`crate::Cell::Goal`]).
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq)]
pub struct Goal {
    /// The goal cell.
    pub cell: UVec2,
}

impl Goal {
    /// The centre of the goal cell, in cells.
    pub fn centre(&self) -> Vec2 {
        self.cell.as_vec2() + Vec2::splat(0.5)
    }
}

/// The agent's pose, in cells and degrees (screen frame, `y` down: heading 0 is `+x`, 90 is `+y`).
#[derive(Component, Clone, Copy, Debug, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Position in cells.
    pub position: Vec2,
    /// Heading in degrees; forward is `(cos h, sin h)`.
    pub heading_deg: f32,
}

impl Pose {
    /// Unit vector pointing forward.
    #[inline]
    pub fn forward(&self) -> Vec2 {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        Vec2::new(c, s)
    }
}

/// The paper's three actions, one per tick. The discriminants are the paper's labels.
#[derive(Component, Clone, Copy, Debug, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[repr(u8)]
pub enum Action {
    /// Move forward one step (0.1 cell in the paper).
    #[default]
    Forward = 0,
    /// Turn left (counter-clockwise on screen) in place.
    Left = 1,
    /// Turn right in place.
    Right = 2,
}

impl Action {
    /// All actions in label order.
    pub const ALL: [Action; 3] = [Action::Forward, Action::Left, Action::Right];

    /// The action with this label (0, 1, 2).
    pub fn from_label(label: u8) -> Option<Action> {
        Self::ALL.get(label as usize).copied()
    }

    /// This action's label (0, 1, 2).
    pub fn label(self) -> u8 {
        self as u8
    }
}

/// The latest LiDAR scan: one range per ray, in cells, index 0 leftmost.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct Lidar {
    /// Distance to the first blocking cell along each ray, capped at the max range.
    pub ranges: Vec<f32>,
    /// Whether each ray's first hit is the goal cell.
    pub hit_goal: Vec<bool>,
}

/// The latest first-person image, row-major `height x width x RGB`, `u8`.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct Camera {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// `height * width * 3` bytes.
    pub pixels: Vec<u8>,
}

impl Camera {
    /// The RGB value at column `x`, row `y`.
    pub fn pixel(&self, x: u32, y: u32) -> [u8; 3] {
        let i = ((y * self.width + x) * 3) as usize;
        [self.pixels[i], self.pixels[i + 1], self.pixels[i + 2]]
    }
}

/// What the agent's body touched in the last physics step (written by the physics plugin).
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Contacts {
    /// The body overlaps a wall.
    pub wall: bool,
    /// The body overlaps the goal cell.
    pub goal: bool,
}

/// Where an environment's episode stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum EpisodeStatus {
    /// No episode assigned (the plan is exhausted).
    #[default]
    Idle,
    /// Ticking.
    Running,
    /// Ended this tick; the reset set assigns the next episode.
    Ended,
}

/// The episode an environment is running and its running tallies.
#[derive(Component, Clone, Debug, Default, PartialEq)]
pub struct Episode {
    /// Index of the episode in its plan (0-based), the key of every per-episode result.
    pub index: u64,
    /// The episode seed every stream of this episode derives from.
    pub seed: u64,
    /// Ticks taken so far.
    pub steps: u32,
    /// Step limit of this episode.
    pub max_steps: u32,
    /// Distance driven so far, in cells.
    pub distance: f32,
    /// Status of the episode.
    pub status: EpisodeStatus,
    /// The last actions applied, newest last (kept short: for oscillation detection).
    pub recent_actions: Vec<Action>,
}
