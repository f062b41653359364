//! Settings: serde structs loaded from a TOML preset (`assets/presets/*.toml`) and inserted as
//! resources. Every field has the `paper` value as its default, so `Preset::default()` is the
//! authors' simulator.
//!
//! Units: lengths in cells (the authors' 10 px), angles in degrees.

use bevy_ecs::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

pub use crate::mines::*;

/// Largest preset file read, in bytes (a preset is a few kB of TOML).
pub const MAX_PRESET_BYTES: u64 = 1 << 20;
/// Largest map width or height a preset may ask for, in cells (also the map files' limit).
pub const MAX_WORLD_SIDE: u32 = 4096;
/// Largest step limit of an episode (`episode.max_steps`, `caves.max_steps`): 50 times the
/// paper's 2000, over 80 minutes at 20 Hz. A recorded episode keeps every frame in memory.
pub const MAX_EPISODE_STEPS: u32 = 100_000;
/// Largest `episode.oscillation_window` (the judge keeps that many recent actions).
pub const MAX_OSCILLATION_WINDOW: u32 = 1000;
/// Largest `caves.smoothing` (passes over the whole map).
pub const MAX_SMOOTHING_PASSES: u32 = 64;
/// Largest width or radius, in cells, that a generator carves or clears around one cell
/// (`winding.half_width`, `caves.tunnel_width`, `caves.start_clearance`): its cost grows with the
/// square of it, for every carved cell.
pub const MAX_CARVE_CELLS: u32 = 32;

/// A preset could not be read or makes no sense.
#[derive(Debug, thiserror::Error)]
pub enum SettingsError {
    /// The file could not be read.
    #[error("cannot read preset {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// The TOML is malformed or has an unknown key or a wrong type.
    #[error("preset {path} is not valid: {message}")]
    Parse {
        /// The file.
        path: String,
        /// What the TOML parser said (names the key).
        message: String,
    },
    /// A value is out of its range.
    #[error("preset {path}: `{key}` = {value} is impossible: {why}")]
    Invalid {
        /// The file.
        path: String,
        /// The dotted key.
        key: &'static str,
        /// The value, printed.
        value: String,
        /// The allowed range.
        why: &'static str,
    },
}

/// The whole set of settings of a run: the contents of one preset file.
#[derive(Resource, Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Preset {
    /// Name of the preset (for reports and dataset metadata).
    pub name: String,
    /// Map size and generators.
    pub world: WorldSettings,
    /// The paper's "winding" generator.
    pub winding: WindingSettings,
    /// The cellular-automata cave generator.
    pub caves: CavesSettings,
    /// Room-and-pillar panels (a mine family, beyond the paper).
    pub pillars: PillarsSettings,
    /// Drifts with dead-end side branches (a mine family).
    pub drifts: DriftsSettings,
    /// Drifts round pillar blocks (a mine family).
    pub loops: LoopsSettings,
    /// Chambers joined by narrow passages (a mine family).
    pub chambers: ChambersSettings,
    /// Ramps with switchbacks (a mine family).
    pub ramps: RampsSettings,
    /// Drifts with pinch points (a mine family).
    pub pinches: PinchesSettings,
    /// All the mine families in one map.
    pub mixed: MixedSettings,
    /// The hand-drawn suite.
    pub handdrawn: HanddrawnSettings,
    /// Agent kinematics and body.
    pub agent: AgentSettings,
    /// The LiDAR.
    pub lidar: LidarSettings,
    /// The camera.
    pub camera: CameraSettings,
    /// Episode limits and judging.
    pub episode: EpisodeSettings,
    /// The scripted expert.
    pub expert: ExpertSettings,
    /// Which ray caster renders the sensors.
    pub sensors: SensorSettings,
    /// The map memory (beyond the paper: its proposed future work).
    pub memory: crate::MemorySettings,
    /// The exploring expert, which plans on the map memory.
    pub explorer: crate::ExplorerSettings,
}

