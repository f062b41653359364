//! The occupancy grid every plugin shares.

use glam::{UVec2, Vec2};
use serde::{Deserialize, Serialize};

/// One grid cell. Cell `(x, y)` covers `[x, x+1) x [y, y+1)` in map units (cells), with `y`
/// pointing down as on the authors' screen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[repr(u8)]
pub enum Cell {
    /// Open floor.
    #[default]
    Free = 0,
    /// Rock: blocks motion and rays.
    Wall = 1,
    /// The target: blocks rays like a wall, and touching it wins the episode.
    Goal = 2,
}

impl Cell {
    /// True for cells that stop a ray (walls and the goal).
    #[inline]
    pub fn blocks_rays(self) -> bool {
        self != Cell::Free
    }
}

/// Something is wrong with a map's contents.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MapError {
    /// Width or height is zero.
    #[error("the map has no cells ({width} x {height})")]
    Empty {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// No free cell at all.
    #[error("the map has no free cell")]
    NoFreeCell,
    /// The start pose lies outside the map or inside a wall.
    #[error("the start ({x:.2}, {y:.2}) is {why}")]
    BadStart {
        /// Start x in cells.
        x: f32,
        /// Start y in cells.
        y: f32,
        /// What is wrong with it.
        why: &'static str,
    },
}

/// A cave: a grid of cells, the agent's start pose, and at most one goal cell.
///
/// Cells outside the grid read as [`Cell::Wall`], so a ray or a body can never leave the map.
#[derive(Clone, Debug, PartialEq, bevy_ecs::component::Component)]
pub struct CaveMap {
    width: u32,
    height: u32,
    cells: Vec<Cell>,
    /// Where the agent starts, in cells (continuous).
    pub start: Vec2,
    /// The agent's heading at the start, in degrees (screen frame: 0 = +x, 90 = +y = down).
    pub start_heading_deg: f32,
}

impl CaveMap {
    /// A `width x height` map filled with `fill`, start at the centre, heading up.
    pub fn filled(width: u32, height: u32, fill: Cell) -> Self {
        Self {
            width,
            height,
            cells: vec![fill; width as usize * height as usize],
            start: Vec2::new(width as f32 / 2.0, height as f32 / 2.0),
            start_heading_deg: -90.0,
        }
    }

    /// Columns.
    #[inline]
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Rows.
    #[inline]
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The cells in row-major order (`y * width + x`).
    #[inline]
    pub fn cells(&self) -> &[Cell] {
        &self.cells
    }

    /// The cell at `(x, y)`; anything outside the grid is a wall.
    #[inline]
    pub fn get(&self, x: i32, y: i32) -> Cell {
        if x < 0 || y < 0 || x >= self.width as i32 || y >= self.height as i32 {
            Cell::Wall
        } else {
            self.cells[y as usize * self.width as usize + x as usize]
        }
    }

    /// The cell containing the point `p` (in cells).
    #[inline]
    pub fn at_point(&self, p: Vec2) -> Cell {
        self.get(p.x.floor() as i32, p.y.floor() as i32)
    }

    /// Sets the cell at `(x, y)`. Panics if outside the grid (a programming error).
    #[inline]
    pub fn set(&mut self, x: u32, y: u32, cell: Cell) {
        assert!(x < self.width && y < self.height, "cell ({x}, {y}) outside the map");
        self.cells[y as usize * self.width as usize + x as usize] = cell;
    }

    /// Coordinates of every free cell, in row-major order.
    pub fn free_cells(&self) -> impl Iterator<Item = UVec2> + '_ {
        self.cells
            .iter()
            .enumerate()
            .filter(|(_, c)| **c == Cell::Free)
            .map(|(i, _)| UVec2::new(i as u32 % self.width, i as u32 / self.width))
    }

    /// The goal cell, if the map has one.
    pub fn goal(&self) -> Option<UVec2> {
        self.cells
            .iter()
            .position(|c| *c == Cell::Goal)
            .map(|i| UVec2::new(i as u32 % self.width, i as u32 / self.width))
    }

    /// Makes `cell` the one goal of the map (a previous goal becomes free floor).
    pub fn set_goal(&mut self, cell: UVec2) {
        self.clear_goal();
        self.set(cell.x, cell.y, Cell::Goal);
    }

    /// Turns the goal cell, if any, back into free floor.
    pub fn clear_goal(&mut self) {
        for c in &mut self.cells {
            if *c == Cell::Goal {
                *c = Cell::Free;
            }
        }
    }

    /// Checks that the map can host an episode: cells exist, one is free, and the start lies
    /// on free floor inside the grid.
    pub fn validate(&self) -> Result<(), MapError> {
        if self.width == 0 || self.height == 0 {
            return Err(MapError::Empty { width: self.width, height: self.height });
        }
        if !self.cells.contains(&Cell::Free) {
            return Err(MapError::NoFreeCell);
        }
        let (x, y) = (self.start.x, self.start.y);
        if !(x.is_finite() && y.is_finite()) || x < 0.0 || y < 0.0 || x >= self.width as f32 || y >= self.height as f32
        {
            return Err(MapError::BadStart { x, y, why: "outside the map" });
        }
        if self.at_point(self.start) == Cell::Wall {
            return Err(MapError::BadStart { x, y, why: "inside a wall" });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outside_reads_as_wall() {
        let m = CaveMap::filled(3, 2, Cell::Free);
        assert_eq!(m.get(-1, 0), Cell::Wall);
        assert_eq!(m.get(3, 0), Cell::Wall);
        assert_eq!(m.get(0, 2), Cell::Wall);
        assert_eq!(m.get(2, 1), Cell::Free);
    }

    #[test]
    fn one_goal_at_a_time() {
        let mut m = CaveMap::filled(4, 4, Cell::Free);
        m.set_goal(UVec2::new(1, 1));
        m.set_goal(UVec2::new(2, 3));
        assert_eq!(m.goal(), Some(UVec2::new(2, 3)));
        assert_eq!(m.get(1, 1), Cell::Free);
        assert_eq!(m.free_cells().count(), 15);
    }

    #[test]
    fn validate_rejects_bad_starts() {
        let mut m = CaveMap::filled(4, 4, Cell::Free);
        m.set(1, 1, Cell::Wall);
        m.start = Vec2::new(1.5, 1.5);
        assert!(matches!(m.validate(), Err(MapError::BadStart { why: "inside a wall", .. })));
        m.start = Vec2::new(9.0, 1.0);
        assert!(matches!(m.validate(), Err(MapError::BadStart { why: "outside the map", .. })));
        assert_eq!(CaveMap::filled(2, 2, Cell::Wall).validate(), Err(MapError::NoFreeCell));
    }
}
