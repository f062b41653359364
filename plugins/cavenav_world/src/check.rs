//! Checking, before any episode runs, that a map can host episodes that mean something: the
//! body does not start in contact with a wall, and the goal can be reached.

use cavenav_core::{CaveMap, Cell, Preset};
use glam::{IVec2, UVec2, Vec2};

use crate::goal::{cell_distance2, goal_candidates};
use crate::{clearance_grid, touchable_cells, Location, MapFileProblem, WorldError};

/// What [`check_map`] found about a map it accepted.
#[derive(Clone, Debug, PartialEq)]
pub struct MapCheck {
    /// Cell centres where the body fits (see [`clearance_grid`]).
    pub safe_centres: usize,
    /// The non-wall cells the body can touch from the start (see [`touchable_cells`]).
    pub touchable_cells: usize,
    /// The goal the episodes get.
    pub goal: GoalCheck,
}

/// The goal of a checked map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GoalCheck {
    /// The map's own goal cell, which every episode drives to.
    Fixed {
        /// The goal cell.
        cell: UVec2,
        /// Straight-line distance the body's centre must cover before it can touch the goal
        /// (from the start to the goal cell's square, less the radius), in cells. 0 when the
        /// body touches the goal at the start already: every episode is won at its first step.
        distance: f32,
    },
    /// No goal in the map: each episode draws one with [`crate::place_goal`], among these many
    /// free cells, all touchable from the start.
    Drawn {
        /// The free cells a goal is drawn from.
        candidates: usize,
    },
}

/// Checks that `map` (read from `path`, which errors name) can host episodes under `preset`.
/// Call it once when a suite's map is loaded, before any episode.
///
/// The body is the closed disk of `preset.agent.radius` cells around the agent's position, as
/// in physics, where a wall cell whose square lies within the radius of the centre (touching
/// counts), or the rock outside the grid, is a contact and ends the episode as a crash. The
/// rules, in order:
///
/// 1. The map itself is valid ([`CaveMap::validate`]).
/// 2. The body at the start touches no wall (else every episode crashes at its first step):
///    [`MapFileProblem::StartTouchesWall`], naming the nearest wall cell.
/// 3. The body fits somewhere: at least one cell centre where the disk touches no wall
///    ([`clearance_grid`]): [`MapFileProblem::NoRoomForBody`].
/// 4. The body can leave the start: a cell centre where it fits lies within one cell of the
///    start ([`crate::reachable_centres`]): [`MapFileProblem::StartBoxedIn`].
/// 5. With a goal cell in the map: the body can touch it from the start along 4-neighbour moves
///    between cell centres where it fits ([`touchable_cells`]), else every episode times out:
///    [`MapFileProblem::GoalUnreachable`]. And the straight-line distance to it, at
///    `agent.forward_step` per step, fits in `episode.max_steps` (the step limit of fixed-map
///    suites): [`MapFileProblem::GoalTooFar`].
/// 6. Without a goal cell, each episode draws one with [`crate::place_goal`], which draws only
///    among the free cells touchable from the start: a drawn goal is always reachable in the
///    same sense, and rule 4 leaves at least one such cell (the one under a centre the body
///    reaches). One of them must lie beyond the body at the start (`place_goal` never draws
///    a cell the body touches there, which would end the episode at once), else
///    [`MapFileProblem::NoRoomForGoal`]; so `place_goal` cannot fail on a map that passed.
///
/// Reachability is that of [`clearance_grid`]'s cell-centre model: it errs on the side of
/// "unreachable" (a gap the body passes only off-centre counts as closed), so a map refused by
/// rule 5 may still be drivable by a careful driver; rule 5's distance is a lower bound, so it
/// never refuses a goal that could be reached in time.
///
/// Errors: [`WorldError::MapFile`] with [`Location::Whole`] and one of the problems above
/// (or [`MapFileProblem::Invalid`]); [`WorldError::BadRadius`] for a radius outside the
/// preset's range, (0, 8) cells.
pub fn check_map(map: &CaveMap, preset: &Preset, path: &str) -> Result<MapCheck, WorldError> {
    let err = |problem| WorldError::file(path, Location::Whole, problem);
    let radius = preset.agent.radius;
    // The preset's own range (`Preset::validate`); it bounds the work below, whose disk
    // stencils grow with the square of the radius.
    if !(radius > 0.0 && radius < 8.0) {
        return Err(WorldError::BadRadius(radius));
    }
    map.validate().map_err(|e| err(e.into()))?;
    let start = map.start;
    if let Some(cell) = touched_wall(map, start, radius) {
        return Err(err(MapFileProblem::StartTouchesWall { x: start.x, y: start.y, radius, cell: cell.to_array() }));
    }
    let safe_centres = clearance_grid(map, radius).iter().filter(|s| **s).count();
    if safe_centres == 0 {
        return Err(err(MapFileProblem::NoRoomForBody { radius }));
    }
    let touchable = match touchable_cells(map, radius) {
        Ok(touchable) => touchable,
        Err(WorldError::StartTooTight { .. }) => {
            return Err(err(MapFileProblem::StartBoxedIn { x: start.x, y: start.y, radius }));
        }
        Err(other) => return Err(other),
    };
    let width = map.width() as usize;
    let goal = match map.goal() {
        Some(cell) => {
            if !touchable[cell.y as usize * width + cell.x as usize] {
                return Err(err(MapFileProblem::GoalUnreachable { cell: cell.to_array(), radius }));
            }
            let distance = (cell_distance2(start, cell.x, cell.y).sqrt() - radius).max(0.0);
            let steps = (f64::from(distance) / f64::from(preset.agent.forward_step)).ceil();
            let limit = preset.episode.max_steps;
            if steps > f64::from(limit) {
                return Err(err(MapFileProblem::GoalTooFar { cell: cell.to_array(), distance, limit }));
            }
            GoalCheck::Fixed { cell, distance }
        }
        None => {
            // Never 0 after rule 4: the free cell of a reachable centre is touchable.
            let candidates =
                map.cells().iter().zip(&touchable).filter(|&(cell, touch)| *cell == Cell::Free && *touch).count();
            // `place_goal` never draws a cell the body touches at the start; there must be one
            // it does not.
            if goal_candidates(map, &touchable, radius).is_empty() {
                return Err(err(MapFileProblem::NoRoomForGoal { radius }));
            }
            GoalCheck::Drawn { candidates }
        }
    };
    let touchable_cells = touchable.iter().filter(|t| **t).count();
    Ok(MapCheck { safe_centres, touchable_cells, goal })
}

