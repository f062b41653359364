//! The ECS side: the backend choice, the per-settings tables, and the systems that fill every
//! running agent's [`Lidar`] and [`Camera`] each tick.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    Camera, CameraSettings, CaveMap, CorePlugin, Episode, EpisodeStatus, InEnv, Lidar, LidarSettings, Pose,
    Preset, SimTick, TickSystems,
};
use rayon::prelude::*;

use crate::camera::CameraRenderer;
use crate::error::SensorError;
use crate::lidar::LidarScanner;

/// Agents per rayon task, at the least: one agent's frame is microseconds of work, so smaller
/// tasks would cost more in scheduling than they gain.
const MIN_AGENTS_PER_TASK: usize = 8;

/// Which implementation renders the sensors. [`cast_lidar_rays`] and [`render_cameras`] run only
/// under [`SensorBackend::Cpu`].
///
/// A GPU backend (wgpu compute, every agent in one dispatch) comes later as another variant with
/// its own systems; it can check itself against the pure CPU functions
/// ([`LidarScanner::scan`], [`CameraRenderer::render`]).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum SensorBackend {
    /// The exact CPU ray caster, parallel over agents with rayon.
    #[default]
    Cpu,
}

/// The sensors' tables built from the [`Preset`]'s `lidar` and `camera` settings, rebuilt by
/// [`prepare_sensor_tables`] whenever those change. Settings the sensors cannot use hold the
/// error instead (logged once), and that sensor is skipped until the preset is fixed.
#[derive(Resource, Debug)]
pub struct SensorTables {
    lidar_settings: LidarSettings,
    camera_settings: CameraSettings,
    lidar: Result<LidarScanner, SensorError>,
    camera: Result<CameraRenderer, SensorError>,
}

impl SensorTables {
    /// Builds both tables from `preset`, logging settings that cannot be used.
    pub fn from_preset(preset: &Preset) -> Self {
        let lidar = build_logged(&preset.lidar, LidarScanner::new, "LiDAR");
        let camera = build_logged(&preset.camera, CameraRenderer::new, "camera");
        Self { lidar_settings: preset.lidar.clone(), camera_settings: preset.camera.clone(), lidar, camera }
    }

    /// The LiDAR scanner, or why there is none.
    pub fn lidar(&self) -> Result<&LidarScanner, &SensorError> {
        self.lidar.as_ref()
    }

    /// The camera renderer, or why there is none.
    pub fn camera(&self) -> Result<&CameraRenderer, &SensorError> {
        self.camera.as_ref()
    }
}

fn build_logged<S, T>(settings: &S, build: fn(&S) -> Result<T, SensorError>, what: &str) -> Result<T, SensorError> {
    let built = build(settings);
    if let Err(e) = &built {
        tracing::error!("{what} disabled until the preset is fixed: {e}");
    }
    built
}

/// Adds the CPU LiDAR and camera (adding [`CorePlugin`] first if it is not there yet).
///
/// Resources: [`SensorBackend`] (`Cpu` unless already present) and [`SensorTables`] (from the
/// [`Preset`]).
///
/// Systems, all in [`SimTick`] inside [`TickSystems::Sense`], in this order:
/// - [`prepare_sensor_tables`]: rebuilds [`SensorTables`] when the preset's sensor settings
///   changed;
/// - [`cast_lidar_rays`] and [`render_cameras`]: fill the [`Lidar`] and [`Camera`] of every agent
///   whose environment's episode is running.
///
/// Third-party sensors add their own systems to [`TickSystems::Sense`]; to read these sensors'
/// output, order after [`render_cameras`] and [`cast_lidar_rays`].
pub struct SensorsPlugin;

impl Plugin for SensorsPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<CorePlugin>() {
            app.add_plugins(CorePlugin);
        }
        app.init_resource::<SensorBackend>();
        let preset = app.world().get_resource::<Preset>().cloned().unwrap_or_default();
        app.insert_resource(SensorTables::from_preset(&preset));
        app.add_systems(
            SimTick,
            (prepare_sensor_tables, (cast_lidar_rays, render_cameras)).chain().in_set(TickSystems::Sense),
        );
    }
}

