//! The ECS plugin: the GPU system replaces the CPU systems and fills the same components with
//! the same values, tick by tick.

mod common;

use bevy_app::App;
use bevy_ecs::prelude::*;
use cavenav_core::{
    Agent, Camera, CaveMap, Environment, Episode, EpisodeStatus, InEnv, Lidar, Pose, Preset, SimTick, TickSystems,
};
use cavenav_gpu::{GpuSensorStatus, GpuSensors, GpuSensorsPlugin, SensorChoice};
use cavenav_sensors::{render_cameras, SensorsPlugin};
use common::{gpu_or_skip, pillar_map, Poses};
use glam::UVec2;

/// An app sensing with `gpu` (or with the CPU systems alone when `None`).
fn test_app(gpu: Option<GpuSensors>) -> App {
    let mut app = App::new();
    app.add_plugins(SensorsPlugin);
    if let Some(gpu) = gpu {
        app.insert_resource(gpu);
        app.add_plugins(GpuSensorsPlugin { choice: SensorChoice::Gpu });
    }
    app
}

/// Three environments on the pillar map (the third idle) with four agents each.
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
            agents.push(app.world_mut().spawn((Agent, InEnv(env), pose, Lidar::default(), Camera::default())).id());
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
        app.add_systems(SimTick, count_images.in_set(TickSystems::Sense).after(render_cameras));
        populate(&mut app);
        tick(&mut app);
        app
    };
    let (on_gpu, on_cpu) = (with_reader(Some(gpu)), with_reader(None));
    assert_eq!(on_gpu.world().resource::<Seen>().0, 8, "the reader ran after the GPU wrote the 8 running agents");
    // Names need bevy's debug feature: count instead. The GPU app has the CPU app's systems
    // less the two CPU sensor systems, plus its own.
    let systems = |app: &App| app.get_schedule(SimTick).unwrap().systems().unwrap().count();
    assert_eq!(systems(&on_gpu), systems(&on_cpu) - 2 + 1);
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
