//! Scratch debugging aid: why does a guarded policy crash?
//!
//! `cargo run --release --example debug_crash -- MODEL SUITE EPISODES...` runs each episode
//! with the policy driver and the contact guard, and on a crash prints the last pose, the
//! action, the touched wall's nearest point (distance, bearing from the last heading) and what
//! the sensors showed near it.
use anyhow::{Context, Result, bail};
use bevy_ecs::query::With;
use cavenav::prelude::*;
use cavenav::sim::RunSpec;
use cavenav_policy::{Checkpoint, PolicyDriverPlugin, PolicyDriverSettings, PolicyModel};
use glam::Vec2;

fn nearest_wall(map: &CaveMap, p: Vec2) -> (f32, Vec2) {
    let mut best = (f32::INFINITY, Vec2::ZERO);
    for y in (p.y as i32 - 3)..=(p.y as i32 + 3) {
        for x in (p.x as i32 - 3)..=(p.x as i32 + 3) {
            if map.get(x, y) != Cell::Wall {
                continue;
            }
            let q = p.clamp(Vec2::new(x as f32, y as f32), Vec2::new(x as f32 + 1.0, y as f32 + 1.0));
            let d = q.distance(p);
            if d < best.0 {
                best = (d, q);
            }
        }
    }
    best
}

fn main() -> Result<()> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 4 {
        bail!("usage: debug_crash MODEL SUITE EPISODE... (GUARD=0 turns the contact guard off)");
    }
    let preset = Preset::paper();
    let net = Checkpoint::load(&a[1]).with_context(|| format!("loading the model {}", a[1]))?.net;
    let model = PolicyModel::new(net, &preset)?;
    let guard = std::env::var("GUARD").map_or(true, |v| v != "0");
    let settings = PolicyDriverSettings { contact_guard: guard, ..Default::default() };
    let suite = resolve_suite(&a[2], &preset)?;
    let episodes = a[3..]
        .iter()
        .map(|e| e.parse::<u64>().with_context(|| format!("episode `{e}` is not an index")))
        .collect::<Result<Vec<u64>>>()?;
    for ep in episodes {
        let spec = RunSpec { preset: preset.clone(), suite: suite.clone(), seed: 0, episodes: vec![ep], envs: 1, driver: Driver::Policy };
        let plugin = PolicyDriverPlugin { settings: settings.clone() };
        let model = model.clone();
        let mut run = EvalRun::with_plugins(spec, move |app| {
            app.insert_resource(model);
            app.add_plugins(plugin);
        });
        let mut last: Option<Pose> = None;
        let mut history: Vec<Action> = Vec::new();
        loop {
            run.tick();
            let world = run.app_mut().world_mut();
            let map = world.query::<&CaveMap>().iter(world).next().cloned().context("no map")?;
            let mut q = world.query_filtered::<(&Pose, &Lidar, &Camera, &Action, &Contacts), With<Agent>>();
            let (pose, lidar, camera, action, contacts) = q.single(world).context("not one agent")?;
            history.push(*action);
            if contacts.wall && !contacts.goal {
                let prev = last.unwrap_or(*pose);
                let (plidar, pcamera) = (lidar.clone(), camera.clone());
                let (d, q) = nearest_wall(&map, pose.position);
                let rel = q - prev.position;
                let bearing = (rel.y.atan2(rel.x).to_degrees() - prev.heading_deg + 540.0) % 360.0 - 180.0;
                let (d0, _) = nearest_wall(&map, prev.position);
                println!(
                    "ep {ep} crash at step {}: action {:?}, last 8 {:?}; before {:.3},{:.3} h {} (wall {:.3} off), after {:.3},{:.3}; touched point {:.3} off at bearing {:.1} dist {:.3} from before",
                    history.len(), action, &history[history.len().saturating_sub(8)..], prev.position.x, prev.position.y, prev.heading_deg, d0 - 1.0,
                    pose.position.x, pose.position.y, d - 1.0, bearing, rel.length()
                );
                let mut scratch = cavenav_drivers::Perception::default();
                cavenav_drivers::perceive(&plidar, &pcamera, &preset, &mut scratch);
                let local = |w: Vec2| {
                    let (s, c) = prev.heading_deg.to_radians().sin_cos();
                    let r = w - prev.position;
                    Vec2::new(r.x * c + r.y * s, -r.x * s + r.y * c)
                };
                println!("  touched point in agent frame {:?}", local(q));
                let mut near: Vec<_> = scratch.walls.iter().filter(|w| w.length() < 1.6).collect();
                near.sort_by(|a, b| a.y.atan2(a.x).total_cmp(&b.y.atan2(b.x)));
                for w in near {
                    println!("  seen {:6.3},{:6.3} (r {:.3}, bearing {:.1})", w.x, w.y, w.length(), w.y.atan2(w.x).to_degrees());
                }
                break;
            }
            last = Some(*pose);
            if run.is_done() {
                break;
            }
        }
        if let Some(e) = run.into_results().first() {
            println!("ep {ep}: {:?} after {} steps", e.outcome, e.steps);
        }
    }
    Ok(())
}
