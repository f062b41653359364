//! Cellular-automata caves joined into one space the agent can drive through (beyond the paper).
//!
//! One draw, with the `caves` settings of the preset:
//! 1. Random fill: each cell inside the border is wall with probability `fill`; the border is
//!    always wall.
//! 2. `smoothing` passes of the 4-5 rule: a cell becomes wall when at least 5 of the 9 cells of
//!    its 3 x 3 block (itself included) are walls. This leaves uneven walls, branches, pillars
//!    (loops) and dead ends.
//! 3. Free regions (4-connected) smaller than `min_region` cells are filled in.
//! 4. The remaining regions are joined by straight tunnels between their nearest cells, chosen
//!    as a minimum spanning tree over a multi-source breadth-first search (nearest = fewest
//!    4-steps), and carved `tunnel_width` wide.
//! 5. The same joining runs on the *body's* free space: cell centres where a disk of
//!    `agent.radius` touches no wall (see [`crate::clearance_grid`]), so that passages narrower
//!    than the body cannot split the cave. Then every free cell the body cannot touch from that
//!    one space (pockets behind narrow slits) is filled in. Afterwards every free cell is
//!    reachable: [`crate::touchable_cells`] from the start is exactly the free cells.
//! 6. The start is a cell centre where a disk of `start_clearance + agent.radius` touches no
//!    wall, drawn uniformly; heading -90 degrees.
//!
//! Tunnels are carved at least `2 (agent.radius + 1.5)` wide, wider than `tunnel_width` when the
//! body needs it, so a tunnel is always drivable. A draw with too little free space (under a
//! tenth of the interior) or no room for the start is drawn again with the next attempt's
//! stream: `derive_seed(seed, SeedStream::Map, attempt)`.

use cavenav_core::{derive_seed, CaveMap, Cell, Preset, SeedStream};
use glam::Vec2;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::grid::{clearance_mask, dilate, disk_stencil, label_components, Dims, NO_LABEL};
use crate::rng::{below, chance};
use crate::winding::MAX_ATTEMPTS;
use crate::WorldError;

/// Passes of the body-clearance join before a draw is given up (one pass always suffices for
/// tunnels as wide as they are carved; the bound only guards against surprises).
const CLEARANCE_PASSES: usize = 4;

/// A cave map and how it was made.
#[derive(Clone, Debug, PartialEq)]
pub struct CavesMap {
    /// The map (no goal yet), start set.
    pub map: CaveMap,
    /// Tunnels carved to join regions.
    pub tunnels: u32,
    /// The draw that produced the map (0 unless earlier draws were unusable).
    pub attempt: u64,
}

/// Generates the cave map of `seed` under `preset` (`world`, `caves` and `agent.radius`).
///
/// Errors: [`WorldError::GenerationFailed`] when [`MAX_ATTEMPTS`] draws all fail (settings that
/// leave no room, e.g. `fill` near 1 or a map too small for the body).
pub fn generate_caves(preset: &Preset, seed: u64) -> Result<CavesMap, WorldError> {
    let mut why = String::new();
    for attempt in 0..MAX_ATTEMPTS {
        let mut rng = ChaCha8Rng::seed_from_u64(derive_seed(seed, SeedStream::Map, attempt));
        match draw(preset, &mut rng) {
            Ok((map, tunnels)) => return Ok(CavesMap { map, tunnels, attempt }),
            Err(reason) => why = reason,
        }
    }
    Err(WorldError::GenerationFailed { generator: "caves", seed, attempts: MAX_ATTEMPTS, why })
}

