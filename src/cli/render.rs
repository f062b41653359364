//! `cavenav render`: offscreen frame dumps of one episode.

use anyhow::{bail, ensure, Context, Result};
use bevy_ecs::change_detection::DetectChangesMut;
use bevy_ecs::prelude::With;
use cavenav_core::{Agent, Camera, Pose, SensorOverlays};
use clap::Args;
use std::path::PathBuf;

use super::DriverArg;
use crate::draw::{agent_top_down, camera_image};
use crate::sim::{EvalRun, RunSpec};
use crate::{assets, suites};

/// Arguments of `cavenav render`.
#[derive(Args, Debug)]
pub struct RenderArgs {
    /// Suite of the episode (test1, test2, test3, random, caves, approach).
    #[arg(long, conflicts_with = "map", required_unless_present = "map")]
    pub suite: Option<String>,
    /// Index of the episode within the suite (as in `cavenav eval`).
    #[arg(long, default_value_t = 0)]
    pub episode: u64,
    /// A map file to run instead of a suite (its goal, or one drawn from the seed).
    #[arg(long, value_name = "FILE")]
    pub map: Option<PathBuf>,
    /// Who drives.
    #[arg(long, value_enum, default_value = "expert")]
    pub driver: DriverArg,
    /// The network that drives with `--driver policy` (a checkpoint, as in `cavenav eval`).
    #[arg(long, value_name = "FILE", required_if_eq("driver", "policy"))]
    pub model: Option<PathBuf>,
    #[command(flatten)]
    pub reflexes: super::eval::Reflexes,
    /// Frames to dump at most (the episode may end sooner).
    #[arg(long, default_value_t = 200)]
    pub steps: u32,
    /// Dump every N-th frame.
    #[arg(long, default_value_t = 1)]
    pub every: u32,
    /// Master seed (as in `cavenav eval`).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Preset: a built-in name (paper) or a TOML file.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Sensor backend: cpu, gpu (wgpu compute; an error without a GPU) or auto (a hardware GPU
    /// when there is one, else the CPU). The results are the same. Default: the preset's
    /// `sensors.backend` (cpu in `paper`).
    #[arg(long, value_name = "BACKEND")]
    pub sensors: Option<cavenav_gpu::SensorChoice>,
    /// Camera image scale (nearest neighbour).
    #[arg(long, default_value_t = 4)]
    pub scale: u32,
    /// Pixels per cell of the top-down view.
    #[arg(long, default_value_t = 8)]
    pub cell_px: u32,
    /// Output directory (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Runs `cavenav render`.
pub fn run(args: RenderArgs) -> Result<()> {
    ensure!(args.steps >= 1, "--steps must be at least 1");
    ensure!(args.every >= 1, "--every must be at least 1");
    ensure!((1..=64).contains(&args.scale), "--scale must be 1..=64");
    ensure!((1..=64).contains(&args.cell_px), "--cell-px must be 1..=64");
    let preset = assets::load_preset(&args.preset)?;
    let policy = super::eval::policy_plugin(args.driver, args.model.as_deref(), args.reflexes, &preset)?;
    let suite = match (&args.suite, &args.map) {
        (Some(name), None) => suites::resolve_suite(name, &preset)?,
        (None, Some(path)) => suites::resolve_suite(&path.to_string_lossy(), &preset)?,
        _ => bail!("give either --suite or --map"),
    };
    let sensors = super::resolve_sensors(args.sensors, &preset);
    super::check_sensors(sensors)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create {}", args.out.display()))?;
    let spec = RunSpec {
        preset: preset.clone(),
        suite,
        seed: args.seed,
        episodes: vec![args.episode],
        envs: 1,
        driver: args.driver.into(),
    };
    let mut run = EvalRun::with_plugins(spec, |app| {
        super::add_sensors(app, sensors);
        // The dump reads every sensor of every agent, whoever drives it.
        app.world_mut().resource_mut::<cavenav_sensors::SensorConsumers>().every_agent =
            cavenav_sensors::SensorReadback::BOTH;
        // Every sensor's overlay: the built-in ones unless a plugin registered others first.
        SensorOverlays::init(app.world_mut());
        if let Some((model, plugin)) = &policy {
            app.insert_resource(model.clone());
            app.add_plugins(plugin.clone());
        }
    });
    let mut path = Vec::new();
    let mut frames = 0;
    for step in 0..args.steps {
        let pose = agent_pose(&mut run);
        path.push(pose.position);
        run.tick();
        if step % args.every == 0 {
            dump_frame(&mut run, &args, &preset, pose, &path, step)?;
            frames += 1;
        }
        if run.is_done() {
            break;
        }
    }
    let results = run.into_results();
    match results.first() {
        Some(r) => eprintln!("episode ended: {:?} after {} steps", r.outcome, r.steps),
        None => eprintln!("episode still running after {} steps", args.steps),
    }
    eprintln!("wrote {frames} frames to {}", args.out.display());
    Ok(())
}

fn agent_pose(run: &mut EvalRun) -> Pose {
    let world = run.app_mut().world_mut();
    let mut q = world.query_filtered::<&Pose, With<Agent>>();
    *q.single(world).expect("render runs one agent")
}

fn dump_frame(
    run: &mut EvalRun,
    args: &RenderArgs,
    preset: &cavenav_core::Preset,
    pose: Pose,
    path: &[glam::Vec2],
    step: u32,
) -> Result<()> {
    let world = run.app_mut().world_mut();
    let mut q = world.query_filtered::<(bevy_ecs::entity::Entity, &Camera), With<Agent>>();
    let (agent, camera) = q.single(world).expect("render runs one agent");
    let camera = camera.clone();
    let cam_file = args.out.join(format!("camera_{step:05}.png"));
    let image = match gpu_frame(world, pose, &camera)? {
        Some(frame) => frame,
        None => camera,
    };
    camera_image(&image, args.scale)
        .save(&cam_file)
        .with_context(|| format!("cannot write {}", cam_file.display()))?;
    let top_file = args.out.join(format!("topdown_{step:05}.png"));
    // The readings were sensed at `pose`, before the tick moved the agent: overlays read the
    // agent's `Pose`, so it is set back to `pose` while drawing (without change detection:
    // nothing happened to the simulation), then restored.
    let moved = set_pose_quietly(world, agent, pose);
    let view = agent_top_down(world, agent, path, preset, args.cell_px);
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
