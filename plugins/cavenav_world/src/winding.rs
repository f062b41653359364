//! The authors' "winding" generator: one self-avoiding walk on a lattice, widened into corridors.
//!
//! Faithful to their code (see `shared/paper/reference-facts.md`):
//! 1. The grid (`world.width x world.height`, 80 x 60) starts all wall.
//! 2. The first node is drawn in `[margin, width - margin) x [margin, height - margin)`.
//! 3. From a node, the four directions are tried in a random order; the first whose node
//!    `hallway_length` cells away lies in that same box and is still wall wins. A 1-cell line is
//!    carved from the node up to (not including) that next node, and the walk goes on from
//!    there. It stops when no direction fits: no backtracking. The final node stays wall, as in
//!    the authors' code (which is why their smallest map has 369 free cells, not 378).
//! 4. Every carved cell clears the `(2 half_width + 1)^2` square around it (corridors 9 wide).
//! 5. The start is the last carved cell (one short of the final node) at its centre, heading -90
//!    degrees whatever the corridor's direction.
//!
//! With the paper's settings the corridors never overlap except at their shared corners, so a
//! map of `n` segments has exactly `72 + 99 n` free cells.
//!
//! All randomness comes from a ChaCha8 stream seeded with `derive_seed(seed, SeedStream::Map,
//! attempt)`. A walk that carves nothing (the authors' seed 826) or leaves no room for the body
//! at the start is drawn again with `attempt + 1`.

use cavenav_core::{derive_seed, CaveMap, Cell, Preset, SeedStream};
use glam::{IVec2, Vec2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::grid::disk_stencil;
use crate::rng::{below, shuffle};
use crate::WorldError;

/// How many draws a generator makes before it reports [`WorldError::GenerationFailed`].
pub const MAX_ATTEMPTS: u64 = 64;

/// A winding map and how its walk went.
#[derive(Clone, Debug, PartialEq)]
pub struct WindingMap {
    /// The map (no goal yet), start set.
    pub map: CaveMap,
    /// Corridor segments the walk carved (the authors' 200-seed range: 3..=34, mean 16).
    pub segments: u32,
    /// The draw that produced the map (0 unless earlier draws were degenerate).
    pub attempt: u64,
}

/// Generates the winding map of `seed` under `preset` (`world`, `winding` and `agent.radius`).
///
/// Errors: [`WorldError::GenerationFailed`] when [`MAX_ATTEMPTS`] draws all fail, which only
/// impossible settings cause (a hallway longer than the node box, say).
pub fn generate_winding(preset: &Preset, seed: u64) -> Result<WindingMap, WorldError> {
    let mut why = String::new();
    for attempt in 0..MAX_ATTEMPTS {
        let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, SeedStream::Map, attempt));
        match draw(preset, &mut rng) {
            Ok((map, segments)) => return Ok(WindingMap { map, segments, attempt }),
            Err(reason) => why = reason,
        }
    }
    Err(WorldError::GenerationFailed { generator: "winding", seed, attempts: MAX_ATTEMPTS, why })
}

