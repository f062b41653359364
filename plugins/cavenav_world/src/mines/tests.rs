//! What every mine family promises, and measures the families' tests share.

use cavenav_core::{CaveMap, Cell, Preset};
use glam::{IVec2, Vec2};

use super::MineMap;
use crate::{check_map, reachable_centres, touchable_cells, Generator, GoalCheck, WorldError};

/// Seeds every family is checked on.
pub(crate) const SEEDS: u64 = 50;

/// For [`SEEDS`] seeds: the map passes `check_map`, every free cell is reachable, the border is
/// rock, the start faces a whole number of 5-degree turns, the same seed gives the same map and
/// different seeds different maps.
pub(crate) fn valid_and_pure(preset: &Preset, generate: fn(&Preset, u64) -> Result<MineMap, WorldError>) {
    let mut maps: Vec<CaveMap> = Vec::new();
    for seed in 0..SEEDS {
        let m = generate(preset, seed).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert_eq!(generate(preset, seed).unwrap(), m, "seed {seed}: not pure");
        let check = check_map(&m.map, preset, "mine").unwrap();
        assert!(matches!(check.goal, GoalCheck::Drawn { candidates } if candidates > 100), "seed {seed}: {check:?}");
        let touch = touchable_cells(&m.map, preset.agent.radius).unwrap();
        let free: Vec<bool> = m.map.cells().iter().map(|c| *c != Cell::Wall).collect();
        assert_eq!(touch, free, "seed {seed}: a free cell is out of the body's reach");
        let (w, h) = (m.map.width() as i32, m.map.height() as i32);
        assert!((0..w).all(|x| m.map.get(x, 0) == Cell::Wall && m.map.get(x, h - 1) == Cell::Wall));
        assert!((0..h).all(|y| m.map.get(0, y) == Cell::Wall && m.map.get(w - 1, y) == Cell::Wall));
        assert_eq!(m.map.start_heading_deg % 5.0, 0.0, "seed {seed}");
        assert!(!maps.contains(&m.map), "seed {seed} repeats a map");
        maps.push(m.map);
    }
}

/// Loops the body can drive round: the holes in the set of cell centres it reaches from the
/// start (groups of other cells, 8-connected, that do not touch the map's edge).
pub(crate) fn holes(map: &CaveMap, radius: f32) -> usize {
    let reach = reachable_centres(map, radius).unwrap();
    let (w, h) = (map.width() as i32, map.height() as i32);
    let mut seen = reach.clone();
    let mut holes = 0;
    for start in 0..seen.len() {
        if seen[start] {
            continue;
        }
        let (mut stack, mut edge) = (vec![start], false);
        seen[start] = true;
        while let Some(i) = stack.pop() {
            let (x, y) = ((i as i32) % w, (i as i32) / w);
            edge |= x == 0 || y == 0 || x == w - 1 || y == h - 1;
            for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
                let (nx, ny) = (x + dx, y + dy);
                if nx >= 0 && ny >= 0 && nx < w && ny < h && !seen[(ny * w + nx) as usize] {
                    seen[(ny * w + nx) as usize] = true;
                    stack.push((ny * w + nx) as usize);
                }
            }
        }
        holes += usize::from(!edge);
    }
    holes
}

/// Whether the cell under `p` is free.
pub(crate) fn is_free(map: &CaveMap, p: Vec2) -> bool {
    map.at_point(p) != Cell::Wall
}

/// The length of the open line through `p` along `dir`, both ways, to the first wall cells.
pub(crate) fn free_run(map: &CaveMap, p: Vec2, dir: Vec2) -> f32 {
    let step = 0.05;
    let run = |d: Vec2| (0..).take_while(|&k| is_free(map, p + d * (k as f32 * step))).count() as f32 * step;
    run(dir) + run(-dir)
}

/// The shortest way through free cells from the cell of `a` to the cell of `b`, moving between
/// cell centres to the 8 neighbours (a diagonal only past two free cells), in cells; `None`
/// when no way leads there.
pub(crate) fn path_length(map: &CaveMap, a: Vec2, b: Vec2) -> Option<f32> {
    let (w, h) = (map.width() as i32, map.height() as i32);
    let index = |c: IVec2| (c.y * w + c.x) as usize;
    let free = |c: IVec2| c.x >= 0 && c.y >= 0 && c.x < w && c.y < h && map.get(c.x, c.y) != Cell::Wall;
    let (from, to) = (a.floor().as_ivec2(), b.floor().as_ivec2());
    let mut dist = vec![f32::INFINITY; (w * h) as usize];
    let mut done = vec![false; (w * h) as usize];
    dist[index(from)] = 0.0;
    // Dijkstra with a linear scan: the maps are small.
    let mut open = vec![from];
    while let Some(k) = (0..open.len()).min_by(|&i, &j| dist[index(open[i])].total_cmp(&dist[index(open[j])])) {
        let c = open.swap_remove(k);
        if done[index(c)] {
            continue;
        }
        done[index(c)] = true;
        if c == to {
            return Some(dist[index(c)]);
        }
        for (dx, dy) in [(-1, -1), (0, -1), (1, -1), (-1, 0), (1, 0), (-1, 1), (0, 1), (1, 1)] {
            let n = c + IVec2::new(dx, dy);
            let diagonal = dx != 0 && dy != 0;
            if !free(n) || (diagonal && !(free(IVec2::new(n.x, c.y)) && free(IVec2::new(c.x, n.y)))) {
                continue;
            }
            let d = dist[index(c)] + if diagonal { std::f32::consts::SQRT_2 } else { 1.0 };
            if d < dist[index(n)] {
                dist[index(n)] = d;
                open.push(n);
            }
        }
    }
    None
}

#[test]
fn every_family_is_a_generator_that_fails_softly() {
    // Maps too small for any family: an error naming the generator, never a panic or a hang.
    let mut preset = Preset::paper();
    (preset.pillars.width, preset.pillars.height) = (16, 16);
    (preset.drifts.width, preset.drifts.height) = (16, 16);
    (preset.loops.width, preset.loops.height) = (16, 16);
    (preset.chambers.width, preset.chambers.height) = (16, 16);
    (preset.ramps.width, preset.ramps.height) = (16, 16);
    (preset.pinches.width, preset.pinches.height) = (16, 16);
    (preset.mixed.width, preset.mixed.height) = (16, 16);
    preset.pillars.pillar = 20;
    preset.chambers.chamber_min = 10;
    preset.chambers.chamber_max = 10;
    preset.loops.block_min = 20;
    preset.loops.block_max = 20;
    preset.pinches.leg_min = 30;
    preset.pinches.leg_max = 30;
    preset.drifts.segment = 40;
    preset.ramps.leg_min = 40;
    preset.ramps.leg_max = 40;
    for g in Generator::ALL.into_iter().skip(2) {
        match g.generate(&preset, 1) {
            Err(WorldError::GenerationFailed { generator, why, .. }) => {
                assert_eq!(generator, g.name());
                assert!(!why.is_empty());
            }
            other => panic!("{g}: expected GenerationFailed, got {other:?}"),
        }
    }
}
