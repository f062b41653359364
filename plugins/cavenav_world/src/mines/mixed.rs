//! Mixed mines: one map of `parts_across x parts_down` boxes, each holding a part drawn by one
//! of the other families (with that family's settings), the parts joined by drifts.
//!
//! With the `mixed` settings: the families (pillars, drifts, loops, chambers, ramps, pinches)
//! are shuffled and dealt to the boxes in turn, so a map of six boxes holds one of each. A part
//! is drawn with its family's settings, except that the counts (chambers, branches, rings,
//! spurs, pinches) are scaled to the box's share of the family's own map. A part that does not
//! fit its box is tried twice more, then its box stays rock. Neighbouring
//! boxes (across or down) are joined, in a random order, by a spanning tree of straight drifts
//! `drift_width` wide between their nearest ports (points on their drifts), where a join keeps
//! 2 cells of rock from every other part; then `extra_joins` more joins make loops round
//! whole parts. A map with fewer than two parts, or parts it cannot join, is drawn again.
//! The agent starts where the part of the first box that holds one starts.

use cavenav_core::{
    ChambersSettings, DriftsSettings, LoopsSettings, MixedSettings, PinchesSettings, Preset, RampsSettings,
};
use glam::Vec2;
use rand_chacha::ChaCha8Rng;

use super::sketch::{Area, Sketch};
use super::{chambers, drifts, generate, loops, pillars, pinches, ramps, Layout, MineMap, Part};
use crate::rng::shuffle;
use crate::WorldError;

/// The families a mixed map deals out.
const FAMILIES: [&str; 6] = ["pillars", "drifts", "loops", "chambers", "ramps", "pinches"];

/// Cells between neighbouring boxes, where the joins run.
const GAP: i32 = 2;

/// Rock a join keeps from the parts it does not join.
const JOIN_ROCK: f32 = 2.0;

/// Generates the mixed map of `seed` under `preset` (`mixed`, each family's section and
/// `agent.radius`).
///
/// Errors: [`WorldError::GenerationFailed`] when no two parts fit and join,
/// [`WorldError::BadRadius`].
pub fn generate_mixed(preset: &Preset, seed: u64) -> Result<MineMap, WorldError> {
    let s = &preset.mixed;
    generate("mixed", preset, seed, (s.width, s.height), |sketch, area, layout, rng| {
        plan(sketch, area, preset, s, layout, rng)
    })
}

/// A part drawn in a box, and the ids of what it carved.
struct Placed {
    part: Part,
    ids: (u32, u32),
}

fn plan(
    sketch: &mut Sketch,
    area: Area,
    preset: &Preset,
    s: &MixedSettings,
    layout: &mut Layout,
    rng: &mut ChaCha8Rng,
) -> Result<Part, String> {
    let (across, down) = (s.parts_across as i32, s.parts_down as i32);
    let mut families = FAMILIES;
    shuffle(rng, &mut families);
    let mut placed: Vec<Option<Placed>> = Vec::new();
    for k in 0..across * down {
        let (i, j) = (k % across, k / across);
        let cell = Area {
            x0: area.x0 + area.width() * i / across,
            y0: area.y0 + area.height() * j / down,
            x1: area.x0 + area.width() * (i + 1) / across,
            y1: area.y0 + area.height() * (j + 1) / down,
        };
        let family = families[k as usize % families.len()];
        let mut part = None;
        for _ in 0..3 {
            let (first, before) = (sketch.next_id(), (sketch.clone(), layout.clone()));
            match draw(family, sketch, cell.shrink(GAP), preset, layout, rng) {
                Ok(p) => {
                    part = Some(Placed { part: p, ids: (first, sketch.next_id() - 1) });
                    layout.parts.push(family);
                    break;
                }
                // What a part that did not fit carved is undone.
                Err(_) => (*sketch, *layout) = before,
            }
        }
        placed.push(part);
    }

    // Joins between neighbouring boxes, in a random order: first a spanning tree, then extras.
    let index = |i: i32, j: i32| (j * across + i) as usize;
    let mut pairs: Vec<(usize, usize)> = Vec::new();
    for j in 0..down {
        for i in 0..across {
            if i + 1 < across {
                pairs.push((index(i, j), index(i + 1, j)));
            }
            if j + 1 < down {
                pairs.push((index(i, j), index(i, j + 1)));
            }
        }
    }
    shuffle(rng, &mut pairs);
    let half = s.drift_width / 2.0;
    let mut group: Vec<usize> = (0..placed.len()).collect();
    let mut extras = s.extra_joins;
    for (a, b) in pairs {
        let (Some(pa), Some(pb)) = (&placed[a], &placed[b]) else { continue };
        let tree = group[a] != group[b];
        if !tree && extras == 0 {
            continue;
        }
        let ((la, ha), (lb, hb)) = (pa.ids, pb.ids);
        let joins = |id: u32| (la..=ha).contains(&id) || (lb..=hb).contains(&id);
        let Some((from, to)) = nearest_ports(&pa.part.ports, &pb.part.ports)
            .into_iter()
            .find(|&(from, to)| sketch.clear(from, to, half, JOIN_ROCK, area, joins))
        else {
            continue;
        };
        let id = sketch.id();
        sketch.carve_segment(from, to, half, id);
        if tree {
            let (ga, gb) = (group[a], group[b]);
            for g in group.iter_mut().filter(|g| **g == gb) {
                *g = ga;
            }
        } else {
            extras -= 1;
        }
    }
    // Every part joined into one mine, or draw again.
    let parts: Vec<usize> = (0..placed.len()).filter(|&k| placed[k].is_some()).collect();
    let Some(&first) = parts.first() else { return Err("no part fits its box".into()) };
    if parts.len() < 2 || parts.iter().any(|&k| group[k] != group[first]) {
        return Err(format!("the {} parts drawn could not all be joined", parts.len()));
    }
    match placed.swap_remove(first) {
        Some(placed) => Ok(placed.part),
        None => Err("no part fits its box".into()),
    }
}