/// Rebuilds [`SensorTables`] when the preset's `lidar` or `camera` settings differ from the ones
/// the tables were built from (a comparison of a few numbers per tick).
pub fn prepare_sensor_tables(preset: Res<Preset>, mut tables: ResMut<SensorTables>) {
    if tables.lidar_settings != preset.lidar {
        tables.lidar = build_logged(&preset.lidar, LidarScanner::new, "LiDAR");
        tables.lidar_settings = preset.lidar.clone();
    }
    if tables.camera_settings != preset.camera {
        tables.camera = build_logged(&preset.camera, CameraRenderer::new, "camera");
        tables.camera_settings = preset.camera.clone();
    }
}

/// The map of `env` if its episode is running (agents of idle or ended environments, or of a
/// missing one, are not sensed).
fn running_map<'a>(envs: &'a Query<(&CaveMap, &Episode)>, env: &InEnv) -> Option<&'a CaveMap> {
    let (map, episode) = envs.get(env.0).ok()?;
    (episode.status == EpisodeStatus::Running).then_some(map)
}

/// Scans the [`Lidar`] of every agent whose environment's episode is running, in parallel.
pub fn cast_lidar_rays(
    backend: Res<SensorBackend>,
    tables: Res<SensorTables>,
    envs: Query<(&CaveMap, &Episode)>,
    mut agents: Query<(&InEnv, &Pose, &mut Lidar)>,
) {
    match *backend {
        SensorBackend::Cpu => {}
    }
    let Ok(scanner) = tables.lidar() else { return };
    let mut work: Vec<_> = agents
        .iter_mut()
        .filter_map(|(env, pose, lidar)| Some((running_map(&envs, env)?, pose, lidar)))
        .collect();
    work.par_iter_mut()
        .with_min_len(MIN_AGENTS_PER_TASK)
        .for_each(|(map, pose, lidar)| scanner.scan(map, pose, lidar));
}

