//! The ECS plugin: the GPU system replaces the CPU systems and fills the same components with
//! the same values, tick by tick, for the agents whose sensors someone reads.

mod common;

use bevy_app::App;
use bevy_ecs::prelude::*;
use cavenav_core::{
    set_driver, Agent, Camera, CaveMap, DriverAppExt, Environment, Episode, EpisodeStatus, InEnv, Lidar,
    ObservationFeatures, Pose, Preset, SimTick, TickSystems,
};
use cavenav_gpu::{GpuSensorStatus, GpuSensors, GpuSensorsPlugin, SensorChoice};
use cavenav_sensors::{SensorConsumers, SensorReadback, SensorSystems, SensorsPlugin};

/// Stand-ins for the scripted drivers: `reader` reads both sensors (as the expert), `planner`
/// neither (as the oracle).
#[derive(Component, Default)]
struct Reader;
#[derive(Component, Default)]
struct Planner;
use common::{gpu_or_skip, pillar_map, Poses};
use glam::UVec2;

/// An app sensing with `gpu` (or with the CPU systems alone when `None`).
fn test_app(gpu: Option<GpuSensors>) -> App {
    let mut app = App::new();
    app.add_plugins(SensorsPlugin);
    app.add_driver::<Reader>("reader", SensorReadback::BOTH);
    app.add_driver::<Planner>("planner", SensorReadback::NONE);
    if let Some(gpu) = gpu {
        app.insert_resource(gpu);
        app.add_plugins(GpuSensorsPlugin { choice: SensorChoice::Gpu });
    }
    app
}

/// Three environments on the pillar map (the third idle) with four agents each, driven by a
/// driver that reads both sensors.
fn populate(app: &mut App) -> Vec<Entity> {
    let map = pillar_map();
    let mut poses = Poses::new(5);
    let mut agents = Vec::new();
    for slot in 0..3 {
        let status = if slot == 2 { EpisodeStatus::Idle } else { EpisodeStatus::Running };
        let episode = Episode { status, max_steps: 2000, ..Default::default() };
        let env = app.world_mut().spawn((Environment { slot }, map.clone(), episode)).id();
        for _ in 0..4 {
            let pose = poses.pose(&map);
            let components = (Agent, InEnv(env), pose, Lidar::default(), Camera::default());
            let agent = app.world_mut().spawn(components).id();
            set_driver(app.world_mut(), agent, "reader").unwrap();
            agents.push(agent);
        }
    }
    agents
}

fn readings(app: &App, agents: &[Entity]) -> Vec<(Lidar, Camera)> {
    agents
        .iter()
        .map(|a| (app.world().get::<Lidar>(*a).unwrap().clone(), app.world().get::<Camera>(*a).unwrap().clone()))
        .collect()
}

fn tick(app: &mut App) {
    app.world_mut().run_schedule(SimTick);
}

fn turn_everyone(app: &mut App) {
    let mut q = app.world_mut().query::<&mut Pose>();
    for mut p in q.iter_mut(app.world_mut()) {
        p.heading_deg += 5.0;
        p.position.x += 0.1;
    }
}

#[test]
fn gpu_ticks_give_the_cpu_readings() {
    let Some(gpu) = gpu_or_skip("gpu_ticks_give_the_cpu_readings") else { return };
    let (mut on_gpu, mut on_cpu) = (test_app(Some(gpu)), test_app(None));
    let (a, b) = (populate(&mut on_gpu), populate(&mut on_cpu));
    for t in 0..3 {
        // Tick t: both apps sense the same poses; then everyone turns and steps.
        tick(&mut on_gpu);
        tick(&mut on_cpu);
        assert_eq!(readings(&on_gpu, &a), readings(&on_cpu, &b), "tick {t}");
        turn_everyone(&mut on_gpu);
        turn_everyone(&mut on_cpu);
    }
    let status = on_gpu.world().resource::<GpuSensorStatus>();
    assert_eq!((status.gpu_ticks, status.cpu_ticks, status.failed.clone()), (3, 0, None));
    // Agents of the idle environment were not sensed.
    assert_eq!(readings(&on_gpu, &a[8..])[0], (Lidar::default(), Camera::default()));
    assert!(!readings(&on_gpu, &a[..1])[0].0.ranges.is_empty());
}

