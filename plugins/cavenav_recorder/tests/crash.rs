//! `kill -9` in the middle of writing: the dataset stays readable and appendable.
//!
//! The test re-runs its own binary as a child that writes episodes without end, kills it once
//! a few episodes are indexed, then reads and continues the dataset.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use cavenav_core::{Action, FeatureValue, ObservationFeatures, Outcome, Preset};
use cavenav_recorder::{Dataset, DatasetInfo, DatasetWriter, EpisodeFrames, EpisodeMeta};

const CHILD_DIR: &str = "CAVENAV_RECORDER_CRASH_CHILD_DIR";

fn info() -> DatasetInfo {
    let preset = Preset::paper();
    DatasetInfo::from_features(&preset, &ObservationFeatures::builtin(&preset))
}

/// 200 frames of full-size camera images (about 2.5 MB): big enough that a kill often lands
/// in the middle of a chunk.
fn episode(key: u64) -> (EpisodeMeta, EpisodeFrames) {
    let info = info();
    let mut frames = EpisodeFrames::new(&info);
    for t in 0..200u32 {
        let image = vec![(key as u8).wrapping_add(t as u8); 64 * 64 * 3];
        let lidar = vec![t as f32; 20];
        let values = [FeatureValue::U8(&image), FeatureValue::F32(&lidar)];
        frames.push_frame(&values, Action::ALL[t as usize % 3], None, i64::from(t)).unwrap();
    }
    let meta =
        EpisodeMeta { plan_index: key, seed: key, outcome: Outcome::Timeout, driver: "expert".into(), suite: None };
    (meta, frames)
}

fn indexed(dir: &Path) -> usize {
    let text = std::fs::read_to_string(dir.join("meta/episodes.jsonl")).unwrap_or_default();
    text.matches('\n').count()
}

/// The child: writes episodes until killed. A no-op when run as an ordinary test.
#[test]
fn crash_child_writes_forever() {
    let Some(dir) = std::env::var_os(CHILD_DIR) else { return };
    let mut writer = DatasetWriter::create_or_append(&dir, &info()).unwrap();
    for key in 0.. {
        let (meta, frames) = episode(key);
        writer.write_episode(&meta, &frames).unwrap();
    }
}

#[test]
fn a_killed_writer_loses_at_most_the_episode_in_flight() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args(["crash_child_writes_forever", "--exact", "--nocapture"])
        .env(CHILD_DIR, dir.path())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while indexed(dir.path()) < 3 && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    assert!(indexed(dir.path()) >= 3, "the child wrote too slowly");

    // Every episode the index names is complete.
    let dataset = Dataset::open(dir.path()).unwrap();
    for i in 0..dataset.len() {
        let frames = dataset.load_episode(i).unwrap();
        assert_eq!(frames, episode(i as u64).1, "episode {i}");
    }
    // The dataset continues where the index ends.
    let before = dataset.len();
    let mut writer = DatasetWriter::create_or_append(dir.path(), &info()).unwrap();
    let (meta, frames) = episode(before as u64);
    writer.write_episode(&meta, &frames).unwrap();
    drop(writer);
    let dataset = Dataset::open(dir.path()).unwrap();
    assert_eq!(dataset.len(), before + 1);
    assert_eq!(dataset.load_episode(before).unwrap(), frames);
    let leftovers: Vec<_> = std::fs::read_dir(dir.path().join("data"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|name| name.starts_with(".tmp-"))
        .collect();
    assert!(leftovers.is_empty(), "temporaries removed: {leftovers:?}");
}
