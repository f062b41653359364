//! What checking chunk checksums costs when reading a dataset: writes paper-sized episodes
//! (64 x 64 camera, 20-ray LiDAR, 2000 frames: 24.7 MB a chunk) to a temporary directory, then
//! reads them all back, with and without the check, a few times (the files stay in the page
//! cache, so this is the worst case for the check: no disk time to hide it).
//!
//! `cargo run -p cavenav_recorder --example checksum_cost [--release] -- [EPISODES] [ROUNDS]`

use std::time::Instant;

use cavenav_core::{Action, FeatureValue, ObservationFeatures, Outcome, Preset};
use cavenav_recorder::{Dataset, DatasetInfo, DatasetWriter, EpisodeFrames, EpisodeMeta};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1).map(|a| a.parse::<usize>());
    let episodes = args.next().transpose()?.unwrap_or(6);
    let rounds = args.next().transpose()?.unwrap_or(3);
    let preset = Preset::paper();
    let info = DatasetInfo::from_features(&preset, &ObservationFeatures::builtin(&preset));
    let dir = tempfile::tempdir()?;
    let mut writer = DatasetWriter::create_or_append(dir.path(), &info)?;
    for e in 0..episodes {
        let mut frames = EpisodeFrames::new(&info);
        for t in 0..2000usize {
            let image: Vec<u8> = (0..64 * 64 * 3).map(|i| (i * 7 + t + e) as u8).collect();
            let lidar: Vec<f32> = (0..20).map(|i| (i + t % 13) as f32 * 0.5).collect();
            let values = [FeatureValue::U8(&image), FeatureValue::F32(&lidar)];
            frames.push_frame(&values, Action::ALL[t % 3], None, t as i64)?;
        }
        let meta = EpisodeMeta {
            plan_index: e as u64,
            seed: e as u64,
            outcome: Outcome::Goal,
            driver: "expert".into(),
            suite: None,
        };
        writer.write_episode(&meta, &frames)?;
    }
    writer.finish()?;
    let mut bytes = 0u64;
    for entry in std::fs::read_dir(dir.path().join("data"))? {
        bytes += entry?.metadata()?.len();
    }
    println!("{episodes} episodes, {:.1} MB of chunks", bytes as f64 / 1e6);
    for round in 0..rounds {
        for check in [true, false] {
            let dataset = Dataset::open(dir.path())?.with_checksum_checks(check);
            let start = Instant::now();
            for i in 0..dataset.len() {
                dataset.load_episode(i)?;
            }
            let s = start.elapsed().as_secs_f64();
            println!(
                "round {round}, checksums {}: {:.1} ms a chunk, {:.0} MB/s",
                if check { "on " } else { "off" },
                s * 1e3 / episodes as f64,
                bytes as f64 / 1e6 / s
            );
        }
    }
    let crc = vec![0x5au8; 64 << 20];
    let start = Instant::now();
    std::hint::black_box(crc32fast::hash(&crc));
    println!("crc32fast alone: {:.0} MB/s", 64.0 * 1.048_576 / start.elapsed().as_secs_f64());
    Ok(())
}