#[test]
fn the_cpu_systems_are_replaced_and_later_systems_see_gpu_readings() {
    let Some(gpu) = gpu_or_skip("the_cpu_systems_are_replaced_and_later_systems_see_gpu_readings") else { return };
    #[derive(Resource, Default)]
    struct Seen(usize);
    // A third-party sensor reader ordered after the CPU camera system, as the sensors crate
    // advises: it must still run after the GPU system.
    fn count_images(cams: Query<&Camera>, mut seen: ResMut<Seen>) {
        seen.0 = cams.iter().filter(|c| !c.pixels.is_empty()).count();
    }
    let with_reader = |gpu: Option<GpuSensors>| {
        let mut app = test_app(gpu);
        app.init_resource::<Seen>();
        app.add_systems(SimTick, count_images.in_set(TickSystems::Sense).after(SensorSystems::Cast));
        populate(&mut app);
        tick(&mut app);
        app
    };
    let (on_gpu, on_cpu) = (with_reader(Some(gpu)), with_reader(None));
    assert_eq!(on_gpu.world().resource::<Seen>().0, 8, "the reader ran after the GPU wrote the 8 running agents");
    // Names need bevy's debug feature: count instead. The GPU app has the CPU app's systems
    // (which skip themselves under the GPU backend) plus its own.
    let systems = |app: &App| app.get_schedule(SimTick).unwrap().systems().unwrap().count();
    assert_eq!(systems(&on_gpu), systems(&on_cpu) + 1);
}

#[test]
fn a_new_episode_map_is_uploaded_and_seen() {
    let Some(gpu) = gpu_or_skip("a_new_episode_map_is_uploaded_and_seen") else { return };
    let (mut on_gpu, mut on_cpu) = (test_app(Some(gpu)), test_app(None));
    let (a, b) = (populate(&mut on_gpu), populate(&mut on_cpu));
    tick(&mut on_gpu);
    tick(&mut on_cpu);
    // A new episode in environment 0: another goal, a wall in the middle.
    for app in [&mut on_gpu, &mut on_cpu] {
        let mut q = app.world_mut().query::<(&Environment, &mut CaveMap)>();
        for (env, mut map) in q.iter_mut(app.world_mut()) {
            if env.slot == 0 {
                map.set_goal(UVec2::new(6, 5));
                map.set(10, 8, cavenav_core::Cell::Wall);
            }
        }
    }
    tick(&mut on_gpu);
    tick(&mut on_cpu);
    assert_eq!(readings(&on_gpu, &a), readings(&on_cpu, &b));
}

#[test]
fn settings_the_gpu_cannot_render_fall_back_to_the_cpu() {
    let Some(gpu) = gpu_or_skip("settings_the_gpu_cannot_render_fall_back_to_the_cpu") else { return };
    let wide = |app: &mut App| app.world_mut().resource_mut::<Preset>().camera.width = 2048;
    let (mut on_gpu, mut on_cpu) = (test_app(Some(gpu)), test_app(None));
    wide(&mut on_gpu);
    wide(&mut on_cpu);
    let (a, b) = (populate(&mut on_gpu), populate(&mut on_cpu));
    tick(&mut on_gpu);
    tick(&mut on_cpu);
    assert_eq!(readings(&on_gpu, &a), readings(&on_cpu, &b));
    let status = on_gpu.world().resource::<GpuSensorStatus>().clone();
    assert_eq!((status.gpu_ticks, status.cpu_ticks), (0, 1));
    assert!(status.cpu_reason.as_deref().unwrap_or("").contains("camera.width"), "{status:?}");
    // Back to a width the GPU renders: the next tick runs on the GPU again.
    on_gpu.world_mut().resource_mut::<Preset>().camera.width = 64;
    on_cpu.world_mut().resource_mut::<Preset>().camera.width = 64;
    tick(&mut on_gpu);
    tick(&mut on_cpu);
    assert_eq!(readings(&on_gpu, &a), readings(&on_cpu, &b));
    assert_eq!(on_gpu.world().resource::<GpuSensorStatus>().gpu_ticks, 1);
}

/// One running environment on the pillar map with one agent per `(driver, declared readback)`.
fn consumers_app(app: &mut App, agents: &[(Option<&str>, Option<SensorReadback>)]) -> Vec<Entity> {
    let map = pillar_map();
    let mut poses = Poses::new(9);
    let episode = Episode { status: EpisodeStatus::Running, max_steps: 2000, ..Default::default() };
    let env = app.world_mut().spawn((Environment { slot: 0 }, map.clone(), episode)).id();
    agents
        .iter()
        .map(|(driver, declared)| {
            let mut agent =
                app.world_mut().spawn((Agent, InEnv(env), poses.pose(&map), Lidar::default(), Camera::default()));
            if let Some(r) = declared {
                agent.insert(*r);
            }
            let agent = agent.id();
            if let Some(d) = driver {
                set_driver(app.world_mut(), agent, d).unwrap();
            }
            agent
        })
        .collect()
}