/// One draw: the map and its tunnel count, or why it is unusable.
fn draw(preset: &Preset, rng: &mut ChaCha8Rng) -> Result<(CaveMap, u32), String> {
    let (w, h) = (preset.world.width as usize, preset.world.height as usize);
    let settings = &preset.caves;
    let radius = preset.agent.radius;
    if w < 5 || h < 5 {
        return Err(format!("a {w} x {h} map is too small for a cave"));
    }
    if !(radius.is_finite() && radius > 0.0) {
        return Err(format!("the agent radius {radius} is not a positive number"));
    }
    let dims = Dims { w, h };
    let interior = |i: usize| {
        let (x, y) = (i % w, i / w);
        x > 0 && y > 0 && x + 1 < w && y + 1 < h
    };

    let mut walls: Vec<bool> = (0..dims.len()).map(|i| !interior(i) || chance(rng, settings.fill)).collect();
    smooth(&mut walls, dims, settings.smoothing);

    // Fill in tiny regions, then join what is left.
    let free: Vec<bool> = walls.iter().map(|w| !w).collect();
    let (labels, sizes) = label_components(&free, dims);
    for (i, wall) in walls.iter_mut().enumerate() {
        if labels[i] != NO_LABEL && sizes[labels[i] as usize] < settings.min_region {
            *wall = true;
        }
    }
    let carve_radius = (settings.tunnel_width as f32 / 2.0).max(radius + 1.5);
    let free: Vec<bool> = walls.iter().map(|w| !w).collect();
    let (labels, sizes) = label_components(&free, dims);
    let mut tunnels = join_components(&mut walls, dims, &labels, sizes.len(), carve_radius);

    // Join the body's free space, then fill whatever the body cannot touch.
    let body = disk_stencil(radius);
    let mut safe = clearance_mask(&walls, dims, &body);
    for pass in 0.. {
        let (labels, sizes) = label_components(&safe, dims);
        match sizes.len() {
            0 => return Err(format!("no room anywhere for the agent's body (radius {radius})")),
            1 => break,
            _ if pass == CLEARANCE_PASSES => {
                return Err(format!("the body's free space stays split after {CLEARANCE_PASSES} joins"));
            }
            n => tunnels += join_components(&mut walls, dims, &labels, n, carve_radius),
        }
        safe = clearance_mask(&walls, dims, &body);
    }
    let touchable = dilate(&safe, &walls, dims, &body);
    for (wall, touch) in walls.iter_mut().zip(&touchable) {
        *wall = !touch;
    }

    let free_cells = walls.iter().filter(|w| !**w).count();
    let min_free = (w - 2) * (h - 2) / 10;
    if free_cells < min_free {
        return Err(format!("only {free_cells} free cells (want at least {min_free})"));
    }

    let start_radius = settings.start_clearance as f32 + radius;
    let roomy = clearance_mask(&walls, dims, &disk_stencil(start_radius));
    let candidates = roomy.iter().filter(|r| **r).count() as u32;
    if candidates == 0 {
        return Err(format!("no cell has {start_radius} cells of clearance for the start"));
    }
    let pick = below(rng, candidates) as usize;
    let start = roomy.iter().enumerate().filter(|(_, r)| **r).nth(pick).map(|(i, _)| i).unwrap_or(0);

    let mut map = CaveMap::filled(w as u32, h as u32, Cell::Wall);
    for (i, _) in walls.iter().enumerate().filter(|(_, wall)| !**wall) {
        map.set((i % w) as u32, (i / w) as u32, Cell::Free);
    }
    map.start = Vec2::new((start % w) as f32 + 0.5, (start / w) as f32 + 0.5);
    map.start_heading_deg = -90.0;
    Ok((map, tunnels))
}

/// `passes` rounds of the 4-5 rule; the border stays wall.
fn smooth(walls: &mut Vec<bool>, dims: Dims, passes: u32) {
    let (w, h) = (dims.w, dims.h);
    let mut next = walls.clone();
    for _ in 0..passes {
        for y in 1..h - 1 {
            for x in 1..w - 1 {
                let mut count = 0;
                for row in [y - 1, y, y + 1] {
                    let base = row * w + x;
                    count += walls[base - 1] as u32 + walls[base] as u32 + walls[base + 1] as u32;
                }
                next[y * w + x] = count >= 5;
            }
        }
        std::mem::swap(walls, &mut next);
    }
}