/// One draw: the map and its segment count, or why it is unusable.
fn draw(preset: &Preset, rng: &mut ChaCha8Rng) -> Result<(CaveMap, u32), String> {
    let (w, h) = (preset.world.width, preset.world.height);
    let s = &preset.winding;
    let (lo, hi) = (s.margin as i32, IVec2::new(w as i32 - s.margin as i32, h as i32 - s.margin as i32));
    if hi.x <= lo || hi.y <= lo {
        return Err(format!("a margin of {} leaves no room for nodes in a {w} x {h} map", s.margin));
    }
    if s.hallway_length == 0 {
        return Err("hallway_length is 0".into());
    }
    let inside = |p: IVec2| p.x >= lo && p.y >= lo && p.x < hi.x && p.y < hi.y;
    let index = |p: IVec2| p.y as usize * w as usize + p.x as usize;
    let step = s.hallway_length as i32;

    // The walk: `line` holds the carved 1-cell path, in order; `carved` marks it.
    let mut carved = vec![false; (w * h) as usize];
    let mut line: Vec<IVec2> = Vec::with_capacity(256);
    let mut node = IVec2::new(lo + below(rng, (hi.x - lo) as u32) as i32, lo + below(rng, (hi.y - lo) as u32) as i32);
    let mut segments = 0u32;
    loop {
        let mut dirs = [IVec2::X, IVec2::NEG_X, IVec2::Y, IVec2::NEG_Y];
        shuffle(rng, &mut dirs);
        let Some(dir) = dirs.into_iter().find(|&d| {
            let next = node + d * step;
            inside(next) && !carved[index(next)]
        }) else {
            break;
        };
        for k in 0..step {
            let cell = node + dir * k;
            carved[index(cell)] = true;
            line.push(cell);
        }
        node += dir * step;
        segments += 1;
    }
    let Some(&start_cell) = line.last() else {
        return Err("the walk carved no corridor".into());
    };

    // Widen: every carved cell clears the square around it (never the border).
    let mut map = CaveMap::filled(w, h, Cell::Wall);
    let hw = s.half_width as i32;
    let clamp_x = |v: i32| v.clamp(1, w as i32 - 2);
    let clamp_y = |v: i32| v.clamp(1, h as i32 - 2);
    for &c in &line {
        for y in clamp_y(c.y - hw)..=clamp_y(c.y + hw) {
            for x in clamp_x(c.x - hw)..=clamp_x(c.x + hw) {
                map.set(x as u32, y as u32, Cell::Free);
            }
        }
    }
    map.start = start_cell.as_vec2() + Vec2::splat(0.5);
    map.start_heading_deg = -90.0;

    let radius = preset.agent.radius;
    let fits = disk_stencil(radius).iter().all(|&(dx, dy)| map.get(start_cell.x + dx, start_cell.y + dy) != Cell::Wall);
    if !fits {
        return Err(format!("the agent's body (radius {radius}) does not fit at the start"));
    }
    Ok((map, segments))
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_core::WindingSettings;

    fn paper(seed: u64) -> WindingMap {
        generate_winding(&Preset::paper(), seed).unwrap()
    }

    #[test]
    fn same_seed_same_map_and_seeds_differ() {
        assert_eq!(paper(5), paper(5));
        assert_ne!(paper(5).map, paper(6).map);
    }

    #[test]
    fn free_cells_follow_the_corridor_count_exactly() {
        // With no overlaps, each segment adds 11 x 9 cells to the first 9 x 9 square, and the
        // uncarved final node takes 9 off: 72 + 99 n. A wrong walk or widening breaks this.
        for seed in 0..50 {
            let m = paper(seed);
            let free = m.map.free_cells().count() as u32;
            assert_eq!(free, 72 + 99 * m.segments, "seed {seed}");
        }
    }

    #[test]
    fn statistics_match_the_authors() {
        // The authors' 200 seeds: 1677 free cells on average (369..3438), 16 segments (3..34).
        let maps: Vec<WindingMap> = (0..200).map(paper).collect();
        let free: Vec<u32> = maps.iter().map(|m| m.map.free_cells().count() as u32).collect();
        let mean_free = free.iter().sum::<u32>() as f64 / 200.0;
        let mean_segments = maps.iter().map(|m| m.segments).sum::<u32>() as f64 / 200.0;
        assert!((1400.0..1950.0).contains(&mean_free), "mean free cells {mean_free}");
        assert!((13.0..19.0).contains(&mean_segments), "mean segments {mean_segments}");
        let (min, max) = (free.iter().min().unwrap(), free.iter().max().unwrap());
        assert!(*min < 1000 && *max > 2500, "free cells range {min}..{max}");
        assert!(maps.iter().all(|m| m.attempt == 0), "the paper's lattice never degenerates");
    }

    #[test]
    fn border_is_wall_and_start_is_up_in_a_corridor() {
        for seed in 0..20 {
            let m = paper(seed).map;
            m.validate().unwrap();
            let (w, h) = (m.width() as i32, m.height() as i32);
            for x in 0..w {
                assert_eq!((m.get(x, 0), m.get(x, h - 1)), (Cell::Wall, Cell::Wall));
            }
            for y in 0..h {
                assert_eq!((m.get(0, y), m.get(w - 1, y)), (Cell::Wall, Cell::Wall));
            }
            assert_eq!(m.start_heading_deg, -90.0);
            assert_eq!(m.start.fract(), Vec2::splat(0.5), "start at a cell centre");
            // The start sits in a 9-wide corridor: its 9 x 9 square is free.
            let (sx, sy) = (m.start.x as i32, m.start.y as i32);
            for y in sy - 4..=sy + 4 {
                for x in sx - 4..=sx + 4 {
                    assert_eq!(m.get(x, y), Cell::Free, "seed {seed} ({x}, {y})");
                }
            }
        }
    }

    #[test]
    fn start_is_one_short_of_the_dead_end() {
        // Ahead (along the last segment) and to both sides, the corridor ends 4 cells from the
        // start (its own square's half-width); only the way back leads on.
        for seed in 0..20 {
            let m = paper(seed).map;
            let (sx, sy) = (m.start.x as i32, m.start.y as i32);
            let run = |dx: i32, dy: i32| (1..).take_while(|k| m.get(sx + dx * k, sy + dy * k) == Cell::Free).count();
            let runs = [run(1, 0), run(-1, 0), run(0, 1), run(0, -1)];
            assert_eq!(runs.iter().filter(|&&r| r == 4).count(), 3, "seed {seed}: {runs:?}");
            assert!(runs.iter().any(|&r| r >= 10), "seed {seed}: corridor behind the start {runs:?}");
        }
    }

    #[test]
    fn impossible_settings_fail_with_a_reason() {
        // Errors only: never print a whole map in a failure message.
        let error = |preset: &Preset| match generate_winding(preset, 1) {
            Ok(m) => panic!("expected an error, got a map of {} segments", m.segments),
            Err(err) => err.to_string(),
        };
        let mut preset = Preset::paper();
        // The node box is 70 x 50: a hallway of 55 fits only across, of 71 nowhere.
        preset.winding = WindingSettings { hallway_length: 71, ..WindingSettings::default() };
        let err = error(&preset);
        assert!(err.contains("carved no corridor") && err.contains("64 attempts"), "{err}");
        preset.winding = WindingSettings { margin: 40, ..WindingSettings::default() };
        assert!(error(&preset).contains("no room"));
    }

    #[test]
    fn degenerate_draws_are_redrawn_deterministically() {
        // A 26-wide node box with hallway 20: a node in its middle has no move, so some draws
        // carve nothing and are drawn again.
        let mut preset = Preset::paper();
        preset.world.width = 36;
        preset.world.height = 36;
        preset.winding.hallway_length = 20;
        let redrawn = (0..40)
            .map(|seed| generate_winding(&preset, seed).unwrap())
            .find(|m| m.attempt > 0)
            .expect("some seed needs a second draw");
        assert!(redrawn.segments >= 1);
        let again = (0..40).map(|seed| generate_winding(&preset, seed).unwrap()).find(|m| m.attempt > 0);
        assert_eq!(Some(redrawn), again);
    }
}