/// Which ray caster renders the LiDAR and camera (`--sensors cpu|gpu|auto`). Both give
/// bit-identical readings.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum SensorChoice {
    /// The exact CPU ray caster.
    #[default]
    Cpu,
    /// The wgpu compute caster; without a usable GPU, an error.
    Gpu,
    /// A hardware GPU with compute shaders when there is one, else the CPU (logged). A software
    /// adapter (llvmpipe) is not taken: the CPU caster is faster than it.
    Auto,
}

impl SensorChoice {
    /// Lowercase name, as on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SensorChoice::Cpu => "cpu",
            SensorChoice::Gpu => "gpu",
            SensorChoice::Auto => "auto",
        }
    }
}

impl std::str::FromStr for SensorChoice {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "cpu" => Ok(SensorChoice::Cpu),
            "gpu" => Ok(SensorChoice::Gpu),
            "auto" => Ok(SensorChoice::Auto),
            other => Err(format!("unknown sensor backend `{other}`: expected cpu, gpu or auto")),
        }
    }
}

/// Sensor rendering settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSettings {
    /// The backend (`--sensors` on the command line overrides it).
    pub backend: SensorChoice,
}

/// Map size shared by the generators.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WorldSettings {
    /// Columns (the authors: 80; 16..=[`MAX_WORLD_SIDE`]).
    pub width: u32,
    /// Rows (the authors: 60; 16..=[`MAX_WORLD_SIDE`]).
    pub height: u32,
}

impl Default for WorldSettings {
    fn default() -> Self {
        Self { width: 80, height: 60 }
    }
}

/// The authors' "winding" generator: a self-avoiding walk on a lattice, widened.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindingSettings {
    /// Distance between walk nodes, in cells (the authors: 11; 9..=20 allowed).
    pub hallway_length: u32,
    /// Every carved cell clears a square of this half-width (the authors: 4, so corridors 9 wide;
    /// 1..=[`MAX_CARVE_CELLS`]).
    pub half_width: u32,
    /// Nodes stay within `[margin, width - margin) x [margin, height - margin)` (the authors: 5).
    pub margin: u32,
}

impl Default for WindingSettings {
    fn default() -> Self {
        Self { hallway_length: 11, half_width: 4, margin: 5 }
    }
}

/// Cellular-automata caves joined into one connected space (beyond the paper).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CavesSettings {
    /// Probability that a cell starts as wall.
    pub fill: f32,
    /// Smoothing passes of the 4-5 rule (at most [`MAX_SMOOTHING_PASSES`]).
    pub smoothing: u32,
    /// Width of the tunnels that join separate regions, in cells (1..=[`MAX_CARVE_CELLS`]).
    pub tunnel_width: u32,
    /// Free regions smaller than this many cells are filled in (at most the map's cells).
    pub min_region: u32,
    /// Cells of clearance walls keep from the agent's start (at most [`MAX_CARVE_CELLS`]).
    pub start_clearance: u32,
    /// Step limit of an episode on a cave map (an explorer must search, so more than winding;
    /// 1..=[`MAX_EPISODE_STEPS`]).
    pub max_steps: u32,
    /// How the scripted expert explores caves (overrides `expert.explore` on this suite).
    pub expert_explore: Explore,
}

impl Default for CavesSettings {
    fn default() -> Self {
        Self {
            fill: 0.55,
            smoothing: 5,
            tunnel_width: 5,
            min_region: 60,
            start_clearance: 2,
            max_steps: 6000,
            expert_explore: Explore::WallFollow,
        }
    }
}

/// Agent kinematics and body.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AgentSettings {
    /// Distance of one forward step, in cells (the authors: 1 px = 0.1 cell).
    pub forward_step: f32,
    /// Turn per left/right step, in degrees (the authors: 5).
    pub turn_step_deg: f32,
    /// Radius of the body, in cells (the authors' probe circle: 10 px = 1 cell).
    pub radius: f32,
}

