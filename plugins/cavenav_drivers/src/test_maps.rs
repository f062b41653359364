//! Hand-built and randomly generated maps, an independent disk-vs-grid overlap check and a
//! kinematic loop, for the tests of this crate only (the world crate is not a dependency).

use cavenav_core::{Action, AgentSettings, CaveMap, Cell, Pose};
use glam::{UVec2, Vec2};

/// A map of walls with the rectangles `[x0, x1) x [y0, y1)` carved free.
pub fn carved(width: u32, height: u32, rooms: &[(u32, u32, u32, u32)]) -> CaveMap {
    let mut map = CaveMap::filled(width, height, Cell::Wall);
    for &(x0, y0, x1, y1) in rooms {
        for y in y0..y1 {
            for x in x0..x1 {
                map.set(x, y, Cell::Free);
            }
        }
    }
    map
}

/// A straight corridor 9 cells wide (rows 1..10) and 38 long; start at the left end, goal
/// cell at the right end on the corridor's axis.
pub fn corridor() -> CaveMap {
    let mut map = carved(40, 11, &[(1, 1, 39, 10)]);
    map.start = Vec2::new(3.5, 5.5);
    map.start_heading_deg = -90.0;
    map.set_goal(UVec2::new(36, 5));
    map
}

/// An L: a 5-wide corridor down from the start, then a 5-wide corridor to the right. The inner
/// corner of the bend is the point (6, 20).
pub fn l_bend() -> CaveMap {
    let mut map = carved(30, 30, &[(1, 1, 6, 25), (1, 20, 25, 25)]);
    map.start = Vec2::new(3.5, 3.5);
    map.start_heading_deg = -90.0;
    map.set_goal(UVec2::new(22, 22));
    map
}

/// A room split by a wall across row 10, with a gap of `gap` cells at columns `14..14 + gap`.
pub fn wall_with_gap(gap: u32) -> CaveMap {
    let mut map = carved(30, 21, &[(1, 1, 29, 20)]);
    for x in 1..29 {
        if !(14..14 + gap).contains(&x) {
            map.set(x, 10, Cell::Wall);
        }
    }
    map.start = Vec2::new(15.0, 4.0);
    map.start_heading_deg = -90.0;
    map.set_goal(UVec2::new(15, 16));
    map
}

/// A room split by two offset half-walls (row 9 left of x = 10, row 11 right of x = 12): the
/// only way through is the diagonal gap between the corners (10, 10) and (12, 11), sqrt 5 =
/// 2.24 cells wide: wider than the body, narrower than the body plus the default margin.
pub fn diagonal_gap() -> CaveMap {
    let mut map = carved(21, 21, &[(1, 1, 20, 20)]);
    for x in 1..10 {
        map.set(x, 9, Cell::Wall);
    }
    for x in 12..20 {
        map.set(x, 11, Cell::Wall);
    }
    map.start = Vec2::new(5.0, 4.0);
    map.start_heading_deg = -90.0;
    map.set_goal(UVec2::new(15, 16));
    map
}

/// A serpentine: three 7-wide lanes joined by U-turns around 2-thick walls, like the paper's
/// parallel corridors.
pub fn serpentine() -> CaveMap {
    let mut map = carved(40, 30, &[(1, 1, 39, 8), (32, 1, 39, 28), (1, 10, 39, 17), (1, 10, 8, 28), (1, 19, 39, 28)]);
    // Walls of thickness 2 between the lanes, open at alternate ends.
    for x in 1..32 {
        map.set(x, 8, Cell::Wall);
        map.set(x, 9, Cell::Wall);
    }
    for x in 8..39 {
        map.set(x, 17, Cell::Wall);
        map.set(x, 18, Cell::Wall);
    }
    map.start = Vec2::new(3.5, 4.5);
    map.start_heading_deg = -90.0;
    map.set_goal(UVec2::new(4, 23));
    map
}

/// A winding map of the paper preset from the world's own generator (degenerate maps redrawn,
/// as in a suite), with a goal drawn from the seed.
pub fn winding(seed: u64) -> CaveMap {
    generated(cavenav_world::Generator::Winding, seed)
}

/// A cellular-automata cave of the paper preset from the world's own generator, with a goal
/// drawn from the seed.
pub fn caves(seed: u64) -> CaveMap {
    generated(cavenav_world::Generator::Caves, seed)
}

