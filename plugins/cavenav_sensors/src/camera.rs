//! The first-person camera: one ray per image column, drawn as a vertical wall slice over a fixed
//! floor/ceiling gradient: the authors' `virtualcamera.py` in cells, with their integer
//! conventions.
//!
//! # The image, exactly
//! Row-major `height x width x RGB`, `u8`. The rays are `f32` ([`crate::ray`]); the values drawn
//! from them follow the authors' Python formulas in `f64`, on the settings read as the decimals
//! the preset wrote ([`decimal`]: `12.4`, not the `f32` `12.3999996`). In the authors' pixels
//! (1 cell = 10 px) the `paper` preset's `12.4` and `86.8` are their `124` and `868`, and its
//! images are theirs for every ray distance (`tests/authors_camera.rs` checks every step); what
//! remains different is the rays themselves (the exact `f32` caster, `f32` directions and
//! cosines) and the row-major layout.
//! - Column `c` looks along `rotate(direction_deg(heading), direction_deg(o_c))` with
//!   `o_c = fan_offset_deg(c, width, fov)` (`-fov/2 + c * (fov / (width - 1))`, column 0
//!   leftmost); see [`crate::ray`] for the caster and its rules.
//! - A ray that hits a wall or the goal has its distance `d` along the ray. A ray that hits
//!   nothing within range still draws a slice, black, at `d = max_range` (the `f64` decimal:
//!   the authors' 124 px), which covers background rows in the outer columns.
//! - Slice: perpendicular distance `p = cos(o_c) * d`, with `cos(o_c)` the `x` of the offset's
//!   unit vector; half height `k = round(wall_scale / p / 2)` rounded half to even (Python's
//!   `round`; `+inf` at `p = 0`), at most `ceil(height / 2)` ([`slice_half_height`]): the
//!   authors' `int(round((868 / perp) / 2) * 2)` rows. Rows `height/2 - k .. height/2 + k`
//!   (integer `height/2`), clipped to the image ([`slice_rows`]).
//! - Slice colour: `s = trunc(255 - 255 * d / max_range)` ([`shade`]: the authors store it into
//!   an integer array, truncating toward zero), grey `[s, s, s]` for a wall (white when close)
//!   and for no hit (`s = 0`), `[s, 0, 0]` for the goal.
//! - Background, floor and ceiling alike ([`background_value`]): with `e` the edge value, `n`
//!   the gradient rows and `r' = min(r, height - 1 - r)` the distance of row `r` from the nearer
//!   edge, `trunc(e * (1 - r' / n))` for `r' < n`, else `0` (the authors' `int(100 * (1 - r' /
//!   28))`).
//!
//! # Steps instead of arithmetic
//! The shade and, per column, the half height fall in steps as `d` grows (every rounding above is
//! monotonic). [`CameraRenderer::new`] finds each step once, in `f64`: the largest `f32` distance
//! that still gets at least that value. Rendering counts the steps at or beyond `d`: comparisons
//! of `f32`s, which a GPU (without `f64`) does bit for bit. The misses' half heights and the
//! background rows are tables too.

use std::ops::Range;

use cavenav_core::{Camera, CameraSettings, CaveMap, Cell, Pose};
use glam::Vec2;

use crate::error::{positive, SensorError};
use crate::fan::{cast_fan, FanOffsets};
use crate::ray::{direction_deg, fan_offset_deg, RayHit};

/// Most pixels along either side of an image.
pub const MAX_CAMERA_SIDE: u32 = 4096;

/// A setting as the decimal the preset wrote, in `f64`: the shortest decimal that reads back as
/// `v` (Rust's `Display`), so `12.4f32` (`12.3999996...`) gives `12.4`.
pub fn decimal(v: f32) -> f64 {
    v.to_string().parse().unwrap_or(f64::from(v))
}

/// The authors' slice brightness for a ray of length `d` (cells):
/// `trunc(255 - 255 * d / max_range)` in `f64`, clamped to `[0, 255]`.
#[inline]
pub fn shade(d: f64, max_range: f64) -> u8 {
    // `as` truncates toward zero and saturates (NaN to 0), like the authors' integer array.
    (255.0 - 255.0 * d / max_range) as u8
}

/// The half height from which a slice covers every row of the image: `ceil(height / 2)`.
#[inline]
pub fn full_half_height(height: u32) -> u32 {
    height - height / 2
}

