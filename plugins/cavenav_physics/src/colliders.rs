//! The static geometry of a cave: wall cells merged into few rectangles, boundary slabs around
//! the grid, and the goal cell, each a fixed cuboid collider tagged by [`ColliderTag`].
//!
//! Merging is greedy meshing: scanning cells in row-major order, an uncovered wall cell starts a
//! rectangle that grows right over uncovered wall cells, then down while the whole row below is
//! uncovered wall. The rectangles never overlap, cover every wall cell and no other cell. On
//! winding maps of 80 x 60 cells (about 3,100 wall cells, 9-cell corridors) that is about 12
//! rectangles, plus the four slabs.

use cavenav_core::{CaveMap, Cell};
use glam::{IVec2, Vec2};
use rapier2d::geometry::{Collider, ColliderBuilder, ColliderHandle, ColliderSet};
use rapier2d::math::Vector;

/// Thickness, in cells, of the slabs laid around the grid (outside the grid is rock). Any
/// thickness catches a body that reaches the grid's edge; this much also keeps a body that was
/// driven on after a crash from slipping past them.
pub const BOUNDARY_THICKNESS: i32 = 16;

/// What a static collider stands for, stored in the collider's `user_data`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum ColliderTag {
    /// Wall cells, or the rock outside the grid.
    Wall = 1,
    /// The goal cell.
    Goal = 2,
}

impl ColliderTag {
    /// The value stored in `Collider::user_data`.
    #[inline]
    pub fn user_data(self) -> u128 {
        self as u128
    }

    /// The tag stored in `user_data`, if it is one.
    #[inline]
    pub fn from_user_data(user_data: u128) -> Option<Self> {
        match user_data {
            1 => Some(Self::Wall),
            2 => Some(Self::Goal),
            _ => None,
        }
    }
}

/// An axis-aligned rectangle of whole cells: `[min.x, max.x) x [min.y, max.y)`, in cells. May lie
/// partly or wholly outside the grid (the boundary slabs do).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct CellRect {
    /// The first cell covered.
    pub min: IVec2,
    /// One past the last cell covered, on each axis.
    pub max: IVec2,
}

impl CellRect {
    /// Width and height in cells.
    #[inline]
    pub fn size(&self) -> IVec2 {
        self.max - self.min
    }

    /// Number of cells covered.
    #[inline]
    pub fn area(&self) -> i64 {
        let s = self.size();
        s.x as i64 * s.y as i64
    }

    /// Whether cell `(x, y)` lies inside.
    #[inline]
    pub fn contains(&self, cell: IVec2) -> bool {
        cell.cmpge(self.min).all() && cell.cmplt(self.max).all()
    }

    /// The centre, in cells.
    #[inline]
    pub fn centre(&self) -> Vec2 {
        (self.min + self.max).as_vec2() * 0.5
    }

    /// Half the size, in cells.
    #[inline]
    pub fn half_extents(&self) -> Vec2 {
        self.size().as_vec2() * 0.5
    }

    /// A fixed cuboid collider covering this rectangle, tagged `tag`.
    pub fn collider(&self, tag: ColliderTag) -> Collider {
        let (centre, half) = (self.centre(), self.half_extents());
        ColliderBuilder::cuboid(half.x, half.y)
            .translation(Vector::new(centre.x, centre.y))
            .user_data(tag.user_data())
            .build()
    }
}

/// The wall cells of `map` merged into non-overlapping rectangles, in row-major order of their
/// first cell. The goal cell and free cells are never covered.
pub fn merge_wall_cells(map: &CaveMap) -> Vec<CellRect> {
    let (w, h) = (map.width() as usize, map.height() as usize);
    let cells = map.cells();
    let mut covered = vec![false; cells.len()];
    let open_wall = |covered: &[bool], i: usize| cells[i] == Cell::Wall && !covered[i];
    let mut rects = Vec::new();
    for y in 0..h {
        let mut x = 0;
        while x < w {
            if !open_wall(&covered, y * w + x) {
                x += 1;
                continue;
            }
            let mut x_end = x + 1;
            while x_end < w && open_wall(&covered, y * w + x_end) {
                x_end += 1;
            }
            let mut y_end = y + 1;
            while y_end < h && (x..x_end).all(|cx| open_wall(&covered, y_end * w + cx)) {
                y_end += 1;
            }
            for row in y..y_end {
                covered[row * w + x..row * w + x_end].fill(true);
            }
            rects.push(CellRect { min: IVec2::new(x as i32, y as i32), max: IVec2::new(x_end as i32, y_end as i32) });
            x = x_end;
        }
    }
    rects
}

/// Four slabs of `thickness` cells framing a `width x height` grid: left and right span the full
/// height plus the corners, top and bottom span the grid's width.
pub fn boundary_rects(width: u32, height: u32, thickness: i32) -> [CellRect; 4] {
    let (w, h, t) = (width as i32, height as i32, thickness);
    [
        CellRect { min: IVec2::new(-t, -t), max: IVec2::new(0, h + t) },
        CellRect { min: IVec2::new(w, -t), max: IVec2::new(w + t, h + t) },
        CellRect { min: IVec2::new(0, -t), max: IVec2::new(w, 0) },
        CellRect { min: IVec2::new(0, h), max: IVec2::new(w, h + t) },
    ]
}

