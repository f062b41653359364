//! Map families of mines (beyond the paper), each a seeded generator with its own preset section:
//!
//! - `pillars` ([`generate_pillars`]): a room-and-pillar panel;
//! - `drifts` ([`generate_drifts`]): a drift with side branches at varied angles, all dead ends;
//! - `loops` ([`generate_loops`]): drifts round pillar blocks, joined by drifts;
//! - `chambers` ([`generate_chambers`]): chambers joined by narrow passages;
//! - `ramps` ([`generate_ramps`]): a ramp down the map in legs joined by sharp switchbacks;
//! - `pinches` ([`generate_pinches`]): a winding drift with pinch points 3 cells wide;
//! - `mixed` ([`generate_mixed`]): one part of each of these in a larger map, joined by drifts.
//!
//! Every family draws the same way. Its plan carves shapes (segments of a drift, boxes,
//! ellipses) into rock, each new drift only where its band and `rock` cells round it are still
//! rock or belong to the drift it leaves, so that drifts meet only where the plan joins them.
//! Then every cell the agent's body cannot touch from the start is filled in (as in the caves:
//! [`crate::touchable_cells`] from the start is then every free cell), and the map is checked
//! with [`crate::check_map`]. A plan that does not fit, or a map that fails the check, is drawn
//! again from the next attempt's stream, `derive_seed(seed, SeedStream::Map, attempt)`, at most
//! [`crate::MAX_ATTEMPTS`] times, then [`WorldError::GenerationFailed`]. Every loop is bounded,
//! and all randomness comes from that stream, so the same preset and seed give the same map.

mod chambers;
mod drifts;
mod loops;
mod mixed;
mod pillars;
mod pinches;
mod ramps;
mod sketch;
#[cfg(test)]
mod tests;

use cavenav_core::{derive_seed, CaveMap, Cell, Preset, SeedStream};
use glam::{IVec2, Vec2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::grid::{clearance_mask, dilate, disk_stencil, flood_fill, Dims};
use crate::{check_map, WorldError, MAX_ATTEMPTS};
use sketch::{heading_along, snap, Area, Sketch};

pub use chambers::generate_chambers;
pub use drifts::generate_drifts;
pub use loops::generate_loops;
pub use mixed::generate_mixed;
pub use pillars::generate_pillars;
pub use pinches::generate_pinches;
pub use ramps::generate_ramps;

/// A mine map and what its plan drew.
#[derive(Clone, Debug, PartialEq)]
pub struct MineMap {
    /// The map (no goal yet), start set, facing along its drift.
    pub map: CaveMap,
    /// The features drawn, for tests and statistics.
    pub layout: Layout,
    /// The draw that produced the map (0 unless earlier draws did not fit).
    pub attempt: u64,
}

/// The features a plan drew. Positions are in cells, on the map as drawn (before cells the body
/// cannot touch were filled in).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Layout {
    /// Pillars left standing in room-and-pillar panels.
    pub pillars: u32,
    /// Side branches, each ending in a dead end.
    pub dead_ends: Vec<DeadEnd>,
    /// Drifts round pillar blocks.
    pub rings: Vec<Ring>,
    /// Passages between chambers.
    pub passages: Vec<Passage>,
    /// Switchbacks of ramps.
    pub switchbacks: Vec<Switchback>,
    /// Pinch points.
    pub pinches: Vec<Pinch>,
    /// The families of a mixed map's parts, in the order drawn.
    pub parts: Vec<&'static str>,
}

/// The end of a side branch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DeadEnd {
    /// The end of the branch's centre line.
    pub end: Vec2,
    /// The branch's direction there (a unit vector).
    pub dir: Vec2,
    /// The angle between the branch and the way on along the drift it leaves, degrees.
    pub angle_deg: f32,
}

/// A drift round a pillar block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ring {
    /// The middle of the pillar block.
    pub centre: Vec2,
    /// The block's radius: the distance from its middle to the nearest carved cell centre is
    /// at least this.
    pub block: f32,
}

/// A passage between two chambers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Passage {
    /// Where it leaves the first chamber (on its rim).
    pub from: Vec2,
    /// Where it enters the second (on its rim).
    pub to: Vec2,
    /// Its width, cells.
    pub width: f32,
}