/// The authors' half slice height, in rows, for perpendicular distance `p` (cells):
/// `round(wall_scale / p / 2)` in `f64`, half to even, at most [`full_half_height`].
#[inline]
pub fn slice_half_height(wall_scale: f64, p: f64, height: u32) -> u32 {
    // Saturating `as`: +inf at `p = 0` becomes `u32::MAX`, then the full height.
    ((wall_scale / p / 2.0).round_ties_even() as u32).min(full_half_height(height))
}

/// The rows a slice of half height `half` covers: `height/2 - half .. height/2 + half`, clipped.
#[inline]
pub fn slice_rows(half: u32, height: u32) -> Range<u32> {
    let centre = height / 2;
    centre.saturating_sub(half)..centre.saturating_add(half).min(height)
}

/// Background grey of row `row` (from the top): `trunc(edge * (1 - r' / rows))` in `f64` with
/// `r'` the row's distance from the nearer edge, 0 from `rows` rows in.
#[inline]
pub fn background_value(row: u32, height: u32, edge: f64, rows: u32) -> u8 {
    let from_edge = row.min(height.saturating_sub(1).saturating_sub(row));
    if from_edge < rows {
        (edge * (1.0 - f64::from(from_edge) / f64::from(rows))) as u8
    } else {
        0
    }
}

/// The step of a value that falls as the distance grows: the largest `f32` in `[0, max]` at which
/// `reaches` holds. `reaches` holds at 0 and, once false, stays false; `guess`, close to the
/// step, keeps the search short (a few evaluations).
fn last_step(guess: f64, max: f32, reaches: impl Fn(f32) -> bool) -> f32 {
    // The bits of non-negative `f32`s are in the order of their values.
    let at = |bits: u32| reaches(f32::from_bits(bits));
    let top = max.to_bits();
    if at(top) {
        return max;
    }
    // Bracket the step from the guess with widening gaps (`lo` reaches, `hi` does not), then
    // bisect. `max` before `min`: a NaN guess becomes 0.
    let guess = (guess as f32).max(0.0).min(max).to_bits();
    let (mut lo, mut hi) = (guess, guess);
    let mut gap = 1u32;
    if at(guess) {
        loop {
            hi = lo.saturating_add(gap).min(top);
            if !at(hi) {
                break;
            }
            lo = hi;
            gap = gap.saturating_mul(2);
        }
    } else {
        loop {
            lo = hi.saturating_sub(gap);
            if lo == 0 || at(lo) {
                break;
            }
            hi = lo;
            gap = gap.saturating_mul(2);
        }
    }
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if at(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    f32::from_bits(lo)
}

/// How many of the falling `steps` are at or beyond `d`: the value at `d`.
#[cfg(test)]
fn steps_reached(steps: &[f32], d: f32) -> u32 {
    steps.partition_point(|&s| d <= s) as u32
}

/// [`steps_reached`], walked from `guess`: a step or two when the guess is close (rendering
/// guesses from the formula the steps were built from, in `f32`). Any guess gives the same
/// count: the steps at or beyond `d` are a prefix.
#[inline]
fn steps_reached_near(steps: &[f32], d: f32, guess: u32) -> u32 {
    // `d` reaches step `i`; a NaN `d` reaches none.
    let reaches = |i: usize| d <= steps[i];
    let mut n = (guess as usize).min(steps.len());
    while n < steps.len() && reaches(n) {
        n += 1;
    }
    while n > 0 && !reaches(n - 1) {
        n -= 1;
    }
    n as u32
}

/// Columns rendered together: their slices are gathered into small stack tables, then the image
/// is written row by row (contiguous bytes, a branch-free select the compiler vectorises).
const COLUMN_BLOCK: usize = 64;

/// A camera ready to render: its settings and tables, computed once (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct CameraRenderer {
    settings: CameraSettings,
    /// The columns' ray offsets from the heading (see [`Self::column_offsets`]).
    fan: FanOffsets,
    background: Vec<u8>,
    shade_steps: Vec<f32>,
    half_steps: Vec<f32>,
    miss_halves: Vec<u32>,
}

