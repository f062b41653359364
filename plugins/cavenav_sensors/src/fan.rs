//! Many rays from one origin at once: [`cast_fan`] gives, ray for ray, exactly what
//! [`cast_ray_dir`](crate::ray::cast_ray_dir) gives along `rotate(heading, offset)`, bit for bit.
//!
//! The one-ray walk branches on which axis steps next, which for a ray at a general angle is a
//! coin toss the processor mispredicts about every other cell, and it pays a division per axis
//! up front. Here rays walk side by side, one per vector lane ([`LANES`] at a time, with `wide`:
//! SSE2 on x86-64, NEON on AArch64): the directions, reciprocals and first boundaries of a group
//! are computed together, and each step is a masked select (which axis, which boundary, which
//! cell); only the end of a ray (a hit or the range) and an exact corner (rare) leave the
//! vector path. The arithmetic is the one-ray walk's, lane for lane and with the same IEEE
//! operations: the directions `h.x o.x - h.y o.y`, `h.y o.x + h.x o.y`, the boundary times
//! `|boundary - origin| * (1 / |d|)` with integer boundaries advanced by `±1`, compared the same
//! way, so every distance, cell, kind and face is the same.

use cavenav_core::{CaveMap, Cell};
use glam::{IVec2, Vec2};
use wide::{f32x4, i32x4, u32x4};

use crate::ray::{cast_ray_dir, floor_i32, rotate, Face, Grid, Hit, RayHit};

/// Rays walked side by side.
pub const LANES: usize = 4;

/// A fan's ray offsets from the heading (unit vectors), laid out for [`cast_fan`]: groups of
/// [`LANES`], `x` and `y` apart, the last group padded.
#[derive(Clone, Debug, PartialEq)]
pub struct FanOffsets {
    offsets: Vec<Vec2>,
    x: Vec<f32x4>,
    y: Vec<f32x4>,
}

impl FanOffsets {
    /// The layout of `offsets`.
    pub fn new(offsets: &[Vec2]) -> Self {
        let group = |c: &[Vec2], f: fn(&Vec2) -> f32| f32x4::new(std::array::from_fn(|l| c.get(l).map_or(0.0, f)));
        let x = offsets.chunks(LANES).map(|c| group(c, |v| v.x)).collect();
        let y = offsets.chunks(LANES).map(|c| group(c, |v| v.y)).collect();
        Self { offsets: offsets.to_vec(), x, y }
    }

    /// The offsets, in order.
    pub fn offsets(&self) -> &[Vec2] {
        &self.offsets
    }

    /// How many rays.
    pub fn len(&self) -> usize {
        self.offsets.len()
    }

    /// True for a fan of no rays.
    pub fn is_empty(&self) -> bool {
        self.offsets.is_empty()
    }
}

/// Casts rays `first..first + out.len()` of `fan` (those that exist) from `origin` on `map`,
/// ray `i` along `rotate(heading, offset_i)`, writing `out[i - first]`: the same [`RayHit`] as
/// `cast_ray_dir` along that direction. `first` a multiple of [`LANES`] keeps to the vector
/// path (any other goes ray by ray, with the same results).
pub fn cast_fan(
    map: &CaveMap,
    origin: Vec2,
    heading: Vec2,
    fan: &FanOffsets,
    first: usize,
    max_range: f32,
    out: &mut [RayHit],
) {
    let cell = IVec2::new(floor_i32(origin.x), floor_i32(origin.y));
    // The origin's own cell (or a non-finite origin or heading) decides every ray at once, as
    // the one-ray walk does it.
    let blocked = !origin.is_finite() || !heading.is_finite() || map.get(cell.x, cell.y).blocks_rays();
    if blocked || !first.is_multiple_of(LANES) {
        for (offset, o) in fan.offsets.iter().skip(first).zip(out.iter_mut()) {
            *o = cast_ray_dir(map, origin, rotate(heading, *offset), max_range);
        }
        return;
    }
    let max_range = if max_range > 0.0 { max_range } else { 0.0 };
    let grid = Grid::of(map);
    let out_len = out.len().min(fan.len().saturating_sub(first));
    let group = first / LANES;
    let groups = fan.x.iter().skip(group).zip(fan.y.iter().skip(group)).zip(out[..out_len].chunks_mut(LANES));
    for ((&ox, &oy), out) in groups {
        let dx = f32x4::splat(heading.x) * ox - f32x4::splat(heading.y) * oy;
        let dy = f32x4::splat(heading.y) * ox + f32x4::splat(heading.x) * oy;
        Lanes::new(origin, cell, dx, dy, max_range, out).walk(&grid, max_range, out);
    }
}

