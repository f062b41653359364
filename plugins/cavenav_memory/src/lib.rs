#![doc = include_str!("../README.md")]

mod explorer;
mod grid;
mod teacher;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    derive_seed, Agent, Camera, CorePlugin, Dtype, Episode, EpisodeStatus, FeatureKind, FeatureSpec, FeatureValue,
    InEnv, Lidar, MemorySettings, OverlayCanvas, Pose, Preset, SeedStream, SensorAppExt, SensorReadback, SimTick,
    TickSystems,
};
use glam::Vec2;
use rayon::prelude::*;

pub use explorer::{
    decide_explorer, explorer_action, frontiers, Explorer, ExplorerDriven, ExplorerPlugin, ExplorerSystems, Target,
    EXPLORER,
};
pub use grid::{Known, OccupancyGrid};
pub use teacher::{label_explorer, ExplorerLabelSystems, ExplorerLabelsPlugin, ExplorerTeacher};

/// Name of the memory's observation feature.
pub const FEATURE: &str = "memory";
/// Channels of the crop: wall, free, visited, goal.
pub const CHANNELS: usize = 4;
/// Colour of the overlay's known walls.
pub const OVERLAY_RGB: [u8; 3] = [40, 160, 220];

/// An agent's map memory: the occupancy grid of what it has sensed, where its odometry puts it,
/// and its egocentric crop (the observation feature `memory`). It reads both sensors of its
/// agent, which it declares ([`SensorReadback::BOTH`], required with it), whoever drives.
#[derive(Component, Clone, Debug, Default)]
#[require(SensorReadback = SensorReadback::BOTH)]
pub struct MapMemory {
    /// The grid; `None` until the agent's first running tick.
    pub grid: Option<OccupancyGrid>,
    /// Where the agent's odometry puts it, in the grid's frame.
    pub pose: Pose,
    /// The crop, `crop x crop x 4` bytes (see [`OccupancyGrid::crop`]).
    pub crop: Vec<u8>,
    /// The true pose at the last update: what the odometry measures motion from.
    last: Pose,
    /// The episode (index, seed) the grid belongs to.
    episode: Option<(u64, u64)>,
}

/// The system set of [`MemoryPlugin`], inside [`TickSystems::Remember`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct MemorySystems;

/// Adds the map memory (adding [`CorePlugin`] first if it is not there yet).
///
/// - Components: every [`Agent`] requires a [`MapMemory`].
/// - Systems, in [`SimTick`], in [`MemorySystems`] (inside [`TickSystems::Remember`], after
///   every sensor): [`remember`].
/// - Observation feature `memory`: `u8 [crop, crop, 4]`, an image (normaliser 255): the
///   egocentric crop, so datasets record it and a model config may read it.
/// - Overlay `memory`: the known walls, and the goal where the memory puts it.
#[derive(Clone, Debug, Default)]
pub struct MemoryPlugin;

impl MemoryPlugin {
    /// The memory's feature description under `settings`.
    pub fn feature_spec(settings: &MemorySettings) -> FeatureSpec {
        let side = settings.crop as usize;
        FeatureSpec::new(FEATURE, vec![side, side, CHANNELS], Dtype::U8, FeatureKind::Image, 255.0)
    }
}

impl Plugin for MemoryPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<CorePlugin>() {
            app.add_plugins(CorePlugin);
        }
        app.register_required_components::<Agent, MapMemory>();
        app.configure_sets(SimTick, MemorySystems.in_set(TickSystems::Remember));
        app.add_systems(SimTick, remember.in_set(MemorySystems));
        let settings = app.world().resource::<Preset>().memory.clone();
        let feature = app.add_observation_feature(Self::feature_spec(&settings), |agent| {
            agent.get::<MapMemory>().filter(|m| !m.crop.is_empty()).map(|m| FeatureValue::U8(&m.crop))
        });
        if let Err(e) = feature {
            tracing::error!("memory: {e}; the memory is kept but not observed");
        }
        if let Err(e) = app.add_sensor_overlay(FEATURE, draw_memory) {
            tracing::error!("memory: {e}; the memory is not drawn");
        }
    }
}

/// Two standard normal draws for tick `step` of the episode with seed `seed`, for the
/// odometry's noise (its own stream, apart from other sensors' noise).
pub fn odometry_noise(seed: u64, step: u32) -> [f32; 2] {
    const ODOMETRY: u64 = 0x6f64_6f6d;
    let bits = derive_seed(derive_seed(seed, SeedStream::Sensor, ODOMETRY), SeedStream::Sensor, u64::from(step));
    let unit = |b: u64| ((b & 0xffff_ffff) as f64 + 1.0) / 4_294_967_296.0;
    let (u1, u2) = (unit(bits), unit(bits >> 32));
    let r = (-2.0 * u1.ln()).sqrt();
    let angle = std::f64::consts::TAU * u2;
    [(r * angle.cos()) as f32, (r * angle.sin()) as f32]
}

