//! Exact grid ray casting (Amanatides-Woo DDA) on a [`CaveMap`].
//!
//! A ray starts at a point (in cells) and walks the grid cell by cell until it enters a cell that
//! [blocks rays](Cell::blocks_rays) (a wall or the goal; anything outside the grid is a wall) or
//! passes the max range. The distance is the ray parameter at the boundary where it enters that
//! cell, so a wall closer than one cell reads its true distance (the authors' caster read such
//! walls as max range).
//!
//! # The rules, exactly
//! - Cells are half-open: cell `(x, y)` covers `[x, x+1) x [y, y+1)`. The origin lies in cell
//!   `(floor(x), floor(y))`; if that cell blocks, the distance is `0` and the face is
//!   [`Face::Inside`]. A ray that leaves an origin lying exactly on a boundary towards the lower
//!   side enters the neighbour at once (distance `0`).
//! - A ray exactly along a grid line (a direction component that is exactly zero) stays in the
//!   row or column that holds its origin and never looks at the cells on the other side of the
//!   line. [`direction_deg`] makes multiples of 90 degrees exactly axis-aligned.
//! - A ray passing exactly through a corner (both boundary distances equal in `f32`) is stopped
//!   there if any of the three cells that meet at that corner ahead of it blocks: diagonally
//!   touching walls are watertight, no ray slips between them. The cell reported is the first goal
//!   among (the cell across the vertical edge, the cell across the horizontal edge, the diagonal
//!   cell), else the first wall in that order; its face is [`Face::Corner`].
//! - A hit at exactly `max_range` counts; beyond it the ray reports `max_range` and no hit.
//! - Arithmetic is `f32`. The boundary distance along an axis is
//!   `|boundary - origin| * (1 / |d|)`, with the reciprocal computed once per ray; ties between
//!   axes are decided on these values.
//!
//! # Matching it on another backend
//! Everything after the ray's direction is `+ - *`, `abs`, comparisons and one reciprocal per
//! axis, all correctly rounded in IEEE `f32` (Rust does not fuse multiply-adds). A GPU shader
//! matches it bit for bit if it takes the direction inputs from the CPU (the heading's
//! [`direction_deg`] per agent and the offset tables of [`crate::LidarScanner::offsets`] and
//! [`crate::CameraRenderer::column_offsets`]: `sin`/`cos` differ between math libraries), forbids
//! fused multiply-adds in [`rotate`], and rounds `1 / |d|` correctly (WGSL's `/` is only
//! accurate to 2.5 ulp). The camera adds no arithmetic: its values come from the renderer's step
//! tables, by `f32` comparisons.
//!
//! Bad input never panics or hangs: a non-finite origin lies outside the grid (so it reads as
//! inside a wall, distance `0`); a zero or non-finite direction reports what is at the origin
//! (distance `0` if it blocks, else a miss at `max_range`), and a direction component whose
//! reciprocal overflows (subnormal) counts as zero; a `max_range` that is not positive (or is
//! NaN) is `0`. The walk always ends: every step enters a new cell, and outside is wall.

use cavenav_core::{CaveMap, Cell};
use glam::{IVec2, Vec2};

/// Through which boundary a ray entered the cell that stopped it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Face {
    /// The origin itself lies in the blocking cell (distance 0).
    Inside,
    /// A vertical edge (`x` = const): the cell's west or east face.
    Vertical,
    /// A horizontal edge (`y` = const): the cell's north or south face.
    Horizontal,
    /// Exactly through a corner of the cell (see the module rules).
    Corner,
}

/// The blocking cell a ray stopped at.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Hit {
    /// The cell's grid coordinates (may lie outside the grid, where everything is wall).
    pub cell: IVec2,
    /// [`Cell::Wall`] or [`Cell::Goal`].
    pub kind: Cell,
    /// Through which boundary the ray entered it (side information for shading).
    pub face: Face,
}

/// The result of one ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Distance along the ray to the first blocking cell, in cells (`max_range` on a miss).
    pub distance: f32,
    /// What stopped the ray, or `None` when nothing did within `max_range`.
    pub hit: Option<Hit>,
}

impl RayHit {
    /// The kind of cell hit, or `None` on a miss.
    #[inline]
    pub fn kind(&self) -> Option<Cell> {
        self.hit.map(|h| h.kind)
    }

    #[inline]
    fn miss(max_range: f32) -> Self {
        Self { distance: max_range, hit: None }
    }

