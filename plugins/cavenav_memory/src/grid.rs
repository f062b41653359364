//! The occupancy grid: log-odds per cell (Moravec and Elfes' evidence grid, in the log-odds form
//! of Thrun, Burgard and Fox's *Probabilistic Robotics*), at the map's cell size.

use glam::{IVec2, Vec2};

/// Evidence a ray's end adds to the cell it ends in.
const HIT: i8 = 3;
/// Evidence a ray passing through a cell takes away.
const MISS: i8 = -1;
/// Evidence saturates here, so a cell seen wrong (odometry drift) can be seen right again.
const SATURATE: i8 = 24;

/// What the memory holds of one cell.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Known {
    /// Never sensed (or the evidence cancels out).
    Unknown,
    /// Rays have passed through it.
    Free,
    /// Rays have ended in it.
    Wall,
}

/// An occupancy grid over the cells round the agent's start.
///
/// Cell `(x, y)` of the grid is the map cell `origin + (x, y)` in the frame of the agent's
/// odometry, which starts at its start pose: with exact odometry that is the map's own frame.
#[derive(Clone, Debug, PartialEq)]
pub struct OccupancyGrid {
    origin: IVec2,
    side: i32,
    odds: Vec<i8>,
    visited: Vec<bool>,
    /// Camera columns that showed the goal in each cell, by cell.
    goal_votes: Vec<(IVec2, u32)>,
    /// Bumped whenever a cell changes between unknown, free and wall, or the goal moves.
    revision: u64,
    /// Smallest and largest known cells (map frame), if any.
    bounds: Option<(IVec2, IVec2)>,
}

impl OccupancyGrid {
    /// An empty grid of `side x side` cells centred on the cell of `centre`.
    pub fn new(centre: Vec2, side: u32) -> Self {
        let side = side.max(1) as i32;
        let origin = centre.floor().as_ivec2() - IVec2::splat(side / 2);
        let n = (side * side) as usize;
        Self {
            origin,
            side,
            odds: vec![0; n],
            visited: vec![false; n],
            goal_votes: Vec::new(),
            revision: 0,
            bounds: None,
        }
    }

    fn index(&self, cell: IVec2) -> Option<usize> {
        let local = cell - self.origin;
        (local.x >= 0 && local.y >= 0 && local.x < self.side && local.y < self.side)
            .then(|| (local.y * self.side + local.x) as usize)
    }

    /// What the grid holds of map cell `cell` (outside the grid: unknown).
    pub fn known(&self, cell: IVec2) -> Known {
        match self.index(cell).map(|i| self.odds[i]) {
            Some(o) if o > 0 => Known::Wall,
            Some(o) if o < 0 => Known::Free,
            _ => Known::Unknown,
        }
    }

    /// Whether the agent's centre has been in `cell`.
    pub fn visited(&self, cell: IVec2) -> bool {
        self.index(cell).is_some_and(|i| self.visited[i])
    }

    /// The cell most camera columns showed the goal in, if any did.
    pub fn goal(&self) -> Option<IVec2> {
        // Most votes, the earliest seen on a tie: a fixed answer.
        let mut best: Option<(IVec2, u32)> = None;
        for &(cell, votes) in &self.goal_votes {
            if best.is_none_or(|(_, b)| votes > b) {
                best = Some((cell, votes));
            }
        }
        best.map(|(cell, _)| cell)
    }

    /// Changes so far: equal revisions mean an unchanged map.
    pub fn revision(&self) -> u64 {
        self.revision
    }

    /// The smallest and largest cells known free or wall.
    pub fn bounds(&self) -> Option<(IVec2, IVec2)> {
        self.bounds
    }

    /// Cells known free or wall.
    pub fn known_cells(&self) -> usize {
        self.odds.iter().filter(|&&o| o != 0).count()
    }

    fn add(&mut self, cell: IVec2, evidence: i8) {
        let Some(i) = self.index(cell) else { return };
        let before = self.odds[i];
        let after = before.saturating_add(evidence).clamp(-SATURATE, SATURATE);
        self.odds[i] = after;
        if before.signum() != after.signum() {
            self.revision += 1;
            self.bounds = Some(match self.bounds {
                None => (cell, cell),
                Some((lo, hi)) => (lo.min(cell), hi.max(cell)),
            });
        }
    }