impl CameraRenderer {
    /// Checks the settings and builds the tables.
    pub fn new(s: &CameraSettings) -> Result<Self, SensorError> {
        if !(1..=MAX_CAMERA_SIDE).contains(&s.width) {
            return Err(SensorError::invalid("camera.width", s.width, "must be 1..=4096"));
        }
        if !(1..=MAX_CAMERA_SIDE).contains(&s.height) {
            return Err(SensorError::invalid("camera.height", s.height, "must be 1..=4096"));
        }
        if !(s.fov_deg > 0.0 && s.fov_deg < 180.0) {
            return Err(SensorError::invalid("camera.fov_deg", s.fov_deg, "must be in (0, 180)"));
        }
        positive("camera.max_range", s.max_range)?;
        positive("camera.wall_scale", s.wall_scale)?;
        if !(0.0..=255.0).contains(&s.background_edge) {
            return Err(SensorError::invalid("camera.background_edge", s.background_edge, "must be 0..=255"));
        }
        let (range, scale, edge) = (decimal(s.max_range), decimal(s.wall_scale), decimal(s.background_edge));
        let columns: Vec<Vec2> = (0..s.width).map(|c| direction_deg(fan_offset_deg(c, s.width, s.fov_deg))).collect();
        let background = (0..s.height).map(|r| background_value(r, s.height, edge, s.background_rows)).collect();
        let shade_steps = (1..=255u32)
            .map(|k| {
                let guess = range * f64::from(255 - k) / 255.0;
                last_step(guess, s.max_range, |d| u32::from(shade(f64::from(d), range)) >= k)
            })
            .collect();
        let full = full_half_height(s.height);
        let mut half_steps = Vec::with_capacity(columns.len() * full as usize);
        for offset in &columns {
            // Positive: the field of view is under 180 degrees.
            let cos = f64::from(offset.x);
            half_steps.extend((1..=full).map(|k| {
                let guess = scale / (cos * f64::from(2 * k - 1));
                last_step(guess, s.max_range, |d| slice_half_height(scale, cos * f64::from(d), s.height) >= k)
            }));
        }
        let miss_halves = columns.iter().map(|o| slice_half_height(scale, f64::from(o.x) * range, s.height)).collect();
        let fan = FanOffsets::new(&columns);
        Ok(Self { settings: s.clone(), fan, background, shade_steps, half_steps, miss_halves })
    }

    /// The settings this renderer was built from.
    pub fn settings(&self) -> &CameraSettings {
        &self.settings
    }

    /// Unit vector of each column's ray offset from the heading, column 0 leftmost; `x` is the
    /// cosine used for the perpendicular distance.
    pub fn column_offsets(&self) -> &[Vec2] {
        self.fan.offsets()
    }

    /// The background column: the grey value of each row, top to bottom, shared by every column.
    pub fn background_column(&self) -> &[u8] {
        &self.background
    }

    /// The shade's steps: entry `k - 1` is the largest distance whose [`shade`] is at least `k`,
    /// for `k` in `1..=255` (never beyond the max range). The shade at `d` is the number of
    /// entries `>= d`.
    pub fn shade_steps(&self) -> &[f32] {
        &self.shade_steps
    }

    /// The half heights' steps, column after column, [`full_half_height`] entries each: entry
    /// `k - 1` of column `c` is the largest distance at which column `c`'s slice has a half
    /// height of at least `k` (never beyond the max range).
    pub fn half_steps(&self) -> &[f32] {
        &self.half_steps
    }

    /// The half height of each column's slice when its ray hits nothing (`d = max_range`).
    pub fn miss_halves(&self) -> &[u32] {
        &self.miss_halves
    }