    #[inline]
    fn at(distance: f32, cell: IVec2, kind: Cell, face: Face) -> Self {
        Self { distance, hit: Some(Hit { cell, kind, face }) }
    }
}

/// The unit vector of an angle in degrees (screen frame: `(cos a, sin a)`), exact on the axes.
///
/// The angle is reduced to the nearest multiple of 90 degrees (`k = round(a / 90)`, ties away
/// from zero) plus a remainder `r = a - 90 k` in `[-45, 45]`; `(cos r, sin r)` is computed in
/// `f32` from `r.to_radians()` and turned by `k` quarter turns by swapping and negating
/// components. Multiples of 90 therefore give exactly `(±1, 0)` or `(0, ±1)`, which
/// `to_radians().sin_cos()` does not (`cos(-90°)` would be `-4.4e-8`).
pub fn direction_deg(angle_deg: f32) -> Vec2 {
    let quarter_turns = (angle_deg / 90.0).round();
    let rest = angle_deg - quarter_turns * 90.0;
    let (s, c) = rest.to_radians().sin_cos();
    // `rem_euclid` on the float keeps huge angles from overflowing an integer cast.
    match quarter_turns.rem_euclid(4.0) as u8 {
        0 => Vec2::new(c, s),
        1 => Vec2::new(-s, c),
        2 => Vec2::new(-c, -s),
        _ => Vec2::new(s, -c),
    }
}

/// Rotates the unit vector `v` by the unit vector `by` (angle addition):
/// `(v.x by.x - v.y by.y, v.y by.x + v.x by.y)`, in `f32` without fused multiply-adds.
#[inline]
pub fn rotate(v: Vec2, by: Vec2) -> Vec2 {
    Vec2::new(v.x * by.x - v.y * by.y, v.y * by.x + v.x * by.y)
}

/// The angle offset, in degrees, of ray `index` of a fan of `count` rays spread evenly over
/// `fov_deg`, endpoints included: `-fov/2 + index * (fov / (count - 1))` in `f32` (index 0
/// leftmost). A fan of one ray looks straight ahead (offset 0).
#[inline]
pub fn fan_offset_deg(index: u32, count: u32, fov_deg: f32) -> f32 {
    if count <= 1 {
        0.0
    } else {
        -0.5 * fov_deg + index as f32 * (fov_deg / (count - 1) as f32)
    }
}

/// Casts a ray from `origin` (cells) along `angle_deg` (screen frame) on `map`; see the module
/// doc for the exact rules.
#[inline]
pub fn cast_ray(map: &CaveMap, origin: Vec2, angle_deg: f32, max_range: f32) -> RayHit {
    cast_ray_dir(map, origin, direction_deg(angle_deg), max_range)
}

/// Casts a ray from `origin` along the unit vector `dir` (distances are in multiples of `|dir|`).
pub fn cast_ray_dir(map: &CaveMap, origin: Vec2, dir: Vec2, max_range: f32) -> RayHit {
    let max_range = if max_range > 0.0 { max_range } else { 0.0 };
    // `floor() as i32` saturates, and NaN becomes 0: test finiteness first so a non-finite
    // origin reads as outside the grid.
    if !origin.is_finite() {
        return RayHit::at(0.0, IVec2::new(i32::MIN, i32::MIN), Cell::Wall, Face::Inside);
    }
    let mut cell = IVec2::new(floor_i32(origin.x), floor_i32(origin.y));
    let here = map.get(cell.x, cell.y);
    if here.blocks_rays() {
        return RayHit::at(0.0, cell, here, Face::Inside);
    }
    if !dir.is_finite() {
        return RayHit::miss(max_range);
    }
    let grid = Grid::of(map);
    let mut x = Axis::new(origin.x, dir.x, cell.x);
    let mut y = Axis::new(origin.y, dir.y, cell.y);
    if x.step == 0 && y.step == 0 {
        // A zero (or subnormal) direction goes nowhere.
        return RayHit::miss(max_range);
    }
    loop {
        // Both `t`s are positive (one may be +inf, not both); stepping moves a boundary away,
        // so `t` grows and the walk ends at the range or at the grid's edge (outside is wall).
        if x.t == y.t {
            // Exactly through a corner (rare, except on exact diagonals).
            let t = x.t;
            if t > max_range {
                return RayHit::miss(max_range);
            }
            if let Some(hit) = grid.corner_hit(cell, IVec2::new(x.step, y.step), t) {
                return hit;
            }
            cell += IVec2::new(x.step, y.step);
            x.advance();
            y.advance();
            continue;
        }
        // The branch on the stepping axis follows the ray's regular step pattern and predicts
        // well; a branch-free select measured slower.
        if x.t < y.t {
            if x.t > max_range {
                return RayHit::miss(max_range);
            }
            cell.x += x.step;
            let kind = grid.get(cell);
            if kind.blocks_rays() {
                return RayHit::at(x.t, cell, kind, Face::Vertical);
            }
            x.advance();
        } else {
            if y.t > max_range {
                return RayHit::miss(max_range);
            }
            cell.y += y.step;
            let kind = grid.get(cell);
            if kind.blocks_rays() {
                return RayHit::at(y.t, cell, kind, Face::Horizontal);
            }
            y.advance();
        }
    }
}

