//! Pinch points: a winding drift of straight, axis-aligned legs, narrowed at a few places to
//! `pinch_width` cells (3 by default: the body's 2 cells and one to spare).
//!
//! With the `pinches` settings: the drift, `drift_width` cells wide (odd, its centre line on
//! cell centres), walks from a random point in legs of `leg_min..=leg_max` cells, each turning
//! left or right, while a leg fits that keeps `rock` cells from every leg but the one before it.
//! Up to `pinches` legs long enough get a pinch each, away from their ends: over `pinch_length`
//! cells, rock fills the drift except `pinch_width` cells across, anywhere from one wall to the
//! other (a rock fall on one side, or both). The drift is a chain, so every pinch lies on the
//! way to everything beyond it. A drift of fewer than three legs, or with no leg long enough
//! for a pinch, is drawn again. The agent starts at the drift's first end, facing along it.

use cavenav_core::{PinchesSettings, Preset};
use glam::{IVec2, Vec2};
use rand_chacha::ChaCha8Rng;

use super::sketch::{between, snap, Area, Sketch};
use super::{generate, Layout, MineMap, Part, Pinch};
use crate::rng::{below, shuffle};
use crate::WorldError;

/// Generates the pinches map of `seed` under `preset` (`pinches`, `agent.radius`).
///
/// Errors: [`WorldError::GenerationFailed`] when no drift of three legs with a pinch fits,
/// [`WorldError::BadRadius`].
pub fn generate_pinches(preset: &Preset, seed: u64) -> Result<MineMap, WorldError> {
    let s = &preset.pinches;
    generate("pinches", preset, seed, (s.width, s.height), |sketch, area, layout, rng| {
        plan(sketch, area, s, layout, rng)
    })
}

