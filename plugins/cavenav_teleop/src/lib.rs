#![doc = include_str!("../README.md")]

mod controls;
mod gamepad;
pub mod hud;
mod input;
mod mapper;
mod plugin;
mod session;
mod trace;
mod trace_check;
mod trainer;

pub use controls::{key_binding, legend, pad_axis_drive, pad_button_binding, Binding, Control, AXIS_THRESHOLD};
#[cfg(feature = "gamepad")]
pub use gamepad::map_gilrs_event;
pub use gamepad::Gamepads;
pub use input::{Key, PadAxis, PadButton, SessionEvent};
pub use mapper::InputMapper;
pub use plugin::{
    collect_training_frames, decide_teleop, extend_endless_plan, EndlessPlan, TeleopCommand, TeleopDriven,
    TeleopPlugin, TeleopSystems, TELEOP,
};
pub use session::{
    load_fitting, RecordingState, SessionConfig, SessionDriver, SessionError, SessionStatus, SessionSummary,
    SessionView, Takeover, TeleopSession,
};
pub use trace::{
    Trace, TraceError, TraceHeader, TraceRecord, TraceSession, TraceWriter, MAX_TRACE_BYTES, MAX_TRACE_LINE,
    TRACE_FORMAT, TRACE_VERSION,
};
pub use trace_check::{MAX_SESSION_EPISODES, MAX_TRACE_TICK};
pub use trainer::{train_press, BackgroundTrainer, EpochReport, TrainSettings, TrainingResult, TrainingSet};

/// The usual imports for running a teleop session.
pub mod prelude {
    pub use crate::{
        Gamepads, InputMapper, Key, SessionConfig, SessionDriver, SessionEvent, TeleopPlugin, TeleopSession, Trace,
        TraceWriter,
    };
}
