//! An example sensor plugin for cavenav, written only against cavenav's public crates: a radio
//! beacon on the goal, which the agent hears within a limited range, with noise.
//!
//! The paper's agent fails when the goal is behind it, tucked in a corner out of the camera's
//! view, or when it crashes next to the goal it cannot see. A beacon tells it where the goal
//! is whatever it faces, once it is close enough: the kind of sensor the DARPA Subterranean
//! teams carried to find artifacts. The beacon is heard through rock (no occlusion).
//!
//! The whole extension point in one file: a settings resource ([`BeaconSettings`]), a reading
//! component ([`Beacon`]), a system in `TickSystems::Sense` ([`sense_beacons`]), the reading
//! described as the observation feature `beacon` and an overlay for pictures
//! ([`BeaconPlugin`]). `docs/sensor-plugins.md` walks through it.
//!
//! ```
//! use bevy_app::App;
//! use cavenav_beacon::BeaconPlugin;
//! use cavenav_core::{CorePlugin, ObservationFeatures};
//!
//! let mut app = App::new();
//! app.add_plugins((CorePlugin, BeaconPlugin::default()));
//! let features = app.world().resource::<ObservationFeatures>();
//! assert_eq!(features.get("beacon").unwrap().shape, [4]);
//! ```

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    derive_seed, Agent, CorePlugin, Dtype, Episode, EpisodeStatus, FeatureKind, FeatureSpec, FeatureValue, Goal, InEnv,
    OverlayCanvas, Pose, SeedStream, SensorAppExt, SimTick, TickSystems,
};
use glam::Vec2;
use serde::{Deserialize, Serialize};

/// Name of the beacon's observation feature.
pub const FEATURE: &str = "beacon";
/// Values per reading: `[heard, distance / range, sin bearing, cos bearing]`.
pub const VALUES: usize = 4;
/// Colour of the beacon's overlay.
pub const OVERLAY_RGB: [u8; 3] = [200, 40, 200];

/// How the beacon behaves. Inserted by [`BeaconPlugin`]; change it between ticks to change the
/// sensor.
#[derive(Resource, Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BeaconSettings {
    /// Range in cells: beyond it the beacon is not heard. 30 cells covers about a third of the
    /// paper's 80 x 60 map.
    pub range: f32,
    /// Standard deviation of the distance noise, in cells.
    pub distance_noise: f32,
    /// Standard deviation of the bearing noise, in degrees.
    pub bearing_noise_deg: f32,
}

impl Default for BeaconSettings {
    fn default() -> Self {
        Self { range: 30.0, distance_noise: 0.5, bearing_noise_deg: 5.0 }
    }
}

/// The latest beacon reading of an agent (every agent gets one, see [`BeaconPlugin`]).
///
/// `values` are `[heard, distance / range, sin bearing, cos bearing]`, all in `[-1, 1]` so the
/// network reads them unscaled: `heard` is 1 within range, else 0 (and the rest
/// `[1, 0, 0]`); the bearing is the goal's direction relative to the heading, positive to
/// the right (clockwise on screen), as sine and cosine so that it has no jump behind the agent.
#[derive(Component, Clone, Copy, Debug, PartialEq)]
pub struct Beacon {
    /// The feature's values.
    pub values: [f32; VALUES],
}

impl Default for Beacon {
    /// Nothing heard.
    fn default() -> Self {
        Self { values: [0.0, 1.0, 0.0, 0.0] }
    }
}

impl Beacon {
    /// True when the beacon was heard.
    pub fn heard(&self) -> bool {
        self.values[0] > 0.5
    }

    /// Where the reading puts the goal, in cells, for an agent at `pose` (`None` when unheard).
    pub fn estimate(&self, pose: &Pose, settings: &BeaconSettings) -> Option<Vec2> {
        if !self.heard() {
            return None;
        }
        let [_, distance, sin, cos] = self.values;
        let bearing = sin.atan2(cos) + pose.heading_deg.to_radians();
        Some(pose.position + Vec2::from_angle(bearing) * distance * settings.range)
    }
}

/// The reading of an agent at `pose` of a goal at `goal`, with `noise` = two standard normal
/// draws (distance, bearing). Pure: the system and the tests share it.
pub fn measure(pose: &Pose, goal: Vec2, settings: &BeaconSettings, noise: [f32; 2]) -> Beacon {
    let offset = goal - pose.position;
    let distance = offset.length();
    // False for NaN too: a pose or goal that is not a number is not heard.
    let heard = settings.range > 0.0 && distance <= settings.range;
    if !heard {
        return Beacon::default();
    }
    let noisy = (distance + noise[0] * settings.distance_noise).clamp(0.0, settings.range);
    let bearing =
        offset.y.atan2(offset.x) - pose.heading_deg.to_radians() + (noise[1] * settings.bearing_noise_deg).to_radians();
    let (sin, cos) = bearing.sin_cos();
    Beacon { values: [1.0, noisy / settings.range, sin, cos] }
}

