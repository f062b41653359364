//! The named suites of episodes: the three fixed test maps, fresh winding maps, fresh caves,
//! or any map file.

use anyhow::{bail, Context, Result};
use cavenav_core::Preset;
use cavenav_world::{Generator, MapSource, Suite};
use std::path::Path;

use crate::assets;

/// Suites known by name.
pub const SUITE_NAMES: &[&str] = &["test1", "test2", "test3", "random", "caves"];

/// The suite called `name`: `test1`..`test3` (fixed maps, a goal drawn per episode), `random`
/// (a fresh winding map per episode: the paper's Monte Carlo), `caves` (a fresh cave per episode),
/// or the path of a map file (`.txt` or `.png`), used as a fixed map.
pub fn resolve_suite(name: &str, preset: &Preset) -> Result<Suite> {
    let fixed = |map, name: &str| Suite {
        name: name.to_string(),
        source: MapSource::Fixed(map),
        max_steps: preset.episode.max_steps,
    };
    if let Some((_, text)) = assets::MAPS.iter().find(|(n, _)| *n == name) {
        let map = cavenav_world::parse_text(text, &format!("built-in map `{name}`"))?;
        return checked(fixed(map, name), preset);
    }
    match name {
        "random" => {
            return Ok(Suite {
                name: name.into(),
                source: MapSource::Generated(Generator::Winding),
                max_steps: preset.episode.max_steps,
            });
        }
        "caves" => {
            return Ok(Suite {
                name: name.into(),
                source: MapSource::Generated(Generator::Caves),
                max_steps: preset.caves.max_steps,
            });
        }
        _ => {}
    }
    let path = Path::new(name);
    if path.extension().is_some() && path.exists() {
        let map = cavenav_world::load_map(path)?;
        return checked(fixed(map, name), preset);
    }
    bail!(
        "no suite `{name}`: choose from {} or give the path of a map file (.txt or .png)",
        SUITE_NAMES.join(", ")
    )
}

/// A fixed map must leave the goal somewhere to go.
fn checked(suite: Suite, preset: &Preset) -> Result<Suite> {
    suite
        .setup(preset, 0, 0)
        .with_context(|| format!("map of suite `{}` cannot host an episode", suite.name))?;
    Ok(suite)
}

/// Parses `a,b,c` into suites, refusing duplicates.
pub fn resolve_suites(list: &str, preset: &Preset) -> Result<Vec<Suite>> {
    let mut names: Vec<&str> = Vec::new();
    for name in list.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        if names.contains(&name) {
            bail!("suite `{name}` is listed twice");
        }
        names.push(name);
    }
    if names.is_empty() {
        bail!("no suite given: choose from {}", SUITE_NAMES.join(", "));
    }
    names.into_iter().map(|n| resolve_suite(n, preset)).collect()
}
