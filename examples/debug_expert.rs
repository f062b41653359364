//! Scratch debugging aid for the scripted expert.
//!
//! `cargo run --release --example debug_expert -- SUITE EPISODE FROM TO EVERY [PRESET] [MAP_OUT]`
//! prints pose, action, perceived goal and LiDAR every `EVERY` ticks from `FROM` to `TO`; with
//! `MAP_OUT` it also writes the map as text with the visited cells marked (`o`, `S` start,
//! `G` goal). It prints the goal cell and the episode's outcome first.
use bevy_ecs::prelude::*;
use cavenav::prelude::*;
use cavenav::sim::RunSpec;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let preset = match a.get(6).map(String::as_str) {
        Some(p) if !p.is_empty() && p != "paper" => Preset::load(std::path::Path::new(p)).unwrap(),
        _ => Preset::paper(),
    };
    let suite = resolve_suite(&a[1], &preset).unwrap();
    let ep: u64 = a[2].parse().unwrap();
    let (from, to, every): (usize, usize, usize) =
        (a[3].parse().unwrap(), a[4].parse().unwrap(), a[5].parse().unwrap());
    let spec = RunSpec { preset: preset.clone(), suite, seed: 0, episodes: vec![ep], envs: 1, driver: Driver::Expert };
    let mut run = EvalRun::new(spec);
    let mut scratch = cavenav_drivers::Perception::default();
    let mut visited = Vec::new();
    let mut map: Option<CaveMap> = None;
    let mut counts = [0usize; 3];
    let mut flips = 0usize;
    let mut last_turn: Option<Action> = None;
    for t in 0..to {
        run.tick();
        let world = run.app_mut().world_mut();
        if map.is_none() {
            map = world.query::<&CaveMap>().iter(world).next().cloned();
            if let Some(m) = &map {
                println!("start {:?} heading {} goal cell {:?}", m.start, m.start_heading_deg, m.goal());
            }
        }
        if let Ok(p) = world.query_filtered::<&Pose, With<Agent>>().single(world) {
            visited.push(p.position);
        }
        if let Ok(a) = world.query_filtered::<&Action, With<Agent>>().single(world) {
            counts[a.label() as usize] += 1;
            if *a != Action::Forward {
                if last_turn.is_some_and(|l| l != *a) {
                    flips += 1;
                }
                last_turn = Some(*a);
            }
        }
        if run.is_done() {
            println!("done at {t}");
            break;
        }
        if t < from || (t - from) % every != 0 {
            continue;
        }
        let world = run.app_mut().world_mut();
        let mut q = world.query_filtered::<(&Pose, &Lidar, &Camera, &Action), With<Agent>>();
        let (p, l, c, a) = q.single(world).unwrap();
        cavenav_drivers::perceive(l, c, &preset, &mut scratch);
        let r: Vec<String> = l.ranges.iter().map(|x| format!("{x:.1}")).collect();
        println!("{t} pos {:.2},{:.2} h {} act {:?} goal {:?} lidar {}", p.position.x, p.position.y, p.heading_deg, a, scratch.goal, r.join(" "));
    }
    println!("forward {} left {} right {} turn reversals {flips}", counts[0], counts[1], counts[2]);
    if let Some(ended) = run.into_results().first() {
        println!("ended: {ended:?}");
    }
    if let (Some(out), Some(map)) = (a.get(7), map) {
        let (w, h) = (map.width() as usize, map.height() as usize);
        let mut grid: Vec<Vec<char>> = (0..h)
            .map(|y| (0..w).map(|x| match map.get(x as i32, y as i32) { Cell::Free => '.', Cell::Wall => '#', _ => 'G' }).collect())
            .collect();
        for p in &visited {
            let (x, y) = (p.x as usize, p.y as usize);
            if x < w && y < h && grid[y][x] == '.' {
                grid[y][x] = 'o';
            }
        }
        let s = map.start;
        grid[s.y as usize][s.x as usize] = 'S';
        let text: Vec<String> = grid.into_iter().map(|r| r.into_iter().collect()).collect();
        std::fs::write(out, text.join("\n") + "\n").unwrap();
    }
}