    /// Renders the view from `pose` into `out`, reusing its pixel buffer.
    pub fn render(&self, map: &CaveMap, pose: &Pose, out: &mut Camera) {
        let s = &self.settings;
        out.width = s.width;
        out.height = s.height;
        let stride = s.width as usize * 3;
        out.pixels.resize(stride * s.height as usize, 0);
        let heading = direction_deg(pose.heading_deg);
        // Row `r` lies in a slice of half height `k` (rows `h/2 - k .. h/2 + k`, clipped) iff
        // `|2 r + 1 - 2 (h/2)| < 2 k`: one comparison per byte against a per-row key. Per byte of
        // a block's row span: `2 k` and the slice colour.
        let centre2 = 2 * (s.height / 2) as i32;
        // With an even height, keys and background are symmetric (row `r` and `height - 1 - r`):
        // the bottom half is the top half mirrored, written with it.
        let mirrored = s.height.is_multiple_of(2);
        let computed_rows = if mirrored { s.height as usize / 2 } else { s.height as usize };
        let mut limit = [0u16; COLUMN_BLOCK * 3];
        let mut colour = [0u8; COLUMN_BLOCK * 3];
        // Up to 127 rows, every key and limit fits a byte, and a vector compares 16 at a time.
        let bytes = s.height <= 127;
        let mut limit8 = [0u8; COLUMN_BLOCK * 3];
        let mut hits = [RayHit { distance: 0.0, hit: None }; COLUMN_BLOCK];
        for (block, offsets) in self.column_offsets().chunks(COLUMN_BLOCK).enumerate() {
            let span = offsets.len() * 3;
            let hits = &mut hits[..offsets.len()];
            cast_fan(map, pose.position, heading, &self.fan, block * COLUMN_BLOCK, s.max_range, hits);
            for (c, ray) in hits.iter().enumerate() {
                let column = block * COLUMN_BLOCK + c;
                let (half, rgb) = self.column_slice(ray, column);
                // Half heights are at most 2048 rows: twice that fits `u16`.
                limit[c * 3..c * 3 + 3].fill(2 * half as u16);
                colour[c * 3..c * 3 + 3].copy_from_slice(&rgb);
            }
            let (limit, colour) = (&limit[..span], &colour[..span]);
            if bytes {
                for (l8, l) in limit8.iter_mut().zip(limit) {
                    *l8 = *l as u8;
                }
            }
            let first = block * COLUMN_BLOCK * 3;
            let (top, bottom) = out.pixels.split_at_mut(computed_rows * stride);
            // The mirror row of each computed row, bottom up (none with an odd height).
            let mut mirror = bottom.chunks_exact_mut(stride).rev().filter(|_| mirrored);
            for (r, row) in top.chunks_exact_mut(stride).enumerate() {
                let key = (2 * r as i32 + 1 - centre2).unsigned_abs() as u16;
                let bg = self.background[r];
                let row = &mut row[first..first + span];
                match mirror.next() {
                    Some(below) if bytes => {
                        fill_spans(row, &mut below[first..first + span], key as u8, &limit8[..span], colour, bg)
                    }
                    Some(below) => fill_spans(row, &mut below[first..first + span], key, limit, colour, bg),
                    None if bytes => fill_span(row, key as u8, &limit8[..span], colour, bg),
                    None => fill_span(row, key, limit, colour, bg),
                }
            }
        }
    }

    /// The half height and colour of column `column`'s slice from its ray (black, at the max
    /// range, where the ray hits nothing).
    #[inline]
    fn column_slice(&self, ray: &RayHit, column: usize) -> (u32, [u8; 3]) {
        let Some(hit) = ray.hit else { return (self.miss_halves[column], [0; 3]) };
        let s = &self.settings;
        let full = full_half_height(s.height) as usize;
        let d = ray.distance;
        // The guesses: the slice's half height and shade in `f32` (saturating casts).
        let half_guess = (0.5 * s.wall_scale / (self.column_offsets()[column].x * d) + 0.5) as u32;
        let half = steps_reached_near(&self.half_steps[column * full..(column + 1) * full], d, half_guess);
        let shade_guess = (255.0 - 255.0 * d / s.max_range) as u32;
        // At most 255 steps.
        let v = steps_reached_near(&self.shade_steps, d, shade_guess) as u8;
        let rgb = if hit.kind == Cell::Goal { [v, 0, 0] } else { [v, v, v] };
        (half, rgb)
    }
}

/// One row's bytes of a block of columns: the slice's colour where the row's key is under the
/// column's limit, else the background (branch-free, vectorised by the compiler).
#[inline]
fn fill_span<T: Copy + PartialOrd>(row: &mut [u8], key: T, limit: &[T], colour: &[u8], bg: u8) {
    for ((px, l), c) in row.iter_mut().zip(limit).zip(colour) {
        *px = if key < *l { *c } else { bg };
    }
}

