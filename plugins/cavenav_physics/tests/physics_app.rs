//! The physics plugin in a headless App, driven tick by tick with `run_schedule(SimTick)`.

use bevy_app::App;
use bevy_ecs::prelude::*;
use cavenav_core::{
    Action, Agent, CaveMap, Cell, Contacts, CorePlugin, Environment, Episode, EpisodeStatus, InEnv, Pose, SimTick,
};
use cavenav_physics::{PhysicsPlugin, PhysicsWorld};
use glam::{UVec2, Vec2};

/// An App with only the plugins under test.
fn test_app() -> App {
    let mut app = App::new();
    app.add_plugins((CorePlugin, PhysicsPlugin));
    app
}

/// Spawns one environment on `map` with its agent at the map's start, driving `action`.
fn spawn_env(app: &mut App, slot: u32, map: CaveMap, action: Action) -> (Entity, Entity) {
    let start = Pose { position: map.start, heading_deg: map.start_heading_deg };
    let episode = Episode { status: EpisodeStatus::Running, max_steps: 2000, ..Default::default() };
    let world = app.world_mut();
    let env = world.spawn((Environment { slot }, map, episode)).id();
    let agent = world.spawn((Agent, InEnv(env), start, action, Contacts::default())).id();
    (env, agent)
}

fn tick(app: &mut App) {
    app.world_mut().run_schedule(SimTick);
}

fn pose(app: &App, agent: Entity) -> Pose {
    *app.world().get::<Pose>(agent).expect("agent has a pose")
}

fn contacts(app: &App, agent: Entity) -> Contacts {
    *app.world().get::<Contacts>(agent).expect("agent has contacts")
}

/// The tick at which `C` of `entity` last changed.
fn changed_at<C: Component>(app: &App, entity: Entity) -> bevy_ecs::change_detection::Tick {
    app.world().entity(entity).get_ref::<C>().expect("component").last_changed()
}

/// A free 30 x 10 room, start (10.5, 5.5) heading +x, a wall column at x = 20.
fn room_with_wall() -> CaveMap {
    let mut map = CaveMap::filled(30, 10, Cell::Free);
    for y in 0..10 {
        map.set(20, y, Cell::Wall);
    }
    map.start = Vec2::new(10.5, 5.5);
    map.start_heading_deg = 0.0;
    map
}

#[test]
fn agent_drives_into_a_wall_tick_by_tick() {
    let mut app = test_app();
    let (env, agent) = spawn_env(&mut app, 0, room_with_wall(), Action::Forward);
    assert!(app.world().get::<PhysicsWorld>(env).is_none(), "no world before the first tick");

    // Tick 1: the world is built at the start pose, then the agent moves one step.
    tick(&mut app);
    assert!(app.world().get::<PhysicsWorld>(env).is_some(), "sync inserted the world");
    let p = pose(&app, agent);
    assert!((p.position - Vec2::new(10.6, 5.5)).length() < 1e-5, "one forward step: {p:?}");
    assert_eq!(contacts(&app, agent), Contacts::default());
    let contacts_tick = changed_at::<Contacts>(&app, agent);

    // Ticks 2..: forward until the disk (radius 1) reaches x = 20, i.e. x >= 19.
    let mut ticks = 1;
    while !contacts(&app, agent).wall {
        assert_eq!(changed_at::<Contacts>(&app, agent), contacts_tick, "unchanged contacts are not rewritten");
        tick(&mut app);
        ticks += 1;
        assert!(ticks < 200, "never hit the wall");
    }
    let hit = pose(&app, agent);
    assert!((hit.position.x + 1.0 - 20.0).abs() <= 0.1 + 1e-4, "fired at {hit:?}");
    assert_eq!(ticks, 85, "10.5 -> 19.0 is 85 steps of 0.1");
    assert!(!contacts(&app, agent).goal);
}

#[test]
fn turning_changes_only_the_heading_and_left_is_decreasing() {
    let mut app = test_app();
    let (_, agent) = spawn_env(&mut app, 0, room_with_wall(), Action::Left);
    tick(&mut app);
    assert_eq!(pose(&app, agent), Pose { position: Vec2::new(10.5, 5.5), heading_deg: -5.0 });
    app.world_mut().entity_mut(agent).insert(Action::Right);
    tick(&mut app);
    tick(&mut app);
    assert_eq!(pose(&app, agent).heading_deg, 5.0);
}

#[test]
fn goal_touch_is_reported() {
    let mut map = CaveMap::filled(30, 10, Cell::Free);
    map.start = Vec2::new(15.5, 5.5);
    map.start_heading_deg = 0.0;
    map.set_goal(UVec2::new(18, 5));
    let mut app = test_app();
    let (_, agent) = spawn_env(&mut app, 0, map, Action::Forward);
    for _ in 0..20 {
        tick(&mut app);
    }
    assert_eq!(contacts(&app, agent), Contacts { wall: false, goal: true });
}

