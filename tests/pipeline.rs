//! `cavenav pipeline` end to end at a tiny scale: every artefact is written, the report holds
//! all four drivers, and the same flags give the same bytes.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const TINY_MODEL: &str = "name = \"tiny\"\nconv_filters = [2]\nconv_stride = 4\nlidar_widths = [8]\nhead_widths = [8]\nprevious_action = true\n";

fn cavenav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cavenav")).args(args).output().expect("the binary runs")
}

/// Writes the tiny model config into `dir`.
fn tiny_model(dir: &Path) -> PathBuf {
    let model = dir.join("tiny.toml");
    std::fs::write(&model, TINY_MODEL).unwrap();
    model
}

fn pipeline(out: &Path, model: &Path, extra: &[&str]) -> Output {
    let mut args = vec![
        "pipeline", "--out", out.to_str().unwrap(), "--model-config", model.to_str().unwrap(),
        "--demos", "test1=2", "--rollouts", "test1=1", "--dagger-rounds", "1", "--epochs", "1",
        "--suites", "test1", "--episodes", "2", "--envs", "2", "--select-episodes", "2",
    ];
    args.extend_from_slice(extra);
    cavenav(&args)
}

#[test]
fn the_pipeline_writes_every_artefact_reproducibly() {
    let dir = tempfile::tempdir().unwrap();
    let model = tiny_model(dir.path());
    // The same command twice (checkpoints record their datasets' paths, so the same --out);
    // the first run is moved aside.
    let (out, a) = (dir.path().join("run"), dir.path().join("first"));
    for round in 0..2 {
        let run = pipeline(&out, &model, &[]);
        let err = String::from_utf8_lossy(&run.stderr);
        assert!(run.status.success(), "{err}");
        assert!(err.contains("report in"), "says where the report is: {err}");
        if round == 0 {
            std::fs::rename(&out, &a).unwrap();
        }
    }
    let b = out;
    for file in ["bc.safetensors", "dagger.safetensors", "report.json", "report.md", "eval/dagger/report.md"] {
        let (x, y) = (std::fs::read(a.join(file)).unwrap(), std::fs::read(b.join(file)).unwrap());
        assert!(x == y, "{file} differs between two runs with the same flags");
    }
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(a.join("report.json")).unwrap()).unwrap();
    let names: Vec<&str> = json["drivers"].as_array().unwrap().iter().map(|d| d["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["expert", "oracle", "bc", "dagger"]);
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
    let model = tiny_model(dir.path());
    let guard = |json: &serde_json::Value, name: &str| {
        json["drivers"].as_array().unwrap().iter().find(|d| d["name"] == name).unwrap()["report"]["policy"]["contact_guard"].clone()
    };
    for (extra, on) in [(&[][..], true), (&["--no-contact-guard"][..], false)] {
        let out = dir.path().join(format!("run-{on}"));
        let run = pipeline(&out, &model, extra);
        assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
        let md = std::fs::read_to_string(out.join("report.md")).unwrap();
        assert_eq!(md.contains("with the contact guard, in DAgger's rollouts too"), on, "{md}");
        assert_eq!(md.contains("policy (bc.safetensors, guarded)") && md.contains("policy (dagger.safetensors, guarded)"), on, "{md}");
        let json: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        assert_eq!((guard(&json, "bc"), guard(&json, "dagger")), (serde_json::json!(on), serde_json::json!(on)));
        assert!(json["drivers"][0]["report"]["policy"].is_null(), "the expert drives alone");
    }
}

#[test]
fn bad_pipeline_flags_are_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let model = tiny_model(dir.path());
    let out = dir.path().join("run");
    let run = pipeline(&out, &model, &["--demos", "random=0"]);
    assert!(!run.status.success());
    let err = String::from_utf8_lossy(&run.stderr);
    assert!(err.contains("--demos") && !err.contains("panicked"), "{err}");
    assert!(!out.join("data").exists(), "nothing was collected");
    let file = dir.path().join("file");
    std::fs::write(&file, "x").unwrap();
    let run = pipeline(&file, &model, &[]);
    assert!(String::from_utf8_lossy(&run.stderr).contains("is a file"));
}

#[test]
fn a_dagger_round_trains_as_a_fresh_train_run_would() {
    // The pipeline keeps the frames in memory between trainings and reads only the episodes each
    // round appended; `cavenav train` in a new process reads everything again.
    let dir = tempfile::tempdir().unwrap();
    let model = tiny_model(dir.path());
    let out = dir.path().join("run");
    let run = cavenav(&[
        "pipeline", "--out", out.to_str().unwrap(), "--model-config", model.to_str().unwrap(),
        "--demos", "test1=2", "--rollouts", "test1=1", "--dagger-rounds", "2", "--epochs", "1",
        "--suites", "test1", "--episodes", "1", "--envs", "2",
    ]);
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let path = |name: &str| out.join(name).to_str().unwrap().to_string();
    let fresh = path("fresh-round2.safetensors");
    let (demos, dagger, init) = (path("data/demos"), path("data/dagger"), path("dagger-round1.safetensors"));
    let train = cavenav(&[
        "train", "--data", &demos, "--data", &dagger, "--init", &init, "--epochs", "1", "--batch", "32",
        "--lr", "0.02", "--seed", "2", "--val", "0.05", "--out", &fresh,
    ]);
    assert!(train.status.success(), "{}", String::from_utf8_lossy(&train.stderr));
    let (a, b) = (std::fs::read(path("dagger-round2.safetensors")).unwrap(), std::fs::read(&fresh).unwrap());
    assert!(a == b, "round 2 of the pipeline and a fresh `train` on the same data differ");
}
