//! The named suites of episodes: the three fixed test maps, fresh winding maps, fresh caves,
//! or any map file.

use crate::error::bail;
use crate::{Context, Result};
use cavenav_core::Preset;
use cavenav_world::{Generator, MapSource, Suite};
use std::path::Path;

use crate::assets;

/// Step limit of an `approach` episode: about 4x the oracle's mean drive there (114 steps), so a
/// recording that has turned away from the goal ends soon.
pub const APPROACH_MAX_STEPS: u32 = 500;

/// Suites known by name.
pub const SUITE_NAMES: &[&str] = &["test1", "test2", "test3", "random", "caves", "approach"];

/// The suite called `name`: `test1`..`test3` (fixed maps, a goal drawn per episode), `random`
/// (a fresh winding map per episode: the paper's Monte Carlo), `caves` (a fresh cave per episode),
/// `approach` (a fresh winding map per episode, the agent started a short drive from the goal
/// facing a random way: demonstrations of the last stretch), or the path of a map file (`.txt`
/// or `.png`), used as a fixed map.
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
        "approach" => {
            return Ok(Suite {
                name: name.into(),
                source: MapSource::Approach(Generator::Winding),
                max_steps: preset.episode.max_steps.min(APPROACH_MAX_STEPS),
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
    bail!("no suite `{name}`: choose from {} or give the path of a map file (.txt or .png)", SUITE_NAMES.join(", "))
}

/// A fixed map must leave the goal somewhere to go.
fn checked(suite: Suite, preset: &Preset) -> Result<Suite> {
    suite.setup(preset, 0, 0).with_context(|| format!("map of suite `{}` cannot host an episode", suite.name))?;
    Ok(suite)
}

/// Resolves every suite of `list`, refusing duplicates and an empty list.
pub fn resolve_suites(list: &[String], preset: &Preset) -> Result<Vec<Suite>> {
    let mut names: Vec<&str> = Vec::new();
    for name in list.iter().map(|s| s.trim()).filter(|s| !s.is_empty()) {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn approach_episodes_start_near_their_goal_with_a_short_limit() {
        let preset = Preset::paper();
        let approach = resolve_suite("approach", &preset).unwrap();
        let random = resolve_suite("random", &preset).unwrap();
        assert_eq!(approach.max_steps, APPROACH_MAX_STEPS);
        let mut moved = 0;
        for index in 0..10 {
            let setup = approach.setup(&preset, 0, index).unwrap();
            let goal = setup.goal.as_vec2() + glam::Vec2::splat(0.5);
            let reach = cavenav_world::APPROACH_MAX_PATH as f32 + preset.agent.radius + 1.0;
            assert!(setup.map.start.distance(goal) <= reach, "episode {index}: start too far from the goal");
            // A winding map's own start is always at heading -90.
            moved += usize::from(setup.map.start_heading_deg != -90.0);
        }
        assert!(moved >= 5, "the start heading follows the goal, not the map");
        // The same seed and index give the same episode; the suite name gives its own seeds.
        let a = approach.setup(&preset, 0, 3).unwrap();
        assert_eq!((a.map.start, a.goal), {
            let b = approach.setup(&preset, 0, 3).unwrap();
            (b.map.start, b.goal)
        });
        assert_ne!(a.seed, random.setup(&preset, 0, 3).unwrap().seed);
    }
}
