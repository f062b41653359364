//! The LiDAR: a fan of rays around the agent's heading.

use cavenav_core::{CaveMap, Cell, Lidar, LidarSettings, Pose};
use glam::Vec2;

use crate::error::{positive, SensorError};
use crate::fan::{cast_fan, FanOffsets, LANES};
use crate::ray::{direction_deg, fan_offset_deg, RayHit};

/// Rays cast per call of the fan caster (a whole number of lane groups).
const GROUP: usize = 16 * LANES;

/// Most rays a scanner accepts.
pub const MAX_LIDAR_RAYS: u32 = 1 << 16;

/// A LiDAR ready to scan: its settings and the unit vector of each ray's offset from the
/// heading, computed once.
///
/// Ray `i` points along `rotate(direction_deg(heading), direction_deg(fan_offset_deg(i, rays,
/// fov)))`: `rays` rays from `-fov/2` to `+fov/2` around the heading, endpoints included, index
/// 0 leftmost (heading `- fov/2`; "left" is decreasing heading).
#[derive(Clone, Debug, PartialEq)]
pub struct LidarScanner {
    settings: LidarSettings,
    fan: FanOffsets,
}

impl LidarScanner {
    /// Checks the settings and builds the ray table.
    pub fn new(settings: &LidarSettings) -> Result<Self, SensorError> {
        if !(1..=MAX_LIDAR_RAYS).contains(&settings.rays) {
            return Err(SensorError::invalid("lidar.rays", settings.rays, "must be 1..=65536"));
        }
        if !(0.0..=360.0).contains(&settings.fov_deg) {
            return Err(SensorError::invalid("lidar.fov_deg", settings.fov_deg, "must be in [0, 360]"));
        }
        positive("lidar.max_range", settings.max_range)?;
        let offsets: Vec<Vec2> =
            (0..settings.rays).map(|i| direction_deg(fan_offset_deg(i, settings.rays, settings.fov_deg))).collect();
        Ok(Self { settings: settings.clone(), fan: FanOffsets::new(&offsets) })
    }

    /// The settings this scanner was built from.
    pub fn settings(&self) -> &LidarSettings {
        &self.settings
    }

    /// Unit vector of each ray's offset from the heading, index 0 leftmost (what a GPU backend
    /// uploads to match this scanner).
    pub fn offsets(&self) -> &[Vec2] {
        self.fan.offsets()
    }

    /// Scans from `pose` into `out`, reusing its allocations: `ranges[i]` is the distance in
    /// cells to the first blocking cell along ray `i` (capped at the max range), `hit_goal[i]`
    /// whether that cell is the goal.
    pub fn scan(&self, map: &CaveMap, pose: &Pose, out: &mut Lidar) {
        let n = self.fan.len();
        out.ranges.resize(n, 0.0);
        out.hit_goal.resize(n, false);
        let heading = direction_deg(pose.heading_deg);
        let mut hits = [RayHit { distance: 0.0, hit: None }; GROUP];
        let rays = out.ranges.chunks_mut(GROUP).zip(out.hit_goal.chunks_mut(GROUP));
        for (i, (ranges, goals)) in rays.enumerate() {
            let hits = &mut hits[..ranges.len()];
            cast_fan(map, pose.position, heading, &self.fan, i * GROUP, self.settings.max_range, hits);
            for ((range, goal), hit) in ranges.iter_mut().zip(goals.iter_mut()).zip(hits.iter()) {
                *range = hit.distance;
                *goal = hit.kind() == Some(Cell::Goal);
            }
        }
    }
}

