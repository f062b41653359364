//! The first-person camera: one ray per image column, drawn as a vertical wall slice over a fixed
//! floor/ceiling gradient (the authors' pygame ray caster, in cells).
//!
//! # The image, exactly
//! Row-major `height x width x RGB`, `u8`. All arithmetic is `f32`; every value becomes a byte
//! through [`to_u8`]: `floor(v + 0.5)` clamped to `[0, 255]` (round half up; not the GPU's
//! round-half-to-even).
//! - Column `c` looks along `rotate(direction_deg(heading), direction_deg(o_c))` with
//!   `o_c = fan_offset_deg(c, width, fov)` (`-fov/2 + c * (fov / (width - 1))`, column 0
//!   leftmost); see [`crate::ray`] for the caster and its rules.
//! - A column whose ray hits a wall or the goal at distance `d` (along the ray, capped at the
//!   max range) gets a slice: perpendicular distance `p = cos(o_c) * d` with `cos(o_c)` the `x`
//!   of the offset's unit vector; slice height `h = wall_scale / p` rows (`+inf` at `p = 0`);
//!   half height `k = min(floor(h / 2 + 0.5), height)` ([`slice_half_height`]), so the slice is
//!   `2 k` rows: `height/2 - k .. height/2 + k` (integer `height/2`), clipped to the image
//!   ([`slice_rows`]).
//! - Slice colour: `s = to_u8(255 * (1 - d / max_range))` ([`shade`]), grey `[s, s, s]` for a
//!   wall (white when close), `[s, 0, 0]` for the goal.
//! - A column whose ray hits nothing within range draws no slice: its shade would be
//!   `255 * (1 - 1) = 0`, and the background shows instead.
//! - Background, floor and ceiling alike ([`background_value`]): with `e` the edge value, `n`
//!   the gradient rows and `r' = min(r, height - 1 - r)` the distance of row `r` from the nearer
//!   edge, `to_u8(e * (1 - r' / n))` for `r' < n`, else `0`.

use std::ops::Range;

use cavenav_core::{Camera, CameraSettings, CaveMap, Cell, Pose};
use glam::Vec2;

use crate::error::{positive, SensorError};
use crate::ray::{cast_ray_dir, direction_deg, fan_offset_deg, rotate};

/// Most pixels along either side of an image.
pub const MAX_CAMERA_SIDE: u32 = 4096;

/// The byte for a channel value: `floor(v + 0.5)` clamped to `[0, 255]` (NaN gives 0).
#[inline]
pub fn to_u8(v: f32) -> u8 {
    // `as` truncates towards zero and saturates (NaN to 0): for `v + 0.5 >= 0` that is the
    // floor, below it the clamp. No `floor` call (a libm call on baseline x86-64).
    (v + 0.5) as u8
}

/// Brightness of a slice at distance `d` along the ray: `to_u8(255 * (1 - d / max_range))`.
#[inline]
pub fn shade(d: f32, max_range: f32) -> u8 {
    to_u8(255.0 * (1.0 - d / max_range))
}

/// Half the slice height, in rows, for perpendicular distance `p`:
/// `min(floor(wall_scale / p / 2 + 0.5), height)`, so the slice is `2 * round(h / 2)` rows.
#[inline]
pub fn slice_half_height(wall_scale: f32, p: f32, height: u32) -> u32 {
    let rows = wall_scale / p;
    // Truncating, saturating `as` (see `to_u8`): +inf at `p = 0` becomes `u32::MAX`, then `height`.
    ((0.5 * rows + 0.5) as u32).min(height)
}

/// The rows a slice of half height `half` covers: `height/2 - half .. height/2 + half`, clipped.
#[inline]
pub fn slice_rows(half: u32, height: u32) -> Range<u32> {
    let centre = height / 2;
    centre.saturating_sub(half)..centre.saturating_add(half).min(height)
}

/// Background grey of row `row` (from the top): `edge` at the top and bottom rows, falling
/// linearly to 0 over `rows` rows, 0 in the middle band.
#[inline]
pub fn background_value(row: u32, height: u32, edge: f32, rows: u32) -> u8 {
    let from_edge = row.min(height.saturating_sub(1).saturating_sub(row));
    if from_edge < rows {
        to_u8(edge * (1.0 - from_edge as f32 / rows as f32))
    } else {
        0
    }
}

/// Columns rendered together: their slices are gathered into small stack tables, then the image
/// is written row by row (contiguous bytes, a branch-free select the compiler vectorises).
const COLUMN_BLOCK: usize = 64;

