//! The autonomous mode: a network drives, through the library and inside a headless App.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bevy_ecs::prelude::*;
use cavenav_runs::prelude::*;
use cavenav_runs::{render, Reflexes, RenderSpec};

use cavenav_core::EpisodeStatus;
use cavenav_policy::{ImageData, InputBatch, ModelConfig, PolicyDriverPlugin, PolicyModel, PolicyNet};
use common::Log;

/// A network with the paper's inputs (64 x 64 x 3 image, 20 LiDAR rays) that is cheap to run
/// in a debug build: one 4-filter convolution of stride 4, small dense layers.
fn small_config() -> ModelConfig {
    ModelConfig {
        name: "small".into(),
        conv_filters: vec![4],
        conv_stride: 4,
        lidar_widths: vec![8],
        head_widths: vec![8],
        ..ModelConfig::paper()
    }
}

/// Saves a freshly initialised network of `config` in `dir` and returns its path.
fn saved_model(dir: &Path, config: &ModelConfig, seed: u64) -> PathBuf {
    let path = dir.join(format!("{}.safetensors", config.name));
    let net = PolicyNet::init(config, seed).unwrap();
    net.save(&path, &BTreeMap::from([("test".to_string(), "policy".to_string())])).unwrap();
    path
}

/// The paper's preset with episodes of at most 40 steps, written to `dir`.
fn short_preset(dir: &Path) -> String {
    let path = dir.join("short.toml");
    std::fs::write(&path, "[episode]\nmax_steps = 40\n").unwrap();
    path.display().to_string()
}

/// A policy evaluation of `model` on test1.
fn policy_eval(model: &Path, episodes: u64) -> EvalSpec {
    EvalSpec {
        driver: DriverChoice::Policy,
        model: Some(model.to_path_buf()),
        suites: vec!["test1".into()],
        episodes,
        ..EvalSpec::default()
    }
}

#[test]
fn eval_with_a_policy_writes_a_report() {
    let dir = tempfile::tempdir().unwrap();
    let model = saved_model(dir.path(), &small_config(), 1);
    let spec = EvalSpec { envs: 2, preset: short_preset(dir.path()), ..policy_eval(&model, 2) };
    let log = Log::default();
    let report = evaluate(&spec, &log).unwrap();
    assert!(log.text().contains("policy:") && log.text().contains("`small`"), "{}", log.text());
    assert_eq!(report.driver, "policy");
    let info = report.policy.as_ref().unwrap();
    assert_eq!((info.checkpoint.as_str(), info.contact_guard), ("small.safetensors", true));
    let results = &report.suites[0].results;
    assert_eq!(results.len(), 2);
    assert!(results.iter().all(|r| (1..=40).contains(&r.steps)), "{results:?}");
    // The same model and seed, with another number of environments: the same results.
    let again = evaluate(&EvalSpec { envs: 1, ..spec }, &Silent).unwrap();
    assert_eq!(again.to_json(), report.to_json());
}

#[test]
fn render_with_a_policy_dumps_the_episode_eval_scores() {
    let dir = tempfile::tempdir().unwrap();
    let model = saved_model(dir.path(), &small_config(), 1);
    let preset = short_preset(dir.path());
    let report = evaluate(&EvalSpec { preset: preset.clone(), ..policy_eval(&model, 1) }, &Silent).unwrap();
    let steps = report.suites[0].results[0].steps;
    let frames = dir.path().join("frames");
    let spec = RenderSpec {
        suite: "test1".into(),
        driver: DriverChoice::Policy,
        model: Some(model),
        steps: 100,
        preset,
        out: frames.clone(),
        ..RenderSpec::default()
    };
    let rendered = render(&spec, &Silent).unwrap();
    assert_eq!(rendered.ended.map(|e| e.steps), Some(steps), "render runs the episode eval scored");
    let cameras = std::fs::read_dir(&frames)
        .unwrap()
        .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().starts_with("camera_"));
    assert_eq!(cameras.count() as u32, steps, "one camera frame per step");
    // Without a model, a clear error.
    let err = render(&RenderSpec { model: None, ..spec }, &Silent).unwrap_err().to_string();
    assert!(err.contains("model"), "{err}");
}

