use super::*;
use bevy_app::App;
use cavenav_core::{Action, CaveMap, Cell, Environment, Episode, InEnv, Lidar, Pose, Preset};
use glam::{IVec2, Vec2};

/// A 40 x 20 room with a wall down the middle (a gap at the bottom) and the goal behind it.
fn room() -> CaveMap {
    let mut map = CaveMap::filled(40, 20, Cell::Free);
    for x in 0..40 {
        map.set(x, 0, Cell::Wall);
        map.set(x, 19, Cell::Wall);
    }
    for y in 0..20 {
        map.set(0, y, Cell::Wall);
        map.set(39, y, Cell::Wall);
        if y < 14 {
            map.set(20, y, Cell::Wall);
        }
    }
    map.set_goal(glam::UVec2::new(30, 4));
    map.start = Vec2::new(5.5, 5.5);
    map.start_heading_deg = 0.0;
    map
}

fn lidar_at(map: &CaveMap, pose: &Pose, preset: &Preset) -> Lidar {
    let l = &preset.lidar;
    let n = l.rays as usize;
    let ranges = (0..n)
        .map(|i| {
            let a = (pose.heading_deg - l.fov_deg / 2.0 + i as f32 * l.fov_deg / (n - 1) as f32).to_radians();
            let dir = Vec2::new(a.cos(), a.sin());
            let mut t = 0.0;
            while t < l.max_range && !map.at_point(pose.position + dir * t).blocks_rays() {
                t += 0.01;
            }
            t.min(l.max_range)
        })
        .collect();
    Lidar { ranges, hit_goal: vec![false; n] }
}

#[test]
fn the_lidar_builds_the_grid_it_sees() {
    let preset = Preset::paper();
    let map = room();
    let pose = Pose { position: map.start, heading_deg: 0.0 };
    let mut grid = OccupancyGrid::new(pose.position, 64);
    sense_into(&mut grid, &pose, &lidar_at(&map, &pose, &preset), &Camera::default(), &preset);
    // Every cell the grid calls a wall or free is one on the map.
    let mut walls = 0;
    for y in -5..25 {
        for x in -5..45 {
            let cell = IVec2::new(x, y);
            match grid.known(cell) {
                Known::Wall => {
                    walls += 1;
                    assert_eq!(map.get(x, y), Cell::Wall, "{cell}");
                }
                Known::Free => assert_ne!(map.get(x, y), Cell::Wall, "{cell}"),
                Known::Unknown => {}
            }
        }
    }
    assert!(walls >= 5, "{walls} walls seen");
    assert!(grid.visited(IVec2::new(5, 5)));
    // Behind the agent (the LiDAR sees only ahead) nothing is known.
    assert_eq!(grid.known(IVec2::new(2, 5)), Known::Unknown);
}

#[test]
fn exact_odometry_is_the_pose_and_noisy_odometry_drifts_reproducibly() {
    let exact = MemorySettings::default();
    let last = Pose { position: Vec2::new(3.0, 4.0), heading_deg: 10.0 };
    let now = Pose { position: last.position + last.forward() * 0.1, heading_deg: 10.0 };
    assert_eq!(odometry(last, last, now, &exact, [1.0, 1.0]), now);
    let noisy = MemorySettings { step_noise: 0.1, turn_noise_deg: 1.0, ..exact };
    let moved = odometry(last, last, now, &noisy, [1.0, 1.0]);
    assert!((moved.position.distance(last.position) - 0.11).abs() < 1e-5, "{moved:?}");
    assert_eq!(moved.heading_deg, 10.0, "no turn, no turn noise");
    let turned = Pose { heading_deg: 15.0, ..last };
    assert_eq!(odometry(last, last, turned, &noisy, [0.0, -2.0]).heading_deg, 13.0);
    assert_eq!(odometry_noise(4, 9), odometry_noise(4, 9));
    assert_ne!(odometry_noise(4, 9), odometry_noise(4, 10));
}

/// Moves agents like the physics would, ending the episode on a touch of the goal.
fn move_agents(
    preset: bevy_ecs::prelude::Res<Preset>,
    mut agents: bevy_ecs::prelude::Query<(&Action, &mut Pose, &InEnv)>,
    mut envs: bevy_ecs::prelude::Query<(&CaveMap, &mut Episode)>,
) {
    let a = &preset.agent;
    for (action, mut pose, in_env) in &mut agents {
        let Ok((map, mut episode)) = envs.get_mut(in_env.0) else { continue };
        match action {
            Action::Forward => {
                let step = pose.forward() * a.forward_step;
                pose.position += step;
            }
            Action::Left => pose.heading_deg -= a.turn_step_deg,
            Action::Right => pose.heading_deg += a.turn_step_deg,
        }
        episode.steps += 1;
        let goal = map.goal().unwrap().as_vec2();
        let nearest = pose.position.clamp(goal, goal + Vec2::ONE);
        if nearest.distance(pose.position) < a.radius {
            episode.status = EpisodeStatus::Ended;
        }
        assert!(cavenav_drivers::disk_is_clear(map, pose.position, a.radius * 0.999), "crashed at {pose:?}");
    }
}

#[test]
fn the_explorer_finds_a_goal_behind_a_wall_from_its_memory_alone() {
    let mut app = App::new();
    app.add_plugins((CorePlugin, cavenav_sensors::SensorsPlugin, ExplorerPlugin));
    app.add_systems(SimTick, move_agents.in_set(TickSystems::Physics));
    let map = room();
    let episode = Episode { index: 0, seed: 3, max_steps: 6000, status: EpisodeStatus::Running, ..Default::default() };
    let env = app.world_mut().spawn((Environment { slot: 0 }, map.clone(), episode)).id();
    let pose = Pose { position: map.start, heading_deg: 0.0 };
    let agent =
        app.world_mut().spawn((Agent, InEnv(env), pose, Action::Forward, Lidar::default(), Camera::default())).id();
    cavenav_core::set_driver(app.world_mut(), agent, EXPLORER).unwrap();
    let mut ticks = 0;
    while app.world().get::<Episode>(env).unwrap().status == EpisodeStatus::Running && ticks < 6000 {
        app.world_mut().run_schedule(SimTick);
        ticks += 1;
    }
    // The goal is behind the wall, out of sight from the start: found by exploring.
    let ended = app.world().get::<Episode>(env).unwrap().status == EpisodeStatus::Ended;
    let memory = app.world().get::<MapMemory>(agent).unwrap();
    let known = memory.grid.as_ref().unwrap().known_cells();
    assert!(ended, "not reached in {ticks} ticks; {known} cells known, at {:?}", memory.pose);
    assert_eq!(memory.crop.len(), 32 * 32 * CHANNELS);
}
