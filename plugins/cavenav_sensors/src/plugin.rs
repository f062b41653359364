//! The ECS side: the backend choice, the per-settings tables, and the systems that fill every
//! running agent's [`Lidar`] and [`Camera`] each tick.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::system::SystemParam;
use cavenav_core::{
    Camera, CameraSettings, CaveMap, CorePlugin, Driver, Drivers, Episode, EpisodeStatus, ExpertLabel, InEnv, Lidar,
    LidarSettings, ObservationFeatures, Pose, Preset, SensorReadback, SimTick, TickSystems,
};
use rayon::prelude::*;

use crate::camera::CameraRenderer;
use crate::error::SensorError;
use crate::lidar::LidarScanner;

/// Agents per rayon task, at the least: one agent's frame is microseconds of work, so smaller
/// tasks would cost more in scheduling than they gain.
const MIN_AGENTS_PER_TASK: usize = 8;

/// Which implementation renders the sensors this run.
///
/// [`cast_lidar_rays`] and [`render_cameras`] run only under [`SensorBackend::Cpu`] (their run
/// condition is [`senses_on_cpu`]); a GPU plugin (`cavenav_gpu`) inserts
/// [`SensorBackend::Gpu`] when its device opens and sets it back to `Cpu`, for the rest of the
/// run, if the device fails. The readings are the same either way.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum SensorBackend {
    /// The exact CPU ray caster, parallel over agents with rayon.
    #[default]
    Cpu,
    /// Another plugin's systems (wgpu compute in `cavenav_gpu`) fill [`Lidar`] and [`Camera`];
    /// the CPU systems skip themselves.
    Gpu,
}

/// Run condition of the CPU sensor systems: true under [`SensorBackend::Cpu`], and when the
/// resource is missing (the CPU is the default).
pub fn senses_on_cpu(backend: Option<Res<SensorBackend>>) -> bool {
    backend.is_none_or(|b| *b == SensorBackend::Cpu)
}

/// Who reads the sensors, beyond each agent's driver (whose reads its registration says, see
/// `cavenav_core::DriverAppExt`) and each agent's own [`SensorReadback`] component: declared
/// at build time by plugins (or the App) that read [`Lidar`] / [`Camera`].
///
/// Defaults: nobody reads every agent; an agent with an
/// [`ExpertLabel`](cavenav_core::ExpertLabel) is read by whoever labels it (both sensors).
#[derive(Resource, Clone, Debug, PartialEq, Eq)]
pub struct SensorConsumers {
    /// Read for every running agent whatever drives it: set by a consumer that reads all
    /// agents, e.g. a frame dump or a viewer.
    pub every_agent: SensorReadback,
    /// Read of agents with an [`ExpertLabel`](cavenav_core::ExpertLabel) (the labeller runs the expert on them).
    pub labelled: SensorReadback,
}

impl Default for SensorConsumers {
    fn default() -> Self {
        Self { every_agent: SensorReadback::NONE, labelled: SensorReadback::BOTH }
    }
}

impl SensorConsumers {
    /// Every sensor of every running agent is read: both backends sense all of them.
    pub fn everything() -> Self {
        Self { every_agent: SensorReadback::BOTH, ..Self::default() }
    }

    /// What is read of every running agent: [`Self::every_agent`] and, when the App records
    /// or extracts [`ObservationFeatures`] (the recorder may record any agent), what they read.
    pub fn every_running_agent(&self, features: Option<&ObservationFeatures>) -> SensorReadback {
        self.every_agent | features.map_or(SensorReadback::NONE, SensorReadback::of_features)
    }

    /// One agent's readback: `everyone` (from [`Self::every_running_agent`]), what its driver
    /// reads (`Drivers::reads`), [`Self::labelled`] if it carries an
    /// [`ExpertLabel`](cavenav_core::ExpertLabel), and its own declaration.
    pub fn readback(
        &self,
        everyone: SensorReadback,
        by_driver: SensorReadback,
        labelled: bool,
        declared: Option<SensorReadback>,
    ) -> SensorReadback {
        let by_label = if labelled { self.labelled } else { SensorReadback::NONE };
        everyone | by_driver | by_label | declared.unwrap_or_default()
    }
}

