//! Goal placement: one free cell drawn uniformly, as the authors do, among the cells the body
//! can touch from the start, except those the body would touch at once.

use cavenav_core::{episode_rng, CaveMap, Cell, SeedStream};
use glam::{UVec2, Vec2};

use crate::rng::below;
use crate::{touchable_cells, WorldError};

/// Gap, in cells, kept between the body at the start and the goal cell: a goal cell lies
/// farther than `radius + GOAL_MIN_GAP` from the start position (measured to the nearest point
/// of the cell's square).
pub(crate) const GOAL_MIN_GAP: f32 = 2.0;

/// Squared distance from `p` to the unit square of cell `(x, y)`.
pub(crate) fn cell_distance2(p: Vec2, x: u32, y: u32) -> f32 {
    let lo = Vec2::new(x as f32, y as f32);
    (lo - p).max(p - (lo + Vec2::ONE)).max(Vec2::ZERO).length_squared()
}

/// Draws the goal of the episode with seed `seed` and marks it on `map` (any previous goal
/// becomes free floor first). Returns the goal cell.
///
/// The goal is uniform over the free cells that a body of `radius` cells can touch from the
/// start (see [`touchable_cells`] for the cell-centre approximation) and that lie farther than
/// `radius + 2` cells from the start position (to the nearest point of the cell).
///
/// **How this differs from the authors.** Their goal is any free cell, uniformly, so it can lie
/// under the agent's body or within its collision probe at the start, and such an episode is
/// won in one step without any driving (here: seed 1000, `test1`, episode 0). Those episodes
/// measure nothing and inflate success rates, so cells within reach of the body plus 2 cells
/// are left out: at least a short drive is always needed. On the paper's
/// maps that excludes about 50 of the ~1700 free cells (the 7 x 7 block around the start).
/// When no cell lies that far (a tiny hand-made map), the rule falls back to the touchable
/// free cells the body does not touch at the start, and fails when there is none.
///
/// The draw uses the `SeedStream::Goal` stream of `seed` ([`episode_rng`]), so the same seed and
/// map give the same goal.
///
/// Errors: [`WorldError::BadRadius`], [`WorldError::StartTooTight`] (the body does not fit near
/// the start), [`WorldError::NoReachableCell`].
pub fn place_goal(map: &mut CaveMap, seed: u64, radius: f32) -> Result<UVec2, WorldError> {
    map.clear_goal();
    let touchable = touchable_cells(map, radius)?;
    let candidates = goal_candidates(map, &touchable, radius);
    let count = u32::try_from(candidates.len()).map_err(|_| WorldError::NoReachableCell { radius })?;
    if count == 0 {
        return Err(WorldError::NoReachableCell { radius });
    }
    let index = candidates[below(&mut episode_rng(seed, SeedStream::Goal), count) as usize];
    let width = map.width();
    let cell = UVec2::new(index as u32 % width, index as u32 / width);
    map.set_goal(cell);
    Ok(cell)
}

