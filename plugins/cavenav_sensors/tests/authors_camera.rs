//! The `paper` camera against an independent reading of the authors' `virtualcamera.py`
//! (`cavenav_sensors::authors`: their formulas in their pixels, in `f64` as Python computes
//! them, fed with cavenav's rays: the exact caster, not their DDA). Whole images, pixel for pixel.

use cavenav_core::{Camera, CameraSettings, CaveMap, Cell, Pose, Preset};
use cavenav_sensors::authors::{background as authors_background, column as authors_column, image as authors_image};
use cavenav_sensors::authors::{rows as authors_rows, shade as authors_shade, slice as authors_slice};
use cavenav_sensors::ray::{direction_deg, fan_offset_deg};
use cavenav_sensors::CameraRenderer;
use cavenav_world::{generate_winding, place_goal, TEST_MAPS};
use glam::Vec2;

/// What cavenav's old convention (round half up) made of a value.
fn rounded(v: f64) -> u8 {
    (v + 0.5).floor() as u8
}

/// The cosine of column `c`'s offset, as the camera uses it.
fn cosine(c: u32) -> f64 {
    f64::from(direction_deg(fan_offset_deg(c, 64, 120.0)).x)
}

fn paper() -> CameraRenderer {
    CameraRenderer::new(&Preset::paper().camera).unwrap()
}

fn render(map: &CaveMap, x: f32, y: f32, heading_deg: f32) -> Camera {
    let mut out = Camera::default();
    paper().render(map, &Pose { position: Vec2::new(x, y), heading_deg }, &mut out);
    out
}

/// A free `w x h` map, with a wall column at `x` if given.
fn open_map(w: u32, h: u32, wall_x: Option<u32>) -> CaveMap {
    let mut m = CaveMap::filled(w, h, Cell::Free);
    if let Some(x) = wall_x {
        for y in 0..h {
            m.set(x, y, Cell::Wall);
        }
    }
    m
}

#[test]
fn background_rows_truncate_as_the_authors() {
    // Column 31 looks nearly straight ahead into an open map: its black slice (rows 28..36) lies
    // in the black middle band, so the column is all background.
    let img = render(&open_map(100, 100, None), 50.0, 50.0, 0.0);
    assert_eq!((img.width, img.height, img.pixels.len()), (64, 64, 64 * 64 * 3));
    for r in 0..64 {
        assert_eq!(img.pixel(31, r), [authors_background(r); 3], "row {r}");
    }
    // Edges 100, one in 96 (96.43), row 27 is 3 (3.57: rounding gave 4), the middle black.
    let rows = [0, 1, 25, 26, 27, 28, 35, 36, 63];
    assert_eq!(rows.map(|r| img.pixel(31, r)[0]), [100, 96, 10, 7, 3, 0, 0, 3, 100]);
    // 24 of the 64 rows truncate to another value than rounding gave.
    let differ = (0..64u32)
        .filter(|&r| {
            let k = f64::from(r.min(63 - r));
            k < 28.0 && rounded(100.0 * (1.0 - k / 28.0)) != authors_background(r)
        })
        .count();
    assert_eq!(differ, 24);
}

#[test]
fn a_ray_that_hits_nothing_draws_a_black_slice() {
    // Nothing within range: every column has the slice of d = 124 px, black, of
    // 868 / (cos(o) * 124) rows. In columns 0-11 and 52-63 it covers background rows.
    let img = render(&open_map(100, 100, None), 50.0, 50.0, 0.0);
    let mut covering = Vec::new();
    for c in 0..64u32 {
        let rows = authors_rows(authors_slice(cosine(c) * 124.0));
        for r in 0..64 {
            let want = if rows.contains(&r) { 0 } else { authors_background(r) };
            assert_eq!(img.pixel(c, r), [want; 3], "column {c} row {r}");
        }
        if rows.clone().any(|r| authors_background(r) > 0) {
            covering.push(c);
        }
    }
    assert_eq!(covering, (0..12).chain(52..64).collect::<Vec<_>>());
    // The outermost columns: 14 rows, 25..39, black over the background's 10, 7, 3.
    assert_eq!(authors_slice(cosine(0) * 124.0), 14);
    for r in [25, 26, 27, 36, 37, 38] {
        assert_eq!((img.pixel(0, r), img.pixel(63, r)), ([0; 3], [0; 3]), "row {r}");
        assert!(authors_background(r) > 0);
    }
    assert_eq!((img.pixel(0, 24), img.pixel(0, 39)), ([14; 3], [14; 3]));
}

#[test]
fn wall_shades_truncate_as_the_authors() {
    // Column c sees the face x = 25 at d = 4.5 / cos(o_c) cells: grey int(255 - 255 * d / 124)
    // with d in px, brighter in the middle than at the edges.
    let map = open_map(40, 40, Some(25));
    let img = render(&map, 20.5, 20.5, 0.0);
    let pose = Pose { position: Vec2::new(20.5, 20.5), heading_deg: 0.0 };
    let mut differ = 0;
    for c in 0..64u32 {
        let (d, _, _) = authors_column(&map, &pose, c);
        let want = authors_shade(d);
        assert_eq!(img.pixel(c, 32), [want; 3], "column {c}, d = {d} px");
        differ += usize::from(rounded(255.0 - 255.0 * d / 124.0) != want);
    }
    assert!(differ > 10, "only {differ} columns where rounding gives another shade");
    assert!(img.pixel(31, 32)[0] > img.pixel(0, 32)[0]);
    assert_eq!(img.pixel(0, 32), img.pixel(63, 32), "symmetric about the heading");
    // One column straight ahead, a wall 40 px away: 172.74 truncates to 172 (rounding: 173).
    let one = CameraRenderer::new(&CameraSettings { width: 1, ..Preset::paper().camera }).unwrap();
    let mut out = Camera::default();
    one.render(&map, &Pose { position: Vec2::new(21.0, 20.5), heading_deg: 0.0 }, &mut out);
    assert_eq!((out.pixel(0, 32), rounded(255.0 - 255.0 * 40.0 / 124.0)), ([172; 3], 173));
}

