//! The sensor extension point end to end, with the example beacon: its readings reach the
//! dataset, the policy's input and the frame dump, and a model that reads them refuses to load
//! in an App without the plugin, naming the feature.

use bevy_app::App;
use bevy_ecs::prelude::*;
use cavenav_beacon::{BeaconPlugin, OVERLAY_RGB};
use cavenav_core::{Action, Agent, FeatureValue, ObservationFeatures, Preset};
use cavenav_policy::{Checkpoint, InputRows, ModelConfig, PolicyDriverPlugin, PolicyModel, PolicyNet};
use cavenav_recorder::{Dataset, DatasetInfo, DatasetWriter, Recorder, RecorderPlugin};
use cavenav_runs::{EvalRun, RunSpec};

/// A small network on the paper's sensors plus the beacon: one stride-4 convolution.
fn beacon_config() -> ModelConfig {
    ModelConfig {
        name: "tiny_beacon".into(),
        conv_filters: vec![2],
        conv_stride: 4,
        lidar_widths: vec![8],
        head_widths: vec![8],
        previous_action: true,
        ..ModelConfig::paper()
    }
    .with_inputs(&["camera", "lidar", "beacon"])
}

/// The App's observation features with the beacon plugin added.
fn features_with_beacon(preset: &Preset) -> ObservationFeatures {
    let mut app = App::new();
    app.insert_resource(preset.clone());
    app.add_plugins(BeaconPlugin::default());
    app.world_mut().remove_resource::<ObservationFeatures>().expect("the plugin registers its feature")
}

/// `episodes` expert episodes of `test1` (seed 3) in an App with the beacon.
fn run_spec(preset: &Preset, episodes: u64, driver: &str) -> RunSpec {
    RunSpec {
        preset: preset.clone(),
        suite: cavenav_runs::suites::resolve_suite("test1", preset).unwrap(),
        seed: 3,
        episodes: (0..episodes).collect(),
        envs: 2,
        driver: driver.into(),
    }
}

/// A beacon network resolved against `features` (fresh weights).
fn beacon_net(features: &ObservationFeatures) -> PolicyNet {
    let (config, specs) = beacon_config().resolve(features.specs()).unwrap();
    let mut net = PolicyNet::init(&config, 1).unwrap();
    net.set_inputs(&specs).unwrap();
    net
}

