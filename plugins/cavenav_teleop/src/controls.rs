//! What the inputs mean: the three drive directions and the paper's five controls, and the
//! default bindings of the keyboard and the gamepad.

use cavenav_core::Action;

use crate::{Key, PadAxis, PadButton};

/// The paper's five controls, plus quitting.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Control {
    /// Recording on or off.
    ToggleRecording,
    /// Stop recording and train one epoch on the data so far (in the background).
    Train,
    /// Autonomous driving (the network) on or off.
    ToggleAutonomous,
    /// Save the network.
    SaveModel,
    /// Load the saved network.
    LoadModel,
    /// End the session.
    Quit,
}

impl Control {
    /// Every control, in legend order.
    pub const ALL: [Control; 6] = [
        Control::ToggleRecording,
        Control::Train,
        Control::ToggleAutonomous,
        Control::SaveModel,
        Control::LoadModel,
        Control::Quit,
    ];

    /// Short description for the legend.
    pub fn describe(self) -> &'static str {
        match self {
            Control::ToggleRecording => "record on/off",
            Control::Train => "train 1 epoch",
            Control::ToggleAutonomous => "autonomous on/off",
            Control::SaveModel => "save model",
            Control::LoadModel => "load model",
            Control::Quit => "quit",
        }
    }
}

/// What a key or button does.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Binding {
    /// Held: drive this way (one action per tick).
    Drive(Action),
    /// Pressed: this control, once.
    Control(Control),
}

/// The keyboard's bindings (the authors' keys: W/A/D drive, R, E, F, L, K; arrows drive too).
pub fn key_binding(key: Key) -> Binding {
    match key {
        Key::W | Key::ArrowUp => Binding::Drive(Action::Forward),
        Key::A | Key::ArrowLeft => Binding::Drive(Action::Left),
        Key::D | Key::ArrowRight => Binding::Drive(Action::Right),
        Key::R => Binding::Control(Control::ToggleRecording),
        Key::E => Binding::Control(Control::Train),
        Key::F => Binding::Control(Control::ToggleAutonomous),
        Key::L => Binding::Control(Control::SaveModel),
        Key::K => Binding::Control(Control::LoadModel),
        Key::Escape => Binding::Control(Control::Quit),
    }
}

/// The gamepad's button bindings: the d-pad drives; A records, X trains, Y toggles autonomous,
/// RB saves, LB loads (Xbox names; South, West, North, RightTrigger, LeftTrigger in gilrs').
pub fn pad_button_binding(button: PadButton) -> Option<Binding> {
    Some(match button {
        PadButton::DPadUp => Binding::Drive(Action::Forward),
        PadButton::DPadLeft => Binding::Drive(Action::Left),
        PadButton::DPadRight => Binding::Drive(Action::Right),
        PadButton::South => Binding::Control(Control::ToggleRecording),
        PadButton::West => Binding::Control(Control::Train),
        PadButton::North => Binding::Control(Control::ToggleAutonomous),
        PadButton::RightTrigger => Binding::Control(Control::SaveModel),
        PadButton::LeftTrigger => Binding::Control(Control::LoadModel),
        _ => return None,
    })
}

/// A stick or d-pad axis counts as pushed beyond this magnitude.
pub const AXIS_THRESHOLD: f32 = 0.5;

/// The drive direction an axis value asks for: the left stick and the d-pad axes drive (up:
/// forward, left/right: turn); other axes drive nothing.
pub fn pad_axis_drive(axis: PadAxis, value: f32) -> Option<Action> {
    match axis {
        PadAxis::LeftStickX | PadAxis::DPadX if value <= -AXIS_THRESHOLD => Some(Action::Left),
        PadAxis::LeftStickX | PadAxis::DPadX if value >= AXIS_THRESHOLD => Some(Action::Right),
        PadAxis::LeftStickY | PadAxis::DPadY if value >= AXIS_THRESHOLD => Some(Action::Forward),
        _ => None,
    }
}

/// The legend shown on screen and printed at start: one line per binding group.
pub fn legend() -> Vec<String> {
    let keys = |c: Control| match c {
        Control::ToggleRecording => "R / pad A",
        Control::Train => "E / pad X",
        Control::ToggleAutonomous => "F / pad Y",
        Control::SaveModel => "L / pad RB",
        Control::LoadModel => "K / pad LB",
        Control::Quit => "Esc",
    };
    let mut lines = vec![
        "W/Up, stick/d-pad up   forward".to_string(),
        "A/Left, stick left     turn left".to_string(),
        "D/Right, stick right   turn right".to_string(),
    ];
    lines.extend(Control::ALL.iter().map(|&c| format!("{:<22} {}", keys(c), c.describe())));
    lines
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_authors_keys_are_bound() {
        assert_eq!(key_binding(Key::W), Binding::Drive(Action::Forward));
        assert_eq!(key_binding(Key::A), Binding::Drive(Action::Left));
        assert_eq!(key_binding(Key::D), Binding::Drive(Action::Right));
        assert_eq!(key_binding(Key::R), Binding::Control(Control::ToggleRecording));
        assert_eq!(key_binding(Key::E), Binding::Control(Control::Train));
        assert_eq!(key_binding(Key::F), Binding::Control(Control::ToggleAutonomous));
        assert_eq!(key_binding(Key::L), Binding::Control(Control::SaveModel));
        assert_eq!(key_binding(Key::K), Binding::Control(Control::LoadModel));
    }

    #[test]
    fn every_control_has_a_pad_button_and_a_legend_line() {
        let bound: Vec<Control> =
            [PadButton::South, PadButton::West, PadButton::North, PadButton::RightTrigger, PadButton::LeftTrigger]
                .iter()
                .filter_map(|&b| match pad_button_binding(b) {
                    Some(Binding::Control(c)) => Some(c),
                    _ => None,
                })
                .collect();
        assert_eq!(bound, &Control::ALL[..5]);
        assert_eq!(legend().len(), 3 + Control::ALL.len());
    }

    #[test]
    fn axes_need_a_firm_push() {
        assert_eq!(pad_axis_drive(PadAxis::LeftStickX, -0.49), None);
        assert_eq!(pad_axis_drive(PadAxis::LeftStickX, -0.8), Some(Action::Left));
        assert_eq!(pad_axis_drive(PadAxis::DPadX, 1.0), Some(Action::Right));
        assert_eq!(pad_axis_drive(PadAxis::LeftStickY, 0.9), Some(Action::Forward));
        assert_eq!(pad_axis_drive(PadAxis::LeftStickY, -0.9), None, "no reverse: the policy never reverses");
        assert_eq!(pad_axis_drive(PadAxis::RightStickX, -1.0), None);
    }
}