impl Default for AgentSettings {
    fn default() -> Self {
        Self { forward_step: 0.1, turn_step_deg: 5.0, radius: 1.0 }
    }
}

/// The LiDAR: a fan of rays in the agent's plane.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarSettings {
    /// Number of rays (the authors: 20; 1..=1024).
    pub rays: u32,
    /// Angle from the leftmost to the rightmost ray, in degrees (the authors: 180).
    pub fov_deg: f32,
    /// Max range in cells; a ray with no hit reads this (the authors: 12.4).
    pub max_range: f32,
    /// The network sees `range / normaliser` (the authors: 13.3, i.e. 133 px).
    pub normaliser: f32,
}

impl Default for LidarSettings {
    fn default() -> Self {
        Self { rays: 20, fov_deg: 180.0, max_range: 12.4, normaliser: 13.3 }
    }
}

/// The ray-cast first-person camera. The authors' integer conventions are not options: the shade
/// and the background truncate toward zero, a ray that hits nothing draws a black slice at the
/// max range, and slice heights round half to even, in `f64` on these values as the decimals
/// written (12.4, not the nearest `f32`); `cavenav_sensors`' camera module has the exact image.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSettings {
    /// Image width: one ray per column (the authors: 64; 1..=1024).
    pub width: u32,
    /// Image height (the authors: 64; 2..=1024).
    pub height: u32,
    /// Horizontal field of view in degrees (the authors: 120).
    pub fov_deg: f32,
    /// Max range of the camera rays, in cells (the authors: 12.4). A slice's grey is
    /// `trunc(255 - 255 * d / max_range)`; a ray that hits nothing is a black slice at this
    /// distance.
    pub max_range: f32,
    /// Wall slice height in rows is `wall_scale / perpendicular distance in cells`, rounded half
    /// to even to an even number of rows (the authors: 868 / distance in px, so 86.8).
    pub wall_scale: f32,
    /// Grey value of the background at the top and bottom rows (the authors: 100), falling
    /// linearly, truncated toward zero.
    pub background_edge: f32,
    /// Rows over which the background fades to black (the authors: 28).
    pub background_rows: u32,
}

impl Default for CameraSettings {
    fn default() -> Self {
        Self {
            width: 64,
            height: 64,
            fov_deg: 120.0,
            max_range: 12.4,
            wall_scale: 86.8,
            background_edge: 100.0,
            background_rows: 28,
        }
    }
}

/// Episode limits and judging.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EpisodeSettings {
    /// Step limit on winding and fixed maps (the authors: 2000; 1..=[`MAX_EPISODE_STEPS`]).
    pub max_steps: u32,
    /// A timeout counts as oscillating when the last this-many actions alternate left/right
    /// (2..=[`MAX_OSCILLATION_WINDOW`]).
    pub oscillation_window: u32,
    /// Simulation rate of interactive sessions, ticks per second (the authors: 20).
    pub tick_hz: f32,
}

impl Default for EpisodeSettings {
    fn default() -> Self {
        Self { max_steps: 2000, oscillation_window: 8, tick_hz: 20.0 }
    }
}

/// Which wall the expert keeps beside it while exploring.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WallSide {
    /// Keep the wall on the left.
    Left,
    /// Keep the wall on the right.
    Right,
}

/// How the scripted expert explores when the goal is not in view.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Explore {
    /// Head for the farthest open space (which opening: [`ExpertSettings::opening`]): efficient
    /// in corridors.
    Farthest,
    /// Follow the wall on the followed side: systematic in caves with branches and dead ends.
    WallFollow,
}

/// Which opening the expert heads for while exploring with [`Explore::Farthest`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Opening {
    /// The opening nearest the heading (ties go to the followed side). The heading is the
    /// expert's memory: once it turns toward an opening it keeps to it.
    Ahead,
    /// The opening nearest the followed side (a wall follower's rule at every fork). Two
    /// openings of about the same reach take turns from tick to tick.
    Side,
}