#[test]
fn beacon_readings_reach_the_dataset_the_policy_input_and_the_frame_dump() {
    let preset = Preset::paper();
    let dir = tempfile::tempdir().unwrap();
    // Recording: the dataset's description comes from the App's features alone.
    let info = DatasetInfo::from_features(&preset, &features_with_beacon(&preset));
    let recorder = RecorderPlugin::new(DatasetWriter::create_or_append(dir.path(), &info).unwrap())
        .unwrap()
        .recording_all_agents();
    let mut run = EvalRun::with_plugins(run_spec(&preset, 2, "expert"), |app| {
        app.add_plugins((BeaconPlugin::default(), recorder));
    })
    .unwrap();
    while !run.is_done() {
        run.tick().unwrap();
    }
    run.app_mut().world_mut().resource_mut::<Recorder>().finish().unwrap();

    let dataset = Dataset::open(dir.path()).unwrap();
    let names: Vec<&str> = dataset.info().observations.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["camera", "lidar", "beacon"]);
    let text = std::fs::read_to_string(dir.path().join("meta/info.json")).unwrap();
    assert!(text.contains("\"name\": \"beacon\""), "info.json lists the feature: {text}");
    let episode = dataset.load_episode(0).unwrap();
    let heard: Vec<bool> = (0..episode.len())
        .map(|t| match episode.value("beacon", t) {
            Some(FeatureValue::F32(v)) => v[0] == 1.0,
            other => panic!("frame {t}: {other:?}"),
        })
        .collect();
    assert!(heard.last() == Some(&true), "the expert ends at the goal, well within range");

    // The policy's input: a recorded frame laid out for the network has the beacon's values
    // (normaliser 1) after the 20 LiDAR ranges, then the previous action.
    let net = beacon_net(&features_with_beacon(&preset));
    let layout = net.inputs();
    assert_eq!(layout.vector_len(), 20 + 4 + 3);
    let t = episode.len() - 1;
    let values: Vec<FeatureValue<'_>> = layout.specs().iter().map(|s| episode.value(&s.name, t).unwrap()).collect();
    let mut rows = InputRows::new(layout);
    layout.push(&mut rows, &values, Action::Left).unwrap();
    let Some(FeatureValue::F32(beacon)) = episode.value("beacon", t) else { unreachable!() };
    assert_eq!(&rows.batch().lidar[20..24], beacon);
    assert_eq!(&rows.batch().lidar[24..], [0.0, 1.0, 0.0]);

    // The policy driver reads the same values from the live agents: after a tick, each
    // agent's action is the network's choice on its sensed camera, LiDAR and beacon.
    let mut run = EvalRun::with_plugins(run_spec(&preset, 2, "policy"), |app| {
        app.add_plugins(BeaconPlugin::default());
        let features = ObservationFeatures::init(app.world_mut());
        let model = PolicyModel::for_features(net.clone(), &features, &preset).unwrap();
        app.insert_resource(model);
        app.add_plugins(PolicyDriverPlugin::default());
    })
    .unwrap();
    let agents: Vec<Entity> = {
        let world = run.app_mut().world_mut();
        world.query_filtered::<Entity, With<Agent>>().iter(world).collect()
    };
    let before: Vec<Action> = agents.iter().map(|&a| *run.app_mut().world().get::<Action>(a).unwrap()).collect();
    run.tick().unwrap();
    let world = run.app_mut().world();
    let features = world.resource::<ObservationFeatures>();
    for (&agent, &previous) in agents.iter().zip(&before) {
        let values: Vec<FeatureValue<'_>> = layout
            .specs()
            .iter()
            .map(|s| features.extract(features.index_of(&s.name).unwrap(), world.entity(agent)).unwrap().unwrap())
            .collect();
        let mut rows = InputRows::new(layout);
        layout.push(&mut rows, &values, previous).unwrap();
        let expected = net.predict(&rows.batch()).unwrap().argmax(0);
        assert_eq!(world.get::<Action>(agent).unwrap().label() as usize, expected);
    }

    // The frame dump draws the beacon's overlay (its range circle); without the plugin, not.
    let dump = |world: &World, agent| cavenav_runs::draw::agent_top_down(world, agent, &[], &preset, 8).unwrap();
    let beacon_pixels = |img: &image::RgbImage| img.pixels().filter(|p| p.0 == OVERLAY_RGB).count();
    assert!(beacon_pixels(&dump(world, agents[0])) > 100);
    let mut plain = EvalRun::new(run_spec(&preset, 1, "expert")).unwrap();
    plain.tick().unwrap();
    let world = plain.app_mut().world_mut();
    let agent = world.query_filtered::<Entity, With<Agent>>().iter(world).next().unwrap();
    assert_eq!(beacon_pixels(&dump(world, agent)), 0);
}

#[test]
fn without_the_plugin_a_model_that_reads_the_beacon_fails_to_load_by_name() {
    let preset = Preset::paper();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("beacon.safetensors");
    beacon_net(&features_with_beacon(&preset)).save(&path, &Default::default()).unwrap();
    let net = Checkpoint::load(&path).unwrap().net;
    assert_eq!(net.inputs().specs()[2], BeaconPlugin::feature_spec(), "the checkpoint keeps the feature's spec");

    // The CLI's check (the preset's built-in sensors), and an App without the plugin.
    let err = PolicyModel::new(net.clone(), &preset).unwrap_err().to_string();
    assert!(err.contains("`beacon`") && err.contains("camera, lidar") && err.contains("plugin"), "{err}");
    let mut run = EvalRun::new(run_spec(&preset, 1, "expert")).unwrap();
    let features = ObservationFeatures::init(run.app_mut().world_mut());
    let err = PolicyModel::for_features(net.clone(), &features, &preset).unwrap_err().to_string();
    assert!(err.contains("reads the observation feature `beacon`, which no sensor of this App provides"), "{err}");
    // With the plugin it loads.
    assert!(PolicyModel::for_features(net, &features_with_beacon(&preset), &preset).is_ok());
}