impl Grid<'_> {
    /// The kinds of four cells (as `Cell as i32`), each at most one cell outside the grid (a
    /// walk stops at the first cell outside): the bounds are tested in lanes, and a cell
    /// outside reads cell 0 and is then made a wall, so the loads are the only per-lane work.
    #[inline]
    fn kinds(&self, x: i32x4, y: i32x4) -> i32x4 {
        let minus_one = i32x4::splat(-1);
        let (w, h) = (i32x4::splat(self.width as i32), i32x4::splat(self.height as i32));
        let inside = x.simd_gt(minus_one) & x.simd_lt(w) & y.simd_gt(minus_one) & y.simd_lt(h);
        let index = (inside & (y * w + x)).to_array();
        let loaded = i32x4::new(index.map(|i| self.cells.get(i as usize).map_or(Cell::Wall, |c| *c) as i32));
        inside.select(loaded, i32x4::splat(Cell::Wall as i32))
    }
}

/// The walk of up to [`LANES`] rays, one ray per lane. Every step is computed for all lanes and
/// kept only for the lanes still walking; masks are all ones or all zeros per lane.
struct Lanes {
    ox: f32x4,
    oy: f32x4,
    /// `1 / |d|` per axis (+inf for an axis the ray never crosses).
    inv_x: f32x4,
    inv_y: f32x4,
    /// The steps per axis (`±1`, or `0`), as floats and as integers.
    step_x: f32x4,
    step_y: f32x4,
    step_xi: i32x4,
    step_yi: i32x4,
    /// The next boundary per axis (an integer), and the ray parameter there.
    bound_x: f32x4,
    bound_y: f32x4,
    t_x: f32x4,
    t_y: f32x4,
    /// The current cell.
    cell_x: i32x4,
    cell_y: i32x4,
    /// Lanes still walking (a mask).
    walking: f32x4,
}

/// A lane mask from per-lane flags.
fn mask(flags: [bool; LANES]) -> f32x4 {
    f32x4::from_bits(u32x4::new(flags.map(|f| if f { u32::MAX } else { 0 })))
}

/// A float mask as integer lanes (`0` or `-1`).
#[inline]
fn int(mask: f32x4) -> i32x4 {
    bytemuck::cast(mask)
}

impl Lanes {
    /// Sets up the lanes of the directions `(dx, dy)`, as the one-ray walk's axes: a component
    /// whose reciprocal overflows never steps (its boundary is the cell's far edge). Rays that go
    /// nowhere (a zero or non-finite direction) are written to `out` as misses at once; lanes
    /// beyond `out` never walk.
    fn new(origin: Vec2, cell: IVec2, dx: f32x4, dy: f32x4, max_range: f32, out: &mut [RayHit]) -> Self {
        let one = f32x4::splat(1.0);
        let zero = f32x4::splat(0.0);
        let inf = f32x4::splat(f32::INFINITY);
        let (cx, cy) = (f32x4::splat(cell.x as f32), f32x4::splat(cell.y as f32));
        let (inv_x, inv_y) = (one / dx.abs(), one / dy.abs());
        let (steps_x, steps_y) = (inv_x.is_finite(), inv_y.is_finite());
        let sign = |d: f32x4| d.simd_gt(zero).select(one, -one);
        let step_x = steps_x.select(sign(dx), zero);
        let step_y = steps_y.select(sign(dy), zero);
        // `cell + 1` ahead (and for an axis that never steps), `cell` behind.
        let bound_x = cx + step_x.simd_lt(zero).select(zero, one);
        let bound_y = cy + step_y.simd_lt(zero).select(zero, one);
        let live: [bool; LANES] = std::array::from_fn(|l| l < out.len());
        let walking = mask(live) & dx.is_finite() & dy.is_finite() & (steps_x | steps_y);
        let bits = walking.to_bitmask();
        for (l, o) in out.iter_mut().enumerate() {
            if bits & (1 << l) == 0 {
                *o = RayHit { distance: max_range, hit: None };
            }
        }
        let (ox, oy) = (f32x4::splat(origin.x), f32x4::splat(origin.y));
        Self {
            ox,
            oy,
            inv_x,
            inv_y,
            step_x,
            step_y,
            step_xi: step_x.round_int(),
            step_yi: step_y.round_int(),
            bound_x,
            bound_y,
            // Lanes not walking get +inf.
            t_x: walking.select((bound_x - ox).abs() * inv_x, inf),
            t_y: walking.select((bound_y - oy).abs() * inv_y, inf),
            cell_x: i32x4::splat(cell.x),
            cell_y: i32x4::splat(cell.y),
            walking,
        }
    }