/// A switchback: a leg of a ramp from `from` to `apex`, and the next from `apex` to `to`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Switchback {
    /// The first leg's start.
    pub from: Vec2,
    /// Where the way on turns back.
    pub apex: Vec2,
    /// The second leg's end.
    pub to: Vec2,
    /// How far the way on turns, degrees (180 would be straight back).
    pub turn_deg: f32,
}

/// A pinch point: the cells `lo..=hi` (a box) are the only free ones across the drift over its
/// length; the cells beside the box, across the drift, are rock.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pinch {
    /// The box's first cell.
    pub lo: IVec2,
    /// The box's last cell.
    pub hi: IVec2,
    /// The drift's axis through the pinch (a unit axis vector).
    pub along: IVec2,
}

impl Pinch {
    /// Free cells across the drift at the pinch.
    pub fn width(&self) -> i32 {
        let span = self.hi - self.lo + IVec2::ONE;
        if self.along.x != 0 {
            span.y
        } else {
            span.x
        }
    }
}

/// What a family drew into its box: where the agent may start and which way it faces, and
/// where drifts from other parts may join it (points on its drifts' centre lines).
pub(crate) struct Part {
    pub start: Vec2,
    pub facing: Vec2,
    pub ports: Vec<Vec2>,
}

/// Draws a family's map of `w x h` cells: `plan` carves into the whole map less its border,
/// then [`finish`] makes the map. Redraws as the module's doc says.
pub(crate) fn generate(
    generator: &'static str,
    preset: &Preset,
    seed: u64,
    (w, h): (u32, u32),
    plan: impl Fn(&mut Sketch, Area, &mut Layout, &mut ChaCha8Rng) -> Result<Part, String>,
) -> Result<MineMap, WorldError> {
    let radius = preset.agent.radius;
    if !(radius > 0.0 && radius < 8.0) {
        return Err(WorldError::BadRadius(radius));
    }
    let mut why = String::new();
    for attempt in 0..MAX_ATTEMPTS {
        let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, SeedStream::Map, attempt));
        let mut sketch = Sketch::new(w, h);
        let mut layout = Layout::default();
        let drawn = plan(&mut sketch, Area::inside(w, h, 1), &mut layout, &mut rng)
            .and_then(|part| finish(&sketch, &part, preset));
        match drawn {
            Ok(map) => return Ok(MineMap { map, layout, attempt }),
            Err(reason) => why = reason,
        }
    }
    Err(WorldError::GenerationFailed { generator, seed, attempts: MAX_ATTEMPTS, why })
}

/// The map of `sketch`: every cell the body (`agent.radius`) can touch from the part's start is
/// free, every other cell wall; the start at the centre of its cell, facing along the part's
/// way in whole turns of 5 degrees. Errors when the body does not fit at the start or the map
/// fails [`check_map`].
fn finish(sketch: &Sketch, part: &Part, preset: &Preset) -> Result<CaveMap, String> {
    let dims = Dims { w: sketch.w, h: sketch.h };
    let walls = sketch.walls();
    let body = disk_stencil(preset.agent.radius);
    let safe = clearance_mask(&walls, dims, &body);
    let start = snap(part.start);
    let (sx, sy) = (start.x as i64, start.y as i64);
    if sx < 0 || sy < 0 || sx >= dims.w as i64 || sy >= dims.h as i64 || !safe[sy as usize * dims.w + sx as usize] {
        return Err(format!("the body does not fit at the start ({}, {})", start.x, start.y));
    }
    let mut reach = vec![false; dims.len()];
    flood_fill(&safe, dims, &[sy as usize * dims.w + sx as usize], &mut reach, &mut Vec::new());
    let touch = dilate(&reach, &walls, dims, &body);
    let mut map = CaveMap::filled(dims.w as u32, dims.h as u32, Cell::Wall);
    for (i, _) in touch.iter().enumerate().filter(|(_, t)| **t) {
        map.set((i % dims.w) as u32, (i / dims.w) as u32, Cell::Free);
    }
    map.start = start;
    map.start_heading_deg = heading_along(part.facing);
    check_map(&map, preset, "the generated map").map_err(|e| e.to_string())?;
    Ok(map)
}
