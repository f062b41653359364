//! Shortest feasible paths for the agent's disk on a cave grid.
//!
//! 1. A lattice of `subdivisions x subdivisions` positions per cell (at sub-cell centres) keeps
//!    the positions where the disk, grown by the safety margin (and by the sagitta of a lattice
//!    step, so that every step between kept positions is clear too), overlaps no wall.
//! 2. 8-connected A* with Euclidean step costs (in integers: 70 per axis step, 99 per diagonal)
//!    and an octile heuristic runs from the start to the nearest position from which the disk
//!    reaches `goal_reach` cells into the goal cell.
//! 3. String pulling replaces the lattice path by a few waypoints, keeping only straight legs
//!    along which the swept, margin-grown disk is exactly clear of walls.
//!
//! Nothing depends on hashing or threads, and ties leave the search's bucket queue last-in
//! first-out, so the same map and start give the same path bit for bit. On the paper's 80 x 60
//! maps a plan takes about 0.7 ms (0.25-cell lattice).

use cavenav_core::CaveMap;
use glam::{UVec2, Vec2};

use crate::geometry::{disk_is_clear, floor_i32, point_cell_dist2, swept_disk_is_clear, wall_distance};

/// The most lattice nodes one plan may allocate (a 4096 x 4096 map at 1 node per cell).
pub const MAX_LATTICE_NODES: u64 = 1 << 24;

/// How the planner sees the agent and how fine it searches.
#[derive(Clone, Debug, PartialEq)]
pub struct PlanSettings {
    /// Radius of the agent's disk, in cells.
    pub radius: f32,
    /// Extra clearance every waypoint and leg keeps from walls, in cells, beyond `radius`.
    /// It must cover how far the controller strays from the legs.
    pub margin: f32,
    /// The path ends where the disk overlaps the goal cell by at least this much: its centre is
    /// within `radius - goal_reach` of the goal square. In `[0, radius)`.
    pub goal_reach: f32,
    /// Lattice positions per cell along each axis, `1..=8` (4 means a 0.25-cell lattice).
    pub subdivisions: u32,
}

impl Default for PlanSettings {
    /// The paper's body (radius 1) with the oracle's default margin, reach and lattice.
    fn default() -> Self {
        Self { radius: 1.0, margin: 0.25, goal_reach: 0.25, subdivisions: 4 }
    }
}

impl PlanSettings {
    /// Checks every value against its range.
    pub fn validate(&self) -> Result<(), PlanError> {
        let bad = |name, value: f32, why| Err(PlanError::BadSettings { name, value, why });
        if !(self.radius > 0.0 && self.radius.is_finite()) {
            return bad("radius", self.radius, "must be positive");
        }
        if !(self.margin >= 0.0 && self.margin.is_finite()) {
            return bad("margin", self.margin, "must be zero or positive");
        }
        if !(self.goal_reach >= 0.0 && self.goal_reach < self.radius) {
            return bad("goal_reach", self.goal_reach, "must be in [0, radius)");
        }
        if !(1..=8).contains(&self.subdivisions) {
            return bad("subdivisions", self.subdivisions as f32, "must be 1..=8");
        }
        Ok(())
    }

    /// The radius legs are checked with: the body plus the margin.
    pub fn clearance(&self) -> f32 {
        self.radius + self.margin
    }
}

