//! The ECS side: choosing the backend, and the system that senses every running agent on the
//! GPU in one dispatch per tick, reading back only what is consumed.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    Camera, CaveMap, Driver, Environment, Episode, EpisodeStatus, ExpertLabel, InEnv, Lidar, Pose, SensorReadback,
    SimTick, TickSystems,
};
use cavenav_sensors::{SensorBackend, SensorReaders, SensorSystems, SensorTables, SensorsPlugin};
use rayon::prelude::*;

use crate::cast::{Readback, Want};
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

/// What the GPU sensing system has done, and why it left the GPU if it did.
#[derive(Resource, Debug, Clone, Default, PartialEq)]
pub struct GpuSensorStatus {
    /// Why the GPU was given up for the rest of the run (device lost, hung, out of memory);
    /// [`SensorBackend`] is then `Cpu` and the CPU systems sense.
    pub failed: Option<GpuError>,
    /// The last tick sensed on the CPU for this reason (settings the GPU does not support, or
    /// a request that failed); cleared by a tick that ran on the GPU.
    pub cpu_reason: Option<String>,
    /// Ticks sensed on the GPU.
    pub gpu_ticks: u64,
    /// Ticks the GPU system sensed on the CPU for a reason of that tick ([`Self::cpu_reason`]).
    pub cpu_ticks: u64,
    /// Ticks with running agents none of whose sensors anyone reads: nothing was dispatched.
    pub unread_ticks: u64,
    /// Readings copied back from the GPU, summed over ticks: `(LiDAR scans, camera images)`.
    pub read_back: (u64, u64),
    /// The environment entity whose map each GPU map slot holds (slot = `Environment::slot`).
    slot_owners: Vec<Option<Entity>>,
}

/// Senses every running agent on the GPU in one dispatch per tick, in place of the CPU
/// systems of [`SensorsPlugin`] (adding that plugin first if needed).
///
/// Resources: [`GpuSensors`] (taken as is when already inserted, e.g. from [`open_backend`];
/// otherwise opened per the plugin's [`SensorChoice`]), [`SensorBackend::Gpu`] and
/// [`GpuSensorStatus`]. When no GPU is used (CPU chosen, or none found) the plugin adds
/// nothing but [`SensorBackend::Cpu`], and the CPU systems sense.
///
/// Systems, in [`SimTick`] inside [`TickSystems::Sense`], after [`prepare_sensor_tables`] and
/// before [`cast_lidar_rays`] / [`render_cameras`] (so systems ordered after those still see
/// this one's readings):
/// - [`cast_sensors_on_gpu`], under [`SensorBackend::Gpu`] only: uploads the maps of
///   environments whose map changed, casts the LiDAR and camera of every agent whose episode
///   is running in one dispatch, and copies back into [`Lidar`] / [`Camera`] only the readings
///   someone consumes this tick.
///
/// **Readback only where consumed.** An agent's readings come back when its
/// [`SensorReadback`] component, its [`Driver`]'s registration (expert, policy and teleop read
/// both sensors, the oracle neither; see [`Drivers`]), an [`ExpertLabel`], or the App's
/// [`ObservationFeatures`] (the recorder: every agent) say they are read. The batch is ordered
/// so that those agents form two ranges (images first), and only these leave the GPU: an
/// agent nobody reads costs its share of the dispatch and no copy, and its components are not
/// touched (no change detection fires). A tick where nobody reads anything dispatches nothing.
/// A consumer the rules do not know of (a frame dump, a viewer) declares itself with
/// [`SensorReadback`] on its agents or [`SensorConsumers::every_agent`](cavenav_sensors::SensorConsumers::every_agent).
///
/// **Failures.** A lost or hung device, a rejected command, or a buffer the device cannot hold
/// (out of memory, above `max_storage_buffer_binding_size`) switches [`SensorBackend`] to `Cpu`
/// for the rest of the run, logged once: the CPU systems sense that same tick on. Settings the
/// GPU caster does not support (a camera wider than 1024 columns) are sensed on the CPU by this
/// system, tick by tick, until the preset changes back.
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
                Ok(None) => {
                    app.insert_resource(SensorBackend::Cpu);
                    return;
                }
                Err(e) => {
                    tracing::error!("sensors: CPU, because the GPU asked for cannot be used: {e}");
                    app.insert_resource(SensorBackend::Cpu);
                    return;
                }
            }
        }
        app.insert_resource(SensorBackend::Gpu);
        app.init_resource::<GpuSensorStatus>();
        app.add_systems(
            SimTick,
            cast_sensors_on_gpu
                .run_if(senses_on_gpu)
                .in_set(GpuSensorSystems)
                .in_set(TickSystems::Sense)
                .after(SensorSystems::Prepare)
                .before(SensorSystems::Cast),
        );
    }
}