    /// Marks the cell under `p` as visited (and free: the body stands there).
    pub fn visit(&mut self, p: Vec2) {
        let cell = p.floor().as_ivec2();
        if let Some(i) = self.index(cell) {
            self.visited[i] = true;
            if self.odds[i] >= 0 {
                self.add(cell, -self.odds[i] - 1);
            }
        }
    }

    /// One more camera column showing the goal in the cell under `p`.
    pub fn vote_goal(&mut self, p: Vec2) {
        let cell = p.floor().as_ivec2();
        if self.index(cell).is_none() {
            return;
        }
        let before = self.goal();
        match self.goal_votes.iter_mut().find(|(c, _)| *c == cell) {
            Some((_, votes)) => *votes += 1,
            None => self.goal_votes.push((cell, 1)),
        }
        if self.goal() != before {
            self.revision += 1;
        }
    }

    /// A ray from `from` along the unit vector `dir`: the cells it crosses before `length`
    /// are free; with `hit`, the cell it ends in is a wall.
    pub fn ray(&mut self, from: Vec2, dir: Vec2, length: f32, hit: bool) {
        if !(from.is_finite() && dir.is_finite() && length.is_finite()) || length <= 0.0 {
            return;
        }
        // Amanatides and Woo's grid walk: the cell entered at `t`, for t < length.
        const EPS: f32 = 1e-3;
        let mut cell = from.floor().as_ivec2();
        let step = IVec2::new(if dir.x >= 0.0 { 1 } else { -1 }, if dir.y >= 0.0 { 1 } else { -1 });
        let next = |p: f32, c: i32, s: i32, d: f32| {
            if d == 0.0 {
                f32::INFINITY
            } else {
                let edge = if s > 0 { (c + 1) as f32 } else { c as f32 };
                (edge - p) / d
            }
        };
        let delta = Vec2::new(
            if dir.x == 0.0 { f32::INFINITY } else { 1.0 / dir.x.abs() },
            if dir.y == 0.0 { f32::INFINITY } else { 1.0 / dir.y.abs() },
        );
        let mut t_max = Vec2::new(next(from.x, cell.x, step.x, dir.x), next(from.y, cell.y, step.y, dir.y));
        let mut t = 0.0;
        while t < length - EPS {
            self.add(cell, MISS);
            if t_max.x < t_max.y {
                t = t_max.x;
                t_max.x += delta.x;
                cell.x += step.x;
            } else {
                t = t_max.y;
                t_max.y += delta.y;
                cell.y += step.y;
            }
        }
        if hit {
            self.add((from + dir * (length + EPS)).floor().as_ivec2(), HIT);
        }
    }

