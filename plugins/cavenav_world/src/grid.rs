//! Grid algorithms over a row-major boolean mask: disk stencils, clearance, flood fills and
//! connected components. Crate-private building blocks of the generators and of
//! [`crate::clearance_grid`].
//!
//! Connectivity is 4-neighbour throughout. Every traversal runs in a fixed order (row-major
//! seeds, a LIFO stack, neighbours in the order left, right, up, down), so results never depend
//! on anything but the input.

/// Label of a cell that belongs to no component.
pub(crate) const NO_LABEL: u32 = u32::MAX;

/// Width and height of a row-major grid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Dims {
    /// Columns.
    pub w: usize,
    /// Rows.
    pub h: usize,
}

impl Dims {
    /// Number of cells.
    #[inline]
    pub fn len(self) -> usize {
        self.w * self.h
    }

    /// The 4-neighbours of cell `i` inside the grid, in a fixed order.
    #[inline]
    pub fn neighbours(self, i: usize) -> impl Iterator<Item = usize> {
        let (x, y) = (i % self.w, i / self.w);
        [
            (x > 0).then(|| i - 1),
            (x + 1 < self.w).then(|| i + 1),
            (y > 0).then(|| i - self.w),
            (y + 1 < self.h).then(|| i + self.w),
        ]
        .into_iter()
        .flatten()
    }
}

/// The cell offsets `(dx, dy)` whose closed unit square comes within `radius` of the centre of
/// cell `(0, 0)`: the cells a disk of that radius centred on a cell centre overlaps. Touching
/// counts as overlapping (a conservative choice: the physics' probe points on the circle land in
/// the cell they touch). For radius 1 this is the 3 x 3 block.
pub(crate) fn disk_stencil(radius: f32) -> Vec<(i32, i32)> {
    let reach = radius.max(0.0).ceil() as i32 + 1;
    let gap = |d: i32| (d.abs() as f32 - 0.5).max(0.0);
    let r2 = radius * radius;
    let mut offsets = Vec::new();
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            if gap(dx).powi(2) + gap(dy).powi(2) <= r2 {
                offsets.push((dx, dy));
            }
        }
    }
    offsets
}

/// For every cell: whether a disk with this `stencil` centred on the cell centre overlaps no
/// wall. Cells outside the grid count as walls.
pub(crate) fn clearance_mask(walls: &[bool], dims: Dims, stencil: &[(i32, i32)]) -> Vec<bool> {
    let reach = stencil.iter().map(|&(dx, dy)| dx.abs().max(dy.abs())).max().unwrap_or(0) as usize;
    let mut safe = vec![false; dims.len()];
    // A cell closer than `reach` to the edge has stencil cells outside the grid: never safe.
    if dims.w <= 2 * reach || dims.h <= 2 * reach {
        return safe;
    }
    let w = dims.w as isize;
    let offsets: Vec<isize> = stencil.iter().map(|&(dx, dy)| dy as isize * w + dx as isize).collect();
    for y in reach..dims.h - reach {
        for x in reach..dims.w - reach {
            let i = y * dims.w + x;
            if walls[i] {
                continue;
            }
            safe[i] = offsets.iter().all(|&o| !walls[(i as isize + o) as usize]);
        }
    }
    safe
}

/// Marks in `out` every cell of `mask` connected to one of `seeds` (seeds outside `mask` are
/// ignored). `stack` is scratch space, reused to avoid allocations.
pub(crate) fn flood_fill(mask: &[bool], dims: Dims, seeds: &[usize], out: &mut [bool], stack: &mut Vec<usize>) {
    stack.clear();
    for &s in seeds {
        if mask[s] && !out[s] {
            out[s] = true;
            stack.push(s);
        }
    }
    while let Some(i) = stack.pop() {
        for n in dims.neighbours(i) {
            if mask[n] && !out[n] {
                out[n] = true;
                stack.push(n);
            }
        }
    }
}