/// The system set of [`GpuSensorsPlugin`]: in [`TickSystems::Sense`], after
/// [`SensorSystems::Prepare`] and before [`SensorSystems::Cast`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct GpuSensorSystems;

/// Run condition of [`cast_sensors_on_gpu`]: true under [`SensorBackend::Gpu`].
pub fn senses_on_gpu(backend: Option<Res<SensorBackend>>) -> bool {
    backend.is_some_and(|b| *b == SensorBackend::Gpu)
}

/// One running agent: its pose, what is read of it, and the components to fill.
struct Work<'w> {
    agent: AgentPose,
    map: &'w CaveMap,
    read: SensorReadback,
    lidar: Option<Mut<'w, Lidar>>,
    camera: Option<Mut<'w, Camera>>,
}

impl Work<'_> {
    /// Place in the batch: images read first, then the LiDAR-only agents, unread ones last,
    /// so that both readbacks are one range each.
    fn batch_rank(&self) -> u8 {
        match (self.read.camera, self.read.lidar) {
            (true, false) => 0,
            (true, true) => 1,
            (false, true) => 2,
            (false, false) => 3,
        }
    }
}

/// An agent as the GPU system sees it.
type AgentItem<'w> = (
    &'w InEnv,
    &'w Pose,
    Option<&'w Driver>,
    Option<&'w SensorReadback>,
    Has<ExpertLabel>,
    Option<Mut<'w, Lidar>>,
    Option<Mut<'w, Camera>>,
);

/// Casts the sensors of every agent whose environment's episode is running: one upload per
/// changed map, one dispatch, one readback of what is consumed. See [`GpuSensorsPlugin`].
pub fn cast_sensors_on_gpu(
    gpu: Option<ResMut<GpuSensors>>,
    mut backend: ResMut<SensorBackend>,
    mut status: ResMut<GpuSensorStatus>,
    tables: Res<SensorTables>,
    readers: SensorReaders,
    envs: Query<(Entity, &Environment, Ref<CaveMap>, &Episode)>,
    mut agents: Query<AgentItem>,
) {
    let Some(mut gpu) = gpu else {
        give_up(&mut backend, &mut status, GpuError::BadRequest("the GpuSensors resource was removed".into()));
        return;
    };
    let (lidar, camera) = (tables.lidar().ok(), tables.camera().ok());
    if lidar.is_none() && camera.is_none() {
        return;
    }
    let everyone = readers.everyone();
    let mut work: Vec<Work<'_>> = agents
        .iter_mut()
        .filter_map(|(env, pose, driver, declared, labelled, l, c)| {
            let (_, environment, map, episode) = envs.get(env.0).ok()?;
            (episode.status == EpisodeStatus::Running).then(|| {
                let wanted = readers.of(everyone, driver, labelled, declared);
                let (l, c) = (l.filter(|_| lidar.is_some()), c.filter(|_| camera.is_some()));
                Work {
                    agent: AgentPose { map: environment.slot, pose: *pose },
                    map: map.into_inner(),
                    read: SensorReadback { lidar: wanted.lidar && l.is_some(), camera: wanted.camera && c.is_some() },
                    lidar: l,
                    camera: c,
                }
            })
        })
        .collect();
    if work.is_empty() {
        return;
    }
    if !work.iter().any(|w| w.read.any()) {
        status.unread_ticks += 1;
        return;
    }
    work.sort_by_key(Work::batch_rank);
    match sense_on_gpu(&mut gpu, &mut status, &tables, &envs, &mut work) {
        Ok(()) => {
            status.gpu_ticks += 1;
            status.cpu_reason = None;
        }
        Err(e) if e.is_fatal() || e.is_out_of_memory() => give_up(&mut backend, &mut status, e),
        Err(e) => {
            let reason = e.to_string();
            if status.cpu_reason.as_deref() != Some(reason.as_str()) {
                tracing::warn!("GPU sensors cannot run this tick ({reason}); sensing on the CPU");
            }
            status.cpu_reason = Some(reason);
            sense_on_cpu(&tables, &mut work);
            status.cpu_ticks += 1;
        }
    }
}

