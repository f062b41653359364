//! Learning from demonstrations through the binary: `cavenav collect` records a dataset (and
//! continues it), `cavenav train` fits a tiny network to it, deterministically, and bad input
//! gets a clear message and a non-zero exit.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use cavenav_policy::Checkpoint;

/// A network small enough to train in a blink on 64x64x3 images: two stride-2 convolutions of
/// two filters (16x16x2 = 512 features), LiDAR 20 -> 8, head 8 -> 3.
const TINY_MODEL: &str =
    "name = \"tiny\"\nconv_filters = [2, 2]\nconv_stride = 2\nlidar_widths = [8]\nhead_widths = [8]\n";

fn cavenav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cavenav"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Runs `args`, expects success, returns (stdout, stderr).
fn succeeds(args: &[&str]) -> (String, String) {
    let out = cavenav(args);
    assert!(out.status.success(), "{args:?} failed: {}", text(&out.stderr));
    (text(&out.stdout), text(&out.stderr))
}

/// Runs `args`, expects failure without a panic, returns stderr.
fn fails(args: &[&str]) -> String {
    let out = cavenav(args);
    let err = text(&out.stderr);
    assert!(
        !out.status.success(),
        "{args:?} should fail; stdout: {}",
        text(&out.stdout)
    );
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

fn s(path: &Path) -> &str {
    path.to_str().expect("temp paths are UTF-8")
}

/// Lines of the episode index.
fn episodes(dataset: &Path) -> usize {
    std::fs::read_to_string(dataset.join("meta/episodes.jsonl"))
        .unwrap()
        .lines()
        .count()
}

/// A temp dir holding `tiny.toml` and a dataset `demos` of oracle episodes on test1:
/// `episodes` with seed 1000, and one more appended with seed 2000.
struct Fixture {
    dir: tempfile::TempDir,
}

impl Fixture {
    fn new(episodes_first: u64) -> Self {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("tiny.toml"), TINY_MODEL).unwrap();
        let fixture = Self { dir };
        let n = episodes_first.to_string();
        let data = fixture.data();
        succeeds(&[
            "collect",
            "--driver",
            "oracle",
            "--suite",
            "test1",
            "--episodes",
            &n,
            "--envs",
            "2",
            "--out",
            s(&data),
        ]);
        succeeds(&[
            "collect",
            "--driver",
            "oracle",
            "--suite",
            "test1",
            "--episodes",
            "1",
            "--seed",
            "2000",
            "--out",
            s(&data),
        ]);
        fixture
    }

    fn data(&self) -> PathBuf {
        self.dir.path().join("demos")
    }

    fn model(&self) -> PathBuf {
        self.dir.path().join("tiny.toml")
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// `cavenav train` on the fixture's dataset and model, plus `extra` flags.
    fn train_args<'a>(&'a self, data: &'a str, model: &'a str, out: &'a str, extra: &[&'a str]) -> Vec<&'a str> {
        let mut args = vec!["train", "--data", data, "--model-config", model, "--out", out];
        args.extend_from_slice(extra);
        args
    }
}