/// [`fill_span`] into a row and its mirror row at once.
#[inline]
fn fill_spans<T: Copy + PartialOrd>(row: &mut [u8], mirror: &mut [u8], key: T, limit: &[T], colour: &[u8], bg: u8) {
    for (((px, below), l), c) in row.iter_mut().zip(mirror.iter_mut()).zip(limit).zip(colour) {
        let v = if key < *l { *c } else { bg };
        *px = v;
        *below = v;
    }
}

/// Renders one frame from `pose` into `out` (see [`CameraRenderer::render`]). Builds the tables
/// on every call: for repeated frames keep a [`CameraRenderer`].
pub fn render_camera(map: &CaveMap, pose: &Pose, s: &CameraSettings, out: &mut Camera) -> Result<(), SensorError> {
    CameraRenderer::new(s)?.render(map, pose, out);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ray::{cast_ray, cast_ray_dir, rotate, tests::map_with};

    fn paper() -> CameraSettings {
        CameraSettings::default()
    }

    fn render_with(s: &CameraSettings, map: &CaveMap, x: f32, y: f32, heading: f32) -> Camera {
        let mut out = Camera::default();
        let pose = Pose { position: Vec2::new(x, y), heading_deg: heading };
        render_camera(map, &pose, s, &mut out).unwrap();
        out
    }

    fn render(map: &CaveMap, x: f32, y: f32, heading: f32) -> Camera {
        render_with(&paper(), map, x, y, heading)
    }

    /// A 40 x 40 map whose only wall is the column `x`.
    fn wall_column(x: u32) -> CaveMap {
        let mut m = map_with(40, 40, &[]);
        for y in 0..40 {
            m.set(x, y, Cell::Wall);
        }
        m
    }

    #[test]
    fn slice_heights_round_half_to_even() {
        // One column straight ahead (cos 0 = 1), a wall 1 cell away: wall_scale / p is exactly
        // 21, half of it 10.5 rounds to 10 (not 11), so 20 rows; 23 gives 11.5 -> 12, 24 rows.
        for (scale, rows) in [(21.0, 22..42), (23.0, 20..44), (86.8, 0..64)] {
            let s = CameraSettings { width: 1, wall_scale: scale, ..paper() };
            let img = render_with(&s, &wall_column(25), 24.0, 20.5, 0.0);
            for r in 0..64 {
                assert_eq!(img.pixel(0, r)[0] == shade(1.0, 12.4), rows.contains(&r), "scale {scale}, row {r}");
            }
        }
        assert_eq!(slice_half_height(21.0, 1.0, 64), 10);
        assert_eq!(slice_half_height(23.0, 1.0, 64), 12);
        assert_eq!(slice_half_height(5.0, 1.0, 64), 2);
        assert_eq!(slice_half_height(86.8, 4.5, 64), 10);
        assert_eq!(slice_half_height(86.8, 0.0, 64), 32);
        assert_eq!(slice_half_height(86.8, 0.0, 7), 4);
    }

    #[test]
    fn goal_is_red() {
        // The goal cell (24, 20) right ahead, walls behind it.
        let mut m = wall_column(25);
        m.set_goal(glam::UVec2::new(24, 20));
        let img = render(&m, 20.5, 20.5, 0.0);
        let d = cast_ray(&m, Vec2::new(20.5, 20.5), 0.0, 12.4).distance;
        assert_eq!(d, 3.5);
        let red = (0..64).filter(|&c| img.pixel(c, 32)[1] == 0 && img.pixel(c, 32)[0] > 0).count();
        assert!(red >= 2, "the goal fills some middle columns");
        for c in [31u32, 32] {
            let offset = direction_deg(fan_offset_deg(c, 64, 120.0));
            let d = cast_ray_dir(&m, Vec2::new(20.5, 20.5), offset, 12.4).distance;
            assert_eq!(img.pixel(c, 32), [shade(f64::from(d), 12.4), 0, 0]);
        }
        // Grey wall at the edges.
        let [r, g, b] = img.pixel(0, 32);
        assert!(r > 0 && r == g && g == b);
    }

    #[test]
    fn touching_a_wall_fills_the_column_white() {
        // On the face x = 25, looking east: d = 1e-6 in the middle columns, 255 * (1 - 8e-8)
        // truncates to 254.
        let img = render(&wall_column(25), 25.0 - 1e-6, 20.5, 0.0);
        for r in 0..64 {
            assert_eq!(img.pixel(31, r), [254; 3], "row {r}");
        }
        assert_eq!(shade(0.0, 12.4), 255);
        assert_eq!(shade(12.4, 12.4), 0);
        assert_eq!(shade(13.0, 12.4), 0);
        assert_eq!(shade(f64::NAN, 12.4), 0);
        assert_eq!(slice_rows(10, 64), 22..42);
        assert_eq!(slice_rows(32, 64), 0..64);
        assert_eq!(slice_rows(3, 7), 0..6);
        assert_eq!(slice_rows(4, 7), 0..7);
        assert_eq!(background_value(0, 1, 100.0, 28), 100);
        assert_eq!(decimal(12.4), 12.4);
        assert_eq!(decimal(86.8), 86.8);
    }

    #[test]
    fn any_guess_walks_to_the_same_count() {
        let r = CameraRenderer::new(&paper()).unwrap();
        let steps = r.shade_steps();
        let ds = [0.0, 1e-9, 0.5, 3.3, 6.2, 12.3, 12.4, 13.0, f32::INFINITY, f32::NAN];
        let near_steps = steps.iter().flat_map(|&s| [s.next_down(), s, s.next_up()]);
        for d in ds.into_iter().chain(near_steps) {
            let want = steps_reached(steps, d);
            for guess in [0, 1, want.saturating_sub(1), want, want + 1, 254, 255, 256, u32::MAX] {
                assert_eq!(steps_reached_near(steps, d, guess), want, "d {d}, guess {guess}");
            }
        }
    }

    #[test]
    fn steps_are_where_the_formulas_step() {
        // Each step is the last f32 distance with at least its value: the formula holds there
        // and fails one ulp further. The formulas fall with `d`, so the counts equal them at
        // every distance.
        let shapes = [
            paper(),
            CameraSettings { width: 33, height: 21, fov_deg: 90.0, max_range: 25.0, wall_scale: 40.0, ..paper() },
            CameraSettings { width: 7, height: 5, max_range: 0.3, wall_scale: 0.01, ..paper() },
            CameraSettings { width: 3, height: 400, fov_deg: 179.0, max_range: 3.3, wall_scale: 1e4, ..paper() },
        ];
        for s in &shapes {
            let r = CameraRenderer::new(s).unwrap();
            let (range, scale) = (decimal(s.max_range), decimal(s.wall_scale));
            let check = |steps: &[f32], value: &dyn Fn(f32) -> u32| {
                for (i, &step) in steps.iter().enumerate() {
                    let k = i as u32 + 1;
                    assert!((0.0..=s.max_range).contains(&step), "{s:?}: step {k} at {step}");
                    assert!(value(step) >= k, "{s:?}: step {k} at {step}");
                    assert!(step == s.max_range || value(step.next_up()) < k, "{s:?}: step {k} at {step}");
                    assert_eq!(steps_reached(steps, step), value(step).min(steps.len() as u32));
                }
            };
            check(r.shade_steps(), &|d| u32::from(shade(f64::from(d), range)));
            let full = full_half_height(s.height) as usize;
            for (c, offset) in r.column_offsets().iter().enumerate() {
                let cos = f64::from(offset.x);
                check(&r.half_steps()[c * full..(c + 1) * full], &|d| {
                    slice_half_height(scale, cos * f64::from(d), s.height)
                });
                assert_eq!(r.miss_halves()[c], slice_half_height(scale, cos * range, s.height));
            }
        }
    }

    #[test]
    fn steps_are_found_from_any_guess() {
        let step = 3.0f32.next_up();
        for guess in [0.0, 3.0, 3.1, 1e-30, 12.4, f64::NAN, -5.0, 1e9] {
            assert_eq!(last_step(guess, 12.4, |d| d <= step), step, "guess {guess}");
        }
        assert_eq!(last_step(5.0, 12.4, |d| d == 0.0), 0.0);
        assert_eq!(last_step(5.0, 12.4, |d| d <= 1e-40), 1e-40);
        assert_eq!(last_step(5.0, 12.4, |_| true), 12.4);
    }

    #[test]
    fn reuses_the_pixel_buffer_and_is_deterministic() {
        let m = wall_column(25);
        let renderer = CameraRenderer::new(&paper()).unwrap();
        let pose = Pose { position: Vec2::new(21.3, 19.7), heading_deg: 17.0 };
        let mut out = Camera::default();
        renderer.render(&m, &pose, &mut out);
        let first = out.clone();
        let ptr = out.pixels.as_ptr();
        renderer.render(&m, &pose, &mut out);
        assert_eq!(out.pixels.as_ptr(), ptr);
        assert_eq!(out, first);
    }

    /// The image the module doc describes, drawn the obvious way from the formulas: background
    /// everywhere, then each column's slice over it.
    fn reference(map: &CaveMap, pose: &Pose, s: &CameraSettings) -> Vec<u8> {
        let (w, h) = (s.width as usize, s.height as usize);
        let (range, scale) = (decimal(s.max_range), decimal(s.wall_scale));
        let mut px = vec![0u8; w * h * 3];
        for r in 0..h {
            let bg = background_value(r as u32, s.height, decimal(s.background_edge), s.background_rows);
            px[r * w * 3..(r + 1) * w * 3].fill(bg);
        }
        let heading = direction_deg(pose.heading_deg);
        for c in 0..w {
            let offset = direction_deg(fan_offset_deg(c as u32, s.width, s.fov_deg));
            let ray = cast_ray_dir(map, pose.position, rotate(heading, offset), s.max_range);
            let d = if ray.hit.is_some() { f64::from(ray.distance) } else { range };
            let half = slice_half_height(scale, f64::from(offset.x) * d, s.height);
            let v = shade(d, range);
            let rgb = if ray.kind() == Some(Cell::Goal) { [v, 0, 0] } else { [v, v, v] };
            for r in slice_rows(half, s.height) {
                let i = (r as usize * w + c) * 3;
                px[i..i + 3].copy_from_slice(&rgb);
            }
        }
        px
    }

    #[test]
    fn matches_the_reference_drawing_for_any_image_shape() {
        // A cluttered map with a goal; odd heights, widths over one column block, one column.
        let walls: Vec<(u32, u32)> = (0..60u32).map(|i| ((i * 7 + 3) % 20, (i * 11 + 5) % 20)).collect();
        let mut m = map_with(20, 20, &walls);
        m.set_goal(glam::UVec2::new(10, 10));
        let shapes = [
            paper(),
            CameraSettings { width: 150, height: 33, ..paper() },
            CameraSettings { width: 65, height: 7, background_rows: 5, ..paper() },
            CameraSettings { width: 1, height: 2, ..paper() },
            CameraSettings { width: 64, height: 64, background_rows: 40, fov_deg: 90.0, ..paper() },
            CameraSettings {
                width: 9,
                height: 64,
                max_range: 30.0,
                wall_scale: 21.0,
                background_edge: 77.7,
                ..paper()
            },
        ];
        for s in &shapes {
            let renderer = CameraRenderer::new(s).unwrap();
            let mut out = Camera::default();
            for k in 0..40u32 {
                let position = Vec2::new(0.3 + (k as f32 * 1.37) % 19.4, 0.6 + (k as f32 * 2.71) % 19.0);
                let pose = Pose { position, heading_deg: k as f32 * 37.0 };
                renderer.render(&m, &pose, &mut out);
                assert_eq!((out.width, out.height), (s.width, s.height));
                assert!(out.pixels == reference(&m, &pose, s), "{}x{} pose {pose:?}", s.width, s.height);
            }
        }
    }

    #[test]
    fn impossible_settings_are_named() {
        let bad = [
            (CameraSettings { width: 0, ..paper() }, "camera.width"),
            (CameraSettings { height: 5000, ..paper() }, "camera.height"),
            (CameraSettings { fov_deg: 180.0, ..paper() }, "camera.fov_deg"),
            (CameraSettings { max_range: 0.0, ..paper() }, "camera.max_range"),
            (CameraSettings { wall_scale: f32::INFINITY, ..paper() }, "camera.wall_scale"),
            (CameraSettings { background_edge: 300.0, ..paper() }, "camera.background_edge"),
        ];
        for (s, key) in bad {
            let err = render_camera(&map_with(4, 4, &[]), &Pose::default(), &s, &mut Camera::default()).unwrap_err();
            assert!(err.to_string().contains(key), "{err}");
        }
        // One column looks straight ahead.
        let one = CameraRenderer::new(&CameraSettings { width: 1, ..paper() }).unwrap();
        assert_eq!(one.column_offsets(), &[Vec2::new(1.0, 0.0)]);
    }
}