    /// Walks every lane to its end, writing its hit.
    fn walk(&mut self, grid: &Grid, max_range: f32, out: &mut [RayHit]) {
        let max = f32x4::splat(max_range);
        let free = i32x4::splat(Cell::Free as i32);
        while self.walking.any() {
            // Exact corners (rare) go one lane at a time.
            let corners = self.t_x.simd_eq(self.t_y) & self.walking;
            if corners.any() {
                self.corners(corners.to_bitmask(), grid, max_range, out);
                continue;
            }
            // The axis that steps, the parameter at its boundary, and the cell entered.
            let along_x = self.t_x.simd_lt(self.t_y);
            let t = along_x.select(self.t_x, self.t_y);
            let moves_x = along_x & self.walking;
            let moves_y = self.walking & !along_x;
            self.cell_x += self.step_xi & int(moves_x);
            self.cell_y += self.step_yi & int(moves_y);
            let kind = grid.kinds(self.cell_x, self.cell_y);
            let stops = (t.simd_gt(max) | bytemuck::cast::<i32x4, f32x4>(kind.simd_ne(free))) & self.walking;
            if stops.any() {
                let (ts, bits, along_x) = (t.to_array(), stops.to_bitmask(), along_x.to_bitmask());
                let (xs, ys) = (self.cell_x.to_array(), self.cell_y.to_array());
                for l in (0..out.len()).filter(|l| bits & (1 << l) != 0) {
                    out[l] = if ts[l] > max_range {
                        RayHit { distance: max_range, hit: None }
                    } else {
                        let cell = IVec2::new(xs[l], ys[l]);
                        let face = if along_x & (1 << l) != 0 { Face::Vertical } else { Face::Horizontal };
                        RayHit { distance: ts[l], hit: Some(Hit { cell, kind: grid.get(cell), face }) }
                    };
                }
                self.walking &= !stops;
            }
            // Advance the axis that stepped: both computed, one kept.
            self.bound_x += self.step_x & moves_x;
            self.bound_y += self.step_y & moves_y;
            self.t_x = moves_x.select((self.bound_x - self.ox).abs() * self.inv_x, self.t_x);
            self.t_y = moves_y.select((self.bound_y - self.oy).abs() * self.inv_y, self.t_y);
        }
    }