/// `x.floor() as i32` (saturating) for finite `x`, without `floor` (a libm call on baseline
/// x86-64).
#[inline]
pub(crate) fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    if (t as f32) > x {
        t.saturating_sub(1)
    } else {
        t
    }
}

/// The map's cells with one bounds check per lookup.
pub(crate) struct Grid<'a> {
    pub(crate) cells: &'a [Cell],
    pub(crate) width: u32,
    pub(crate) height: u32,
}

impl<'a> Grid<'a> {
    #[inline]
    pub(crate) fn of(map: &'a CaveMap) -> Self {
        Self { cells: map.cells(), width: map.width(), height: map.height() }
    }

    /// Same as [`CaveMap::get`]: outside the grid is wall (negative coordinates wrap to huge).
    #[inline]
    pub(crate) fn get(&self, c: IVec2) -> Cell {
        let (x, y) = (c.x as u32, c.y as u32);
        if x < self.width && y < self.height {
            self.cells[y as usize * self.width as usize + x as usize]
        } else {
            Cell::Wall
        }
    }

    /// A ray from `cell` reaching, at `t`, the corner ahead along `step` (both axes at once):
    /// stopped there if any of the three cells that meet at it ahead blocks, reporting the
    /// first goal, else the first wall, of (the cell across the vertical edge, the one across
    /// the horizontal edge, the diagonal one); `None` when all three are free (the walk goes on
    /// into the diagonal cell).
    #[cold]
    pub(crate) fn corner_hit(&self, cell: IVec2, step: IVec2, t: f32) -> Option<RayHit> {
        let candidates = [cell + IVec2::new(step.x, 0), cell + IVec2::new(0, step.y), cell + step];
        let kinds = candidates.map(|c| self.get(c));
        let pick = kinds.iter().position(|k| *k == Cell::Goal).or_else(|| kinds.iter().position(|k| k.blocks_rays()));
        pick.map(|i| RayHit::at(t, candidates[i], kinds[i], Face::Corner))
    }
}

/// DDA state along one axis.
struct Axis {
    /// Origin coordinate on this axis.
    origin: f32,
    /// `1 / |d|` (+inf when `step` is 0).
    inv: f32,
    /// `+1`, `-1`, or `0` when the ray never crosses a boundary of this axis.
    step: i32,
    /// The next boundary the ray crosses on this axis (an integer, exact in `f32`). For `step`
    /// 0 it is the cell's far edge, so that `t` is `|edge - origin| * inf = inf`, never `0 * inf`.
    boundary: f32,
    /// Ray parameter at that boundary (`+inf` when `step` is 0).
    t: f32,
}

impl Axis {
    #[inline]
    fn new(origin: f32, d: f32, cell: i32) -> Self {
        let inv = 1.0 / d.abs();
        // A component so small that its reciprocal overflows (zero or subnormal) never crosses
        // a boundary within any finite range: treat it as zero, which keeps `t` from becoming
        // `0 * inf = NaN` (a NaN `t` would never stop the walk).
        let (step, boundary) = if !inv.is_finite() {
            (0, cell + 1)
        } else if d > 0.0 {
            (1, cell + 1)
        } else {
            (-1, cell)
        };
        let mut axis = Self { origin, inv, step, boundary: boundary as f32, t: 0.0 };
        axis.t = axis.time();
        axis
    }

    /// `|boundary - origin| * (1 / |d|)`: never `-0`, never negative.
    #[inline]
    fn time(&self) -> f32 {
        (self.boundary - self.origin).abs() * self.inv
    }