/// Joins the `count` labelled components into one with straight tunnels of `radius` (clearing
/// every interior cell whose centre is within `radius` of the segment), chosen as a minimum
/// spanning tree of the components' nearest-cell links. Returns the tunnels carved.
///
/// The links come from one breadth-first search started at once from every labelled cell:
/// each cell learns its nearest labelled cell (its origin); where two searches of different
/// components meet, their origins are a candidate link of cost `d_a + d_b + 1`. Kruskal's
/// algorithm over the candidates, in a total order, picks the tree.
fn join_components(walls: &mut [bool], dims: Dims, labels: &[u32], count: usize, radius: f32) -> u32 {
    if count < 2 {
        return 0;
    }
    let (w, h) = (dims.w, dims.h);
    let interior = |i: usize| {
        let (x, y) = (i % w, i / w);
        x > 0 && y > 0 && x + 1 < w && y + 1 < h
    };
    let mut owner = labels.to_vec();
    let mut origin: Vec<u32> = (0..dims.len() as u32).collect();
    let mut dist = vec![0u32; dims.len()];
    let mut queue: Vec<usize> = (0..dims.len()).filter(|&i| labels[i] != NO_LABEL).collect();
    // (cost, component a, component b, origin in a, origin in b), a < b.
    let mut links: Vec<(u32, u32, u32, u32, u32)> = Vec::new();
    let mut head = 0;
    while head < queue.len() {
        let u = queue[head];
        head += 1;
        for v in dims.neighbours(u) {
            if !interior(v) {
                continue;
            }
            if owner[v] == NO_LABEL {
                owner[v] = owner[u];
                origin[v] = origin[u];
                dist[v] = dist[u] + 1;
                queue.push(v);
            } else if owner[v] < owner[u] {
                links.push((dist[u] + dist[v] + 1, owner[v], owner[u], origin[v], origin[u]));
            }
        }
    }
    links.sort_unstable();

    let mut parent: Vec<u32> = (0..count as u32).collect();
    fn find(parent: &mut [u32], mut a: u32) -> u32 {
        while parent[a as usize] != a {
            parent[a as usize] = parent[parent[a as usize] as usize];
            a = parent[a as usize];
        }
        a
    }
    let mut tunnels = 0;
    for (_, a, b, from, to) in links {
        let (ra, rb) = (find(&mut parent, a), find(&mut parent, b));
        if ra == rb {
            continue;
        }
        parent[ra.max(rb) as usize] = ra.min(rb);
        let centre = |i: u32| Vec2::new((i as usize % w) as f32 + 0.5, (i as usize / w) as f32 + 0.5);
        carve_tunnel(walls, dims, centre(from), centre(to), radius);
        tunnels += 1;
        if tunnels as usize == count - 1 {
            break;
        }
    }
    tunnels
}

/// Clears every interior cell whose centre lies within `radius` of the segment `a..b`.
fn carve_tunnel(walls: &mut [bool], dims: Dims, a: Vec2, b: Vec2, radius: f32) {
    let (w, h) = (dims.w as i32, dims.h as i32);
    let length = a.distance(b);
    let samples = (length * 2.0).ceil() as u32 + 1;
    let reach = radius.ceil() as i32 + 1;
    for s in 0..=samples {
        let p = a.lerp(b, s as f32 / samples as f32);
        let (px, py) = (p.x.floor() as i32, p.y.floor() as i32);
        for y in (py - reach).max(1)..=(py + reach).min(h - 2) {
            for x in (px - reach).max(1)..=(px + reach).min(w - 2) {
                let c = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                if distance_to_segment(c, a, b) <= radius {
                    walls[y as usize * dims.w + x as usize] = false;
                }
            }
        }
    }
}

