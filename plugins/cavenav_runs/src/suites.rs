//! The named suites of episodes: the three fixed test maps, fresh winding maps, fresh caves,
//! fresh maps of each mine family, the hand-drawn maps, or any map file.

use crate::error::bail;
use crate::{Context, Result};
use cavenav_core::{CaveMap, Preset};
use cavenav_world::{name_hash, Generator, MapFileProblem, MapSource, Suite, WorldError};
use std::path::Path;

use crate::assets;

/// Step limit of an `approach` episode: about 4x the oracle's mean drive there (114 steps), so a
/// recording that has turned away from the goal ends soon.
pub const APPROACH_MAX_STEPS: u32 = 500;

/// Suites known by name (besides `handdrawn/NAME`, one hand-drawn map).
pub const SUITE_NAMES: &[&str] = &[
    "test1",
    "test2",
    "test3",
    "random",
    "caves",
    "approach",
    "pillars",
    "drifts",
    "loops",
    "chambers",
    "ramps",
    "pinches",
    "mixed",
    "handdrawn",
];

/// The suites of the mine families: a fresh map of the generator of that name per episode.
const MINE_SUITES: [&str; 7] = ["pillars", "drifts", "loops", "chambers", "ramps", "pinches", "mixed"];

/// The suite called `name`: `test1`..`test3` (fixed maps, a goal drawn per episode), `random`
/// (a fresh winding map per episode: the paper's Monte Carlo), `caves` (a fresh cave per episode),
/// `approach` (a fresh winding map per episode, the agent started a short drive from the goal
/// facing a random way: demonstrations of the last stretch), a mine family (`pillars`, `drifts`,
/// `loops`, `chambers`, `ramps`, `pinches`, `mixed`: a fresh map of that generator per episode,
/// with the step limit of its preset section), `handdrawn` (the hand-drawn maps of
/// `assets/maps/handdrawn/` in turn, episode `i` on map `i % 8`) or `handdrawn/NAME` (one of
/// them), or the path of a map file (`.txt` or `.png`), used as a fixed map.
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
        "handdrawn" => return handdrawn(preset),
        _ if MINE_SUITES.contains(&name) => {
            let generator: Generator = name.parse()?;
            return Ok(generated(MapSource::Generated(generator), generator.max_steps(preset)));
        }
        _ => {}
    }
    if let Some(map) = name.strip_prefix("handdrawn/") {
        let Some((_, text)) = assets::HANDDRAWN.iter().find(|(n, _)| *n == map) else {
            let names: Vec<&str> = assets::HANDDRAWN.iter().map(|(n, _)| *n).collect();
            bail!("no hand-drawn map `{map}`: choose from {}", names.join(", "));
        };
        let file = format!("built-in map `{name}`");
        let map = cavenav_world::parse_text(text, &file)?;
        let max_steps = preset.handdrawn.max_steps;
        return checked(
            Suite { name: name.into(), seed_name: None, source: MapSource::Fixed(map), max_steps },
            preset,
            &file,
        );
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

/// Whether the suite called `name` is the hand-drawn one or one of its maps, whose episodes run
/// under the `handdrawn` section's settings.
pub fn is_handdrawn(name: &str) -> bool {
    name == "handdrawn" || name.starts_with("handdrawn/")
}

/// The `handdrawn` suite: every hand-drawn map, checked, in turn.
fn handdrawn(preset: &Preset) -> Result<Suite> {
    let mut maps = Vec::with_capacity(assets::HANDDRAWN.len());
    for (name, text) in assets::HANDDRAWN {
        let file = format!("built-in map `handdrawn/{name}`");
        let map = cavenav_world::parse_text(text, &file)?;
        check_fixed(&map, preset, &file)?;
        maps.push(map);
    }
    let suite = Suite {
        name: "handdrawn".into(),
        seed_name: None,
        source: MapSource::Cycle(maps),
        max_steps: preset.handdrawn.max_steps,
    };
    for index in 0..assets::HANDDRAWN.len() as u64 {
        suite
            .setup(preset, 0, index)
            .with_context(|| format!("map {index} of suite `handdrawn` cannot host an episode"))?;
    }
    Ok(suite)
}

/// A fixed map must host an episode: checked before any episode runs. A goal that the world's
/// cell-centre test calls unreachable is asked of the oracle's finer planner too, which passes
/// gaps the body clears only off a cell centre.
fn checked(suite: Suite, preset: &Preset, file: &str) -> Result<Suite> {
    let MapSource::Fixed(map) = &suite.source else { return Ok(suite) };
    check_fixed(map, preset, file)?;
    suite.setup(preset, 0, 0).with_context(|| format!("map of suite `{}` cannot host an episode", suite.name))?;
    Ok(suite)
}

/// [`cavenav_world::check_map`], with the planner's second opinion on an unreachable goal.
fn check_fixed(map: &CaveMap, preset: &Preset, file: &str) -> Result<()> {
    match cavenav_world::check_map(map, preset, file) {
        Ok(_) => Ok(()),
        Err(WorldError::MapFile { problem: MapFileProblem::GoalUnreachable { .. }, .. })
            if planner_reaches_goal(map, preset) =>
        {
            Ok(())
        }
        Err(e) => Err(e.into()),
    }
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

    #[test]
    fn mine_suites_draw_fresh_maps_with_their_own_limits_and_seeds() {
        let preset = assets::load_preset("paper").unwrap();
        let random = resolve_suite("random", &preset).unwrap();
        for name in MINE_SUITES {
            let suite = resolve_suite(name, &preset).unwrap();
            let generator: Generator = name.parse().unwrap();
            assert!(matches!(suite.source, MapSource::Generated(g) if g == generator), "{name}");
            assert_eq!(suite.max_steps, generator.max_steps(&preset), "{name}");
            let (a, b) = (suite.setup(&preset, 0, 0).unwrap(), suite.setup(&preset, 0, 1).unwrap());
            assert_ne!(a.map, b.map, "{name}: a fresh map per episode");
            assert_ne!(a.seed, random.setup(&preset, 0, 0).unwrap().seed, "{name}: its own seeds");
            let run = crate::sim::suite_preset(&suite, &preset);
            assert_eq!(Some(run.expert.explore), generator.expert_explore(&preset), "{name}");
        }
        assert_eq!(resolve_suite("mixed", &preset).unwrap().setup(&preset, 0, 0).unwrap().map.width(), 120);
        // `winding` is a generator, not a suite: unchanged.
        assert!(resolve_suite("winding", &preset).is_err());
    }

    #[test]
    fn the_hand_drawn_suite_runs_its_maps_in_turn() {
        let preset = assets::load_preset("paper").unwrap();
        let suite = resolve_suite("handdrawn", &preset).unwrap();
        let MapSource::Cycle(maps) = &suite.source else { panic!("a cycle of maps") };
        assert_eq!(maps.len(), assets::HANDDRAWN.len());
        assert!(maps.len() >= 8);
        assert_eq!(suite.max_steps, preset.handdrawn.max_steps);
        for index in 0..2 * maps.len() as u64 {
            let setup = suite.setup(&preset, 0, index).unwrap();
            let map = &maps[index as usize % maps.len()];
            assert_eq!(
                (setup.map.width(), setup.map.height(), setup.map.start),
                (map.width(), map.height(), map.start)
            );
        }
        assert!(maps.iter().any(|m| (m.width(), m.height()) == (120, 90)), "the large map");
        // One map alone, by name; a wrong name lists the right ones.
        let spiral = resolve_suite("handdrawn/spiral", &preset).unwrap();
        assert!(matches!(spiral.source, MapSource::Fixed(_)));
        assert_eq!(crate::sim::suite_preset(&spiral, &preset).expert.explore, preset.handdrawn.expert_explore);
        let err = resolve_suite("handdrawn/maze", &preset).unwrap_err().to_string();
        assert!(err.contains("maze") && err.contains("spiral"), "{err}");
    }

    #[test]
    fn the_paper_preset_file_writes_out_the_mine_sections_defaults() {
        let file = assets::load_preset("paper").unwrap();
        let defaults = Preset::paper();
        assert_eq!(file.pillars, defaults.pillars);
        assert_eq!(file.drifts, defaults.drifts);
        assert_eq!(file.loops, defaults.loops);
        assert_eq!(file.chambers, defaults.chambers);
        assert_eq!(file.ramps, defaults.ramps);
        assert_eq!(file.pinches, defaults.pinches);
        assert_eq!(file.mixed, defaults.mixed);
        assert_eq!(file.handdrawn, defaults.handdrawn);
    }
}
