//! The paper's sensors alone vs with the beacon: same demonstrations, same training budget and
//! seeds, evaluated on test1, test2, test3 and random.
//!
//! ```text
//! cargo run --release -p cavenav_beacon --example compare -- [DEMOS] [EPOCHS] [EPISODES] [OUT]
//! ```
//! Defaults: 60 noisy expert demonstrations on `random` (seed 1000, noise 0.2, recorded once
//! with the beacon's feature, so both networks learn from the same frames), model config
//! `fast` trained 3 epochs (batch 32, lr 0.02, seed 0) with inputs `camera, lidar` and
//! `camera, lidar, beacon`, and 200 evaluation episodes per suite (seed 0). Writes the
//! datasets, checkpoints and `compare.md` under OUT (default `target/beacon-compare`).

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use bevy_app::App;
use cavenav::cli::{run as run_cli, Cli};
use cavenav::sim::{EvalRun, RunSpec};
use cavenav_beacon::BeaconPlugin;
use cavenav_core::{Driver, ObservationFeatures, Outcome, Preset};
use cavenav_drivers::{DemoNoise, DemoNoisePlugin, ExpertLabelsPlugin};
use cavenav_policy::{Checkpoint, ModelConfig, PolicyDriverPlugin, PolicyModel};
use cavenav_recorder::{DatasetInfo, DatasetWriter, Recorder, RecorderPlugin};
use clap::Parser;

/// Master seed of the demonstrations (`cavenav collect`'s default).
const DEMO_SEED: u64 = 1000;
/// Master seed of the evaluation, the weights and the shuffles.
const SEED: u64 = 0;
/// The evaluation suites.
const SUITES: [&str; 4] = ["test1", "test2", "test3", "random"];
/// Environments side by side (results do not depend on it).
const ENVS: u32 = 64;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let number = |i: usize, default: u64| -> Result<u64> {
        args.get(i).map_or(Ok(default), |a| a.parse().with_context(|| format!("argument {}: `{a}` is not a count", i + 1)))
    };
    let (demos, epochs, episodes) = (number(0, 60)?, number(1, 3)?, number(2, 200)?);
    let out = PathBuf::from(args.get(3).map_or("target/beacon-compare", String::as_str));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let preset = cavenav::assets::load_preset("paper")?;

    let data = out.join("demos");
    if data.exists() {
        std::fs::remove_dir_all(&data).with_context(|| format!("cannot replace {}", data.display()))?;
    }
    collect(&preset, demos, &data)?;
    let mut table = vec![format!(
        "| sensors | {} |\n|---|{}",
        SUITES.join(" | "),
        SUITES.iter().map(|_| "---:|").collect::<String>()
    )];
    for (label, inputs) in [("camera + LiDAR (paper)", &["camera", "lidar"][..]), ("camera + LiDAR + beacon", &["camera", "lidar", "beacon"])] {
        let name = if inputs.len() == 2 { "fast" } else { "fast_beacon" };
        let checkpoint = train(&out, &data, name, inputs, epochs)?;
        let beacon = inputs.contains(&"beacon");
        let mut row = format!("| {label} |");
        for suite in SUITES {
            let (goals, total) = evaluate(&preset, &checkpoint, suite, episodes, beacon)?;
            eprintln!("{label}: {suite}: {goals}/{total}");
            row.push_str(&format!(" {:.1}% ({goals}/{total}) |", 100.0 * goals as f64 / total as f64));
        }
        table.push(row);
    }
    let report = format!(
        "{}\n\nSuccess rate over {episodes} episodes per suite (seed {SEED}); model `fast`, {epochs} epochs, \
         {demos} noisy expert demonstrations on `random` (seed {DEMO_SEED}, noise 0.2).\n",
        table.join("\n")
    );
    println!("{report}");
    std::fs::write(out.join("compare.md"), &report).context("writing compare.md")?;
    Ok(())
}

/// Records `episodes` noisy expert demonstrations on `random`, with the beacon's feature.
fn collect(preset: &Preset, episodes: u64, dir: &Path) -> Result<()> {
    // The dataset records exactly the App's features: ask an App with the sensor for them.
    let mut probe = App::new();
    probe.insert_resource(preset.clone());
    probe.add_plugins(BeaconPlugin::default());
    let features = probe.world().resource::<ObservationFeatures>();
    let info = DatasetInfo::from_features(preset, features).with_expert_labels();
    let recorder = RecorderPlugin::new(DatasetWriter::create_or_append(dir, &info)?)?.recording_all_agents();
    let spec = RunSpec {
        preset: preset.clone(),
        suite: cavenav::suites::resolve_suite("random", preset)?,
        seed: DEMO_SEED,
        episodes: (0..episodes).collect(),
        envs: ENVS,
        driver: Driver::Expert,
    };
    let mut run = EvalRun::with_plugins(spec, |app| {
        app.add_plugins(BeaconPlugin::default());
        app.add_plugins((DemoNoisePlugin(DemoNoise { rate: 0.2, window: 10 }), ExpertLabelsPlugin, recorder));
    });
    while !run.is_done() {
        run.tick();
    }
    let summary = run.app_mut().world_mut().resource_mut::<Recorder>().finish()?;
    eprintln!("demonstrations: {} episodes, {} frames", summary.episodes_written, summary.frames_written);
    Ok(())
}

/// Trains model config `fast` reading `inputs` with `cavenav train`; returns the checkpoint.
fn train(out: &Path, data: &Path, name: &str, inputs: &[&str], epochs: u64) -> Result<PathBuf> {
    let config = ModelConfig { name: name.into(), ..ModelConfig::fast() }.with_inputs(inputs);
    let config_file = out.join(format!("{name}.json"));
    std::fs::write(&config_file, serde_json::to_string_pretty(&config)?)?;
    let checkpoint = out.join(format!("{name}.safetensors"));
    let path = |p: &Path| p.to_string_lossy().into_owned();
    let epochs = epochs.to_string();
    let seed = SEED.to_string();
    let argv = [
        "cavenav", "train", "--data", &path(data), "--model-config", &path(&config_file), "--epochs", &epochs,
        "--batch", "32", "--lr", "0.02", "--seed", &seed, "--out", &path(&checkpoint),
    ];
    run_cli(Cli::try_parse_from(argv)?)?;
    Ok(checkpoint)
}

/// Runs the checkpoint on `episodes` episodes of `suite`; returns (goals reached, episodes).
fn evaluate(preset: &Preset, checkpoint: &Path, suite: &str, episodes: u64, beacon: bool) -> Result<(usize, usize)> {
    let net = Checkpoint::load(checkpoint)?.net;
    let spec = RunSpec {
        preset: preset.clone(),
        suite: cavenav::suites::resolve_suite(suite, preset)?,
        seed: SEED,
        episodes: (0..episodes).collect(),
        envs: ENVS,
        driver: Driver::Policy,
    };
    let mut loaded = Ok(());
    let run = EvalRun::with_plugins(spec, |app| {
        if beacon {
            app.add_plugins(BeaconPlugin::default());
        }
        // The model is checked against the sensors of this App, plugins included.
        let features = ObservationFeatures::init(app.world_mut());
        match PolicyModel::for_features(net, &features, preset) {
            Ok(model) => {
                app.insert_resource(model);
            }
            Err(e) => loaded = Err(e),
        }
        app.add_plugins(PolicyDriverPlugin::default());
    });
    if let Err(e) = loaded {
        bail!("{}: {e}", checkpoint.display());
    }
    let results = run.run(|_| {});
    Ok((results.iter().filter(|r| r.outcome == Outcome::Goal).count(), results.len()))
}
