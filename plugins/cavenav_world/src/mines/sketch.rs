//! The drawing board of the mine generators: a grid of rock in which shapes (segments, boxes,
//! disks) are carved, each cell remembering the shape that carved it, so that a new drift can
//! ask whether its way is clear of every drift but the one it leaves from.
//!
//! Geometry is in cells (the centre of cell `(x, y)` is `(x + 0.5, y + 0.5)`), y down, angles in
//! degrees. Trigonometry goes through `libm`, which computes the same bits on every platform.

use glam::Vec2;
use rand_chacha::ChaCha8Rng;

use crate::rng::{below, unit};

/// A box of cells, `[x0, x1) x [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Area {
    pub x0: i32,
    pub y0: i32,
    pub x1: i32,
    pub y1: i32,
}

impl Area {
    /// A `w x h` map less a border of `border` cells.
    pub fn inside(w: u32, h: u32, border: i32) -> Self {
        Self { x0: border, y0: border, x1: w as i32 - border, y1: h as i32 - border }
    }

    /// This box less `by` cells on every side.
    pub fn shrink(self, by: i32) -> Self {
        Self { x0: self.x0 + by, y0: self.y0 + by, x1: self.x1 - by, y1: self.y1 - by }
    }

    pub fn width(self) -> i32 {
        self.x1 - self.x0
    }

    pub fn height(self) -> i32 {
        self.y1 - self.y0
    }

    pub fn centre(self) -> Vec2 {
        Vec2::new(self.x0 as f32 + self.x1 as f32, self.y0 as f32 + self.y1 as f32) / 2.0
    }

    /// Whether cell `(x, y)` lies in the box.
    pub fn has(self, x: i32, y: i32) -> bool {
        x >= self.x0 && y >= self.y0 && x < self.x1 && y < self.y1
    }

    /// Whether the disk of `r` round `p` lies in the box.
    pub fn holds(self, p: Vec2, r: f32) -> bool {
        p.x - r >= self.x0 as f32 && p.y - r >= self.y0 as f32 && p.x + r <= self.x1 as f32 && p.y + r <= self.y1 as f32
    }

    /// A point drawn uniformly in the box less `margin` on every side (`None` if nothing is left).
    pub fn point(self, rng: &mut ChaCha8Rng, margin: f32) -> Option<Vec2> {
        let (w, h) = (self.width() as f32 - 2.0 * margin, self.height() as f32 - 2.0 * margin);
        (w > 0.0 && h > 0.0)
            .then(|| Vec2::new(self.x0 as f32 + margin + unit(rng) * w, self.y0 as f32 + margin + unit(rng) * h))
    }
}

/// Rock, and the shapes carved in it.
#[derive(Clone)]
pub(crate) struct Sketch {
    pub w: usize,
    pub h: usize,
    /// Per cell, row-major: 0 for rock, else the id of the shape that carved it first.
    owner: Vec<u32>,
    last_id: u32,
}

impl Sketch {
    /// A `w x h` grid of rock.
    pub fn new(w: u32, h: u32) -> Self {
        Self { w: w as usize, h: h as usize, owner: vec![0; w as usize * h as usize], last_id: 0 }
    }

    /// A fresh shape id.
    pub fn id(&mut self) -> u32 {
        self.last_id += 1;
        self.last_id
    }

    /// The id the next [`Sketch::id`] returns: shapes carved from here on have ids at least this.
    pub fn next_id(&self) -> u32 {
        self.last_id + 1
    }

    /// Whether cell `(x, y)` is rock (cells outside the grid are).
    #[cfg(test)]
    pub fn rock(&self, x: i32, y: i32) -> bool {
        self.owner_of(x, y) == 0
    }

    fn owner_of(&self, x: i32, y: i32) -> u32 {
        if x < 0 || y < 0 || x >= self.w as i32 || y >= self.h as i32 {
            return 0;
        }
        self.owner[y as usize * self.w + x as usize]
    }

