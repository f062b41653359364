//! The map memory and the exploring expert through the library: the explorer's reports do not
//! depend on environments or threads, it finds goals the paper's expert misses, its
//! demonstrations record the memory, a network reads it, and DAgger data get its labels.

mod common;

use cavenav_runs::{
    collect, evaluate, train, CollectSpec, DriverChoice, EvalReport, EvalSpec, Silent, Teacher, TrainSpec,
};

/// A network small enough to train in a blink on the 32 x 32 x 4 memory crop.
const TINY_MEMORY_MODEL: &str = "name = \"tiny-memory\"\ninputs = [\"memory\", \"lidar\"]\nimage_height = 32\n\
     image_width = 32\nimage_channels = 4\nconv_filters = [2]\nconv_stride = 2\nlidar_widths = [8]\nhead_widths = [8]\n";

fn explorer(suites: &[&str], episodes: u64, envs: u32) -> EvalReport {
    let spec = EvalSpec {
        driver: DriverChoice::Explorer,
        suites: suites.iter().map(|s| s.to_string()).collect(),
        episodes,
        envs,
        ..EvalSpec::default()
    };
    evaluate(&spec, &Silent).unwrap()
}

#[test]
fn the_explorers_results_do_not_depend_on_envs_or_threads() {
    let one = explorer(&["test2", "caves"], 4, 1);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(3).build().unwrap();
    let many = pool.install(|| explorer(&["test2", "caves"], 4, 4));
    assert_eq!(serde_json::to_string(&one).unwrap(), serde_json::to_string(&many).unwrap());
    assert_eq!(one.driver, "explorer");
}

#[test]
fn the_explorer_reaches_the_goals_of_a_pillar_panel() {
    // The paper's expert circles pillars (72% of 100 episodes); the explorer's memory knows
    // where it has been.
    let report = explorer(&["pillars"], 6, 3);
    let suite = &report.suites[0];
    assert_eq!(suite.summary.outcomes.goal, 6, "{:?}", suite.summary.outcomes);
}

#[test]
fn explorer_demonstrations_record_the_memory_and_a_network_learns_from_it() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("demos");
    let spec = CollectSpec {
        driver: DriverChoice::Explorer,
        suites: vec!["test1".into()],
        episodes: 2,
        envs: 2,
        noise: 0.2,
        teacher: Teacher::Explorer,
        out: data.clone(),
        ..CollectSpec::default()
    };
    let report = collect(&spec, &Silent).unwrap();
    assert_eq!(report.dataset_episodes, 2);
    let info = std::fs::read_to_string(data.join("meta/info.json")).unwrap();
    let info: serde_json::Value = serde_json::from_str(&info).unwrap();
    let names: Vec<&str> =
        info["observations"].as_array().unwrap().iter().map(|o| o["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["camera", "lidar", "memory"]);
    assert_eq!(info["observations"][2]["shape"], serde_json::json!([32, 32, 4]));
    assert!(info["labels"].as_array().unwrap().iter().any(|l| l == "expert_action"), "{info}");

    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, TINY_MEMORY_MODEL).unwrap();
    let trained = train(
        &TrainSpec {
            data: vec![data.clone()],
            model_config: Some(config.display().to_string()),
            epochs: 1,
            batch: 16,
            out: dir.path().join("policy.safetensors"),
            ..TrainSpec::default()
        },
        &Silent,
    )
    .unwrap();
    // The network drives with the memory it reads, and its rollouts get the explorer's labels.
    let eval = EvalSpec {
        driver: DriverChoice::Policy,
        model: Some(trained.checkpoint.clone()),
        suites: vec!["test1".into()],
        episodes: 1,
        envs: 1,
        ..EvalSpec::default()
    };
    let report = evaluate(&eval, &Silent).unwrap();
    assert_eq!(report.suites[0].results.len(), 1);
    let rollouts = CollectSpec {
        driver: DriverChoice::Policy,
        model: Some(trained.checkpoint),
        suites: vec!["test1".into()],
        episodes: 1,
        envs: 1,
        teacher: Teacher::Explorer,
        out: dir.path().join("dagger"),
        ..CollectSpec::default()
    };
    collect(&rollouts, &Silent).unwrap();
    let info = std::fs::read_to_string(dir.path().join("dagger/meta/info.json")).unwrap();
    assert!(info.contains("\"memory\"") && info.contains("expert_action"), "{info}");
}