/// Draws a pinched drift into `area`.
pub(crate) fn plan(
    sketch: &mut Sketch,
    area: Area,
    s: &PinchesSettings,
    layout: &mut Layout,
    rng: &mut ChaCha8Rng,
) -> Result<Part, String> {
    let w = s.drift_width as i32;
    let (half, rock) = (w as f32 / 2.0, s.rock as f32);
    let margin = half + rock + 0.5;
    let Some(first) = area.point(rng, margin) else {
        return Err(format!("a {} x {} box is too small for a drift {w} wide", area.width(), area.height()));
    };
    let first = snap(first);
    // (start, end, direction, id)
    let mut legs: Vec<(Vec2, Vec2, IVec2, u32)> = Vec::new();
    let mut at = first;
    for _ in 0..64 {
        let mut ways = match legs.last() {
            None => vec![IVec2::X, IVec2::NEG_X, IVec2::Y, IVec2::NEG_Y],
            Some(leg) => vec![leg.2.perp(), -leg.2.perp()],
        };
        shuffle(rng, &mut ways);
        let before = legs.last().map_or(0, |l| l.3);
        let mut next = None;
        'ways: for d in ways {
            // As far as the box allows this way, at most `leg_max`.
            let room = match (d.x, d.y) {
                (1, _) => area.x1 as f32 - margin - at.x,
                (-1, _) => at.x - area.x0 as f32 - margin,
                (_, 1) => area.y1 as f32 - margin - at.y,
                _ => at.y - area.y0 as f32 - margin,
            };
            if room < s.leg_min as f32 {
                continue;
            }
            for _ in 0..3 {
                let length = between(rng, s.leg_min, s.leg_max.min(room.floor() as u32));
                let to = at + d.as_vec2() * length as f32;
                if area.holds(to, margin) && sketch.clear(at, to, half, rock, area, |id| id == before) {
                    next = Some((to, d));
                    break 'ways;
                }
            }
        }
        let Some((to, d)) = next else { break };
        let id = sketch.id();
        sketch.carve_segment(at, to, half, id);
        legs.push((at, to, d, id));
        at = to;
    }
    if legs.len() < 3 {
        return Err(format!("only {} legs of the drift fit", legs.len()));
    }

    // Pinches on legs long enough to hold one away from both ends.
    // A pinch keeps clear of the round ends of the legs before and after (within `half` of
    // the leg's ends).
    let clear_of_ends = (w + 1) / 2 + 1;
    let room = |l: &(Vec2, Vec2, IVec2, u32)| l.0.distance(l.1) as i32 - 2 * clear_of_ends - s.pinch_length as i32;
    let mut long: Vec<usize> = (0..legs.len()).filter(|&k| room(&legs[k]) >= 0).collect();
    if long.is_empty() {
        return Err(format!("no leg is long enough for a pinch of {} cells", s.pinch_length));
    }
    shuffle(rng, &mut long);
    let side = (w - 1) / 2;
    let pw = s.pinch_width as i32;
    for &k in long.iter().take(s.pinches as usize) {
        let (a, _, d, _) = legs[k];
        let offset = clear_of_ends + below(rng, room(&legs[k]) as u32 + 1) as i32;
        let first_free = -side + below(rng, (w - pw + 1) as u32) as i32;
        let across = d.perp();
        let cell = a.floor().as_ivec2() + d * offset;
        for step in 0..s.pinch_length as i32 {
            for c in -side..=side {
                if c < first_free || c >= first_free + pw {
                    let p = cell + d * step + across * c;
                    sketch.fill(p.x, p.y);
                }
            }
        }
        let corners =
            [cell + across * first_free, cell + d * (s.pinch_length as i32 - 1) + across * (first_free + pw - 1)];
        layout.pinches.push(Pinch { lo: corners[0].min(corners[1]), hi: corners[0].max(corners[1]), along: d });
    }
    let ports = legs.iter().map(|l| l.0).chain(Some(at)).collect();
    Ok(Part { start: first, facing: legs[0].2.as_vec2(), ports })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mines::tests::{is_free, valid_and_pure};
    use crate::touchable_cells;
    use cavenav_core::Cell;

    #[test]
    fn every_pinch_is_three_cells_wide_and_on_the_way() {
        let preset = Preset::paper();
        valid_and_pure(&preset, generate_pinches);
        let mut pinches = 0;
        for seed in 0..50 {
            let m = generate_pinches(&preset, seed).unwrap();
            assert!(!m.layout.pinches.is_empty(), "seed {seed}");
            let reached = touchable_cells(&m.map, preset.agent.radius).unwrap().iter().filter(|t| **t).count();
            for p in &m.layout.pinches {
                assert_eq!(p.width(), 3, "seed {seed}: {p:?}");
                // Every cross-section: the box's cells free, the cells beside it rock.
                let across = p.along.perp().abs();
                for y in p.lo.y..=p.hi.y {
                    for x in p.lo.x..=p.hi.x {
                        let c = IVec2::new(x, y);
                        assert!(is_free(&m.map, c.as_vec2() + 0.5), "seed {seed}: {p:?} at {c}");
                        for beside in [p.lo - across, p.hi + across] {
                            let b = if across.x != 0 { IVec2::new(beside.x, y) } else { IVec2::new(x, beside.y) };
                            assert_eq!(m.map.get(b.x, b.y), Cell::Wall, "seed {seed}: {p:?} beside {b}");
                        }
                    }
                }
                // On the way: with the pinch closed, part of the mine is out of reach.
                let mut closed = m.map.clone();
                for y in p.lo.y..=p.hi.y {
                    for x in p.lo.x..=p.hi.x {
                        closed.set(x as u32, y as u32, Cell::Wall);
                    }
                }
                let still = touchable_cells(&closed, preset.agent.radius).unwrap().iter().filter(|t| **t).count();
                assert!(still + 20 < reached, "seed {seed}: {p:?} is not on the way");
                pinches += 1;
            }
        }
        assert!(pinches >= 50 * 2, "{pinches} pinches in 50 maps");
    }
}