#[test]
fn only_consumed_readings_are_read_back_and_they_are_the_cpus() {
    let Some(gpu) = gpu_or_skip("only_consumed_readings_are_read_back_and_they_are_the_cpus") else { return };
    let kinds = [
        // 0: nobody reads it; 1: a LiDAR reader declared itself; 2: the driver reads both;
        // 3: a viewer of the planner's camera; 4: no driver, no consumer.
        (Some("planner"), None),
        (None, Some(SensorReadback::LIDAR)),
        (Some("reader"), None),
        (Some("planner"), Some(SensorReadback::CAMERA)),
        (None, None),
    ];
    let (mut on_gpu, mut on_cpu) = (test_app(Some(gpu)), test_app(None));
    let (a, b) = (consumers_app(&mut on_gpu, &kinds), consumers_app(&mut on_cpu, &kinds));
    for app in [&mut on_gpu, &mut on_cpu] {
        tick(app);
    }
    let (gpu, cpu) = (readings(&on_gpu, &a), readings(&on_cpu, &b));
    let none = (Lidar::default(), Camera::default());
    assert_eq!(gpu[0], none, "the unread oracle agent got no readback");
    assert_eq!(gpu[4], none, "the agent without consumers got no readback");
    assert_eq!(gpu[1], (cpu[1].0.clone(), Camera::default()), "only the LiDAR came back");
    assert_eq!(gpu[2], cpu[2], "the reader's agent got exactly the CPU's readings");
    assert_eq!(gpu[3], (Lidar::default(), cpu[3].1.clone()), "only the camera came back");
    let status = on_gpu.world().resource::<GpuSensorStatus>();
    assert_eq!((status.gpu_ticks, status.read_back), (1, (2, 2)));
    // Tick 2: unread agents' components are not even touched, so change detection stays
    // meaningful (spawning marked every camera changed; clear that first).
    on_gpu.world_mut().clear_trackers();
    tick(&mut on_gpu);
    let mut changed = on_gpu.world_mut().query_filtered::<Entity, Changed<Camera>>();
    let mut written: Vec<Entity> = changed.iter(on_gpu.world()).collect();
    written.sort();
    let mut readers = vec![a[2], a[3]];
    readers.sort();
    assert_eq!(written, readers, "only the camera readers' images were written");
}

#[test]
fn a_tick_nobody_reads_dispatches_nothing() {
    let Some(gpu) = gpu_or_skip("a_tick_nobody_reads_dispatches_nothing") else { return };
    let mut app = test_app(Some(gpu));
    let agents = consumers_app(&mut app, &[(Some("planner"), None), (None, None)]);
    tick(&mut app);
    let status = app.world().resource::<GpuSensorStatus>();
    assert_eq!((status.gpu_ticks, status.unread_ticks, status.read_back), (0, 1, (0, 0)));
    assert_eq!(readings(&app, &agents)[0], (Lidar::default(), Camera::default()));
}

#[test]
fn app_wide_consumers_read_every_agent() {
    if gpu_or_skip("app_wide_consumers_read_every_agent").is_none() {
        return;
    }
    let kinds = [(Some("planner"), None), (None, None)];
    // A recorder's observation features (camera and LiDAR) make every agent read, and so does
    // a frame dump declaring `every_agent`.
    let setups: [fn(&mut App); 2] = [
        |app| {
            ObservationFeatures::init(app.world_mut());
        },
        |app| app.world_mut().resource_mut::<SensorConsumers>().every_agent = SensorReadback::BOTH,
    ];
    for setup in setups {
        let (mut on_gpu, mut on_cpu) = (test_app(Some(GpuSensors::new().unwrap())), test_app(None));
        // The CPU systems follow the same rules: they sense only what someone reads.
        setup(&mut on_gpu);
        setup(&mut on_cpu);
        let (a, b) = (consumers_app(&mut on_gpu, &kinds), consumers_app(&mut on_cpu, &kinds));
        tick(&mut on_gpu);
        tick(&mut on_cpu);
        assert_eq!(readings(&on_gpu, &a), readings(&on_cpu, &b));
        assert_eq!(on_gpu.world().resource::<GpuSensorStatus>().read_back, (2, 2));
    }
}