    /// Moves on to the following boundary.
    #[inline]
    fn advance(&mut self) {
        self.boundary += self.step as f32;
        self.t = self.time();
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A `w x h` free map with the given wall cells.
    pub(crate) fn map_with(w: u32, h: u32, walls: &[(u32, u32)]) -> CaveMap {
        let mut m = CaveMap::filled(w, h, Cell::Free);
        for &(x, y) in walls {
            m.set(x, y, Cell::Wall);
        }
        m
    }

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() <= 1e-5 * b.abs().max(1.0)
    }

    #[test]
    fn axis_angles_are_exact() {
        assert_eq!(direction_deg(0.0), Vec2::new(1.0, 0.0));
        assert_eq!(direction_deg(90.0), Vec2::new(0.0, 1.0));
        assert_eq!(direction_deg(-90.0), Vec2::new(0.0, -1.0));
        assert_eq!(direction_deg(180.0).x, -1.0);
        assert_eq!(direction_deg(180.0).y, 0.0);
        assert_eq!(direction_deg(-270.0), Vec2::new(0.0, 1.0));
        assert_eq!(direction_deg(720.0), Vec2::new(1.0, 0.0));
        let d = direction_deg(30.0);
        assert!(close(d.x, 3f32.sqrt() / 2.0) && close(d.y, 0.5), "{d}");
        let d = direction_deg(-135.0);
        assert!(close(d.x, -0.5f32.sqrt()) && close(d.y, -0.5f32.sqrt()), "{d}");
        assert!(!direction_deg(f32::NAN).is_finite());
    }

    #[test]
    fn fast_floor_matches_floor() {
        for x in [0.0f32, -0.0, 0.5, -0.5, 1.0, -1.0, 2.9999998, -2.9999998, 4095.5, 1e30, -1e30, 3e9, -3e9] {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
        }
    }

    #[test]
    fn fan_spans_the_fov_with_endpoints() {
        assert_eq!(fan_offset_deg(0, 20, 180.0), -90.0);
        assert_eq!(fan_offset_deg(19, 20, 180.0), 90.0);
        assert!(close(fan_offset_deg(1, 20, 180.0) - fan_offset_deg(0, 20, 180.0), 180.0 / 19.0));
        assert_eq!(fan_offset_deg(0, 1, 180.0), 0.0);
    }

    #[test]
    fn wall_straight_ahead_in_every_axis_direction() {
        // Walls at column 7 and row 1 and column 0 and row 9; origin (2.5, 5.5).
        let mut m = map_with(10, 10, &[]);
        for i in 0..10 {
            m.set(7, i, Cell::Wall);
            m.set(i, 1, Cell::Wall);
            m.set(0, i, Cell::Wall);
            m.set(i, 9, Cell::Wall);
        }
        let o = Vec2::new(2.5, 5.5);
        let east = cast_ray(&m, o, 0.0, 12.4);
        assert_eq!(east.distance, 4.5);
        assert_eq!(east.hit, Some(Hit { cell: IVec2::new(7, 5), kind: Cell::Wall, face: Face::Vertical }));
        // Screen up is -90: row 1 spans [1, 2), so its face is at y = 2.
        let up = cast_ray(&m, o, -90.0, 12.4);
        assert_eq!(up.distance, 3.5);
        assert_eq!(up.hit.unwrap().face, Face::Horizontal);
        assert_eq!(cast_ray(&m, o, 180.0, 12.4).distance, 1.5);
        assert_eq!(cast_ray(&m, o, 90.0, 12.4).distance, 3.5);
        // Turning back and forth to an axis stays exact.
        assert_eq!(cast_ray(&m, o, 360.0 - 90.0 * 4.0, 12.4).distance, 4.5);
    }

    #[test]
    fn wall_closer_than_one_cell_reads_its_distance() {
        // The authors' bug: the first boundary is already wall -> read as max range.
        let m = map_with(10, 10, &[(3, 5)]);
        let r = cast_ray(&m, Vec2::new(2.8, 5.5), 0.0, 12.4);
        assert!(close(r.distance, 0.2), "{r:?}");
        assert_eq!(r.kind(), Some(Cell::Wall));
        // Diagonal neighbour, 0.1 cell from the corner region.
        let r = cast_ray(&m, Vec2::new(2.9, 4.9), 45.0, 12.4);
        assert!(r.distance < 0.15, "{r:?}");
        assert_eq!(r.hit.unwrap().cell, IVec2::new(3, 5));
    }

