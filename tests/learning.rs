//! Learning from demonstrations through the library: `collect` records a dataset (and
//! continues it), `train` fits a tiny network to it, deterministically, and bad input gets a
//! clear error before any work.

mod common;

use std::path::{Path, PathBuf};

use cavenav_policy::Checkpoint;
use cavenav_runs::{collect, train, CollectSpec, DriverChoice, Silent, TrainSpec};
use common::{episodes, Log};

/// A network small enough to train in a blink on 64x64x3 images: two stride-2 convolutions of
/// two filters (16x16x2 = 512 features), LiDAR 20 -> 8, head 8 -> 3.
const TINY_MODEL: &str =
    "name = \"tiny\"\nconv_filters = [2, 2]\nconv_stride = 2\nlidar_widths = [8]\nhead_widths = [8]\n";

/// Oracle episodes on test1 into `out`.
fn oracle(episodes: u64, seed: u64, envs: u32, out: &Path) -> CollectSpec {
    CollectSpec {
        driver: DriverChoice::Oracle,
        suites: vec!["test1".into()],
        episodes,
        envs,
        seed,
        out: out.to_path_buf(),
        ..CollectSpec::default()
    }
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
        collect(&oracle(episodes_first, 1000, 2, &fixture.data()), &Silent).unwrap();
        collect(&oracle(1, 2000, 1, &fixture.data()), &Silent).unwrap();
        fixture
    }

    fn data(&self) -> PathBuf {
        self.dir.path().join("demos")
    }

    fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }

    /// Training the tiny model on the fixture's dataset into `out`.
    fn train(&self, out: &str) -> TrainSpec {
        TrainSpec {
            data: vec![self.data()],
            model_config: Some(self.path("tiny.toml").display().to_string()),
            out: self.path(out),
            ..TrainSpec::default()
        }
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
    let log = Log::default();
    let report = collect(&oracle(1, 2000, 1, &data), &log).unwrap();
    assert!(log.text().contains("already holds 1"), "{}", log.text());
    assert_eq!((report.dataset_episodes, report.suites[0].episodes), (4, 1));

    let spec = |out: &str, seed| TrainSpec { epochs: 1, batch: 8, seed, ..fx.train(out) };
    let log = Log::default();
    let trained = train(&spec("a/policy.safetensors", 5), &log).unwrap();
    assert!(log.text().contains("epoch 1/1: train loss") && log.text().contains("val loss"), "{}", log.text());
    train(&spec("b/policy.safetensors", 5), &Silent).unwrap();
    let bytes = std::fs::read(&trained.checkpoint).unwrap();
    assert_eq!(
        bytes,
        std::fs::read(fx.path("b/policy.safetensors")).unwrap(),
        "same data, seed and settings: same checkpoint bytes"
    );

    let checkpoint = Checkpoint::load(&trained.checkpoint).unwrap();
    assert_eq!(checkpoint.net.config().name, "tiny");
    let p = &checkpoint.provenance;
    assert_eq!(p, &trained.provenance);
    assert_eq!(p["dataset"], data.display().to_string());
    assert_eq!((p["epochs"].as_str(), p["batch"].as_str(), p["seed"].as_str()), ("1", "8", "5"));
    assert_eq!((p["lr"].as_str(), p["dataset_episodes"].as_str()), ("0.01", "4"));
    assert_eq!(trained.frames, trained.train_frames + trained.val_frames, "every frame is in one set");
    assert_eq!(p["val_episodes"], "1", "10% of 4 episodes rounds to 0, but one is held out");

    let metrics: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&trained.metrics_file).unwrap()).unwrap();
    let epochs = metrics["epochs"].as_array().unwrap();
    assert_eq!(epochs.len(), 1);
    for key in ["train_loss", "train_accuracy", "val_loss", "val_accuracy"] {
        let v = epochs[0][key].as_f64().unwrap_or_else(|| panic!("{key} in {metrics}"));
        assert!(v.is_finite() && v >= 0.0, "{key} = {v}");
    }
    let svg = std::fs::read_to_string(&trained.plot).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("validation"), "a loss-curve SVG");

    // Another seed gives other weights.
    let other = train(&spec("c/policy.safetensors", 6), &Silent).unwrap();
    assert_ne!(bytes, std::fs::read(other.checkpoint).unwrap());
}