/// Why no path was planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    /// The map has no goal cell.
    #[error("the map has no goal cell")]
    NoGoal,
    /// A planner setting is out of range.
    #[error("planner setting `{name}` = {value} is impossible: {why}")]
    BadSettings {
        /// The setting.
        name: &'static str,
        /// Its value.
        value: f32,
        /// The allowed range.
        why: &'static str,
    },
    /// The lattice would be too large to allocate.
    #[error("the lattice would have {nodes} nodes, more than the {max} allowed: use fewer subdivisions")]
    TooLarge {
        /// Nodes the map and subdivisions ask for.
        nodes: u64,
        /// [`MAX_LATTICE_NODES`].
        max: u64,
    },
    /// The body already overlaps a wall at the start (or the start is outside the map).
    #[error("the start ({x:.2}, {y:.2}) is {clearance:.3} cells from a wall, less than the body radius {radius}")]
    StartBlocked {
        /// Start x, cells.
        x: f32,
        /// Start y, cells.
        y: f32,
        /// Distance from the start to the nearest wall, cells.
        clearance: f32,
        /// The body radius.
        radius: f32,
    },
    /// No path keeps the required clearance from the start to the goal.
    #[error("no path keeping {clearance} cells from walls leads from ({x:.2}, {y:.2}) to the goal cell ({goal_x}, {goal_y})")]
    Unreachable {
        /// Start x, cells.
        x: f32,
        /// Start y, cells.
        y: f32,
        /// Goal cell column.
        goal_x: u32,
        /// Goal cell row.
        goal_y: u32,
        /// Radius plus margin, cells.
        clearance: f32,
    },
}

/// Plans a path for the disk from `start` to the goal cell of `map`.
///
/// Returns the waypoints, `start` first. Every leg between consecutive waypoints keeps
/// `settings.clearance()` from walls (except the first leg when the start itself is closer to a
/// wall than that: then the first leg is short and keeps the start's own clearance). From the last
/// waypoint the disk overlaps the goal cell by at least `settings.goal_reach`. If the disk at
/// `start` already touches the goal cell, the path is just `[start]`.
pub fn plan_path(map: &CaveMap, start: Vec2, settings: &PlanSettings) -> Result<Vec<Vec2>, PlanError> {
    settings.validate()?;
    let goal = map.goal().ok_or(PlanError::NoGoal)?;
    let clearance = settings.clearance();
    let start_clearance = wall_distance(map, start, clearance + 1.0);
    if !start.is_finite() || start_clearance < settings.radius {
        return Err(PlanError::StartBlocked {
            x: start.x,
            y: start.y,
            clearance: start_clearance,
            radius: settings.radius,
        });
    }
    if point_cell_dist2(start, goal.x as i32, goal.y as i32) < settings.radius * settings.radius {
        return Ok(vec![start]);
    }
    let unreachable = PlanError::Unreachable { x: start.x, y: start.y, goal_x: goal.x, goal_y: goal.y, clearance };
    let mut lattice = Lattice::new(map, settings)?;
    // The first leg keeps what clearance the start has, up to the full clearance.
    let first_radius = start_clearance.min(clearance);
    let seeds = lattice.seeds(start, first_radius);
    let nodes = lattice.search(&seeds, goal, settings.radius - settings.goal_reach).ok_or(unreachable)?;
    let mut points = Vec::with_capacity(nodes.len() + 1);
    points.push(start);
    points.extend(nodes.iter().map(|&n| lattice.position(n)));
    let start_is_roomy = start_clearance >= clearance;
    Ok(smooth(map, &points, clearance, start_is_roomy))
}

/// Total length of a polyline, in cells.
pub fn path_length(points: &[Vec2]) -> f32 {
    points.windows(2).map(|w| w[0].distance(w[1])).sum()
}

/// Node states of the lattice, evaluated lazily.
const UNKNOWN: u8 = 0;
const FREE: u8 = 1;
const BLOCKED: u8 = 2;
const CLOSED: u8 = 3;

/// The search lattice over one map.
struct Lattice<'m> {
    map: &'m CaveMap,
    cols: i32,
    rows: i32,
    spacing: f32,
    /// A node is free when a disk of this radius around it is clear: the leg clearance plus the
    /// sagitta of a diagonal step, so that every step between free nodes is itself clear.
    node_radius: f32,
    state: Vec<u8>,
    /// Summed-area table of wall cells, `(width + 1) x (height + 1)`: a node whose disk's
    /// bounding cells hold no wall is free without the exact test.
    wall_sums: Vec<u32>,
}

