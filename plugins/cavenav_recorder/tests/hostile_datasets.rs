//! Hostile datasets: arbitrary or mutated `info.json`, index lines and chunks never panic;
//! they read, or give an error naming the file; a chunk with any flipped bit is refused.

use std::fs;
use std::path::Path;

use cavenav_core::{Action, FeatureValue, ObservationFeatures, Outcome, Preset};
use cavenav_recorder::{Dataset, DatasetInfo, DatasetWriter, EpisodeFrames, EpisodeMeta};
use proptest::prelude::*;

fn info() -> DatasetInfo {
    let mut preset = Preset::paper();
    preset.camera.width = 4;
    preset.camera.height = 2;
    preset.camera.background_rows = 1;
    preset.lidar.rays = 3;
    DatasetInfo::from_features(&preset, &ObservationFeatures::builtin(&preset))
}

fn frames(info: &DatasetInfo, key: u8, len: usize) -> EpisodeFrames {
    let mut frames = EpisodeFrames::new(info);
    for t in 0..len {
        let image: Vec<u8> = (0..4 * 2 * 3).map(|i| key.wrapping_add((t * 3 + i) as u8)).collect();
        let lidar = [f32::from(key), t as f32, 1.5];
        let values = [FeatureValue::U8(&image), FeatureValue::F32(&lidar)];
        frames.push_frame(&values, Action::ALL[t % 3], None, t as i64).unwrap();
    }
    frames
}

/// A dataset of three episodes in `dir`.
fn write_three(dir: &Path) {
    let info = info();
    let mut writer = DatasetWriter::create_or_append(dir, &info).unwrap();
    for i in 0..3u8 {
        let meta = EpisodeMeta {
            plan_index: u64::from(i),
            seed: 10 + u64::from(i),
            outcome: Outcome::Goal,
            driver: "expert".into(),
            suite: Some("t".into()),
        };
        writer.write_episode(&meta, &frames(&info, i, 2 + usize::from(i))).unwrap();
    }
    writer.finish().unwrap();
}

/// Opens `dir` and reads every episode; every error must name a file of the dataset.
fn read_all(dir: &Path) {
    let named = |e: &cavenav_recorder::DatasetError| {
        let msg = e.to_string();
        assert!(msg.contains(&dir.display().to_string()), "{msg}");
    };
    match Dataset::open(dir) {
        Err(e) => named(&e),
        Ok(dataset) => {
            for i in 0..dataset.len() {
                if let Err(e) = dataset.load_episode(i) {
                    named(&e);
                }
            }
            let _ = dataset.total_frames();
        }
    }
}

fn overwrite(mut bytes: Vec<u8>, edits: &[(usize, u8)]) -> Vec<u8> {
    if bytes.is_empty() {
        return bytes;
    }
    for &(at, value) in edits {
        let at = at % bytes.len();
        bytes[at] = value;
    }
    bytes
}

#[test]
fn a_dataset_written_before_checksums_still_reads() {
    let dir = tempfile::tempdir().unwrap();
    write_three(dir.path());
    let index = dir.path().join("meta/episodes.jsonl");
    let text = fs::read_to_string(&index).unwrap();
    let old: String = text
        .lines()
        .map(|l| {
            let mut value: serde_json::Value = serde_json::from_str(l).unwrap();
            assert!(value.as_object_mut().unwrap().remove("checksum").is_some());
            serde_json::to_string(&value).unwrap() + "\n"
        })
        .collect();
    fs::write(&index, old).unwrap();
    let dataset = Dataset::open(dir.path()).unwrap();
    for i in 0..3 {
        assert_eq!(dataset.load_episode(i).unwrap(), frames(&info(), i as u8, 2 + i));
    }
    // Appending to it works, and the new episode has a checksum.
    let mut writer = DatasetWriter::create_or_append(dir.path(), &info()).unwrap();
    let meta = EpisodeMeta { plan_index: 9, seed: 9, outcome: Outcome::Crash, driver: "expert".into(), suite: None };
    assert!(writer.write_episode(&meta, &frames(&info(), 9, 2)).unwrap().checksum.is_some());
}

