//! Small datasets for the unit tests.

use cavenav_core::{Action, FeatureValue, ObservationFeatures, Outcome, Preset};

use crate::{DatasetInfo, EpisodeFrames, EpisodeMeta};

/// The paper's preset with a small camera (8 x 6) and 5 LiDAR rays, so chunks stay tiny.
pub(crate) fn small_preset() -> Preset {
    let mut preset = Preset::paper();
    preset.camera.width = 8;
    preset.camera.height = 6;
    preset.camera.background_rows = 3;
    preset.lidar.rays = 5;
    preset
}

/// The built-in features of [`small_preset`].
pub(crate) fn small_info() -> DatasetInfo {
    let preset = small_preset();
    DatasetInfo::from_features(&preset, &ObservationFeatures::builtin(&preset))
}

/// `len` frames whose every value derives from `key`, with expert labels if `info` has them.
pub(crate) fn frames(info: &DatasetInfo, key: u8, len: usize) -> EpisodeFrames {
    let mut frames = EpisodeFrames::new(info);
    for t in 0..len {
        let image: Vec<u8> = (0..8 * 6 * 3).map(|i| key.wrapping_mul(31).wrapping_add((t + i) as u8)).collect();
        let lidar: Vec<f32> = (0..5).map(|i| f32::from(key) + t as f32 * 0.1 + i as f32).collect();
        let action = Action::ALL[(usize::from(key) + t) % 3];
        let expert = info.has_expert_labels().then_some(Action::ALL[(usize::from(key) + t + 1) % 3]);
        frames
            .push_frame(&[FeatureValue::U8(&image), FeatureValue::F32(&lidar)], action, expert, t as i64)
            .expect("test frames fit the small info");
    }
    frames
}

/// Metadata of a test episode.
pub(crate) fn meta(plan_index: u64) -> EpisodeMeta {
    EpisodeMeta {
        plan_index,
        seed: 1000 + plan_index,
        outcome: Outcome::Crash,
        driver: "expert".into(),
        suite: Some("test".into()),
    }
}