impl<'m> Lattice<'m> {
    fn new(map: &'m CaveMap, settings: &PlanSettings) -> Result<Self, PlanError> {
        let k = settings.subdivisions;
        let (cols, rows) = (u64::from(map.width()) * u64::from(k), u64::from(map.height()) * u64::from(k));
        let nodes = cols * rows;
        if nodes > MAX_LATTICE_NODES {
            return Err(PlanError::TooLarge { nodes, max: MAX_LATTICE_NODES });
        }
        let spacing = 1.0 / k as f32;
        let clearance = settings.clearance();
        let half_diagonal = spacing * std::f32::consts::SQRT_2 / 2.0;
        let node_radius = (clearance * clearance + half_diagonal * half_diagonal).sqrt();
        Ok(Self {
            map,
            cols: cols as i32,
            rows: rows as i32,
            spacing,
            node_radius,
            state: vec![UNKNOWN; nodes as usize],
            wall_sums: wall_sums(map),
        })
    }

    /// Number of wall cells in columns `x0..=x1`, rows `y0..=y1` (all inside the grid).
    #[inline]
    fn walls_in(&self, x0: i32, y0: i32, x1: i32, y1: i32) -> u32 {
        let stride = self.map.width() as usize + 1;
        let at = |x: i32, y: i32| self.wall_sums[y as usize * stride + x as usize];
        at(x1 + 1, y1 + 1) + at(x0, y0) - at(x0, y1 + 1) - at(x1 + 1, y0)
    }

    /// The exact freeness test, with a summed-area shortcut for nodes far from walls.
    fn evaluate(&self, p: Vec2) -> bool {
        let r = self.node_radius;
        let (x0, y0) = (floor_i32(p.x - r), floor_i32(p.y - r));
        let (x1, y1) = (floor_i32(p.x + r), floor_i32(p.y + r));
        let inside = x0 >= 0 && y0 >= 0 && x1 < self.map.width() as i32 && y1 < self.map.height() as i32;
        if inside && self.walls_in(x0, y0, x1, y1) == 0 {
            return true;
        }
        disk_is_clear(self.map, p, r)
    }

    #[inline]
    fn position(&self, node: u32) -> Vec2 {
        let (i, j) = (node as i32 % self.cols, node as i32 / self.cols);
        Vec2::new((i as f32 + 0.5) * self.spacing, (j as f32 + 0.5) * self.spacing)
    }

    #[inline]
    fn index(&self, i: i32, j: i32) -> Option<u32> {
        (i >= 0 && j >= 0 && i < self.cols && j < self.rows).then(|| (j * self.cols + i) as u32)
    }

    /// Whether the node is free (evaluated once, then remembered). Closed nodes are free.
    fn is_free(&mut self, node: u32) -> bool {
        if self.state[node as usize] == UNKNOWN {
            let free = self.evaluate(self.position(node));
            self.state[node as usize] = if free { FREE } else { BLOCKED };
        }
        self.state[node as usize] != BLOCKED
    }

    /// Free nodes within a cell of `start` (at least two lattice steps) reachable from it by a
    /// straight leg that keeps `first_radius` from walls, with the leg's length as their cost.
    fn seeds(&mut self, start: Vec2, first_radius: f32) -> Vec<(u32, f32)> {
        let reach = 1.0f32.max(2.0 * self.spacing);
        let lo = ((start - reach) / self.spacing - 0.5).floor();
        let hi = ((start + reach) / self.spacing - 0.5).ceil();
        let mut seeds = Vec::new();
        for j in lo.y as i32..=hi.y as i32 {
            for i in lo.x as i32..=hi.x as i32 {
                let Some(node) = self.index(i, j) else { continue };
                let p = self.position(node);
                let d = p.distance(start);
                if d <= reach && self.is_free(node) && swept_disk_is_clear(self.map, start, p, first_radius) {
                    seeds.push((node, d));
                }
            }
        }
        seeds
    }