#[test]
fn an_index_line_that_disagrees_with_its_chunk_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    write_three(dir.path());
    let index = dir.path().join("meta/episodes.jsonl");
    let text = fs::read_to_string(&index).unwrap().replace("\"seed\":11,", "\"seed\":19,");
    fs::write(&index, text).unwrap();
    let dataset = Dataset::open(dir.path()).unwrap();
    assert_eq!(dataset.episodes()[1].seed, 19);
    let err = dataset.load_episode(1).unwrap_err().to_string();
    assert!(err.contains("chunk-000001") && err.contains("\"seed\":11"), "{err}");
    assert!(dataset.load_episode(0).is_ok() && dataset.load_episode(2).is_ok());
}

#[test]
fn a_chunk_larger_than_its_episode_can_be_is_refused_unread() {
    let dir = tempfile::tempdir().unwrap();
    write_three(dir.path());
    let chunk = dir.path().join("data/chunk-000001.safetensors");
    fs::File::options().write(true).open(&chunk).unwrap().set_len(64 << 20).unwrap();
    let err = Dataset::open(dir.path()).unwrap().load_episode(1).unwrap_err().to_string();
    assert!(err.contains("chunk-000001") && err.contains("at most"), "{err}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn mutated_info_and_index_never_panic(
        file in prop::sample::select(vec!["meta/info.json", "meta/episodes.jsonl"]),
        edits in prop::collection::vec((any::<usize>(), prop::sample::select(b"{}[]\":,0123456789-e.\n x".to_vec())), 1..6),
    ) {
        let dir = tempfile::tempdir().unwrap();
        write_three(dir.path());
        let path = dir.path().join(file);
        fs::write(&path, overwrite(fs::read(&path).unwrap(), &edits)).unwrap();
        read_all(dir.path());
        // A writer opening it either refuses, naming the file, or goes on.
        if let Err(e) = DatasetWriter::create_or_append(dir.path(), &info()) {
            prop_assert!(e.to_string().contains(&dir.path().display().to_string()), "{}", e);
        }
    }

    #[test]
    fn arbitrary_index_lines_never_panic(lines in prop::collection::vec("\\{\"episode_index\":[0-9]{1,20},\"plan_index\":[0-9]{1,3},\"seed\":1,\"length\":[0-9]{1,12},\"outcome\":\"goal\",\"driver\":\"expert\",\"suite\":null,\"chunk\":\"data/chunk-00000[0-9].safetensors\"\\}", 0..6)) {
        let dir = tempfile::tempdir().unwrap();
        write_three(dir.path());
        let text: String = lines.iter().map(|l| format!("{l}\n")).collect();
        fs::write(dir.path().join("meta/episodes.jsonl"), text).unwrap();
        read_all(dir.path());
    }

    #[test]
    fn every_flipped_bit_of_a_chunk_is_refused(bit in any::<usize>(), episode in 0usize..3) {
        let dir = tempfile::tempdir().unwrap();
        write_three(dir.path());
        let path = dir.path().join(format!("data/chunk-00000{episode}.safetensors"));
        let mut bytes = fs::read(&path).unwrap();
        let bit = bit % (bytes.len() * 8);
        bytes[bit / 8] ^= 1 << (bit % 8);
        fs::write(&path, &bytes).unwrap();
        let err = Dataset::open(dir.path()).unwrap().load_episode(episode).unwrap_err();
        prop_assert!(err.to_string().contains(&format!("chunk-00000{episode}")), "{}", err);
    }

    #[test]
    fn every_flipped_bit_of_the_index_is_refused(bit in any::<usize>()) {
        let dir = tempfile::tempdir().unwrap();
        write_three(dir.path());
        let path = dir.path().join("meta/episodes.jsonl");
        let mut bytes = fs::read(&path).unwrap();
        let bit = bit % (bytes.len() * 8);
        bytes[bit / 8] ^= 1 << (bit % 8);
        fs::write(&path, &bytes).unwrap();
        // Either the index does not parse, or the episode it misdescribes does not load (its
        // chunk holds its own copy of the line, under the chunk's checksum).
        if let Ok(dataset) = Dataset::open(dir.path()) {
            prop_assert!((0..dataset.len()).any(|i| dataset.load_episode(i).is_err()) || dataset.len() < 3);
        }
    }

    #[test]
    fn noisy_chunks_never_panic(noise in prop::collection::vec(any::<u8>(), 0..300), episode in 0usize..3) {
        let dir = tempfile::tempdir().unwrap();
        write_three(dir.path());
        fs::write(dir.path().join(format!("data/chunk-00000{episode}.safetensors")), &noise).unwrap();
        let dataset = Dataset::open(dir.path()).unwrap().with_checksum_checks(false);
        prop_assert!(dataset.load_episode(episode).is_err());
    }
}
