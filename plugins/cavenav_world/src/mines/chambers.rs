//! Chambers joined by narrow passages.
//!
//! With the `chambers` settings: up to `chambers` chambers, ellipses with half-axes in
//! `chamber_min..=chamber_max`, each at the best of a few random places (the farthest from the
//! chambers already there; the first, the farthest from the box's middle), so that at least `2 rock + 2` cells of rock lie between any two. Straight passages `passage_width` wide join their middles: a minimum spanning tree
//! over the chambers (shortest first), a passage only where, from rim to rim, it keeps `rock`
//! cells from every chamber but its two, then each other such passage with probability `extra`
//! (a loop). A draw with fewer than half the chambers wanted, or whose passages cannot join
//! them all, is drawn again. The agent starts in the middle of
//! the first chamber, facing its first passage.

use cavenav_core::{ChambersSettings, Preset};
use glam::Vec2;
use rand_chacha::ChaCha8Rng;

use super::sketch::{uniform, Area, Sketch};
use super::{generate, Layout, MineMap, Part, Passage};
use crate::rng::chance;
use crate::WorldError;

/// Tries per chamber wanted before the plan settles for fewer.
const TRIES: u32 = 20;

/// Places each try compares.
const PLACES: u32 = 8;

/// Generates the chambers map of `seed` under `preset` (`chambers`, `agent.radius`).
///
/// Errors: [`WorldError::GenerationFailed`] when fewer than two chambers fit, or passages
/// never join them all; [`WorldError::BadRadius`].
pub fn generate_chambers(preset: &Preset, seed: u64) -> Result<MineMap, WorldError> {
    let s = &preset.chambers;
    generate("chambers", preset, seed, (s.width, s.height), |sketch, area, layout, rng| {
        plan(sketch, area, s, layout, rng)
    })
}

/// Draws chambers and their passages into `area`.
pub(crate) fn plan(
    sketch: &mut Sketch,
    area: Area,
    s: &ChambersSettings,
    layout: &mut Layout,
    rng: &mut ChaCha8Rng,
) -> Result<Part, String> {
    let (half, rock) = (s.passage_width / 2.0, s.rock as f32);
    let (lo, hi) = (s.chamber_min as f32, s.chamber_max as f32 + 1.0);
    // (middle, half-axes, id)
    let mut chambers: Vec<(Vec2, Vec2, u32)> = Vec::new();
    for _ in 0..s.chambers * TRIES {
        if chambers.len() as u32 == s.chambers {
            break;
        }
        // The best of a few places: the one farthest from the chambers already there.
        let r = Vec2::new(uniform(rng, lo, hi), uniform(rng, lo, hi));
        // The first chamber goes as far from the box's middle as it can, leaving room for others.
        let gap = |c: Vec2| match chambers.is_empty() {
            true => c.distance(area.centre()),
            false => chambers
                .iter()
                .map(|&(c2, r2, _)| c.distance(c2) - r.max_element() - r2.max_element())
                .fold(f32::MAX, f32::min),
        };
        let mut best: Option<(f32, Vec2)> = None;
        for _ in 0..PLACES {
            let place = area.point(rng, r.max_element() + rock + 1.0);
            if let Some(c) = place.filter(|&c| best.is_none_or(|(g, _)| gap(c) > g)) {
                best = Some((gap(c), c));
            }
        }
        let Some((gap, c)) = best else { continue };
        if gap >= 2.0 * rock + 2.0 {
            let id = sketch.id();
            sketch.carve_ellipse(c, r, id);
            chambers.push((c, r, id));
        }
    }
    // At least half the chambers wanted, and two.
    if chambers.len() < 2 || (chambers.len() as u32) * 2 < s.chambers {
        return Err(format!("only {} chambers fit in a {} x {} box", chambers.len(), area.width(), area.height()));
    }

    // Every pair, shortest first; the tree, then the extras.
    let mut pairs: Vec<(f32, usize, usize)> = Vec::new();
    for a in 0..chambers.len() {
        for b in a + 1..chambers.len() {
            pairs.push((chambers[a].0.distance(chambers[b].0), a, b));
        }
    }
    pairs.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
    let mut group: Vec<usize> = (0..chambers.len()).collect();
    let mut first_passage: Option<Vec2> = None;
    let mut joined = 1;
    let mut extras = Vec::new();
    for &(_, a, b) in &pairs {
        let ((ca, ra, ia), (cb, rb, ib)) = (chambers[a], chambers[b]);
        let (ga, gb) = (group[a], group[b]);
        if ga == gb {
            extras.push((a, b));
            continue;
        }
        let p = passage(ca, ra, cb, rb, s.passage_width);
        if !sketch.clear(p.from, p.to, half, rock, area, |id| id == ia || id == ib) {
            continue;
        }
        let id = sketch.id();
        sketch.carve_segment(ca, cb, half, id);
        layout.passages.push(p);
        for g in group.iter_mut().filter(|g| **g == gb) {
            *g = ga;
        }
        joined += 1;
        if a == 0 && first_passage.is_none() {
            first_passage = Some(cb - ca);
        }
    }
    if joined < chambers.len() {
        return Err(format!("passages join only {joined} of {} chambers", chambers.len()));
    }
    for (a, b) in extras {
        let ((ca, ra, ia), (cb, rb, ib)) = (chambers[a], chambers[b]);
        let p = passage(ca, ra, cb, rb, s.passage_width);
        if chance(rng, s.extra) && sketch.clear(p.from, p.to, half, rock, area, |id| id == ia || id == ib) {
            let id = sketch.id();
            sketch.carve_segment(ca, cb, half, id);
            layout.passages.push(p);
        }
    }
    let start = chambers[0].0;
    let facing = first_passage.unwrap_or(Vec2::NEG_Y);
    Ok(Part { start, facing, ports: chambers.iter().map(|c| c.0).collect() })
}

/// The passage between the chambers round `a` and `b`: from rim to rim along the line joining
/// their middles.
fn passage(a: Vec2, ra: Vec2, b: Vec2, rb: Vec2, width: f32) -> Passage {
    let u = (b - a).normalize_or_zero();
    // The ellipse's radius along u: 1 / |u / r|.
    let rim = |r: Vec2| 1.0 / (u / r).length().max(f32::MIN_POSITIVE);
    Passage { from: a + u * rim(ra), to: b - u * rim(rb), width }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mines::tests::{free_run, is_free, valid_and_pure};

    #[test]
    fn chambers_are_joined_by_passages_narrower_than_they_are() {
        let preset = Preset::paper();
        valid_and_pure(&preset, generate_chambers);
        let width = preset.chambers.passage_width;
        for seed in 0..50 {
            let m = generate_chambers(&preset, seed).unwrap();
            assert!(m.layout.passages.len() >= 3, "seed {seed}: {} passages", m.layout.passages.len());
            for p in &m.layout.passages {
                // Across the passage's middle, the open width is about the passage's (its cells
                // are those within half the width of the line); along it, the rims are apart.
                let mid = (p.from + p.to) / 2.0;
                assert!(is_free(&m.map, mid), "seed {seed}: {p:?}");
                let along = (p.to - p.from).normalize();
                let across = free_run(&m.map, mid, along.perp());
                assert!(across <= width + 2.0, "seed {seed}: {p:?} is {across} wide");
                assert!(p.from.distance(p.to) >= 4.0, "seed {seed}: {p:?} is no passage");
            }
        }
    }
}
