#![doc = include_str!("../README.md")]

mod approach;
mod caves;
mod check;
mod clearance;
mod episodes;
mod error;
mod files;
mod generator;
mod goal;
mod grid;
mod mines;
mod png;
mod rng;
mod test_maps;
mod text;
mod winding;

pub use approach::{start_near_goal, APPROACH_MAX_PATH};
pub use caves::{generate_caves, CavesMap};
pub use check::{check_map, GoalCheck, MapCheck};
pub use clearance::{clearance_grid, reachable_centres, touchable_cells};
pub use episodes::{
    begin_episode, name_hash, spawn_environments, start_episode, start_next_episodes, EpisodePlan, EpisodeSetup,
    EpisodesPlugin, EpisodesSystems, MapSource, Suite,
};
pub use error::{Location, MapFileProblem, WorldError};
pub use files::{load_map, save_map, MapFormat};
pub use generator::Generator;
pub use goal::place_goal;
pub use mines::{
    generate_chambers, generate_drifts, generate_loops, generate_mixed, generate_pillars, generate_pinches,
    generate_ramps, DeadEnd, Layout, MineMap, Passage, Pinch, Ring, Switchback,
};
pub use png::{from_image, load_png, save_png, to_image, FREE_RGB, GOAL_RGB, START_RGB, WALL_RGB};
pub use test_maps::{TestMap, TEST_MAPS};
pub use text::{
    load_text, parse_text, save_text, to_text, to_text_with_notes, MAX_MAP_FILE_BYTES, MAX_MAP_SIDE, TEXT_HEADER,
};
pub use winding::{generate_winding, WindingMap, MAX_ATTEMPTS};

/// The usual imports for making maps.
pub mod prelude {
    pub use crate::{load_map, place_goal, save_map, Generator, WorldError};
}
