//! The autonomous mode: a network drives, from the command line and inside a headless App.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use bevy_ecs::prelude::*;
use cavenav::prelude::*;
use cavenav::sim::RunSpec;
use cavenav_core::EpisodeStatus;
use cavenav_policy::{
    ImageData, InputBatch, ModelConfig, PolicyDriverPlugin, PolicyModel, PolicyNet,
};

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
fn short_preset(dir: &Path) -> PathBuf {
    let path = dir.join("short.toml");
    std::fs::write(&path, "[episode]\nmax_steps = 40\n").unwrap();
    path
}

fn cavenav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cavenav")).args(args).output().expect("the binary runs")
}

/// Runs `args`, expects a clean failure (non-zero exit, no panic), and returns stderr.
fn fails(args: &[&str]) -> String {
    let out = cavenav(args);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!out.status.success(), "{args:?} should fail; stderr: {err}");
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

#[test]
fn eval_with_a_policy_writes_a_report() {
    let dir = tempfile::tempdir().unwrap();
    let model = saved_model(dir.path(), &small_config(), 1);
    let preset = short_preset(dir.path());
    let json = dir.path().join("report.json");
    let args = [
        "eval", "--driver", "policy", "--model", model.to_str().unwrap(), "--suite", "test1",
        "--episodes", "2", "--envs", "2", "--preset", preset.to_str().unwrap(), "--json",
        json.to_str().unwrap(),
    ];
    let out = cavenav(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "eval failed: {stderr}");
    assert!(stderr.contains("policy:") && stderr.contains("`small`"), "{stderr}");
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["driver"], "policy");
    let results = report["suites"][0]["results"].as_array().unwrap();
    assert_eq!(results.len(), 2, "{report}");
    for r in results {
        let steps = r["steps"].as_u64().unwrap();
        assert!((1..=40).contains(&steps), "{r}");
    }
    // The same model and seed, with another number of environments: the same report.
    let json1 = dir.path().join("report1.json");
    let mut args1 = args;
    args1[10] = "1"; // --envs
    args1[14] = json1.to_str().unwrap(); // --json
    assert!(cavenav(&args1).status.success());
    let again: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json1).unwrap()).unwrap();
    assert_eq!(again["suites"][0]["results"], report["suites"][0]["results"]);
}

#[test]
fn render_with_a_policy_dumps_the_episode_eval_scores() {
    let dir = tempfile::tempdir().unwrap();
    let model = saved_model(dir.path(), &small_config(), 1);
    let preset = short_preset(dir.path());
    let (model, preset) = (model.to_str().unwrap(), preset.to_str().unwrap());
    let json = dir.path().join("report.json");
    let common = ["--driver", "policy", "--model", model, "--suite", "test1", "--preset", preset];
    let eval = [&["eval", "--episodes", "1", "--json", json.to_str().unwrap()], &common[..]].concat();
    assert!(cavenav(&eval).status.success());
    let report: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let steps = report["suites"][0]["results"][0]["steps"].as_u64().unwrap();
    let frames = dir.path().join("frames");
    let render = [&["render", "--episode", "0", "--steps", "100", "--out", frames.to_str().unwrap()], &common[..]].concat();
    let out = cavenav(&render);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "render failed: {stderr}");
    assert!(stderr.contains(&format!("after {steps} steps")), "eval said {steps} steps; render: {stderr}");
    let cameras = std::fs::read_dir(&frames).unwrap().filter(|e| {
        e.as_ref().unwrap().file_name().to_string_lossy().starts_with("camera_")
    });
    assert_eq!(cameras.count() as u64, steps, "one camera frame per step");
    // Without a model, a clear error.
    let err = fails(&["render", "--driver", "policy", "--suite", "test1", "--out", frames.to_str().unwrap()]);
    assert!(err.contains("--model"), "{err}");
}

#[test]
fn model_is_required_with_policy_and_refused_otherwise() {
    let err = fails(&["eval", "--driver", "policy", "--suite", "test1", "--episodes", "1"]);
    assert!(err.contains("--model"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    let model = saved_model(dir.path(), &small_config(), 1);
    let args = ["eval", "--driver", "expert", "--model", model.to_str().unwrap(), "--episodes", "1"];
    let err = fails(&args);
    assert!(err.contains("--model") && err.contains("policy") && err.contains("expert"), "{err}");
    let err = fails(&["eval", "--nudge-oscillation", "--suite", "test1", "--episodes", "1"]);
    assert!(err.contains("--nudge-oscillation"), "{err}");
    let err = fails(&["eval", "--contact-guard", "--suite", "test1", "--episodes", "1"]);
    assert!(err.contains("--contact-guard") && err.contains("--driver policy"), "{err}");
    // collect takes the same rules for its policy rollouts, and refuses them for the expert
    // before it writes anything.
    let out = dir.path().join("demos");
    let err = fails(&["collect", "--contact-guard", "--suite", "test1", "--episodes", "1", "--out", out.to_str().unwrap()]);
    assert!(err.contains("--contact-guard") && err.contains("--driver policy"), "{err}");
    assert!(!out.exists(), "nothing was written");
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
        let err = fails(&["eval", "--driver", "policy", "--model", path.to_str().unwrap(), "--suite", "test1", "--episodes", "1"]);
        assert!(err.contains(name) && err.contains("not a valid safetensors"), "{err}");
    }
    let missing = dir.path().join("absent.safetensors");
    let err = fails(&["eval", "--driver", "policy", "--model", missing.to_str().unwrap(), "--suite", "test1", "--episodes", "1"]);
    assert!(err.contains("absent.safetensors"), "{err}");
}

#[test]
fn a_model_for_other_sensors_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let config = ModelConfig { name: "ten_rays".into(), lidar_rays: 10, ..small_config() };
    let path = saved_model(dir.path(), &config, 1);
    let err = fails(&["eval", "--driver", "policy", "--model", path.to_str().unwrap(), "--suite", "test1", "--episodes", "1"]);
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
    let suite = cavenav::suites::resolve_suite("random", &preset).unwrap();
    let spec = RunSpec { preset: preset.clone(), suite, seed: 3, episodes: (0..6).collect(), envs: 6, driver: Driver::Policy };
    let model = PolicyModel::new(net.clone(), &preset).unwrap();
    let mut run = EvalRun::with_plugins(spec, |app| {
        app.insert_resource(model);
        app.add_plugins(PolicyDriverPlugin::default());
        app.init_resource::<Decisions>();
        app.add_systems(SimTick, copy_decisions.in_set(TickSystems::Record));
    });
    let mut seen = std::collections::BTreeSet::new();
    for tick in 0..12 {
        // Each tick: six agents sense, one batched forward pass decides for all of them.
        run.tick();
        let decisions = &run.app_mut().world().resource::<Decisions>().0;
        assert_eq!(decisions.len(), 6, "tick {tick}: every episode is still running");
        for (slot, lidar, camera, action) in decisions {
            let mut scan = lidar.ranges.clone();
            net.normalization().normalize_lidar(&mut scan);
            let alone = net
                .predict(&InputBatch { images: ImageData::U8(&camera.pixels), lidar: &scan })
                .unwrap();
            assert_eq!(action.label() as usize, alone.argmax(0), "tick {tick}, env {slot}");
            seen.insert(action.label());
        }
    }
    assert!(seen.len() > 1, "the network should not answer the same everywhere: {seen:?}");
}