    /// The egocentric crop of `side x side` pixels, `cells` cells each, rotated so that the
    /// agent at `position` heading `heading_deg` looks up the image (row 0 ahead), in `out`
    /// (`side * side * 4` bytes, row-major): per pixel wall, free, visited and goal, 255 or 0.
    pub fn crop(&self, position: Vec2, heading_deg: f32, side: u32, cells: f32, out: &mut Vec<u8>) {
        let n = side as usize;
        out.clear();
        out.resize(n * n * 4, 0);
        let (s, c) = heading_deg.to_radians().sin_cos();
        let (forward, right) = (Vec2::new(c, s), Vec2::new(-s, c));
        let half = side as f32 / 2.0;
        let goal = self.goal();
        for row in 0..n {
            let ahead = (half - row as f32 - 0.5) * cells;
            for col in 0..n {
                let beside = (col as f32 + 0.5 - half) * cells;
                let cell = (position + forward * ahead + right * beside).floor().as_ivec2();
                let px = &mut out[(row * n + col) * 4..][..4];
                match self.known(cell) {
                    Known::Wall => px[0] = 255,
                    Known::Free => px[1] = 255,
                    Known::Unknown => {}
                }
                if self.visited(cell) {
                    px[2] = 255;
                }
                if goal == Some(cell) {
                    px[3] = 255;
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_frees_the_cells_it_crosses_and_walls_the_one_it_ends_in() {
        let mut g = OccupancyGrid::new(Vec2::new(10.5, 10.5), 64);
        g.ray(Vec2::new(10.5, 10.5), Vec2::X, 4.5, true);
        for x in 10..=14 {
            assert_eq!(g.known(IVec2::new(x, 10)), Known::Free, "x {x}");
        }
        assert_eq!(g.known(IVec2::new(15, 10)), Known::Wall);
        assert_eq!(g.known(IVec2::new(16, 10)), Known::Unknown);
        assert_eq!(g.known(IVec2::new(12, 11)), Known::Unknown);
        assert_eq!(g.bounds(), Some((IVec2::new(10, 10), IVec2::new(15, 10))));
        // A diagonal ray with no hit: free to its end, nothing walled.
        let before = g.revision();
        g.ray(Vec2::new(10.5, 10.5), Vec2::new(1.0, -1.0).normalize(), 3.0, false);
        assert!(g.revision() > before);
        assert_eq!(g.known(IVec2::new(12, 8)), Known::Free);
        assert_eq!(g.known(IVec2::new(13, 7)), Known::Unknown);
        // Evidence saturates: a wall seen through often enough becomes free again.
        for _ in 0..40 {
            g.ray(Vec2::new(10.5, 10.5), Vec2::X, 8.0, false);
        }
        assert_eq!(g.known(IVec2::new(15, 10)), Known::Free);
    }

    #[test]
    fn outside_the_grid_is_unknown_and_never_written() {
        let mut g = OccupancyGrid::new(Vec2::new(5.0, 5.0), 32);
        g.ray(Vec2::new(5.0, 5.0), Vec2::X, 100.0, true);
        assert_eq!(g.known(IVec2::new(200, 5)), Known::Unknown);
        assert_eq!(g.known_cells(), 16); // x = 5 to the grid's last column, 20
        g.ray(Vec2::NAN, Vec2::X, 3.0, true);
        g.vote_goal(Vec2::new(-100.0, 0.0));
        assert_eq!(g.goal(), None);
    }

    #[test]
    fn the_goal_is_the_cell_most_columns_showed() {
        let mut g = OccupancyGrid::new(Vec2::ZERO, 32);
        g.vote_goal(Vec2::new(3.2, 1.5));
        assert_eq!(g.goal(), Some(IVec2::new(3, 1)));
        g.vote_goal(Vec2::new(4.1, 1.5));
        g.vote_goal(Vec2::new(4.9, 1.2));
        assert_eq!(g.goal(), Some(IVec2::new(4, 1)));
    }

    #[test]
    fn the_crop_turns_with_the_heading() {
        let mut g = OccupancyGrid::new(Vec2::new(10.5, 10.5), 64);
        // A wall 3 cells east of the agent.
        g.ray(Vec2::new(10.5, 10.5), Vec2::X, 2.5, true);
        g.visit(Vec2::new(10.5, 10.5));
        let mut out = Vec::new();
        // Heading east (0 degrees): the wall is straight ahead, 3 pixels up from the centre.
        g.crop(Vec2::new(10.5, 10.5), 0.0, 8, 1.0, &mut out);
        let px = |out: &[u8], row: usize, col: usize| out[(row * 8 + col) * 4..][..4].to_vec();
        // The agent stands where four pixels meet: column 3 covers its cell's row.
        assert_eq!(px(&out, 1, 3), vec![255, 0, 0, 0], "the wall, ahead");
        assert_eq!(px(&out, 3, 3), vec![0, 255, 0, 0], "free between");
        assert_eq!(px(&out, 4, 3), vec![0, 255, 255, 0], "where the agent stands");
        assert_eq!(px(&out, 1, 5), vec![0, 0, 0, 0], "unknown beside the ray");
        // Heading south (90): east is to the left.
        g.crop(Vec2::new(10.5, 10.5), 90.0, 8, 1.0, &mut out);
        assert_eq!(px(&out, 4, 1), vec![255, 0, 0, 0]);
    }
}