/// Breadth-first path lengths, in 4-neighbour steps, from the nearest of `seeds` to every cell
/// of `mask` (`u32::MAX` where no path inside `mask` leads). Seeds outside the mask are skipped.
pub(crate) fn path_lengths(mask: &[bool], dims: Dims, seeds: &[usize]) -> Vec<u32> {
    let mut lengths = vec![u32::MAX; dims.len()];
    let mut queue = std::collections::VecDeque::new();
    for &s in seeds {
        if mask[s] && lengths[s] == u32::MAX {
            lengths[s] = 0;
            queue.push_back(s);
        }
    }
    while let Some(i) = queue.pop_front() {
        for n in dims.neighbours(i) {
            if mask[n] && lengths[n] == u32::MAX {
                lengths[n] = lengths[i] + 1;
                queue.push_back(n);
            }
        }
    }
    lengths
}

/// Connected components of `mask`: a label per cell ([`NO_LABEL`] outside the mask) and the
/// size of each component. Labels are numbered in row-major order of each component's first cell.
pub(crate) fn label_components(mask: &[bool], dims: Dims) -> (Vec<u32>, Vec<u32>) {
    let mut labels = vec![NO_LABEL; dims.len()];
    let mut sizes = Vec::new();
    let mut stack = Vec::new();
    for start in 0..dims.len() {
        if !mask[start] || labels[start] != NO_LABEL {
            continue;
        }
        let label = sizes.len() as u32;
        let mut size = 1u32;
        labels[start] = label;
        stack.push(start);
        while let Some(i) = stack.pop() {
            for n in dims.neighbours(i) {
                if mask[n] && labels[n] == NO_LABEL {
                    labels[n] = label;
                    size += 1;
                    stack.push(n);
                }
            }
        }
        sizes.push(size);
    }
    (labels, sizes)
}

/// Every non-wall cell that the stencil, centred on a cell marked in `centres`, overlaps.
pub(crate) fn dilate(centres: &[bool], walls: &[bool], dims: Dims, stencil: &[(i32, i32)]) -> Vec<bool> {
    let mut out = vec![false; dims.len()];
    for (i, _) in centres.iter().enumerate().filter(|(_, c)| **c) {
        let (x, y) = ((i % dims.w) as i32, (i / dims.w) as i32);
        for &(dx, dy) in stencil {
            let (nx, ny) = (x + dx, y + dy);
            if nx < 0 || ny < 0 || nx >= dims.w as i32 || ny >= dims.h as i32 {
                continue;
            }
            let n = ny as usize * dims.w + nx as usize;
            if !walls[n] {
                out[n] = true;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stencil_of_radius_one_is_the_3x3_block() {
        let mut s = disk_stencil(1.0);
        s.sort_unstable();
        let block: Vec<(i32, i32)> = (-1..=1).flat_map(|dx| (-1..=1).map(move |dy| (dx, dy))).collect();
        assert_eq!(s, block);
        // Radius 1.5 reaches two cells along the axes but not the (2, 1) cells (distance 1.58).
        let s = disk_stencil(1.5);
        assert!(s.contains(&(2, 0)) && s.contains(&(1, 1)) && !s.contains(&(2, 1)));
        assert_eq!(disk_stencil(0.2), vec![(0, 0)]);
    }

    #[test]
    fn clearance_needs_the_whole_disk_free() {
        // 7 x 5 grid: border walls, a free 5 x 3 interior, one wall inside at (5, 2).
        let dims = Dims { w: 7, h: 5 };
        let mut walls = vec![true; dims.len()];
        for y in 1..4 {
            for x in 1..6 {
                walls[y * 7 + x] = false;
            }
        }
        walls[2 * 7 + 5] = true;
        let safe = clearance_mask(&walls, dims, &disk_stencil(1.0));
        let safe_cells: Vec<usize> = (0..dims.len()).filter(|&i| safe[i]).collect();
        // Only (2, 2) and (3, 2) have a free 3 x 3 block; (4, 2) touches the wall at (5, 2).
        assert_eq!(safe_cells, vec![2 * 7 + 2, 2 * 7 + 3]);
    }

    #[test]
    fn components_and_flood_agree() {
        let dims = Dims { w: 5, h: 1 };
        let mask = [true, true, false, true, false];
        let (labels, sizes) = label_components(&mask, dims);
        assert_eq!(labels, vec![0, 0, NO_LABEL, 1, NO_LABEL]);
        assert_eq!(sizes, vec![2, 1]);
        let mut out = vec![false; 5];
        flood_fill(&mask, dims, &[1], &mut out, &mut Vec::new());
        assert_eq!(out, vec![true, true, false, false, false]);
    }
}