fn distance_to_segment(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = if ab.length_squared() > 0.0 { ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
    p.distance(a + ab * t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{clearance_grid, touchable_cells};

    fn cave(seed: u64) -> CavesMap {
        generate_caves(&Preset::paper(), seed).unwrap()
    }

    fn free_mask(map: &CaveMap) -> Vec<bool> {
        map.cells().iter().map(|c| *c != Cell::Wall).collect()
    }

    #[test]
    fn same_seed_same_cave() {
        assert_eq!(cave(11), cave(11));
        assert_ne!(cave(11).map, cave(12).map);
    }

    #[test]
    fn every_free_cell_is_reachable_by_the_body() {
        for seed in 0..30 {
            let c = cave(seed);
            c.map.validate().unwrap();
            let touch = touchable_cells(&c.map, 1.0).unwrap();
            assert_eq!(touch, free_mask(&c.map), "seed {seed}: some free cell is out of reach");
        }
    }

    #[test]
    fn a_bigger_body_still_reaches_everything() {
        // Radius 1.6 with 3-wide tunnels: the tunnels widen and the clearance join has work.
        let mut preset = Preset::paper();
        preset.agent.radius = 1.6;
        preset.caves.tunnel_width = 3;
        for seed in 0..10 {
            let c = generate_caves(&preset, seed).unwrap();
            let touch = touchable_cells(&c.map, 1.6).unwrap();
            assert_eq!(touch, free_mask(&c.map), "seed {seed}");
        }
    }

    #[test]
    fn border_is_wall_and_start_has_clearance() {
        let preset = Preset::paper();
        let need = preset.caves.start_clearance as f32 + preset.agent.radius;
        for seed in 0..20 {
            let m = cave(seed).map;
            let (w, h) = (m.width() as i32, m.height() as i32);
            assert!((0..w).all(|x| m.get(x, 0) == Cell::Wall && m.get(x, h - 1) == Cell::Wall));
            assert!((0..h).all(|y| m.get(0, y) == Cell::Wall && m.get(w - 1, y) == Cell::Wall));
            let roomy = clearance_grid(&m, need);
            let (sx, sy) = (m.start.x as u32, m.start.y as u32);
            assert!(roomy[(sy * m.width() + sx) as usize], "seed {seed}");
            assert_eq!(m.start_heading_deg, -90.0);
        }
    }

    #[test]
    fn caves_are_caves_not_rooms() {
        // With an open fill (0.45) a real cave: a good share of free floor, and wall islands the
        // agent can drive around (loops): wall components that do not touch the border.
        // (The paper preset's tunnel caves, fill 0.55, are checked in `tunnel_caves_branch`.)
        let mut preset = Preset::paper();
        preset.caves.fill = 0.45;
        let mut with_islands = 0;
        for seed in 0..20 {
            let m = generate_caves(&preset, seed).unwrap().map;
            let free = m.free_cells().count() as f32 / (m.width() * m.height()) as f32;
            assert!((0.25..0.75).contains(&free), "seed {seed}: free share {free}");
            let walls: Vec<bool> = m.cells().iter().map(|c| *c == Cell::Wall).collect();
            let dims = Dims { w: m.width() as usize, h: m.height() as usize };
            let (labels, sizes) = label_components(&walls, dims);
            // Label 0 is the component holding cell (0, 0): the border's.
            let islands = (1..sizes.len() as u32).filter(|&l| {
                (0..dims.len()).filter(|&i| labels[i] == l).all(|i| {
                    let (x, y) = (i % dims.w, i / dims.w);
                    x > 0 && y > 0 && x + 1 < dims.w && y + 1 < dims.h
                })
            });
            if islands.count() > 0 {
                with_islands += 1;
            }
        }
        assert!(with_islands >= 15, "only {with_islands} of 20 caves have a loop");
    }

    #[test]
    fn tunnel_caves_branch() {
        // The default caves: sparse chambers that the generator had to join with tunnels.
        for seed in 0..10 {
            let m = cave(seed).map;
            let free = m.free_cells().count() as f32 / (m.width() * m.height()) as f32;
            assert!((0.1..0.5).contains(&free), "seed {seed}: free share {free}");
            assert!(cave(seed).tunnels >= 1, "seed {seed}: no tunnel joined anything");
        }
    }

    #[test]
    fn join_connects_separate_rooms_drivably() {
        // Two 5 x 5 rooms far apart: one tunnel, after which the body passes from one to the other.
        let dims = Dims { w: 30, h: 12 };
        let mut walls = vec![true; dims.len()];
        for y in 3..8 {
            for x in (2..7).chain(22..27) {
                walls[y * dims.w + x] = false;
            }
        }
        let free: Vec<bool> = walls.iter().map(|w| !w).collect();
        let (labels, sizes) = label_components(&free, dims);
        assert_eq!(sizes.len(), 2);
        assert_eq!(join_components(&mut walls, dims, &labels, 2, 2.5), 1);
        let safe = clearance_mask(&walls, dims, &disk_stencil(1.0));
        assert_eq!(label_components(&safe, dims).1.len(), 1, "one drivable space");
        assert!((0..dims.w).all(|x| walls[x] && walls[(dims.h - 1) * dims.w + x]), "border kept");
    }

    #[test]
    fn impossible_settings_fail_with_a_reason() {
        let mut preset = Preset::paper();
        preset.caves.fill = 0.95;
        match generate_caves(&preset, 3) {
            Err(WorldError::GenerationFailed { generator: "caves", why, .. }) => {
                assert!(why.contains("no room") || why.contains("free cells"), "{why}");
            }
            Err(other) => panic!("wrong error: {other}"),
            Ok(c) => panic!("a cave with fill 0.95 ({} free cells)", c.map.free_cells().count()),
        }
    }
}
