//! Room-and-pillar panels: a box of open ground with square pillars of rock left standing on a
//! grid, the rooms (entries) and crosscuts running between them.
//!
//! With the `pillars` settings: the panel holds as many pillars of `pillar` cells, `entry_width`
//! apart, as the box fits, centred in it. Each pillar is taken out with probability `robbed`,
//! and each side of a standing one gives up to `pillar_jitter` cells. The crosscuts are the
//! stretches of entry between two neighbouring intersections; each is closed by rubble with
//! probability `blocked`, in a shuffled order, but only while every intersection stays
//! reachable from every other. The agent starts at an intersection on the panel's rim, facing
//! into it.

use cavenav_core::{PillarsSettings, Preset};
use glam::Vec2;
use rand_chacha::ChaCha8Rng;

use super::sketch::{Area, Sketch};
use super::{generate, Layout, MineMap, Part};
use crate::rng::{below, chance, shuffle};
use crate::WorldError;

/// Generates the room-and-pillar map of `seed` under `preset` (`pillars`, `agent.radius`).
///
/// Errors: [`WorldError::GenerationFailed`] when the map is too small for one pillar and its
/// entries, [`WorldError::BadRadius`].
pub fn generate_pillars(preset: &Preset, seed: u64) -> Result<MineMap, WorldError> {
    let s = &preset.pillars;
    generate("pillars", preset, seed, (s.width, s.height), |sketch, area, layout, rng| {
        plan(sketch, area, s, layout, rng)
    })
}

/// Draws a panel into `area`.
pub(crate) fn plan(
    sketch: &mut Sketch,
    area: Area,
    s: &PillarsSettings,
    layout: &mut Layout,
    rng: &mut ChaCha8Rng,
) -> Result<Part, String> {
    let (p, e) = (s.pillar as i32, s.entry_width as i32);
    let pitch = p + e;
    let (nx, ny) = ((area.width() - e) / pitch, (area.height() - e) / pitch);
    if nx < 1 || ny < 1 {
        return Err(format!(
            "a {} x {} box holds no pillar of {p} cells with entries of {e}",
            area.width(),
            area.height()
        ));
    }
    let x0 = area.x0 + (area.width() - (nx * pitch + e)) / 2;
    let y0 = area.y0 + (area.height() - (ny * pitch + e)) / 2;
    let id = sketch.id();
    sketch.carve_box(Area { x0, y0, x1: x0 + nx * pitch + e, y1: y0 + ny * pitch + e }, id);

    // Pillars (i, j) for i < nx, j < ny; intersections (a, b) for a <= nx, b <= ny.
    let jitter = |rng: &mut ChaCha8Rng| below(rng, s.pillar_jitter + 1) as i32;
    for j in 0..ny {
        for i in 0..nx {
            if chance(rng, s.robbed) {
                continue;
            }
            let (px, py) = (x0 + e + i * pitch, y0 + e + j * pitch);
            let (l, t, r, b) = (jitter(rng), jitter(rng), jitter(rng), jitter(rng));
            sketch.fill_box(Area { x0: px + l, y0: py + t, x1: px + p - r, y1: py + p - b });
            layout.pillars += 1;
        }
    }

    // Crosscuts: (a, b, across) joins intersection (a, b) to (a + 1, b) when across, else to
    // (a, b + 1).
    let nodes = |a: i32, b: i32| (b * (nx + 1) + a) as usize;
    let mut cuts: Vec<(i32, i32, bool)> = Vec::new();
    for b in 0..=ny {
        for a in 0..=nx {
            if a < nx {
                cuts.push((a, b, true));
            }
            if b < ny {
                cuts.push((a, b, false));
            }
        }
    }
    shuffle(rng, &mut cuts);
    let mut open = vec![true; cuts.len()];
    for k in 0..cuts.len() {
        if !chance(rng, s.blocked) {
            continue;
        }
        open[k] = false;
        if !connected(&cuts, &open, (nx + 1) as usize * (ny + 1) as usize, nodes) {
            open[k] = true;
            continue;
        }
        let (a, b, across) = cuts[k];
        let (cx, cy) = (x0 + a * pitch, y0 + b * pitch);
        let rubble = if across {
            Area { x0: cx + e, y0: cy, x1: cx + pitch, y1: cy + e }
        } else {
            Area { x0: cx, y0: cy + e, x1: cx + e, y1: cy + pitch }
        };
        sketch.fill_box(rubble);
    }

    // The rim's intersections: ports, and the start with its way in.
    let middle =
        |a: i32, b: i32| Vec2::new((x0 + a * pitch) as f32, (y0 + b * pitch) as f32) + Vec2::splat(e as f32 / 2.0);
    let mut rim: Vec<(Vec2, Vec2)> = Vec::new();
    for b in 0..=ny {
        for a in 0..=nx {
            let inward = if a == 0 {
                Vec2::X
            } else if a == nx {
                Vec2::NEG_X
            } else if b == 0 {
                Vec2::Y
            } else if b == ny {
                Vec2::NEG_Y
            } else {
                continue;
            };
            rim.push((middle(a, b), inward));
        }
    }
    let (start, facing) = rim[below(rng, rim.len() as u32) as usize];
    Ok(Part { start, facing, ports: rim.iter().map(|r| r.0).collect() })
}