#[test]
fn models_and_reflexes_only_go_with_a_policy() {
    let dir = tempfile::tempdir().unwrap();
    let model = saved_model(dir.path(), &small_config(), 1);
    let refused = |spec: EvalSpec| evaluate(&spec, &Silent).unwrap_err().to_string();
    let err = refused(EvalSpec { model: None, ..policy_eval(&model, 1) });
    assert!(err.contains("needs a model"), "{err}");
    let err = refused(EvalSpec { driver: DriverChoice::Expert, ..policy_eval(&model, 1) });
    assert!(err.contains("model") && err.contains("expert"), "{err}");
    let nudged = Reflexes { nudge_oscillation: true, ..Reflexes::default() };
    let err = refused(EvalSpec { suites: vec!["test1".into()], reflexes: nudged, ..EvalSpec::default() });
    assert!(err.contains("oscillation nudge"), "{err}");
}

#[test]
fn a_corrupt_model_file_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let good = saved_model(dir.path(), &small_config(), 1);
    let bytes = std::fs::read(&good).unwrap();
    let cases = [
        ("garbage.safetensors", b"not a checkpoint at all".to_vec()),
        ("truncated.safetensors", bytes[..bytes.len() / 2].to_vec()),
    ];
    for (name, content) in cases {
        let path = dir.path().join(name);
        std::fs::write(&path, content).unwrap();
        let err = evaluate(&policy_eval(&path, 1), &Silent).unwrap_err().to_string();
        assert!(err.contains(name) && err.contains("not a valid safetensors"), "{err}");
    }
    let missing = dir.path().join("absent.safetensors");
    let err = evaluate(&policy_eval(&missing, 1), &Silent).unwrap_err().to_string();
    assert!(err.contains("absent.safetensors"), "{err}");
}

#[test]
fn a_model_for_other_sensors_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let config = ModelConfig { name: "ten_rays".into(), lidar_rays: 10, ..small_config() };
    let path = saved_model(dir.path(), &config, 1);
    let err = evaluate(&policy_eval(&path, 1), &Silent).unwrap_err().to_string();
    assert!(err.contains("ten_rays.safetensors"), "the file is named: {err}");
    assert!(err.contains("LiDAR rays: model 10, preset 20"), "the mismatch is named: {err}");
}

/// What the policy agents sensed and chose in the last tick, copied between Decide and Physics.
#[derive(Resource, Default)]
struct Decisions(Vec<(u32, Lidar, Camera, Action)>);

fn copy_decisions(
    mut out: ResMut<Decisions>,
    agents: Query<(&InEnv, &Lidar, &Camera, &Action), With<Agent>>,
    envs: Query<(&Environment, &Episode)>,
) {
    out.0.clear();
    for (in_env, lidar, camera, action) in &agents {
        let (env, episode) = envs.get(in_env.0).unwrap();
        if episode.status == EpisodeStatus::Running {
            out.0.push((env.slot, lidar.clone(), camera.clone(), *action));
        }
    }
}

#[test]
fn batched_decisions_equal_per_agent_predictions() {
    let net = PolicyNet::init(&small_config(), 4).unwrap();
    let mut preset = Preset::paper();
    preset.episode.max_steps = 30;
    let suite = cavenav_runs::suites::resolve_suite("random", &preset).unwrap();
    let spec = RunSpec {
        preset: preset.clone(),
        suite,
        seed: 3,
        episodes: (0..6).collect(),
        envs: 6,
        driver: "policy".into(),
    };
    let model = PolicyModel::new(net.clone(), &preset).unwrap();
    let mut run = EvalRun::with_plugins(spec, |app| {
        app.insert_resource(model);
        app.add_plugins(PolicyDriverPlugin::default());
        app.init_resource::<Decisions>();
        app.add_systems(SimTick, copy_decisions.in_set(TickSystems::Record));
    })
    .unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for tick in 0..12 {
        // Each tick: six agents sense, one batched forward pass decides for all of them.
        run.tick().unwrap();
        let decisions = &run.app_mut().world().resource::<Decisions>().0;
        assert_eq!(decisions.len(), 6, "tick {tick}: every episode is still running");
        for (slot, lidar, camera, action) in decisions {
            let mut scan = lidar.ranges.clone();
            net.normalization().normalize_lidar(&mut scan);
            let alone = net.predict(&InputBatch { images: ImageData::U8(&camera.pixels), lidar: &scan }).unwrap();
            assert_eq!(action.label() as usize, alone.argmax(0), "tick {tick}, env {slot}");
            seen.insert(action.label());
        }
    }
    assert!(seen.len() > 1, "the network should not answer the same everywhere: {seen:?}");
}
