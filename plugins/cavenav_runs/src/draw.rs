//! Offscreen pictures for people: the camera image scaled up, and a top-down view of the map
//! with the agent, its heading, the goal, the path so far and every sensor's overlay (the
//! LiDAR's rays, and whatever a sensor plugin registered in `cavenav_core::SensorOverlays`).

use bevy_ecs::prelude::*;
use cavenav_core::{draw_lidar_rays, Camera, CaveMap, Cell, InEnv, Lidar, OverlayCanvas, Pose, Preset, SensorOverlays};
use glam::Vec2;
use image::{Rgb, RgbImage};

const WALL: Rgb<u8> = Rgb([60, 60, 60]);
const FLOOR: Rgb<u8> = Rgb([235, 235, 230]);
const GOAL: Rgb<u8> = Rgb([220, 30, 30]);
const AGENT: Rgb<u8> = Rgb([30, 90, 220]);
const HEADING: Rgb<u8> = Rgb([255, 255, 255]);
const PATH: Rgb<u8> = Rgb([40, 170, 80]);

/// The camera image scaled up `scale` times, nearest neighbour.
pub fn camera_image(camera: &Camera, scale: u32) -> RgbImage {
    let scale = scale.max(1);
    RgbImage::from_fn(camera.width * scale, camera.height * scale, |x, y| Rgb(camera.pixel(x / scale, y / scale)))
}

/// The map drawn at `px` pixels per cell.
pub fn map_image(map: &CaveMap, px: u32) -> RgbImage {
    let px = px.max(1);
    RgbImage::from_fn(map.width() * px, map.height() * px, |x, y| match map.get((x / px) as i32, (y / px) as i32) {
        Cell::Free => FLOOR,
        Cell::Wall => WALL,
        Cell::Goal => GOAL,
    })
}

/// What the top-down view shows besides the map.
pub struct Overlay<'a> {
    /// The agent's pose.
    pub pose: Pose,
    /// A LiDAR scan to draw as rays, with the built-in LiDAR's overlay
    /// ([`cavenav_core::draw_lidar_rays`]). Views of an App's agent draw every registered
    /// overlay instead ([`agent_top_down`]).
    pub lidar: Option<&'a Lidar>,
    /// Positions visited so far.
    pub path: &'a [Vec2],
}

/// An [`OverlayCanvas`] on an image at `px` pixels per cell.
pub struct CellCanvas<'a> {
    img: &'a mut RgbImage,
    px: f32,
}

impl<'a> CellCanvas<'a> {
    /// Draws on `img`, whose pixels are `1 / px` cell wide.
    pub fn new(img: &'a mut RgbImage, px: u32) -> Self {
        Self { img, px: px.max(1) as f32 }
    }
}

impl OverlayCanvas for CellCanvas<'_> {
    fn line(&mut self, from: Vec2, to: Vec2, rgb: [u8; 3]) {
        line(self.img, from * self.px, to * self.px, Rgb(rgb));
    }

    fn disk(&mut self, centre: Vec2, radius: f32, rgb: [u8; 3]) {
        disk(self.img, centre * self.px, radius * self.px, Rgb(rgb));
    }
}

/// The top-down view at `px` pixels per cell: the map, the path, the LiDAR's rays (when
/// `overlay.lidar` is given), then the agent's body and heading.
pub fn top_down(map: &CaveMap, overlay: &Overlay, preset: &Preset, px: u32) -> RgbImage {
    let lidar = |canvas: &mut dyn OverlayCanvas| {
        if let Some(lidar) = overlay.lidar {
            draw_lidar_rays(canvas, &overlay.pose, lidar, &preset.lidar);
        }
    };
    top_down_with(map, overlay, &lidar, preset, px)
}

/// [`top_down`] with the sensors' overlays drawn by `sensors` (in cells, on a canvas of the
/// view), under the agent's body, instead of `overlay.lidar`: the hook through which every
/// registered overlay is drawn (see [`agent_top_down`]).
pub fn top_down_with(
    map: &CaveMap,
    overlay: &Overlay,
    sensors: &dyn Fn(&mut dyn OverlayCanvas),
    preset: &Preset,
    px: u32,
) -> RgbImage {
    let mut img = map_image(map, px);
    let s = px as f32;
    for w in overlay.path.windows(2) {
        line(&mut img, w[0] * s, w[1] * s, PATH);
    }
    sensors(&mut CellCanvas::new(&mut img, px));
    let centre = overlay.pose.position;
    disk(&mut img, centre * s, preset.agent.radius * s, AGENT);
    line(&mut img, centre * s, (centre + overlay.pose.forward() * preset.agent.radius) * s, HEADING);
    img
}

/// The top-down view of `agent` in `world`: its environment's map, its pose, `path`, and the
/// overlays of every sensor in the world's [`SensorOverlays`] (the preset's built-in ones when
/// the resource is absent). `None` when the entity is not an agent with a pose and a map.
pub fn agent_top_down(world: &World, agent: Entity, path: &[Vec2], preset: &Preset, px: u32) -> Option<RgbImage> {
    let agent = world.get_entity(agent).ok()?;
    let pose = *agent.get::<Pose>()?;
    let map = world.get::<CaveMap>(agent.get::<InEnv>()?.0)?;
    let builtin;
    let overlays = match world.get_resource::<SensorOverlays>() {
        Some(overlays) => overlays,
        None => {
            builtin = SensorOverlays::builtin(preset);
            &builtin
        }
    };
    let draw = |canvas: &mut dyn OverlayCanvas| overlays.draw(agent, canvas);
    Some(top_down_with(map, &Overlay { pose, lidar: None, path }, &draw, preset, px))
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

    #[test]
    fn agent_views_draw_every_registered_overlay_under_the_body() {
        let mut world = World::new();
        let map = CaveMap::filled(10, 10, Cell::Free);
        let env = world.spawn(map).id();
        let pose = Pose { position: Vec2::new(5.0, 5.0), heading_deg: 0.0 };
        let lidar = Lidar { ranges: vec![4.0], hit_goal: vec![false] };
        let agent = world.spawn((InEnv(env), pose, lidar)).id();
        let mut overlays = SensorOverlays::builtin(&Preset::paper());
        overlays.register("mark", |_, canvas| canvas.disk(Vec2::new(1.5, 1.5), 0.5, [1, 2, 3])).unwrap();
        world.insert_resource(overlays);
        let img = agent_top_down(&world, agent, &[], &Preset::paper(), 8).unwrap();
        assert_eq!(img.get_pixel(12, 12).0, [1, 2, 3], "the registered overlay");
        // One LiDAR ray straight ahead, 4 cells: orange up to x = 9 cells, past the body.
        assert_eq!(img.get_pixel(8 * 8 + 4, 5 * 8).0, cavenav_core::LIDAR_RAY_RGB);
        assert_eq!(*img.get_pixel(5 * 8 + 2, 5 * 8 + 3), AGENT, "the body is drawn last");
        assert!(agent_top_down(&world, env, &[], &Preset::paper(), 8).is_none(), "not an agent");
    }
}
