//! The words the kernels read and write: packed maps, agent records, pass parameters, ray
//! tables, and the decoding of the outputs. Pure functions, tested without a GPU.

use cavenav_core::{Camera, CaveMap, Cell, Lidar, Pose};
use cavenav_sensors::ray::direction_deg;
use cavenav_sensors::{CameraRenderer, LidarScanner};

use crate::error::GpuError;

/// Cells per `u32` word: 2 bits each.
pub(crate) const CELLS_PER_WORD: usize = 16;

/// Most camera columns the GPU caster renders (its per-column table lives in workgroup memory;
/// must match `MAX_COLUMNS` in `caster.wgsl`).
pub const GPU_MAX_CAMERA_WIDTH: u32 = 1024;

/// Most camera rows the GPU caster renders (twice the half height must fit 16 bits).
pub const GPU_MAX_CAMERA_HEIGHT: u32 = 4096;

/// Words per agent record (`Agent` in `caster.wgsl`).
pub(crate) const AGENT_WORDS: usize = 8;

/// Words per map record (`MapInfo` in `caster.wgsl`).
pub(crate) const MAP_INFO_WORDS: usize = 4;

/// Words in the uniform `Params` block.
pub(crate) const PARAMS_WORDS: usize = 16;

/// Words holding a `width x height` map.
pub(crate) fn map_words(width: u32, height: u32) -> usize {
    (width as usize * height as usize).div_ceil(CELLS_PER_WORD)
}

/// The 2-bit code of a cell (`FREE`, `WALL`, `GOAL` in the shader).
#[inline]
fn cell_code(cell: Cell) -> u32 {
    match cell {
        Cell::Free => 0,
        Cell::Wall => 1,
        Cell::Goal => 2,
    }
}

/// Packs `map`'s cells, row-major, 16 to a word (cell `i` in bits `2 (i % 16)..`) into `out`,
/// which must hold [`map_words`] words.
pub(crate) fn pack_cells(map: &CaveMap, out: &mut [u32]) {
    debug_assert_eq!(out.len(), map_words(map.width(), map.height()));
    for (word, cells) in out.iter_mut().zip(map.cells().chunks(CELLS_PER_WORD)) {
        *word = cells.iter().enumerate().fold(0, |w, (i, c)| w | (cell_code(*c) << (2 * i)));
    }
}

/// One agent for the GPU: which uploaded map it stands on and its pose.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct AgentPose {
    /// Index of its map: the slot given to [`crate::GpuSensors::upload_map`], or the index into
    /// the `maps` of [`crate::GpuSensors::cast`].
    pub map: u32,
    /// Where it stands and looks.
    pub pose: Pose,
}

/// The record of one agent: position, the heading's unit vector from the CPU's own
/// `direction_deg` (so both backends start from the same bits), the map, and whether the
/// heading is finite (a non-finite one makes every ray a miss, as on the CPU).
pub(crate) fn agent_record(agent: &AgentPose) -> [u32; AGENT_WORDS] {
    let heading = direction_deg(agent.pose.heading_deg);
    let ok = heading.is_finite();
    let (hx, hy) = if ok { (heading.x, heading.y) } else { (0.0, 0.0) };
    let p = agent.pose.position;
    [p.x.to_bits(), p.y.to_bits(), hx.to_bits(), hy.to_bits(), agent.map, ok as u32, 0, 0]
}

/// What one pass of the caster computes and where its tables are.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub(crate) struct PassParams {
    pub agent_count: u32,
    pub agent_base: u32,
    pub groups_x: u32,
    pub lidar_rays: u32,
    pub cam_width: u32,
    pub cam_height: u32,
    pub cam_words: u32,
    pub lidar_max_range: f32,
    pub cam_max_range: f32,
    pub lidar_table: u32,
    pub cam_table: u32,
    pub bg_table: u32,
    pub shade_table: u32,
    pub miss_table: u32,
    pub half_table: u32,
}