#[test]
fn collected_data_do_not_depend_on_the_number_of_environments() {
    let dir = tempfile::tempdir().unwrap();
    let record = |envs: u32, name: &str| {
        let out = dir.path().join(name);
        collect(&oracle(3, 1000, envs, &out), &Silent).unwrap();
        out
    };
    let (one, three) = (record(1, "one"), record(3, "three"));
    for file in
        ["meta/info.json", "meta/episodes.jsonl", "data/chunk-000000.safetensors", "data/chunk-000002.safetensors"]
    {
        let read = |d: &Path| std::fs::read(d.join(file)).unwrap();
        assert!(read(&one) == read(&three), "{file} differs between 1 and 3 environments");
    }
}

#[test]
fn collect_refuses_a_dataset_of_other_settings() {
    let dir = tempfile::tempdir().unwrap();
    let preset = dir.path().join("narrow.toml");
    std::fs::write(&preset, "[camera]\nfov_deg = 90.0\n").unwrap();
    let data = dir.path().join("demos");
    collect(&CollectSpec { preset: preset.display().to_string(), ..oracle(1, 1000, 1, &data) }, &Silent).unwrap();
    let log = Log::default();
    let err = collect(&oracle(1, 1000, 1, &data), &log).unwrap_err().to_string();
    assert!(err.contains("recorded with other settings") && err.contains("narrow"), "{err}");
    assert!(!log.text().contains("already holds"), "no advice about repeats on a refused dataset");
    assert_eq!(episodes(&data), 1, "nothing was appended");
}

#[test]
fn collect_refuses_bad_counts_suites_and_drivers() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    let base = oracle(1, 1000, 1, &out);
    let refused = |spec: CollectSpec| collect(&spec, &Silent).unwrap_err().to_string();
    assert!(refused(CollectSpec { episodes: 0, ..base.clone() }).contains("episodes"));
    assert!(refused(CollectSpec { suites: vec!["moon".into()], ..base.clone() }).contains("moon"));
    let err = refused(CollectSpec { driver: DriverChoice::Policy, ..base.clone() });
    assert!(err.contains("model"), "a policy needs its network: {err}");
    assert!(refused(CollectSpec { noise: 1.5, ..base.clone() }).contains("noise"));
    assert!(!out.exists(), "nothing written by refused runs");
}

#[test]
fn train_refuses_bad_input_before_training() {
    let fx = Fixture::new(1);
    let out = fx.path("p.safetensors");
    let check = |spec: TrainSpec, needles: &[&str]| {
        let log = Log::default();
        let err = train(&spec, &log).unwrap_err().to_string();
        for needle in needles {
            assert!(err.contains(needle), "`{needle}` missing from: {err}");
        }
        assert!(!log.text().contains("epoch 1/"), "should fail before training: {err}");
    };
    let base = fx.train("p.safetensors");
    check(TrainSpec { data: vec![fx.path("nowhere")], ..base.clone() }, &["nowhere", "no such directory"]);
    let empty = fx.path("empty");
    std::fs::create_dir(&empty).unwrap();
    check(TrainSpec { data: vec![empty], ..base.clone() }, &["empty", "not a dataset"]);
    // A dataset without episodes: its metadata, an empty index.
    let bare = fx.path("bare");
    std::fs::create_dir_all(bare.join("meta")).unwrap();
    std::fs::copy(fx.data().join("meta/info.json"), bare.join("meta/info.json")).unwrap();
    check(TrainSpec { data: vec![bare], ..base.clone() }, &["bare", "no episodes"]);
    check(TrainSpec { data: vec![], ..base.clone() }, &["no data"]);
    check(TrainSpec { epochs: 0, ..base.clone() }, &["epochs"]);
    check(TrainSpec { batch: 0, ..base.clone() }, &["batch"]);
    check(TrainSpec { epoch_samples: Some(0), ..base.clone() }, &["epoch samples"]);
    check(TrainSpec { val: 1.0, ..base.clone() }, &["val"]);
    check(TrainSpec { lr: -1.0, ..base.clone() }, &["lr"]);
    check(TrainSpec { class_weights: vec![1.0, 0.0, 1.0], ..base.clone() }, &["class weights"]);
    // An output below a regular file cannot be written.
    check(TrainSpec { out: fx.path("tiny.toml/p.safetensors"), ..base.clone() }, &["tiny.toml"]);
    check(TrainSpec { out: fx.dir.path().to_path_buf(), ..base.clone() }, &["is a directory"]);
    check(TrainSpec { model_config: Some("huge.toml".into()), ..base.clone() }, &["huge.toml", "paper"]);
    let wrong = fx.path("wrong.toml");
    std::fs::write(&wrong, "image_height = 32\n").unwrap();
    check(TrainSpec { model_config: Some(wrong.display().to_string()), ..base }, &["[32, 64, 3]", "[64, 64, 3]"]);
    assert!(!out.exists(), "no checkpoint from refused runs");
}

