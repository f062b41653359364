//! One window frame, composed on the CPU: the first-person camera scaled up, the top-down map
//! with the agent, its LiDAR rays and the goal, and the HUD (status, notices, controls).

use cavenav_core::{draw_lidar_rays, Camera, Lidar, OverlayCanvas, Preset};
use cavenav_teleop::hud::{status_lines, RgbaCanvas, GLYPH};
use cavenav_teleop::{legend, RecordingState, TeleopSession};
use image::RgbImage;

use cavenav_runs::draw::{camera_image, top_down_with, Overlay};

const MARGIN: u32 = 12;
const LINE: u32 = GLYPH + 4;
const STATUS_CHARS: u32 = 58;
const LEGEND_CHARS: u32 = 40;
const STATUS_LINES: u32 = 7;
const NOTICE_LINES: u32 = 5;
/// Background of the window.
pub const BACKGROUND: [u8; 4] = [24, 24, 28, 255];
/// Colour of the HUD's text.
pub const TEXT: [u8; 4] = [235, 235, 235, 255];
const DIM: [u8; 4] = [150, 150, 160, 255];
const ALERT: [u8; 4] = [255, 80, 70, 255];

/// Where things are in a frame, in pixels (top-left origin).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameLayout {
    /// Frame width.
    pub width: u32,
    /// Frame height.
    pub height: u32,
    /// Top-left corner of the first-person view.
    pub camera_origin: (u32, u32),
    /// Nearest-neighbour scale of the camera image.
    pub camera_scale: u32,
    /// Top-left corner of the top-down map.
    pub map_origin: (u32, u32),
    /// Pixels per cell of the map.
    pub cell_px: u32,
    /// Top-left corner of the HUD's status text.
    pub hud_origin: (u32, u32),
    /// Top-left corner of the legend.
    pub legend_origin: (u32, u32),
    /// Top-left corner of the notices (full width, under the status and the legend).
    pub notices_origin: (u32, u32),
}

impl FrameLayout {
    /// The layout for a preset's camera and map size: the camera scaled to about 256 pixels,
    /// the map to at most 480 x 360.
    pub fn for_preset(preset: &Preset) -> Self {
        let cam = &preset.camera;
        let camera_scale = (256 / cam.width.max(cam.height)).max(1);
        let (w, h) = (preset.world.width, preset.world.height);
        let cell_px = (480 / w).min(360 / h).clamp(1, 8);
        let camera_origin = (MARGIN, MARGIN);
        let map_origin = (MARGIN * 2 + cam.width * camera_scale, MARGIN);
        let top = MARGIN + (cam.height * camera_scale).max(h * cell_px) + MARGIN;
        let hud_origin = (MARGIN, top);
        let legend_origin = (MARGIN * 3 + STATUS_CHARS * GLYPH, top);
        let width = (map_origin.0 + w * cell_px + MARGIN).max(legend_origin.0 + LEGEND_CHARS * GLYPH + MARGIN);
        let text_lines = STATUS_LINES.max(legend().len() as u32 + 1) + 1 + NOTICE_LINES;
        let height = top + text_lines * LINE + MARGIN;
        let notices_origin = (MARGIN, top + (STATUS_LINES.max(legend().len() as u32 + 1) + 1) * LINE);
        Self {
            width,
            height,
            camera_origin,
            camera_scale,
            map_origin,
            cell_px,
            hud_origin,
            legend_origin,
            notices_origin,
        }
    }
}

/// The first-person view of the session's agent now: what its camera will see at the next tick.
pub fn first_person(session: &TeleopSession) -> Camera {
    let view = session.view();
    let mut camera = Camera::default();
    if let Err(e) = cavenav_sensors::render_camera(view.map, &view.pose, &session.preset().camera, &mut camera) {
        tracing::error!("window: cannot render the camera: {e}");
    }
    camera
}

/// Composes the frame of `session` now.
pub fn compose(session: &TeleopSession, layout: &FrameLayout) -> RgbaCanvas {
    let preset = session.preset();
    let mut canvas = RgbaCanvas::new(layout.width, layout.height, BACKGROUND);
    let camera = first_person(session);
    blit(&mut canvas, &camera_image(&camera, layout.camera_scale), layout.camera_origin);
    let view = session.view();
    let mut lidar = Lidar::default();
    if let Err(e) = cavenav_sensors::scan_lidar(view.map, &view.pose, &preset.lidar, &mut lidar) {
        tracing::error!("window: cannot scan the LiDAR: {e}");
    }
    // The sensors' overlays: the LiDAR's rays cast from the pose shown, then every other
    // registered sensor's own overlay (plugin sensors included).
    let sensors = |canvas: &mut dyn OverlayCanvas| {
        draw_lidar_rays(canvas, &view.pose, &lidar, &preset.lidar);
        session.draw_overlays(canvas, |name| name != "lidar");
    };
    let overlay = Overlay { pose: view.pose, lidar: Some(&lidar), path: &[] };
    blit(&mut canvas, &top_down_with(view.map, &overlay, &sensors, preset, layout.cell_px), layout.map_origin);
    draw_hud(&mut canvas, session, layout);
    canvas
}

fn draw_hud(canvas: &mut RgbaCanvas, session: &TeleopSession, layout: &FrameLayout) {
    let status = session.status();
    let (x, mut y) = layout.hud_origin;
    for (i, line) in status_lines(&status).iter().enumerate() {
        let alert = i == 1 && status.recording != RecordingState::Off;
        canvas.text(x, y, line, if alert { ALERT } else { TEXT }, 1);
        y += LINE;
    }
    let (x, mut y) = layout.notices_origin;
    let chars = ((layout.width - 2 * MARGIN) / GLYPH) as usize;
    for notice in session.notices() {
        let shown: String = notice.chars().take(chars).collect();
        canvas.text(x, y, &shown, DIM, 1);
        y += LINE;
    }
    let (x, mut y) = layout.legend_origin;
    canvas.text(x, y, "controls", DIM, 1);
    for line in legend() {
        y += LINE;
        canvas.text(x, y, &line, TEXT, 1);
    }
}

/// Copies an RGB image into the canvas at `origin` (clipped).
pub fn blit(canvas: &mut RgbaCanvas, image: &RgbImage, origin: (u32, u32)) {
    for (x, y, p) in image.enumerate_pixels() {
        canvas.put(i64::from(origin.0 + x), i64::from(origin.1 + y), [p[0], p[1], p[2], 255]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_paper_layout_keeps_areas_apart() {
        let l = FrameLayout::for_preset(&Preset::paper());
        assert_eq!(l.camera_scale, 4);
        assert_eq!(l.cell_px, 6);
        let cam_right = l.camera_origin.0 + 64 * 4;
        assert!(cam_right < l.map_origin.0);
        assert!(l.map_origin.0 + 80 * 6 <= l.width);
        assert!(l.hud_origin.1 >= l.map_origin.1 + 60 * 6);
        assert!(l.legend_origin.0 + LEGEND_CHARS * GLYPH <= l.width);
        assert!(l.width <= 1024 && l.height <= 768, "fits a 1024x768 screen: {l:?}");
    }
}
