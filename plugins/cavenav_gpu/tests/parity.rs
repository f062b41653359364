//! The GPU caster against the CPU caster of `cavenav_sensors`, on thousands of poses: LiDAR
//! ranges and goal flags bit for bit, camera bytes exactly, with the authors' conventions
//! exercised (truncated shades, black slices of rays that hit nothing, ties of the slice height).

mod common;

use cavenav_core::{Camera, CameraSettings, CaveMap, Lidar, LidarSettings, Preset};
use cavenav_gpu::{AgentPose, GpuSensors};
use cavenav_sensors::ray::{cast_ray_dir, direction_deg, rotate};
use cavenav_sensors::{decimal, slice_rows, CameraRenderer, LidarScanner};
use cavenav_world::{generate_caves, generate_winding, place_goal, TEST_MAPS};
use common::{gpu_or_skip, pillar_map, Poses};

/// How far the two backends are apart.
#[derive(Debug, Default)]
struct Tally {
    agents: usize,
    rays: usize,
    ranges_differing: usize,
    max_range_diff: f32,
    goal_flags_differing: usize,
    bytes: usize,
    bytes_differing: usize,
    max_byte_diff: u8,
}

impl Tally {
    fn add(&mut self, cpu: (&Lidar, &Camera), gpu: (&Lidar, &Camera)) {
        self.agents += 1;
        assert_eq!(cpu.0.ranges.len(), gpu.0.ranges.len());
        for (a, b) in cpu.0.ranges.iter().zip(&gpu.0.ranges) {
            self.rays += 1;
            if a.to_bits() != b.to_bits() {
                self.ranges_differing += 1;
                self.max_range_diff = self.max_range_diff.max((a - b).abs());
            }
        }
        self.goal_flags_differing += cpu.0.hit_goal.iter().zip(&gpu.0.hit_goal).filter(|(a, b)| a != b).count();
        assert_eq!((cpu.1.width, cpu.1.height), (gpu.1.width, gpu.1.height));
        assert_eq!(cpu.1.pixels.len(), gpu.1.pixels.len());
        for (a, b) in cpu.1.pixels.iter().zip(&gpu.1.pixels) {
            self.bytes += 1;
            if a != b {
                self.bytes_differing += 1;
                self.max_byte_diff = self.max_byte_diff.max(a.abs_diff(*b));
            }
        }
    }

    fn assert_identical(&self, what: &str) {
        eprintln!("{what}: {self:?}");
        assert!(self.agents > 0);
        assert_eq!(
            (self.ranges_differing, self.goal_flags_differing, self.bytes_differing),
            (0, 0, 0),
            "{what}: the GPU differs from the CPU: {self:?}"
        );
    }
}

/// The maps of the parity runs: the three test maps, winding and cave maps, each with a goal,
/// and a small map with diagonal pillars.
fn maps() -> Vec<CaveMap> {
    let preset = Preset::paper();
    let mut maps: Vec<CaveMap> = TEST_MAPS.iter().map(|t| t.generate().unwrap().map).collect();
    maps.extend((0..3).map(|seed| generate_winding(&preset, 100 + seed).unwrap().map));
    maps.push(generate_caves(&preset, 7).unwrap().map);
    for (i, m) in maps.iter_mut().enumerate() {
        place_goal(m, i as u64, preset.agent.radius).unwrap();
    }
    maps.push(pillar_map());
    maps
}

/// Casts `agents` on both backends and tallies the differences.
fn compare(
    gpu: &mut GpuSensors,
    maps: &[CaveMap],
    agents: &[AgentPose],
    lidar: &LidarScanner,
    camera: &CameraRenderer,
) -> Tally {
    gpu.configure(Some(lidar), Some(camera)).unwrap();
    let refs: Vec<&CaveMap> = maps.iter().collect();
    let mut lidars = vec![Lidar::default(); agents.len()];
    let mut cameras = vec![Camera::default(); agents.len()];
    gpu.cast(&refs, agents, &mut lidars, &mut cameras).unwrap();
    let mut tally = Tally::default();
    let (mut l, mut c) = (Lidar::default(), Camera::default());
    for (i, a) in agents.iter().enumerate() {
        let map = &maps[a.map as usize];
        lidar.scan(map, &a.pose, &mut l);
        camera.render(map, &a.pose, &mut c);
        tally.add((&l, &c), (&lidars[i], &cameras[i]));
    }
    tally
}

