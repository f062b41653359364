//! Measures LiDAR + camera frames per second with the paper's settings: first one thread through
//! the pure functions, then the `SensorsPlugin` systems over thousands of agents with rayon.
//!
//! `cargo run --release -p cavenav_sensors --example sensor_throughput [agents] [ticks]`

use std::time::Instant;

use bevy_app::App;
use cavenav_core::{
    derive_seed, Agent, Camera, CaveMap, Cell, Environment, Episode, EpisodeStatus, InEnv, Lidar, Pose, Preset,
    SeedStream, SimTick,
};
use cavenav_sensors::{CameraRenderer, LidarScanner, SensorsPlugin};
use glam::Vec2;

/// An 80 x 60 map of 9-cell-wide corridors, like the paper's winding maps: three horizontal
/// corridors joined at alternating ends.
fn corridors() -> CaveMap {
    let mut map = CaveMap::filled(80, 60, Cell::Wall);
    let mut carve = |x0: u32, y0: u32, x1: u32, y1: u32| {
        for y in y0..y1 {
            for x in x0..x1 {
                map.set(x, y, Cell::Free);
            }
        }
    };
    carve(5, 5, 75, 14);
    carve(66, 5, 75, 34);
    carve(5, 25, 75, 34);
    carve(5, 25, 14, 54);
    carve(5, 45, 75, 54);
    map.set_goal(glam::UVec2::new(70, 50));
    map
}

/// A uniform number in `[0, 1)` from a derived seed.
fn unit(seed: u64, i: u64) -> f32 {
    (derive_seed(seed, SeedStream::Sensor, i) >> 40) as f32 / (1u64 << 24) as f32
}

/// `n` poses on free floor at least one cell from any wall, headings on the 5-degree lattice.
fn poses(map: &CaveMap, n: usize) -> Vec<Pose> {
    let mut out = Vec::with_capacity(n);
    let mut i = 0;
    while out.len() < n {
        let p = Vec2::new(unit(1, i) * 80.0, unit(2, i) * 60.0);
        let clear =
            (-1..=1).all(|dy| (-1..=1).all(|dx| map.at_point(p + Vec2::new(dx as f32, dy as f32)) == Cell::Free));
        if clear {
            out.push(Pose { position: p, heading_deg: (unit(3, i) * 72.0).floor() * 5.0 - 180.0 });
        }
        i += 1;
    }
    out
}

/// CPU seconds this process has used (user + system), where Linux tells (`/proc/self/stat`,
/// 100 ticks per second): on a shared machine, frames per CPU second say what the code costs
/// whatever else is running.
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let agents: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(4096);
    let ticks: usize = args.next().and_then(|a| a.parse().ok()).unwrap_or(50);
    let map = corridors();
    let preset = Preset::paper();
    let poses = poses(&map, agents);

    // One thread, pure functions.
    let scanner = LidarScanner::new(&preset.lidar).expect("paper LiDAR settings are valid");
    let renderer = CameraRenderer::new(&preset.camera).expect("paper camera settings are valid");
    let (mut lidar, mut camera) = (Lidar::default(), Camera::default());
    let frames = poses.len() * 5;
    let start = Instant::now();
    for pose in poses.iter().cycle().take(frames) {
        scanner.scan(&map, pose, &mut lidar);
    }
    let lidar_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    for pose in poses.iter().cycle().take(frames) {
        renderer.render(&map, pose, &mut camera);
    }
    let camera_s = start.elapsed().as_secs_f64();
    println!(
        "1 thread: LiDAR {:.2} us/frame, camera {:.2} us/frame, both {:.0} frames/s",
        lidar_s / frames as f64 * 1e6,
        camera_s / frames as f64 * 1e6,
        frames as f64 / (lidar_s + camera_s)
    );

    // The systems, `agents` agents in 64 environments, rayon's default pool.
    let mut app = App::new();
    app.add_plugins(SensorsPlugin);
    let envs: Vec<_> = (0..64)
        .map(|slot| {
            let episode = Episode { status: EpisodeStatus::Running, max_steps: 2000, ..Default::default() };
            app.world_mut().spawn((Environment { slot }, map.clone(), episode)).id()
        })
        .collect();
    for (i, pose) in poses.iter().enumerate() {
        app.world_mut().spawn((Agent, InEnv(envs[i % envs.len()]), *pose, Lidar::default(), Camera::default()));
    }
    app.world_mut().run_schedule(SimTick); // warm-up: allocates every image once
    let (start, cpu_start) = (Instant::now(), cpu_seconds());
    for _ in 0..ticks {
        app.world_mut().run_schedule(SimTick);
    }
    let secs = start.elapsed().as_secs_f64();
    let frames = (agents * ticks) as f64;
    println!(
        "systems, {} threads: {agents} agents x {ticks} ticks in {secs:.3} s = {:.0} LiDAR+camera frames/s",
        rayon::current_num_threads(),
        frames / secs
    );
    if let (Some(a), Some(b)) = (cpu_start, cpu_seconds()) {
        println!("  {:.0} frames per CPU second ({:.2} s of CPU)", frames / (b - a), b - a);
    }
}
