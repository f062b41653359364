//! Drifts with side branches: a main drift across the map and branches off it at varied
//! angles, every branch ending in a dead end.
//!
//! With the `drifts` settings: the main drift starts on one side of the box's long axis and
//! runs across it in segments of about `segment` cells, each turning by up to `bend_deg` (but
//! never more than 60 degrees off its first way, and turning back toward it when the way is
//! blocked), until no next segment fits; it must cross at least half the box. Then up to
//! `branches` branches leave from a random point of the main drift, to either side, at an angle in
//! `branch_angle_min_deg..branch_angle_max_deg` to the drift's way on, `branch_min..=branch_max`
//! cells long; a share `dog_leg` of them bends once more. A branch is only cut where it keeps
//! `rock` cells from every drift but the one it leaves, so branches never meet and each ends
//! in rock; a draw with fewer than half the branches wanted is drawn again. The agent starts at
//! the main drift's first end, facing along it.

use cavenav_core::{DriftsSettings, Preset};
use glam::Vec2;
use rand_chacha::ChaCha8Rng;

use super::sketch::{angle_of, dir, uniform, Area, Sketch};
use super::{generate, DeadEnd, Layout, MineMap, Part};
use crate::rng::{below, chance};
use crate::WorldError;

/// Tries per branch wanted before the plan settles for fewer.
const TRIES_PER_BRANCH: u32 = 12;

/// Generates the drift map of `seed` under `preset` (`drifts`, `agent.radius`).
///
/// Errors: [`WorldError::GenerationFailed`] when no main drift across half the map fits, or
/// too few branches,
/// [`WorldError::BadRadius`].
pub fn generate_drifts(preset: &Preset, seed: u64) -> Result<MineMap, WorldError> {
    let s = &preset.drifts;
    generate("drifts", preset, seed, (s.width, s.height), |sketch, area, layout, rng| {
        plan(sketch, area, s, layout, rng)
    })
}

