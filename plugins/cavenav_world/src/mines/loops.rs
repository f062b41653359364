//! Loops: drifts that run round pillar blocks, the rings joined into one mine by drifts, and a
//! few dead-end spurs.
//!
//! With the `loops` settings: up to `loops` rings, each a polygon of 4 to 6 corners round a
//! block of rock of radius `block_min..=block_max`, its corners jittered in angle and radius.
//! A ring is only cut where it keeps `rock` cells from everything carved before, and (after
//! the first) where a straight drift joins one of its corners to the nearest corner of a ring
//! already there, missing both blocks. Then `spurs` short dead-end drifts point out from ring
//! corners. Every ring is a loop the agent can drive round; the joins form a tree, so there
//! are no other loops. The agent starts at a corner of the first ring, facing along it.

use cavenav_core::{LoopsSettings, Preset};
use glam::Vec2;
use rand_chacha::ChaCha8Rng;

use super::sketch::{angle_of, dir, distance_to_segment, uniform, Area, Sketch};
use super::{generate, DeadEnd, Layout, MineMap, Part, Ring};
use crate::rng::below;
use crate::WorldError;

/// Tries per ring (and per spur) wanted before the plan settles for fewer.
const TRIES: u32 = 30;

/// Generates the loops map of `seed` under `preset` (`loops`, `agent.radius`).
///
/// Errors: [`WorldError::GenerationFailed`] when not even one ring fits, [`WorldError::BadRadius`].
pub fn generate_loops(preset: &Preset, seed: u64) -> Result<MineMap, WorldError> {
    let s = &preset.loops;
    generate("loops", preset, seed, (s.width, s.height), |sketch, area, layout, rng| plan(sketch, area, s, layout, rng))
}

/// A ring drawn: its block's middle and corners, and its ids.
struct Drawn {
    centre: Vec2,
    corners: Vec<Vec2>,
    ids: (u32, u32),
}

/// Draws rings, their joins and spurs into `area`.
pub(crate) fn plan(
    sketch: &mut Sketch,
    area: Area,
    s: &LoopsSettings,
    layout: &mut Layout,
    rng: &mut ChaCha8Rng,
) -> Result<Part, String> {
    let (half, rock) = (s.drift_width / 2.0, s.rock as f32);
    let mut rings: Vec<Drawn> = Vec::new();
    for _ in 0..s.loops * TRIES {
        if rings.len() as u32 == s.loops {
            break;
        }
        let block = uniform(rng, s.block_min as f32, s.block_max as f32 + 1.0);
        let radius = block + half;
        let Some(centre) = area.point(rng, radius * 1.2 + half + rock) else { continue };
        let sides = 4 + below(rng, 3);
        let step = 360.0 / sides as f32;
        let phase = uniform(rng, 0.0, step);
        let corners: Vec<Vec2> = (0..sides)
            .map(|k| {
                let angle = phase + k as f32 * step + uniform(rng, -0.2, 0.2) * step;
                centre + dir(angle) * radius * uniform(rng, 0.85, 1.2)
            })
            .collect();
        let edges = || (0..corners.len()).map(|k| (corners[k], corners[(k + 1) % corners.len()]));
        // The block keeps rock round its middle, and the ring keeps rock from everything else.
        let inner = edges().map(|(a, b)| distance_to_segment(centre, a, b)).fold(f32::MAX, f32::min) - half;
        if inner < 1.5
            || !edges().all(|(a, b)| area.holds(a, half + rock) && sketch.clear(a, b, half, rock, area, |_| false))
        {
            continue;
        }
        // A join to the nearest corner of a ring already drawn, missing both blocks.
        let join = if rings.is_empty() {
            None
        } else {
            let Some(join) = nearest_join(&rings, &corners, centre) else { continue };
            let (lo, hi) = rings[join.0].ids;
            if !sketch.clear(join.1, join.2, half, rock, area, |id| (lo..=hi).contains(&id)) {
                continue;
            }
            Some(join)
        };
        let first = sketch.next_id();
        for (a, b) in edges() {
            let id = sketch.id();
            sketch.carve_segment(a, b, half, id);
        }
        if let Some((_, from, to)) = join {
            let id = sketch.id();
            sketch.carve_segment(from, to, half, id);
        }
        layout.rings.push(Ring { centre, block: inner });
        rings.push(Drawn { centre, corners, ids: (first, sketch.next_id() - 1) });
    }
    let Some(ring) = rings.first() else {
        return Err(format!("no ring fits in a {} x {} box", area.width(), area.height()));
    };
    let (start, facing) = (ring.corners[0], ring.corners[1] - ring.corners[0]);

    let mut spurs = 0;
    for _ in 0..s.spurs * TRIES {
        if spurs == s.spurs {
            break;
        }
        let ring = &rings[below(rng, rings.len() as u32) as usize];
        let corner = ring.corners[below(rng, ring.corners.len() as u32) as usize];
        let out = angle_of(corner - ring.centre) + uniform(rng, -40.0, 40.0);
        let end = corner + dir(out) * uniform(rng, 6.0, 15.0);
        let (lo, hi) = ring.ids;
        let misses = distance_to_segment(ring.centre, corner, end) >= corner.distance(ring.centre) - 0.5;
        if misses
            && area.holds(end, half + rock)
            && sketch.clear(corner, end, half, rock, area, |id| (lo..=hi).contains(&id))
        {
            let id = sketch.id();
            sketch.carve_segment(corner, end, half, id);
            layout.dead_ends.push(DeadEnd { end, dir: dir(out), angle_deg: 0.0 });
            spurs += 1;
        }
    }
    let ports = rings.iter().flat_map(|r| r.corners.iter().copied()).collect();
    Ok(Part { start, facing, ports })
}

/// The join from a corner of the new ring (round `centre`) to the nearest corner of a ring
/// drawn before, among those that point away from both blocks (they come no nearer a block's
/// middle than their corner there): (ring index, from, to).
fn nearest_join(rings: &[Drawn], corners: &[Vec2], centre: Vec2) -> Option<(usize, Vec2, Vec2)> {
    let mut best: Option<(f32, usize, Vec2, Vec2)> = None;
    for (k, ring) in rings.iter().enumerate() {
        for &from in corners {
            for &to in &ring.corners {
                let d = from.distance(to);
                let misses = distance_to_segment(centre, from, to) >= from.distance(centre) - 0.5
                    && distance_to_segment(ring.centre, from, to) >= to.distance(ring.centre) - 0.5;
                if misses && best.is_none_or(|b| d < b.0) {
                    best = Some((d, k, from, to));
                }
            }
        }
    }
    best.map(|(_, k, from, to)| (k, from, to))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mines::tests::{holes, is_free, valid_and_pure};

    #[test]
    fn every_ring_is_a_loop_round_solid_rock() {
        let preset = Preset::paper();
        valid_and_pure(&preset, generate_loops);
        let mut rings = 0;
        for seed in 0..50 {
            let m = generate_loops(&preset, seed).unwrap();
            for r in &m.layout.rings {
                assert!(!is_free(&m.map, r.centre), "seed {seed}: the block of {r:?} is open");
                assert!(r.block >= 1.5, "seed {seed}: {r:?}");
            }
            // Each ring is one loop the body can drive round, and the joins add none.
            let loops = holes(&m.map, preset.agent.radius);
            assert_eq!(loops, m.layout.rings.len(), "seed {seed}");
            rings += loops;
        }
        assert!(rings >= 50 * 2, "{rings} rings in 50 maps");
    }
}