#[test]
fn slice_heights_follow_wall_scale_over_perpendicular_distance() {
    // A wall face perpendicular to the heading at D cells; the middle column's slice rows.
    for (d, centre_rows) in [(4.5f32, 22..42), (2.0, 10..54), (8.0, 27..37), (0.5, 0..64)] {
        let map = open_map(40, 40, Some(25));
        let pose = Pose { position: Vec2::new(25.0 - d, 20.5), heading_deg: 0.0 };
        let mut img = Camera::default();
        paper().render(&map, &pose, &mut img);
        assert_eq!(authors_column(&map, &pose, 31).1, centre_rows, "D = {d}");
        assert!(img.pixels == authors_image(&map, &pose), "D = {d}");
    }
}

#[test]
fn the_paper_steps_are_where_the_authors_formulas_step() {
    // The renderer's shade and half heights count its steps (the last f32 distance with at least
    // each value). If the authors' px formulas step at exactly those distances (hold at the step,
    // fail one ulp further), they agree with the renderer at every f32 distance: both fall with d.
    let r = paper();
    let reaches = |step: f32, value: &dyn Fn(f64) -> i64, k: i64| {
        let at = value(10.0 * f64::from(step));
        assert!(at >= k, "step {k} at {step}: {at}");
        if step < 12.4 {
            let next = value(10.0 * f64::from(step.next_up()));
            assert!(next < k, "step {k} at {step}: one ulp on {next}");
        }
    };
    for (i, &step) in r.shade_steps().iter().enumerate() {
        reaches(step, &|d| i64::from(authors_shade(d)), i as i64 + 1);
    }
    assert_eq!(r.half_steps().len(), 64 * 32);
    for c in 0..64u32 {
        let steps = &r.half_steps()[c as usize * 32..(c as usize + 1) * 32];
        for (i, &step) in steps.iter().enumerate() {
            reaches(step, &|d| authors_slice(cosine(c) * d).min(64) / 2, i as i64 + 1);
        }
        assert_eq!(i64::from(r.miss_halves()[c as usize]), authors_slice(cosine(c) * 124.0).min(64) / 2);
    }
}

/// Seeded poses on `map`: anywhere on free floor, close to walls too, at any heading; a share on
/// the agent's lattice of headings (multiples of 5 degrees).
fn poses(map: &CaveMap, n: usize, seed: u64) -> Vec<Pose> {
    let mut state = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    let mut unit = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let free: Vec<_> = map.free_cells().collect();
    (0..n)
        .map(|i| {
            let cell = free[(unit() * free.len() as f32) as usize % free.len()].as_vec2();
            let position = cell + Vec2::new(unit(), unit());
            let heading_deg = if i % 4 == 0 { (unit() * 72.0).floor() * 5.0 } else { unit() * 360.0 - 180.0 };
            Pose { position, heading_deg }
        })
        .collect()
}

#[test]
fn paper_images_equal_the_authors_at_thousands_of_poses() {
    let preset = Preset::paper();
    let mut maps: Vec<CaveMap> = TEST_MAPS.iter().map(|t| t.generate().unwrap().map).collect();
    maps.extend((0..3).map(|seed| generate_winding(&preset, 300 + seed).unwrap().map));
    for (i, m) in maps.iter_mut().enumerate() {
        place_goal(m, i as u64, preset.agent.radius).unwrap();
    }
    let renderer = paper();
    let mut out = Camera::default();
    // How often each convention matters: shades that rounding would change, black slices over
    // background rows, goal columns, and images where any of them shows.
    let (mut truncated, mut black_over_background, mut goal, mut images) = (0, 0, 0, 0);
    for (m, map) in maps.iter().enumerate() {
        for pose in poses(map, 2000, m as u64) {
            renderer.render(map, &pose, &mut out);
            let want = authors_image(map, &pose);
            assert!(out.pixels == want, "map {m}, pose {pose:?}");
            images += 1;
            for c in 0..64 {
                let (d, rows, rgb) = authors_column(map, &pose, c);
                truncated += usize::from(d < 124.0 && rounded(255.0 - 255.0 * d / 124.0) != rgb[0]);
                black_over_background += usize::from(d == 124.0 && rows.clone().any(|r| authors_background(r) > 0));
                goal += usize::from(rgb[0] > 0 && rgb[1] == 0);
            }
        }
    }
    eprintln!("{images} images: {truncated} truncated shades, {black_over_background} black slices over background, {goal} goal columns");
    assert!(truncated > 10_000 && black_over_background > 1_000 && goal > 100);
}
