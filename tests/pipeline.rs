//! The pipeline end to end at a tiny scale: every artefact is written, the report holds all
//! four drivers, and the same spec gives the same bytes.

mod common;

use std::path::Path;

use cavenav_runs::{pipeline, train, Counts, PipelineSpec, Reflexes, Silent, TrainSpec};
use common::Log;

const TINY_MODEL: &str = "name = \"tiny\"\nconv_filters = [2]\nconv_stride = 4\nlidar_widths = [8]\nhead_widths = [8]\nprevious_action = true\n";

/// A tiny pipeline writing into `out`, its model config in `dir`.
fn tiny(dir: &Path, out: &Path) -> PipelineSpec {
    let model = dir.join("tiny.toml");
    std::fs::write(&model, TINY_MODEL).unwrap();
    PipelineSpec {
        out: out.to_path_buf(),
        model_config: model.display().to_string(),
        demos: "test1=2".parse().unwrap(),
        rollouts: "test1=1".parse().unwrap(),
        dagger_rounds: 1,
        epochs: 1,
        suites: vec!["test1".into()],
        episodes: 2,
        envs: 2,
        select_episodes: 2,
        ..PipelineSpec::default()
    }
}

#[test]
fn the_pipeline_writes_every_artefact_reproducibly() {
    let dir = tempfile::tempdir().unwrap();
    // The same spec twice (checkpoints record their datasets' paths, so the same out); the
    // first run is moved aside.
    let (out, a) = (dir.path().join("run"), dir.path().join("first"));
    let spec = tiny(dir.path(), &out);
    for round in 0..2 {
        let log = Log::default();
        let report = pipeline(&spec, &log).unwrap();
        assert!(log.text().contains("report in"), "says where the report is: {}", log.text());
        let names: Vec<&str> = report.drivers.iter().map(|d| d.name.as_str()).collect();
        assert_eq!(names, ["expert", "oracle", "bc", "dagger"]);
        if round == 0 {
            std::fs::rename(&out, &a).unwrap();
        }
    }
    let b = out;
    for file in ["bc.safetensors", "dagger.safetensors", "report.json", "report.md", "eval/dagger/report.md"] {
        let (x, y) = (std::fs::read(a.join(file)).unwrap(), std::fs::read(b.join(file)).unwrap());
        assert!(x == y, "{file} differs between two runs of the same spec");
    }
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(a.join("report.json")).unwrap()).unwrap();
    let names: Vec<&str> = json["drivers"].as_array().unwrap().iter().map(|d| d["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["expert", "oracle", "bc", "dagger"]);
    assert_eq!(json["settings"]["demos"], "test1=2");
    let md = std::fs::read_to_string(a.join("report.md")).unwrap();
    assert!(md.contains("| Driver | Map | Accuracy") && md.contains("DAgger x oracle"), "{md}");
    assert!(md.contains("which round") && md.contains("(kept)"), "the round is chosen on validation episodes: {md}");
    // The DAgger data carry the expert's labels.
    let info = std::fs::read_to_string(a.join("data/dagger/meta/info.json")).unwrap();
    assert!(info.contains("expert_action"), "{info}");
}

#[test]
fn the_contact_guard_drives_the_policies_unless_turned_off_and_is_named() {
    let dir = tempfile::tempdir().unwrap();
    for (reflexes, on) in [(Reflexes::default(), true), (Reflexes::NONE, false)] {
        let out = dir.path().join(format!("run-{on}"));
        let report =
            pipeline(&PipelineSpec { reflexes, select_episodes: 0, ..tiny(dir.path(), &out) }, &Silent).unwrap();
        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert_eq!(md.contains("with the contact guard, in DAgger's rollouts too"), on, "{md}");
        assert_eq!(
            md.contains("policy (bc.safetensors, guarded)") && md.contains("policy (dagger.safetensors, guarded)"),
            on,
            "{md}"
        );
        let guard = |name| report.driver(name).unwrap().policy.as_ref().unwrap().contact_guard;
        assert_eq!((guard("bc"), guard("dagger")), (on, on));
        assert!(report.driver("expert").unwrap().policy.is_none(), "the expert drives alone");
    }
}

#[test]
fn bad_pipeline_specs_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let err = "random=0".parse::<Counts>().unwrap_err().to_string();
    assert!(err.contains("random=0"), "{err}");
    let err = pipeline(&PipelineSpec { lr: 0.0, ..tiny(dir.path(), &out) }, &Silent).unwrap_err().to_string();
    assert!(err.contains("lr"), "{err}");
    assert!(!out.exists(), "nothing was written");
    let file = dir.path().join("file");
    std::fs::write(&file, "x").unwrap();
    let err = pipeline(&tiny(dir.path(), &file), &Silent).unwrap_err().to_string();
    assert!(err.contains("is a file"), "{err}");
}