/// Renders the [`Camera`] of every agent whose environment's episode is running, in parallel.
pub fn render_cameras(
    backend: Res<SensorBackend>,
    tables: Res<SensorTables>,
    envs: Query<(&CaveMap, &Episode)>,
    mut agents: Query<(&InEnv, &Pose, &mut Camera)>,
) {
    match *backend {
        SensorBackend::Cpu => {}
    }
    let Ok(renderer) = tables.camera() else { return };
    let mut work: Vec<_> = agents
        .iter_mut()
        .filter_map(|(env, pose, camera)| Some((running_map(&envs, env)?, pose, camera)))
        .collect();
    work.par_iter_mut()
        .with_min_len(MIN_AGENTS_PER_TASK)
        .for_each(|(map, pose, camera)| renderer.render(map, pose, camera));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{render_camera, scan_lidar};
    use cavenav_core::{Agent, Cell, Environment};
    use glam::Vec2;

    fn test_app() -> App {
        let mut app = App::new();
        app.add_plugins(SensorsPlugin);
        app
    }

    /// A 30 x 20 cave: border walls, a pillar and a goal.
    fn cave() -> CaveMap {
        let mut m = CaveMap::filled(30, 20, Cell::Free);
        for x in 0..30 {
            m.set(x, 0, Cell::Wall);
            m.set(x, 19, Cell::Wall);
        }
        for y in 0..20 {
            m.set(0, y, Cell::Wall);
            m.set(29, y, Cell::Wall);
        }
        m.set(12, 9, Cell::Wall);
        m.set_goal(glam::UVec2::new(20, 6));
        m
    }

    fn spawn_env(app: &mut App, slot: u32, status: EpisodeStatus) -> Entity {
        let episode = Episode { status, max_steps: 2000, ..Default::default() };
        app.world_mut().spawn((Environment { slot }, cave(), episode)).id()
    }

    fn spawn_agent(app: &mut App, env: Entity, pose: Pose) -> Entity {
        app.world_mut().spawn((Agent, InEnv(env), pose, Lidar::default(), Camera::default())).id()
    }

    fn pose(i: u32) -> Pose {
        let x = 1.5 + (i as f32 * 2.37) % 27.0;
        let y = 1.5 + (i as f32 * 1.13) % 17.0;
        Pose { position: Vec2::new(x, y), heading_deg: (i * 35) as f32 - 180.0 }
    }

    fn tick(app: &mut App) {
        app.world_mut().run_schedule(SimTick);
    }

    #[test]
    fn running_agents_get_the_pure_functions_readings() {
        let mut app = test_app();
        let env = spawn_env(&mut app, 0, EpisodeStatus::Running);
        let p = Pose { position: Vec2::new(15.5, 6.5), heading_deg: 0.0 };
        let agent = spawn_agent(&mut app, env, p);
        // Tick 1: the agent is sensed with the paper preset.
        tick(&mut app);
        let (mut lidar, mut camera) = (Lidar::default(), Camera::default());
        let preset = Preset::paper();
        scan_lidar(&cave(), &p, &preset.lidar, &mut lidar).unwrap();
        render_camera(&cave(), &p, &preset.camera, &mut camera).unwrap();
        let world = app.world();
        assert_eq!(world.get::<Lidar>(agent), Some(&lidar));
        assert_eq!(world.get::<Camera>(agent), Some(&camera));
        // The goal (20, 6) is straight ahead at 4.5 cells.
        assert!(lidar.hit_goal[9] && lidar.hit_goal[10], "{lidar:?}");
    }

    #[test]
    fn agents_of_environments_not_running_are_skipped() {
        let mut app = test_app();
        let idle = spawn_env(&mut app, 0, EpisodeStatus::Idle);
        let ended = spawn_env(&mut app, 1, EpisodeStatus::Ended);
        let a = spawn_agent(&mut app, idle, pose(1));
        let b = spawn_agent(&mut app, ended, pose(2));
        // An agent pointing at an entity that is not an environment is skipped too.
        let c = spawn_agent(&mut app, a, pose(3));
        tick(&mut app);
        for agent in [a, b, c] {
            assert_eq!(app.world().get::<Lidar>(agent), Some(&Lidar::default()));
            assert_eq!(app.world().get::<Camera>(agent), Some(&Camera::default()));
        }
    }

    #[test]
    fn preset_changes_rebuild_the_tables_and_bad_ones_disable_sensing() {
        let mut app = test_app();
        let env = spawn_env(&mut app, 0, EpisodeStatus::Running);
        let agent = spawn_agent(&mut app, env, pose(4));
        // Tick 1: 5 rays and a 16-pixel-wide image.
        {
            let mut preset = app.world_mut().resource_mut::<Preset>();
            preset.lidar.rays = 5;
            preset.camera.width = 16;
        }
        tick(&mut app);
        assert_eq!(app.world().get::<Lidar>(agent).unwrap().ranges.len(), 5);
        assert_eq!(app.world().get::<Camera>(agent).unwrap().pixels.len(), 16 * 64 * 3);
        // Tick 2: an impossible LiDAR range disables the LiDAR (the last scan stays), not the camera.
        app.world_mut().resource_mut::<Preset>().lidar.max_range = -1.0;
        app.world_mut().get_mut::<Pose>(agent).unwrap().heading_deg += 90.0;
        let before = app.world().get::<Lidar>(agent).unwrap().clone();
        tick(&mut app);
        assert_eq!(app.world().get::<Lidar>(agent), Some(&before));
        assert!(app.world().resource::<SensorTables>().lidar().is_err());
        let camera = app.world().get::<Camera>(agent).unwrap().clone();
        let mut want = Camera::default();
        let settings = app.world().resource::<Preset>().camera.clone();
        render_camera(&cave(), app.world().get::<Pose>(agent).unwrap(), &settings, &mut want).unwrap();
        assert_eq!(camera, want);
    }

    /// Every agent's readings after one tick, in entity order.
    fn readings(app: &mut App) -> Vec<(Entity, Lidar, Camera)> {
        let mut q = app.world_mut().query::<(Entity, &Lidar, &Camera)>();
        let mut all: Vec<_> = q.iter(app.world()).map(|(e, l, c)| (e, l.clone(), c.clone())).collect();
        all.sort_by_key(|(e, _, _)| *e);
        all
    }

    #[test]
    fn results_do_not_depend_on_the_thread_count() {
        let run = |threads: usize| {
            let mut app = test_app();
            let envs: Vec<_> = (0..3).map(|s| spawn_env(&mut app, s, EpisodeStatus::Running)).collect();
            for i in 0..300 {
                spawn_agent(&mut app, envs[i as usize % 3], pose(i));
            }
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            let world = app.world_mut();
            pool.install(|| world.run_schedule(SimTick));
            readings(&mut app)
        };
        let one = run(1);
        assert_eq!(one.len(), 300);
        assert!(one.iter().all(|(_, l, c)| l.ranges.len() == 20 && c.pixels.len() == 64 * 64 * 3));
        assert_eq!(one, run(4));
    }
}
