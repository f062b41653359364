//! Offscreen frame dumps of one episode: the camera and a top-down view, as PNG.

use bevy_ecs::change_detection::DetectChangesMut;
use bevy_ecs::prelude::With;
use cavenav_core::{Agent, Camera, EpisodeEnded, Pose, Progress, SensorOverlays};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

use crate::draw::{agent_top_down, camera_image};
use crate::error::{ensure, io};
use crate::eval::{DriverChoice, Reflexes};
use crate::sim::{EvalRun, RunSpec};
use crate::{assets, sensors, suites, Context, Result, SensorChoice};

/// One episode to draw: which, who drives, which frames, at what scale, where to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RenderSpec {
    /// Suite of the episode (`test1`, ..., or a map file).
    pub suite: String,
    /// Index of the episode within the suite (as in an evaluation).
    pub episode: u64,
    /// Who drives.
    pub driver: DriverChoice,
    /// The network that drives with [`DriverChoice::Policy`].
    pub model: Option<PathBuf>,
    /// The policy driver's rules.
    pub reflexes: Reflexes,
    /// Ticks to run at most (the episode may end sooner).
    pub steps: u32,
    /// Dump every N-th frame.
    pub every: u32,
    /// Master seed (as in an evaluation).
    pub seed: u64,
    /// Preset: a built-in name (`paper`) or a TOML file.
    pub preset: String,
    /// Sensor backend (`None`: the preset's).
    pub sensors: Option<SensorChoice>,
    /// Camera image scale (nearest neighbour), 1 to 64.
    pub scale: u32,
    /// Pixels per cell of the top-down view, 1 to 64.
    pub cell_px: u32,
    /// Output directory (created if missing).
    pub out: PathBuf,
}

impl Default for RenderSpec {
    fn default() -> Self {
        Self {
            suite: "test1".into(),
            episode: 0,
            driver: DriverChoice::Expert,
            model: None,
            reflexes: Reflexes::default(),
            steps: 200,
            every: 1,
            seed: 0,
            preset: "paper".into(),
            sensors: None,
            scale: 4,
            cell_px: 8,
            out: PathBuf::from("frames"),
        }
    }
}

/// What a render wrote.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RenderReport {
    /// Frames dumped (each a camera and a top-down PNG).
    pub frames: u32,
    /// Ticks run.
    pub ticks: u32,
    /// How the episode ended, if it did within `steps`.
    pub ended: Option<EpisodeEnded>,
}

/// Runs one episode and dumps its frames as `spec` says: `camera_NNNNN.png` and
/// `topdown_NNNNN.png` per dumped step.
pub fn render(spec: &RenderSpec, progress: &dyn Progress) -> Result<RenderReport> {
    ensure!(spec.steps >= 1, "steps must be at least 1");
    ensure!(spec.every >= 1, "every must be at least 1");
    ensure!((1..=64).contains(&spec.scale), "scale must be 1..=64");
    ensure!((1..=64).contains(&spec.cell_px), "cell px must be 1..=64");
    let preset = assets::load_preset(&spec.preset)?;
    let policy =
        crate::eval::policy_plugin(spec.driver, spec.model.as_deref(), spec.reflexes, &preset, None, progress)?;
    let suite = suites::resolve_suite(&spec.suite, &preset)?;
    let backend = sensors::resolve(spec.sensors, &preset);
    sensors::check(backend, progress)?;
    std::fs::create_dir_all(&spec.out).map_err(io(format!("cannot create {}", spec.out.display())))?;
    let run_spec = RunSpec {
        preset: preset.clone(),
        suite,
        seed: spec.seed,
        episodes: vec![spec.episode],
        envs: 1,
        driver: spec.driver.name().to_string(),
    };
    let mut run = EvalRun::with_plugins(run_spec, |app| {
        sensors::add(app, backend);
        spec.driver.add_to(app);
        // The dump reads every sensor of every agent, whoever drives it.
        app.world_mut().resource_mut::<cavenav_sensors::SensorConsumers>().every_agent =
            cavenav_sensors::SensorReadback::BOTH;
        // Every sensor's overlay: the built-in ones unless a plugin registered others first.
        SensorOverlays::init(app.world_mut());
        if let Some(policy) = &policy {
            policy.add_to(app);
        }
    })?;
    let mut path = Vec::new();
    let (mut frames, mut ticks) = (0, 0);
    progress.start("render", u64::from(spec.steps));
    for step in 0..spec.steps {
        let pose = agent_pose(&mut run);
        path.push(pose.position);
        run.tick()?;
        ticks += 1;
        if step % spec.every == 0 {
            dump_frame(&mut run, spec, &preset, pose, &path, step)?;
            frames += 1;
        }
        progress.update(u64::from(step) + 1, None);
        if run.is_done() {
            break;
        }
    }
    progress.finish();
    let ended = run.into_results().into_iter().next();
    Ok(RenderReport { frames, ticks, ended })
}

