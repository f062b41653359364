//! Goal placement: one free cell drawn uniformly, as the authors do, among the cells the body
//! can touch from the start.

use cavenav_core::{episode_rng, CaveMap, Cell, SeedStream};
use glam::UVec2;

use crate::rng::below;
use crate::{touchable_cells, WorldError};

/// Draws the goal of the episode with seed `seed` and marks it on `map` (any previous goal
/// becomes free floor first). Returns the goal cell.
///
/// The goal is uniform over the free cells that a body of `radius` cells can touch from the
/// start (see [`touchable_cells`] for the cell-centre approximation). On winding maps that is
/// every free cell, which is the authors' behaviour; nothing else is excluded, so the goal may
/// even be the start cell, as in their simulator. The draw uses the `SeedStream::Goal` stream of
/// `seed` ([`episode_rng`]), so the same seed and map give the same goal.
///
/// Errors: [`WorldError::BadRadius`], [`WorldError::StartTooTight`] (the body does not fit near
/// the start), [`WorldError::NoReachableCell`].
pub fn place_goal(map: &mut CaveMap, seed: u64, radius: f32) -> Result<UVec2, WorldError> {
    map.clear_goal();
    let touchable = touchable_cells(map, radius)?;
    let is_candidate = |(i, cell): (usize, &Cell)| *cell == Cell::Free && touchable[i];
    let count = map.cells().iter().enumerate().filter(|&c| is_candidate(c)).count();
    if count == 0 {
        return Err(WorldError::NoReachableCell { radius });
    }
    let count = u32::try_from(count).map_err(|_| WorldError::NoReachableCell { radius })?;
    let pick = below(&mut episode_rng(seed, SeedStream::Goal), count) as usize;
    let index = map
        .cells()
        .iter()
        .enumerate()
        .filter(|&c| is_candidate(c))
        .nth(pick)
        .map(|(i, _)| i)
        .ok_or(WorldError::NoReachableCell { radius })?;
    let cell = UVec2::new(index as u32 % map.width(), index as u32 / map.width());
    map.set_goal(cell);
    Ok(cell)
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

    #[test]
    fn goal_is_uniform_over_free_cells() {
        // A 4 x 3 free room inside a border: 12 cells, each should come up ~1/12 of the time.
        let mut map = CaveMap::filled(6, 5, Cell::Wall);
        for y in 1..4 {
            for x in 1..5 {
                map.set(x, y, Cell::Free);
            }
        }
        map.start = Vec2::new(2.5, 2.5);
        let mut counts = [0u32; 30];
        for seed in 0..12_000 {
            let g = place_goal(&mut map, seed, 0.4).unwrap();
            counts[(g.y * 6 + g.x) as usize] += 1;
        }
        let hit: Vec<u32> = counts.iter().copied().filter(|&c| c > 0).collect();
        assert_eq!(hit.len(), 12);
        assert!(hit.iter().all(|&c| (850..1150).contains(&c)), "{counts:?}");
    }

    #[test]
    fn unreachable_cells_are_never_the_goal() {
        // Left room 3 x 3 (body fits at its centre), right room behind a 1-cell slit.
        let mut map = CaveMap::filled(11, 5, Cell::Wall);
        for y in 1..4 {
            for x in (1..4).chain(7..10) {
                map.set(x, y, Cell::Free);
            }
        }
        for x in 4..7 {
            map.set(x, 2, Cell::Free);
        }
        map.start = Vec2::new(2.5, 2.5);
        for seed in 0..200 {
            let g = place_goal(&mut map, seed, 1.0).unwrap();
            assert!(g.x <= 3, "seed {seed}: goal {g} behind the slit");
        }
        map.start = Vec2::new(5.5, 2.5);
        assert!(matches!(place_goal(&mut map, 0, 1.0), Err(WorldError::StartTooTight { .. })));
    }
}
