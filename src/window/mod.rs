//! The live window of `cavenav teleop` (winit + a wgpu surface): the frame is composed on the
//! CPU ([`compose`]), uploaded as a texture at each redraw (about 60 per second) and drawn with
//! one full-screen triangle, while the session ticks at the preset's rate from a fixed-timestep
//! accumulator. Training runs in the session's background thread, so the window never blocks.

mod app;
mod frame;
mod gpu;
mod keys;

pub use app::{run_window, WindowError, WindowOptions};
pub use frame::{blit, compose, first_person, FrameLayout, BACKGROUND, TEXT};
pub use keys::map_key;

/// True when a display server is named in the environment (`DISPLAY` or `WAYLAND_DISPLAY`).
pub fn display_available() -> bool {
    ["DISPLAY", "WAYLAND_DISPLAY"].iter().any(|v| std::env::var_os(v).is_some_and(|s| !s.is_empty()))
}
