//! Settings of the map memory (the paper's proposed SLAM-like map, beyond the paper) and of the
//! exploring expert that plans on it.

use serde::{Deserialize, Serialize};

use crate::SettingsError;

/// The map memory: an occupancy grid per agent, built from what the agent has sensed, at the
/// map's cell size, placed by the agent's own odometry.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MemorySettings {
    /// Side of the grid in cells, centred on the start (32..=1024): the agent knows nothing
    /// of the map's size, so the grid must hold any map it may start in.
    pub extent: u32,
    /// Side of the observation crop, in pixels (8..=128).
    pub crop: u32,
    /// Cells per crop pixel (0.25..=8): 1 shows one cell per pixel, 32 x 32 cells round the
    /// agent with the default crop.
    pub crop_cells: f32,
    /// The camera's depth columns mark the grid too (its red columns always mark the goal).
    pub camera: bool,
    /// Odometry noise: standard deviation of each forward step's length, as a share of it
    /// (0: exact odometry).
    pub step_noise: f32,
    /// Odometry noise: standard deviation of each turn, in degrees (0: exact).
    pub turn_noise_deg: f32,
}

impl Default for MemorySettings {
    fn default() -> Self {
        Self { extent: 256, crop: 32, crop_cells: 1.0, camera: true, step_noise: 0.0, turn_noise_deg: 0.0 }
    }
}

/// The exploring expert (driver `explorer`): frontier exploration on the map memory, then a
/// direct approach to the goal once seen.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExplorerSettings {
    /// Replan at least this often, in ticks, while the memory changes (1..=1000).
    pub replan_every: u32,
    /// A new frontier replaces the one being driven to only when its path is shorter by more
    /// than this many cells (hysteresis against dithering between two frontiers).
    pub switch_cells: f32,
    /// Known floor is a frontier when at least this many of the 5 x 5 cells round it are
    /// unknown (1..=24): the gaps between two LiDAR rays are no frontier.
    pub frontier_unknown: u32,
}

impl Default for ExplorerSettings {
    fn default() -> Self {
        Self { replan_every: 10, switch_cells: 4.0, frontier_unknown: 6 }
    }
}

impl MemorySettings {
    pub(crate) fn validate(&self, explorer: &ExplorerSettings, path: &str) -> Result<(), SettingsError> {
        let bad = |key: &'static str, value: String, why: &'static str| {
            Err(SettingsError::Invalid { path: path.into(), key, value, why })
        };
        if !(32..=1024).contains(&self.extent) {
            return bad("memory.extent", self.extent.to_string(), "must be 32..=1024");
        }
        if !(8..=128).contains(&self.crop) {
            return bad("memory.crop", self.crop.to_string(), "must be 8..=128");
        }
        if !(0.25..=8.0).contains(&self.crop_cells) {
            return bad("memory.crop_cells", self.crop_cells.to_string(), "must be in [0.25, 8]");
        }
        if !(0.0..=1.0).contains(&self.step_noise) {
            return bad("memory.step_noise", self.step_noise.to_string(), "must be in [0, 1]");
        }
        if !(0.0..=45.0).contains(&self.turn_noise_deg) {
            return bad("memory.turn_noise_deg", self.turn_noise_deg.to_string(), "must be in [0, 45]");
        }
        if !(1..=1000).contains(&explorer.replan_every) {
            return bad("explorer.replan_every", explorer.replan_every.to_string(), "must be 1..=1000");
        }
        if !(0.0..=1000.0).contains(&explorer.switch_cells) {
            return bad("explorer.switch_cells", explorer.switch_cells.to_string(), "must be in [0, 1000]");
        }
        if !(1..=24).contains(&explorer.frontier_unknown) {
            return bad("explorer.frontier_unknown", explorer.frontier_unknown.to_string(), "must be 1..=24");
        }
        Ok(())
    }
}
