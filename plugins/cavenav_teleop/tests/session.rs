//! Teleop sessions driven by scripted events: recording, training in the background,
//! autonomous driving, gamepad disconnects, exact replay.

mod common;

use std::time::Duration;

use cavenav_core::Preset;
use cavenav_policy::{ModelConfig, PolicyNet};
use cavenav_recorder::Dataset;
use cavenav_teleop::{
    Key, PadAxis, PadButton, RecordingState, SessionEvent, Takeover, TeleopSession, Trace, TraceRecord,
};
use common::{files, key, session};

/// Runs `n` slots with no event.
fn idle(s: &mut TeleopSession, n: usize) {
    for _ in 0..n {
        s.slot(&[]).unwrap();
    }
}

/// Holds `k` for `n` slots (pressed at the first, released after the last).
fn hold(s: &mut TeleopSession, k: Key, n: usize) {
    s.slot(&[key(k, true)]).unwrap();
    idle(s, n - 1);
    s.slot(&[key(k, false)]).unwrap();
}

fn press(s: &mut TeleopSession, k: Key) {
    s.slot(&[key(k, true), key(k, false)]).unwrap();
}

#[test]
fn a_live_session_replays_to_a_byte_identical_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let (live_data, replay_data, trace_path) =
        (dir.path().join("live"), dir.path().join("replay"), dir.path().join("t.jsonl"));
    let mut s = session(&live_data, Takeover::WhenReady, Some(trace_path.clone()));
    // Record 30 steps forward and 10 turning right, as a person would.
    press(&mut s, Key::R);
    assert_eq!(s.status().recording, RecordingState::On);
    hold(&mut s, Key::W, 30);
    hold(&mut s, Key::D, 10);
    assert_eq!(s.status().steps, 40, "one action per tick while a key is held; none while idle");
    assert_eq!(s.status().training_frames, 40);
    // Train: recording stops, the window would keep drawing while the thread works.
    press(&mut s, Key::E);
    assert_eq!(s.status().recording, RecordingState::Off);
    assert_eq!(s.status().training, Some(1));
    let mut waited = 0;
    while s.status().training.is_some() {
        std::thread::sleep(Duration::from_millis(2));
        s.slot(&[]).unwrap();
        waited += 1;
        assert!(waited < 20_000, "training never finished");
    }
    assert!(s.status().last_loss.is_some());
    assert_eq!(s.status().steps, 40, "the world waited while nobody drove");
    // The network drives for a while, recorded; then the person drives to the end.
    s.slot(&[key(Key::F, true), key(Key::F, false), key(Key::R, true), key(Key::R, false)]).unwrap();
    idle(&mut s, 25);
    press(&mut s, Key::F);
    s.slot(&[key(Key::W, true)]).unwrap();
    let mut ticks = 0;
    while s.status().episodes_ended == 0 {
        s.slot(&[]).unwrap();
        ticks += 1;
        assert!(ticks < 2_000, "the episode never ended");
    }
    s.slot(&[key(Key::W, false)]).unwrap();
    press(&mut s, Key::Escape);
    assert!(s.is_over());
    let live = s.finish().unwrap();
    assert_eq!(live.episodes_written, 1);

    // Replay the trace: same events at the same ticks, training taken over at the same tick.
    let trace = Trace::load(&trace_path).unwrap();
    assert!(trace.records.iter().any(|r| matches!(r.event, SessionEvent::TrainingDone { round: 1 })));
    let mut r = session(&replay_data, Takeover::AsTraced, None);
    let mut next = 0;
    while !r.is_over() && next < trace.records.len() {
        let mut events = Vec::new();
        while next < trace.records.len() && trace.records[next].tick == r.tick() {
            events.push(trace.records[next].event.clone());
            next += 1;
        }
        r.slot(&events).unwrap();
    }
    let replayed = r.finish().unwrap();
    assert_eq!(replayed, live);
    let (a, b) = (files(&live_data), files(&replay_data));
    assert!(!a.is_empty());
    assert_eq!(a.iter().map(|f| &f.0).collect::<Vec<_>>(), b.iter().map(|f| &f.0).collect::<Vec<_>>());
    assert!(a == b, "the replay wrote different bytes");
    let dataset = Dataset::open(&live_data).unwrap();
    assert_eq!(dataset.total_frames(), live.frames_written);
    assert!(live.frames_written > 40, "the autonomous and final frames are recorded too");
}

