//! Text for the screen: an 8x8 bitmap font (font8x8's public-domain glyphs) drawn into an RGBA
//! buffer, and the HUD's lines for a session.

use cavenav_core::Outcome;

use crate::{RecordingState, SessionDriver, SessionStatus};

/// Width and height of a glyph before scaling, in pixels.
pub const GLYPH: u32 = 8;

/// An RGBA8 image in memory, row-major.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RgbaCanvas {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width * height * 4` bytes.
    pub pixels: Vec<u8>,
}

impl RgbaCanvas {
    /// A canvas filled with `colour`.
    pub fn new(width: u32, height: u32, colour: [u8; 4]) -> Self {
        let pixels = colour.iter().copied().cycle().take((width * height * 4) as usize).collect();
        Self { width, height, pixels }
    }

    /// Sets one pixel; outside the canvas, nothing.
    pub fn put(&mut self, x: i64, y: i64, colour: [u8; 4]) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = ((y as u32 * self.width + x as u32) * 4) as usize;
            self.pixels[i..i + 4].copy_from_slice(&colour);
        }
    }

    /// The pixel at `(x, y)` (panics outside: for tests and grabs of known areas).
    pub fn get(&self, x: u32, y: u32) -> [u8; 4] {
        let i = ((y * self.width + x) * 4) as usize;
        [self.pixels[i], self.pixels[i + 1], self.pixels[i + 2], self.pixels[i + 3]]
    }

    /// Fills a rectangle (clipped).
    pub fn fill_rect(&mut self, x: u32, y: u32, w: u32, h: u32, colour: [u8; 4]) {
        for yy in y..(y + h).min(self.height) {
            for xx in x..(x + w).min(self.width) {
                self.put(i64::from(xx), i64::from(yy), colour);
            }
        }
    }

    /// Draws `text` with its top-left corner at `(x, y)`, each glyph `GLYPH * scale` pixels;
    /// characters outside ASCII are drawn as `?`. Returns the width drawn.
    pub fn text(&mut self, x: u32, y: u32, text: &str, colour: [u8; 4], scale: u32) -> u32 {
        let scale = scale.max(1);
        let mut cx = x;
        for ch in text.chars() {
            let glyph = glyph(ch);
            for (row, bits) in glyph.iter().enumerate() {
                for col in 0..GLYPH {
                    if bits >> col & 1 == 1 {
                        let (px, py) = (cx + col * scale, y + row as u32 * scale);
                        self.fill_rect(px, py, scale, scale, colour);
                    }
                }
            }
            cx += GLYPH * scale;
        }
        cx - x
    }
}

/// The 8x8 bitmap of `ch` (bit `c` of row `r` set: pixel `(c, r)` is ink).
pub fn glyph(ch: char) -> [u8; 8] {
    let code = if ch.is_ascii() { ch as usize } else { '?' as usize };
    font8x8::legacy::BASIC_LEGACY[code]
}

/// The HUD's status lines for a session.
pub fn status_lines(s: &SessionStatus) -> Vec<String> {
    let mode = match (s.driver, s.autonomous) {
        (SessionDriver::Expert, _) => "EXPERT (scripted)",
        (_, true) => "AUTONOMOUS (network)",
        (_, false) => "MANUAL (you drive)",
    };
    let recording = match s.recording {
        RecordingState::On => "ON",
        RecordingState::Off => "off",
        RecordingState::Paused => "PAUSED (gamepad lost)",
    };
    let outcome = match s.last_outcome {
        None => "-".to_string(),
        Some((o, steps)) => {
            let what = match o {
                Outcome::Goal => "goal",
                Outcome::Crash => "crash",
                Outcome::Timeout => "timeout",
            };
            format!("{what} after {steps} steps")
        }
    };
    let loss = match (s.last_loss, s.training) {
        (_, Some(round)) => format!("training round {round}..."),
        (Some(l), None) => format!("{l:.4}"),
        (None, None) => "-".into(),
    };
    vec![
        format!("mode       {mode}"),
        format!("recording  {recording}"),
        format!(
            "dataset    {} episodes, {} frames (+{} this episode)",
            s.dataset_episodes, s.dataset_frames, s.episode_frames
        ),
        format!("episode    {}  step {}", s.episode, s.steps),
        format!("last       {outcome}"),
        format!("loss       {loss}  ({} frames to train on)", s.training_frames),
        format!("gamepads   {}", s.pads),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_draws_ink_where_the_glyph_has_it() {
        let mut c = RgbaCanvas::new(40, 10, [0, 0, 0, 255]);
        let w = c.text(1, 1, "H?", [255, 255, 255, 255], 1);
        assert_eq!(w, 16);
        let g = glyph('H');
        let ink = |x: u32, y: u32| c.get(x, y)[0] == 255;
        for row in 0..8u32 {
            for col in 0..8u32 {
                assert_eq!(ink(1 + col, 1 + row), g[row as usize] >> col & 1 == 1, "({col}, {row})");
            }
        }
        assert!(!ink(30, 5), "nothing past the text");
        assert_eq!(glyph('é'), glyph('?'));
    }
}
