//! Camera + LiDAR frames per second, CPU (the `cavenav_sensors` functions, rayon over agents)
//! against the GPU caster, for growing batches, and where the GPU's time goes.
//!
//! `cargo run --release -p cavenav_gpu --example bench_gpu [-- --agents 1,64,1024,8192 --seconds 2]`
//!
//! Agents stand at random free positions of 64 winding maps of the paper preset (one map per
//! environment, as in an evaluation), turning 5 degrees each tick. Each batch size is warmed up
//! for one tick, then timed for about `--seconds` (at least 5 ticks); every figure is the median
//! over those ticks. The first tick's readings of both backends are compared, so the figures are
//! of identical work. The GPU path is `GpuSensors::cast_par`, which copies the results into the
//! components on rayon's threads, as the ECS system does; "no readback" is the same batch with
//! nothing consumed (`Readback::none`): the dispatch and the wait alone.

use std::time::{Duration, Instant};

use cavenav_core::{Camera, CaveMap, Lidar, Pose, Preset};
use cavenav_gpu::{AgentPose, CastTimings, GpuOptions, GpuSensors, Readback, Want};
use cavenav_sensors::{CameraRenderer, LidarScanner};
use cavenav_world::{generate_winding, place_goal};
use glam::Vec2;
use rayon::prelude::*;

/// Maps the agents are spread over.
const MAPS: usize = 64;

struct Args {
    agents: Vec<usize>,
    seconds: f64,
}

fn args() -> Result<Args, String> {
    let mut out = Args { agents: vec![1, 64, 1024, 8192], seconds: 2.0 };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        match flag.as_str() {
            "--agents" => {
                out.agents = value
                    .split(',')
                    .map(|v| v.trim().parse().map_err(|e| format!("--agents {v}: {e}")))
                    .collect::<Result<_, _>>()?
            }
            "--seconds" => out.seconds = value.parse().map_err(|e| format!("--seconds {value}: {e}"))?,
            other => return Err(format!("unknown flag {other} (expected --agents, --seconds)")),
        }
    }
    Ok(out)
}

fn maps(preset: &Preset) -> Vec<CaveMap> {
    (0..MAPS as u64)
        .map(|seed| {
            let mut m = generate_winding(preset, seed).expect("paper maps generate").map;
            place_goal(&mut m, seed, preset.agent.radius).expect("winding maps have goals");
            m
        })
        .collect()
}