/// Tuning of the scripted expert (cells and degrees).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExpertSettings {
    /// The wall to follow.
    pub side: WallSide,
    /// How to explore while the goal is out of sight.
    pub explore: Explore,
    /// Wall following: clearance kept from walls, beyond the body radius.
    pub wall_margin: f32,
    /// Wall following: how far along a direction the body must fit for it to count as open.
    pub wall_lookahead: f32,
    /// Wall following: a wall within this distance of the inflated body counts as "beside".
    pub wall_search: f32,
    /// Wall following: aim this far inside the open direction nearest the followed side (no
    /// further than the middle of its run of open directions), degrees. 0: graze the margin.
    pub wall_inset_deg: f32,
    /// Clearance kept from walls while exploring, added to the body radius.
    pub explore_margin: f32,
    /// How far ahead directions are compared (the look-ahead), cells.
    pub open_length: f32,
    /// Which opening to head for, among the runs of directions that reach nearly as far as any.
    pub opening: Opening,
    /// A direction is a candidate when it reaches at least this fraction of the best one.
    pub open_fraction: f32,
    /// A direction reaches only as far as its neighbours this many candidates to each side do,
    /// so a sliver between two sampled wall points is not an opening (0: off).
    pub open_erosion: u32,
    /// An opening whose edge lies beside an obstacle nearer than this share of the best reach
    /// is a bend round a corner: the expert aims near that edge (0: never).
    pub corner_fraction: f32,
    /// Where the expert aims in a bend round a corner: 0 at the edge beside the corner, 1 at the
    /// opening's middle.
    pub corner_aim: f32,
    /// When no direction reaches this far, the expert is boxed in and turns in place.
    pub dead_end_length: f32,
    /// Clearance kept on the way to a goal, added to the body radius.
    pub goal_margin: f32,
    /// Heading for a seen goal, the expert goes straight on while the goal would pass within
    /// this share of the body's radius of its centre.
    pub goal_miss: f32,
    /// Going round toward a seen goal, straight ahead is kept while it is open and no open
    /// direction is this much nearer the goal's bearing, degrees.
    pub around_keep_deg: f32,
    /// An open direction at least this far to the followed side is a branch to take, degrees.
    pub branch_angle_deg: f32,
    /// While exploring, a direction this close to straight ahead means "go straight", degrees.
    pub explore_deadband_deg: f32,
    /// Candidate directions are this far apart.
    pub candidate_step_deg: f32,
    /// Candidates span this far to each side of the heading.
    pub candidate_span_deg: f32,
}

impl Default for ExpertSettings {
    fn default() -> Self {
        Self {
            side: WallSide::Right,
            explore: Explore::Farthest,
            wall_margin: 0.3,
            wall_lookahead: 1.75,
            wall_search: 2.5,
            wall_inset_deg: 30.0,
            explore_margin: 0.35,
            open_length: 14.0,
            opening: Opening::Ahead,
            open_fraction: 0.85,
            open_erosion: 1,
            corner_fraction: 0.6,
            corner_aim: 0.25,
            dead_end_length: 1.0,
            explore_deadband_deg: 7.5,
            branch_angle_deg: 45.0,
            goal_margin: 0.8,
            goal_miss: 1.0,
            around_keep_deg: 15.0,
            candidate_step_deg: 5.0,
            candidate_span_deg: 90.0,
        }
    }
}

impl Preset {
    /// The authors' simulator.
    pub fn paper() -> Self {
        Self { name: "paper".into(), ..Self::default() }
    }

    /// Parses a preset from TOML text; `path` names the source in errors.
    pub fn from_toml(text: &str, path: &str) -> Result<Self, SettingsError> {
        let preset: Preset =
            toml::from_str(text).map_err(|e| SettingsError::Parse { path: path.into(), message: e.to_string() })?;
        preset.validate(path)?;
        Ok(preset)
    }

