//! The sensor extension point: what a sensor plugin registers besides its component and its
//! system, so that datasets, the policy and pictures pick its reading up by name.
//!
//! A sensor is a bevy plugin that
//! 1. inserts its settings (a resource) and adds its reading component to agents,
//! 2. adds the system that writes the reading in [`crate::TickSystems::Sense`],
//! 3. describes the reading as an observation feature ([`crate::FeatureSpec`] plus an
//!    extractor) with [`SensorAppExt::add_observation_feature`], and
//! 4. optionally draws itself on top-down pictures with [`SensorAppExt::add_sensor_overlay`].
//!
//! From the description alone the recorder stores the feature, a model config can name it
//! among its `inputs`, the policy driver feeds it to the network, a model that reads it refuses
//! to load in an App without it, and frame dumps draw its overlay. The built-in `camera` and
//! `lidar` are registered the same way (see [`crate::builtin_features`] and
//! [`builtin_overlays`]). `docs/sensor-plugins.md` walks through a complete example crate
//! (`plugins/cavenav_beacon`).

use bevy_app::App;
use bevy_ecs::prelude::*;
use glam::Vec2;

use crate::{FeatureError, FeatureSpec, FeatureValue, Lidar, LidarSettings, ObservationFeatures, Pose, Preset};

/// A top-down picture that overlays draw on, in map cells (`x` right, `y` down, like
/// [`Pose::position`]); the picture maps cells to pixels and clips.
pub trait OverlayCanvas {
    /// A one-pixel line from `from` to `to`.
    fn line(&mut self, from: Vec2, to: Vec2, rgb: [u8; 3]);
    /// A filled disk of `radius` cells around `centre`.
    fn disk(&mut self, centre: Vec2, radius: f32, rgb: [u8; 3]);
}

/// Draws a sensor's reading of one agent: reads the agent's components (its reading, its
/// [`Pose`]) and draws on the canvas. Draws nothing when the agent lacks them.
pub type OverlayFn = Box<dyn for<'w> Fn(EntityRef<'w>, &mut dyn OverlayCanvas) + Send + Sync>;

/// The overlays of an App's sensors, in registration order (later ones draw on top).
///
/// Starts from [`builtin_overlays`] (the LiDAR's rays); a sensor plugin adds its own with
/// [`SensorAppExt::add_sensor_overlay`]. Frame dumps (`cavenav render`) and the teleop window
/// draw every overlay on their top-down view.
#[derive(Resource, Default)]
pub struct SensorOverlays {
    entries: Vec<(String, OverlayFn)>,
}

impl std::fmt::Debug for SensorOverlays {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_list().entries(self.names()).finish()
    }
}

impl SensorOverlays {
    /// No overlay.
    pub fn empty() -> Self {
        Self::default()
    }

    /// The built-in overlays of `preset` (see [`builtin_overlays`]).
    pub fn builtin(preset: &Preset) -> Self {
        Self { entries: builtin_overlays(preset).into() }
    }

    /// The world's overlays, inserting the built-in ones of its [`Preset`] (the paper's when
    /// there is none) first if the resource is absent.
    pub fn init(world: &mut World) -> Mut<'_, SensorOverlays> {
        crate::features::resource_or_builtin(world, Self::builtin)
    }

    /// Appends the overlay of the sensor called `name` (usually its feature's name). Fails on
    /// a name already taken.
    pub fn register(
        &mut self,
        name: &str,
        overlay: impl for<'w> Fn(EntityRef<'w>, &mut dyn OverlayCanvas) + Send + Sync + 'static,
    ) -> Result<(), FeatureError> {
        if self.entries.iter().any(|(n, _)| n == name) {
            return Err(FeatureError::Duplicate { feature: name.into() });
        }
        self.entries.push((name.into(), Box::new(overlay)));
        Ok(())
    }

    /// The overlay names, in drawing order.
    pub fn names(&self) -> impl ExactSizeIterator<Item = &str> + '_ {
        self.entries.iter().map(|(name, _)| name.as_str())
    }

    /// Number of overlays.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// True when there is no overlay.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Draws every overlay of `agent` on `canvas`, in registration order.
    pub fn draw(&self, agent: EntityRef<'_>, canvas: &mut dyn OverlayCanvas) {
        self.draw_where(agent, canvas, |_| true);
    }

    /// Draws the overlays whose feature name `keep` accepts, in registration order (a view
    /// that draws one sensor its own way skips that one).
    pub fn draw_where(&self, agent: EntityRef<'_>, canvas: &mut dyn OverlayCanvas, keep: impl Fn(&str) -> bool) {
        for (name, overlay) in &self.entries {
            if keep(name) {
                overlay(agent, canvas);
            }
        }
    }
}

/// Colour of the LiDAR's rays on top-down pictures.
pub const LIDAR_RAY_RGB: [u8; 3] = [255, 170, 0];

/// The built-in overlays of `preset`: `lidar`, each ray of [`Lidar::ranges`] from the agent's
/// [`Pose`] (see [`draw_lidar_rays`]).
pub fn builtin_overlays(preset: &Preset) -> [(String, OverlayFn); 1] {
    let settings = preset.lidar.clone();
    let lidar: OverlayFn = Box::new(move |agent: EntityRef<'_>, canvas: &mut dyn OverlayCanvas| {
        if let (Some(pose), Some(lidar)) = (agent.get::<Pose>(), agent.get::<Lidar>()) {
            draw_lidar_rays(canvas, pose, lidar, &settings);
        }
    });
    [("lidar".into(), lidar)]
}

