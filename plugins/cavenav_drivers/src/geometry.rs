//! Exact tests of a disk (and a disk swept along a segment) against the wall cells of a
//! [`CaveMap`].
//!
//! A wall cell `(x, y)` is the closed square `[x, x+1] x [y, y+1]`; cells outside the grid are
//! walls. A disk *overlaps* a wall when the distance from its centre (or from the swept segment)
//! to the square is strictly less than the radius. The goal cell is not a wall here.

use cavenav_core::{CaveMap, Cell};
use glam::Vec2;

/// Squared distance from `p` to the unit square of cell `(cx, cy)`.
#[inline]
pub(crate) fn point_cell_dist2(p: Vec2, cx: i32, cy: i32) -> f32 {
    let lo = Vec2::new(cx as f32, cy as f32);
    let d = (lo - p).max(p - (lo + Vec2::ONE)).max(Vec2::ZERO);
    d.length_squared()
}

/// Squared distance from `p` to the segment `a..b`.
#[inline]
fn point_segment_dist2(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 { ((p - a).dot(ab) / len2).clamp(0.0, 1.0) } else { 0.0 };
    p.distance_squared(a + ab * t)
}

/// Whether the segment `a..b` meets the box `[lo, hi]` (Liang–Barsky slab clipping).
fn segment_meets_box(a: Vec2, b: Vec2, lo: Vec2, hi: Vec2) -> bool {
    let d = b - a;
    let (mut t0, mut t1) = (0.0f32, 1.0f32);
    for (start, delta, min, max) in [(a.x, d.x, lo.x, hi.x), (a.y, d.y, lo.y, hi.y)] {
        if delta == 0.0 {
            if start < min || start > max {
                return false;
            }
            continue;
        }
        let (mut ta, mut tb) = ((min - start) / delta, (max - start) / delta);
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
        }
        t0 = t0.max(ta);
        t1 = t1.min(tb);
        if t0 > t1 {
            return false;
        }
    }
    true
}

/// Squared distance between the segment `a..b` and the unit square of cell `(cx, cy)`.
///
/// Exact: zero when they meet; otherwise the closest pair involves an endpoint of the segment
/// or a corner of the square (both sets are convex).
fn segment_cell_dist2(a: Vec2, b: Vec2, cx: i32, cy: i32) -> f32 {
    let lo = Vec2::new(cx as f32, cy as f32);
    let hi = lo + Vec2::ONE;
    if segment_meets_box(a, b, lo, hi) {
        return 0.0;
    }
    let corners = [lo, Vec2::new(hi.x, lo.y), hi, Vec2::new(lo.x, hi.y)];
    corners
        .into_iter()
        .map(|c| point_segment_dist2(c, a, b))
        .fold(point_cell_dist2(a, cx, cy).min(point_cell_dist2(b, cx, cy)), f32::min)
}

/// `x.floor() as i32` without the libm call that baseline x86-64 makes of `floor`
/// (saturating like `as` for values beyond the `i32` range).
#[inline]
pub(crate) fn floor_i32(x: f32) -> i32 {
    let t = x as i32;
    if (t as f32) > x {
        t - 1
    } else {
        t
    }
}

/// The range of cell indices whose unit interval meets `[lo, hi]`.
#[inline]
fn cell_span(lo: f32, hi: f32) -> std::ops::RangeInclusive<i32> {
    floor_i32(lo)..=floor_i32(hi)
}

/// True when a disk of `radius` centred at `centre` overlaps no wall cell (nor leaves the grid).
pub fn disk_is_clear(map: &CaveMap, centre: Vec2, radius: f32) -> bool {
    if !(centre.is_finite() && radius.is_finite()) {
        return false;
    }
    let r2 = radius * radius;
    for cy in cell_span(centre.y - radius, centre.y + radius) {
        for cx in cell_span(centre.x - radius, centre.x + radius) {
            if map.get(cx, cy) == Cell::Wall && point_cell_dist2(centre, cx, cy) < r2 {
                return false;
            }
        }
    }
    true
}

/// Distance from `p` to the nearest wall cell, or `limit` if no wall lies closer than that.
pub fn wall_distance(map: &CaveMap, p: Vec2, limit: f32) -> f32 {
    if !p.is_finite() {
        return 0.0;
    }
    let limit = limit.max(0.0);
    let mut best2 = limit * limit;
    for cy in cell_span(p.y - limit, p.y + limit) {
        for cx in cell_span(p.x - limit, p.x + limit) {
            if map.get(cx, cy) == Cell::Wall {
                best2 = best2.min(point_cell_dist2(p, cx, cy));
            }
        }
    }
    best2.sqrt()
}