/// Sets every LiDAR range of a chunk to `value`, in place.
fn overwrite_lidar(chunk: &Path, value: f32) {
    let mut bytes = std::fs::read(chunk).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let offsets = &header["lidar"]["data_offsets"];
    let (a, b) = (offsets[0].as_u64().unwrap() as usize, offsets[1].as_u64().unwrap() as usize);
    assert!(b > a, "the chunk has LiDAR data");
    for v in bytes[8 + n + a..8 + n + b].chunks_exact_mut(4) {
        v.copy_from_slice(&value.to_le_bytes());
    }
    std::fs::write(chunk, &bytes).unwrap();
}

/// Records the edited chunk's checksum in the dataset's index, as a recording that really held
/// these values would have (the checksum alone would refuse the edit as damage).
fn reseal(dataset: &Path, episode: u64) {
    let chunk = dataset.join(format!("data/chunk-{episode:06}.safetensors"));
    let sum = format!("crc32:{:08x}", crc32fast::hash(&std::fs::read(chunk).unwrap()));
    let index = dataset.join("meta/episodes.jsonl");
    let text = std::fs::read_to_string(&index).unwrap();
    let lines: Vec<String> = text
        .lines()
        .map(|line| {
            let mut record: serde_json::Value = serde_json::from_str(line).unwrap();
            if record["episode_index"] == episode {
                record["checksum"] = sum.clone().into();
            }
            serde_json::to_string(&record).unwrap()
        })
        .collect();
    std::fs::write(index, lines.join("\n") + "\n").unwrap();
}

#[test]
fn train_skips_truncated_and_non_finite_episodes_with_a_warning() {
    let fx = Fixture::new(3);
    let chunk = |i| fx.data().join(format!("data/chunk-00000{i}.safetensors"));
    let bytes = std::fs::read(chunk(1)).unwrap();
    std::fs::write(chunk(1), &bytes[..bytes.len() / 2]).unwrap();
    overwrite_lidar(&chunk(2), f32::NAN);
    reseal(&fx.data(), 2);
    let log = Log::default();
    let trained = train(&TrainSpec { epochs: 1, batch: 8, ..fx.train("p.safetensors") }, &log).unwrap();
    let log = log.text();
    assert!(log.contains("warning") && log.contains("chunk-000001.safetensors") && log.contains("damaged"), "{log}");
    assert!(log.contains("skipping episode 2") && log.contains("chunk-000002.safetensors"), "{log}");
    let p = trained.provenance;
    assert_eq!((p["dataset_episodes"].as_str(), p["dataset_episodes_skipped"].as_str()), ("2", "2"));
}

#[test]
fn a_non_finite_loss_stops_training_and_leaves_the_previous_checkpoint() {
    let fx = Fixture::new(2);
    let spec = TrainSpec { epochs: 1, batch: 4, ..fx.train("p.safetensors") };
    train(&spec, &Silent).unwrap();
    let good = std::fs::read(&spec.out).unwrap();
    // An absurd learning rate: the first step's update overflows the weights, so the second
    // step's loss is NaN.
    let err = train(&TrainSpec { epochs: 2, lr: 1e30, ..spec.clone() }, &Silent).unwrap_err().to_string();
    assert!(err.contains("training stopped in epoch 1: step 2") && err.contains("non-finite loss"), "{err}");
    assert!(err.contains("no checkpoint of this run was written"), "{err}");
    assert_eq!(std::fs::read(&spec.out).unwrap(), good, "the previous checkpoint is untouched");
}

