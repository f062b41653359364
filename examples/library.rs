//! cavenav as a library: evaluate the expert, record its demonstrations, train a network on
//! them and evaluate the network, all in-process. `cargo run --release --example library`
use cavenav_runs::prelude::*;

fn main() -> Result<(), cavenav_runs::Error> {
    let dir = std::env::temp_dir().join("cavenav-example");
    let _ = std::fs::remove_dir_all(&dir);
    let suites = vec!["test1".to_string(), "test2".to_string()];

    // The scripted expert on two of the paper's maps, 20 episodes each.
    let expert = evaluate(&EvalSpec { suites: suites.clone(), episodes: 20, ..EvalSpec::default() }, &Silent)?;
    print!("{}", expert.table());

    // 30 of its demonstrations on fresh winding maps, with exploration noise.
    let data = dir.join("demos");
    collect(&CollectSpec { episodes: 30, noise: 0.2, out: data.clone(), ..CollectSpec::default() }, &Silent)?;

    // Two epochs of the `fast` network on them.
    let spec = TrainSpec {
        data: vec![data],
        model_config: Some("fast".into()),
        epochs: 2,
        batch: 32,
        lr: 0.02,
        out: dir.join("bc.safetensors"),
        ..TrainSpec::default()
    };
    let trained = train(&spec, &Silent)?;
    println!("validation accuracy {:?}", trained.epochs.last().and_then(|e| e.val_accuracy));

    // The network drives the same episodes the expert drove.
    let policy = EvalSpec {
        driver: DriverChoice::Policy,
        model: Some(trained.checkpoint),
        suites,
        episodes: 20,
        ..EvalSpec::default()
    };
    print!("{}", evaluate(&policy, &Silent)?.table());
    Ok(())
}