impl PassParams {
    /// The uniform block, in `Params` field order (`zero` is always 0).
    pub(crate) fn words(&self) -> [u32; PARAMS_WORDS] {
        [
            self.agent_count,
            self.agent_base,
            self.groups_x,
            0,
            self.lidar_rays,
            self.cam_width,
            self.cam_height,
            self.cam_words,
            self.lidar_max_range.to_bits(),
            self.cam_max_range.to_bits(),
            self.lidar_table,
            self.cam_table,
            self.bg_table,
            self.shade_table,
            self.miss_table,
            self.half_table,
        ]
    }
}

/// The workgroup grid for `groups` workgroups with at most `per_dim` along each axis:
/// `(x, y)` with `x * y >= groups`.
pub(crate) fn dispatch_grid(groups: u32, per_dim: u32) -> (u32, u32) {
    if groups <= per_dim {
        (groups.max(1), 1)
    } else {
        (per_dim, groups.div_ceil(per_dim))
    }
}

/// The sensors the GPU renders: settings-derived tables and sizes.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct SensorLayout {
    pub lidar: Option<LidarScanner>,
    pub camera: Option<CameraRenderer>,
    /// LiDAR offsets, then camera offsets (2 words each), background rows, shade steps, miss
    /// half heights and half-height steps (the renderer's tables, in that order).
    pub tables: Vec<u32>,
    pub cam_table: u32,
    pub bg_table: u32,
    pub shade_table: u32,
    pub miss_table: u32,
    pub half_table: u32,
}

impl SensorLayout {
    /// Builds the tables from the CPU's own scanner and renderer (so the offsets are the same
    /// bits), checking what the GPU caster supports.
    pub(crate) fn new(lidar: Option<&LidarScanner>, camera: Option<&CameraRenderer>) -> Result<Self, GpuError> {
        if let Some(c) = camera {
            let s = c.settings();
            if s.width > GPU_MAX_CAMERA_WIDTH {
                return Err(GpuError::Unsupported {
                    key: "camera.width",
                    value: s.width.to_string(),
                    why: "the GPU caster renders at most 1024 columns",
                });
            }
            if s.height > GPU_MAX_CAMERA_HEIGHT {
                return Err(GpuError::Unsupported {
                    key: "camera.height",
                    value: s.height.to_string(),
                    why: "the GPU caster renders at most 4096 rows",
                });
            }
        }
        let mut tables = Vec::new();
        let push_offsets = |tables: &mut Vec<u32>, offsets: &[glam::Vec2]| {
            tables.extend(offsets.iter().flat_map(|o| [o.x.to_bits(), o.y.to_bits()]));
        };
        if let Some(l) = lidar {
            push_offsets(&mut tables, l.offsets());
        }
        let cam_table = tables.len() as u32;
        if let Some(c) = camera {
            push_offsets(&mut tables, c.column_offsets());
        }
        let bg_table = tables.len() as u32;
        let (mut shade_table, mut miss_table, mut half_table) = (bg_table, bg_table, bg_table);
        if let Some(c) = camera {
            tables.extend(c.background_column().iter().map(|v| u32::from(*v)));
            shade_table = tables.len() as u32;
            tables.extend(c.shade_steps().iter().map(|s| s.to_bits()));
            miss_table = tables.len() as u32;
            tables.extend_from_slice(c.miss_halves());
            half_table = tables.len() as u32;
            tables.extend(c.half_steps().iter().map(|s| s.to_bits()));
        }
        if tables.is_empty() {
            tables.push(0);
        }
        let camera = camera.cloned();
        Ok(Self { lidar: lidar.cloned(), camera, tables, cam_table, bg_table, shade_table, miss_table, half_table })
    }

    /// LiDAR rays per agent (0 without a LiDAR).
    pub(crate) fn rays(&self) -> u32 {
        self.lidar.as_ref().map_or(0, |l| l.offsets().len() as u32)
    }