/// How often the authors' conventions decide a camera column among `agents` (CPU rays): shades
/// that rounding half up would change, and rays that hit nothing whose black slice covers a
/// background row that is not black.
fn camera_cases(maps: &[CaveMap], agents: &[AgentPose], camera: &CameraRenderer) -> (usize, usize) {
    let s = camera.settings();
    let (mut truncated, mut black_over_background) = (0, 0);
    for a in agents {
        let heading = direction_deg(a.pose.heading_deg);
        for (c, offset) in camera.column_offsets().iter().enumerate() {
            let ray = cast_ray_dir(&maps[a.map as usize], a.pose.position, rotate(heading, *offset), s.max_range);
            if ray.hit.is_some() {
                let v = 255.0 * (1.0 - f64::from(ray.distance) / decimal(s.max_range));
                truncated += usize::from((v + 0.5).floor() != v.floor());
            } else {
                let mut rows = slice_rows(camera.miss_halves()[c], s.height);
                black_over_background += usize::from(rows.any(|r| camera.background_column()[r as usize] > 0));
            }
        }
    }
    (truncated, black_over_background)
}

fn random_agents(maps: &[CaveMap], per_map: usize, seed: u64) -> Vec<AgentPose> {
    let mut poses = Poses::new(seed);
    // Interleave the maps so that one dispatch mixes them.
    (0..per_map * maps.len())
        .map(|i| {
            let map = (i % maps.len()) as u32;
            AgentPose { map, pose: poses.pose(&maps[map as usize]) }
        })
        .collect()
}

#[test]
fn paper_sensors_are_bit_identical_on_thousands_of_poses() {
    let Some(mut gpu) = gpu_or_skip("paper_sensors_are_bit_identical_on_thousands_of_poses") else { return };
    let maps = maps();
    let agents = random_agents(&maps, 500, 1);
    assert!(agents.len() >= 4000);
    let preset = Preset::paper();
    let lidar = LidarScanner::new(&preset.lidar).unwrap();
    let camera = CameraRenderer::new(&preset.camera).unwrap();
    let (truncated, black_over_background) = camera_cases(&maps, &agents, &camera);
    eprintln!("{truncated} truncated shades, {black_over_background} black slices over background");
    assert!(truncated > 10_000 && black_over_background > 1_000);
    compare(&mut gpu, &maps, &agents, &lidar, &camera).assert_identical("paper preset");
}

#[test]
fn other_settings_are_bit_identical_too() {
    let Some(mut gpu) = gpu_or_skip("other_settings_are_bit_identical_too") else { return };
    let maps = maps();
    let settings = [
        // Odd sizes (a row that is not whole words, an odd centre), a long range, a wide fan.
        (
            LidarSettings { rays: 37, fov_deg: 360.0, max_range: 30.0, normaliser: 30.0 },
            CameraSettings {
                width: 33,
                height: 21,
                fov_deg: 90.0,
                max_range: 25.0,
                wall_scale: 40.0,
                background_edge: 80.0,
                background_rows: 7,
            },
        ),
        // One ray, one column: straight ahead.
        (
            LidarSettings { rays: 1, ..Default::default() },
            CameraSettings { width: 1, height: 2, background_rows: 1, ..Default::default() },
        ),
        // More columns than a workgroup has invocations, and a short range.
        (
            LidarSettings { rays: 150, fov_deg: 270.0, max_range: 3.3, normaliser: 3.3 },
            CameraSettings { width: 160, height: 120, fov_deg: 170.0, max_range: 3.0, ..Default::default() },
        ),
        // A middle column straight ahead and a wall scale whose slice heights tie at whole
        // distances (21 / 1: half of it, 10.5, rounds to 10).
        (
            LidarSettings::default(),
            CameraSettings { width: 9, height: 64, wall_scale: 21.0, background_edge: 77.7, ..Default::default() },
        ),
    ];
    for (i, (l, c)) in settings.iter().enumerate() {
        let lidar = LidarScanner::new(l).unwrap();
        let camera = CameraRenderer::new(c).unwrap();
        let agents = random_agents(&maps, 60, 10 + i as u64);
        compare(&mut gpu, &maps, &agents, &lidar, &camera).assert_identical(&format!("settings {i}"));
    }
}

