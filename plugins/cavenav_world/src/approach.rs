//! Approach episodes: the agent starts a short drive from the goal, facing roughly its way.
//!
//! On the paper's maps the goal is drawn anywhere and the drive to it is long, so a recording
//! holds one approach per episode, and the hard ones (a goal in a corner, against a wall, just
//! round a wall's tip) are rare. The paper's authors name this gap (their policy had "not any
//! training data relating to ... a goal located in a corner or against a wall") and propose
//! recording with varied goal locations. Starting near the goal makes every episode such a
//! recording: the goal is within the camera's 120 degrees at the start two times in three
//! (unless a wall hides it), at its edge often, and a 90-degree turn away at most.

use cavenav_core::{episode_rng, CaveMap, SeedStream};
use glam::{UVec2, Vec2};

use crate::goal::{cell_distance2, GOAL_MIN_GAP};
use crate::grid::{path_lengths, Dims};
use crate::rng::below;
use crate::{reachable_centres, WorldError};

/// Farthest start, in 4-neighbour steps between cell centres the body fits on, from a centre
/// where the body touches the goal: about 200 forward steps, beyond the camera's 12.4-cell range.
pub const APPROACH_MAX_PATH: u32 = 20;

/// Moves the start of `map` to a cell centre at most [`APPROACH_MAX_PATH`] steps from touching
/// the goal cell `goal` (and, as for goal placement, farther than `radius + 2` cells from it),
/// drawn uniformly from the `SeedStream::Start` stream of `seed`. The heading is the bearing of
/// the goal cell's centre, rounded to 5 degrees, turned by a multiple of 5 degrees drawn
/// uniformly from -90..=90. Only centres reachable from the map's own start are candidates.
/// When none qualifies (a tiny map), the start is left as it was.
///
/// Errors: as [`reachable_centres`].
pub fn start_near_goal(map: &mut CaveMap, seed: u64, goal: UVec2, radius: f32) -> Result<(), WorldError> {
    let reachable = reachable_centres(map, radius)?;
    let dims = Dims { w: map.width() as usize, h: map.height() as usize };
    let centre = |i: usize| Vec2::new((i % dims.w) as f32 + 0.5, (i / dims.w) as f32 + 0.5);
    let gap2 = |i: usize| cell_distance2(centre(i), goal.x, goal.y);
    let touching: Vec<usize> = (0..dims.len()).filter(|&i| reachable[i] && gap2(i) <= radius * radius).collect();
    let lengths = path_lengths(&reachable, dims, &touching);
    let far2 = (radius + GOAL_MIN_GAP).powi(2);
    let candidates: Vec<usize> =
        (0..dims.len()).filter(|&i| lengths[i] <= APPROACH_MAX_PATH && gap2(i) > far2).collect();
    let Ok(count) = u32::try_from(candidates.len()) else { return Ok(()) };
    if count == 0 {
        return Ok(());
    }
    let mut rng = episode_rng(seed, SeedStream::Start);
    let start = centre(candidates[below(&mut rng, count) as usize]);
    let to_goal = goal.as_vec2() + Vec2::splat(0.5) - start;
    let bearing = (to_goal.y.atan2(to_goal.x).to_degrees() / 5.0).round() * 5.0;
    let offset = below(&mut rng, 37) as f32 * 5.0 - 90.0;
    map.start = start;
    map.start_heading_deg = (bearing + offset + 180.0).rem_euclid(360.0) - 180.0;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{generate_winding, place_goal};
    use cavenav_core::Preset;

    #[test]
    fn starts_lie_near_the_goal_on_reachable_centres_and_repeat_with_the_seed() {
        let preset = Preset::paper();
        let radius = preset.agent.radius;
        let mut headings = std::collections::BTreeSet::new();
        for seed in 0..20 {
            let mut map = generate_winding(&preset, seed).unwrap().map;
            let goal = place_goal(&mut map, seed, radius).unwrap();
            let reachable = reachable_centres(&map, radius).unwrap();
            let mut again = map.clone();
            start_near_goal(&mut map, seed, goal, radius).unwrap();
            start_near_goal(&mut again, seed, goal, radius).unwrap();
            assert_eq!((map.start, map.start_heading_deg), (again.start, again.start_heading_deg));
            let cell = map.start.floor();
            let i = cell.y as usize * map.width() as usize + cell.x as usize;
            assert!(reachable[i], "seed {seed}: the start must be a reachable centre");
            let gap = cell_distance2(map.start, goal.x, goal.y).sqrt();
            // A path of at most 20 steps between centres, plus the body's reach.
            assert!(gap > radius + GOAL_MIN_GAP && gap <= APPROACH_MAX_PATH as f32 + radius, "seed {seed}: gap {gap}");
            assert_eq!(map.start_heading_deg % 5.0, 0.0);
            assert!((-180.0..180.0).contains(&map.start_heading_deg));
            let to_goal = goal.as_vec2() + Vec2::splat(0.5) - map.start;
            let off =
                (map.start_heading_deg - to_goal.y.atan2(to_goal.x).to_degrees() + 540.0).rem_euclid(360.0) - 180.0;
            assert!(off.abs() <= 92.5, "seed {seed}: heading {off} degrees off the goal");
            headings.insert(map.start_heading_deg as i32);
        }
        assert!(headings.len() > 10, "headings should vary: {headings:?}");
    }

    #[test]
    fn a_map_with_no_start_far_enough_keeps_its_start() {
        // A 4 x 4 room: every centre the body fits on is within 3 cells of every free cell.
        let mut map = CaveMap::filled(6, 6, cavenav_core::Cell::Wall);
        for y in 1..5 {
            for x in 1..5 {
                map.set(x, y, cavenav_core::Cell::Free);
            }
        }
        map.start = Vec2::new(2.5, 2.5);
        let before = (map.start, map.start_heading_deg);
        let goal = place_goal(&mut map, 3, 1.0).unwrap();
        start_near_goal(&mut map, 3, goal, 1.0).unwrap();
        assert_eq!((map.start, map.start_heading_deg), before);
    }
}
