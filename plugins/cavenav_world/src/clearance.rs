//! Where the agent's disk-shaped body fits, where it can get to from the start, and which cells
//! it can touch: shared by goal placement, the cave generator and planners.
//!
//! **Approximation.** The body is a closed disk of radius `radius` (cells). Candidate body
//! positions are the cell centres only: a centre is *safe* when the disk there overlaps no wall
//! cell (touching counts; cells outside the grid are walls). Two 4-adjacent safe centres are
//! taken to be joined by a straight safe move. Positions between centres are not examined, so a
//! gap the body could squeeze through only off-centre counts as closed: the sets below err on
//! the side of "not reachable".

use cavenav_core::{CaveMap, Cell};

use crate::grid::{clearance_mask, dilate, disk_stencil, flood_fill, Dims};
use crate::WorldError;

fn dims(map: &CaveMap) -> Dims {
    Dims { w: map.width() as usize, h: map.height() as usize }
}

fn wall_mask(map: &CaveMap) -> Vec<bool> {
    map.cells().iter().map(|c| *c == Cell::Wall).collect()
}

fn check_radius(radius: f32) -> Result<(), WorldError> {
    if radius.is_finite() && radius > 0.0 {
        Ok(())
    } else {
        Err(WorldError::BadRadius(radius))
    }
}

/// For each cell, row-major (`y * width + x`): whether a disk of `radius` cells centred on the
/// cell centre overlaps no wall cell. The goal cell is not a wall. A non-positive or non-finite
/// radius is treated as zero (the cell itself must not be a wall).
///
/// Cost: `O(cells x stencil)`, where the stencil is the `~(2 radius + 1)^2` cells a disk covers.
pub fn clearance_grid(map: &CaveMap, radius: f32) -> Vec<bool> {
    let radius = if radius.is_finite() { radius.max(0.0) } else { 0.0 };
    clearance_mask(&wall_mask(map), dims(map), &disk_stencil(radius))
}

/// The safe cell centres (see [`clearance_grid`]) connected to the start, row-major.
///
/// The flood starts from the safe centres within one cell of `map.start` (the start cell's own
/// centre when the start is a cell centre and the body fits there).
///
/// Errors: [`WorldError::BadRadius`]; [`WorldError::StartTooTight`] when no safe centre lies
/// within one cell of the start.
pub fn reachable_centres(map: &CaveMap, radius: f32) -> Result<Vec<bool>, WorldError> {
    check_radius(radius)?;
    let dims = dims(map);
    let safe = clearance_grid(map, radius);
    let start = map.start;
    let (sx, sy) = (start.x.floor() as i64, start.y.floor() as i64);
    let mut seeds = Vec::with_capacity(9);
    for y in sy - 1..=sy + 1 {
        for x in sx - 1..=sx + 1 {
            if x < 0 || y < 0 || x >= dims.w as i64 || y >= dims.h as i64 {
                continue;
            }
            let i = y as usize * dims.w + x as usize;
            let centre = glam::Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            if safe[i] && centre.distance(start) <= 1.0 {
                seeds.push(i);
            }
        }
    }
    if seeds.is_empty() {
        return Err(WorldError::StartTooTight { x: start.x, y: start.y, radius });
    }
    let mut reachable = vec![false; dims.len()];
    flood_fill(&safe, dims, &seeds, &mut reachable, &mut Vec::new());
    Ok(reachable)
}

/// The non-wall cells (free or goal) that the body can touch from some reachable centre (see
/// [`reachable_centres`]), row-major. These are the cells a goal may be placed on.
///
/// Errors: as [`reachable_centres`].
pub fn touchable_cells(map: &CaveMap, radius: f32) -> Result<Vec<bool>, WorldError> {
    let reachable = reachable_centres(map, radius)?;
    Ok(dilate(&reachable, &wall_mask(map), dims(map), &disk_stencil(radius)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec2;

    /// Two 5 x 5 rooms (interior 3 x 3 each) joined by a 1-cell slit: the body of radius 1 fits
    /// only at each room's centre and cannot pass the slit.
    fn two_rooms() -> CaveMap {
        let mut m = CaveMap::filled(11, 5, Cell::Wall);
        for y in 1..4 {
            for x in (1..4).chain(7..10) {
                m.set(x, y, Cell::Free);
            }
        }
        for x in 4..7 {
            m.set(x, 2, Cell::Free);
        }
        m.start = Vec2::new(2.5, 2.5);
        m
    }

    #[test]
    fn a_slit_narrower_than_the_body_separates() {
        let m = two_rooms();
        let safe = clearance_grid(&m, 1.0);
        assert_eq!(safe.iter().filter(|s| **s).count(), 2, "only the two room centres");
        let reach = reachable_centres(&m, 1.0).unwrap();
        assert!(reach[2 * 11 + 2] && !reach[2 * 11 + 8]);
        let touch = touchable_cells(&m, 1.0).unwrap();
        // The left room's 9 cells; the slit starts 1.5 cells from the safe centre: out of reach.
        assert_eq!(touch.iter().filter(|t| **t).count(), 9);
        assert!(touch[11 + 1] && !touch[2 * 11 + 4]);
        // A small body passes the slit and touches everything free.
        let touch = touchable_cells(&m, 0.4).unwrap();
        assert_eq!(touch.iter().filter(|t| **t).count(), m.free_cells().count());
    }

    #[test]
    fn start_too_tight_and_bad_radius_are_errors() {
        let mut m = two_rooms();
        m.start = Vec2::new(5.5, 2.5); // in the slit
        assert!(matches!(reachable_centres(&m, 1.0), Err(WorldError::StartTooTight { .. })));
        assert!(matches!(touchable_cells(&m, f32::NAN), Err(WorldError::BadRadius(_))));
        assert!(matches!(touchable_cells(&m, 0.0), Err(WorldError::BadRadius(_))));
    }

    #[test]
    fn an_off_centre_start_seeds_from_nearby_centres() {
        let mut m = two_rooms();
        m.start = Vec2::new(3.2, 2.9); // in cell (3, 2), 0.8 from the safe centre (2.5, 2.5)
        assert!(reachable_centres(&m, 1.0).unwrap()[2 * 11 + 2]);
    }
}