#[test]
fn only_running_episodes_move() {
    let mut app = test_app();
    let (env, agent) = spawn_env(&mut app, 0, room_with_wall(), Action::Forward);
    tick(&mut app);
    let moved = pose(&app, agent);
    let pose_tick = changed_at::<Pose>(&app, agent);

    // The episode ends: the physics leaves the agent alone, and writes nothing.
    app.world_mut().get_mut::<Episode>(env).unwrap().status = EpisodeStatus::Ended;
    tick(&mut app);
    assert_eq!(pose(&app, agent), moved);
    assert_eq!(changed_at::<Pose>(&app, agent), pose_tick, "Pose not rewritten");

    app.world_mut().get_mut::<Episode>(env).unwrap().status = EpisodeStatus::Running;
    tick(&mut app);
    assert!(pose(&app, agent).position.x > moved.position.x);
}

#[test]
fn a_new_map_rebuilds_the_world() {
    let mut app = test_app();
    let (env, agent) = spawn_env(&mut app, 0, room_with_wall(), Action::Forward);
    tick(&mut app);
    assert!(!app.world().get::<PhysicsWorld>(env).unwrap().has_goal());

    // A new episode (as the reset set does it): the wall column is gone, a goal lies ahead at
    // x = 25, the agent is back at its start. The next tick's sync rebuilds from both.
    let mut map = room_with_wall();
    for y in 0..10 {
        map.set(20, y, Cell::Free);
    }
    map.set_goal(UVec2::new(25, 5));
    let start = Pose { position: map.start, heading_deg: map.start_heading_deg };
    app.world_mut().entity_mut(env).insert(map);
    app.world_mut().entity_mut(agent).insert(start);
    tick(&mut app);
    assert!(app.world().get::<PhysicsWorld>(env).unwrap().has_goal(), "rebuilt from the new map");
    assert!((pose(&app, agent).position.x - 10.6).abs() < 1e-5, "stepped from the new start");

    // Through where the old wall stood, up to the goal: never a wall, then the goal.
    while !contacts(&app, agent).goal {
        assert!(!contacts(&app, agent).wall, "old wall still there at {:?}", pose(&app, agent));
        assert!(pose(&app, agent).position.x < 24.1, "missed the goal");
        tick(&mut app);
    }
    assert!((pose(&app, agent).position.x + 1.0 - 25.0).abs() <= 0.1 + 1e-4);
}

/// Enough environments for the parallel path, with varied actions, run on 1 and on 2 threads:
/// bit-identical results.
#[test]
fn results_do_not_depend_on_thread_count() {
    const ENVS: u32 = cavenav_physics::PARALLEL_MIN_WORLDS as u32 + 8;
    let run = |threads: usize| -> Vec<(Pose, Contacts)> {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut app = test_app();
            let agents: Vec<Entity> =
                (0..ENVS).map(|i| spawn_env(&mut app, i, winding_like_map(i as u64), Action::Forward).1).collect();
            for step in 0..200u32 {
                for (i, agent) in agents.iter().enumerate() {
                    let action = Action::from_label(((step / 7 + i as u32) % 3) as u8).unwrap();
                    app.world_mut().entity_mut(*agent).insert(action);
                }
                tick(&mut app);
            }
            agents.iter().map(|a| (pose(&app, *a), contacts(&app, *a))).collect()
        })
    };
    let one = run(1);
    let two = run(2);
    for ((p1, c1), (p2, c2)) in one.iter().zip(&two) {
        assert_eq!(p1.position.to_array().map(f32::to_bits), p2.position.to_array().map(f32::to_bits));
        assert_eq!(p1.heading_deg.to_bits(), p2.heading_deg.to_bits());
        assert_eq!(c1, c2);
    }
    for (i, (p, _)) in one.iter().enumerate() {
        assert_ne!(p.position, winding_like_map(i as u64).start, "agent {i} never moved");
    }
    assert!(one.iter().any(|(_, c)| c.wall), "some agent ends in a wall: {one:?}");
}

#[test]
fn a_second_agent_in_one_environment_is_left_alone() {
    let mut app = test_app();
    let (env, first) = spawn_env(&mut app, 0, room_with_wall(), Action::Forward);
    let start = pose(&app, first);
    let second = app.world_mut().spawn((Agent, InEnv(env), start, Action::Forward, Contacts::default())).id();
    tick(&mut app);
    let moved = [first, second].map(|a| pose(&app, a) != start);
    assert_eq!(moved.iter().filter(|m| **m).count(), 1, "exactly one agent steps: {moved:?}");
}

/// The paper preset's winding map of `seed`, from the world's generator.
fn winding_like_map(seed: u64) -> cavenav_core::CaveMap {
    cavenav_world::Generator::Winding.generate(&cavenav_core::Preset::paper(), seed).expect("a winding map")
}
