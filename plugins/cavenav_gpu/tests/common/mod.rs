//! Shared by the GPU test files: opening the GPU or skipping loudly, and seeded random poses.

#![allow(dead_code)]

use cavenav_core::{CaveMap, Cell, Pose};
pub use cavenav_gpu::testing::gpu_or_skip;
use glam::Vec2;
use rand::{RngCore, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A seeded source of awkward and ordinary poses.
pub struct Poses(ChaCha8Rng);

impl Poses {
    pub fn new(seed: u64) -> Self {
        Self(ChaCha8Rng::seed_from_u64(seed))
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.0.next_u32() >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
    }

    pub fn below(&mut self, n: u32) -> u32 {
        ((u64::from(self.0.next_u32()) * u64::from(n)) >> 32) as u32
    }

    /// A pose on `map`: mostly free floor at random headings, with a share of exact cases
    /// (cell centres and corners, grid lines, axis and diagonal headings, inside walls,
    /// outside the map, a hair from a boundary, huge or non-finite values).
    pub fn pose(&mut self, map: &CaveMap) -> Pose {
        let (w, h) = (map.width() as f32, map.height() as f32);
        let free: Vec<_> = map.free_cells().collect();
        let cell = free[self.below(free.len() as u32) as usize].as_vec2();
        let position = match self.below(10) {
            0 => cell + Vec2::splat(0.5),
            1 => cell,
            2 => cell + Vec2::new(0.5, 0.0),
            3 => Vec2::new(self.unit() * w, self.unit() * h),
            4 => cell + Vec2::new(1.0 - f32::EPSILON, 0.25 + 0.5 * self.unit()),
            5 => cell + Vec2::new(self.unit(), f32::EPSILON * 4.0),
            6 => match self.below(6) {
                0 => Vec2::new(-0.5, h * 0.5),
                1 => Vec2::new(w, 3.0),
                2 => Vec2::new(f32::NAN, 2.0),
                3 => Vec2::new(2.0, f32::INFINITY),
                4 => Vec2::new(-0.0, 1.5),
                _ => Vec2::new(1e30, -1e30),
            },
            _ => cell + Vec2::new(self.unit(), self.unit()),
        };
        let heading_deg = match self.below(8) {
            0 => self.below(8) as f32 * 45.0 - 180.0,
            1 => self.below(72) as f32 * 5.0,
            2 => (self.below(4) as f32 - 2.0) * 90.0 + 360.0 * (self.below(5) as f32 - 2.0),
            3 => match self.below(4) {
                0 => f32::NAN,
                1 => f32::INFINITY,
                2 => 1e7 + self.unit(),
                _ => -123456.78,
            },
            _ => self.unit() * 720.0 - 360.0,
        };
        Pose { position, heading_deg }
    }
}

/// A map with border walls, some pillars and a goal: every cell kind, diagonal gaps between
/// walls (corner cases), and a goal next to walls.
pub fn pillar_map() -> CaveMap {
    let mut m = CaveMap::filled(24, 18, Cell::Free);
    for x in 0..24 {
        m.set(x, 0, Cell::Wall);
        m.set(x, 17, Cell::Wall);
    }
    for y in 0..18 {
        m.set(0, y, Cell::Wall);
        m.set(23, y, Cell::Wall);
    }
    for (x, y) in [(5, 5), (6, 6), (7, 5), (12, 9), (13, 10), (14, 9), (18, 3), (3, 14), (4, 13)] {
        m.set(x, y, Cell::Wall);
    }
    m.set_goal(glam::UVec2::new(13, 9));
    m
}