/// True when a disk of `radius` swept along the segment `a..b` overlaps no wall cell: every
/// point of the segment is at least `radius` from every wall square.
///
/// Visits only the cells of the capsule's row-wise bounding spans, so the cost grows with the
/// segment's length times its width, not with its bounding box.
pub fn swept_disk_is_clear(map: &CaveMap, a: Vec2, b: Vec2, radius: f32) -> bool {
    if !(a.is_finite() && b.is_finite() && radius.is_finite()) {
        return false;
    }
    let r2 = radius * radius;
    let d = b - a;
    for cy in cell_span(a.y.min(b.y) - radius, a.y.max(b.y) + radius) {
        // The part of the segment that can reach row `cy` lies within `radius` of the row.
        let (band_lo, band_hi) = (cy as f32 - radius, cy as f32 + 1.0 + radius);
        let (t0, t1) = if d.y == 0.0 {
            if a.y < band_lo || a.y > band_hi {
                continue;
            }
            (0.0, 1.0)
        } else {
            let (ta, tb) = ((band_lo - a.y) / d.y, (band_hi - a.y) / d.y);
            (ta.min(tb).max(0.0), ta.max(tb).min(1.0))
        };
        if t0 > t1 {
            continue;
        }
        let (xa, xb) = (a.x + d.x * t0, a.x + d.x * t1);
        for cx in cell_span(xa.min(xb) - radius, xa.max(xb) + radius) {
            if map.get(cx, cy) == Cell::Wall && segment_cell_dist2(a, b, cx, cy) < r2 {
                return false;
            }
        }
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn room() -> CaveMap {
        // 10 x 10, walls on the border and one wall cell at (5, 5).
        let mut m = CaveMap::filled(10, 10, Cell::Free);
        for i in 0..10 {
            m.set(i, 0, Cell::Wall);
            m.set(i, 9, Cell::Wall);
            m.set(0, i, Cell::Wall);
            m.set(9, i, Cell::Wall);
        }
        m.set(5, 5, Cell::Wall);
        m
    }

    #[test]
    fn disk_clearance_is_exact_at_edges_and_corners() {
        let m = room();
        // 1 cell from the left border wall (its right edge is x = 1).
        assert!(disk_is_clear(&m, Vec2::new(2.0, 3.0), 1.0));
        assert!(!disk_is_clear(&m, Vec2::new(1.999, 3.0), 1.0));
        // Diagonal to the corner (5, 5) of the inner wall: distance sqrt(2) * 0.7.
        let p = Vec2::new(4.3, 4.3);
        assert!(disk_is_clear(&m, p, 0.98));
        assert!(!disk_is_clear(&m, p, 0.995));
        assert!((wall_distance(&m, p, 5.0) - 0.7 * 2f32.sqrt()).abs() < 1e-5);
        assert_eq!(wall_distance(&m, Vec2::new(3.0, 3.0), 0.5), 0.5);
    }

    #[test]
    fn outside_the_grid_is_wall() {
        let m = CaveMap::filled(4, 4, Cell::Free);
        assert!(disk_is_clear(&m, Vec2::new(2.0, 2.0), 1.0));
        assert!(!disk_is_clear(&m, Vec2::new(0.5, 2.0), 1.0));
        assert!(!swept_disk_is_clear(&m, Vec2::new(2.0, 2.0), Vec2::new(2.0, 3.5), 1.0));
    }

    #[test]
    fn swept_disk_catches_a_wall_between_clear_endpoints() {
        let m = room();
        let (a, b) = (Vec2::new(2.5, 5.5), Vec2::new(7.5, 5.5));
        assert!(disk_is_clear(&m, a, 1.0) && disk_is_clear(&m, b, 1.0));
        assert!(!swept_disk_is_clear(&m, a, b, 1.0), "the segment crosses the wall at (5, 5)");
        // Passing above the wall at exactly 1.2 from its top edge is clear for radius 1.1 only.
        let (a, b) = (Vec2::new(2.5, 3.8), Vec2::new(7.5, 3.8));
        assert!(swept_disk_is_clear(&m, a, b, 1.1));
        assert!(!swept_disk_is_clear(&m, a, b, 1.25));
        // A diagonal passing the wall's corner (6, 6) at distance 0.5 * sqrt(2) ~ 0.707.
        let (a, b) = (Vec2::new(5.5, 7.5), Vec2::new(7.5, 5.5));
        assert!(swept_disk_is_clear(&m, a, b, 0.7));
        assert!(!swept_disk_is_clear(&m, a, b, 0.72));
    }

    #[test]
    fn floor_matches_std() {
        for x in [-2.5f32, -1.0, -0.0, -1e-7, 0.0, 0.3, 1.0, 1.999_999, 79.5, 4096.0] {
            assert_eq!(floor_i32(x), x.floor() as i32, "{x}");
        }
    }

    #[test]
    fn degenerate_inputs_are_not_clear() {
        let m = room();
        assert!(!disk_is_clear(&m, Vec2::new(f32::NAN, 3.0), 1.0));
        assert!(!swept_disk_is_clear(&m, Vec2::new(3.0, 3.0), Vec2::new(3.0, f32::INFINITY), 1.0));
        // A zero-length sweep is the disk itself.
        let p = Vec2::new(3.0, 3.0);
        assert_eq!(swept_disk_is_clear(&m, p, p, 1.0), disk_is_clear(&m, p, 1.0));
    }
}