#[test]
fn changed_maps_are_uploaded_again_and_followed() {
    let Some(mut gpu) = gpu_or_skip("changed_maps_are_uploaded_again_and_followed") else { return };
    let preset = Preset::paper();
    let lidar = LidarScanner::new(&preset.lidar).unwrap();
    let camera = CameraRenderer::new(&preset.camera).unwrap();
    let mut maps = maps();
    let agents = random_agents(&maps, 40, 3);
    compare(&mut gpu, &maps, &agents, &lidar, &camera).assert_identical("first episode");
    // New episodes: other goals on every map, a larger map in slot 0 (its region must grow),
    // and an unchanged map left alone.
    let refs: Vec<&CaveMap> = maps.iter().collect();
    assert_eq!(gpu.sync_maps(&refs).unwrap(), 0, "nothing changed: nothing uploaded");
    let last = maps.len() - 1;
    for (i, m) in maps.iter_mut().enumerate().take(last).skip(1) {
        if i != 3 {
            place_goal(m, 1000 + i as u64, preset.agent.radius).unwrap();
        }
    }
    maps[last].set_goal(glam::UVec2::new(6, 5));
    let big = Preset { world: cavenav_core::WorldSettings { width: 160, height: 120 }, ..Preset::paper() };
    maps[0] = generate_winding(&big, 5).unwrap().map;
    let agents = random_agents(&maps, 40, 4);
    compare(&mut gpu, &maps, &agents, &lidar, &camera).assert_identical("second episode");
}

#[test]
fn exact_corners_axes_and_boundaries_are_bit_identical() {
    let Some(mut gpu) = gpu_or_skip("exact_corners_axes_and_boundaries_are_bit_identical") else { return };
    // Rays at multiples of 45 degrees from cell centres, corners and edge midpoints of every
    // cell: exact diagonals through grid corners (the watertight-corner and goal-first rules),
    // rays along grid lines, origins on walls' faces and inside walls.
    let lidar = LidarScanner::new(&LidarSettings { rays: 9, fov_deg: 360.0, ..Default::default() }).unwrap();
    let camera = CameraRenderer::new(&CameraSettings { width: 5, fov_deg: 90.0, ..Default::default() }).unwrap();
    // The same with slice heights that tie (wall_scale / p = 21 at p = 1 in the middle column,
    // which looks straight ahead: 10.5 rounds to 10).
    let tying =
        CameraRenderer::new(&CameraSettings { width: 5, fov_deg: 90.0, wall_scale: 21.0, ..Default::default() })
            .unwrap();
    let mut maps = vec![pillar_map()];
    let mut goal_in_corner = pillar_map();
    goal_in_corner.set_goal(glam::UVec2::new(6, 5)); // diagonal to walls (5, 5) and (7, 5)... and (6, 6)
    maps.push(goal_in_corner);
    let mut agents = Vec::new();
    for (m, map) in maps.iter().enumerate() {
        for y in 0..map.height() {
            for x in 0..map.width() {
                for (fx, fy) in [(0.5, 0.5), (0.0, 0.0), (0.5, 0.0), (0.0, 0.5)] {
                    for heading in [0.0, 90.0, -90.0, 180.0, 45.0] {
                        let position = glam::Vec2::new(x as f32 + fx, y as f32 + fy);
                        agents.push(AgentPose {
                            map: m as u32,
                            pose: cavenav_core::Pose { position, heading_deg: heading },
                        });
                    }
                }
            }
        }
    }
    // The cases really occur: count CPU rays that end exactly in a corner.
    let corners = agents
        .iter()
        .flat_map(|a| lidar.offsets().iter().map(move |o| (a, *o)))
        .filter(|(a, o)| {
            let d = cavenav_sensors::ray::rotate(cavenav_sensors::direction_deg(a.pose.heading_deg), *o);
            let hit = cavenav_sensors::cast_ray_dir(&maps[a.map as usize], a.pose.position, d, 12.4);
            hit.hit.is_some_and(|h| h.face == cavenav_sensors::Face::Corner)
        })
        .count();
    assert!(corners > 1000, "only {corners} corner hits");
    let ties = agents
        .iter()
        .filter(|a| {
            let hit = cast_ray_dir(&maps[a.map as usize], a.pose.position, direction_deg(a.pose.heading_deg), 12.4);
            hit.hit.is_some() && hit.distance == 1.0
        })
        .count();
    assert!(ties > 100, "only {ties} tying slices");
    compare(&mut gpu, &maps, &agents, &lidar, &camera)
        .assert_identical(&format!("exact cases ({corners} corner hits)"));
    compare(&mut gpu, &maps, &agents, &lidar, &tying).assert_identical(&format!("exact cases ({ties} tying slices)"));
}