/// The part of `family` in `cell`: drawn with the family's settings, its counts (chambers,
/// branches, rings, spurs, pinches) scaled to the box's share of the family's own map, at
/// least 1 (2 chambers), chambers at most a fifth of the box's side across, ramp legs from
/// half its side.
fn draw(
    family: &str,
    sketch: &mut Sketch,
    cell: Area,
    preset: &Preset,
    layout: &mut Layout,
    rng: &mut ChaCha8Rng,
) -> Result<Part, String> {
    let side = cell.width().min(cell.height()).max(0) as u32;
    let scaled = |count: u32, least: u32, (w, h): (u32, u32)| {
        let share = (cell.width() * cell.height()) as f32 / (w * h) as f32;
        ((count as f32 * share).round() as u32).clamp(least.min(count), count)
    };
    match family {
        "pillars" => pillars::plan(sketch, cell, &preset.pillars, layout, rng),
        "drifts" => {
            let s = &preset.drifts;
            let s = DriftsSettings { branches: scaled(s.branches, 1, (s.width, s.height)), ..s.clone() };
            drifts::plan(sketch, cell, &s, layout, rng)
        }
        "loops" => {
            let s = &preset.loops;
            let size = (s.width, s.height);
            let s = LoopsSettings { loops: scaled(s.loops, 1, size), spurs: scaled(s.spurs, 1, size), ..s.clone() };
            loops::plan(sketch, cell, &s, layout, rng)
        }
        "chambers" => {
            let s = &preset.chambers;
            let chamber_max = s.chamber_max.min(side / 5).max(s.chamber_min);
            let s = ChambersSettings { chambers: scaled(s.chambers, 2, (s.width, s.height)), chamber_max, ..s.clone() };
            chambers::plan(sketch, cell, &s, layout, rng)
        }
        "ramps" => {
            let s = &preset.ramps;
            let leg_min = s.leg_min.min(side / 2).max(1);
            ramps::plan(
                sketch,
                cell,
                &RampsSettings { leg_min, leg_max: s.leg_max.max(leg_min), ..s.clone() },
                layout,
                rng,
            )
        }
        _ => {
            let s = &preset.pinches;
            let s = PinchesSettings { pinches: scaled(s.pinches, 1, (s.width, s.height)), ..s.clone() };
            pinches::plan(sketch, cell, &s, layout, rng)
        }
    }
}

/// Up to 6 pairs of ports, one of each part, nearest first.
fn nearest_ports(a: &[Vec2], b: &[Vec2]) -> Vec<(Vec2, Vec2)> {
    let mut pairs: Vec<(f32, Vec2, Vec2)> =
        a.iter().flat_map(|&p| b.iter().map(move |&q| (p.distance(q), p, q))).collect();
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
    pairs.into_iter().take(6).map(|(_, p, q)| (p, q)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mines::tests::{holes, is_free, valid_and_pure, SEEDS};

    #[test]
    fn a_mixed_mine_holds_every_family_in_a_bigger_map() {
        let preset = Preset::paper();
        valid_and_pure(&preset, generate_mixed);
        let mut complete = 0;
        for seed in 0..SEEDS {
            let m = generate_mixed(&preset, seed).unwrap();
            assert_eq!((m.map.width(), m.map.height()), (120, 90));
            let mut families = m.layout.parts.clone();
            families.sort_unstable();
            families.dedup();
            assert!(families.len() >= 4, "seed {seed}: only {families:?}");
            complete += usize::from(families.len() == FAMILIES.len());
            // The parts' features survive the joins: pillars and rings to go round, pinches
            // open, switchbacks and dead ends in place.
            if families.contains(&"pillars") || families.contains(&"loops") {
                assert!(holes(&m.map, preset.agent.radius) >= 1, "seed {seed}: no loop");
            }
            for p in &m.layout.pinches {
                assert!(is_free(&m.map, p.lo.as_vec2() + 0.5) && is_free(&m.map, p.hi.as_vec2() + 0.5), "seed {seed}");
            }
            for d in &m.layout.dead_ends {
                assert!(is_free(&m.map, d.end), "seed {seed}: {d:?}");
            }
        }
        assert!(complete * 10 >= SEEDS as usize * 7, "only {complete} maps hold all six families");
    }

    #[test]
    fn one_box_is_not_a_mix() {
        let mut preset = Preset::paper();
        (preset.mixed.parts_across, preset.mixed.parts_down) = (1, 1);
        let err = generate_mixed(&preset, 0).unwrap_err().to_string();
        assert!(err.contains("mixed") && err.contains("joined"), "{err}");
    }
}