/// Switches the run to the CPU systems for good (they sense this same tick, being ordered
/// after the GPU system), saying why once.
fn give_up(backend: &mut SensorBackend, status: &mut GpuSensorStatus, error: GpuError) {
    tracing::error!("GPU sensors failed ({error}); sensing on the CPU for the rest of the run");
    *backend = SensorBackend::Cpu;
    status.cpu_reason = Some(error.to_string());
    status.failed = Some(error);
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
    // `work` is in batch order: images read first, then LiDAR-only, then unread.
    let count = |pick: fn(&SensorReadback) -> bool| work.iter().filter(|w| pick(&w.read)).count();
    let (cameras, lidars) = (count(|r| r.camera), count(|r| r.lidar));
    let camera_only = count(|r| r.camera && !r.lidar);
    let readback = Readback { lidar: camera_only..camera_only + lidars, camera: 0..cameras };
    let want = Want { lidar: lidars > 0, camera: cameras > 0 };
    let poses: Vec<AgentPose> = work.iter().map(|w| w.agent).collect();
    gpu.cast_par_readback(&poses, want, &readback, work, |w, reading| {
        if let Some(lidar) = w.lidar.as_mut().filter(|_| w.read.lidar) {
            reading.lidar_into(lidar);
        }
        if let Some(camera) = w.camera.as_mut().filter(|_| w.read.camera) {
            reading.camera_into(camera);
        }
    })?;
    status.read_back.0 += lidars as u64;
    status.read_back.1 += cameras as u64;
    Ok(())
}