    #[test]
    fn diagonal_ray_hits_exact_geometry() {
        // From (1.5, 1.2) at 30 degrees towards a wall column at x = 6: distance 4.5 / cos 30.
        let mut m = map_with(12, 12, &[]);
        for y in 0..12 {
            m.set(6, y, Cell::Wall);
        }
        let r = cast_ray(&m, Vec2::new(1.5, 1.2), 30.0, 12.4);
        let want = 4.5 / 30f32.to_radians().cos();
        assert!(close(r.distance, want), "{} vs {want}", r.distance);
        let hit = r.hit.unwrap();
        assert_eq!(hit.face, Face::Vertical);
        // y at the hit: 1.2 + want * sin 30 = 3.798 -> row 3.
        assert_eq!(hit.cell, IVec2::new(6, 3));
        // The same ray mirrored upwards (-30) ends in the mirrored row of a mirrored origin.
        let r2 = cast_ray(&m, Vec2::new(1.5, 10.8), -30.0, 12.4);
        assert!(close(r2.distance, want));
        assert_eq!(r2.hit.unwrap().cell, IVec2::new(6, 8));
    }

    #[test]
    fn origin_inside_or_touching_a_wall() {
        let m = map_with(10, 10, &[(4, 4)]);
        // Inside: 0 in every direction.
        for a in [0.0, 45.0, 133.0, -90.0] {
            let r = cast_ray(&m, Vec2::new(4.5, 4.5), a, 12.4);
            assert_eq!(r.distance, 0.0);
            assert_eq!(r.hit.unwrap().face, Face::Inside);
        }
        // On the wall's east face x = 5 (origin in free cell 5): looking west reads +0 ...
        let r = cast_ray(&m, Vec2::new(5.0, 4.5), 180.0, 12.4);
        assert_eq!(r.distance.to_bits(), 0f32.to_bits());
        assert_eq!(r.hit.unwrap().cell, IVec2::new(4, 4));
        // ... and looking east reads the far border (outside the grid at x = 10).
        assert_eq!(cast_ray(&m, Vec2::new(5.0, 4.5), 0.0, 12.4).distance, 5.0);
        // On the west face x = 4: the half-open cell (4, 4) holds the origin.
        assert_eq!(cast_ray(&m, Vec2::new(4.0, 4.5), 180.0, 12.4).distance, 0.0);
    }

    #[test]
    fn no_hit_reads_max_range() {
        let m = map_with(100, 100, &[]);
        let r = cast_ray(&m, Vec2::new(50.0, 50.0), 17.0, 12.4);
        assert_eq!(r, RayHit { distance: 12.4, hit: None });
        // Exactly at range counts as a hit.
        let m = map_with(100, 100, &[(60, 50)]);
        let r = cast_ray(&m, Vec2::new(50.0, 50.5), 0.0, 10.0);
        assert_eq!((r.distance, r.kind()), (10.0, Some(Cell::Wall)));
        let r = cast_ray(&m, Vec2::new(50.0, 50.5), 0.0, 9.999);
        assert_eq!((r.distance, r.kind()), (9.999, None));
    }

    #[test]
    fn outside_the_grid_is_wall() {
        let m = map_with(5, 5, &[]);
        let r = cast_ray(&m, Vec2::new(2.5, 2.5), 0.0, 12.4);
        assert_eq!(r.distance, 2.5);
        assert_eq!(r.hit.unwrap().cell, IVec2::new(5, 2));
        assert_eq!(cast_ray(&m, Vec2::new(-1.0, 2.0), 0.0, 12.4).distance, 0.0);
    }

    #[test]
    fn corners_are_watertight() {
        // Two walls touching diagonally at the corner (3, 3): (3, 2) and (2, 3).
        let m = map_with(10, 10, &[(3, 2), (2, 3)]);
        let r = cast_ray(&m, Vec2::new(1.5, 1.5), 45.0, 12.4);
        assert!(close(r.distance, 1.5 * 2f32.sqrt()), "{r:?}");
        let hit = r.hit.unwrap();
        assert_eq!(hit.face, Face::Corner);
        // The x-side cell comes first in the documented order.
        assert_eq!(hit.cell, IVec2::new(3, 2));
        // Only the diagonal cell blocks: hit at the same corner.
        let m = map_with(10, 10, &[(3, 3)]);
        let r = cast_ray(&m, Vec2::new(1.5, 1.5), 45.0, 12.4);
        assert!(close(r.distance, 1.5 * 2f32.sqrt()));
        assert_eq!(r.hit.unwrap().cell, IVec2::new(3, 3));
        // The goal wins a corner tie.
        let mut m = map_with(10, 10, &[(3, 2)]);
        m.set(2, 3, Cell::Goal);
        let r = cast_ray(&m, Vec2::new(1.5, 1.5), 45.0, 12.4);
        assert_eq!(r.kind(), Some(Cell::Goal));
        // A free corner is passed through without touching the side cells.
        // Walls near the diagonal but at none of its corners are not seen; the ray runs to the
        // grid's far corner (10, 10).
        let m = map_with(10, 10, &[(2, 0), (0, 2), (3, 1), (1, 3)]);
        let r = cast_ray(&m, Vec2::new(0.5, 0.5), 45.0, 100.0);
        assert!(close(r.distance, 9.5 * 2f32.sqrt()), "{r:?}");
        assert_eq!(r.hit.unwrap().face, Face::Corner);
    }

