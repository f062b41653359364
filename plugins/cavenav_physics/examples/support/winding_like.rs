//! A stand-in for the authors' "winding" generator, for this crate's tests and timing example
//! (the real generator lives in `cavenav_world`, which this crate does not depend on).
//!
//! Same recipe and numbers: from a node in `[5, w-5) x [5, h-5)`, a self-avoiding walk on an
//! 11-cell lattice without backtracking, each carved cell clearing a 9 x 9 square. A small
//! xorshift stream picks the start and direction orders, so a seed gives one map everywhere.

use cavenav_core::{CaveMap, Cell};
use glam::Vec2;

const HALLWAY: i32 = 11;
const HALF_WIDTH: i32 = 4;
const MARGIN: i32 = 5;

struct XorShift(u64);

impl XorShift {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }

    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
}

/// An 80 x 60 winding-like cave for `seed`, its start at the end of the walk, heading up.
pub fn winding_like_map(seed: u64) -> CaveMap {
    winding_like_map_sized(80, 60, seed)
}

/// A `width x height` winding-like cave for `seed` (both at least 11 cells).
pub fn winding_like_map_sized(width: u32, height: u32, seed: u64) -> CaveMap {
    let (w, h) = (width as i32, height as i32);
    let mut rng = XorShift(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let mut carved = vec![false; (width * height) as usize];
    let inside =
        |x: i32, y: i32| (MARGIN..w - MARGIN).contains(&x) && (MARGIN..h - MARGIN).contains(&y);
    let mut node = (
        MARGIN + rng.below((w - 2 * MARGIN) as u64) as i32,
        MARGIN + rng.below((h - 2 * MARGIN) as u64) as i32,
    );
    carved[(node.1 * w + node.0) as usize] = true;
    let mut last_step = (0, -1);
    loop {
        let mut dirs = [(1, 0), (-1, 0), (0, 1), (0, -1)];
        for i in (1..dirs.len()).rev() {
            dirs.swap(i, rng.below(i as u64 + 1) as usize);
        }
        let next = dirs.iter().copied().find(|(dx, dy)| {
            let (x, y) = (node.0 + dx * HALLWAY, node.1 + dy * HALLWAY);
            inside(x, y) && !carved[(y * w + x) as usize]
        });
        let Some((dx, dy)) = next else { break };
        for _ in 0..HALLWAY {
            node = (node.0 + dx, node.1 + dy);
            carved[(node.1 * w + node.0) as usize] = true;
        }
        last_step = (dx, dy);
    }
    let mut map = CaveMap::filled(width, height, Cell::Wall);
    for y in 0..h {
        for x in 0..w {
            if !carved[(y * w + x) as usize] {
                continue;
            }
            for cy in (y - HALF_WIDTH).max(1)..=(y + HALF_WIDTH).min(h - 2) {
                for cx in (x - HALF_WIDTH).max(1)..=(x + HALF_WIDTH).min(w - 2) {
                    map.set(cx as u32, cy as u32, Cell::Free);
                }
            }
        }
    }
    // One cell short of the dead end, like the authors' spawn.
    map.start = Vec2::new(
        (node.0 - last_step.0) as f32 + 0.5,
        (node.1 - last_step.1) as f32 + 0.5,
    );
    map.start_heading_deg = -90.0;
    map
}