fn agent_pose(run: &mut EvalRun) -> Pose {
    let world = run.app_mut().world_mut();
    let mut q = world.query_filtered::<&Pose, With<Agent>>();
    *q.single(world).expect("render runs one agent")
}

fn dump_frame(
    run: &mut EvalRun,
    spec: &RenderSpec,
    preset: &cavenav_core::Preset,
    pose: Pose,
    path: &[glam::Vec2],
    step: u32,
) -> Result<()> {
    let world = run.app_mut().world_mut();
    let mut q = world.query_filtered::<(bevy_ecs::entity::Entity, &Camera), With<Agent>>();
    let (agent, camera) = q.single(world).expect("render runs one agent");
    let camera = camera.clone();
    let cam_file = spec.out.join(format!("camera_{step:05}.png"));
    let image = match gpu_frame(world, pose, &camera)? {
        Some(frame) => frame,
        None => camera,
    };
    camera_image(&image, spec.scale).save(&cam_file).with_context(|| format!("cannot write {}", cam_file.display()))?;
    let top_file = spec.out.join(format!("topdown_{step:05}.png"));
    // The readings were sensed at `pose`, before the tick moved the agent: overlays read the
    // agent's `Pose`, so it is set back to `pose` while drawing (without change detection:
    // nothing happened to the simulation), then restored.
    let moved = set_pose_quietly(world, agent, pose);
    let view = agent_top_down(world, agent, path, preset, spec.cell_px);
    set_pose_quietly(world, agent, moved);
    view.context("the agent has no map")?
        .save(&top_file)
        .with_context(|| format!("cannot write {}", top_file.display()))?;
    Ok(())
}

/// With the GPU backend active, the camera frame rendered offscreen on the GPU at `pose`
/// (into a texture, copied out: `GpuSensors::frames`), checked against what the cast read
/// back into the component; `None` on the CPU backend.
fn gpu_frame(world: &mut bevy_ecs::world::World, pose: Pose, sensed: &Camera) -> Result<Option<Camera>> {
    let on_gpu = world.get_resource::<cavenav_sensors::SensorBackend>() == Some(&cavenav_sensors::SensorBackend::Gpu);
    let Some(mut gpu) = world.get_resource_mut::<cavenav_gpu::GpuSensors>().filter(|_| on_gpu) else {
        return Ok(None);
    };
    // One environment: its map is slot 0.
    let frames = gpu.frames(&[cavenav_gpu::AgentPose { map: 0, pose }]).context("GPU frame dump")?;
    let frame = frames.into_iter().next().context("the GPU returned no frame")?;
    let camera = Camera { width: frame.width(), height: frame.height(), pixels: frame.into_raw() };
    if camera != *sensed {
        tracing::warn!("the GPU's offscreen frame differs from the camera it cast this tick");
    }
    Ok(Some(camera))
}

/// Sets `agent`'s pose without marking it changed; returns the pose it had.
fn set_pose_quietly(world: &mut bevy_ecs::world::World, agent: bevy_ecs::entity::Entity, pose: Pose) -> Pose {
    match world.get_mut::<Pose>(agent) {
        Some(mut current) => std::mem::replace(current.bypass_change_detection(), pose),
        None => pose,
    }
}
