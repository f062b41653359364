//! Synthetic gilrs events through the mapping into actions, controls and a session
//! (feature `gamepad`). gilrs' event codes are opaque; its serde support builds them.
#![cfg(feature = "gamepad")]

mod common;

use cavenav_core::Action;
use cavenav_teleop::{map_gilrs_event, Control, InputMapper, RecordingState, SessionEvent, Takeover};
use gilrs::{Axis, Button, EventType};

/// An evdev code as gilrs reports it on Linux (the value does not matter to cavenav).
fn code() -> gilrs::ev::Code {
    serde_json::from_value(serde_json::json!({ "kind": 1, "code": 304 })).expect("gilrs' Code deserialises")
}

fn map(pad: u32, event: EventType) -> Option<SessionEvent> {
    map_gilrs_event(pad, &event, || "synthetic pad".to_string())
}

#[test]
fn gilrs_buttons_and_axes_become_actions_and_controls() {
    let mut m = InputMapper::new();
    let connected = map(2, EventType::Connected).unwrap();
    assert_eq!(connected, SessionEvent::PadConnected { pad: 2, name: "synthetic pad".into() });
    m.apply(&connected);
    // The stick pushed up drives forward; left wins over forward.
    m.apply(&map(2, EventType::AxisChanged(Axis::LeftStickY, 0.8, code())).unwrap());
    assert_eq!(m.drive(), Some(Action::Forward));
    m.apply(&map(2, EventType::AxisChanged(Axis::LeftStickX, -0.7, code())).unwrap());
    assert_eq!(m.drive(), Some(Action::Left));
    m.apply(&map(2, EventType::AxisChanged(Axis::LeftStickX, 0.0, code())).unwrap());
    m.apply(&map(2, EventType::AxisChanged(Axis::LeftStickY, 0.0, code())).unwrap());
    assert_eq!(m.drive(), None);
    // The d-pad drives while held.
    m.apply(&map(2, EventType::ButtonPressed(Button::DPadRight, code())).unwrap());
    assert_eq!(m.drive(), Some(Action::Right));
    m.apply(&map(2, EventType::ButtonReleased(Button::DPadRight, code())).unwrap());
    assert_eq!(m.drive(), None);
    // The five controls.
    let control = |m: &mut InputMapper, b: Button| {
        let c = m.apply(&map(2, EventType::ButtonPressed(b, code())).unwrap());
        m.apply(&map(2, EventType::ButtonReleased(b, code())).unwrap());
        c
    };
    assert_eq!(control(&mut m, Button::South), Some(Control::ToggleRecording));
    assert_eq!(control(&mut m, Button::West), Some(Control::Train));
    assert_eq!(control(&mut m, Button::North), Some(Control::ToggleAutonomous));
    assert_eq!(control(&mut m, Button::RightTrigger), Some(Control::SaveModel));
    assert_eq!(control(&mut m, Button::LeftTrigger), Some(Control::LoadModel));
    // Unbound inputs map to nothing.
    assert_eq!(map(2, EventType::ButtonPressed(Button::Mode, code())), None);
    assert_eq!(map(2, EventType::AxisChanged(Axis::LeftZ, 1.0, code())), None);
    assert_eq!(map(2, EventType::Dropped), None);
}

#[test]
fn a_gilrs_disconnect_mid_recording_pauses_the_session() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = common::session(&dir.path().join("d"), Takeover::WhenReady, None);
    let events: Vec<SessionEvent> = [
        EventType::Connected,
        EventType::ButtonPressed(Button::South, code()),
        EventType::ButtonReleased(Button::South, code()),
        EventType::ButtonPressed(Button::DPadUp, code()),
    ]
    .into_iter()
    .filter_map(|e| map(0, e))
    .collect();
    s.slot(&events).unwrap();
    for _ in 0..4 {
        s.slot(&[]).unwrap();
    }
    assert_eq!((s.status().recording, s.status().steps), (RecordingState::On, 5));
    s.slot(&[map(0, EventType::Disconnected).unwrap()]).unwrap();
    s.slot(&[]).unwrap();
    let status = s.status();
    assert_eq!(status.recording, RecordingState::Paused);
    assert_eq!((status.steps, status.training_frames), (5, 5), "stopped driving, kept every frame");
    assert!(s.notices().any(|n| n.contains("disconnected") && n.contains("PAUSED")));
}