    /// The cells of the whole grid that are rock, row-major; the border always is.
    pub fn walls(&self) -> Vec<bool> {
        (0..self.owner.len())
            .map(|i| {
                let (x, y) = (i % self.w, i / self.w);
                self.owner[i] == 0 || x == 0 || y == 0 || x + 1 == self.w || y + 1 == self.h
            })
            .collect()
    }

    /// Carves cell `(x, y)` for shape `id` (inside the border only; a carved cell keeps its
    /// first owner).
    pub fn carve(&mut self, x: i32, y: i32, id: u32) {
        if x < 1 || y < 1 || x + 1 >= self.w as i32 || y + 1 >= self.h as i32 {
            return;
        }
        let cell = &mut self.owner[y as usize * self.w + x as usize];
        if *cell == 0 {
            *cell = id;
        }
    }

    /// Turns cell `(x, y)` back into rock.
    pub fn fill(&mut self, x: i32, y: i32) {
        if x >= 0 && y >= 0 && x < self.w as i32 && y < self.h as i32 {
            self.owner[y as usize * self.w + x as usize] = 0;
        }
    }

    /// Carves every cell of `area`.
    pub fn carve_box(&mut self, area: Area, id: u32) {
        for y in area.y0..area.y1 {
            for x in area.x0..area.x1 {
                self.carve(x, y, id);
            }
        }
    }

    /// Fills every cell of `area` with rock.
    pub fn fill_box(&mut self, area: Area) {
        for y in area.y0..area.y1 {
            for x in area.x0..area.x1 {
                self.fill(x, y);
            }
        }
    }

    /// Carves every cell whose centre lies within `half` of the segment `a..b` (a drift of width
    /// `2 half` with round ends).
    pub fn carve_segment(&mut self, a: Vec2, b: Vec2, half: f32, id: u32) {
        for (x, y) in band(a, b, half) {
            self.carve(x, y, id);
        }
    }

    /// Carves every cell whose centre lies inside the ellipse round `c` with half-axes `r`.
    pub fn carve_ellipse(&mut self, c: Vec2, r: Vec2, id: u32) {
        let (lo, hi) = ((c - r).floor().as_ivec2(), (c + r).ceil().as_ivec2());
        for y in lo.y..=hi.y {
            for x in lo.x..=hi.x {
                let d = (centre(x, y) - c) / r;
                if d.length_squared() <= 1.0 {
                    self.carve(x, y, id);
                }
            }
        }
    }

    /// Whether a drift of half-width `half` plus `rock` cells of rock round it can run from `a`
    /// to `b`: every cell within `half + rock` of the segment lies in `area` and is rock or
    /// carved by a shape that `joins` accepts (the drifts it may meet).
    pub fn clear(&self, a: Vec2, b: Vec2, half: f32, rock: f32, area: Area, joins: impl Fn(u32) -> bool) -> bool {
        band(a, b, half + rock).all(|(x, y)| {
            let owner = self.owner_of(x, y);
            area.has(x, y) && (owner == 0 || joins(owner))
        })
    }
}

/// The centre of cell `(x, y)`.
pub(crate) fn centre(x: i32, y: i32) -> Vec2 {
    Vec2::new(x as f32 + 0.5, y as f32 + 0.5)
}

/// The cells whose centres lie within `half` of the segment `a..b`.
fn band(a: Vec2, b: Vec2, half: f32) -> impl Iterator<Item = (i32, i32)> {
    let lo = (a.min(b) - Vec2::splat(half)).floor().as_ivec2();
    let hi = (a.max(b) + Vec2::splat(half)).ceil().as_ivec2();
    (lo.y..=hi.y)
        .flat_map(move |y| (lo.x..=hi.x).map(move |x| (x, y)))
        .filter(move |&(x, y)| distance_to_segment(centre(x, y), a, b) <= half)
}