#[test]
fn a_gamepad_disconnect_while_recording_pauses_and_loses_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = session(&dir.path().join("d"), Takeover::WhenReady, None);
    s.slot(&[
        SessionEvent::PadConnected { pad: 0, name: "test pad".into() },
        SessionEvent::PadButton { pad: 0, button: PadButton::South, pressed: true },
        SessionEvent::PadButton { pad: 0, button: PadButton::South, pressed: false },
        SessionEvent::PadAxis { pad: 0, axis: PadAxis::LeftStickY, value: 1.0 },
    ])
    .unwrap();
    idle(&mut s, 9);
    assert_eq!((s.status().recording, s.status().steps, s.status().pads), (RecordingState::On, 10, 1));
    // The pad goes away mid-recording.
    s.slot(&[SessionEvent::PadDisconnected { pad: 0 }]).unwrap();
    let status = s.status();
    assert_eq!(status.recording, RecordingState::Paused);
    assert_eq!((status.pads, status.steps), (0, 10), "the stick it held is let go: the world waits");
    assert_eq!((status.episode_frames, status.training_frames), (10, 10), "nothing recorded is lost");
    assert!(s.notices().any(|n| n.contains("PAUSED")), "{:?}", s.notices().collect::<Vec<_>>());
    idle(&mut s, 5);
    assert_eq!(s.status().steps, 10);
    // It comes back: recording resumes.
    s.slot(&[SessionEvent::PadConnected { pad: 0, name: "test pad".into() }]).unwrap();
    assert_eq!(s.status().recording, RecordingState::On);
    assert!(s.notices().any(|n| n.contains("resumed")));
}

#[test]
fn controls_report_what_they_cannot_do() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d");
    let mut s = session(&data, Takeover::WhenReady, None);
    press(&mut s, Key::E);
    assert!(s.notices().any(|n| n.contains("nothing to train on")));
    press(&mut s, Key::K);
    assert!(s.notices().any(|n| n.contains("model NOT loaded")), "no saved model yet");
    press(&mut s, Key::L);
    assert!(data.with_extension("safetensors").is_file());
    press(&mut s, Key::K);
    assert!(s.notices().any(|n| n.starts_with("model loaded")));
    // A model of another config at the load path: refused, the session goes on.
    let other = ModelConfig { image_width: 32, image_height: 32, ..ModelConfig::paper() };
    let net =
        PolicyNet::init(&ModelConfig { conv_filters: vec![], head_widths: vec![4], lidar_widths: vec![], ..other }, 0)
            .unwrap();
    net.save(data.with_extension("safetensors"), &Default::default()).unwrap();
    press(&mut s, Key::K);
    let last = s.notices().last().unwrap().to_string();
    assert!(last.contains("NOT loaded") && last.contains("camera width"), "{last}");
    assert!(!s.is_over());
}

#[test]
fn a_network_of_another_config_cannot_start_a_session() {
    let dir = tempfile::tempdir().unwrap();
    let preset = Preset::paper();
    let mut config = common_config(&dir.path().join("d"));
    config.net = PolicyNet::init(
        &ModelConfig {
            lidar_rays: 8,
            conv_filters: vec![],
            head_widths: vec![4],
            lidar_widths: vec![],
            ..ModelConfig::paper()
        },
        0,
    )
    .unwrap();
    let err = TeleopSession::start(common::sim_app(&preset), config).unwrap_err().to_string();
    assert!(err.contains("LiDAR rays: model 8, preset 20"), "{err}");
}

#[test]
fn a_trace_that_does_not_fit_the_session_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut s = session(&dir.path().join("d"), Takeover::AsTraced, None);
    let records = [TraceRecord { tick: 0, event: SessionEvent::TrainingDone { round: 1 } }];
    let err = s.slot(&[records[0].event.clone()]).unwrap_err().to_string();
    assert!(err.contains("tick 0") && err.contains("none was started"), "{err}");
}

fn common_config(data: &std::path::Path) -> cavenav_teleop::SessionConfig {
    cavenav_teleop::SessionConfig {
        preset: Preset::paper(),
        suite: cavenav_world::Suite {
            name: "room".into(),
            seed_name: None,
            source: cavenav_world::MapSource::Fixed(common::room()),
            max_steps: 400,
        },
        seed: 5,
        episodes: None,
        driver: cavenav_teleop::SessionDriver::Person,
        data: data.to_path_buf(),
        net: common::tiny_net(1),
        model_file: data.with_extension("safetensors"),
        train: Default::default(),
        takeover: Takeover::WhenReady,
        trace: None,
    }
}