/// Two standard normal draws for tick `step` of the episode with seed `seed` (Box-Muller on
/// the bits of `derive_seed(seed, Sensor, step)`): the same episode hears the same noise
/// whatever runs beside it, and no state is kept between ticks.
pub fn noise(seed: u64, step: u32) -> [f32; 2] {
    let bits = derive_seed(seed, SeedStream::Sensor, u64::from(step));
    // Two uniforms in (0, 1] from 32 bits each.
    let unit = |b: u64| ((b & 0xffff_ffff) as f64 + 1.0) / 4_294_967_296.0;
    let (u1, u2) = (unit(bits), unit(bits >> 32));
    let r = (-2.0 * u1.ln()).sqrt();
    let angle = std::f64::consts::TAU * u2;
    [(r * angle.cos()) as f32, (r * angle.sin()) as f32]
}

/// Adds the beacon sensor (adding [`CorePlugin`] first if it is not there yet).
///
/// - Resources: [`BeaconSettings`] (this plugin's).
/// - Components: every [`Agent`] requires a [`Beacon`] (inserted when the agent spawns).
/// - Systems, in [`SimTick`] inside [`TickSystems::Sense`]: [`sense_beacons`].
/// - Observation feature `beacon`: `f32 [4]`, vector, normaliser 1 (the values are unitless);
///   datasets record it, a model config may read it (`inputs = ["camera", "lidar", "beacon"]`).
/// - Overlay `beacon`: the range circle around the agent and, when heard, a line to where the
///   reading puts the goal.
#[derive(Clone, Debug, Default)]
pub struct BeaconPlugin {
    /// How the beacon behaves.
    pub settings: BeaconSettings,
}

impl BeaconPlugin {
    /// The beacon's feature description.
    pub fn feature_spec() -> FeatureSpec {
        FeatureSpec::new(FEATURE, vec![VALUES], Dtype::F32, FeatureKind::Vector, 1.0)
    }
}

impl Plugin for BeaconPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<CorePlugin>() {
            app.add_plugins(CorePlugin);
        }
        app.insert_resource(self.settings.clone());
        app.register_required_components::<Agent, Beacon>();
        app.add_systems(SimTick, sense_beacons.in_set(TickSystems::Sense));
        let feature = app.add_observation_feature(Self::feature_spec(), |agent| {
            agent.get::<Beacon>().map(|beacon| FeatureValue::F32(&beacon.values))
        });
        if let Err(e) = feature {
            tracing::error!("beacon: {e}; the beacon is sensed but not observed");
        }
        let settings = self.settings.clone();
        let overlay = app.add_sensor_overlay(FEATURE, move |agent, canvas| draw_beacon(agent, canvas, &settings));
        if let Err(e) = overlay {
            tracing::error!("beacon: {e}; the beacon is not drawn");
        }
    }
}

/// Writes the [`Beacon`] of every agent whose episode is running, from its [`Pose`] and its
/// environment's [`Goal`], with the episode's noise for this tick. A reading changes only when
/// its value does.
pub fn sense_beacons(
    settings: Res<BeaconSettings>,
    goals: Query<(&Goal, &InEnv)>,
    episodes: Query<&Episode>,
    mut agents: Query<(&InEnv, &Pose, &mut Beacon), With<Agent>>,
) {
    // Goal centre by environment, sorted for lookups (a fixed order whatever the storage's).
    let mut centres: Vec<(Entity, Vec2)> = goals.iter().map(|(goal, in_env)| (in_env.0, goal.centre())).collect();
    centres.sort_unstable_by_key(|(env, _)| *env);
    for (in_env, pose, mut beacon) in &mut agents {
        let Ok(episode) = episodes.get(in_env.0) else { continue };
        if episode.status != EpisodeStatus::Running {
            continue;
        }
        let reading = match centres.binary_search_by_key(&in_env.0, |(env, _)| *env) {
            Ok(i) => measure(pose, centres[i].1, &settings, noise(episode.seed, episode.steps)),
            Err(_) => Beacon::default(),
        };
        if *beacon != reading {
            *beacon = reading;
        }
    }
}

