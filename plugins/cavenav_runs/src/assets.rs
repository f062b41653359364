//! Files shipped inside the binary (presets, the fixed test maps and the hand-drawn maps), so `cavenav` works from
//! any directory. A path on the command line always wins over a built-in name.

use crate::error::bail;
use crate::{Context, Result};
use cavenav_core::Preset;
use std::path::Path;

/// Built-in presets, by name.
pub const PRESETS: &[(&str, &str)] = &[
    ("paper", include_str!("../../../assets/presets/paper.toml")),
    ("odometry-noise", include_str!("../../../assets/presets/odometry-noise.toml")),
];

/// Built-in fixed maps, by name.
pub const MAPS: &[(&str, &str)] = &[
    ("test1", include_str!("../../../assets/maps/test1.txt")),
    ("test2", include_str!("../../../assets/maps/test2.txt")),
    ("test3", include_str!("../../../assets/maps/test3.txt")),
];

/// The hand-drawn maps (`assets/maps/handdrawn/`, drawn by `tools/draw_maps.py`), by name: the
/// `handdrawn` suite runs them in this order.
pub const HANDDRAWN: &[(&str, &str)] = &[
    ("drift", include_str!("../../../assets/maps/handdrawn/drift.txt")),
    ("loop", include_str!("../../../assets/maps/handdrawn/loop.txt")),
    ("chambers", include_str!("../../../assets/maps/handdrawn/chambers.txt")),
    ("zigzag", include_str!("../../../assets/maps/handdrawn/zigzag.txt")),
    ("pillars", include_str!("../../../assets/maps/handdrawn/pillars.txt")),
    ("spiral", include_str!("../../../assets/maps/handdrawn/spiral.txt")),
    ("pinch", include_str!("../../../assets/maps/handdrawn/pinch.txt")),
    ("large", include_str!("../../../assets/maps/handdrawn/large.txt")),
];

/// Loads a preset by built-in name (`paper`) or from a TOML file path.
pub fn load_preset(name_or_path: &str) -> Result<Preset> {
    if let Some((name, text)) = PRESETS.iter().find(|(n, _)| *n == name_or_path) {
        let mut preset = Preset::from_toml(text, &format!("built-in preset `{name}`"))?;
        preset.name = name.to_string();
        return Ok(preset);
    }
    let path = Path::new(name_or_path);
    if !path.exists() {
        let names: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
        bail!("no preset `{name_or_path}`: give a built-in name ({}) or the path of a TOML file", names.join(", "));
    }
    Preset::load(path).with_context(|| format!("loading preset {}", path.display()))
}

/// An error of a run under the preset `name_or_path`, naming the preset when it is a file (its
/// settings may be what made the run impossible, as a map that cannot be generated).
pub(crate) fn under_preset(error: crate::Error, name_or_path: &str) -> crate::Error {
    if PRESETS.iter().any(|(n, _)| *n == name_or_path) {
        error
    } else {
        crate::Error::Context { context: format!("preset {name_or_path}"), inner: Box::new(error) }
    }
}