/// Whose sensors are read this tick, by the [`SensorConsumers`] rules: what every backend
/// asks before it senses or copies back an agent's readings.
#[derive(SystemParam)]
pub struct SensorReaders<'w> {
    rules: Res<'w, SensorConsumers>,
    features: Option<Res<'w, ObservationFeatures>>,
    drivers: Option<Res<'w, Drivers>>,
}

impl SensorReaders<'_> {
    /// What is read of every running agent ([`SensorConsumers::every_running_agent`]).
    pub fn everyone(&self) -> SensorReadback {
        self.rules.every_running_agent(self.features.as_deref())
    }

    /// What is read of one agent (`everyone` from [`Self::everyone`]): its driver's reads (an
    /// unregistered driver: both sensors; no driver: none), both if it carries an
    /// [`ExpertLabel`], and its own [`SensorReadback`] declaration
    /// ([`SensorConsumers::readback`]).
    pub fn of(
        &self,
        everyone: SensorReadback,
        driver: Option<&Driver>,
        labelled: bool,
        declared: Option<&SensorReadback>,
    ) -> SensorReadback {
        let by_driver = match (driver, self.drivers.as_deref()) {
            (None, _) => SensorReadback::NONE,
            (Some(d), Some(drivers)) => drivers.reads(d.name()),
            (Some(_), None) => SensorReadback::BOTH,
        };
        self.rules.readback(everyone, by_driver, labelled, declared.copied())
    }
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
/// Resources: [`SensorBackend`] (`Cpu` unless already present), [`SensorConsumers`] (the
/// defaults unless already present) and [`SensorTables`] (from the [`Preset`]).
///
/// Systems, all in [`SimTick`] inside [`TickSystems::Sense`], in this order:
/// - [`prepare_sensor_tables`]: rebuilds [`SensorTables`] when the preset's sensor settings
///   changed;
/// - [`cast_lidar_rays`] and [`render_cameras`], only under [`SensorBackend::Cpu`]
///   ([`senses_on_cpu`]): fill the [`Lidar`] and [`Camera`] of every agent whose environment's
///   episode is running and whose reading someone reads ([`SensorReaders`]: its driver, an
///   expert label, the recorder's features, its own [`SensorReadback`], or
///   [`SensorConsumers::every_agent`]). A reading nobody reads is not computed (the oracle
///   reads neither sensor): its component keeps what it held. A system that reads [`Lidar`] or
///   [`Camera`] of agents the rules do not cover declares it, as the GPU backend also needs.
///
/// [`prepare_sensor_tables`] is in [`SensorSystems::Prepare`], the casts in
/// [`SensorSystems::Cast`]. Third-party sensors add their own systems to
/// [`TickSystems::Sense`]; to read these sensors' output, order `.after(SensorSystems::Cast)`.
pub struct SensorsPlugin;

/// The system sets of [`SensorsPlugin`], chained inside [`TickSystems::Sense`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum SensorSystems {
    /// The sensors' tables follow the preset.
    Prepare,
    /// The CPU casts fill `Lidar` and `Camera` (another backend's systems go between the two
    /// sets).
    Cast,
}

