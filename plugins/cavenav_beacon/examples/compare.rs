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

use anyhow::{Context, Result};
use bevy_app::App;
use cavenav_beacon::BeaconPlugin;
use cavenav_policy::ModelConfig;
use cavenav_runs::{CollectSpec, DriverChoice, EvalSpec, Silent, TrainSpec};

/// Master seed of the demonstrations (`cavenav collect`'s default).
const DEMO_SEED: u64 = 1000;
/// Master seed of the evaluation, the weights and the shuffles.
const SEED: u64 = 0;
/// The evaluation suites.
const SUITES: [&str; 4] = ["test1", "test2", "test3", "random"];

fn with_beacon(app: &mut App) {
    app.add_plugins(BeaconPlugin::default());
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let number = |i: usize, default: u64| -> Result<u64> {
        args.get(i)
            .map_or(Ok(default), |a| a.parse().with_context(|| format!("argument {}: `{a}` is not a count", i + 1)))
    };
    let (demos, epochs, episodes) = (number(0, 60)?, number(1, 3)?, number(2, 200)?);
    let out = PathBuf::from(args.get(3).map_or("target/beacon-compare", String::as_str));
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;

    let data = out.join("demos");
    if data.exists() {
        std::fs::remove_dir_all(&data).with_context(|| format!("cannot replace {}", data.display()))?;
    }
    // Recorded once with the beacon's feature, so both networks learn from the same frames.
    let demonstrations =
        CollectSpec { episodes: demos, seed: DEMO_SEED, noise: 0.2, out: data.clone(), ..CollectSpec::default() };
    cavenav_runs::collect_with(&demonstrations, &Silent, &with_beacon)?;
    let mut table = vec![format!(
        "| sensors | {} |\n|---|{}",
        SUITES.join(" | "),
        SUITES.iter().map(|_| "---:|").collect::<String>()
    )];
    for (label, inputs) in [
        ("camera + LiDAR (paper)", &["camera", "lidar"][..]),
        ("camera + LiDAR + beacon", &["camera", "lidar", "beacon"]),
    ] {
        let name = if inputs.len() == 2 { "fast" } else { "fast_beacon" };
        let checkpoint = train(&out, &data, name, inputs, epochs as usize)?;
        let spec = EvalSpec {
            driver: DriverChoice::Policy,
            model: Some(checkpoint),
            reflexes: cavenav_runs::Reflexes::NONE,
            suites: SUITES.iter().map(|s| s.to_string()).collect(),
            episodes,
            seed: SEED,
            ..EvalSpec::default()
        };
        // The model is checked against the sensors of the App, the beacon included.
        let report = if inputs.contains(&"beacon") {
            cavenav_runs::evaluate_with(&spec, &Silent, &with_beacon)?
        } else {
            cavenav_runs::evaluate(&spec, &Silent)?
        };
        let mut row = format!("| {label} |");
        for suite in &report.suites {
            let (goals, total) = (suite.summary.outcomes.goal, suite.summary.episodes);
            eprintln!("{label}: {}: {goals}/{total}", suite.summary.name);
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

/// Trains model config `fast` reading `inputs`; returns the checkpoint.
fn train(out: &Path, data: &Path, name: &str, inputs: &[&str], epochs: usize) -> Result<PathBuf> {
    let config = ModelConfig { name: name.into(), ..ModelConfig::fast() }.with_inputs(inputs);
    let config_file = out.join(format!("{name}.json"));
    std::fs::write(&config_file, serde_json::to_string_pretty(&config)?)?;
    let spec = TrainSpec {
        data: vec![data.to_path_buf()],
        model_config: Some(config_file.display().to_string()),
        epochs,
        batch: 32,
        lr: 0.02,
        seed: SEED,
        out: out.join(format!("{name}.safetensors")),
        ..TrainSpec::default()
    };
    Ok(cavenav_runs::train(&spec, &Silent)?.checkpoint)
}
