//! The ECS side: choosing the backend, and the system that senses every running agent on the
//! GPU in one dispatch per tick.


use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::schedule::ScheduleCleanupPolicy;
use cavenav_core::{Camera, CaveMap, Environment, Episode, EpisodeStatus, InEnv, Lidar, Pose, SimTick, TickSystems};
use cavenav_sensors::{cast_lidar_rays, prepare_sensor_tables, render_cameras, SensorTables, SensorsPlugin};
use rayon::prelude::*;

use crate::cast::Want;
use crate::error::GpuError;
use crate::layout::AgentPose;
use crate::sensors::GpuSensors;
pub use cavenav_core::SensorChoice;

/// Opens the backend `choice` names and logs which one runs and why: `Ok(None)` is the CPU.
///
/// Errors only for [`SensorChoice::Gpu`] when no usable adapter opens.
pub fn open_backend(choice: SensorChoice) -> Result<Option<GpuSensors>, GpuError> {
    match choice {
        SensorChoice::Cpu => {
            tracing::info!("sensors: CPU (--sensors cpu)");
            Ok(None)
        }
        SensorChoice::Gpu => {
            let gpu = GpuSensors::new()?;
            tracing::info!("sensors: GPU on {} (--sensors gpu)", gpu.adapter());
            Ok(Some(gpu))
        }
        SensorChoice::Auto => match GpuSensors::new() {
            Ok(gpu) if gpu.adapter().is_software() => {
                tracing::info!(
                    "sensors: CPU (auto: the only adapter, {}, is a software rasteriser, slower than the CPU caster; \
                     --sensors gpu forces it)",
                    gpu.adapter()
                );
                Ok(None)
            }
            Ok(gpu) => {
                tracing::info!("sensors: GPU on {} (auto: an adapter with compute shaders was found)", gpu.adapter());
                Ok(Some(gpu))
            }
            Err(e) => {
                tracing::info!("sensors: CPU (auto: {e})");
                Ok(None)
            }
        },
    }
}

/// Why the GPU system sensed on the CPU instead, if it did (for logs and reports).
#[derive(Resource, Debug, Clone, Default, PartialEq)]
pub struct GpuSensorStatus {
    /// The GPU failed for good (device lost, timeout): every later tick senses on the CPU.
    pub failed: Option<GpuError>,
    /// The last tick sensed on the CPU for this reason (settings the GPU does not support, or
    /// a request that failed); cleared by a tick that ran on the GPU.
    pub cpu_reason: Option<String>,
    /// Ticks sensed on the GPU.
    pub gpu_ticks: u64,
    /// Ticks sensed on the CPU by this system.
    pub cpu_ticks: u64,
    /// The environment entity whose map each GPU map slot holds (slot = `Environment::slot`).
    slot_owners: Vec<Option<Entity>>,
}

/// Senses every running agent on the GPU, replacing the CPU systems of [`SensorsPlugin`]
/// (adding that plugin first if needed).
///
/// Resources: [`GpuSensors`] (taken as is when already inserted, e.g. from [`open_backend`];
/// otherwise opened per the plugin's [`SensorChoice`]) and [`GpuSensorStatus`]. When no GPU is
/// used (CPU chosen, or none found), the plugin adds nothing and the CPU systems stay.
///
/// Systems, in [`SimTick`] inside [`TickSystems::Sense`], after [`prepare_sensor_tables`]:
/// - [`cast_sensors_on_gpu`]: uploads the maps of environments whose map changed, then casts
///   the LiDAR and camera of every agent whose episode is running in one dispatch, and writes
///   the readings into their [`Lidar`] and [`Camera`]. If the GPU fails it logs why once and
///   senses on the CPU from then on, so a run never stops for it.
///
/// Systems ordered after `cast_lidar_rays` / `render_cameras` stay after this one.
#[derive(Clone, Copy, Debug)]
pub struct GpuSensorsPlugin {
    /// What to open when no [`GpuSensors`] resource is present.
    pub choice: SensorChoice,
}

impl Default for GpuSensorsPlugin {
    /// Tries the GPU, falling back to the CPU ([`SensorChoice::Auto`]).
    fn default() -> Self {
        Self { choice: SensorChoice::Auto }
    }
}