#[test]
fn a_dagger_round_trains_as_a_fresh_train_run_would() {
    // The pipeline keeps the frames in memory between trainings and reads only the episodes each
    // round appended; a fresh `train` reads everything again.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let spec = PipelineSpec { dagger_rounds: 2, episodes: 1, select_episodes: 0, ..tiny(dir.path(), &out) };
    pipeline(&spec, &Silent).unwrap();
    let fresh = TrainSpec {
        data: vec![out.join("data/demos"), out.join("data/dagger")],
        init: Some(out.join("dagger-round1.safetensors")),
        epochs: 1,
        batch: 32,
        lr: 0.02,
        seed: 2,
        val: 0.05,
        out: out.join("fresh-round2.safetensors"),
        ..TrainSpec::default()
    };
    train(&fresh, &Silent).unwrap();
    let (a, b) = (std::fs::read(out.join("dagger-round2.safetensors")).unwrap(), std::fs::read(&fresh.out).unwrap());
    assert!(a == b, "round 2 of the pipeline and a fresh `train` on the same data differ");
}

#[test]
fn the_pipeline_removes_only_its_own_datasets() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    // A folder a person made, with files of theirs where the datasets go: nothing is deleted,
    // and the run stops before any work.
    std::fs::create_dir_all(out.join("data/demos")).unwrap();
    std::fs::write(out.join("data/notes.txt"), "mine").unwrap();
    std::fs::write(out.join("data/demos/keep.txt"), "mine").unwrap();
    let err = pipeline(&PipelineSpec { dagger_rounds: 0, ..tiny(dir.path(), &out) }, &Silent).unwrap_err().to_string();
    assert!(err.contains("no pipeline run made it"), "{err}");
    assert!(out.join("data/notes.txt").is_file() && out.join("data/demos/keep.txt").is_file());
    // A run in a fresh folder, then again: the second replaces the datasets it made and
    // leaves every other file alone.
    let fresh = dir.path().join("fresh");
    let spec = PipelineSpec { dagger_rounds: 0, select_episodes: 0, episodes: 1, ..tiny(dir.path(), &fresh) };
    pipeline(&spec, &Silent).unwrap();
    std::fs::write(fresh.join("data/notes.txt"), "mine").unwrap();
    pipeline(&spec, &Silent).unwrap();
    assert!(fresh.join("data/notes.txt").is_file());
    assert_eq!(common::episodes(&fresh.join("data/demos")), 2, "the demonstrations were replaced, not appended");
    // Every setting is checked before anything is written.
    let unchecked = dir.path().join("unchecked");
    let bad = PipelineSpec { suites: vec!["moon".into()], ..tiny(dir.path(), &unchecked) };
    assert!(pipeline(&bad, &Silent).unwrap_err().to_string().contains("moon"));
    assert!(!unchecked.exists(), "nothing was written");
}

#[test]
fn leave_one_out_trains_without_each_family_and_tests_on_it() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("tiny-memory.toml");
    std::fs::write(
        &model,
        "name = \"tiny-memory\"\ninputs = [\"memory\", \"lidar\"]\nimage_height = 32\nimage_width = 32\n\
         image_channels = 4\nconv_filters = [2]\nconv_stride = 4\nlidar_widths = [8]\nhead_widths = [8]\n",
    )
    .unwrap();
    let spec = cavenav_runs::LofoSpec {
        families: vec!["pinches".into(), "ramps".into()],
        demos: 1,
        rollouts: 1,
        pipeline: PipelineSpec {
            out: dir.path().join("lofo"),
            teacher: cavenav_runs::Teacher::Explorer,
            model_config: model.display().to_string(),
            dagger_rounds: 1,
            epochs: 1,
            episodes: 2,
            envs: 2,
            ..PipelineSpec::default()
        },
    };
    let report = cavenav_runs::lofo(&spec, &Silent).unwrap();
    let left_out: Vec<&str> = report.folds.iter().map(|f| f.left_out.as_str()).collect();
    assert_eq!(left_out, ["pinches", "ramps"]);
    for fold in &report.folds {
        let names: Vec<&str> = fold.drivers.iter().map(|d| d.name.as_str()).collect();
        assert_eq!(names, ["expert", "oracle", "explorer", "bc", "dagger"]);
        assert!(fold
            .drivers
            .iter()
            .all(|d| d.report.suites.len() == 1 && d.report.suites[0].summary.name == fold.left_out));
    }
    // Each fold trained on the other family only.
    let fold: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("lofo/pinches/report.json")).unwrap()).unwrap();
    assert_eq!(fold["settings"]["demos"], "ramps=1");
    assert_eq!(fold["settings"]["teacher"], "explorer");
    let md = std::fs::read_to_string(dir.path().join("lofo/report.md")).unwrap();
    assert!(md.contains("| left out | DAgger") && md.contains("| pinches |") && md.contains("| ramps |"), "{md}");
    // A family twice, or one alone, is refused before any work.
    let twice = cavenav_runs::LofoSpec { families: vec!["ramps".into(), "ramps".into()], ..spec.clone() };
    assert!(cavenav_runs::lofo(&twice, &Silent).unwrap_err().to_string().contains("twice"));
    let alone = cavenav_runs::LofoSpec { families: vec!["ramps".into()], ..spec };
    assert!(cavenav_runs::lofo(&alone, &Silent).unwrap_err().to_string().contains("at least two"));
}