    /// Reads and checks a preset file.
    pub fn load(path: &Path) -> Result<Self, SettingsError> {
        let shown = path.display().to_string();
        let text = crate::read_capped_to_string(path, MAX_PRESET_BYTES)
            .map_err(|source| SettingsError::Io { path: shown.clone(), source })?;
        let mut preset = Self::from_toml(&text, &shown)?;
        if preset.name.is_empty() {
            preset.name = path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
        }
        Ok(preset)
    }

    /// Checks every value against its range. Every count and size has an upper bound (the
    /// `MAX_*` constants of this module; 1024 LiDAR rays, camera columns and rows), so no preset
    /// makes a run allocate without bound or loop for ever; the error names the key.
    pub fn validate(&self, path: &str) -> Result<(), SettingsError> {
        let bad = |key: &'static str, value: String, why: &'static str| {
            Err(SettingsError::Invalid { path: path.into(), key, value, why })
        };
        let w = &self.world;
        if !(16..=MAX_WORLD_SIDE).contains(&w.width) {
            return bad("world.width", w.width.to_string(), "must be 16..=4096");
        }
        if !(16..=MAX_WORLD_SIDE).contains(&w.height) {
            return bad("world.height", w.height.to_string(), "must be 16..=4096");
        }
        let wi = &self.winding;
        if !(3..=64).contains(&wi.hallway_length) {
            return bad("winding.hallway_length", wi.hallway_length.to_string(), "must be 3..=64");
        }
        if !(1..=MAX_CARVE_CELLS).contains(&wi.half_width) {
            return bad("winding.half_width", wi.half_width.to_string(), "must be 1..=32");
        }
        if wi.margin <= wi.half_width || u64::from(wi.margin) * 2 + 1 >= u64::from(w.width.min(w.height)) {
            return bad(
                "winding.margin",
                wi.margin.to_string(),
                "must exceed half_width and leave room inside the map",
            );
        }
        let c = &self.caves;
        if !(0.0..1.0).contains(&c.fill) {
            return bad("caves.fill", c.fill.to_string(), "must be in [0, 1)");
        }
        if c.smoothing > MAX_SMOOTHING_PASSES {
            return bad("caves.smoothing", c.smoothing.to_string(), "must be 0..=64");
        }
        if !(1..=MAX_CARVE_CELLS).contains(&c.tunnel_width) {
            return bad("caves.tunnel_width", c.tunnel_width.to_string(), "must be 1..=32");
        }
        if u64::from(c.min_region) > u64::from(w.width) * u64::from(w.height) {
            return bad("caves.min_region", c.min_region.to_string(), "must be at most width x height");
        }
        if c.start_clearance > MAX_CARVE_CELLS {
            return bad("caves.start_clearance", c.start_clearance.to_string(), "must be 0..=32");
        }
        if !(1..=MAX_EPISODE_STEPS).contains(&c.max_steps) {
            return bad("caves.max_steps", c.max_steps.to_string(), "must be 1..=100000");
        }
        crate::mines::MineSections {
            pillars: &self.pillars,
            drifts: &self.drifts,
            loops: &self.loops,
            chambers: &self.chambers,
            ramps: &self.ramps,
            pinches: &self.pinches,
            mixed: &self.mixed,
            handdrawn: &self.handdrawn,
        }
        .validate(path)?;
        self.memory.validate(&self.explorer, path)?;
        let a = &self.agent;
        if !(a.forward_step > 0.0 && a.forward_step < 1.0) {
            return bad("agent.forward_step", a.forward_step.to_string(), "must be in (0, 1) cells");
        }
        if !(a.turn_step_deg > 0.0 && a.turn_step_deg <= 90.0) {
            return bad("agent.turn_step_deg", a.turn_step_deg.to_string(), "must be in (0, 90]");
        }
        if !(a.radius > 0.0 && a.radius < 8.0) {
            return bad("agent.radius", a.radius.to_string(), "must be in (0, 8) cells");
        }
        let l = &self.lidar;
        if !(1..=1024).contains(&l.rays) {
            return bad("lidar.rays", l.rays.to_string(), "must be 1..=1024");
        }
        if !(l.fov_deg >= 0.0 && l.fov_deg <= 360.0) {
            return bad("lidar.fov_deg", l.fov_deg.to_string(), "must be in [0, 360]");
        }
        if !(l.max_range > 0.0 && l.max_range.is_finite()) {
            return bad("lidar.max_range", l.max_range.to_string(), "must be positive");
        }
        if !(l.normaliser > 0.0 && l.normaliser.is_finite()) {
            return bad("lidar.normaliser", l.normaliser.to_string(), "must be positive");
        }
        let cam = &self.camera;
        if !(1..=1024).contains(&cam.width) || !(2..=1024).contains(&cam.height) {
            return bad(
                "camera.width",
                format!("{}x{}", cam.width, cam.height),
                "image must be 1..=1024 wide and 2..=1024 high",
            );
        }
        if !(cam.fov_deg > 0.0 && cam.fov_deg < 180.0) {
            return bad("camera.fov_deg", cam.fov_deg.to_string(), "must be in (0, 180)");
        }
        if !(cam.max_range > 0.0 && cam.max_range.is_finite()) {
            return bad("camera.max_range", cam.max_range.to_string(), "must be positive");
        }
        if !(cam.wall_scale > 0.0 && cam.wall_scale.is_finite()) {
            return bad("camera.wall_scale", cam.wall_scale.to_string(), "must be positive");
        }
        if !(0.0..=255.0).contains(&cam.background_edge) {
            return bad("camera.background_edge", cam.background_edge.to_string(), "must be 0..=255");
        }
        if cam.background_rows == 0 || cam.background_rows > cam.height / 2 {
            return bad("camera.background_rows", cam.background_rows.to_string(), "must be 1..=height/2");
        }
        let e = &self.episode;
        if !(1..=MAX_EPISODE_STEPS).contains(&e.max_steps) {
            return bad("episode.max_steps", e.max_steps.to_string(), "must be 1..=100000");
        }
        if !(2..=MAX_OSCILLATION_WINDOW).contains(&e.oscillation_window) {
            return bad("episode.oscillation_window", e.oscillation_window.to_string(), "must be 2..=1000");
        }
        if !(e.tick_hz > 0.0 && e.tick_hz <= 1000.0) {
            return bad("episode.tick_hz", e.tick_hz.to_string(), "must be in (0, 1000]");
        }
        let x = &self.expert;
        for (key, v) in [
            ("expert.wall_margin", x.wall_margin),
            ("expert.wall_lookahead", x.wall_lookahead),
            ("expert.wall_search", x.wall_search),
            ("expert.explore_margin", x.explore_margin),
            ("expert.goal_margin", x.goal_margin),
        ] {
            if !(0.0..=10.0).contains(&v) {
                return bad(key, v.to_string(), "must be in [0, 10] cells");
            }
        }
        if !(x.open_length > 0.0 && x.open_length <= 100.0) {
            return bad("expert.open_length", x.open_length.to_string(), "must be in (0, 100] cells");
        }
        if !(x.open_fraction > 0.0 && x.open_fraction <= 1.0) {
            return bad("expert.open_fraction", x.open_fraction.to_string(), "must be in (0, 1]");
        }
        if x.open_erosion > 8 {
            return bad("expert.open_erosion", x.open_erosion.to_string(), "must be in [0, 8] candidates");
        }
        if !(0.0..=2.0).contains(&x.goal_miss) {
            return bad("expert.goal_miss", x.goal_miss.to_string(), "must be in [0, 2] radii");
        }
        if !(0.0..=180.0).contains(&x.around_keep_deg) {
            return bad("expert.around_keep_deg", x.around_keep_deg.to_string(), "must be in [0, 180] degrees");
        }
        if !(0.0..=1.0).contains(&x.corner_fraction) {
            return bad("expert.corner_fraction", x.corner_fraction.to_string(), "must be in [0, 1]");
        }
        if !(0.0..=1.0).contains(&x.corner_aim) {
            return bad("expert.corner_aim", x.corner_aim.to_string(), "must be in [0, 1]");
        }
        if !(x.dead_end_length >= 0.0 && x.dead_end_length < x.open_length) {
            return bad("expert.dead_end_length", x.dead_end_length.to_string(), "must be in [0, open_length)");
        }
        if !(0.0..=90.0).contains(&x.wall_inset_deg) {
            return bad("expert.wall_inset_deg", x.wall_inset_deg.to_string(), "must be in [0, 90] degrees");
        }
        if !(0.0..=90.0).contains(&x.branch_angle_deg) {
            return bad("expert.branch_angle_deg", x.branch_angle_deg.to_string(), "must be in [0, 90]");
        }
        if !(0.0..=45.0).contains(&x.explore_deadband_deg) {
            return bad("expert.explore_deadband_deg", x.explore_deadband_deg.to_string(), "must be in [0, 45]");
        }
        if !(x.candidate_step_deg >= 0.5 && x.candidate_step_deg <= 45.0) {
            return bad("expert.candidate_step_deg", x.candidate_step_deg.to_string(), "must be in [0.5, 45]");
        }
        if !(0.0..=180.0).contains(&x.candidate_span_deg) {
            return bad("expert.candidate_span_deg", x.candidate_span_deg.to_string(), "must be in [0, 180]");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_is_valid_paper() {
        Preset::paper().validate("paper").unwrap();
        assert_eq!(Preset::default().lidar.rays, 20);
    }

    #[test]
    fn unknown_key_is_named() {
        let err = Preset::from_toml("[lidar]\nrays = 20\nbogus = 1\n", "x.toml").unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("x.toml") && msg.contains("bogus"), "{msg}");
    }

    #[test]
    fn counts_and_sizes_are_bounded() {
        for (toml, key) in [
            ("[world]\nwidth = 100000\n", "world.width"),
            ("[winding]\nhalf_width = 1000\nmargin = 1001\n", "winding.half_width"),
            ("[winding]\nmargin = 2147483648\n", "winding.margin"),
            ("[caves]\nsmoothing = 4000000000\n", "caves.smoothing"),
            ("[caves]\ntunnel_width = 100000\n", "caves.tunnel_width"),
            ("[caves]\nstart_clearance = 4000000000\n", "caves.start_clearance"),
            ("[caves]\nmin_region = 4000000000\n", "caves.min_region"),
            ("[caves]\nmax_steps = 4000000000\n", "caves.max_steps"),
            ("[episode]\nmax_steps = 100001\n", "episode.max_steps"),
            ("[episode]\noscillation_window = 4000000000\n", "episode.oscillation_window"),
            ("[lidar]\nrays = 4000000000\n", "lidar.rays"),
            ("[camera]\nwidth = 4000000000\n", "camera.width"),
        ] {
            let err = Preset::from_toml(toml, "big.toml").unwrap_err().to_string();
            assert!(err.contains("big.toml") && err.contains(key), "{toml}: {err}");
        }
        let limits = format!("[episode]\nmax_steps = {MAX_EPISODE_STEPS}\n[caves]\nmax_steps = {MAX_EPISODE_STEPS}\n");
        Preset::from_toml(&limits, "ok.toml").expect("the limits themselves are allowed");
    }

    #[test]
    fn a_huge_preset_file_is_refused_before_it_is_read() {
        let dir = std::env::temp_dir().join(format!("cavenav-core-preset-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("huge.toml");
        let file = std::fs::File::create(&path).unwrap();
        file.set_len(MAX_PRESET_BYTES + 1).unwrap();
        let err = Preset::load(&path).unwrap_err().to_string();
        assert!(err.contains("huge.toml") && err.contains("at most"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn impossible_value_is_named() {
        let err = Preset::from_toml("[lidar]\nmax_range = -1.0\n", "x.toml").unwrap_err();
        assert!(err.to_string().contains("lidar.max_range"), "{err}");
    }
}
