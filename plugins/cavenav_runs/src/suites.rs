//! The named suites of episodes: the three fixed test maps, fresh winding maps, fresh caves,
//! or any map file.

use crate::error::bail;
use crate::{Context, Result};
use cavenav_core::{CaveMap, Preset};
use cavenav_world::{name_hash, Generator, MapFileProblem, MapSource, Suite, WorldError};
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
///
/// A map file's suite is named by the file's name and the hash of its contents
/// (`maze.txt#0123abcd4567ef89`), and its episodes are seeded from the contents alone: the same
/// map gives the same episodes wherever it is and however its path is spelled. A map is
/// checked before any episode (`cavenav_world::check_map`): a start whose body touches a wall,
/// no room for the body, a goal the body cannot reach are errors naming the file.
pub fn resolve_suite(name: &str, preset: &Preset) -> Result<Suite> {
    let generated = |source, max_steps| Suite { name: name.into(), seed_name: None, source, max_steps };
    if let Some((_, text)) = assets::MAPS.iter().find(|(n, _)| *n == name) {
        let map = cavenav_world::parse_text(text, &format!("built-in map `{name}`"))?;
        let suite = Suite {
            name: name.into(),
            seed_name: None,
            source: MapSource::Fixed(map),
            max_steps: preset.episode.max_steps,
        };
        return checked(suite, preset, &format!("built-in map `{name}`"));
    }
    match name {
        "random" => return Ok(generated(MapSource::Generated(Generator::Winding), preset.episode.max_steps)),
        "approach" => {
            let max_steps = preset.episode.max_steps.min(APPROACH_MAX_STEPS);
            return Ok(generated(MapSource::Approach(Generator::Winding), max_steps));
        }
        "caves" => return Ok(generated(MapSource::Generated(Generator::Caves), preset.caves.max_steps)),
        _ => {}
    }
    let path = Path::new(name);
    if path.extension().is_some() && path.exists() {
        let map = cavenav_world::load_map(path)?;
        let hash = format!("{:016x}", name_hash(&cavenav_world::to_text(&map)));
        let file = path.file_name().map_or_else(|| name.to_string(), |f| f.to_string_lossy().into_owned());
        let suite = Suite {
            name: format!("{file}#{hash}"),
            seed_name: Some(format!("map:{hash}")),
            source: MapSource::Fixed(map),
            max_steps: preset.episode.max_steps,
        };
        return checked(suite, preset, name);
    }
    bail!("no suite `{name}`: choose from {} or give the path of a map file (.txt or .png)", SUITE_NAMES.join(", "))
}

/// A fixed map must host an episode: checked before any episode runs. A goal that the world's
/// cell-centre test calls unreachable is asked of the oracle's finer planner too, which passes
/// gaps the body clears only off a cell centre.
fn checked(suite: Suite, preset: &Preset, file: &str) -> Result<Suite> {
    let MapSource::Fixed(map) = &suite.source else { return Ok(suite) };
    match cavenav_world::check_map(map, preset, file) {
        Ok(_) => {}
        Err(WorldError::MapFile { problem: MapFileProblem::GoalUnreachable { .. }, .. })
            if planner_reaches_goal(map, preset) => {}
        Err(e) => return Err(e.into()),
    }
    suite.setup(preset, 0, 0).with_context(|| format!("map of suite `{}` cannot host an episode", suite.name))?;
    Ok(suite)
}

/// Whether the oracle's planner finds a path of the bare body to the map's goal, on its finest
/// lattice.
fn planner_reaches_goal(map: &CaveMap, preset: &Preset) -> bool {
    let settings =
        cavenav_drivers::PlanSettings { radius: preset.agent.radius, margin: 0.0, goal_reach: 0.0, subdivisions: 8 };
    cavenav_drivers::plan_path(map, map.start, &settings).is_ok()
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