    /// A* from the seeds to the first node within `goal_radius` of the goal square. Returns the
    /// node path, seed first.
    ///
    /// Costs are integers ([`AXIS_COST`] per axis step, [`DIAGONAL_COST`] per diagonal step,
    /// a ratio within 0.001% of sqrt 2) so that a bucket queue replaces the binary heap; entries
    /// of equal priority leave the queue last-in first-out, a fixed rule.
    fn search(&mut self, seeds: &[(u32, f32)], goal: UVec2, goal_radius: f32) -> Option<Vec<u32>> {
        let n = self.state.len();
        let mut cost = vec![u32::MAX; n];
        let mut parent = vec![u32::MAX; n];
        let units_per_cell = AXIS_COST as f32 / self.spacing;
        let goal_lo = goal.as_vec2();
        let goal_hi = goal_lo + Vec2::ONE;
        let diagonal_extra = (DIAGONAL_COST - AXIS_COST) as f32 / AXIS_COST as f32;
        let octile_per_euclid = (1.0 + diagonal_extra * diagonal_extra).sqrt();
        // The octile distance to the goal square, less the most the goal region's rounding can
        // save: consistent and admissible; flooring keeps both.
        let heuristic = |p: Vec2| {
            let d = (goal_lo - p).max(p - goal_hi).max(Vec2::ZERO);
            let octile = d.max_element() + diagonal_extra * d.min_element();
            ((octile - octile_per_euclid * goal_radius).max(0.0) * units_per_cell) as u32
        };
        let mut open_seeds = Vec::with_capacity(seeds.len());
        for &(node, d) in seeds {
            let g = (d * units_per_cell).round() as u32;
            if g < cost[node as usize] {
                cost[node as usize] = g;
                open_seeds.push((g + heuristic(self.position(node)), node));
            }
        }
        let lowest = open_seeds.iter().map(|s| s.0).min()?;
        let spread = open_seeds.iter().map(|s| s.0).max().unwrap_or(lowest) - lowest;
        // A step raises the priority by at most twice its cost (cost plus heuristic change).
        let mut open = BucketQueue::new(lowest, (spread + 2 * DIAGONAL_COST + 1) as usize);
        for (f, node) in open_seeds {
            open.push(f, node);
        }
        const MOVES: [(i32, i32, u32); 8] = [
            (1, 0, AXIS_COST),
            (0, 1, AXIS_COST),
            (-1, 0, AXIS_COST),
            (0, -1, AXIS_COST),
            (1, 1, DIAGONAL_COST),
            (-1, 1, DIAGONAL_COST),
            (-1, -1, DIAGONAL_COST),
            (1, -1, DIAGONAL_COST),
        ];
        let goal_radius2 = goal_radius * goal_radius;
        while let Some(node) = open.pop() {
            if self.state[node as usize] == CLOSED {
                continue;
            }
            self.state[node as usize] = CLOSED;
            let p = self.position(node);
            if point_cell_dist2(p, goal.x as i32, goal.y as i32) <= goal_radius2 {
                let mut path = vec![node];
                let mut at = node;
                while parent[at as usize] != u32::MAX {
                    at = parent[at as usize];
                    path.push(at);
                }
                path.reverse();
                return Some(path);
            }
            let g = cost[node as usize];
            let (i, j) = (node as i32 % self.cols, node as i32 / self.cols);
            for (di, dj, step) in MOVES {
                let Some(next) = self.index(i + di, j + dj) else { continue };
                if self.state[next as usize] == CLOSED || !self.is_free(next) {
                    continue;
                }
                let g_next = g + step;
                if g_next < cost[next as usize] {
                    cost[next as usize] = g_next;
                    parent[next as usize] = node;
                    open.push(g_next + heuristic(self.position(next)), next);
                }
            }
        }
        None
    }
}

/// Cost of an axis step of the lattice, in search units.
const AXIS_COST: u32 = 70;
/// Cost of a diagonal step: 99 / 70 = 1.414286, sqrt 2 = 1.414214.
const DIAGONAL_COST: u32 = 99;

/// A monotone bucket queue (Dial's algorithm): integer priorities, every push within a fixed
/// window above the lowest priority still queued, O(1) push and amortised O(1) pop.
struct BucketQueue {
    buckets: Vec<Vec<u32>>,
    /// The lowest priority that may still be queued.
    current: u32,
    len: usize,
}