/// The CPU systems' work, for ticks the GPU cannot take: every running agent, read or not
/// (as the CPU backend does).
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

    /// A 20 x 20 room with one wall cell, running, and an expert-driven agent at its centre.
    fn room_app(gpu: GpuSensors) -> (App, CaveMap, Entity, Pose) {
        use cavenav_core::{Agent, Cell};
        let mut app = App::new();
        app.insert_resource(gpu);
        app.add_plugins(GpuSensorsPlugin { choice: SensorChoice::Gpu });
        let mut map = CaveMap::filled(20, 20, Cell::Free);
        map.set(15, 10, Cell::Wall);
        let episode = Episode { status: EpisodeStatus::Running, ..Default::default() };
        let env = app.world_mut().spawn((Environment { slot: 0 }, map.clone(), episode)).id();
        let pose = Pose { position: glam::Vec2::new(10.5, 10.5), heading_deg: 0.0 };
        let components = (Agent, InEnv(env), pose, SensorReadback::BOTH, Lidar::default(), Camera::default());
        let agent = app.world_mut().spawn(components).id();
        (app, map, agent, pose)
    }

    /// The CPU caster's readings at `pose`.
    fn cpu_readings(map: &CaveMap, pose: &Pose) -> (Lidar, Camera) {
        let preset = cavenav_core::Preset::paper();
        let (mut lidar, mut camera) = (Lidar::default(), Camera::default());
        cavenav_sensors::scan_lidar(map, pose, &preset.lidar, &mut lidar).unwrap();
        cavenav_sensors::render_camera(map, pose, &preset.camera, &mut camera).unwrap();
        (lidar, camera)
    }

    fn readings(app: &App, agent: Entity) -> (Lidar, Camera) {
        (app.world().get::<Lidar>(agent).unwrap().clone(), app.world().get::<Camera>(agent).unwrap().clone())
    }

    #[test]
    fn a_lost_device_switches_the_backend_to_the_cpu_for_good() {
        let Some(gpu) = crate::testing::gpu_or_skip("a_lost_device_switches_the_backend_to_the_cpu_for_good") else {
            return;
        };
        let (mut app, map, agent, pose) = room_app(gpu);
        assert_eq!(*app.world().resource::<SensorBackend>(), SensorBackend::Gpu);
        // Tick 1 runs on the GPU.
        app.world_mut().run_schedule(SimTick);
        assert_eq!(app.world().resource::<GpuSensorStatus>().gpu_ticks, 1);
        assert_eq!(readings(&app, agent), cpu_readings(&map, &pose));
        // The device goes away; tick 2 still senses, with the CPU systems, and says why.
        app.world().resource::<GpuSensors>().gpu.device.destroy();
        let turned = Pose { heading_deg: 90.0, ..pose };
        *app.world_mut().get_mut::<Pose>(agent).unwrap() = turned;
        app.world_mut().run_schedule(SimTick);
        let status = app.world().resource::<GpuSensorStatus>().clone();
        assert!(status.failed.as_ref().is_some_and(GpuError::is_fatal), "{status:?}");
        assert_eq!(*app.world().resource::<SensorBackend>(), SensorBackend::Cpu);
        assert_eq!(readings(&app, agent), cpu_readings(&map, &turned));
        // Tick 3: the GPU system no longer runs; the CPU systems keep sensing.
        let again = Pose { heading_deg: 180.0, ..pose };
        *app.world_mut().get_mut::<Pose>(agent).unwrap() = again;
        app.world_mut().run_schedule(SimTick);
        let after = app.world().resource::<GpuSensorStatus>();
        assert_eq!((after.gpu_ticks, after.cpu_ticks), (1, 0));
        assert_eq!(readings(&app, agent), cpu_readings(&map, &again));
    }

    #[test]
    fn a_buffer_the_device_cannot_hold_falls_back_to_the_cpu() {
        if crate::testing::gpu_or_skip("a_buffer_the_device_cannot_hold_falls_back_to_the_cpu").is_none() {
            return;
        }
        // A fake small adapter: no buffer above 11 KiB, above the ray tables (10.2 KiB) and below
        // one 64 x 64 x 3 image.
        let tiny = crate::GpuOptions { max_buffer_bytes: Some(11264), ..Default::default() };
        let gpu = GpuSensors::with_options(&tiny).unwrap();
        let (mut app, map, agent, pose) = room_app(gpu);
        app.world_mut().run_schedule(SimTick);
        let status = app.world().resource::<GpuSensorStatus>().clone();
        let error = status.failed.clone().unwrap();
        assert!(matches!(error, GpuError::TooLarge { needed: 12288, limit: 11264, .. }), "{error}");
        let message = error.to_string();
        assert!(message.contains("one agent's image") && message.contains("11264 bytes"), "{message}");
        assert_eq!(*app.world().resource::<SensorBackend>(), SensorBackend::Cpu);
        assert_eq!(readings(&app, agent), cpu_readings(&map, &pose), "the CPU sensed the failed tick");
    }

    #[test]
    fn the_cpu_choice_opens_nothing_and_keeps_the_cpu_systems() {
        let mut app = App::new();
        app.add_plugins(GpuSensorsPlugin { choice: SensorChoice::Cpu });
        assert!(app.is_plugin_added::<SensorsPlugin>());
        assert!(!app.world().contains_resource::<GpuSensors>());
        assert!(!app.world().contains_resource::<GpuSensorStatus>());
        assert_eq!(*app.world().resource::<SensorBackend>(), SensorBackend::Cpu);
    }
}
