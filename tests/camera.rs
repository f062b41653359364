//! A frame dump's camera image is the authors' `virtualcamera.py` image of the same pose, pixel
//! for pixel: `render` writes what `cavenav_sensors::authors` computes from their formulas.

use bevy_ecs::prelude::*;
use cavenav_core::{Agent, CaveMap, InEnv, Pose, Preset, SensorChoice, Silent};
use cavenav_runs::suites::resolve_suite;
use cavenav_runs::{render, EvalRun, RenderSpec, RunSpec};
use cavenav_sensors::authors;

const SUITE: &str = "test2";
const EPISODE: u64 = 2;
const STEP: u32 = 600;

/// The agent's pose before tick `step` of the episode, and its map (goal included).
fn pose_and_map(step: u32) -> (Pose, CaveMap) {
    let preset = Preset::paper();
    let suite = resolve_suite(SUITE, &preset).unwrap();
    let spec = RunSpec { preset, suite, seed: 0, episodes: vec![EPISODE], envs: 1, driver: "expert".into() };
    let mut run = EvalRun::new(spec).unwrap();
    for _ in 0..step {
        run.tick().unwrap();
    }
    assert!(!run.is_done(), "the episode ended before step {step}");
    let world = run.app_mut().world_mut();
    let mut q = world.query_filtered::<(&Pose, &InEnv), With<Agent>>();
    let (pose, env) = q.single(world).unwrap();
    let (pose, env) = (*pose, env.0);
    (pose, world.get::<CaveMap>(env).unwrap().clone())
}

fn rendered_camera(sensors: SensorChoice) -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let spec = RenderSpec {
        suite: SUITE.into(),
        episode: EPISODE,
        steps: STEP + 1,
        every: STEP,
        scale: 1,
        sensors: Some(sensors),
        out: dir.path().to_path_buf(),
        ..RenderSpec::default()
    };
    let report = render(&spec, &Silent).unwrap();
    assert_eq!(report.frames, 2, "frames 0 and {STEP}");
    let png = image::open(dir.path().join(format!("camera_{STEP:05}.png"))).unwrap().to_rgb8();
    assert_eq!(png.dimensions(), (64, 64));
    png.into_raw()
}

fn assert_same(got: &[u8], want: &[u8], what: &str) {
    let differ = got.chunks(3).zip(want.chunks(3)).filter(|(a, b)| a != b).count();
    assert_eq!(differ, 0, "{what}: {differ} of 4096 pixels differ from the authors' image");
}

#[test]
fn a_rendered_camera_frame_is_the_authors_image() {
    let (pose, map) = pose_and_map(STEP);
    let want = authors::image(&map, &pose);
    // The pose sees a wall and, somewhere, background: the image is not trivially uniform.
    assert!(want.iter().any(|&v| v > 100) && want.contains(&0), "a degenerate view");
    assert_same(&rendered_camera(SensorChoice::Cpu), &want, "the CPU camera");
    // The GPU caster's frame (skipped loudly without an adapter, unless CAVENAV_REQUIRE_GPU=1).
    if cavenav_gpu::testing::gpu_or_skip("a_rendered_camera_frame_is_the_authors_image").is_some() {
        assert_same(&rendered_camera(SensorChoice::Gpu), &want, "the GPU camera");
    }
}