/// Whether the open crosscuts join all `count` intersections.
fn connected(cuts: &[(i32, i32, bool)], open: &[bool], count: usize, node: impl Fn(i32, i32) -> usize) -> bool {
    let mut parent: Vec<usize> = (0..count).collect();
    fn find(parent: &mut [usize], mut a: usize) -> usize {
        while parent[a] != a {
            parent[a] = parent[parent[a]];
            a = parent[a];
        }
        a
    }
    let mut joined = 1;
    for (&(a, b, across), _) in cuts.iter().zip(open).filter(|(_, o)| **o) {
        let (u, v) = (node(a, b), if across { node(a + 1, b) } else { node(a, b + 1) });
        let (ru, rv) = (find(&mut parent, u), find(&mut parent, v));
        if ru != rv {
            parent[ru] = rv;
            joined += 1;
        }
    }
    joined == count
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mines::tests::{holes, valid_and_pure};

    #[test]
    fn panels_are_valid_pure_and_full_of_pillars_to_drive_round() {
        let preset = Preset::paper();
        valid_and_pure(&preset, generate_pillars);
        for seed in 0..50 {
            let m = generate_pillars(&preset, seed).unwrap();
            // 5 x 4 pillars in 80 x 60; some robbed, some joined by rubble, most to go round.
            assert!(m.layout.pillars >= 12, "seed {seed}: {} pillars", m.layout.pillars);
            let loops = holes(&m.map, preset.agent.radius);
            assert!(loops >= 5, "seed {seed}: only {loops} pillars to drive round");
        }
    }

    #[test]
    fn rubble_never_cuts_the_panel() {
        // Every crosscut that may close does: the panel is a tree of intersections, and every
        // part of it still reachable.
        let mut preset = Preset::paper();
        preset.pillars.blocked = 1.0;
        preset.pillars.robbed = 0.0;
        for seed in 0..10 {
            let m = generate_pillars(&preset, seed).unwrap();
            // A spanning tree of the 6 x 5 intersections leaves no loop at all.
            assert_eq!(holes(&m.map, preset.agent.radius), 0, "seed {seed}");
            // The 80 x 60 panel: 70 x 57 cells, less 20 pillars of 64 and 20 rubble heaps of 40.
            assert!(m.map.free_cells().count() > 1500, "seed {seed}: the panel was cut");
        }
    }

    #[test]
    fn too_small_a_map_fails_with_a_reason() {
        let mut preset = Preset::paper();
        preset.pillars.width = 16;
        preset.pillars.pillar = 12;
        let err = generate_pillars(&preset, 0).unwrap_err().to_string();
        assert!(err.contains("pillars") && err.contains("holds no pillar"), "{err}");
    }
}
