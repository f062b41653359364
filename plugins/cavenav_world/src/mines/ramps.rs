//! Ramps: an inclined drift down the map in straight legs, each turning back on the last in a
//! sharp V (a switchback).
//!
//! With the `ramps` settings: the first leg starts at the top of the box, near its left or
//! right side, and slopes down across it 5 to 30 degrees off level. At its end the ramp turns
//! by an angle drawn in `turn_min_deg..=turn_max_deg` (the angle between the two legs is 180
//! less that: 30 to 60 degrees by default), to a leg that slopes down the other way, again 5 to
//! 30 degrees off level (150 to 175 degrees), and so on down the box. Each leg is
//! `leg_min..=leg_max` cells long where the box allows, at least 0.6 of what it allows, and
//! keeps `rock` cells from every leg but the one before it, so the rock inside each V reaches
//! into the turn and the agent must drive round it. A ramp of fewer than three legs (two
//! switchbacks) is drawn again. The agent starts at the top end, facing down the first leg.

use cavenav_core::{Preset, RampsSettings};
use glam::Vec2;
use rand_chacha::ChaCha8Rng;

use super::sketch::{angle_between, dir, uniform, Area, Sketch};
use super::{generate, Layout, MineMap, Part, Switchback};
use crate::rng::chance;
use crate::WorldError;

/// The legs' slope off level, degrees: rightward legs head `SLOPE` (down and right), leftward
/// ones `180 - SLOPE`.
const SLOPE: (f32, f32) = (5.0, 30.0);

/// Generates the ramp map of `seed` under `preset` (`ramps`, `agent.radius`).
///
/// Errors: [`WorldError::GenerationFailed`] when three legs never fit (a box too small for
/// `leg_min`, or turns that leave no slope), [`WorldError::BadRadius`].
pub fn generate_ramps(preset: &Preset, seed: u64) -> Result<MineMap, WorldError> {
    let s = &preset.ramps;
    generate("ramps", preset, seed, (s.width, s.height), |sketch, area, layout, rng| plan(sketch, area, s, layout, rng))
}

/// Draws a ramp into `area`.
pub(crate) fn plan(
    sketch: &mut Sketch,
    area: Area,
    s: &RampsSettings,
    layout: &mut Layout,
    rng: &mut ChaCha8Rng,
) -> Result<Part, String> {
    let (half, rock) = (s.drift_width / 2.0, s.rock as f32);
    let m = half + rock + 0.5;
    let (xmin, xmax) = (area.x0 as f32 + m, area.x1 as f32 - m);
    let (ymin, ymax) = (area.y0 as f32 + m, area.y1 as f32 - m);
    if xmax - xmin < s.leg_min as f32 * 0.5 || ymax <= ymin {
        return Err(format!("a {} x {} box is too small for a ramp", area.width(), area.height()));
    }
    let mut right = chance(rng, 0.5);
    // The first leg starts near its side, but with room for a leg of `leg_min` across.
    let slack = ((xmax - xmin) - s.leg_min as f32).max(0.0).min((xmax - xmin) * 0.3);
    let x = if right { xmin + uniform(rng, 0.0, slack) } else { xmax - uniform(rng, 0.0, slack) };
    let first = Vec2::new(x, ymin);
    let mut heading = if right { uniform(rng, SLOPE.0, SLOPE.1) } else { 180.0 - uniform(rng, SLOPE.0, SLOPE.1) };
    let mut legs: Vec<(Vec2, Vec2, u32)> = Vec::new();
    let mut at = first;
    for _ in 0..64 {
        let d = dir(heading);
        let by_x = if d.x > 0.0 { (xmax - at.x) / d.x } else { (xmin - at.x) / d.x };
        let room = by_x.min((ymax - at.y) / d.y).min(s.leg_max as f32);
        if room < s.leg_min as f32 {
            break;
        }
        let to = at + d * uniform(rng, (s.leg_min as f32).max(room * 0.6), room);
        let before = legs.last().map_or(0, |l| l.2);
        if !sketch.clear(at, to, half, rock, area, |id| id == before) {
            break;
        }
        let id = sketch.id();
        sketch.carve_segment(at, to, half, id);
        legs.push((at, to, id));
        // The next heading: turned by turn_min..turn_max, and sloping down the other way.
        let (lo, hi) = if right {
            ((heading + s.turn_min_deg).max(180.0 - SLOPE.1), (heading + s.turn_max_deg).min(180.0 - SLOPE.0))
        } else {
            ((heading - s.turn_max_deg).max(SLOPE.0), (heading - s.turn_min_deg).min(SLOPE.1))
        };
        if lo > hi {
            break;
        }
        heading = uniform(rng, lo, hi);
        right = !right;
        at = to;
    }
    if legs.len() < 3 {
        return Err(format!("only {} legs of the ramp fit", legs.len()));
    }
    for pair in legs.windows(2) {
        let ((from, apex, _), (_, to, _)) = (pair[0], pair[1]);
        let turn_deg = angle_between(apex - from, to - apex);
        layout.switchbacks.push(Switchback { from, apex, to, turn_deg });
    }
    let ports = legs.iter().map(|l| l.0).chain(legs.last().map(|l| l.1)).collect();
    Ok(Part { start: first, facing: legs[0].1 - legs[0].0, ports })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mines::tests::{is_free, path_length, valid_and_pure};

    #[test]
    fn ramps_turn_back_sharply_round_rock() {
        let preset = Preset::paper();
        valid_and_pure(&preset, generate_ramps);
        let mut turns = 0;
        for seed in 0..50 {
            let m = generate_ramps(&preset, seed).unwrap();
            assert!(m.layout.switchbacks.len() >= 2, "seed {seed}");
            for sb in &m.layout.switchbacks {
                // The way on turns by 120..150 degrees: a V of 30..60 degrees.
                assert!((119.9..=150.1).contains(&sb.turn_deg), "seed {seed}: {sb:?}");
                // And the rock inside the V reaches into the turn: the line from the first
                // leg's start to the second's end crosses it, and the way round is longer.
                let straight = sb.from.distance(sb.to);
                let crosses = (1..40).any(|k| !is_free(&m.map, sb.from.lerp(sb.to, k as f32 / 40.0)));
                assert!(crosses, "seed {seed}: {sb:?} has no rock inside");
                let way = path_length(&m.map, sb.from, sb.to).expect("the legs are joined");
                assert!(way >= 1.25 * straight, "seed {seed}: {sb:?}: way {way}, straight {straight}");
                turns += 1;
            }
        }
        assert!(turns >= 50 * 2, "{turns}");
    }

    #[test]
    fn impossible_turns_fail_with_a_reason() {
        // A turn of 90 degrees from a leg 5..30 degrees off level never slopes down the other
        // way 5..30 degrees off level: no second leg.
        let mut preset = Preset::paper();
        (preset.ramps.turn_min_deg, preset.ramps.turn_max_deg) = (90.0, 95.0);
        let err = generate_ramps(&preset, 3).unwrap_err().to_string();
        assert!(err.contains("ramps") && err.contains("legs of the ramp fit"), "{err}");
    }
}