/// The wall cell (or cell outside the grid) nearest `centre` that a disk of `radius` there
/// touches, if any.
fn touched_wall(map: &CaveMap, centre: Vec2, radius: f32) -> Option<IVec2> {
    let lo = (centre - Vec2::splat(radius)).floor().as_ivec2() - IVec2::ONE;
    let hi = (centre + Vec2::splat(radius)).floor().as_ivec2() + IVec2::ONE;
    let mut nearest: Option<(f32, IVec2)> = None;
    for y in lo.y..=hi.y {
        for x in lo.x..=hi.x {
            if map.get(x, y) != Cell::Wall {
                continue;
            }
            let corner = Vec2::new(x as f32, y as f32);
            let gap = (corner - centre).max(centre - (corner + Vec2::ONE)).max(Vec2::ZERO).length_squared();
            if gap <= radius * radius && nearest.is_none_or(|(best, _)| gap < best) {
                nearest = Some((gap, IVec2::new(x, y)));
            }
        }
    }
    nearest.map(|(_, cell)| cell)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{generate_caves, generate_winding, parse_text, TEST_MAPS};

    fn paper_with_radius(radius: f32) -> Preset {
        let mut preset = Preset::paper();
        preset.agent.radius = radius;
        preset
    }

    /// The problem `check_map` finds in the text map `text`, checking that the error names it.
    fn problem(text: &str, preset: &Preset) -> MapFileProblem {
        match check_map(&parse_text(text, "m.txt").unwrap(), preset, "m.txt") {
            Err(WorldError::MapFile { problem, path, location: Location::Whole }) if path == "m.txt" => problem,
            other => panic!("expected a map problem, got {other:?}"),
        }
    }

    fn passes(text: &str, preset: &Preset) -> MapCheck {
        check_map(&parse_text(text, "m.txt").unwrap(), preset, "m.txt").unwrap()
    }

    /// A free `w x h` room inside a one-cell border, start `S` at cell `s`, goal `G` at `g`.
    fn room(w: usize, h: usize, s: (usize, usize), g: Option<(usize, usize)>) -> String {
        let mut rows = vec![vec!['#'; w + 2]; h + 2];
        for row in &mut rows[1..=h] {
            row[1..=w].fill('.');
        }
        rows[s.1][s.0] = 'S';
        if let Some((x, y)) = g {
            rows[y][x] = 'G';
        }
        rows.iter().map(|r| r.iter().collect::<String>() + "\n").collect()
    }

    #[test]
    fn shipped_and_generated_maps_pass() {
        let preset = Preset::paper();
        for test in TEST_MAPS {
            let check = check_map(&test.generate().unwrap().map, &preset, test.name).unwrap();
            assert!(matches!(check.goal, GoalCheck::Drawn { candidates } if candidates > 100), "{check:?}");
        }
        for seed in 0..10 {
            check_map(&generate_winding(&preset, seed).unwrap().map, &preset, "winding").unwrap();
            check_map(&generate_caves(&preset, seed).unwrap().map, &preset, "caves").unwrap();
        }
        let check = passes(&room(9, 9, (3, 3), Some((8, 8))), &preset);
        assert!(matches!(check.goal, GoalCheck::Fixed { cell: UVec2 { x: 8, y: 8 }, .. }), "{check:?}");
    }

    #[test]
    fn a_start_touching_a_wall_is_refused() {
        let preset = Preset::paper();
        // The start (1.5, 3.5) lies half a cell from the border cell (0, 3).
        let p = problem(&room(9, 9, (1, 3), None), &preset);
        assert!(matches!(p, MapFileProblem::StartTouchesWall { cell: [0, 3], .. }), "{p:?}");
        assert!(p.to_string().contains("(0, 3)"), "{p}");
        // Exactly one radius away: touching counts, as in physics; a hair further is fine.
        let p = problem(&format!("; start = 2 3.5\n{}", room(9, 9, (2, 3), None)), &preset);
        assert!(matches!(p, MapFileProblem::StartTouchesWall { cell: [0, 3], .. }), "{p:?}");
        passes(&format!("; start = 2.01 3.5\n{}", room(9, 9, (2, 3), None)), &preset);
        // The rock outside the grid is a wall too.
        let mut map = CaveMap::filled(6, 6, Cell::Free);
        map.start = Vec2::new(0.5, 3.5);
        let err = check_map(&map, &preset, "edge.png").unwrap_err();
        assert!(err.to_string().starts_with("edge.png: ") && err.to_string().contains("(-1, 3)"), "{err}");
    }

    #[test]
    fn a_map_with_no_room_for_a_goal_away_from_the_start_is_refused() {
        let preset = Preset::paper();
        // A 3 x 3 room around the start: the body touches all 9 cells there, so a drawn goal
        // would end every episode at its first step.
        let p = problem(&room(3, 3, (2, 2), None), &preset);
        assert!(matches!(p, MapFileProblem::NoRoomForGoal { radius: 1.0 }), "{p:?}");
        assert!(p.to_string().contains("end each episode at once"), "{p}");
        let mut map = parse_text(&room(3, 3, (2, 2), None), "m").unwrap();
        assert!(crate::place_goal(&mut map, 0, 1.0).is_err(), "no goal to draw");
        // Marked, the goal is the map's own: accepted. Roomier, a goal can be drawn.
        passes(&room(3, 3, (2, 2), Some((3, 3))), &preset);
        passes(&room(9, 3, (2, 2), None), &preset);
    }

    #[test]
    fn no_room_anywhere_is_refused() {
        // A 4 x 4 room, start at its middle (3, 3), 2 cells from every wall: a body of radius
        // 1.5 does not touch them there, but fits at no cell centre (each is 1.5 from a wall).
        let text = "; start = 3 3\n######\n#....#\n#....#\n#..S.#\n#....#\n######\n";
        let p = problem(text, &paper_with_radius(1.5));
        assert!(matches!(p, MapFileProblem::NoRoomForBody { radius: 1.5 }), "{p:?}");
        // A hair smaller, it fits at the centres 1.5 from the walls (and leaves the corner
        // cells untouched at the start, where a goal can be drawn).
        assert!(passes(text, &paper_with_radius(1.4)).safe_centres > 0);
    }

    #[test]
    fn a_start_with_no_cell_centre_nearby_is_refused() {
        // A corridor two cells high (rows 1-2) into a room: a body of radius 0.95 fits on the
        // corridor's middle line (y = 2) but at none of its cell centres, so the reachability
        // check has nowhere to start from; in the room it fits.
        let text = "; start = 3.5 2\n\
                    ############\n\
                    #..........#\n\
                    #..S.......#\n\
                    #######....#\n\
                    #######....#\n\
                    #######....#\n\
                    ############\n";
        let p = problem(text, &paper_with_radius(0.95));
        assert!(matches!(p, MapFileProblem::StartBoxedIn { .. }), "{p:?}");
        assert!(p.to_string().contains("cell centre"), "{p}");
    }

    #[test]
    fn a_goal_behind_a_slit_is_unreachable() {
        // Two rooms joined by a slit one cell high: radius 1 cannot pass it, radius 0.4 can.
        let text = "###########\n#...###...#\n#.S.....G.#\n#...###...#\n###########\n";
        let p = problem(text, &Preset::paper());
        assert!(matches!(p, MapFileProblem::GoalUnreachable { cell: [8, 2], .. }), "{p:?}");
        assert!(p.to_string().contains("(8, 2)"), "{p}");
        passes(text, &paper_with_radius(0.4));
        passes(&text.replace(".G.#", "...#").replace("#...###...#\n#.S..", "#...###...#\n#.SG."), &Preset::paper());
    }

    #[test]
    fn a_goal_out_of_reach_in_the_step_limit_is_refused() {
        // From (3.5, 3.5) the goal cell (39, 3) is 35.5 cells away, 34.5 for the body's edge:
        // 345 forward steps of 0.1.
        let text = room(40, 5, (3, 3), Some((39, 3)));
        let mut preset = Preset::paper();
        let GoalCheck::Fixed { distance, .. } = passes(&text, &preset).goal else { panic!("a fixed goal") };
        assert!((distance - 34.5).abs() < 1e-4, "{distance}");
        preset.episode.max_steps = 344;
        let p = problem(&text, &preset);
        assert!(matches!(p, MapFileProblem::GoalTooFar { cell: [39, 3], limit: 344, .. }), "{p:?}");
        assert!(p.to_string().contains("344"), "{p}");
        preset.episode.max_steps = 345;
        passes(&text, &preset);
    }

    #[test]
    fn a_drawn_goal_is_drawn_from_the_touchable_free_cells() {
        // A 5 x 3 room: radius 1 fits on the middle row only, and touches all 15 cells from
        // there; those it touches at the start (2.5, 2.5) are never drawn.
        assert_eq!(passes(&room(5, 3, (2, 2), None), &Preset::paper()).goal, GoalCheck::Drawn { candidates: 15 });
        let mut map = parse_text(&room(5, 3, (2, 2), None), "m").unwrap();
        for seed in 0..50 {
            let goal = crate::place_goal(&mut map, seed, 1.0).unwrap();
            assert!((1..=5).contains(&goal.x) && (1..=3).contains(&goal.y), "{goal}");
            assert!(crate::goal::cell_distance2(map.start, goal.x, goal.y) > 1.0, "{goal} touches the start");
        }
        for radius in [f32::NAN, 0.0, 8.0, 1e30] {
            assert!(matches!(check_map(&map, &paper_with_radius(radius), "m"), Err(WorldError::BadRadius(_))));
        }
    }
}