/// The cells (row-major indices) [`place_goal`] draws among: the free cells in `touchable`
/// beyond `radius + 2` of the start, or, when there is none, those the body does not touch at
/// the start.
pub(crate) fn goal_candidates(map: &CaveMap, touchable: &[bool], radius: f32) -> Vec<usize> {
    let width = map.width();
    let start = map.start;
    let beyond_distance =
        |i: &usize, reach: f32| cell_distance2(start, *i as u32 % width, *i as u32 / width) > reach * reach;
    let free: Vec<usize> = map
        .cells()
        .iter()
        .enumerate()
        .filter(|&(i, &cell)| cell == Cell::Free && touchable[i])
        .map(|(i, _)| i)
        .collect();
    let beyond: Vec<usize> = free.iter().copied().filter(|i| beyond_distance(i, radius + GOAL_MIN_GAP)).collect();
    if beyond.is_empty() {
        free.into_iter().filter(|i| beyond_distance(i, radius)).collect()
    } else {
        beyond
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate_winding;
    use cavenav_core::Preset;
    use glam::Vec2;

    #[test]
    fn on_winding_maps_every_free_cell_can_be_the_goal() {
        let preset = Preset::paper();
        for seed in 0..30 {
            let map = generate_winding(&preset, seed).unwrap().map;
            let touch = touchable_cells(&map, preset.agent.radius).unwrap();
            let free: Vec<bool> = map.cells().iter().map(|c| *c == Cell::Free).collect();
            assert_eq!(touch, free, "seed {seed}");
        }
    }

    #[test]
    fn goal_is_reproducible_marked_and_replaces_the_old_one() {
        let mut map = generate_winding(&Preset::paper(), 4).unwrap().map;
        let a = place_goal(&mut map, 99, 1.0).unwrap();
        assert_eq!(map.goal(), Some(a));
        let b = place_goal(&mut map, 99, 1.0).unwrap();
        assert_eq!(a, b, "same seed, same goal, even with a goal already on the map");
        let c = place_goal(&mut map, 100, 1.0).unwrap();
        assert_eq!(map.goal(), Some(c));
        assert_eq!(map.cells().iter().filter(|c| **c == Cell::Goal).count(), 1);
    }

    /// A free `w x h` room inside a one-cell border, start at `start`.
    fn room(w: u32, h: u32, start: Vec2) -> CaveMap {
        let mut map = CaveMap::filled(w + 2, h + 2, Cell::Wall);
        for y in 1..=h {
            for x in 1..=w {
                map.set(x, y, Cell::Free);
            }
        }
        map.start = start;
        map
    }

    #[test]
    fn goal_is_uniform_over_the_cells_beyond_reach_of_the_start() {
        // A 10 x 1 strip of free cells 1..=10 (row 1), start at the centre of cell 1: with
        // radius 0.4 the cells whose square lies within 2.4 of (1.5, 1.5) are 1, 2 and 3
        // (cell 3 starts at x = 3, 1.5 away; cell 4 at x = 4, exactly 2.5 > 2.4 away).
        let mut map = room(10, 1, Vec2::new(1.5, 1.5));
        let mut counts = [0u32; 12];
        for seed in 0..14_000 {
            let g = place_goal(&mut map, seed, 0.4).unwrap();
            assert_eq!(g.y, 1);
            counts[g.x as usize] += 1;
        }
        assert_eq!(&counts[..4], &[0, 0, 0, 0], "too near the start: {counts:?}");
        // 7 cells (4..=10), each ~2000 times.
        assert!(counts[4..11].iter().all(|&c| (1800..2200).contains(&c)), "{counts:?}");
    }

    #[test]
    fn the_goal_is_never_within_reach_of_the_body_at_the_start() {
        // The paper's maps and body: no goal cell within radius + 2 of the start, so no episode
        // is won before the agent drives (the authors' uniform draw allows it).
        let preset = Preset::paper();
        let radius = preset.agent.radius;
        for map_seed in [17, 20, 26] {
            let mut map = generate_winding(&preset, map_seed).unwrap().map;
            for seed in 0..400 {
                let g = place_goal(&mut map, seed, radius).unwrap();
                let d = cell_distance2(map.start, g.x, g.y).sqrt();
                assert!(d > radius + GOAL_MIN_GAP, "map {map_seed}, seed {seed}: goal {g} at {d}");
            }
        }
    }

    #[test]
    fn a_room_too_small_for_the_gap_still_gets_a_goal() {
        // 3 x 3 room: every cell is within reach of the start; fall back to the free cells
        // the body does not touch at the start: all but the middle one.
        let mut map = room(3, 3, Vec2::new(2.5, 2.5));
        let goals: std::collections::BTreeSet<_> =
            (0..300).map(|seed| place_goal(&mut map, seed, 0.4).unwrap().to_array()).collect();
        assert_eq!(goals.len(), 8, "{goals:?}");
        assert!(!goals.contains(&[2, 2]), "{goals:?}");
        // Radius 1 touches all 9 from the middle: no goal can be drawn.
        assert!(matches!(place_goal(&mut map, 0, 1.0), Err(WorldError::NoReachableCell { .. })));
    }

    #[test]
    fn unreachable_cells_are_never_the_goal() {
        // Left room 5 x 3 (body fits on its middle row), right room behind a 1-cell slit.
        let mut map = CaveMap::filled(15, 5, Cell::Wall);
        for y in 1..4 {
            for x in (1..6).chain(9..14) {
                map.set(x, y, Cell::Free);
            }
        }
        for x in 6..9 {
            map.set(x, 2, Cell::Free);
        }
        map.start = Vec2::new(2.5, 2.5);
        for seed in 0..200 {
            let g = place_goal(&mut map, seed, 1.0).unwrap();
            assert!(g.x <= 5, "seed {seed}: goal {g} behind the slit");
        }
        map.start = Vec2::new(7.5, 2.5);
        assert!(matches!(place_goal(&mut map, 0, 1.0), Err(WorldError::StartTooTight { .. })));
    }
}
