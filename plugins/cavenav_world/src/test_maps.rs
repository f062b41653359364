//! The three fixed test maps, `assets/maps/test1.txt` .. `test3.txt`: winding maps of the paper
//! preset from recorded seeds (the paper's own "Test 1-3" maps are not recoverable). The files
//! carry no goal: an evaluation draws one per episode with [`crate::place_goal`].
//!
//! `cargo run -p cavenav_world --example make_test_maps` rewrites the files; a unit test keeps
//! them equal to what the seeds generate.

use cavenav_core::Preset;

use crate::{generate_winding, to_text_with_notes, WindingMap, WorldError};

/// One fixed test map: its name, the winding seed it comes from, and why that seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TestMap {
    /// File stem, e.g. `test1` (the file is `assets/maps/<name>.txt`).
    pub name: &'static str,
    /// Seed of [`generate_winding`] under [`Preset::paper`].
    pub seed: u64,
    /// Corridor segments of that map: the seed is the first (counting from 0) with this many.
    pub segments: u32,
    /// Why this map.
    pub why: &'static str,
}

/// The short, medium and long test maps: the first seeds with 5, 16 (the authors' mean) and 24
/// corridor segments (their 200-seed range is 3..=34). The long one stops at 24: with 30
/// segments even the oracle reached the goal in only 76.5% of episodes within the paper's 2000
/// steps, below the 80% the paper's policy scored on its Test 3.
pub const TEST_MAPS: [TestMap; 3] = [
    TestMap { name: "test1", seed: 17, segments: 5, why: "short: 5 segments" },
    TestMap { name: "test2", seed: 20, segments: 16, why: "medium: 16 segments, the authors' mean" },
    TestMap { name: "test3", seed: 26, segments: 24, why: "long: 24 segments" },
];

impl TestMap {
    /// The file name, `<name>.txt`.
    pub fn file_name(&self) -> String {
        format!("{}.txt", self.name)
    }

    /// The map, generated from its seed with the paper preset.
    pub fn generate(&self) -> Result<WindingMap, WorldError> {
        generate_winding(&Preset::paper(), self.seed)
    }

    /// The exact contents of the map's file: the map with a provenance comment.
    pub fn file_text(&self) -> Result<String, WorldError> {
        let m = self.generate()?;
        let provenance = format!(
            "{}: winding generator, paper preset, seed {}, {} segments, {} free cells ({})",
            self.name,
            self.seed,
            m.segments,
            m.map.free_cells().count(),
            self.why
        );
        Ok(to_text_with_notes(&m.map, &[&provenance, "no goal: each episode draws one (place_goal)"]))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::load_text;
    use std::path::PathBuf;

    fn maps_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../assets/maps")
    }

    #[test]
    fn seeds_follow_the_recorded_rule() {
        for t in TEST_MAPS {
            assert_eq!(t.generate().unwrap().segments, t.segments, "{}", t.name);
            let earlier = (0..t.seed).find(|&s| generate_winding(&Preset::paper(), s).unwrap().segments == t.segments);
            assert_eq!(earlier, None, "{}: seed {} is not the first with {} segments", t.name, t.seed, t.segments);
        }
    }

    #[test]
    fn files_match_their_seeds() {
        for t in TEST_MAPS {
            let path = maps_dir().join(t.file_name());
            let on_disk = std::fs::read_to_string(&path).unwrap_or_else(|e| {
                panic!("{}: {e}; run `cargo run -p cavenav_world --example make_test_maps`", path.display())
            });
            assert!(
                on_disk == t.file_text().unwrap(),
                "{} differs from seed {}: rerun `cargo run -p cavenav_world --example make_test_maps`",
                path.display(),
                t.seed
            );
            let loaded = load_text(&path).unwrap();
            assert_eq!(loaded, t.generate().unwrap().map, "{} loads back as its map", t.name);
        }
    }
}