impl Plugin for SensorsPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<CorePlugin>() {
            app.add_plugins(CorePlugin);
        }
        app.init_resource::<SensorBackend>();
        app.init_resource::<SensorConsumers>();
        let preset = app.world().get_resource::<Preset>().cloned().unwrap_or_default();
        app.insert_resource(SensorTables::from_preset(&preset));
        app.configure_sets(SimTick, (SensorSystems::Prepare, SensorSystems::Cast).chain().in_set(TickSystems::Sense));
        app.add_systems(SimTick, prepare_sensor_tables.in_set(SensorSystems::Prepare));
        app.add_systems(
            SimTick,
            (cast_lidar_rays.run_if(senses_on_cpu), render_cameras.run_if(senses_on_cpu)).in_set(SensorSystems::Cast),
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

/// An agent as the CPU systems see it: where it is, who reads its sensors, and one reading.
type Sensed<'w, R> =
    (&'w InEnv, &'w Pose, Option<&'w Driver>, Option<&'w SensorReadback>, Has<ExpertLabel>, Mut<'w, R>);

/// The agents of running episodes whose reading `R` someone reads (`wanted` picks that sensor
/// of a [`SensorReadback`]), with their map and pose.
fn read_and_running<'a, R: Component<Mutability = bevy_ecs::component::Mutable>>(
    readers: &SensorReaders,
    envs: &'a Query<(&CaveMap, &Episode)>,
    agents: &'a mut Query<Sensed<'_, R>>,
    wanted: fn(SensorReadback) -> bool,
) -> Vec<(&'a CaveMap, &'a Pose, Mut<'a, R>)> {
    let everyone = readers.everyone();
    agents
        .iter_mut()
        .filter(|(_, _, driver, declared, labelled, _)| wanted(readers.of(everyone, *driver, *labelled, *declared)))
        .filter_map(|(env, pose, _, _, _, reading)| Some((running_map(envs, env)?, pose, reading)))
        .collect()
}

/// Scans the [`Lidar`] of every agent whose environment's episode is running and whose LiDAR
/// someone reads ([`SensorReaders`]), in parallel (scheduled under [`SensorBackend::Cpu`]
/// only).
pub fn cast_lidar_rays(
    tables: Res<SensorTables>,
    readers: SensorReaders,
    envs: Query<(&CaveMap, &Episode)>,
    mut agents: Query<Sensed<'_, Lidar>>,
) {
    let Ok(scanner) = tables.lidar() else { return };
    let mut work = read_and_running(&readers, &envs, &mut agents, |r| r.lidar);
    work.par_iter_mut().with_min_len(MIN_AGENTS_PER_TASK).for_each(|(map, pose, lidar)| scanner.scan(map, pose, lidar));
}

/// Renders the [`Camera`] of every agent whose environment's episode is running and whose
/// camera someone reads ([`SensorReaders`]), in parallel (scheduled under
/// [`SensorBackend::Cpu`] only).
pub fn render_cameras(
    tables: Res<SensorTables>,
    readers: SensorReaders,
    envs: Query<(&CaveMap, &Episode)>,
    mut agents: Query<Sensed<'_, Camera>>,
) {
    let Ok(renderer) = tables.camera() else { return };
    let mut work = read_and_running(&readers, &envs, &mut agents, |r| r.camera);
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

    /// An agent whose sensors it reads itself.
    fn spawn_agent(app: &mut App, env: Entity, pose: Pose) -> Entity {
        spawn_reader(app, env, pose, SensorReadback::BOTH)
    }

    fn spawn_reader(app: &mut App, env: Entity, pose: Pose, reads: SensorReadback) -> Entity {
        app.world_mut().spawn((Agent, InEnv(env), pose, Lidar::default(), Camera::default(), reads)).id()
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

    #[test]
    fn only_what_someone_reads_is_sensed() {
        let mut app = test_app();
        let env = spawn_env(&mut app, 0, EpisodeStatus::Running);
        let nobody = app.world_mut().spawn((Agent, InEnv(env), pose(6), Lidar::default(), Camera::default())).id();
        let lidar_only = spawn_reader(&mut app, env, pose(7), SensorReadback::LIDAR);
        let camera_only = spawn_reader(&mut app, env, pose(8), SensorReadback::CAMERA);
        tick(&mut app);
        let sensed = |app: &App, agent| {
            let w = app.world();
            (w.get::<Lidar>(agent).unwrap().ranges.len(), w.get::<Camera>(agent).unwrap().pixels.len())
        };
        let image = 64 * 64 * 3;
        assert_eq!(sensed(&app, nobody), (0, 0), "no driver, no declaration: nobody reads it");
        assert_eq!(sensed(&app, lidar_only), (20, 0));
        assert_eq!(sensed(&app, camera_only), (0, image));
        // A driver that reads both (unknown to the App's registry: taken to read both), an expert
        // label, and an App-wide consumer each make the readings computed.
        let driven = app.world_mut().spawn((Agent, InEnv(env), pose(9), Lidar::default(), Camera::default())).id();
        cavenav_core::DriverAppExt::add_driver::<Marker>(&mut app, "reader", SensorReadback::BOTH);
        cavenav_core::set_driver(app.world_mut(), driven, "reader").unwrap();
        app.world_mut().entity_mut(lidar_only).insert(cavenav_core::ExpertLabel::default());
        tick(&mut app);
        assert_eq!(sensed(&app, driven), (20, image));
        assert_eq!(sensed(&app, lidar_only), (20, image), "labelled: the labeller reads both");
        assert_eq!(sensed(&app, nobody), (0, 0));
        app.world_mut().resource_mut::<SensorConsumers>().every_agent = SensorReadback::BOTH;
        tick(&mut app);
        assert_eq!(sensed(&app, nobody), (20, image));
    }

    #[derive(Component, Default)]
    struct Marker;

    #[test]
    fn the_cpu_systems_skip_themselves_under_another_backend() {
        let mut app = test_app();
        let env = spawn_env(&mut app, 0, EpisodeStatus::Running);
        let agent = spawn_agent(&mut app, env, pose(5));
        // Tick 1: another backend senses; the CPU systems leave the readings alone.
        app.insert_resource(SensorBackend::Gpu);
        tick(&mut app);
        assert_eq!(app.world().get::<Lidar>(agent), Some(&Lidar::default()));
        assert_eq!(app.world().get::<Camera>(agent), Some(&Camera::default()));
        // Tick 2: back on the CPU (as after a lost device), the agent is sensed.
        app.insert_resource(SensorBackend::Cpu);
        tick(&mut app);
        assert_eq!(app.world().get::<Lidar>(agent).unwrap().ranges.len(), 20);
        assert!(senses_on_cpu(None::<Res<SensorBackend>>), "no resource means the CPU");
    }

    #[test]
    fn readback_is_the_union_of_every_declaration() {
        use SensorReadback as R;
        let consumers = SensorConsumers::default();
        // A driver's own reads pass through.
        assert_eq!(consumers.readback(R::NONE, R::BOTH, false, None), R::BOTH);
        assert_eq!(consumers.readback(R::NONE, R::NONE, false, None), R::NONE, "no consumer, nothing read");
        // A labelled agent, an agent's own declaration, and everyone's share add up.
        assert_eq!(consumers.readback(R::NONE, R::NONE, true, None), R::BOTH);
        assert_eq!(consumers.readback(R::LIDAR, R::NONE, false, Some(R::CAMERA)), R::BOTH);
        assert_eq!(consumers.readback(R::NONE, R::NONE, false, Some(R::CAMERA)), R::CAMERA);
        let all = SensorConsumers::everything();
        assert_eq!(all.readback(all.every_running_agent(None), R::NONE, false, None), R::BOTH);
        // Recorded features: the built-ins read their own sensor, an unknown one both.
        let preset = Preset::paper();
        let builtin = ObservationFeatures::builtin(&preset);
        assert_eq!(consumers.every_running_agent(Some(&builtin)), R::BOTH);
        assert_eq!(consumers.every_running_agent(None), R::NONE);
        let mut custom = ObservationFeatures::empty();
        let spec = cavenav_core::FeatureSpec::new(
            "goal_distance",
            vec![1],
            cavenav_core::Dtype::F32,
            cavenav_core::FeatureKind::Vector,
            1.0,
        );
        custom.register(spec, |_| None).unwrap();
        assert_eq!(R::of_features(&custom), R::BOTH);
        assert_eq!(R::of_features(&ObservationFeatures::empty()), R::NONE);
        assert!(!R::NONE.any() && R::LIDAR.any());
    }
}
