//! The session's events: keys, gamepad buttons and axes, hot-plug, and the two events the
//! session itself logs so a trace replays exactly (a trained network taking over, quitting).
//!
//! These are cavenav's own types, independent of winit and gilrs: the window maps its keys
//! into [`Key`], the gamepad backend maps gilrs events into [`SessionEvent`], and a trace file
//! stores them as they are.

use serde::{Deserialize, Serialize};

/// The keys the session listens to (others are ignored before they get here).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Key {
    /// Drive forward.
    W,
    /// Turn left.
    A,
    /// Turn right.
    D,
    /// Arrow up: drive forward.
    ArrowUp,
    /// Arrow left: turn left.
    ArrowLeft,
    /// Arrow right: turn right.
    ArrowRight,
    /// Toggle recording.
    R,
    /// Stop recording and train one epoch.
    E,
    /// Toggle autonomous driving.
    F,
    /// Save the model.
    L,
    /// Load the model.
    K,
    /// Quit the session.
    Escape,
}

/// Gamepad buttons (gilrs' names; the d-pad is four buttons).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PadButton {
    /// Bottom face button (A on Xbox, cross on PlayStation).
    South,
    /// Right face button (B, circle).
    East,
    /// Top face button (Y, triangle).
    North,
    /// Left face button (X, square).
    West,
    /// Left shoulder (LB, L1).
    LeftTrigger,
    /// Right shoulder (RB, R1).
    RightTrigger,
    /// Left trigger (LT, L2).
    LeftTrigger2,
    /// Right trigger (RT, R2).
    RightTrigger2,
    /// Select / back / share.
    Select,
    /// Start / menu / options.
    Start,
    /// D-pad up.
    DPadUp,
    /// D-pad down.
    DPadDown,
    /// D-pad left.
    DPadLeft,
    /// D-pad right.
    DPadRight,
}

/// Gamepad axes, in `[-1, 1]`; sticks point up and right for positive values (gilrs' convention).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PadAxis {
    /// Left stick, left (-1) to right (+1).
    LeftStickX,
    /// Left stick, down (-1) to up (+1).
    LeftStickY,
    /// Right stick, left to right.
    RightStickX,
    /// Right stick, down to up.
    RightStickY,
    /// D-pad reported as an axis, left to right.
    DPadX,
    /// D-pad reported as an axis, down to up.
    DPadY,
}

impl PadAxis {
    /// All axes, in a fixed order (the index of [`PadAxis::index`]).
    pub const ALL: [PadAxis; 6] = [
        PadAxis::LeftStickX,
        PadAxis::LeftStickY,
        PadAxis::RightStickX,
        PadAxis::RightStickY,
        PadAxis::DPadX,
        PadAxis::DPadY,
    ];

    /// Position of the axis in [`PadAxis::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }
}

/// One event of a session, as the window, the gamepad backend or a trace delivers it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "snake_case", deny_unknown_fields)]
pub enum SessionEvent {
    /// A key went down or up (key repeat is not an event).
    Key {
        /// The key.
        key: Key,
        /// Down (true) or up.
        pressed: bool,
    },
    /// A gamepad appeared (at start, or plugged in).
    PadConnected {
        /// The backend's id of the pad.
        pad: u32,
        /// Its name, for people.
        #[serde(default)]
        name: String,
    },
    /// A gamepad went away.
    PadDisconnected {
        /// The backend's id of the pad.
        pad: u32,
    },
    /// A gamepad button went down or up.
    PadButton {
        /// The pad.
        pad: u32,
        /// The button.
        button: PadButton,
        /// Down (true) or up.
        pressed: bool,
    },
    /// A gamepad axis moved.
    PadAxis {
        /// The pad.
        pad: u32,
        /// The axis.
        axis: PadAxis,
        /// Its new value in `[-1, 1]`.
        value: f32,
    },
    /// Training round `round` finished and its result was taken (the new network took over, or
    /// its failure was reported). Logged by the session; replayed from a trace so the new
    /// weights drive from the same tick.
    TrainingDone {
        /// The training round, from 1.
        round: u32,
    },
    /// The window was closed (Escape arrives as a key).
    Quit,
}

impl SessionEvent {
    /// True for the events a person causes (not those the session logs itself).
    pub fn is_input(&self) -> bool {
        !matches!(self, SessionEvent::TrainingDone { .. })
    }
}