#[test]
fn collect_appends_and_training_is_byte_identical() {
    let fx = Fixture::new(2);
    let data = fx.data();
    // Two episodes, then one appended: three index lines, chunks numbered on.
    assert_eq!(episodes(&data), 3);
    assert!(data.join("data/chunk-000002.safetensors").is_file());

    // Appending the same seeds again is allowed, with a warning that they repeat.
    let (stdout, stderr) = succeeds(&[
        "collect",
        "--driver",
        "oracle",
        "--suite",
        "test1",
        "--episodes",
        "1",
        "--seed",
        "2000",
        "--out",
        s(&data),
    ]);
    assert!(stderr.contains("already holds 1"), "{stderr}");
    assert!(
        stdout.contains("now 4 episodes") && stdout.contains("| test1 | 1 |"),
        "{stdout}"
    );

    let (model, d) = (fx.model(), data.clone());
    let (a, b) = (fx.path("a/policy.safetensors"), fx.path("b/policy.safetensors"));
    let (_, log) = succeeds(&fx.train_args(
        s(&d),
        s(&model),
        s(&a),
        &["--epochs", "1", "--batch", "8", "--seed", "5"],
    ));
    assert!(
        log.contains("epoch 1/1: train loss") && log.contains("val loss"),
        "{log}"
    );
    succeeds(&fx.train_args(
        s(&d),
        s(&model),
        s(&b),
        &["--epochs", "1", "--batch", "8", "--seed", "5"],
    ));
    let bytes = std::fs::read(&a).unwrap();
    assert_eq!(
        bytes,
        std::fs::read(&b).unwrap(),
        "same data, seed and flags: same checkpoint bytes"
    );

    let checkpoint = Checkpoint::load(&a).unwrap();
    assert_eq!(checkpoint.net.config().name, "tiny");
    let p = &checkpoint.provenance;
    assert_eq!(p["dataset"], s(&data));
    assert_eq!(
        (p["epochs"].as_str(), p["batch"].as_str(), p["seed"].as_str()),
        ("1", "8", "5")
    );
    assert_eq!((p["lr"].as_str(), p["dataset_episodes"].as_str()), ("0.01", "4"));
    let frames: usize = p["dataset_frames"].parse().unwrap();
    let split: usize = p["train_frames"].parse::<usize>().unwrap() + p["val_frames"].parse::<usize>().unwrap();
    assert_eq!(frames, split, "every frame is in exactly one of the two sets");
    assert_eq!(
        p["val_episodes"], "1",
        "10% of 4 episodes rounds to 0, but one is held out"
    );

    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fx.path("a/policy.metrics.json")).unwrap()).unwrap();
    let epochs = metrics["epochs"].as_array().unwrap();
    assert_eq!(epochs.len(), 1);
    for key in ["train_loss", "train_accuracy", "val_loss", "val_accuracy"] {
        let v = epochs[0][key].as_f64().unwrap_or_else(|| panic!("{key} in {metrics}"));
        assert!(v.is_finite() && v >= 0.0, "{key} = {v}");
    }
    let svg = std::fs::read_to_string(fx.path("a/policy.svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("validation"),
        "a loss-curve SVG"
    );

    // Another seed gives other weights.
    let c = fx.path("c/policy.safetensors");
    succeeds(&fx.train_args(
        s(&d),
        s(&model),
        s(&c),
        &["--epochs", "1", "--batch", "8", "--seed", "6"],
    ));
    assert_ne!(bytes, std::fs::read(&c).unwrap());
}

#[test]
fn collected_data_do_not_depend_on_the_number_of_environments() {
    let dir = tempfile::tempdir().unwrap();
    let collect = |envs: &str, name: &str| {
        let out = dir.path().join(name);
        succeeds(&[
            "collect",
            "--driver",
            "oracle",
            "--suite",
            "test1",
            "--episodes",
            "3",
            "--envs",
            envs,
            "--out",
            s(&out),
        ]);
        out
    };
    let (one, three) = (collect("1", "one"), collect("3", "three"));
    for file in [
        "meta/info.json",
        "meta/episodes.jsonl",
        "data/chunk-000000.safetensors",
        "data/chunk-000002.safetensors",
    ] {
        let read = |d: &Path| std::fs::read(d.join(file)).unwrap();
        assert!(
            read(&one) == read(&three),
            "{file} differs between 1 and 3 environments"
        );
    }
}

#[test]
fn collect_refuses_a_dataset_of_other_settings() {
    let dir = tempfile::tempdir().unwrap();
    let preset = dir.path().join("narrow.toml");
    std::fs::write(&preset, "[camera]\nfov_deg = 90.0\n").unwrap();
    let data = dir.path().join("demos");
    succeeds(&[
        "collect",
        "--driver",
        "oracle",
        "--suite",
        "test1",
        "--episodes",
        "1",
        "--preset",
        s(&preset),
        "--out",
        s(&data),
    ]);
    let err = fails(&[
        "collect",
        "--driver",
        "oracle",
        "--suite",
        "test1",
        "--episodes",
        "1",
        "--out",
        s(&data),
    ]);
    assert!(
        err.contains("recorded with other settings") && err.contains("narrow"),
        "{err}"
    );
    assert!(
        !err.contains("already holds"),
        "no advice about repeats on a refused dataset: {err}"
    );
    assert_eq!(episodes(&data), 1, "nothing was appended");
}

