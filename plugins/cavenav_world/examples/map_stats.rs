//! Statistics and timing of the generators over many seeds.
//!
//! `cargo run --release -p cavenav_world --example map_stats -- [seeds]` (default 1000) prints,
//! for `winding` and `caves` under the paper preset, the free cells (mean, min, max), the
//! winding segment counts, and the mean time to generate one map and to place one goal.

use std::time::Instant;

use cavenav_core::Preset;
use cavenav_world::{generate_caves, generate_winding, place_goal};

fn main() -> Result<(), cavenav_world::WorldError> {
    let seeds: u64 = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(1000);
    let preset = Preset::paper();

    let t = Instant::now();
    let winding = (0..seeds).map(|s| generate_winding(&preset, s)).collect::<Result<Vec<_>, _>>()?;
    let winding_us = t.elapsed().as_secs_f64() * 1e6 / seeds as f64;
    let t = Instant::now();
    let caves = (0..seeds).map(|s| generate_caves(&preset, s)).collect::<Result<Vec<_>, _>>()?;
    let caves_us = t.elapsed().as_secs_f64() * 1e6 / seeds as f64;
    let t = Instant::now();
    for (s, m) in winding.iter().enumerate() {
        place_goal(&mut m.map.clone(), s as u64, preset.agent.radius)?;
    }
    let goal_us = t.elapsed().as_secs_f64() * 1e6 / seeds as f64;

    let summary = |name: &str, free: Vec<usize>| {
        let mean = free.iter().sum::<usize>() as f64 / free.len() as f64;
        let (min, max) = (free.iter().min().unwrap_or(&0), free.iter().max().unwrap_or(&0));
        println!("{name}: free cells mean {mean:.1}, min {min}, max {max}");
    };
    summary("winding", winding.iter().map(|m| m.map.free_cells().count()).collect());
    let segments: Vec<u32> = winding.iter().map(|m| m.segments).collect();
    let mut histogram = vec![0u32; *segments.iter().max().unwrap_or(&0) as usize + 1];
    for s in &segments {
        histogram[*s as usize] += 1;
    }
    println!(
        "winding: segments mean {:.2}, min {}, max {}; histogram {:?}",
        segments.iter().sum::<u32>() as f64 / seeds as f64,
        segments.iter().min().unwrap_or(&0),
        segments.iter().max().unwrap_or(&0),
        histogram
    );
    summary("caves", caves.iter().map(|m| m.map.free_cells().count()).collect());
    let redrawn = caves.iter().filter(|m| m.attempt > 0).count();
    let tunnels = caves.iter().map(|m| m.tunnels).sum::<u32>() as f64 / seeds as f64;
    println!("caves: {tunnels:.2} tunnels per map, {redrawn} of {seeds} redrawn");
    println!("time per map: winding {winding_us:.1} us, caves {caves_us:.1} us; place_goal {goal_us:.1} us");
    Ok(())
}