/// A camera ready to render: its settings, each column's offset unit vector and the background
/// column (the grey value of each row), computed once.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraRenderer {
    settings: CameraSettings,
    columns: Vec<Vec2>,
    background: Vec<u8>,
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
        let columns = (0..s.width).map(|c| direction_deg(fan_offset_deg(c, s.width, s.fov_deg))).collect();
        let background =
            (0..s.height).map(|r| background_value(r, s.height, s.background_edge, s.background_rows)).collect();
        Ok(Self { settings: s.clone(), columns, background })
    }

    /// The settings this renderer was built from.
    pub fn settings(&self) -> &CameraSettings {
        &self.settings
    }

    /// Unit vector of each column's ray offset from the heading, column 0 leftmost; `x` is the
    /// cosine used for the perpendicular distance.
    pub fn column_offsets(&self) -> &[Vec2] {
        &self.columns
    }

    /// The background column: the grey value of each row, top to bottom, shared by every column.
    pub fn background_column(&self) -> &[u8] {
        &self.background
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
        // a block's row span: `2 k` (0 where the ray hits nothing) and the slice colour.
        let centre2 = 2 * (s.height / 2) as i32;
        // With an even height, keys and background are symmetric (row `r` and `height - 1 - r`):
        // the bottom half is a mirror copy of the top half.
        let mirrored = s.height.is_multiple_of(2);
        let computed_rows = if mirrored { s.height as usize / 2 } else { s.height as usize };
        let mut limit = [0u16; COLUMN_BLOCK * 3];
        let mut colour = [0u8; COLUMN_BLOCK * 3];
        for (block, offsets) in self.columns.chunks(COLUMN_BLOCK).enumerate() {
            let span = offsets.len() * 3;
            for (c, offset) in offsets.iter().enumerate() {
                let (half, rgb) = self.column_slice(map, pose.position, rotate(heading, *offset), offset.x);
                // Half heights are at most 4096 rows: twice that fits `u16`.
                limit[c * 3..c * 3 + 3].fill(2 * half as u16);
                colour[c * 3..c * 3 + 3].copy_from_slice(&rgb);
            }
            let (limit, colour) = (&limit[..span], &colour[..span]);
            let first = block * COLUMN_BLOCK * 3;
            for (r, row) in out.pixels.chunks_exact_mut(stride).take(computed_rows).enumerate() {
                let key = (2 * r as i32 + 1 - centre2).unsigned_abs() as u16;
                let bg = self.background[r];
                let row = &mut row[first..first + span];
                for i in 0..span {
                    row[i] = if key < limit[i] { colour[i] } else { bg };
                }
            }
        }
        if mirrored {
            let (top, bottom) = out.pixels.split_at_mut(computed_rows * stride);
            for (row, above) in bottom.chunks_exact_mut(stride).zip(top.chunks_exact(stride).rev()) {
                row.copy_from_slice(above);
            }
        }
    }

    /// The half height and colour of one column's slice (half height 0 where the ray hits
    /// nothing).
    #[inline]
    fn column_slice(&self, map: &CaveMap, origin: Vec2, dir: Vec2, cos_offset: f32) -> (u32, [u8; 3]) {
        let s = &self.settings;
        let ray = cast_ray_dir(map, origin, dir, s.max_range);
        let Some(hit) = ray.hit else { return (0, [0; 3]) };
        let half = slice_half_height(s.wall_scale, cos_offset * ray.distance, s.height);
        let v = shade(ray.distance, s.max_range);
        let rgb = if hit.kind == Cell::Goal { [v, 0, 0] } else { [v, v, v] };
        (half, rgb)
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
    use crate::ray::{cast_ray, tests::map_with};

    fn paper() -> CameraSettings {
        CameraSettings::default()
    }

    fn render(map: &CaveMap, x: f32, y: f32, heading: f32) -> Camera {
        let mut out = Camera::default();
        let pose = Pose { position: Vec2::new(x, y), heading_deg: heading };
        render_camera(map, &pose, &paper(), &mut out).unwrap();
        out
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
    fn background_rows_have_the_paper_values() {
        // Nothing within range in an open map: the whole image is background.
        let img = render(&map_with(100, 100, &[]), 50.0, 50.0, 0.0);
        assert_eq!((img.width, img.height, img.pixels.len()), (64, 64, 64 * 64 * 3));
        let want = |r: u32| -> u8 {
            let k = r.min(63 - r) as f64;
            if k < 28.0 {
                (100.0 * (1.0 - k / 28.0) + 0.5).floor() as u8
            } else {
                0
            }
        };
        for r in 0..64 {
            for c in 0..64 {
                assert_eq!(img.pixel(c, r), [want(r); 3], "row {r} col {c}");
            }
        }
        // Spot values: edges 100, one in 96 (96.43), row 27 is 4 (3.57), the middle band black.
        assert_eq!([want(0), want(1), want(27), want(28), want(35), want(36), want(63)], [100, 96, 4, 0, 0, 4, 100]);
    }

    #[test]
    fn slice_heights_follow_wall_scale_over_perpendicular_distance() {
        // A wall face perpendicular to the heading at D cells: every column's perpendicular
        // distance is D, so every slice is 2 * round(86.8 / D / 2) rows centred on row 32 (the
        // authors' 868 / (10 D) px). Columns whose ray is longer than 12.4 show no slice.
        for (d, rows) in [(4.5f32, 22..42), (2.0, 10..54), (8.0, 27..37), (0.5, 0..64)] {
            let half = (86.8 / d as f64 / 2.0).round() as u32;
            assert_eq!(32u32.saturating_sub(half)..(32 + half).min(64), rows, "hand-computed rows, D = {d}");
            let img = render(&wall_column(25), 25.0 - d, 20.5, 0.0);
            let bg = |r| [background_value(r, 64, 100.0, 28); 3];
            for c in 0..64 {
                let o = (-60.0 + c as f64 * 120.0 / 63.0).to_radians();
                let hit = d as f64 / o.cos() <= 12.4;
                let slice = img.pixel(c, 32);
                for r in 0..64 {
                    let want = if hit && rows.contains(&r) { slice } else { bg(r) };
                    assert_eq!(img.pixel(c, r), want, "D = {d}, column {c}, row {r}");
                }
                assert_eq!(slice == bg(32), !hit, "D = {d}, column {c} has a slice iff in range");
            }
        }
    }

    #[test]
    fn slice_colours_follow_the_raw_distance() {
        // Column c at offset o_c sees the face x = 25 at d = 4.5 / cos(o_c): grey
        // 255 * (1 - d / 12.4), brighter in the middle than at the edges.
        let img = render(&wall_column(25), 20.5, 20.5, 0.0);
        for c in 0..64u32 {
            let o = (-60.0 + c as f64 * 120.0 / 63.0).to_radians();
            let d = 4.5 / o.cos();
            let exact = 255.0 * (1.0 - d / 12.4);
            let px = img.pixel(c, 32);
            assert!((px[0] as f64 - exact).abs() <= 0.5 + 1e-3, "column {c}: {px:?} vs {exact}");
            assert!(px[0] == px[1] && px[1] == px[2]);
        }
        assert!(img.pixel(31, 32)[0] > img.pixel(0, 32)[0]);
        assert_eq!(img.pixel(0, 32), img.pixel(63, 32), "symmetric about the heading");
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
            let [r, g, b] = img.pixel(c, 32);
            assert_eq!((g, b), (0, 0));
            assert!(r.abs_diff(shade(3.5, 12.4)) <= 1, "{r}");
        }
        // Grey wall at the edges.
        let [r, g, b] = img.pixel(0, 32);
        assert!(r > 0 && r == g && g == b);
    }

    #[test]
    fn touching_a_wall_fills_the_column_white() {
        // On the face x = 25, looking east: d = 0 in the middle column, slice height infinite.
        let img = render(&wall_column(25), 25.0 - 1e-6, 20.5, 0.0);
        for r in 0..64 {
            assert!(img.pixel(31, r)[0] >= 254, "row {r}");
        }
        assert_eq!(shade(0.0, 12.4), 255);
        assert_eq!(shade(12.4, 12.4), 0);
        assert_eq!(slice_half_height(86.8, 0.0, 64), 64);
    }

    #[test]
    fn exact_formulas_round_half_up() {
        assert_eq!(to_u8(2.5), 3);
        assert_eq!(to_u8(2.499), 2);
        assert_eq!(to_u8(-7.0), 0);
        assert_eq!(to_u8(300.0), 255);
        assert_eq!(to_u8(f32::NAN), 0);
        // h = 19.289 -> half 9.64 -> 10 rows each side; h = 21 -> half 10.5 -> 11 (half up).
        assert_eq!(slice_half_height(86.8, 4.5, 64), 10);
        assert_eq!(slice_half_height(21.0, 1.0, 64), 11);
        assert_eq!(slice_rows(10, 64), 22..42);
        assert_eq!(slice_rows(40, 64), 0..64);
        assert_eq!(slice_rows(3, 7), 0..6);
        assert_eq!(background_value(0, 1, 100.0, 28), 100);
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

    /// The image the module doc describes, drawn the obvious way: background everywhere, then
    /// each column's slice over it.
    fn reference(map: &CaveMap, pose: &Pose, s: &CameraSettings) -> Vec<u8> {
        let (w, h) = (s.width as usize, s.height as usize);
        let mut px = vec![0u8; w * h * 3];
        for r in 0..h {
            px[r * w * 3..(r + 1) * w * 3].fill(background_value(
                r as u32,
                s.height,
                s.background_edge,
                s.background_rows,
            ));
        }
        let heading = direction_deg(pose.heading_deg);
        for c in 0..w {
            let offset = direction_deg(fan_offset_deg(c as u32, s.width, s.fov_deg));
            let ray = cast_ray_dir(map, pose.position, rotate(heading, offset), s.max_range);
            let Some(hit) = ray.hit else { continue };
            let half = slice_half_height(s.wall_scale, offset.x * ray.distance, s.height);
            let v = shade(ray.distance, s.max_range);
            let rgb = if hit.kind == Cell::Goal { [v, 0, 0] } else { [v, v, v] };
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