/// One LiDAR scan from `pose` into `out` (see [`LidarScanner::scan`]). Builds the ray table on
/// every call: for repeated scans keep a [`LidarScanner`].
pub fn scan_lidar(map: &CaveMap, pose: &Pose, s: &LidarSettings, out: &mut Lidar) -> Result<(), SensorError> {
    LidarScanner::new(s)?.scan(map, pose, out);
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ray::tests::map_with;

    fn paper() -> LidarSettings {
        LidarSettings::default()
    }

    fn scan(map: &CaveMap, x: f32, y: f32, heading: f32) -> Lidar {
        let mut out = Lidar::default();
        scan_lidar(map, &Pose { position: Vec2::new(x, y), heading_deg: heading }, &paper(), &mut out).unwrap();
        out
    }

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() <= 2e-5 * b.abs().max(1.0)
    }

    /// A 40 x 40 map whose only wall is the column `x`.
    fn wall_column(x: u32) -> CaveMap {
        let mut m = map_with(40, 40, &[]);
        for y in 0..40 {
            m.set(x, y, Cell::Wall);
        }
        m
    }

    #[test]
    fn wall_ahead_matches_exact_geometry_for_every_ray() {
        // Heading east at 5.5 cells from the wall's face x = 25: ray i reads 5.5 / cos(offset_i)
        // while that is within range, else the max range (the map edges are farther).
        let m = wall_column(25);
        let out = scan(&m, 19.5, 20.0, 0.0);
        assert_eq!(out.ranges.len(), 20);
        for (i, r) in out.ranges.iter().enumerate() {
            let offset = (-90.0 + i as f64 * 180.0 / 19.0).to_radians();
            let exact = 5.5 / offset.cos();
            let want = if exact > 0.0 && exact <= 12.4 { exact as f32 } else { 12.4 };
            assert!(close(*r, want), "ray {i}: {r} vs {want}");
        }
        // The two middle rays are 4.74 degrees off the heading, symmetric.
        assert!(close(out.ranges[9], out.ranges[10]));
        assert!(!out.hit_goal.iter().any(|g| *g));
    }

    #[test]
    fn index_zero_is_leftmost() {
        // Heading up (-90): the leftmost ray points west (-180), the rightmost east (0), both
        // exactly along the axis. West wall face at x = 3, east wall face at x = 30.
        let mut m = wall_column(2);
        for y in 0..40 {
            m.set(30, y, Cell::Wall);
        }
        let out = scan(&m, 11.25, 20.5, -90.0);
        assert_eq!(out.ranges[0], 8.25);
        assert_eq!(out.ranges[19], 12.4);
        let out = scan(&m, 21.25, 20.5, -90.0);
        assert_eq!(out.ranges[0], 12.4);
        assert_eq!(out.ranges[19], 8.75);
    }

    #[test]
    fn diagonal_rays() {
        // Heading 45 (down-right) from (20.5, 20.5) with a wall row at y = 25: ray i, at angle
        // a = 45 + offset_i, meets the row's face y = 25 at 4.5 / sin(a) when sin(a) > 0 and
        // that is within range; the rays that climb see nothing within range.
        let mut m = map_with(40, 40, &[]);
        for x in 0..40 {
            m.set(x, 25, Cell::Wall);
        }
        let out = scan(&m, 20.5, 20.5, 45.0);
        for (i, r) in out.ranges.iter().enumerate() {
            let a = (45.0 + -90.0 + i as f64 * 180.0 / 19.0).to_radians();
            let exact = 4.5 / a.sin();
            let want = if exact > 0.0 && exact <= 12.4 { exact as f32 } else { 12.4 };
            assert!(close(*r, want), "ray {i}: {r} vs {want}");
        }
    }

    #[test]
    fn wall_closer_than_one_cell_is_not_max_range() {
        // The authors' caster read this as 12.4.
        let m = wall_column(10);
        let out = scan(&m, 9.7, 20.5, 0.0);
        assert!(close(out.ranges[9], 0.3 / (90.0f32 / 19.0).to_radians().cos()), "{}", out.ranges[9]);
        // Touching the face: 0 straight on.
        let out = scan(&m, 10.0 - f32::EPSILON * 8.0, 20.5, 0.0);
        assert!(out.ranges[9] < 1e-5 && out.ranges[10] < 1e-5);
    }

    #[test]
    fn origin_touching_a_wall_reads_zero_towards_it() {
        // On the face x = 11 of the wall column 10, looking west: the leftmost ray of heading
        // -90 points west exactly and reads 0; inside the wall every ray reads 0.
        let m = wall_column(10);
        let out = scan(&m, 11.0, 20.5, -90.0);
        assert_eq!(out.ranges[0], 0.0);
        assert!(out.ranges[19] > 0.0);
        let out = scan(&m, 10.5, 20.5, 33.0);
        assert!(out.ranges.iter().all(|r| *r == 0.0));
    }

    #[test]
    fn no_hit_reads_max_range() {
        let m = map_with(100, 100, &[]);
        let out = scan(&m, 50.0, 50.0, 12.0);
        assert!(out.ranges.iter().all(|r| *r == 12.4));
        assert!(out.hit_goal.iter().all(|g| !*g));
    }

    #[test]
    fn goal_flags_mark_rays_that_hit_the_goal_first() {
        // Goal at (24, 20), straight ahead (heading 0 from (19.5, 20.5)); walls around it.
        let mut m = wall_column(25);
        m.set_goal(glam::UVec2::new(24, 20));
        let out = scan(&m, 19.5, 20.5, 0.0);
        // Rays 9 and 10 (±4.74 degrees) reach x = 24 at y = 20.5 ± 0.37: inside the goal row.
        assert!(out.hit_goal[9] && out.hit_goal[10]);
        assert!(close(out.ranges[9], 4.5 / (90.0f32 / 19.0).to_radians().cos()));
        // Rays 8 and 11 (±14.2 degrees) pass above/below it to the wall column.
        assert!(!out.hit_goal[8] && !out.hit_goal[11]);
        assert_eq!(out.hit_goal.iter().filter(|g| **g).count(), 2);
        // A wall in front of the goal shadows it.
        m.set(22, 20, Cell::Wall);
        let out = scan(&m, 19.5, 20.5, 0.0);
        assert!(!out.hit_goal.iter().any(|g| *g));
    }

    #[test]
    fn reuses_the_output_allocation() {
        let m = map_with(30, 30, &[]);
        let mut out = Lidar { ranges: Vec::with_capacity(64), hit_goal: vec![true; 25] };
        let (ranges, goals) = (out.ranges.as_ptr(), out.hit_goal.as_ptr());
        let scanner = LidarScanner::new(&paper()).unwrap();
        scanner.scan(&m, &Pose { position: Vec2::new(15.0, 15.0), heading_deg: 0.0 }, &mut out);
        assert_eq!((out.ranges.len(), out.hit_goal.len()), (20, 20));
        assert_eq!((out.ranges.as_ptr(), out.hit_goal.as_ptr()), (ranges, goals));
        assert!(!out.hit_goal.iter().any(|g| *g));
    }

    #[test]
    fn impossible_settings_are_named() {
        let mut s = paper();
        s.max_range = f32::NAN;
        let err = scan_lidar(&map_with(4, 4, &[]), &Pose::default(), &s, &mut Lidar::default()).unwrap_err();
        assert!(err.to_string().contains("lidar.max_range"), "{err}");
        s = LidarSettings { rays: 0, ..paper() };
        assert!(LidarScanner::new(&s).unwrap_err().to_string().contains("lidar.rays"));
        // One ray looks straight ahead.
        s = LidarSettings { rays: 1, ..paper() };
        assert_eq!(LidarScanner::new(&s).unwrap().offsets(), &[Vec2::new(1.0, 0.0)]);
    }
}
