//! From events to intent: which keys, buttons and axes are held (per gamepad), the drive
//! direction they ask for, and the controls pressed.

use std::collections::{BTreeMap, BTreeSet};

use cavenav_core::Action;

use crate::controls::{key_binding, pad_axis_drive, pad_button_binding, Binding, Control};
use crate::{Key, PadAxis, PadButton, SessionEvent};

/// The held state of one gamepad.
#[derive(Clone, Debug, Default, PartialEq)]
struct PadState {
    buttons: BTreeSet<PadButton>,
    axes: [f32; PadAxis::ALL.len()],
}

/// Turns [`SessionEvent`]s into the drive direction held now and the controls pressed.
///
/// A control fires once when its key or button goes down (a repeated "down" while held does
/// not fire again). A gamepad that disconnects lets go of everything it held.
#[derive(Clone, Debug, Default)]
pub struct InputMapper {
    keys: BTreeSet<Key>,
    pads: BTreeMap<u32, PadState>,
}

impl InputMapper {
    /// Nothing held.
    pub fn new() -> Self {
        Self::default()
    }

    /// Takes in one event; returns the control it pressed, if any.
    pub fn apply(&mut self, event: &SessionEvent) -> Option<Control> {
        match *event {
            SessionEvent::Key { key, pressed } => {
                let was_held = if pressed { !self.keys.insert(key) } else { !self.keys.remove(&key) };
                match key_binding(key) {
                    Binding::Control(c) if pressed && !was_held => Some(c),
                    _ => None,
                }
            }
            SessionEvent::PadConnected { pad, .. } => {
                self.pads.entry(pad).or_default();
                None
            }
            SessionEvent::PadDisconnected { pad } => {
                self.pads.remove(&pad);
                None
            }
            SessionEvent::PadButton { pad, button, pressed } => {
                let state = self.pads.entry(pad).or_default();
                let was_held = if pressed { !state.buttons.insert(button) } else { !state.buttons.remove(&button) };
                match pad_button_binding(button) {
                    Some(Binding::Control(c)) if pressed && !was_held => Some(c),
                    _ => None,
                }
            }
            SessionEvent::PadAxis { pad, axis, value } => {
                let value = if value.is_finite() { value.clamp(-1.0, 1.0) } else { 0.0 };
                self.pads.entry(pad).or_default().axes[axis.index()] = value;
                None
            }
            SessionEvent::TrainingDone { .. } => None,
            SessionEvent::Quit => Some(Control::Quit),
        }
    }

    /// The drive direction asked for now, as the authors read their keys: left if any input
    /// asks for left, else right, else forward; `None` when nothing drives.
    pub fn drive(&self) -> Option<Action> {
        let mut wanted = BTreeSet::new();
        for key in &self.keys {
            if let Binding::Drive(a) = key_binding(*key) {
                wanted.insert(a.label());
            }
        }
        for pad in self.pads.values() {
            for button in &pad.buttons {
                if let Some(Binding::Drive(a)) = pad_button_binding(*button) {
                    wanted.insert(a.label());
                }
            }
            for axis in PadAxis::ALL {
                if let Some(a) = pad_axis_drive(axis, pad.axes[axis.index()]) {
                    wanted.insert(a.label());
                }
            }
        }
        [Action::Left, Action::Right, Action::Forward].into_iter().find(|a| wanted.contains(&a.label()))
    }

    /// Gamepads known to be connected, by id.
    pub fn pads(&self) -> impl Iterator<Item = u32> + '_ {
        self.pads.keys().copied()
    }

    /// Lets go of everything (the window lost focus: its key-up events will not come).
    pub fn release_keys(&mut self) {
        self.keys.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(key: Key, pressed: bool) -> SessionEvent {
        SessionEvent::Key { key, pressed }
    }

    #[test]
    fn held_keys_drive_with_the_authors_priority() {
        let mut m = InputMapper::new();
        assert_eq!(m.drive(), None, "idle: nothing drives");
        m.apply(&key(Key::W, true));
        assert_eq!(m.drive(), Some(Action::Forward));
        m.apply(&key(Key::D, true));
        assert_eq!(m.drive(), Some(Action::Right), "a turn wins over forward");
        m.apply(&key(Key::A, true));
        assert_eq!(m.drive(), Some(Action::Left), "left wins over right");
        m.apply(&key(Key::A, false));
        m.apply(&key(Key::D, false));
        assert_eq!(m.drive(), Some(Action::Forward));
        m.apply(&key(Key::W, false));
        assert_eq!(m.drive(), None);
    }

    #[test]
    fn a_control_fires_once_per_press() {
        let mut m = InputMapper::new();
        assert_eq!(m.apply(&key(Key::R, true)), Some(Control::ToggleRecording));
        assert_eq!(m.apply(&key(Key::R, true)), None, "still held");
        assert_eq!(m.apply(&key(Key::R, false)), None);
        assert_eq!(m.apply(&key(Key::R, true)), Some(Control::ToggleRecording));
        assert_eq!(m.apply(&key(Key::W, true)), None, "drive keys are not controls");
        assert_eq!(m.apply(&SessionEvent::Quit), Some(Control::Quit));
    }

    #[test]
    fn a_disconnected_pad_lets_go() {
        let mut m = InputMapper::new();
        m.apply(&SessionEvent::PadConnected { pad: 3, name: "pad".into() });
        m.apply(&SessionEvent::PadAxis { pad: 3, axis: PadAxis::LeftStickX, value: -0.9 });
        assert_eq!(m.drive(), Some(Action::Left));
        m.apply(&SessionEvent::PadDisconnected { pad: 3 });
        assert_eq!(m.drive(), None);
        assert_eq!(m.pads().count(), 0);
    }

    #[test]
    fn bad_axis_values_are_centred() {
        let mut m = InputMapper::new();
        m.apply(&SessionEvent::PadAxis { pad: 0, axis: PadAxis::LeftStickY, value: f32::NAN });
        assert_eq!(m.drive(), None);
        m.apply(&SessionEvent::PadAxis { pad: 0, axis: PadAxis::LeftStickY, value: 7.0 });
        assert_eq!(m.drive(), Some(Action::Forward));
    }
}
