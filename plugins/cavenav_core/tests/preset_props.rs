//! Hostile presets: arbitrary text and mutated copies of the paper's preset never panic, and
//! either load (then every bound holds) or give an error naming the file.

use cavenav_core::{Preset, MAX_EPISODE_STEPS, MAX_WORLD_SIDE};
use proptest::prelude::*;

const PAPER: &str = include_str!("../../../assets/presets/paper.toml");

/// Every number in the preset, as `[section] key`.
const KEYS: [(&str, &str); 22] = [
    ("world", "width"),
    ("world", "height"),
    ("winding", "hallway_length"),
    ("winding", "half_width"),
    ("winding", "margin"),
    ("caves", "smoothing"),
    ("caves", "tunnel_width"),
    ("caves", "min_region"),
    ("caves", "start_clearance"),
    ("caves", "max_steps"),
    ("lidar", "rays"),
    ("camera", "width"),
    ("episode", "max_steps"),
    ("episode", "oscillation_window"),
    ("pillars", "pillar"),
    ("drifts", "branches"),
    ("loops", "loops"),
    ("chambers", "chambers"),
    ("ramps", "leg_max"),
    ("pinches", "drift_width"),
    ("mixed", "width"),
    ("handdrawn", "max_steps"),
];

fn check(text: &str) {
    match Preset::from_toml(text, "fuzz.toml") {
        Ok(preset) => {
            assert!(preset.world.width <= MAX_WORLD_SIDE && preset.world.height <= MAX_WORLD_SIDE);
            assert!(preset.episode.max_steps <= MAX_EPISODE_STEPS && preset.caves.max_steps <= MAX_EPISODE_STEPS);
            assert!(preset.mixed.width <= MAX_WORLD_SIDE && preset.mixed.max_steps <= MAX_EPISODE_STEPS);
            assert!(preset.lidar.rays <= 1024 && preset.camera.width <= 1024 && preset.camera.height <= 1024);
        }
        Err(e) => assert!(e.to_string().contains("fuzz.toml"), "{e}"),
    }
}

/// `text` with `edits` applied: each replaces, inserts or deletes one byte at a position.
fn mutate(text: &str, edits: &[(usize, u8, u8)]) -> String {
    let mut bytes = text.as_bytes().to_vec();
    for &(at, kind, byte) in edits {
        let at = at % (bytes.len() + 1);
        match kind % 3 {
            0 if at < bytes.len() => bytes[at] = byte,
            1 => bytes.insert(at, byte),
            _ if at < bytes.len() => {
                bytes.remove(at);
            }
            _ => {}
        }
    }
    String::from_utf8_lossy(&bytes).into_owned()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 128, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_text_never_panics(text in "(\\PC|\n|\\[|\\]|=|[0-9.]){0,200}") {
        check(&text);
    }

    #[test]
    fn mutated_paper_presets_never_panic(edits in prop::collection::vec((any::<usize>(), any::<u8>(), any::<u8>()), 1..8)) {
        check(&mutate(PAPER, &edits));
    }

    #[test]
    fn any_count_is_bounded_or_named(key in 0..KEYS.len(), value in any::<i64>()) {
        let (section, name) = KEYS[key];
        let text = format!("[{section}]\n{name} = {value}\n");
        match Preset::from_toml(&text, "fuzz.toml") {
            Ok(_) => check(&text),
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.contains("fuzz.toml") && (msg.contains(name) || msg.contains(section)), "{}", msg);
            }
        }
    }
}