fn generated(generator: cavenav_world::Generator, seed: u64) -> CaveMap {
    let suite = cavenav_world::Suite {
        name: "test".into(),
        seed_name: None,
        source: cavenav_world::MapSource::Generated(generator),
        max_steps: 2000,
    };
    suite.setup(&cavenav_core::Preset::paper(), 0, seed).expect("a generated map").map
}

/// Whether the disk touches (overlaps) the unit square of `cell`. Written independently of the
/// crate's geometry module: clamp the centre into the square, compare distances.
pub fn disk_touches_cell(centre: Vec2, radius: f32, cell: UVec2) -> bool {
    let lo = cell.as_vec2();
    let nearest = centre.clamp(lo, lo + Vec2::ONE);
    centre.distance(nearest) < radius
}

/// Whether the disk overlaps any wall cell (cells outside the grid are walls).
pub fn disk_overlaps_walls(map: &CaveMap, centre: Vec2, radius: f32) -> bool {
    let (x0, x1) = ((centre.x - radius).floor() as i32 - 1, (centre.x + radius).floor() as i32 + 1);
    let (y0, y1) = ((centre.y - radius).floor() as i32 - 1, (centre.y + radius).floor() as i32 + 1);
    (y0..=y1).any(|y| {
        (x0..=x1).any(|x| {
            let lo = Vec2::new(x as f32, y as f32);
            map.get(x, y) == Cell::Wall && centre.distance(centre.clamp(lo, lo + Vec2::ONE)) < radius
        })
    })
}

/// How a simulated episode ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SimEnd {
    /// Touched the goal cell after this many steps.
    Goal(u32),
    /// Touched a wall at this step.
    Crash(u32),
    /// Ran out of steps.
    Timeout,
}

/// A finished simulation.
#[derive(Clone, Copy, Debug)]
pub struct SimRun {
    /// How it ended.
    pub end: SimEnd,
    /// Left and right actions taken.
    pub turns: u32,
    /// Forward actions taken.
    pub forwards: u32,
    /// The smallest gap seen between the body's edge and a wall, in cells.
    pub min_gap: f32,
}

/// Distance from `p` to the nearest wall square within 3 cells (3 if none).
pub fn wall_gap(map: &CaveMap, p: Vec2) -> f32 {
    let mut best = 3.0f32;
    for y in (p.y - 3.0).floor() as i32..=(p.y + 3.0).floor() as i32 {
        for x in (p.x - 3.0).floor() as i32..=(p.x + 3.0).floor() as i32 {
            if map.get(x, y) == Cell::Wall {
                let lo = Vec2::new(x as f32, y as f32);
                best = best.min(p.distance(p.clamp(lo, lo + Vec2::ONE)));
            }
        }
    }
    best
}

/// Runs the paper's kinematics (forward a step, turns in place; goal contact first, then
/// walls) with `decide` choosing each action, for at most `max_steps` steps.
pub fn simulate(
    map: &CaveMap,
    agent: &AgentSettings,
    max_steps: u32,
    mut decide: impl FnMut(&Pose) -> Action,
) -> SimRun {
    let goal = map.goal().expect("test maps have goals");
    let mut pose = Pose { position: map.start, heading_deg: map.start_heading_deg };
    let (mut turns, mut forwards) = (0, 0);
    let mut min_gap = wall_gap(map, pose.position) - agent.radius;
    for step in 1..=max_steps {
        match decide(&pose) {
            Action::Forward => {
                pose.position += pose.forward() * agent.forward_step;
                forwards += 1;
            }
            Action::Left => {
                pose.heading_deg -= agent.turn_step_deg;
                turns += 1;
            }
            Action::Right => {
                pose.heading_deg += agent.turn_step_deg;
                turns += 1;
            }
        }
        min_gap = min_gap.min(wall_gap(map, pose.position) - agent.radius);
        // The oracle must never touch a wall, not even on the step that wins.
        if disk_overlaps_walls(map, pose.position, agent.radius) {
            return SimRun { end: SimEnd::Crash(step), turns, forwards, min_gap };
        }
        if disk_touches_cell(pose.position, agent.radius, goal) {
            return SimRun { end: SimEnd::Goal(step), turns, forwards, min_gap };
        }
    }
    SimRun { end: SimEnd::Timeout, turns, forwards, min_gap }
}
