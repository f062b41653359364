//! A small world for session tests: a walled room, the agent at the left, the goal at the
//! right, and a tiny network that trains in milliseconds.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

use bevy_app::App;
use cavenav_core::{CaveMap, Cell, CorePlugin, Preset};
use cavenav_policy::{InputNormalization, ModelConfig, PolicyNet};
use cavenav_teleop::{
    Key, SessionConfig, SessionDriver, SessionEvent, Takeover, TeleopSession, TraceSession, TraceWriter, TrainSettings,
};
use cavenav_world::{MapSource, Suite};
use glam::{UVec2, Vec2};

/// A 30 x 20 room with walls around, start at (4.5, 10), goal cell (26, 10).
pub fn room() -> CaveMap {
    let mut map = CaveMap::filled(30, 20, Cell::Free);
    for x in 0..30 {
        map.set(x, 0, Cell::Wall);
        map.set(x, 19, Cell::Wall);
    }
    for y in 0..20 {
        map.set(0, y, Cell::Wall);
        map.set(29, y, Cell::Wall);
    }
    map.set_goal(UVec2::new(26, 10));
    map.start = Vec2::new(4.5, 10.5);
    map.start_heading_deg = 0.0;
    map
}

/// A network of the paper's inputs with one tiny hidden layer.
pub fn tiny_net(seed: u64) -> PolicyNet {
    let config = ModelConfig {
        name: "tiny".into(),
        conv_filters: vec![],
        lidar_widths: vec![],
        head_widths: vec![4],
        ..ModelConfig::paper()
    };
    let mut net = PolicyNet::init(&config, seed).unwrap();
    net.set_normalization(InputNormalization { image_divisor: 255.0, lidar_divisor: 13.3 }).unwrap();
    net
}

/// The App a session runs in: the simulation's plugins without the scripted drivers.
pub fn sim_app(preset: &Preset) -> App {
    let mut app = App::new();
    app.insert_resource(preset.clone());
    app.add_plugins((
        CorePlugin,
        cavenav_world::EpisodesPlugin,
        cavenav_sensors::SensorsPlugin,
        cavenav_physics::PhysicsPlugin,
        cavenav_judge::JudgePlugin,
    ));
    app
}

/// The settings a trace of these sessions records.
pub fn trace_session() -> TraceSession {
    TraceSession {
        preset: "paper".into(),
        suite: "room".into(),
        seed: 5,
        episodes: None,
        model: None,
        train_seed: 1,
        learning_rate: 0.01,
        memory: false,
    }
}

/// A person's session in the room, recording into `data`.
pub fn session(data: &Path, takeover: Takeover, trace: Option<PathBuf>) -> TeleopSession {
    let preset = Preset::paper();
    let suite = Suite { name: "room".into(), seed_name: None, source: MapSource::Fixed(room()), max_steps: 400 };
    let trace = trace.map(|p| TraceWriter::create(&p, trace_session()).unwrap());
    let config = SessionConfig {
        preset: preset.clone(),
        suite,
        seed: 5,
        episodes: None,
        driver: SessionDriver::Person,
        data: data.to_path_buf(),
        net: tiny_net(1),
        model_file: data.with_extension("safetensors"),
        train: TrainSettings { learning_rate: 0.01, seed: 1 },
        takeover,
        trace,
    };
    TeleopSession::start(sim_app(&preset), config).unwrap()
}

/// A key press or release.
pub fn key(key: Key, pressed: bool) -> SessionEvent {
    SessionEvent::Key { key, pressed }
}

/// Every file under `dir`, with its bytes, in path order.
pub fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
            } else {
                out.push((path.strip_prefix(dir).unwrap().to_path_buf(), std::fs::read(&path).unwrap()));
            }
        }
    }
    out.sort();
    out
}
