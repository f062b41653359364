//! Measures what the physics costs: collider counts on winding-like 80 x 60 maps, the time to
//! build a world, the median time of one `PhysicsWorld::step` (integrate excluded), and the
//! physics systems' time per tick in a headless App with N environments.
//!
//! `cargo run -p cavenav_physics --release --example step_timing [steps]`

use bevy_app::App;
use cavenav_core::{
    Action, Agent, AgentSettings, Cell, Contacts, CorePlugin, Environment, Episode, EpisodeStatus, InEnv, Pose, SimTick,
};
use cavenav_physics::colliders::merge_wall_cells;
use cavenav_physics::{integrate, PhysicsPlugin, PhysicsWorld};
use std::time::Instant;

/// Steps timed per batch; the median is over batches, each reported per step.
const BATCH: usize = 1000;

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

fn main() {
    let steps: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(400_000);
    let settings = AgentSettings::default();

    let (mut cells, mut rects) = (0usize, 0usize);
    let seeds = 200;
    for seed in 0..seeds {
        let map = winding_like_map(seed);
        cells += map.cells().iter().filter(|c| **c == Cell::Wall).count();
        rects += merge_wall_cells(&map).len();
    }
    println!(
        "{seeds} winding-like 80x60 maps: {:.0} wall cells -> {:.1} rectangles (+4 boundary slabs) on average",
        cells as f64 / seeds as f64,
        rects as f64 / seeds as f64
    );

    let map = winding_like_map(3);
    let start = Pose { position: map.start, heading_deg: map.start_heading_deg };
    let mut build_ns: Vec<f64> = (0..200)
        .map(|_| {
            let t = Instant::now();
            let world = PhysicsWorld::build(&map, &start, settings.radius).expect("valid map");
            std::hint::black_box(&world);
            t.elapsed().as_nanos() as f64
        })
        .collect();
    println!("build a world (seed 3): median {:.1} us", median(&mut build_ns) / 1000.0);

    let mut world = PhysicsWorld::build(&map, &start, settings.radius).expect("valid map");
    // Precompute the drive so the timing holds only the physics step.
    let mut poses = Vec::with_capacity(steps);
    // A wander through the cave: forward, with a right turn every 23 steps; a forward step that
    // would touch a wall is recorded (it is timed like any other) and replaced by a left turn.
    let mut pose = start;
    for step in 0..steps {
        let action = if step % 23 < 3 { Action::Right } else { Action::Forward };
        let next = integrate(&pose, action, &settings);
        poses.push(next);
        pose = if world.step(next).expect("finite").wall { integrate(&pose, Action::Left, &settings) } else { next };
    }
    let mut world = PhysicsWorld::build(&map, &start, settings.radius).expect("valid map");
    let mut contacts = 0usize;
    let mut per_step: Vec<f64> = poses
        .chunks(BATCH)
        .map(|batch| {
            let t = Instant::now();
            for p in batch {
                let c = world.step(*p).expect("finite");
                contacts += usize::from(c.wall || c.goal);
            }
            t.elapsed().as_nanos() as f64 / batch.len() as f64
        })
        .collect();
    println!(
        "step: median {:.0} ns per step over {} batches of {BATCH} ({} of {steps} steps in contact)",
        median(&mut per_step),
        per_step.len(),
        contacts
    );

    for envs in [1, 16, 64, 256] {
        let per_tick = time_plugin_ticks(envs, (steps / envs).clamp(200, 20_000));
        println!(
            "plugin, {envs} environments turning in place: {:.2} us per tick, {:.0} ns per environment",
            per_tick / 1000.0,
            per_tick / envs as f64
        );
    }
}

/// Mean time of one `SimTick` (physics systems only) with `envs` environments, in ns.
fn time_plugin_ticks(envs: usize, ticks: usize) -> f64 {
    let mut app = App::new();
    app.add_plugins((CorePlugin, PhysicsPlugin));
    for slot in 0..envs {
        let map = winding_like_map(slot as u64);
        let start = Pose { position: map.start, heading_deg: map.start_heading_deg };
        let episode = Episode { status: EpisodeStatus::Running, ..Default::default() };
        let world = app.world_mut();
        let env = world.spawn((Environment { slot: slot as u32 }, map, episode)).id();
        world.spawn((Agent, InEnv(env), start, Action::Left, Contacts::default()));
    }
    app.world_mut().run_schedule(SimTick); // builds the worlds
    let t = Instant::now();
    for _ in 0..ticks {
        app.world_mut().run_schedule(SimTick);
    }
    t.elapsed().as_nanos() as f64 / ticks as f64
}

/// The paper preset's winding map of `seed`, from the world's generator.
fn winding_like_map(seed: u64) -> cavenav_core::CaveMap {
    cavenav_world::Generator::Winding.generate(&cavenav_core::Preset::paper(), seed).expect("a winding map")
}
