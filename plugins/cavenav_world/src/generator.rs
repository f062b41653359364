//! Choosing a map generator by name.

use std::fmt;
use std::str::FromStr;

use cavenav_core::{CaveMap, Preset};
use serde::{Deserialize, Serialize};

use crate::{generate_caves, generate_winding, WorldError};

/// A map generator.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Generator {
    /// The authors' winding corridors (the paper's evaluation maps): see [`generate_winding`].
    Winding,
    /// Cellular-automata caves joined into one drivable space: see [`generate_caves`].
    Caves,
}

impl Generator {
    /// Every generator, in a fixed order.
    pub const ALL: [Generator; 2] = [Generator::Winding, Generator::Caves];

    /// The valid names, comma-separated (for messages).
    const NAMES: &'static str = "winding, caves";

    /// Lowercase name, as on the command line and in presets.
    pub fn name(self) -> &'static str {
        match self {
            Generator::Winding => "winding",
            Generator::Caves => "caves",
        }
    }

    /// The map of `seed` under `preset`, with its start and no goal (see [`crate::place_goal`]).
    /// Pure: the same preset and seed give a bit-identical map.
    ///
    /// Errors: [`WorldError::GenerationFailed`] when the preset's settings leave no usable map.
    pub fn generate(&self, preset: &Preset, seed: u64) -> Result<CaveMap, WorldError> {
        match self {
            Generator::Winding => generate_winding(preset, seed).map(|m| m.map),
            Generator::Caves => generate_caves(preset, seed).map(|m| m.map),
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
        assert!(err.contains("`maze`") && err.contains("winding, caves"), "{err}");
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
    }
}