    #[test]
    fn a_ray_along_a_grid_line_stays_in_its_row() {
        // Origin on y = 5 (row 5); a wall in row 4 right beside the line is not seen.
        let m = map_with(10, 10, &[(6, 4)]);
        assert_eq!(cast_ray(&m, Vec2::new(2.0, 5.0), 0.0, 12.4).distance, 8.0);
        let m = map_with(10, 10, &[(6, 5)]);
        assert_eq!(cast_ray(&m, Vec2::new(2.0, 5.0), 0.0, 12.4).distance, 4.0);
    }

    #[test]
    fn bad_input_is_defined() {
        let m = map_with(10, 10, &[]);
        let o = Vec2::new(5.5, 5.5);
        assert_eq!(cast_ray(&m, Vec2::new(f32::NAN, 1.0), 0.0, 12.4).distance, 0.0);
        assert_eq!(cast_ray(&m, Vec2::new(f32::INFINITY, 1.0), 0.0, 12.4).distance, 0.0);
        assert_eq!(cast_ray(&m, o, f32::NAN, 12.4), RayHit { distance: 12.4, hit: None });
        assert_eq!(cast_ray_dir(&m, o, Vec2::ZERO, 12.4).hit, None);
        assert_eq!(cast_ray_dir(&m, o, Vec2::ZERO, f32::INFINITY).hit, None);
        // Subnormal components: along x from a cell edge, and no direction at all.
        let edge = Vec2::new(5.5, 5.0);
        assert_eq!(cast_ray_dir(&m, edge, Vec2::new(1.0, -1e-45), 12.4).distance, 4.5);
        assert_eq!(cast_ray_dir(&m, edge, Vec2::new(1e-45, -1e-45), f32::INFINITY).hit, None);
        assert_eq!(cast_ray(&m, edge, 1e-44, 12.4).distance, 4.5);
        assert_eq!(cast_ray(&m, o, 0.0, f32::NAN).distance, 0.0);
        assert_eq!(cast_ray(&m, o, 0.0, -3.0).distance, 0.0);
        // An unbounded range stops at the grid's edge.
        assert_eq!(cast_ray(&m, o, 0.0, f32::INFINITY).distance, 4.5);
        assert_eq!(cast_ray(&m, o, 1e30, 12.4).hit.map(|h| h.kind), Some(Cell::Wall));
    }

    /// Brute force: march in tiny steps and find the first point inside a blocking cell.
    fn marched(m: &CaveMap, o: Vec2, d: Vec2, max: f32) -> f32 {
        let step = 1e-4;
        let mut t = 0.0f32;
        while t <= max {
            let p = o + d * t;
            if m.at_point(p).blocks_rays() {
                return t;
            }
            t += step;
        }
        max
    }

    #[test]
    fn agrees_with_brute_force_marching() {
        let walls: Vec<(u32, u32)> = (0..40u32).map(|i| ((i * 7 + 3) % 16, (i * 11 + 5) % 16)).collect();
        let m = map_with(16, 16, &walls);
        let mut checked = 0;
        for k in 0..200u32 {
            let o = Vec2::new(0.13 + (k as f32 * 0.377) % 15.7, 0.29 + (k as f32 * 0.611) % 15.6);
            if m.at_point(o).blocks_rays() {
                continue;
            }
            let angle = k as f32 * 13.7;
            let d = direction_deg(angle);
            let r = cast_ray_dir(&m, o, d, 12.4);
            let want = marched(&m, o, d, 12.4);
            assert!((r.distance - want).abs() < 2e-4, "k={k} o={o} a={angle}: {} vs {want}", r.distance);
            checked += 1;
        }
        assert!(checked > 100);
    }
}