#[test]
fn collect_refuses_bad_counts_and_suites() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    let err = fails(&["collect", "--suite", "test1", "--episodes", "0", "--out", s(&out)]);
    assert!(err.contains("--episodes"), "{err}");
    let err = fails(&["collect", "--suite", "moon", "--episodes", "1", "--out", s(&out)]);
    assert!(err.contains("moon"), "{err}");
    let err = fails(&["collect", "--driver", "policy", "--suite", "test1", "--out", s(&out)]);
    assert!(err.contains("--model"), "a policy needs its network: {err}");
    let err = fails(&["collect", "--noise", "1.5", "--suite", "test1", "--out", s(&out)]);
    assert!(err.contains("--noise"), "{err}");
}

#[test]
fn train_refuses_bad_input_before_training() {
    let fx = Fixture::new(1);
    let (data, model, out) = (fx.data(), fx.model(), fx.path("p.safetensors"));
    let (d, m, o) = (s(&data), s(&model), s(&out));
    let check = |args: Vec<&str>, needles: &[&str]| {
        let err = fails(&args);
        for needle in needles {
            assert!(err.contains(needle), "{args:?}: `{needle}` missing from: {err}");
        }
        assert!(!err.contains("epoch 1/"), "{args:?} should fail before training: {err}");
    };
    let missing = fx.path("nowhere");
    check(fx.train_args(s(&missing), m, o, &[]), &["nowhere", "no such directory"]);
    let empty = fx.path("empty");
    std::fs::create_dir(&empty).unwrap();
    check(fx.train_args(s(&empty), m, o, &[]), &["empty", "not a dataset"]);
    // A dataset without episodes: its metadata, an empty index.
    let bare = fx.path("bare");
    std::fs::create_dir_all(bare.join("meta")).unwrap();
    std::fs::copy(data.join("meta/info.json"), bare.join("meta/info.json")).unwrap();
    check(fx.train_args(s(&bare), m, o, &[]), &["bare", "no episodes"]);
    check(fx.train_args(d, m, o, &["--epochs", "0"]), &["--epochs"]);
    check(fx.train_args(d, m, o, &["--batch", "0"]), &["--batch"]);
    check(fx.train_args(d, m, o, &["--epoch-samples", "0"]), &["--epoch-samples"]);
    check(fx.train_args(d, m, o, &["--val", "1"]), &["--val"]);
    check(fx.train_args(d, m, o, &["--lr=-1"]), &["--lr"]);
    // --out below a regular file cannot be written.
    let blocked = fx.path("tiny.toml/p.safetensors");
    check(fx.train_args(d, m, s(&blocked), &[]), &["--out", "tiny.toml"]);
    check(fx.train_args(d, m, s(fx.dir.path()), &[]), &["is a directory"]);
    check(fx.train_args(d, "huge.toml", o, &[]), &["huge.toml", "paper"]);
    let wrong = fx.path("wrong.toml");
    std::fs::write(&wrong, "image_height = 32\n").unwrap();
    check(fx.train_args(d, s(&wrong), o, &[]), &["[32, 64, 3]", "[64, 64, 3]"]);
    assert!(!out.exists(), "no checkpoint from refused runs");
}

/// Sets every LiDAR range of a chunk to `value`, in place.
fn overwrite_lidar(chunk: &Path, value: f32) {
    let mut bytes = std::fs::read(chunk).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let offsets = &header["lidar"]["data_offsets"];
    let (a, b) = (
        offsets[0].as_u64().unwrap() as usize,
        offsets[1].as_u64().unwrap() as usize,
    );
    assert!(b > a, "the chunk has LiDAR data");
    for v in bytes[8 + n + a..8 + n + b].chunks_exact_mut(4) {
        v.copy_from_slice(&value.to_le_bytes());
    }
    std::fs::write(chunk, bytes).unwrap();
}

#[test]
fn train_skips_truncated_and_non_finite_episodes_with_a_warning() {
    let fx = Fixture::new(3);
    let chunk = |i| fx.data().join(format!("data/chunk-00000{i}.safetensors"));
    let bytes = std::fs::read(chunk(1)).unwrap();
    std::fs::write(chunk(1), &bytes[..bytes.len() / 2]).unwrap();
    overwrite_lidar(&chunk(2), f32::NAN);
    let (data, model, out) = (fx.data(), fx.model(), fx.path("p.safetensors"));
    let (_, log) = succeeds(&fx.train_args(s(&data), s(&model), s(&out), &["--epochs", "1", "--batch", "8"]));
    assert!(
        log.contains("warning") && log.contains("chunk-000001.safetensors"),
        "{log}"
    );
    assert!(
        log.contains("skipping episode 2") && log.contains("chunk-000002.safetensors"),
        "{log}"
    );
    let p = Checkpoint::load(&out).unwrap().provenance;
    assert_eq!(
        (p["dataset_episodes"].as_str(), p["dataset_episodes_skipped"].as_str()),
        ("2", "2")
    );
}