impl Plugin for GpuSensorsPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<SensorsPlugin>() {
            app.add_plugins(SensorsPlugin);
        }
        if !app.world().contains_resource::<GpuSensors>() {
            match open_backend(self.choice) {
                Ok(Some(gpu)) => {
                    app.insert_resource(gpu);
                }
                Ok(None) => return,
                Err(e) => {
                    tracing::error!("sensors: CPU, because the GPU asked for cannot be used: {e}");
                    return;
                }
            }
        }
        app.init_resource::<GpuSensorStatus>();
        take_over_cpu_sensor_systems(app);
        app.add_systems(
            SimTick,
            cast_sensors_on_gpu
                .in_set(TickSystems::Sense)
                .after(prepare_sensor_tables)
                .before(cast_lidar_rays)
                .before(render_cameras),
        );
    }
}

/// Removes the CPU sensor systems from [`SimTick`] (their system sets stay, so systems ordered
/// after them still run after the GPU system, which is ordered before those sets).
///
/// `SensorBackend` has no GPU variant yet; once it has, inserting `SensorBackend::Gpu` and
/// having the CPU systems skip themselves replaces this removal.
fn take_over_cpu_sensor_systems(app: &mut App) {
    for removed in [
        app.remove_systems_in_set(SimTick, cast_lidar_rays, ScheduleCleanupPolicy::RemoveSystemsOnly),
        app.remove_systems_in_set(SimTick, render_cameras, ScheduleCleanupPolicy::RemoveSystemsOnly),
    ] {
        if let Err(e) = removed {
            tracing::warn!("could not remove a CPU sensor system ({e}); both backends will sense");
        }
    }
}

/// One agent to sense: its pose and the components to fill.
struct Work<'w> {
    agent: AgentPose,
    map: &'w CaveMap,
    lidar: Option<Mut<'w, Lidar>>,
    camera: Option<Mut<'w, Camera>>,
}

/// Casts the sensors of every agent whose environment's episode is running: one upload per
/// changed map, one dispatch, one readback. See [`GpuSensorsPlugin`].
pub fn cast_sensors_on_gpu(
    mut gpu: ResMut<GpuSensors>,
    mut status: ResMut<GpuSensorStatus>,
    tables: Res<SensorTables>,
    envs: Query<(Entity, &Environment, Ref<CaveMap>, &Episode)>,
    mut agents: Query<(&InEnv, &Pose, Option<&mut Lidar>, Option<&mut Camera>)>,
) {
    let (lidar, camera) = (tables.lidar().ok(), tables.camera().ok());
    if lidar.is_none() && camera.is_none() {
        return;
    }
    let mut work: Vec<Work<'_>> = agents
        .iter_mut()
        .filter_map(|(env, pose, l, c)| {
            let (_, environment, map, episode) = envs.get(env.0).ok()?;
            (episode.status == EpisodeStatus::Running).then(|| Work {
                agent: AgentPose { map: environment.slot, pose: *pose },
                map: map.into_inner(),
                lidar: l.filter(|_| lidar.is_some()),
                camera: c.filter(|_| camera.is_some()),
            })
        })
        .collect();
    if work.is_empty() {
        return;
    }
    let on_gpu = match status.failed.clone() {
        Some(_) => Err(None),
        None => sense_on_gpu(&mut gpu, &mut status, &tables, &envs, &mut work).map_err(Some),
    };
    match on_gpu {
        Ok(()) => {
            status.gpu_ticks += 1;
            status.cpu_reason = None;
        }
        Err(error) => {
            if let Some(e) = error {
                let reason = e.to_string();
                if e.is_fatal() {
                    tracing::error!("GPU sensors failed ({reason}); sensing on the CPU from now on");
                    status.failed = Some(e);
                } else if status.cpu_reason.as_deref() != Some(reason.as_str()) {
                    tracing::warn!("GPU sensors cannot run this tick ({reason}); sensing on the CPU");
                }
                status.cpu_reason = Some(reason);
            }
            sense_on_cpu(&tables, &mut work);
            status.cpu_ticks += 1;
        }
    }
}