    /// Camera `(width, height)` (zeros without a camera).
    pub(crate) fn image_size(&self) -> (u32, u32) {
        self.camera.as_ref().map_or((0, 0), |c| (c.settings().width, c.settings().height))
    }

    /// Bytes of one agent's image.
    pub(crate) fn image_bytes(&self) -> usize {
        let (w, h) = self.image_size();
        w as usize * h as usize * 3
    }

    /// Words of one agent's image (bytes rounded up to whole words).
    pub(crate) fn cam_words(&self) -> u32 {
        self.image_bytes().div_ceil(4) as u32
    }

    /// The parameters of a pass over `count` agents starting at `base`.
    pub(crate) fn pass(&self, base: u32, count: u32, groups_x: u32, lidar: bool, camera: bool) -> PassParams {
        let (w, h) = self.image_size();
        PassParams {
            agent_count: count,
            agent_base: base,
            groups_x,
            lidar_rays: if lidar { self.rays() } else { 0 },
            cam_width: if camera { w } else { 0 },
            cam_height: if camera { h } else { 0 },
            cam_words: if camera { self.cam_words() } else { 0 },
            lidar_max_range: self.lidar.as_ref().map_or(0.0, |l| l.settings().max_range),
            cam_max_range: self.camera.as_ref().map_or(0.0, |c| c.settings().max_range),
            lidar_table: 0,
            cam_table: self.cam_table,
            bg_table: self.bg_table,
            shade_table: self.shade_table,
            miss_table: self.miss_table,
            half_table: self.half_table,
        }
    }
}