impl BucketQueue {
    /// A queue whose pushes all lie in `[current, current + window)`.
    fn new(lowest: u32, window: usize) -> Self {
        Self { buckets: vec![Vec::new(); window.next_power_of_two()], current: lowest, len: 0 }
    }

    #[inline]
    fn push(&mut self, priority: u32, item: u32) {
        debug_assert!(priority >= self.current && ((priority - self.current) as usize) < self.buckets.len());
        let mask = self.buckets.len() - 1;
        self.buckets[priority as usize & mask].push(item);
        self.len += 1;
    }

    /// The last item pushed with the lowest priority.
    #[inline]
    fn pop(&mut self) -> Option<u32> {
        if self.len == 0 {
            return None;
        }
        let mask = self.buckets.len() - 1;
        loop {
            if let Some(item) = self.buckets[self.current as usize & mask].pop() {
                self.len -= 1;
                return Some(item);
            }
            self.current += 1;
        }
    }
}

/// The summed-area table of wall cells of `map`: entry `(x, y)` counts the walls in columns
/// `0..x`, rows `0..y`.
fn wall_sums(map: &CaveMap) -> Vec<u32> {
    let (w, h) = (map.width() as usize, map.height() as usize);
    let mut sums = vec![0u32; (w + 1) * (h + 1)];
    for (y, row) in map.cells().chunks_exact(w).enumerate() {
        let mut run = 0;
        for (x, cell) in row.iter().enumerate() {
            run += u32::from(*cell == cavenav_core::Cell::Wall);
            sums[(y + 1) * (w + 1) + x + 1] = sums[y * (w + 1) + x + 1] + run;
        }
    }
    sums
}