    /// The lanes in `bits` are exactly at a corner: each is stopped if one of the three cells
    /// ahead blocks (the first goal, else the first wall, of the cell across the vertical edge,
    /// the one across the horizontal edge, and the diagonal one), else goes on into the diagonal
    /// cell.
    #[cold]
    fn corners(&mut self, bits: u32, grid: &Grid, max_range: f32, out: &mut [RayHit]) {
        let [mut cx, mut cy] = [self.cell_x.to_array(), self.cell_y.to_array()];
        let [mut bx, mut by] = [self.bound_x.to_array(), self.bound_y.to_array()];
        let [mut tx, mut ty] = [self.t_x.to_array(), self.t_y.to_array()];
        let [sx, sy] = [self.step_xi.to_array(), self.step_yi.to_array()];
        let [ix, iy] = [self.inv_x.to_array(), self.inv_y.to_array()];
        let (ox, oy) = (self.ox.to_array()[0], self.oy.to_array()[0]);
        let mut ended = [false; LANES];
        for l in (0..LANES).filter(|l| bits & (1 << l) != 0) {
            let t = tx[l];
            if t > max_range {
                out[l] = RayHit { distance: max_range, hit: None };
                ended[l] = true;
                continue;
            }
            let (dx, dy) = (sx[l], sy[l]);
            if let Some(hit) = grid.corner_hit(IVec2::new(cx[l], cy[l]), IVec2::new(dx, dy), t) {
                out[l] = hit;
                ended[l] = true;
                continue;
            }
            cx[l] += dx;
            cy[l] += dy;
            bx[l] += dx as f32;
            by[l] += dy as f32;
            tx[l] = (bx[l] - ox).abs() * ix[l];
            ty[l] = (by[l] - oy).abs() * iy[l];
        }
        (self.cell_x, self.cell_y) = (i32x4::new(cx), i32x4::new(cy));
        (self.bound_x, self.bound_y) = (f32x4::new(bx), f32x4::new(by));
        (self.t_x, self.t_y) = (f32x4::new(tx), f32x4::new(ty));
        self.walking &= !mask(ended);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ray::{direction_deg, tests::map_with};

    fn each_alone(map: &CaveMap, origin: Vec2, heading: Vec2, offsets: &[Vec2], max_range: f32) -> Vec<RayHit> {
        offsets.iter().map(|o| cast_ray_dir(map, origin, rotate(heading, *o), max_range)).collect()
    }

    fn fan(map: &CaveMap, origin: Vec2, heading: Vec2, offsets: &[Vec2], first: usize, max_range: f32) -> Vec<RayHit> {
        let mut out = vec![RayHit { distance: -1.0, hit: None }; offsets.len() - first];
        cast_fan(map, origin, heading, &FanOffsets::new(offsets), first, max_range, &mut out);
        out
    }

    /// A 24 x 20 map with scattered walls, a goal, and diagonal wall pairs (corner cases).
    fn scattered() -> CaveMap {
        let walls: Vec<(u32, u32)> = (0..70u32).map(|i| ((i * 7 + 3) % 24, (i * 11 + 5) % 20)).collect();
        let mut m = map_with(24, 20, &walls);
        m.set(10, 10, Cell::Free);
        m.set(12, 12, Cell::Wall);
        m.set(13, 11, Cell::Goal);
        m
    }

    #[test]
    fn every_ray_is_the_one_ray_walks_bit_for_bit() {
        let m = scattered();
        for k in 0..400u32 {
            // Origins on cell centres, edges and corners too: exact corner ties.
            let origin = Vec2::new((k * 37 % 97) as f32 * 0.25, (k * 53 % 79) as f32 * 0.25);
            let heading = direction_deg((k * 5) as f32 - 180.0);
            // 3 to 70 rays: partial lane groups, axis and diagonal directions.
            let n = 3 + (k as usize * 13) % 68;
            let offsets: Vec<Vec2> =
                (0..n).map(|i| direction_deg(-90.0 + i as f32 * (180.0 / (n - 1) as f32))).collect();
            for range in [12.4, 0.3, 100.0] {
                let want = each_alone(&m, origin, heading, &offsets, range);
                assert_eq!(fan(&m, origin, heading, &offsets, 0, range), want, "k {k} range {range}");
                // A later part of the fan, on and off the lane groups.
                for first in [LANES, 1] {
                    if first < n {
                        assert_eq!(
                            fan(&m, origin, heading, &offsets, first, range),
                            want[first..],
                            "k {k} first {first}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn corners_and_bad_input_match() {
        let m = map_with(10, 10, &[(3, 2), (2, 3), (6, 6)]);
        let odd = [
            direction_deg(45.0),
            direction_deg(-135.0),
            Vec2::ZERO,
            Vec2::new(f32::NAN, 1.0),
            Vec2::new(1.0, -1e-45),
            Vec2::new(1e-45, -1e-45),
            Vec2::new(0.0, 1.0),
            Vec2::new(-1.0, 0.0),
            Vec2::new(f32::INFINITY, 0.0),
        ];
        let headings = [Vec2::X, Vec2::Y, direction_deg(-90.0), Vec2::new(f32::NAN, 0.0), Vec2::ZERO];
        for origin in [Vec2::new(1.5, 1.5), Vec2::new(4.5, 4.5), Vec2::new(5.0, 5.0), Vec2::new(3.5, 2.5)] {
            for heading in headings {
                for range in [12.4, f32::INFINITY, 0.0, -1.0, f32::NAN] {
                    let want = each_alone(&m, origin, heading, &odd, range);
                    assert_eq!(fan(&m, origin, heading, &odd, 0, range), want, "{origin} {heading} {range}");
                }
            }
        }
        for origin in [Vec2::new(f32::NAN, 1.0), Vec2::new(-3.0, 2.0), Vec2::new(3.5, 2.5), Vec2::new(1e30, 2.0)] {
            assert_eq!(fan(&m, origin, Vec2::X, &odd, 0, 12.4), each_alone(&m, origin, Vec2::X, &odd, 12.4));
        }
    }
}