#[test]
fn a_non_finite_loss_stops_training_and_leaves_the_previous_checkpoint() {
    let fx = Fixture::new(2);
    let (data, model, out) = (fx.data(), fx.model(), fx.path("p.safetensors"));
    let (d, m, o) = (s(&data), s(&model), s(&out));
    succeeds(&fx.train_args(d, m, o, &["--epochs", "1", "--batch", "4"]));
    let good = std::fs::read(&out).unwrap();
    // An absurd learning rate: the first step's update overflows the weights, so the second
    // step's loss is NaN.
    let err = fails(&fx.train_args(d, m, o, &["--epochs", "2", "--batch", "4", "--lr", "1e30"]));
    assert!(
        err.contains("training stopped in epoch 1: step 2") && err.contains("non-finite loss"),
        "{err}"
    );
    assert!(err.contains("no checkpoint of this run was written"), "{err}");
    assert_eq!(
        std::fs::read(&out).unwrap(),
        good,
        "the previous checkpoint is untouched"
    );
}

#[test]
fn dagger_data_carry_expert_labels_and_training_continues_from_a_checkpoint() {
    let fx = Fixture::new(1);
    let config = fx.path("tiny-prev.toml");
    std::fs::write(&config, format!("{TINY_MODEL}previous_action = true\n")).unwrap();
    let bc = fx.path("bc.safetensors");
    succeeds(&fx.train_args(s(&fx.data()), s(&config), s(&bc), &["--epochs", "1", "--batch", "8", "--val", "0"]));

    // The policy drives, the expert labels: the dataset gets an `expert_action` column.
    let dagger = fx.path("dagger");
    let collect = |out: &Path| {
        succeeds(&[
            "collect", "--driver", "policy", "--model", s(&bc), "--suite", "test1", "--episodes", "2",
            "--envs", "2", "--seed", "1001", "--out", s(out),
        ])
    };
    collect(&dagger);
    let info = std::fs::read_to_string(dagger.join("meta/info.json")).unwrap();
    assert!(info.contains("expert_action"), "{info}");
    // Deterministic: the same rollouts give the same bytes.
    let again = fx.path("dagger-again");
    collect(&again);
    assert_eq!(
        std::fs::read(dagger.join("meta/episodes.jsonl")).unwrap(),
        std::fs::read(again.join("meta/episodes.jsonl")).unwrap()
    );

    // Fine-tuning on both datasets from the BC checkpoint.
    let next = fx.path("round1.safetensors");
    let demos = fx.data();
    let args = ["train", "--data", s(&demos), "--data", s(&dagger), "--init", s(&bc), "--epochs", "1"];
    let (_, err) = succeeds(&[&args[..], &["--batch", "8", "--out", s(&next)]].concat());
    assert!(err.contains("4 episodes"), "both datasets are read: {err}");
    let metrics = std::fs::read_to_string(next.with_extension("metrics.json")).unwrap();
    assert!(metrics.contains("\"init\""), "{metrics}");
    // --epoch-samples: each epoch draws that many of the shuffled frames.
    let sampled = fx.path("sampled.safetensors");
    succeeds(&[&args[..], &["--batch", "4", "--epoch-samples", "10", "--out", s(&sampled)]].concat());
    let metrics = std::fs::read_to_string(sampled.with_extension("metrics.json")).unwrap();
    assert!(metrics.contains("\"steps\": 3,") && metrics.contains("\"epoch_samples\": \"10\""), "{metrics}");
    // --init fixes the network: another config is refused.
    let err = fails(&[&args[..], &["--model-config", s(&fx.model()), "--out", s(&next)]].concat());
    assert!(err.contains("--init"), "{err}");
}

#[test]
fn noisy_demonstrations_learn_the_experts_labels() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("noisy");
    succeeds(&[
        "collect", "--suite", "test1", "--episodes", "2", "--envs", "2", "--noise", "0.5", "--out", s(&data),
    ]);
    let info = std::fs::read_to_string(data.join("meta/info.json")).unwrap();
    assert!(info.contains("expert_action"), "{info}");
}
