//! Offscreen pictures for people: the camera image scaled up, and a top-down view of the map
//! with the agent, its heading, the goal, the LiDAR rays and the path so far.

use cavenav_core::{Camera, CaveMap, Cell, Lidar, Pose, Preset};
use glam::Vec2;
use image::{Rgb, RgbImage};

const WALL: Rgb<u8> = Rgb([60, 60, 60]);
const FLOOR: Rgb<u8> = Rgb([235, 235, 230]);
const GOAL: Rgb<u8> = Rgb([220, 30, 30]);
const AGENT: Rgb<u8> = Rgb([30, 90, 220]);
const HEADING: Rgb<u8> = Rgb([255, 255, 255]);
const RAY: Rgb<u8> = Rgb([255, 170, 0]);
const PATH: Rgb<u8> = Rgb([40, 170, 80]);

/// The camera image scaled up `scale` times, nearest neighbour.
pub fn camera_image(camera: &Camera, scale: u32) -> RgbImage {
    let scale = scale.max(1);
    RgbImage::from_fn(camera.width * scale, camera.height * scale, |x, y| {
        Rgb(camera.pixel(x / scale, y / scale))
    })
}

/// The map drawn at `px` pixels per cell.
pub fn map_image(map: &CaveMap, px: u32) -> RgbImage {
    let px = px.max(1);
    RgbImage::from_fn(map.width() * px, map.height() * px, |x, y| {
        match map.get((x / px) as i32, (y / px) as i32) {
            Cell::Free => FLOOR,
            Cell::Wall => WALL,
            Cell::Goal => GOAL,
        }
    })
}

/// What the top-down view shows besides the map.
pub struct Overlay<'a> {
    /// The agent's pose.
    pub pose: Pose,
    /// Its last LiDAR scan, drawn as rays.
    pub lidar: Option<&'a Lidar>,
    /// Positions visited so far.
    pub path: &'a [Vec2],
}

/// The top-down view at `px` pixels per cell.
pub fn top_down(map: &CaveMap, overlay: &Overlay, preset: &Preset, px: u32) -> RgbImage {
    let mut img = map_image(map, px);
    let s = px as f32;
    for w in overlay.path.windows(2) {
        line(&mut img, w[0] * s, w[1] * s, PATH);
    }
    let centre = overlay.pose.position;
    if let Some(lidar) = overlay.lidar {
        let l = &preset.lidar;
        let n = lidar.ranges.len();
        for (i, &r) in lidar.ranges.iter().enumerate() {
            let a = overlay.pose.heading_deg - l.fov_deg / 2.0
                + if n > 1 { i as f32 * l.fov_deg / (n - 1) as f32 } else { 0.0 };
            let (sin, cos) = a.to_radians().sin_cos();
            line(&mut img, centre * s, (centre + Vec2::new(cos, sin) * r) * s, RAY);
        }
    }
    disk(&mut img, centre * s, preset.agent.radius * s, AGENT);
    line(&mut img, centre * s, (centre + overlay.pose.forward() * preset.agent.radius) * s, HEADING);
    img
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

/// A one-pixel line from `a` to `b` (pixel coordinates), sampled densely enough to be unbroken.
fn line(img: &mut RgbImage, a: Vec2, b: Vec2, c: Rgb<u8>) {
    let n = (b - a).abs().max_element().ceil().max(1.0) as i64;
    for i in 0..=n {
        let p = a + (b - a) * (i as f32 / n as f32);
        put(img, p.x.floor() as i64, p.y.floor() as i64, c);
    }
}

fn disk(img: &mut RgbImage, centre: Vec2, r: f32, c: Rgb<u8>) {
    let (x0, x1) = ((centre.x - r).floor() as i64, (centre.x + r).ceil() as i64);
    let (y0, y1) = ((centre.y - r).floor() as i64, (centre.y + r).ceil() as i64);
    for y in y0..=y1 {
        for x in x0..=x1 {
            let d = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) - centre;
            if d.length_squared() <= r * r {
                put(img, x, y, c);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn camera_scales_nearest_neighbour() {
        let cam = Camera { width: 2, height: 1, pixels: vec![1, 2, 3, 4, 5, 6] };
        let img = camera_image(&cam, 3);
        assert_eq!((img.width(), img.height()), (6, 3));
        assert_eq!(img.get_pixel(2, 2).0, [1, 2, 3]);
        assert_eq!(img.get_pixel(3, 0).0, [4, 5, 6]);
    }

    #[test]
    fn top_down_marks_agent_and_goal() {
        let mut map = CaveMap::filled(10, 10, Cell::Free);
        map.set_goal(glam::UVec2::new(8, 8));
        let pose = Pose { position: Vec2::new(3.0, 3.0), heading_deg: 0.0 };
        let img = top_down(&map, &Overlay { pose, lidar: None, path: &[] }, &Preset::paper(), 8);
        assert_eq!(*img.get_pixel(8 * 8 + 4, 8 * 8 + 4), GOAL);
        assert_eq!(*img.get_pixel(3 * 8 - 4, 3 * 8 + 2), AGENT);
        assert_eq!(*img.get_pixel(1, 78), FLOOR);
    }
}