/// Draws a drift and its branches into `area`.
pub(crate) fn plan(
    sketch: &mut Sketch,
    area: Area,
    s: &DriftsSettings,
    layout: &mut Layout,
    rng: &mut ChaCha8Rng,
) -> Result<Part, String> {
    let (half, rock) = (s.drift_width / 2.0, s.rock as f32);
    let margin = half + rock + 0.5;
    let across = area.width() >= area.height();
    let back = chance(rng, 0.5);
    let base: f32 = match (across, back) {
        (true, false) => 0.0,
        (true, true) => 180.0,
        (false, false) => 90.0,
        (false, true) => -90.0,
    };
    // The first end: on the starting side, somewhere in the middle half of it.
    let (c, jitter) = (area.centre(), uniform(rng, -0.25, 0.25));
    let first = if across {
        let x = if back { area.x1 as f32 - margin } else { area.x0 as f32 + margin };
        Vec2::new(x, c.y + jitter * area.height() as f32)
    } else {
        let y = if back { area.y1 as f32 - margin } else { area.y0 as f32 + margin };
        Vec2::new(c.x + jitter * area.width() as f32, y)
    };
    if !area.holds(first, margin) {
        return Err(format!(
            "a {} x {} box is too small for a drift {} wide",
            area.width(),
            area.height(),
            s.drift_width
        ));
    }

    // The main drift's segments: (from, to, id).
    let mut main: Vec<(Vec2, Vec2, u32)> = Vec::new();
    let (mut at, mut heading) = (first, base + uniform(rng, -s.bend_deg, s.bend_deg) / 2.0);
    for _ in 0..64 {
        // Tries turn from the way on toward the first way, more with each try.
        let mut next = None;
        for k in 0..8 {
            let toward = heading + (base - heading) * k as f32 / 7.0;
            let h = (toward + uniform(rng, -s.bend_deg, s.bend_deg)).clamp(base - 60.0, base + 60.0);
            let to = at + dir(h) * s.segment as f32 * uniform(rng, 0.7, 1.3);
            let last = main.last().map_or(0, |m| m.2);
            if area.holds(to, margin) && sketch.clear(at, to, half, rock, area, |id| id == last) {
                next = Some((h, to));
                break;
            }
        }
        let Some((h, to)) = next else { break };
        let id = sketch.id();
        sketch.carve_segment(at, to, half, id);
        main.push((at, to, id));
        (at, heading) = (to, h);
    }
    // The main drift crosses at least half the box.
    let long = if across { area.width() } else { area.height() } as f32;
    if main.len() < 2 || (at - first).dot(dir(base)) < long / 2.0 {
        return Err(format!("the main drift crosses only {:.0} of {long} cells", (at - first).dot(dir(base))));
    }
    let (lo, hi) = (main[0].2, main[main.len() - 1].2);
    let ports: Vec<Vec2> = main.iter().map(|m| m.0).chain(Some(at)).collect();

    let mut branches = 0;
    for _ in 0..s.branches * TRIES_PER_BRANCH {
        if branches == s.branches {
            break;
        }
        let (a, b, _) = main[below(rng, main.len() as u32) as usize];
        let root = a.lerp(b, uniform(rng, 0.15, 0.85));
        let angle = uniform(rng, s.branch_angle_min_deg, s.branch_angle_max_deg);
        let turn = if chance(rng, 0.5) { angle } else { -angle };
        let h = angle_of(b - a) + turn;
        let end = root + dir(h) * uniform(rng, s.branch_min as f32, s.branch_max as f32 + 1.0);
        if !(area.holds(end, margin) && sketch.clear(root, end, half, rock, area, |id| (lo..=hi).contains(&id))) {
            continue;
        }
        let id = sketch.id();
        sketch.carve_segment(root, end, half, id);
        let mut dead = DeadEnd { end, dir: dir(h), angle_deg: angle };
        if chance(rng, s.dog_leg) {
            let bend = h + if chance(rng, 0.5) { 1.0 } else { -1.0 } * uniform(rng, 20.0, 50.0);
            let leg = end + dir(bend) * uniform(rng, s.branch_min as f32 / 2.0, s.branch_min as f32 + 1.0);
            if area.holds(leg, margin) && sketch.clear(end, leg, half, rock, area, |i| i == id) {
                let next = sketch.id();
                sketch.carve_segment(end, leg, half, next);
                dead.end = leg;
                dead.dir = dir(bend);
            }
        }
        layout.dead_ends.push(dead);
        branches += 1;
    }
    // At least half the branches wanted.
    if branches * 2 < s.branches {
        return Err(format!("only {branches} of {} branches fit", s.branches));
    }
    Ok(Part { start: first, facing: main[0].1 - main[0].0, ports })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mines::tests::{holes, is_free, valid_and_pure};

    #[test]
    fn drifts_are_valid_pure_and_branch_at_varied_angles_into_dead_ends() {
        let preset = Preset::paper();
        valid_and_pure(&preset, generate_drifts);
        let (mut branches, mut oblique) = (0, 0);
        let half = preset.drifts.drift_width / 2.0;
        for seed in 0..50 {
            let m = generate_drifts(&preset, seed).unwrap();
            assert!(m.layout.dead_ends.len() >= 3, "seed {seed}: {} branches", m.layout.dead_ends.len());
            for d in &m.layout.dead_ends {
                // The branch is open up to its end and rock just beyond, and no branch meets
                // another: the drifts are a tree, with no loop.
                assert!(is_free(&m.map, d.end), "seed {seed}: {d:?} was filled in");
                assert!(!is_free(&m.map, d.end + d.dir * (half + 1.0)), "seed {seed}: {d:?} does not end");
                let a = d.angle_deg;
                assert!((30.0..=150.0).contains(&a), "seed {seed}: angle {a}");
                branches += 1;
                oblique += usize::from(!(75.0..=105.0).contains(&a));
            }
            assert_eq!(holes(&m.map, preset.agent.radius), 0, "seed {seed}: branches met");
        }
        // Uniform in 30..150 degrees: 3/4 of the branches are more than 15 degrees off square.
        assert!(oblique * 10 >= branches * 6, "{oblique} of {branches} branches are oblique");
    }

    #[test]
    fn a_tall_map_runs_its_drift_down() {
        let mut preset = Preset::paper();
        (preset.drifts.width, preset.drifts.height) = (40, 100);
        for seed in 0..10 {
            let m = generate_drifts(&preset, seed).unwrap();
            // Never more than 60 degrees off the long axis.
            let heading = m.map.start_heading_deg.to_radians();
            assert!(heading.sin().abs() >= 0.49, "seed {seed}: heading {}", m.map.start_heading_deg);
        }
    }
}