/// String pulling: keeps the fewest waypoints such that every leg is clear at `radius`.
///
/// `points[0]` is the start; the rest are lattice nodes, each step between them already clear.
/// When the start is not `roomy` (closer to a wall than `radius`), its first leg is kept as
/// planned and no leg starting at the start is shortened.
fn smooth(map: &CaveMap, points: &[Vec2], radius: f32, roomy: bool) -> Vec<Vec2> {
    let clear = |from: usize, a: Vec2, b: Vec2| (from != 0 || roomy) && swept_disk_is_clear(map, a, b, radius);
    // Greedy pass: from each anchor, go as far along the lattice path as stays visible.
    let mut kept = vec![0usize];
    let mut anchor = 0;
    while anchor + 1 < points.len() {
        let mut reach = anchor + 1;
        while reach + 1 < points.len() && clear(anchor, points[anchor], points[reach + 1]) {
            reach += 1;
        }
        kept.push(reach);
        anchor = reach;
    }
    // Removal passes: drop a waypoint whenever its neighbours see each other.
    let mut changed = true;
    while changed {
        changed = false;
        let mut i = 1;
        while i + 1 < kept.len() {
            if clear(kept[i - 1], points[kept[i - 1]], points[kept[i + 1]]) {
                kept.remove(i);
                changed = true;
            } else {
                i += 1;
            }
        }
    }
    kept.into_iter().map(|i| points[i]).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_maps::{self, disk_overlaps_walls};
    use cavenav_core::Cell;

    fn assert_legs_clear(map: &CaveMap, path: &[Vec2], radius: f32) {
        for leg in path.windows(2) {
            let steps = (leg[0].distance(leg[1]) / 0.01).ceil() as usize;
            for s in 0..=steps {
                let p = leg[0].lerp(leg[1], s as f32 / steps.max(1) as f32);
                assert!(!disk_overlaps_walls(map, p, radius), "leg {leg:?} overlaps a wall at {p}");
            }
        }
    }

    fn goal_overlap_ok(map: &CaveMap, p: Vec2, settings: &PlanSettings) -> bool {
        let g = map.goal().unwrap();
        let reach = settings.radius - settings.goal_reach;
        point_cell_dist2(p, g.x as i32, g.y as i32) <= reach * reach + 1e-5
    }

    #[test]
    fn straight_corridor_is_one_leg() {
        let map = test_maps::corridor();
        let settings = PlanSettings::default();
        let path = plan_path(&map, map.start, &settings).unwrap();
        assert_eq!(path.len(), 2, "{path:?}");
        assert_eq!(path[0], map.start);
        assert!(goal_overlap_ok(&map, path[1], &settings));
        // Straight along the corridor axis: the end is the nearest lattice node to the goal region.
        let straight = map.start.distance(map.goal().unwrap().as_vec2() + 0.5) - settings.radius;
        assert!(path_length(&path) < straight + 0.5, "{} vs {straight}", path_length(&path));
        assert_legs_clear(&map, &path, settings.clearance());
    }

    #[test]
    fn l_bend_wraps_the_inner_corner() {
        let map = test_maps::l_bend();
        let settings = PlanSettings::default();
        let path = plan_path(&map, map.start, &settings).unwrap();
        assert!((3..=5).contains(&path.len()), "a few waypoints, all at the bend: {path:?}");
        assert_legs_clear(&map, &path, settings.clearance());
        // Every turn is taken at the bend, close to the inner corner (6, 20).
        let inner = Vec2::new(6.0, 20.0);
        for w in &path[1..path.len() - 1] {
            let d = w.distance(inner);
            assert!(d < 3.0, "waypoint {w} is {d} from the inner corner");
        }
        // No longer than the one-waypoint path through the corner of the inflated wall.
        let end = *path.last().unwrap();
        let knee = inner + Vec2::new(-1.0, 1.0) * settings.clearance();
        let via_knee = map.start.distance(knee) + knee.distance(end);
        assert!(path_length(&path) <= via_knee, "{} > {via_knee}", path_length(&path));
        assert!(goal_overlap_ok(&map, end, &settings));
    }

    #[test]
    fn gap_narrower_than_the_body_is_refused() {
        let settings = PlanSettings::default();
        // A wall across the room with a 1-cell gap (body: 2 cells wide).
        let map = test_maps::wall_with_gap(1);
        assert!(matches!(plan_path(&map, map.start, &settings), Err(PlanError::Unreachable { .. })));
        // Exactly the body's width: it could only graze both sides, so it is refused too.
        let map = test_maps::wall_with_gap(2);
        assert!(matches!(plan_path(&map, map.start, &settings), Err(PlanError::Unreachable { .. })));
        // Wider than body plus margin: passes, through the gap.
        let map = test_maps::wall_with_gap(3);
        let path = plan_path(&map, map.start, &settings).unwrap();
        assert_legs_clear(&map, &path, settings.clearance());
        assert!(path.iter().any(|p| p.y < 10.0) && path.iter().any(|p| p.y > 11.0));
        // Wider than a smaller body (1.6) but not than body plus margin (2.1): refused; with a
        // margin of 0.05 it passes (the 0.25 lattice still has a node in the 0.26-wide band).
        let map = test_maps::wall_with_gap(2);
        let small = PlanSettings { radius: 0.8, goal_reach: 0.2, ..settings };
        assert!(plan_path(&map, map.start, &small).is_err());
        let slim = PlanSettings { margin: 0.05, ..small };
        let path = plan_path(&map, map.start, &slim).unwrap();
        assert_legs_clear(&map, &path, slim.clearance());
    }

    #[test]
    fn unreachable_goal_and_bad_inputs_are_named() {
        let settings = PlanSettings::default();
        let mut map = test_maps::corridor();
        // Seal the corridor.
        for y in 0..map.height() {
            map.set(20, y, Cell::Wall);
        }
        let err = plan_path(&map, map.start, &settings).unwrap_err();
        assert!(matches!(err, PlanError::Unreachable { .. }), "{err}");
        assert!(err.to_string().contains("goal cell"), "{err}");
        map.clear_goal();
        assert_eq!(plan_path(&map, map.start, &settings), Err(PlanError::NoGoal));
        let map = test_maps::corridor();
        let err = plan_path(&map, Vec2::new(0.5, 0.5), &settings).unwrap_err();
        assert!(matches!(err, PlanError::StartBlocked { .. }), "{err}");
        let bad = PlanSettings { subdivisions: 0, ..settings.clone() };
        assert!(plan_path(&map, map.start, &bad).unwrap_err().to_string().contains("subdivisions"));
        let bad = PlanSettings { goal_reach: 1.5, ..settings };
        assert!(plan_path(&map, map.start, &bad).unwrap_err().to_string().contains("goal_reach"));
    }

    #[test]
    fn start_touching_the_goal_is_done() {
        let mut map = test_maps::corridor();
        let g = map.goal().unwrap();
        map.start = g.as_vec2() + Vec2::new(-0.5, 0.5);
        assert_eq!(plan_path(&map, map.start, &PlanSettings::default()).unwrap(), vec![map.start]);
    }

    #[test]
    fn tight_start_keeps_its_own_clearance() {
        // Start 1.1 cells from the corridor's wall: closer than radius + margin.
        let mut map = test_maps::corridor();
        map.start.y = 2.1;
        let settings = PlanSettings::default();
        let path = plan_path(&map, map.start, &settings).unwrap();
        assert!(path.len() >= 3, "{path:?}");
        assert!(path[0].distance(path[1]) <= 1.0 + 1e-5, "first leg is short: {path:?}");
        assert_legs_clear(&map, &path[..2], 1.1 - 1e-4);
        assert_legs_clear(&map, &path[1..], settings.clearance());
    }

    #[test]
    fn random_maps_plan_deterministically_and_clear() {
        let settings = PlanSettings::default();
        let mut planned = 0;
        for seed in 0..60 {
            let map = test_maps::winding(seed);
            let Ok(path) = plan_path(&map, map.start, &settings) else { continue };
            planned += 1;
            assert_eq!(path, plan_path(&map, map.start, &settings).unwrap(), "seed {seed}");
            assert_legs_clear(&map, &path, settings.clearance());
            assert!(goal_overlap_ok(&map, *path.last().unwrap(), &settings), "seed {seed}");
            // The path is never shorter than the straight line to the goal-touching region.
            let g = map.goal().unwrap();
            let straight = point_cell_dist2(map.start, g.x as i32, g.y as i32).sqrt() - settings.radius;
            assert!(path_length(&path) + 1e-3 >= straight - settings.goal_reach, "seed {seed}");
        }
        assert!(planned >= 58, "only {planned} of 60 winding maps planned");
    }

    #[test]
    fn finer_lattice_is_not_longer_much() {
        // Coarser lattices give paths at most a little longer after smoothing.
        let map = test_maps::winding(3);
        let fine = plan_path(&map, map.start, &PlanSettings::default()).unwrap();
        let coarse = plan_path(&map, map.start, &PlanSettings { subdivisions: 2, ..Default::default() }).unwrap();
        assert!(path_length(&fine) <= path_length(&coarse) * 1.05 + 0.5);
    }

    /// Timing of a plan on 80 x 60 winding maps; run with
    /// `cargo test -p cavenav_drivers --release plan_timing -- --ignored --nocapture`.
    #[test]
    #[ignore = "timing report, not a check"]
    fn plan_timing() {
        let maps: Vec<CaveMap> = (0..200).map(test_maps::winding).collect();
        for subdivisions in [2, 4] {
            let settings = PlanSettings { subdivisions, ..Default::default() };
            let mut times: Vec<f64> = maps
                .iter()
                .map(|map| {
                    // The best of 5 runs: the machine is shared, single runs are noisy.
                    (0..5)
                        .map(|_| {
                            let t = std::time::Instant::now();
                            let _ = std::hint::black_box(plan_path(map, map.start, &settings));
                            t.elapsed().as_secs_f64() * 1e3
                        })
                        .fold(f64::INFINITY, f64::min)
                })
                .collect();
            times.sort_by(f64::total_cmp);
            let mean = times.iter().sum::<f64>() / times.len() as f64;
            println!(
                "subdivisions {subdivisions}: plan mean {mean:.3} ms, median {:.3} ms, max {:.3} ms",
                times[times.len() / 2],
                times[times.len() - 1]
            );
        }
    }
}