/// Distance from `p` to the segment `a..b`.
pub(crate) fn distance_to_segment(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 { ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
    p.distance(a + ab * t)
}

/// The unit vector at `deg` degrees (0 along +x, 90 along +y, which is down).
pub(crate) fn dir(deg: f32) -> Vec2 {
    let (s, c) = libm::sincosf(deg.to_radians());
    Vec2::new(c, s)
}

/// The angle of `v` in degrees, in (-180, 180].
pub(crate) fn angle_of(v: Vec2) -> f32 {
    libm::atan2f(v.y, v.x).to_degrees()
}

/// The angle between two directions, in [0, 180] degrees.
pub(crate) fn angle_between(a: Vec2, b: Vec2) -> f32 {
    let d = (angle_of(b) - angle_of(a)).abs() % 360.0;
    if d > 180.0 {
        360.0 - d
    } else {
        d
    }
}

/// The start heading along `v`: its angle rounded to the agent's 5-degree turns, so that the
/// agent can turn to face any axis exactly; in (-180, 180].
pub(crate) fn heading_along(v: Vec2) -> f32 {
    let h = (angle_of(v) / 5.0).round() * 5.0;
    if h <= -180.0 {
        h + 360.0
    } else {
        h
    }
}

/// A number drawn uniformly in `[lo, hi)`.
pub(crate) fn uniform(rng: &mut ChaCha8Rng, lo: f32, hi: f32) -> f32 {
    lo + unit(rng) * (hi - lo)
}

/// An integer drawn uniformly in `lo..=hi` (`lo` when `hi < lo`).
pub(crate) fn between(rng: &mut ChaCha8Rng, lo: u32, hi: u32) -> u32 {
    if hi <= lo {
        lo
    } else {
        lo + below(rng, hi - lo + 1)
    }
}

/// The point of a cell centre nearest `p`.
pub(crate) fn snap(p: Vec2) -> Vec2 {
    p.floor() + Vec2::splat(0.5)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_segment_carves_a_band_of_its_width() {
        // A horizontal drift on the cell centres of row 10, half-width 2.5: rows 8..=12, 5 wide.
        let mut sketch = Sketch::new(40, 20);
        let id = sketch.id();
        sketch.carve_segment(Vec2::new(10.5, 10.5), Vec2::new(30.5, 10.5), 2.5, id);
        let open: Vec<i32> = (0..20).filter(|&y| !sketch.rock(20, y)).collect();
        assert_eq!(open, vec![8, 9, 10, 11, 12]);
        // Round ends: beyond x = 30.5 the band narrows.
        assert!(!sketch.rock(32, 10) && sketch.rock(32, 8));
    }

    #[test]
    fn clear_ignores_only_the_drifts_it_may_join() {
        let mut sketch = Sketch::new(60, 30);
        let area = Area::inside(60, 30, 1);
        let first = sketch.id();
        sketch.carve_segment(Vec2::new(5.5, 10.5), Vec2::new(50.5, 10.5), 2.0, first);
        // A branch down from the drift: clear when it may join the drift, not otherwise.
        let (a, b) = (Vec2::new(20.5, 10.5), Vec2::new(20.5, 25.0));
        assert!(sketch.clear(a, b, 2.0, 1.0, area, |id| id == first));
        assert!(!sketch.clear(a, b, 2.0, 1.0, area, |_| false));
        // Out of the area is never clear.
        assert!(!sketch.clear(a, Vec2::new(20.5, 29.0), 2.0, 1.0, area, |id| id == first));
        // The border is never carved.
        let all = sketch.id();
        sketch.carve_box(Area::inside(60, 30, 0), all);
        assert!(sketch.rock(0, 5) && sketch.rock(59, 5) && !sketch.rock(1, 5));
    }

    #[test]
    fn angles_and_headings() {
        assert!((dir(90.0) - Vec2::Y).length() < 1e-6);
        assert!((angle_between(dir(10.0), dir(160.0)) - 150.0).abs() < 1e-3);
        assert!((angle_between(dir(170.0), dir(-170.0)) - 20.0).abs() < 1e-3);
        assert_eq!(heading_along(dir(-92.0)), -90.0);
        assert_eq!(heading_along(Vec2::NEG_X), 180.0);
        assert_eq!(heading_along(dir(-178.0)), 180.0);
    }
}