/// Draws each ray of `lidar` from `pose` to its range, spread over the settings' field of view
/// (index 0 leftmost), in [`LIDAR_RAY_RGB`].
pub fn draw_lidar_rays(canvas: &mut dyn OverlayCanvas, pose: &Pose, lidar: &Lidar, settings: &LidarSettings) {
    let n = lidar.ranges.len();
    for (i, &range) in lidar.ranges.iter().enumerate() {
        let offset = if n > 1 { i as f32 * settings.fov_deg / (n - 1) as f32 } else { settings.fov_deg / 2.0 };
        let (sin, cos) = (pose.heading_deg - settings.fov_deg / 2.0 + offset).to_radians().sin_cos();
        canvas.line(pose.position, pose.position + Vec2::new(cos, sin) * range, LIDAR_RAY_RGB);
    }
}

/// Registration of sensors on an [`App`]; `use cavenav_core::SensorAppExt` in a plugin's
/// `build`.
pub trait SensorAppExt {
    /// Registers an observation feature (see [`ObservationFeatures::register`]), inserting the
    /// built-in features first if the App has none yet. Fails on a malformed spec or a taken
    /// name; a plugin should log the error and add nothing else.
    fn add_observation_feature(
        &mut self,
        spec: FeatureSpec,
        extractor: impl for<'w> Fn(EntityRef<'w>) -> Option<FeatureValue<'w>> + Send + Sync + 'static,
    ) -> Result<&mut Self, FeatureError>;

    /// Registers a sensor's overlay (see [`SensorOverlays::register`]), inserting the built-in
    /// overlays first if the App has none yet.
    fn add_sensor_overlay(
        &mut self,
        name: &str,
        overlay: impl for<'w> Fn(EntityRef<'w>, &mut dyn OverlayCanvas) + Send + Sync + 'static,
    ) -> Result<&mut Self, FeatureError>;
}

impl SensorAppExt for App {
    fn add_observation_feature(
        &mut self,
        spec: FeatureSpec,
        extractor: impl for<'w> Fn(EntityRef<'w>) -> Option<FeatureValue<'w>> + Send + Sync + 'static,
    ) -> Result<&mut Self, FeatureError> {
        ObservationFeatures::init(self.world_mut()).register(spec, extractor)?;
        Ok(self)
    }

    fn add_sensor_overlay(
        &mut self,
        name: &str,
        overlay: impl for<'w> Fn(EntityRef<'w>, &mut dyn OverlayCanvas) + Send + Sync + 'static,
    ) -> Result<&mut Self, FeatureError> {
        SensorOverlays::init(self.world_mut()).register(name, overlay)?;
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Dtype, FeatureKind};

    /// Records what overlays draw.
    #[derive(Default)]
    struct Strokes(Vec<(Vec2, Vec2, [u8; 3])>);

    impl OverlayCanvas for Strokes {
        fn line(&mut self, from: Vec2, to: Vec2, rgb: [u8; 3]) {
            self.0.push((from, to, rgb));
        }
        fn disk(&mut self, centre: Vec2, radius: f32, rgb: [u8; 3]) {
            self.0.push((centre, centre + Vec2::splat(radius), rgb));
        }
    }

    #[test]
    fn lidar_rays_span_the_field_of_view_from_the_pose() {
        let mut preset = Preset::paper();
        preset.lidar.fov_deg = 180.0;
        let overlays = SensorOverlays::builtin(&preset);
        assert_eq!(overlays.names().collect::<Vec<_>>(), ["lidar"]);
        let mut world = World::new();
        let pose = Pose { position: Vec2::new(5.0, 5.0), heading_deg: 0.0 };
        let agent = world.spawn((pose, Lidar { ranges: vec![2.0, 3.0, 4.0], hit_goal: vec![false; 3] })).id();
        let mut strokes = Strokes::default();
        overlays.draw(world.entity(agent), &mut strokes);
        let ends: Vec<Vec2> = strokes.0.iter().map(|s| (s.1 - s.0).round()).collect();
        // Leftmost first: heading 0 minus 90 degrees is screen up (-y).
        assert_eq!(ends, [Vec2::new(0.0, -2.0), Vec2::new(3.0, 0.0), Vec2::new(0.0, 4.0)]);
        assert!(strokes.0.iter().all(|s| s.0 == pose.position && s.2 == LIDAR_RAY_RGB));
        // An agent without a LiDAR draws nothing.
        let bare = world.spawn(pose).id();
        let mut strokes = Strokes::default();
        overlays.draw(world.entity(bare), &mut strokes);
        assert!(strokes.0.is_empty());
    }

    #[test]
    fn apps_register_features_and_overlays_once_per_name() {
        let mut app = App::new();
        let spec = FeatureSpec::new("range", vec![1], Dtype::F32, FeatureKind::Vector, 10.0);
        app.add_observation_feature(spec.clone(), |_| None).unwrap();
        let err = app.add_observation_feature(spec, |_| None).unwrap_err();
        assert_eq!(err, FeatureError::Duplicate { feature: "range".into() });
        let names: Vec<_> = app.world().resource::<ObservationFeatures>().specs().map(|s| s.name.clone()).collect();
        assert_eq!(names, ["camera", "lidar", "range"], "the built-ins come first");

        app.add_sensor_overlay("range", |_, canvas| canvas.disk(Vec2::ZERO, 1.0, [1, 2, 3])).unwrap();
        assert!(app.add_sensor_overlay("lidar", |_, _| {}).is_err(), "the built-in LiDAR's name is taken");
        let overlays = app.world().resource::<SensorOverlays>();
        assert_eq!(overlays.names().collect::<Vec<_>>(), ["lidar", "range"]);
    }
}