/// Handles of the static colliders built for one map.
#[derive(Clone, Debug, PartialEq)]
pub struct MapColliders {
    /// Merged wall rectangles, then the four boundary slabs.
    pub walls: Vec<ColliderHandle>,
    /// The goal cell's collider, if the map has a goal.
    pub goal: Option<ColliderHandle>,
}

/// Inserts the static colliders of `map` into `colliders`: one per merged wall rectangle, four
/// boundary slabs, and the goal cell (tagged [`ColliderTag::Goal`]).
pub fn insert_map_colliders(map: &CaveMap, colliders: &mut ColliderSet) -> MapColliders {
    let rects = merge_wall_cells(map);
    let boundary = boundary_rects(map.width(), map.height(), BOUNDARY_THICKNESS);
    let walls =
        rects.iter().chain(boundary.iter()).map(|rect| colliders.insert(rect.collider(ColliderTag::Wall))).collect();
    let goal = map.goal().map(|cell| {
        let min = cell.as_ivec2();
        let rect = CellRect { min, max: min + IVec2::ONE };
        colliders.insert(rect.collider(ColliderTag::Goal))
    });
    MapColliders { walls, goal }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_maps::winding_like_map;
    use glam::UVec2;

    /// Every wall cell in exactly one rectangle, no other cell in any.
    fn assert_exact_cover(map: &CaveMap, rects: &[CellRect]) {
        for y in 0..map.height() as i32 {
            for x in 0..map.width() as i32 {
                let hits = rects.iter().filter(|r| r.contains(IVec2::new(x, y))).count();
                let expected = usize::from(map.get(x, y) == Cell::Wall);
                assert_eq!(hits, expected, "cell ({x}, {y}) is {:?}, in {hits} rectangles", map.get(x, y));
            }
        }
        for r in rects {
            assert!(r.min.cmpge(IVec2::ZERO).all(), "{r:?} leaves the grid");
            assert!(r.max.cmple(IVec2::new(map.width() as i32, map.height() as i32)).all(), "{r:?}");
        }
    }

    #[test]
    fn covers_winding_maps_exactly_with_few_rectangles() {
        for seed in 0..20 {
            let map = winding_like_map(seed);
            let rects = merge_wall_cells(&map);
            assert_exact_cover(&map, &rects);
            let walls = map.cells().iter().filter(|c| **c == Cell::Wall).count();
            assert!(walls > 1000, "seed {seed}: only {walls} wall cells, not a cave");
            // A winding map's walls merge into a few rectangles: 50 or more cells each.
            assert!(rects.len() * 50 < walls, "seed {seed}: {} rectangles for {walls} wall cells", rects.len());
        }
    }

    #[test]
    fn goal_and_free_cells_are_not_walls() {
        let mut map = CaveMap::filled(6, 5, Cell::Wall);
        map.set(2, 2, Cell::Free);
        map.set(3, 2, Cell::Free);
        map.set_goal(UVec2::new(4, 2));
        let rects = merge_wall_cells(&map);
        assert_exact_cover(&map, &rects);
        // Rows 0-1 merge into one; row 2 has two runs; rows 3-4 merge.
        assert_eq!(rects.len(), 4, "{rects:?}");
    }

    #[test]
    fn full_and_empty_maps() {
        let full = CaveMap::filled(7, 3, Cell::Wall);
        assert_eq!(merge_wall_cells(&full), vec![CellRect { min: IVec2::ZERO, max: IVec2::new(7, 3) }]);
        assert!(merge_wall_cells(&CaveMap::filled(7, 3, Cell::Free)).is_empty());
    }

    #[test]
    fn boundary_frames_the_grid_without_overlap() {
        let slabs = boundary_rects(5, 4, 2);
        for y in -2..6 {
            for x in -2..7 {
                let hits = slabs.iter().filter(|r| r.contains(IVec2::new(x, y))).count();
                let inside = (0..5).contains(&x) && (0..4).contains(&y);
                assert_eq!(hits, usize::from(!inside), "cell ({x}, {y})");
            }
        }
    }

    #[test]
    fn colliders_are_tagged_and_placed() {
        let mut map = CaveMap::filled(4, 3, Cell::Free);
        map.set(0, 0, Cell::Wall);
        map.set(1, 0, Cell::Wall);
        map.set_goal(UVec2::new(3, 2));
        let mut set = ColliderSet::new();
        let built = insert_map_colliders(&map, &mut set);
        assert_eq!(built.walls.len(), 1 + 4);
        let wall = &set[built.walls[0]];
        assert_eq!(ColliderTag::from_user_data(wall.user_data), Some(ColliderTag::Wall));
        assert_eq!(wall.translation(), Vector::new(1.0, 0.5));
        let cuboid = wall.shape().as_cuboid().expect("a cuboid");
        assert_eq!(cuboid.half_extents, Vector::new(1.0, 0.5));
        let goal = &set[built.goal.expect("a goal collider")];
        assert_eq!(ColliderTag::from_user_data(goal.user_data), Some(ColliderTag::Goal));
        assert_eq!(goal.translation(), Vector::new(3.5, 2.5));
        assert_eq!(ColliderTag::from_user_data(0), None);
    }
}