#[test]
fn dagger_data_carry_expert_labels_and_training_continues_from_a_checkpoint() {
    let fx = Fixture::new(1);
    let config = fx.path("tiny-prev.toml");
    std::fs::write(&config, format!("{TINY_MODEL}previous_action = true\n")).unwrap();
    let bc = TrainSpec {
        model_config: Some(config.display().to_string()),
        epochs: 1,
        batch: 8,
        val: 0.0,
        ..fx.train("bc.safetensors")
    };
    train(&bc, &Silent).unwrap();

    // The policy drives, the expert labels: the dataset gets an `expert_action` column.
    let rollouts = |out: &Path| {
        let spec = CollectSpec {
            driver: DriverChoice::Policy,
            model: Some(bc.out.clone()),
            suites: vec!["test1".into()],
            episodes: 2,
            envs: 2,
            seed: 1001,
            out: out.to_path_buf(),
            ..CollectSpec::default()
        };
        collect(&spec, &Silent).unwrap();
    };
    let dagger = fx.path("dagger");
    rollouts(&dagger);
    let info = std::fs::read_to_string(dagger.join("meta/info.json")).unwrap();
    assert!(info.contains("expert_action"), "{info}");
    // Deterministic: the same rollouts give the same bytes.
    let again = fx.path("dagger-again");
    rollouts(&again);
    assert_eq!(
        std::fs::read(dagger.join("meta/episodes.jsonl")).unwrap(),
        std::fs::read(again.join("meta/episodes.jsonl")).unwrap()
    );

    // Fine-tuning on both datasets from the BC checkpoint.
    let fine_tune = TrainSpec {
        data: vec![fx.data(), dagger],
        init: Some(bc.out.clone()),
        epochs: 1,
        batch: 8,
        out: fx.path("round1.safetensors"),
        ..TrainSpec::default()
    };
    let log = Log::default();
    let round = train(&fine_tune, &log).unwrap();
    assert!(log.text().contains("4 episodes"), "both datasets are read: {}", log.text());
    assert!(round.provenance.contains_key("init"));
    // Epoch samples: each epoch draws that many of the shuffled frames.
    let sampled =
        TrainSpec { batch: 4, epoch_samples: Some(10), out: fx.path("sampled.safetensors"), ..fine_tune.clone() };
    let sampled = train(&sampled, &Silent).unwrap();
    assert_eq!((sampled.epochs[0].steps, sampled.provenance["epoch_samples"].as_str()), (3, "10"));
    // The init checkpoint fixes the network: another config is refused.
    let other = TrainSpec { model_config: Some(fx.path("tiny.toml").display().to_string()), ..fine_tune };
    let err = train(&other, &Silent).unwrap_err().to_string();
    assert!(err.contains("init"), "{err}");
}

#[test]
fn noisy_demonstrations_learn_the_experts_labels() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("noisy");
    let spec = CollectSpec {
        suites: vec!["test1".into()],
        episodes: 2,
        envs: 2,
        noise: 0.5,
        out: data.clone(),
        ..CollectSpec::default()
    };
    collect(&spec, &Silent).unwrap();
    let info = std::fs::read_to_string(data.join("meta/info.json")).unwrap();
    assert!(info.contains("expert_action"), "{info}");
}

#[test]
fn the_same_dataset_twice_and_a_second_writer_are_refused() {
    let fx = Fixture::new(1);
    let spelled = fx.dir.path().join("x/../demos");
    std::fs::create_dir_all(fx.dir.path().join("x")).unwrap();
    let twice = TrainSpec { data: vec![fx.data(), spelled], ..fx.train("p.safetensors") };
    let err = train(&twice, &Silent).unwrap_err().to_string();
    assert!(err.contains("named twice"), "{err}");
    // A checkpoint another training is writing is refused, not raced.
    let out = fx.path("locked.safetensors");
    let _held = cavenav_policy::CheckpointLock::acquire(&out).unwrap();
    let err = train(&TrainSpec { epochs: 1, ..fx.train("locked.safetensors") }, &Silent).unwrap_err().to_string();
    assert!(err.contains("locked.safetensors"), "{err}");
}
