//! Gamepads through gilrs (cargo feature `gamepad`): hot-plug, sticks, d-pad and buttons, as
//! [`SessionEvent`]s. gilrs failing to start is logged and the session goes on with the
//! keyboard; built without the feature, [`Gamepads`] delivers nothing and says so once.

use crate::SessionEvent;

/// The source of gamepad events of a session.
pub struct Gamepads {
    #[cfg(feature = "gamepad")]
    gilrs: Option<gilrs::Gilrs>,
    /// Pads connected before the first poll, announced on it.
    #[cfg(feature = "gamepad")]
    initial: Vec<SessionEvent>,
    notice: String,
}

impl std::fmt::Debug for Gamepads {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gamepads").field("notice", &self.notice).finish_non_exhaustive()
    }
}

impl Gamepads {
    /// Starts the backend. Never fails: without gamepad support, or when gilrs cannot start,
    /// the keyboard alone drives and [`Gamepads::notice`] says why.
    #[cfg(feature = "gamepad")]
    pub fn start() -> Self {
        match gilrs::Gilrs::new() {
            Ok(gilrs) => {
                let initial: Vec<SessionEvent> = gilrs
                    .gamepads()
                    .map(|(id, pad)| SessionEvent::PadConnected {
                        pad: usize::from(id) as u32,
                        name: pad.name().to_string(),
                    })
                    .collect();
                let notice = if initial.is_empty() {
                    "no gamepad connected: keyboard only (plug one in at any time)".to_string()
                } else {
                    format!("{} gamepad(s) connected", initial.len())
                };
                Self { gilrs: Some(gilrs), initial, notice }
            }
            Err(e) => {
                let notice = format!("gamepads unavailable ({e}): keyboard only");
                tracing::warn!("{notice}");
                Self { gilrs: None, initial: Vec::new(), notice }
            }
        }
    }

    /// Starts the backend: built without the `gamepad` feature, there is none.
    #[cfg(not(feature = "gamepad"))]
    pub fn start() -> Self {
        Self { notice: "built without gamepad support (cargo feature `gamepad`): keyboard only".into() }
    }

    /// What gamepad support this session has, in one sentence (show it once).
    pub fn notice(&self) -> &str {
        &self.notice
    }

    /// Appends every gamepad event since the last poll to `out`.
    pub fn poll(&mut self, out: &mut Vec<SessionEvent>) {
        #[cfg(feature = "gamepad")]
        {
            out.append(&mut self.initial);
            if let Some(gilrs) = &mut self.gilrs {
                while let Some(event) = gilrs.next_event() {
                    let pad = usize::from(event.id) as u32;
                    let name = || gilrs.gamepad(event.id).name().to_string();
                    if let Some(e) = map_gilrs_event(pad, &event.event, name) {
                        out.push(e);
                    }
                }
            }
        }
        #[cfg(not(feature = "gamepad"))]
        let _ = out;
    }
}

/// The session event of a gilrs event of pad `pad`; `name` gives the pad's name on connect.
/// Buttons and axes cavenav does not bind map to nothing.
#[cfg(feature = "gamepad")]
pub fn map_gilrs_event(pad: u32, event: &gilrs::EventType, name: impl FnOnce() -> String) -> Option<SessionEvent> {
    use gilrs::EventType;
    Some(match *event {
        EventType::ButtonPressed(b, _) => SessionEvent::PadButton { pad, button: map_button(b)?, pressed: true },
        EventType::ButtonReleased(b, _) => SessionEvent::PadButton { pad, button: map_button(b)?, pressed: false },
        EventType::AxisChanged(a, value, _) => SessionEvent::PadAxis { pad, axis: map_axis(a)?, value },
        EventType::Connected => SessionEvent::PadConnected { pad, name: name() },
        EventType::Disconnected => SessionEvent::PadDisconnected { pad },
        _ => return None,
    })
}

#[cfg(feature = "gamepad")]
fn map_button(b: gilrs::Button) -> Option<crate::PadButton> {
    use crate::PadButton as P;
    use gilrs::Button as G;
    Some(match b {
        G::South => P::South,
        G::East => P::East,
        G::North => P::North,
        G::West => P::West,
        G::LeftTrigger => P::LeftTrigger,
        G::RightTrigger => P::RightTrigger,
        G::LeftTrigger2 => P::LeftTrigger2,
        G::RightTrigger2 => P::RightTrigger2,
        G::Select => P::Select,
        G::Start => P::Start,
        G::DPadUp => P::DPadUp,
        G::DPadDown => P::DPadDown,
        G::DPadLeft => P::DPadLeft,
        G::DPadRight => P::DPadRight,
        _ => return None,
    })
}

#[cfg(feature = "gamepad")]
fn map_axis(a: gilrs::Axis) -> Option<crate::PadAxis> {
    use crate::PadAxis as P;
    use gilrs::Axis as G;
    Some(match a {
        G::LeftStickX => P::LeftStickX,
        G::LeftStickY => P::LeftStickY,
        G::RightStickX => P::RightStickX,
        G::RightStickY => P::RightStickY,
        G::DPadX => P::DPadX,
        G::DPadY => P::DPadY,
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn without_a_backend_nothing_arrives_and_the_notice_says_why() {
        let mut pads = Gamepads::start();
        assert!(!pads.notice().is_empty());
        #[cfg(not(feature = "gamepad"))]
        {
            assert!(pads.notice().contains("built without gamepad support"), "{}", pads.notice());
            let mut out = Vec::new();
            pads.poll(&mut out);
            assert!(out.is_empty());
        }
        #[cfg(feature = "gamepad")]
        let _ = &mut pads;
    }
}
