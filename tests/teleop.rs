//! `cavenav teleop`: headless sessions (expert, trace replay), bad input, and the window under
//! Xvfb (only with `CAVENAV_XVFB_TEST=1`; skipped loudly otherwise).

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

use cavenav::window::{FrameLayout, TEXT};
use cavenav_core::{Camera, Lidar, Pose, Preset};
use cavenav_policy::{InputNormalization, ModelConfig, PolicyNet};
use cavenav_runs::draw::{camera_image, top_down, Overlay};

fn cavenav(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cavenav"))
        .args(args)
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .expect("the binary runs")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// Every file under `dir` with its bytes, in path order.
fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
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

/// A small network of the paper's inputs, saved as a checkpoint.
fn tiny_model(path: &Path, image_side: usize) {
    let config = ModelConfig {
        name: "tiny".into(),
        image_height: image_side,
        image_width: image_side,
        conv_filters: vec![],
        lidar_widths: vec![],
        head_widths: vec![4],
        ..ModelConfig::paper()
    };
    let mut net = PolicyNet::init(&config, 3).unwrap();
    net.set_normalization(InputNormalization { image_divisor: 255.0, lidar_divisor: 13.3 }).unwrap();
    net.save(path, &Default::default()).unwrap();
}

#[test]
fn a_headless_expert_session_records_what_collect_records_and_train_takes() {
    let dir = tempfile::tempdir().unwrap();
    let (data, collected) = (dir.path().join("teleop"), dir.path().join("collect"));
    let out = cavenav(&[
        "teleop",
        "--headless",
        "--driver",
        "expert",
        "--episodes",
        "2",
        "--suite",
        "test2",
        "--data",
        s(&data),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(String::from_utf8_lossy(&out.stdout).contains("recorded 2 episodes"));
    let out = cavenav(&["collect", "--suite", "test2", "--episodes", "2", "--envs", "1", "--out", s(&collected)]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(files(&data) == files(&collected), "the same seeds and driver record the same bytes");
    let config = dir.path().join("tiny.toml");
    std::fs::write(&config, "name = \"tiny\"\nconv_filters = []\nlidar_widths = []\nhead_widths = [4]\n").unwrap();
    let model = dir.path().join("m.safetensors");
    let out =
        cavenav(&["train", "--data", s(&data), "--model-config", s(&config), "--epochs", "1", "--out", s(&model)]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(model.is_file());
}

/// A scripted person: record, drive, train, let the network drive, quit.
fn scripted_trace(path: &Path, model: &Path) {
    let header = serde_json::json!({
        "format": "cavenav-teleop-trace", "version": 1,
        "session": {"preset": "paper", "suite": "test1", "seed": 3, "episodes": null,
                    "model": s(model), "train_seed": 0, "learning_rate": 0.01}
    });
    let key = |tick: u64, k: &str, pressed: bool| serde_json::json!({"tick": tick, "event": {"type": "key", "key": k, "pressed": pressed}});
    let lines = [
        header,
        key(0, "r", true),
        key(0, "r", false),
        key(1, "w", true),
        key(30, "w", false),
        key(30, "a", true),
        key(40, "a", false),
        key(41, "e", true),
        key(41, "e", false),
        serde_json::json!({"tick": 45, "event": {"type": "training_done", "round": 1}}),
        key(46, "f", true),
        key(46, "r", true),
        key(80, "f", false),
        serde_json::json!({"tick": 81, "event": {"type": "quit"}}),
    ];
    let text: String = lines.iter().map(|l| format!("{l}\n")).collect();
    std::fs::write(path, text).unwrap();
}

#[test]
fn a_replayed_trace_records_a_byte_identical_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let (trace, again, model) =
        (dir.path().join("t.jsonl"), dir.path().join("t2.jsonl"), dir.path().join("m.safetensors"));
    tiny_model(&model, 64);
    scripted_trace(&trace, &model);
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let out = cavenav(&["teleop", "--trace", s(&trace), "--data", s(&a), "--save-trace", s(&again)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let log = stderr(&out);
    assert!(log.contains("training round 1 took over"), "{log}");
    let out = cavenav(&["teleop", "--headless", "--trace", s(&again), "--data", s(&b)]);
    assert!(out.status.success(), "{}", stderr(&out));
    let (fa, fb) = (files(&a), files(&b));
    assert!(fa.iter().any(|(p, _)| p.starts_with("meta")));
    assert!(fa == fb, "replaying the saved trace wrote other bytes");
    let first = std::fs::read_to_string(&trace).unwrap();
    let second = std::fs::read_to_string(&again).unwrap();
    assert_eq!(first.lines().count(), second.lines().count(), "{second}");
}

#[test]
fn bad_traces_maps_and_models_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("d");
    // A malformed trace, and one of another version.
    let bad = dir.path().join("bad.jsonl");
    std::fs::write(&bad, "{\"format\":\"cavenav-teleop-trace\",\"version\":1,\"session\":{\"preset\":\"paper\",\"suite\":\"test1\",\"seed\":0,\"episodes\":null,\"model\":null,\"train_seed\":0,\"learning_rate\":0.01}}\n{\"tick\":3,\"event\":{\"type\":\"jump\"}}\n").unwrap();
    let out = cavenav(&["teleop", "--trace", s(&bad), "--data", s(&data)]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("bad.jsonl, line 2"), "{}", stderr(&out));
    std::fs::write(&bad, "{\"format\":\"cavenav-teleop-trace\",\"version\":9}\n").unwrap();
    let out = cavenav(&["teleop", "--trace", s(&bad), "--data", s(&data)]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("version 9"), "{}", stderr(&out));
    // A map that does not load.
    let map = dir.path().join("broken.txt");
    std::fs::write(&map, "this is not a map\n").unwrap();
    let out = cavenav(&[
        "teleop",
        "--headless",
        "--driver",
        "expert",
        "--episodes",
        "1",
        "--map",
        s(&map),
        "--data",
        s(&data),
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("broken.txt"), "{}", stderr(&out));
    // A model of another config.
    let model = dir.path().join("small.safetensors");
    tiny_model(&model, 32);
    let out = cavenav(&[
        "teleop",
        "--headless",
        "--driver",
        "expert",
        "--episodes",
        "1",
        "--suite",
        "test1",
        "--model",
        s(&model),
        "--data",
        s(&data),
    ]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("camera width: model 32, preset 64"), "{}", stderr(&out));
    // No display and nobody to drive.
    let out = cavenav(&["teleop", "--suite", "test1", "--data", s(&data)]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("--driver expert or by --trace"), "{}", stderr(&out));
}

/// An X server for the test: the one in `DISPLAY`, or an Xvfb started here.
struct XServer {
    display: String,
    child: Option<Child>,
}

impl XServer {
    fn start() -> Self {
        if let Ok(display) = std::env::var("DISPLAY")
            && !display.is_empty()
        {
            return Self { display, child: None };
        }
        let display = format!(":{}", 90 + std::process::id() % 100);
        let child = Command::new("Xvfb")
            .args([display.as_str(), "-screen", "0", "1024x768x24", "-nolisten", "tcp"])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("CAVENAV_XVFB_TEST=1 needs Xvfb (apt-get install xvfb)");
        std::thread::sleep(Duration::from_millis(800));
        Self { display, child: Some(child) }
    }
}

impl Drop for XServer {
    fn drop(&mut self) {
        if let Some(child) = &mut self.child {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// A 24-bit ZPixmap XWD file as RGB rows.
fn parse_xwd(bytes: &[u8]) -> (u32, u32, Vec<[u8; 3]>) {
    let field = |i: usize| u32::from_be_bytes(bytes[i * 4..i * 4 + 4].try_into().unwrap());
    let (header, format, width, height) = (field(0) as usize, field(2), field(4), field(5));
    let (byte_order, bpp, bpl, ncolors) = (field(7), field(11), field(12) as usize, field(19) as usize);
    let masks = [field(14), field(15), field(16)];
    assert_eq!((format, bpp), (2, 32), "a 32-bit ZPixmap");
    let data = &bytes[header + ncolors * 12..];
    let mut pixels = Vec::with_capacity((width * height) as usize);
    for y in 0..height as usize {
        for x in 0..width as usize {
            let p: [u8; 4] = data[y * bpl + x * 4..y * bpl + x * 4 + 4].try_into().unwrap();
            let v = if byte_order == 0 { u32::from_le_bytes(p) } else { u32::from_be_bytes(p) };
            pixels.push(masks.map(|m| ((v & m) >> m.trailing_zeros()) as u8));
        }
    }
    (width, height, pixels)
}

#[test]
fn the_window_shows_the_offscreen_render_and_the_hud() {
    if std::env::var("CAVENAV_XVFB_TEST").as_deref() != Ok("1") {
        eprintln!("SKIPPED the Xvfb screenshot test: set CAVENAV_XVFB_TEST=1 (needs xvfb, x11-apps, Mesa)");
        return;
    }
    let x = XServer::start();
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_cavenav"))
        .args([
            "teleop",
            "--suite",
            "test2",
            "--seed",
            "4",
            "--data",
            s(&dir.path().join("d")),
            "--quit-after-ticks",
            "200",
        ])
        .env("DISPLAY", &x.display)
        .env_remove("WAYLAND_DISPLAY")
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let started = Instant::now();
    let mut log = String::new();
    loop {
        let line = lines.next().expect("the window opens").unwrap();
        log.push_str(&line);
        log.push('\n');
        if line.starts_with("window open") {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(60), "no window: {log}");
    }
    std::thread::sleep(Duration::from_millis(1500));
    let shot =
        Command::new("xwd").args(["-root", "-silent", "-display", &x.display]).output().expect("xwd (x11-apps) runs");
    assert!(shot.status.success(), "xwd: {}", String::from_utf8_lossy(&shot.stderr));
    for line in lines.map_while(Result::ok) {
        log.push_str(&line);
        log.push('\n');
    }
    assert!(child.wait().unwrap().success(), "{log}");
    let (width, _, screen) = parse_xwd(&shot.stdout);
    let at = |x: u32, y: u32| screen[(y * width + x) as usize];

    // The same state offscreen: episode 0 of test2 under seed 4, the agent at its start.
    let preset = Preset::paper();
    let suite = cavenav_runs::suites::resolve_suite("test2", &preset).unwrap();
    let setup = suite.setup(&preset, 4, 0).unwrap();
    let pose = Pose { position: setup.map.start, heading_deg: setup.map.start_heading_deg };
    let layout = FrameLayout::for_preset(&preset);
    let mut camera = Camera::default();
    cavenav_sensors::render_camera(&setup.map, &pose, &preset.camera, &mut camera).unwrap();
    let expected = camera_image(&camera, layout.camera_scale);
    let (ox, oy) = layout.camera_origin;
    let mismatched = expected.enumerate_pixels().filter(|(px, py, p)| at(ox + px, oy + py) != p.0).count();
    assert_eq!(mismatched, 0, "the first-person view differs from the offscreen render in {mismatched} pixels");
    let mut lidar = Lidar::default();
    cavenav_sensors::scan_lidar(&setup.map, &pose, &preset.lidar, &mut lidar).unwrap();
    let map = top_down(&setup.map, &Overlay { pose, lidar: Some(&lidar), path: &[] }, &preset, layout.cell_px);
    let (mx, my) = layout.map_origin;
    let mismatched = map.enumerate_pixels().filter(|(px, py, p)| at(mx + px, my + py) != p.0).count();
    assert_eq!(mismatched, 0, "the top-down view differs from the offscreen render in {mismatched} pixels");
    // The HUD: text drawn in the status and legend areas.
    let text = [TEXT[0], TEXT[1], TEXT[2]];
    let ink = |x0: u32, x1: u32| {
        (layout.hud_origin.1..layout.hud_origin.1 + 80)
            .flat_map(|y| (x0..x1).map(move |x| (x, y)))
            .filter(|&(x, y)| at(x, y) == text)
            .count()
    };
    assert!(ink(layout.hud_origin.0, layout.legend_origin.0) > 500, "no status text");
    assert!(ink(layout.legend_origin.0, layout.width) > 500, "no legend");
}

#[test]
fn a_session_with_the_map_memory_records_it_and_its_trace_replays_it() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("expert");
    let args = ["teleop", "--headless", "--driver", "expert", "--memory", "--episodes", "1", "--suite", "test1"];
    let out = cavenav(&[&args[..], &["--data", s(&data)]].concat());
    assert!(out.status.success(), "{}", stderr(&out));
    let info = std::fs::read_to_string(data.join("meta/info.json")).unwrap();
    assert!(info.contains("\"memory\""), "{info}");
    // A person's trace with the memory on: the replay of its saved copy records the same bytes.
    let (trace, again, model) =
        (dir.path().join("t.jsonl"), dir.path().join("t2.jsonl"), dir.path().join("m.safetensors"));
    tiny_model(&model, 64);
    scripted_trace(&trace, &model);
    let text = std::fs::read_to_string(&trace).unwrap();
    let (first, rest) = text.split_once('\n').unwrap();
    let mut header: serde_json::Value = serde_json::from_str(first).unwrap();
    header["session"]["memory"] = true.into();
    std::fs::write(&trace, format!("{header}\n{rest}")).unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let out = cavenav(&["teleop", "--trace", s(&trace), "--data", s(&a), "--save-trace", s(&again)]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(std::fs::read_to_string(&again).unwrap().contains("\"memory\":true"));
    let out = cavenav(&["teleop", "--headless", "--trace", s(&again), "--data", s(&b)]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert!(std::fs::read_to_string(a.join("meta/info.json")).unwrap().contains("\"memory\""));
    assert!(files(&a) == files(&b), "replaying the saved trace recorded other bytes");
}