/// The odometry: the motion from `last` to `now` as the agent's wheels measure it (the
/// distance along its heading and the turn), with `noise` (two standard normal draws) scaled by
/// the settings, added to `estimate`. With no noise the estimate is the pose itself.
pub fn odometry(estimate: Pose, last: Pose, now: Pose, settings: &MemorySettings, noise: [f32; 2]) -> Pose {
    if settings.step_noise == 0.0 && settings.turn_noise_deg == 0.0 {
        return now;
    }
    let distance = (now.position - last.position).dot(last.forward());
    let turn = now.heading_deg - last.heading_deg;
    let distance = distance * (1.0 + settings.step_noise * noise[0]);
    let turn = if turn != 0.0 { turn + settings.turn_noise_deg * noise[1] } else { 0.0 };
    let moved = Pose { position: estimate.position + estimate.forward() * distance, heading_deg: estimate.heading_deg };
    Pose { heading_deg: moved.heading_deg + turn, ..moved }
}

/// Adds one tick's readings to the grid, seen from `pose`: every LiDAR ray frees the cells it
/// crosses and walls the one it ends in; with `settings.camera`, every grey camera column
/// frees the cells before the wall it shows (its distances are rounded, so it walls none);
/// every red column votes for the goal's cell; the cell under the agent is visited.
pub fn sense_into(grid: &mut OccupancyGrid, pose: &Pose, lidar: &Lidar, camera: &Camera, preset: &Preset) {
    let turn = |deg: f32| {
        let (s, c) = (pose.heading_deg + deg).to_radians().sin_cos();
        Vec2::new(c, s)
    };
    let l = &preset.lidar;
    let n = lidar.ranges.len();
    for (i, &r) in lidar.ranges.iter().enumerate() {
        let offset = if n > 1 { -l.fov_deg / 2.0 + i as f32 * l.fov_deg / (n - 1) as f32 } else { 0.0 };
        grid.ray(pose.position, turn(offset), r.min(l.max_range), r < l.max_range);
    }
    let c = &preset.camera;
    if camera.width > 0 && camera.height > 0 {
        let width = camera.width;
        for col in 0..width {
            let [red, green, _] = camera.pixel(col, camera.height / 2);
            let offset = if width > 1 { -c.fov_deg / 2.0 + col as f32 * c.fov_deg / (width - 1) as f32 } else { 0.0 };
            let goal = red > green;
            let value = if goal { red } else { green };
            let d = c.max_range * (1.0 - value as f32 / 255.0);
            let dir = turn(offset);
            if goal && value > 0 {
                // Past the goal's face by a little: the distance is rounded to 12.4 / 255 cells.
                grid.vote_goal(pose.position + dir * (d + 0.3));
            } else if preset.memory.camera {
                let free = if value == 0 { c.max_range } else { d - 0.15 };
                grid.ray(pose.position, dir, free, false);
            }
        }
    }
    grid.visit(pose.position);
}

/// Updates the [`MapMemory`] of every agent whose episode is running (in parallel; each agent's
/// memory depends on its own readings alone): a new episode starts an empty grid at the start
/// pose; then the odometry moves the estimate by this tick's motion (with the episode's noise
/// for this tick), the readings go into the grid and the crop is cut.
pub fn remember(
    preset: Res<Preset>,
    episodes: Query<&Episode>,
    mut agents: Query<(&InEnv, &Pose, &Lidar, &Camera, &mut MapMemory), With<Agent>>,
) {
    let preset = &*preset;
    let mut jobs: Vec<_> = agents
        .iter_mut()
        .filter_map(|(in_env, pose, lidar, camera, memory)| {
            let episode = episodes.get(in_env.0).ok()?;
            (episode.status == EpisodeStatus::Running).then_some((episode, pose, lidar, camera, memory))
        })
        .collect();
    jobs.par_iter_mut().for_each(|(episode, pose, lidar, camera, memory)| {
        let memory = memory.as_mut();
        let s = &preset.memory;
        let key = (episode.index, episode.seed);
        if memory.episode != Some(key) || memory.grid.is_none() {
            memory.grid = Some(OccupancyGrid::new(pose.position, s.extent));
            memory.pose = **pose;
            memory.last = **pose;
            memory.episode = Some(key);
        } else {
            memory.pose = odometry(memory.pose, memory.last, **pose, s, odometry_noise(episode.seed, episode.steps));
            memory.last = **pose;
        }
        let estimate = memory.pose;
        let Some(grid) = memory.grid.as_mut() else { return };
        sense_into(grid, &estimate, lidar, camera, preset);
        grid.crop(estimate.position, estimate.heading_deg, s.crop, s.crop_cells, &mut memory.crop);
    });
}

/// The memory's overlay: every known wall cell as a dot, and the goal where the memory puts it,
/// drawn where the odometry puts them (off the map's walls when it drifts).
fn draw_memory(agent: EntityRef<'_>, canvas: &mut dyn OverlayCanvas) {
    let Some(memory) = agent.get::<MapMemory>() else { return };
    let Some(grid) = &memory.grid else { return };
    let Some((lo, hi)) = grid.bounds() else { return };
    for y in lo.y..=hi.y {
        for x in lo.x..=hi.x {
            let cell = glam::IVec2::new(x, y);
            if grid.known(cell) == Known::Wall {
                canvas.disk(cell.as_vec2() + 0.5, 0.3, OVERLAY_RGB);
            }
        }
    }
    if let Some(goal) = grid.goal() {
        canvas.disk(goal.as_vec2() + 0.5, 0.6, [255, 200, 0]);
    }
}

#[cfg(test)]
mod tests;