/// The beacon's overlay: the range circle, and a line to the estimated goal when heard.
fn draw_beacon(agent: EntityRef<'_>, canvas: &mut dyn OverlayCanvas, settings: &BeaconSettings) {
    let (Some(pose), Some(beacon)) = (agent.get::<Pose>(), agent.get::<Beacon>()) else { return };
    const SEGMENTS: usize = 48;
    let point = |i: usize| {
        pose.position + Vec2::from_angle(i as f32 * std::f32::consts::TAU / SEGMENTS as f32) * settings.range
    };
    for i in 0..SEGMENTS {
        canvas.line(point(i), point(i + 1), OVERLAY_RGB);
    }
    if let Some(goal) = beacon.estimate(pose, settings) {
        canvas.line(pose.position, goal, OVERLAY_RGB);
        canvas.disk(goal, 0.6, OVERLAY_RGB);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(x: f32, y: f32, heading_deg: f32) -> Pose {
        Pose { position: Vec2::new(x, y), heading_deg }
    }

    #[test]
    fn noiseless_readings_give_distance_and_bearing_relative_to_the_heading() {
        let settings = BeaconSettings { range: 20.0, ..Default::default() };
        // Goal 10 cells behind an agent heading +x: bearing 180 degrees.
        let b = measure(&pose(20.0, 5.0, 0.0), Vec2::new(10.0, 5.0), &settings, [0.0; 2]);
        assert!(b.heard());
        assert!(
            (b.values[1] - 0.5).abs() < 1e-6 && b.values[2].abs() < 1e-6 && (b.values[3] + 1.0).abs() < 1e-6,
            "{b:?}"
        );
        // Heading up the screen (-90), goal to the right (+x): bearing +90, to the right.
        let b = measure(&pose(0.0, 0.0, -90.0), Vec2::new(4.0, 0.0), &settings, [0.0; 2]);
        assert!((b.values[2] - 1.0).abs() < 1e-6 && b.values[3].abs() < 1e-6, "{b:?}");
        let estimate = b.estimate(&pose(0.0, 0.0, -90.0), &settings).unwrap();
        assert!((estimate - Vec2::new(4.0, 0.0)).length() < 1e-4, "{estimate}");
        // Out of range, or no sensible range: nothing heard.
        assert_eq!(measure(&pose(0.0, 0.0, 0.0), Vec2::new(25.0, 0.0), &settings, [0.0; 2]), Beacon::default());
        let off = BeaconSettings { range: 0.0, ..settings };
        assert!(!measure(&pose(0.0, 0.0, 0.0), Vec2::ZERO, &off, [0.0; 2]).heard());
    }

    #[test]
    fn noise_is_seeded_standard_normal_and_stays_in_range() {
        assert_eq!(noise(7, 3), noise(7, 3));
        assert_ne!(noise(7, 3), noise(7, 4));
        assert_ne!(noise(7, 3), noise(8, 3));
        let draws: Vec<f32> = (0..20_000).flat_map(|t| noise(1, t)).collect();
        let mean = draws.iter().sum::<f32>() / draws.len() as f32;
        let var = draws.iter().map(|d| (d - mean).powi(2)).sum::<f32>() / draws.len() as f32;
        assert!(mean.abs() < 0.03 && (var - 1.0).abs() < 0.05, "mean {mean}, variance {var}");
        let settings = BeaconSettings::default();
        for n in [[-10.0, 0.0], [10.0, 3.0]] {
            let b = measure(&pose(0.0, 0.0, 0.0), Vec2::new(29.9, 0.0), &settings, n);
            assert!((0.0..=1.0).contains(&b.values[1]), "{b:?}");
        }
    }

    #[test]
    fn the_plugin_senses_running_agents_and_registers_feature_and_overlay() {
        let mut app = App::new();
        app.add_plugins(BeaconPlugin::default());
        let episode =
            Episode { status: EpisodeStatus::Running, seed: 11, steps: 2, max_steps: 10, ..Default::default() };
        let env = app.world_mut().spawn(episode).id();
        app.world_mut().spawn((Goal { cell: glam::UVec2::new(10, 0) }, InEnv(env)));
        let agent = app.world_mut().spawn((Agent, InEnv(env), pose(0.5, 0.5, 0.0))).id();
        assert_eq!(app.world().get::<Beacon>(agent), Some(&Beacon::default()), "required by Agent");
        // Tick 1: the goal is 10 cells ahead, heard with tick 2's noise of episode 11.
        app.world_mut().run_schedule(SimTick);
        let want = measure(&pose(0.5, 0.5, 0.0), Vec2::new(10.5, 0.5), &BeaconSettings::default(), noise(11, 2));
        assert_eq!(app.world().get::<Beacon>(agent), Some(&want));
        let features = app.world().resource::<cavenav_core::ObservationFeatures>();
        let index = features.index_of(FEATURE).unwrap();
        let value = features.extract(index, app.world().entity(agent)).unwrap().unwrap();
        assert_eq!(value, FeatureValue::F32(&want.values));
        let overlays = app.world().resource::<cavenav_core::SensorOverlays>();
        assert_eq!(overlays.names().collect::<Vec<_>>(), ["lidar", FEATURE]);
    }
}