fn sense_on_gpu(
    gpu: &mut GpuSensors,
    status: &mut GpuSensorStatus,
    tables: &SensorTables,
    envs: &Query<(Entity, &Environment, Ref<CaveMap>, &Episode)>,
    work: &mut [Work<'_>],
) -> Result<(), GpuError> {
    gpu.configure(tables.lidar().ok(), tables.camera().ok())?;
    for (entity, environment, map, episode) in envs.iter() {
        if episode.status != EpisodeStatus::Running {
            continue;
        }
        let slot = environment.slot as usize;
        if status.slot_owners.len() <= slot {
            status.slot_owners.resize(slot + 1, None);
        }
        if map.is_changed() || status.slot_owners[slot] != Some(entity) || !gpu.has_map(environment.slot) {
            gpu.upload_map(environment.slot, &map)?;
            status.slot_owners[slot] = Some(entity);
        }
    }
    let want = Want { lidar: work.iter().any(|w| w.lidar.is_some()), camera: work.iter().any(|w| w.camera.is_some()) };
    let poses: Vec<AgentPose> = work.iter().map(|w| w.agent).collect();
    gpu.cast_par(&poses, want, work, |w, reading| {
        if let Some(lidar) = w.lidar.as_mut() {
            reading.lidar_into(lidar);
        }
        if let Some(camera) = w.camera.as_mut() {
            reading.camera_into(camera);
        }
    })?;
    Ok(())
}

/// The CPU systems' work, for ticks the GPU cannot take.
fn sense_on_cpu(tables: &SensorTables, work: &mut [Work<'_>]) {
    let (scanner, renderer) = (tables.lidar().ok(), tables.camera().ok());
    work.par_iter_mut().with_min_len(8).for_each(|w| {
        if let (Some(s), Some(out)) = (scanner, w.lidar.as_mut()) {
            s.scan(w.map, &w.agent.pose, out);
        }
        if let (Some(r), Some(out)) = (renderer, w.camera.as_mut()) {
            r.render(w.map, &w.agent.pose, out);
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choices_parse_from_the_command_line() {
        for c in [SensorChoice::Cpu, SensorChoice::Gpu, SensorChoice::Auto] {
            assert_eq!(c.name().parse::<SensorChoice>(), Ok(c));
        }
        assert_eq!("GPU".parse::<SensorChoice>(), Ok(SensorChoice::Gpu));
        let err = "cuda".parse::<SensorChoice>().unwrap_err();
        assert!(err.contains("cuda") && err.contains("cpu, gpu or auto"), "{err}");
    }

    #[test]
    fn a_lost_device_falls_back_to_the_cpu_for_good() {
        use cavenav_core::{Agent, Cell};
        let Some(gpu) = crate::testing::gpu_or_skip("a_lost_device_falls_back_to_the_cpu_for_good") else { return };
        let mut app = App::new();
        app.insert_resource(gpu);
        app.add_plugins(GpuSensorsPlugin { choice: SensorChoice::Gpu });
        let mut map = CaveMap::filled(20, 20, Cell::Free);
        map.set(15, 10, Cell::Wall);
        let episode = Episode { status: EpisodeStatus::Running, ..Default::default() };
        let env = app.world_mut().spawn((Environment { slot: 0 }, map.clone(), episode)).id();
        let pose = Pose { position: glam::Vec2::new(10.5, 10.5), heading_deg: 0.0 };
        let agent = app.world_mut().spawn((Agent, InEnv(env), pose, Lidar::default(), Camera::default())).id();
        // Tick 1 runs on the GPU.
        app.world_mut().run_schedule(SimTick);
        assert_eq!(app.world().resource::<GpuSensorStatus>().gpu_ticks, 1);
        // The device goes away; tick 2 still senses, on the CPU, and says why.
        app.world().resource::<GpuSensors>().gpu.device.destroy();
        app.world_mut().get_mut::<Pose>(agent).unwrap().heading_deg = 90.0;
        app.world_mut().run_schedule(SimTick);
        let status = app.world().resource::<GpuSensorStatus>().clone();
        assert!(status.failed.as_ref().is_some_and(GpuError::is_fatal), "{status:?}");
        assert_eq!((status.gpu_ticks, status.cpu_ticks), (1, 1));
        let preset = cavenav_core::Preset::paper();
        let mut want = Lidar::default();
        cavenav_sensors::scan_lidar(&map, &Pose { heading_deg: 90.0, ..pose }, &preset.lidar, &mut want).unwrap();
        assert_eq!(app.world().get::<Lidar>(agent), Some(&want));
        // Later ticks go straight to the CPU.
        app.world_mut().run_schedule(SimTick);
        assert_eq!(app.world().resource::<GpuSensorStatus>().cpu_ticks, 2);
    }

    #[test]
    fn the_cpu_choice_opens_nothing_and_keeps_the_cpu_systems() {
        let mut app = App::new();
        app.add_plugins(GpuSensorsPlugin { choice: SensorChoice::Cpu });
        assert!(app.is_plugin_added::<SensorsPlugin>());
        assert!(!app.world().contains_resource::<GpuSensors>());
        assert!(!app.world().contains_resource::<GpuSensorStatus>());
    }
}