/// Reads one agent's LiDAR words (little-endian bytes: range bits, bit 31 = hit the goal) into
/// `out`, reusing its allocations.
pub(crate) fn decode_lidar(bytes: &[u8], out: &mut Lidar) {
    let n = bytes.len() / 4;
    out.ranges.resize(n, 0.0);
    out.hit_goal.resize(n, false);
    let words = bytes.chunks_exact(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
    for (word, (range, goal)) in words.zip(out.ranges.iter_mut().zip(out.hit_goal.iter_mut())) {
        *range = f32::from_bits(word & 0x7fff_ffff);
        *goal = word >> 31 == 1;
    }
}

/// Copies one agent's image bytes into `out`, reusing its pixel buffer.
pub(crate) fn decode_camera(bytes: &[u8], width: u32, height: u32, out: &mut Camera) {
    out.width = width;
    out.height = height;
    out.pixels.clear();
    out.pixels.extend_from_slice(bytes);
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_core::{CameraSettings, LidarSettings};
    use glam::{UVec2, Vec2};

    #[test]
    fn cells_pack_two_bits_each_row_major() {
        let mut m = CaveMap::filled(5, 4, Cell::Free);
        m.set(0, 0, Cell::Wall);
        m.set(4, 2, Cell::Wall); // index 14
        m.set_goal(UVec2::new(1, 3)); // index 16: the second word's first cell
        let mut words = vec![0; map_words(5, 4)];
        assert_eq!(words.len(), 2);
        pack_cells(&m, &mut words);
        assert_eq!(words[0], 1 | (1 << 28));
        assert_eq!(words[1], 2);
        // Decoding as the shader does gives every cell back.
        for y in 0..4 {
            for x in 0..5 {
                let i = (y * 5 + x) as usize;
                let code = (words[i / 16] >> ((i % 16) * 2)) & 3;
                assert_eq!(code, cell_code(m.get(x, y)), "({x}, {y})");
            }
        }
    }

    #[test]
    fn agent_records_carry_the_cpu_heading_bits() {
        let a = AgentPose { map: 7, pose: Pose { position: Vec2::new(1.25, -0.0), heading_deg: -90.0 } };
        let r = agent_record(&a);
        assert_eq!(r[0], 1.25f32.to_bits());
        assert_eq!(r[1], (-0.0f32).to_bits());
        // direction_deg is exact on the axes: (0, -1).
        assert_eq!((f32::from_bits(r[2]), f32::from_bits(r[3])), (0.0, -1.0));
        assert_eq!((r[4], r[5]), (7, 1));
        let bad = AgentPose { map: 0, pose: Pose { position: Vec2::ZERO, heading_deg: f32::NAN } };
        assert_eq!(agent_record(&bad)[5], 0, "a NaN heading is flagged");
        assert_eq!(agent_record(&bad)[2], 0, "and uploads no NaN");
    }

    #[test]
    fn dispatch_grids_cover_every_agent() {
        assert_eq!(dispatch_grid(0, 65535), (1, 1));
        assert_eq!(dispatch_grid(64, 65535), (64, 1));
        assert_eq!(dispatch_grid(65535, 65535), (65535, 1));
        let (x, y) = dispatch_grid(200_000, 65535);
        assert!(x <= 65535 && x * y >= 200_000 && x * (y - 1) < 200_000);
    }

    #[test]
    fn lidar_words_decode_range_and_goal_flag() {
        let words = [3.5f32.to_bits() | (1 << 31), 12.4f32.to_bits(), 0];
        let bytes: Vec<u8> = words.iter().flat_map(|w| w.to_le_bytes()).collect();
        let mut out = Lidar { ranges: vec![9.0; 5], hit_goal: vec![true; 5] };
        decode_lidar(&bytes, &mut out);
        assert_eq!(out.ranges, vec![3.5, 12.4, 0.0]);
        assert_eq!(out.hit_goal, vec![true, false, false]);
    }

    #[test]
    fn tables_hold_the_cpu_offsets_and_background() {
        let lidar = LidarScanner::new(&LidarSettings::default()).unwrap();
        let camera = CameraRenderer::new(&CameraSettings::default()).unwrap();
        let l = SensorLayout::new(Some(&lidar), Some(&camera)).unwrap();
        assert_eq!((l.cam_table, l.bg_table), (40, 40 + 128));
        assert_eq!((l.shade_table, l.miss_table, l.half_table), (232, 232 + 255, 232 + 255 + 64));
        assert_eq!(l.tables.len(), 40 + 128 + 64 + 255 + 64 + 64 * 32);
        assert_eq!(l.tables[2], lidar.offsets()[1].x.to_bits());
        assert_eq!(l.tables[40 + 127], camera.column_offsets()[63].y.to_bits());
        assert_eq!(l.tables[40 + 128], u32::from(camera.background_column()[0]));
        assert_eq!(l.tables[232 + 254], camera.shade_steps()[254].to_bits());
        assert_eq!(l.tables[232 + 255 + 63], camera.miss_halves()[63]);
        assert_eq!(*l.tables.last().unwrap(), camera.half_steps()[64 * 32 - 1].to_bits());
        assert_eq!((l.rays(), l.image_size(), l.cam_words()), (20, (64, 64), 3072));
        // Without a camera the pass renders none.
        let only_lidar = SensorLayout::new(Some(&lidar), None).unwrap();
        let p = only_lidar.pass(0, 3, 3, true, true);
        assert_eq!((p.lidar_rays, p.cam_width, p.cam_words), (20, 0, 0));
        // Odd image sizes round the words up.
        let odd =
            CameraRenderer::new(&CameraSettings { width: 5, height: 3, background_rows: 1, ..Default::default() })
                .unwrap();
        assert_eq!(SensorLayout::new(None, Some(&odd)).unwrap().cam_words(), 12);
    }

    #[test]
    fn unsupported_cameras_are_named() {
        let wide = CameraRenderer::new(&CameraSettings { width: 2048, ..Default::default() }).unwrap();
        let err = SensorLayout::new(None, Some(&wide)).unwrap_err();
        assert!(err.to_string().contains("camera.width"), "{err}");
    }
}
