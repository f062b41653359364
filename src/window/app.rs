//! The winit application: window events and gamepads in, session ticks at the preset rate,
//! redraws at about 60 per second.

use std::collections::BTreeSet;
use std::sync::Arc;
use std::time::{Duration, Instant};

use cavenav_teleop::{Gamepads, Key, SessionEvent, TeleopSession};
use winit::application::ApplicationHandler;
use winit::dpi::PhysicalSize;
use winit::event::{ElementState, WindowEvent};
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop, OwnedDisplayHandle};
use winit::window::{Window, WindowId};

use super::frame::{compose, FrameLayout};
use super::gpu::Presenter;
use super::keys::map_key;

/// Redraws per second.
const FPS: f64 = 60.0;
/// At most this many session ticks are caught up in one go (after a stall).
const MAX_CATCH_UP: u32 = 4;

/// How the window runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WindowOptions {
    /// Quit by itself after this many session ticks (scripted checks such as the screenshot test).
    pub quit_after_ticks: Option<u64>,
}

/// The window could not be had, or failed.
#[derive(Debug, thiserror::Error)]
pub enum WindowError {
    /// No event loop (no display server reachable): the caller may run headless instead.
    #[error("no window can be opened: {0}")]
    NoDisplay(String),
    /// The window or its GPU surface failed.
    #[error("the window failed: {0:#}")]
    Failed(anyhow::Error),
}

/// Runs `session` in a window until the person quits (Esc, closing the window) or the session
/// ends. Gives the session back, for the caller to finish, with how the window ended. The
/// session is untouched when the event loop cannot start ([`WindowError::NoDisplay`]).
pub fn run_window(
    session: TeleopSession,
    gamepads: Gamepads,
    options: WindowOptions,
) -> (TeleopSession, Result<(), WindowError>) {
    let event_loop = match EventLoop::new() {
        Ok(l) => l,
        Err(e) => return (session, Err(WindowError::NoDisplay(e.to_string()))),
    };
    let layout = FrameLayout::for_preset(session.preset());
    let mut app = TeleopWindow {
        display: event_loop.owned_display_handle(),
        session: Some(session),
        gamepads,
        layout,
        options,
        pending: Vec::new(),
        held: BTreeSet::new(),
        window: None,
        presenter: None,
        clock: None,
        next_redraw: Instant::now(),
        error: None,
    };
    let run = event_loop.run_app(&mut app);
    let session = app.session.take().expect("the session is kept through the event loop");
    let ended = match (run, app.error) {
        (_, Some(e)) => Err(WindowError::Failed(e)),
        (Err(e), None) => Err(WindowError::Failed(anyhow::anyhow!(e))),
        (Ok(()), None) => Ok(()),
    };
    (session, ended)
}

struct TeleopWindow {
    display: OwnedDisplayHandle,
    session: Option<TeleopSession>,
    gamepads: Gamepads,
    layout: FrameLayout,
    options: WindowOptions,
    pending: Vec<SessionEvent>,
    held: BTreeSet<Key>,
    window: Option<Arc<Window>>,
    presenter: Option<Presenter>,
    /// (time of the next session tick, tick period).
    clock: Option<(Instant, Duration)>,
    next_redraw: Instant,
    error: Option<anyhow::Error>,
}

impl TeleopWindow {
    fn session(&mut self) -> &mut TeleopSession {
        self.session.as_mut().expect("the session is kept through the event loop")
    }

    fn fail(&mut self, event_loop: &ActiveEventLoop, error: anyhow::Error) {
        self.error = Some(error);
        event_loop.exit();
    }

    fn open(&mut self, event_loop: &ActiveEventLoop) -> anyhow::Result<()> {
        let attrs = Window::default_attributes()
            .with_title("cavenav teleop")
            .with_inner_size(PhysicalSize::new(self.layout.width, self.layout.height));
        let window = Arc::new(event_loop.create_window(attrs)?);
        let mut desc = wgpu::InstanceDescriptor::new_with_display_handle(Box::new(self.display.clone()));
        desc.backends = wgpu::Backends::from_env().unwrap_or(wgpu::Backends::VULKAN | wgpu::Backends::GL);
        desc.flags = wgpu::InstanceFlags::from_build_config().with_env();
        let instance = wgpu::Instance::new(desc);
        let presenter = Presenter::new(&instance, window.clone(), (self.layout.width, self.layout.height))?;
        let notice = format!("window open ({}x{}, {})", self.layout.width, self.layout.height, presenter.adapter);
        self.session().notice(notice);
        let gamepad_notice = self.gamepads.notice().to_string();
        self.session().notice(gamepad_notice);
        self.presenter = Some(presenter);
        self.window = Some(window);
        Ok(())
    }

    /// Runs the session ticks that are due; the events that arrived go to the first of them.
    fn advance(&mut self, event_loop: &ActiveEventLoop) {
        self.gamepads.poll(&mut self.pending);
        let now = Instant::now();
        let period = Duration::from_secs_f64(self.session().tick_seconds());
        let (mut due, period) = *self.clock.get_or_insert((now, period));
        let mut ran = 0;
        while due <= now && ran < MAX_CATCH_UP {
            if let Some(limit) = self.options.quit_after_ticks
                && self.session().tick() >= limit
            {
                self.pending.push(SessionEvent::Quit);
            }
            let events = std::mem::take(&mut self.pending);
            if let Err(e) = self.session().slot(&events) {
                self.fail(event_loop, e.into());
                return;
            }
            due += period;
            ran += 1;
        }
        if due <= now {
            due = now + period;
        }
        self.clock = Some((due, period));
        for notice in self.session().take_new_notices() {
            eprintln!("{notice}");
        }
        if self.session().is_over() {
            event_loop.exit();
        }
    }
}

impl ApplicationHandler for TeleopWindow {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.window.is_none()
            && let Err(e) = self.open(event_loop)
        {
            self.fail(event_loop, e);
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        match event {
            WindowEvent::CloseRequested => self.pending.push(SessionEvent::Quit),
            WindowEvent::KeyboardInput { event, .. } if !event.repeat => {
                if let Some(key) = map_key(event.physical_key) {
                    let pressed = event.state == ElementState::Pressed;
                    let changed = if pressed { self.held.insert(key) } else { self.held.remove(&key) };
                    if changed {
                        self.pending.push(SessionEvent::Key { key, pressed });
                    }
                }
            }
            WindowEvent::Focused(false) => {
                // Key-up events will not come while unfocused: let go of everything now.
                for key in std::mem::take(&mut self.held) {
                    self.pending.push(SessionEvent::Key { key, pressed: false });
                }
            }
            WindowEvent::Resized(size) => {
                if let Some(p) = &mut self.presenter {
                    p.resize(size.width, size.height);
                }
            }
            WindowEvent::RedrawRequested => {
                let frame = compose(self.session.as_ref().expect("session"), &self.layout);
                if let Some(p) = &mut self.presenter
                    && let Err(e) = p.present(&frame)
                {
                    self.fail(event_loop, e);
                }
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        if self.window.is_none() || self.error.is_some() {
            return;
        }
        self.advance(event_loop);
        let now = Instant::now();
        if now >= self.next_redraw {
            if let Some(w) = &self.window {
                w.request_redraw();
            }
            self.next_redraw = (self.next_redraw + Duration::from_secs_f64(1.0 / FPS)).max(now);
        }
        let next_tick = self.clock.map_or(self.next_redraw, |(due, _)| due);
        event_loop.set_control_flow(ControlFlow::WaitUntil(next_tick.min(self.next_redraw)));
    }
}