/// `n` agents at random free positions (seeded), spread over the maps.
fn agents(maps: &[CaveMap], n: usize) -> Vec<AgentPose> {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut unit = move || {
        state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    (0..n)
        .map(|i| {
            let map = &maps[i % maps.len()];
            let free: Vec<_> = map.free_cells().collect();
            let cell = free[((unit() * free.len() as f32) as usize).min(free.len() - 1)];
            let position = cell.as_vec2() + Vec2::new(unit(), unit());
            AgentPose {
                map: (i % maps.len()) as u32,
                pose: Pose { position, heading_deg: (unit() * 72.0).floor() * 5.0 },
            }
        })
        .collect()
}

fn turn(agents: &mut [AgentPose]) {
    for a in agents {
        a.pose.heading_deg += 5.0;
    }
}

/// Ticks until `seconds` have passed (at least 5), returning the median time per tick.
fn timed(seconds: f64, mut tick: impl FnMut()) -> Duration {
    let start = Instant::now();
    let mut times = Vec::new();
    while times.len() < 5 || start.elapsed().as_secs_f64() < seconds {
        let t = Instant::now();
        tick();
        times.push(t.elapsed());
    }
    median(times)
}

/// The median of `values` (the mean of the middle two for an even count).
fn median(mut values: Vec<Duration>) -> Duration {
    values.sort();
    match values.len() {
        0 => Duration::ZERO,
        n if n % 2 == 1 => values[n / 2],
        n => (values[n / 2 - 1] + values[n / 2]) / 2,
    }
}

fn main() {
    let args = match args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("bench_gpu: {e}");
            std::process::exit(2);
        }
    };
    let preset = Preset::paper();
    let scanner = LidarScanner::new(&preset.lidar).expect("paper LiDAR");
    let renderer = CameraRenderer::new(&preset.camera).expect("paper camera");
    let maps = maps(&preset);
    let map_refs: Vec<&CaveMap> = maps.iter().collect();
    let mut gpu = match GpuSensors::with_options(&GpuOptions { profile: true, ..Default::default() }) {
        Ok(g) => Some(g),
        Err(e) => {
            eprintln!("SKIPPED the GPU: no GPU adapter ({e}); timing the CPU only");
            None
        }
    };
    println!("# Sensor throughput: paper preset (20 LiDAR rays, 64x64x3 camera), camera + LiDAR per frame");
    println!("CPU: {} rayon threads", rayon::current_num_threads());
    if let Some(g) = gpu.as_mut() {
        println!("GPU: {}", g.adapter());
        g.configure(Some(&scanner), Some(&renderer)).expect("paper settings fit the GPU");
        let start = Instant::now();
        g.sync_maps(&map_refs).expect("maps upload");
        println!("map upload ({MAPS} maps of 80x60, once per episode): {:.2} ms", start.elapsed().as_secs_f64() * 1e3);
    }
    println!();
    println!("Medians per tick. GPU ms/tick: upload = agent records queued; submit→mapped = transfer, dispatch and");
    println!("copy into the readback buffers; dispatch = the compute pass on the GPU clock; readback = mapped memory");
    println!("into the components.");
    println!();
    println!(
        "| agents | CPU frames/s | GPU frames/s | GPU/CPU | GPU frames/s, no readback | upload | submit→mapped | dispatch (GPU clock) | readback |"
    );
    println!("|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &n in &args.agents {
        let mut batch = agents(&maps, n);
        let mut lidars = vec![Lidar::default(); n];
        let mut cameras = vec![Camera::default(); n];
        let cpu_tick = |batch: &[AgentPose], lidars: &mut [Lidar], cameras: &mut [Camera]| {
            batch.par_iter().zip(lidars.par_iter_mut().zip(cameras.par_iter_mut())).with_min_len(8).for_each(
                |(a, (l, c))| {
                    let map = &maps[a.map as usize];
                    scanner.scan(map, &a.pose, l);
                    renderer.render(map, &a.pose, c);
                },
            );
        };
        cpu_tick(&batch, &mut lidars, &mut cameras);
        let cpu = timed(args.seconds, || {
            turn(&mut batch);
            cpu_tick(&batch, &mut lidars, &mut cameras);
        });
        let cpu_fps = n as f64 / cpu.as_secs_f64();
        let Some(g) = gpu.as_mut() else {
            println!("| {n} | {cpu_fps:.0} | - | - | - | - | - | - | - |");
            continue;
        };
        // Parity on the first tick, then warm-up done.
        let (mut gl, mut gc) = (vec![Lidar::default(); n], vec![Camera::default(); n]);
        g.cast(&map_refs, &batch, &mut gl, &mut gc).expect("GPU cast");
        cpu_tick(&batch, &mut lidars, &mut cameras);
        let same = gl == lidars && gc == cameras;
        assert!(same, "the GPU and CPU readings differ for {n} agents");
        let mut outputs: Vec<(Lidar, Camera)> = gl.into_iter().zip(gc).collect();
        let mut split: Vec<CastTimings> = Vec::new();
        let mut cast = |g: &mut GpuSensors, batch: &mut [AgentPose], readback: &Readback| {
            turn(batch);
            g.cast_par_readback(batch, Want::BOTH, readback, &mut outputs, |(l, c), r| {
                r.lidar_into(l);
                r.camera_into(c);
            })
            .expect("GPU cast")
        };
        let gpu_tick = timed(args.seconds, || split.push(cast(g, &mut batch, &Readback::all(n))));
        let unread_tick = timed(args.seconds, || {
            cast(g, &mut batch, &Readback::none());
        });
        let gpu_fps = n as f64 / gpu_tick.as_secs_f64();
        let unread_fps = n as f64 / unread_tick.as_secs_f64();
        let ms = |pick: fn(&CastTimings) -> Duration| median(split.iter().map(pick).collect()).as_secs_f64() * 1e3;
        let dispatch = match split.iter().all(|t| t.dispatch.is_some_and(|d| !d.is_zero())) {
            true => format!("{:.2}", ms(|t| t.dispatch.unwrap_or_default())),
            false => "-".to_string(),
        };
        println!(
            "| {n} | {cpu_fps:.0} | {gpu_fps:.0} | {:.2} | {unread_fps:.0} | {:.2} | {:.2} | {dispatch} | {:.2} |",
            gpu_fps / cpu_fps,
            ms(|t| t.upload),
            ms(|t| t.gpu),
            ms(|t| t.readback)
        );
    }
}
