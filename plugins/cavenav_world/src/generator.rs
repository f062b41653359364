//! Choosing a map generator by name.

use std::fmt;
use std::str::FromStr;

use cavenav_core::{CaveMap, Explore, Preset};
use serde::{Deserialize, Serialize};

use crate::{
    generate_caves, generate_chambers, generate_drifts, generate_loops, generate_mixed, generate_pillars,
    generate_pinches, generate_ramps, generate_winding, WorldError,
};

/// A map generator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Generator {
    /// The authors' winding corridors (the paper's evaluation maps): see [`generate_winding`].
    Winding,
    /// Cellular-automata caves joined into one drivable space: see [`generate_caves`].
    Caves,
    /// Room-and-pillar panels (a mine family): see [`generate_pillars`].
    Pillars,
    /// Drifts with dead-end side branches at varied angles: see [`generate_drifts`].
    Drifts,
    /// Drifts round pillar blocks: see [`generate_loops`].
    Loops,
    /// Chambers joined by narrow passages: see [`generate_chambers`].
    Chambers,
    /// Ramps with switchbacks of 120-150 degrees: see [`generate_ramps`].
    Ramps,
    /// Drifts with pinch points 3 cells wide: see [`generate_pinches`].
    Pinches,
    /// All the mine families in one larger map: see [`generate_mixed`].
    Mixed,
}

impl Generator {
    /// Every generator, in a fixed order.
    pub const ALL: [Generator; 9] = [
        Generator::Winding,
        Generator::Caves,
        Generator::Pillars,
        Generator::Drifts,
        Generator::Loops,
        Generator::Chambers,
        Generator::Ramps,
        Generator::Pinches,
        Generator::Mixed,
    ];

    /// The valid names, comma-separated (for messages).
    const NAMES: &'static str = "winding, caves, pillars, drifts, loops, chambers, ramps, pinches, mixed";

    /// Lowercase name, as on the command line and in presets.
    pub fn name(self) -> &'static str {
        match self {
            Generator::Winding => "winding",
            Generator::Caves => "caves",
            Generator::Pillars => "pillars",
            Generator::Drifts => "drifts",
            Generator::Loops => "loops",
            Generator::Chambers => "chambers",
            Generator::Ramps => "ramps",
            Generator::Pinches => "pinches",
            Generator::Mixed => "mixed",
        }
    }

    /// The step limit of an episode on this generator's maps: `episode.max_steps` for winding,
    /// else the `max_steps` of the generator's own preset section.
    pub fn max_steps(self, preset: &Preset) -> u32 {
        match self {
            Generator::Winding => preset.episode.max_steps,
            Generator::Caves => preset.caves.max_steps,
            Generator::Pillars => preset.pillars.max_steps,
            Generator::Drifts => preset.drifts.max_steps,
            Generator::Loops => preset.loops.max_steps,
            Generator::Chambers => preset.chambers.max_steps,
            Generator::Ramps => preset.ramps.max_steps,
            Generator::Pinches => preset.pinches.max_steps,
            Generator::Mixed => preset.mixed.max_steps,
        }
    }

    /// How the scripted expert explores this generator's maps when its section says
    /// (`expert_explore`); `None` for winding, where `expert.explore` holds.
    pub fn expert_explore(self, preset: &Preset) -> Option<Explore> {
        match self {
            Generator::Winding => None,
            Generator::Caves => Some(preset.caves.expert_explore),
            Generator::Pillars => Some(preset.pillars.expert_explore),
            Generator::Drifts => Some(preset.drifts.expert_explore),
            Generator::Loops => Some(preset.loops.expert_explore),
            Generator::Chambers => Some(preset.chambers.expert_explore),
            Generator::Ramps => Some(preset.ramps.expert_explore),
            Generator::Pinches => Some(preset.pinches.expert_explore),
            Generator::Mixed => Some(preset.mixed.expert_explore),
        }
    }

    /// The map of `seed` under `preset`, with its start and no goal (see [`crate::place_goal`]).
    /// Winding and caves maps are `world.width x world.height`; each mine family's map has the
    /// size its own section gives.
    /// Pure: the same preset and seed give a bit-identical map.
    ///
    /// Errors: [`WorldError::GenerationFailed`] when the preset's settings leave no usable map.
    pub fn generate(&self, preset: &Preset, seed: u64) -> Result<CaveMap, WorldError> {
        match self {
            Generator::Winding => generate_winding(preset, seed).map(|m| m.map),
            Generator::Caves => generate_caves(preset, seed).map(|m| m.map),
            Generator::Pillars => generate_pillars(preset, seed).map(|m| m.map),
            Generator::Drifts => generate_drifts(preset, seed).map(|m| m.map),
            Generator::Loops => generate_loops(preset, seed).map(|m| m.map),
            Generator::Chambers => generate_chambers(preset, seed).map(|m| m.map),
            Generator::Ramps => generate_ramps(preset, seed).map(|m| m.map),
            Generator::Pinches => generate_pinches(preset, seed).map(|m| m.map),
            Generator::Mixed => generate_mixed(preset, seed).map(|m| m.map),
        }
    }
}

impl fmt::Display for Generator {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Generator {
    type Err = WorldError;

    /// Parses a name, case-insensitively.
    fn from_str(name: &str) -> Result<Self, Self::Err> {
        Generator::ALL
            .into_iter()
            .find(|g| g.name().eq_ignore_ascii_case(name.trim()))
            .ok_or_else(|| WorldError::UnknownGenerator { name: name.into(), valid: Generator::NAMES })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_parse_back() {
        for g in Generator::ALL {
            assert_eq!(g.name().parse::<Generator>().unwrap(), g);
            assert_eq!(g.to_string(), g.name());
        }
        assert_eq!("Caves".parse::<Generator>().unwrap(), Generator::Caves);
        let err = "maze".parse::<Generator>().unwrap_err().to_string();
        assert!(err.contains("`maze`") && err.contains("winding, caves, pillars"), "{err}");
        let names: Vec<&str> = Generator::ALL.iter().map(|g| g.name()).collect();
        assert_eq!(names.join(", "), Generator::NAMES);
    }

    #[test]
    fn generate_dispatches_and_is_pure() {
        let preset = Preset::paper();
        let w = Generator::Winding.generate(&preset, 7).unwrap();
        assert_eq!(w, generate_winding(&preset, 7).unwrap().map);
        assert_eq!(w, Generator::Winding.generate(&preset, 7).unwrap());
        let c = Generator::Caves.generate(&preset, 7).unwrap();
        assert_eq!(c, generate_caves(&preset, 7).unwrap().map);
        assert_ne!(w, c);
        for g in Generator::ALL {
            let map = g.generate(&preset, 3).unwrap();
            assert_eq!(map, g.generate(&preset, 3).unwrap(), "{g}");
            assert!(g.max_steps(&preset) >= 2000, "{g}");
        }
        assert_eq!(Generator::Mixed.generate(&preset, 3).unwrap().width(), 120);
        assert_eq!(Generator::Winding.expert_explore(&preset), None);
    }
}
