//! Messages raised between plugins.

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};

/// How an episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// The agent touched the goal.
    Goal,
    /// The agent touched a wall.
    Crash,
    /// The step limit ran out.
    Timeout,
}

/// Raised by the judge when an episode ends; the reset set then starts the environment's next one.
#[derive(Message, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeEnded {
    /// The environment entity.
    #[serde(skip)]
    pub env: Option<Entity>,
    /// The episode index in its plan.
    pub episode: u64,
    /// The episode seed.
    pub seed: u64,
    /// How it ended.
    pub outcome: Outcome,
    /// Ticks taken.
    pub steps: u32,
    /// Distance driven, in cells.
    pub distance: f32,
    /// Whether the agent was alternating left and right when it ended (meaningful on timeouts).
    pub oscillating: bool,
}
