//! The authors' camera, as their `virtualcamera.py` computes it: their formulas in their pixels
//! (1 cell = 10 px, max range 124 px, slice scale 868, a 64 x 64 image over 120 degrees), in
//! `f64` as Python computes them, fed with cavenav's exact rays. The reference the `paper`
//! camera is checked against, pixel for pixel, in this crate's tests and in frame dumps'.

use cavenav_core::{CaveMap, Cell, Pose};

use crate::ray::{cast_ray_dir, direction_deg, fan_offset_deg, rotate};

/// `int(255 - 255 * d / 124)`, stored into an integer array.
pub fn shade(d_px: f64) -> u8 {
    (255.0 - 255.0 * d_px / 124.0) as i64 as u8
}

/// `int(round((868 / perp) / 2) * 2)`, Python's `round` (half to even); a zero distance (inside
/// a wall, which their agent never is) is a full column.
pub fn slice(perp_px: f64) -> i64 {
    if perp_px == 0.0 {
        64
    } else {
        ((868.0 / perp_px) / 2.0).round_ties_even() as i64 * 2
    }
}

/// The rows of a slice `h` rows high: `int(32 - h / 2) .. int(32 + h / 2)`, all 64 when `h >= 64`.
pub fn rows(h: i64) -> std::ops::Range<u32> {
    if h >= 64 {
        0..64
    } else {
        (32.0 - h as f64 / 2.0) as u32..(32.0 + h as f64 / 2.0) as u32
    }
}

/// `int(100 * (1 - r' / 28))`, `r'` the distance of the row from the nearer edge; 0 from 28 in.
pub fn background(r: u32) -> u8 {
    let from_edge = f64::from(r.min(63 - r));
    if from_edge < 28.0 {
        (100.0 * (1.0 - from_edge / 28.0)) as i64 as u8
    } else {
        0
    }
}

/// One column as the authors draw it: the ray's distance in px (124 when it hits nothing), its
/// slice rows and colour.
pub fn column(map: &CaveMap, pose: &Pose, c: u32) -> (f64, std::ops::Range<u32>, [u8; 3]) {
    let offset = direction_deg(fan_offset_deg(c, 64, 120.0));
    let ray = cast_ray_dir(map, pose.position, rotate(direction_deg(pose.heading_deg), offset), 12.4);
    let d = if ray.hit.is_some() { 10.0 * f64::from(ray.distance) } else { 124.0 };
    let v = shade(d);
    let rgb = if ray.kind() == Some(Cell::Goal) { [v, 0, 0] } else { [v, v, v] };
    (d, rows(slice(f64::from(offset.x) * d)), rgb)
}

/// The authors' image, row-major (theirs is column-major): background, then every column's slice.
pub fn image(map: &CaveMap, pose: &Pose) -> Vec<u8> {
    let mut px = vec![0u8; 64 * 64 * 3];
    for r in 0..64 {
        px[r * 64 * 3..(r + 1) * 64 * 3].fill(background(r as u32));
    }
    for c in 0..64 {
        let (_, rows, rgb) = column(map, pose, c);
        for r in rows {
            let i = (r as usize * 64 + c as usize) * 3;
            px[i..i + 3].copy_from_slice(&rgb);
        }
    }
    px
}
