//! Starting an episode outside the plan (`start_episode`) sets an environment up exactly as the
//! plan's `start_next_episodes` does.

use bevy_app::App;
use bevy_ecs::prelude::*;
use cavenav_core::{Agent, CaveMap, CorePlugin, DriverAppExt, Episode, Goal, InEnv, Pose, Preset, SensorReadback};
use cavenav_world::{
    spawn_environments, start_episode, start_next_episodes, EpisodePlan, EpisodesPlugin, Generator, MapSource, Suite,
};

#[derive(Component, Default)]
struct Parked;

fn app() -> (App, Vec<Entity>) {
    let mut app = App::new();
    app.insert_resource(Preset::paper());
    app.add_plugins((CorePlugin, EpisodesPlugin));
    app.add_driver::<Parked>("parked", SensorReadback::NONE);
    let envs = spawn_environments(app.world_mut(), 3, "parked").unwrap();
    (app, envs)
}

/// Each environment's episode, map, agent pose and goal.
fn snapshot(app: &mut App, envs: &[Entity]) -> Vec<(Episode, CaveMap, Pose, Goal)> {
    let world = app.world_mut();
    let mut agents = world.query_filtered::<(&InEnv, &Pose), With<Agent>>();
    let poses: Vec<(Entity, Pose)> = agents.iter(world).map(|(e, p)| (e.0, *p)).collect();
    let mut goals = world.query::<(&InEnv, &Goal)>();
    let cells: Vec<(Entity, Goal)> = goals.iter(world).map(|(e, g)| (e.0, *g)).collect();
    envs.iter()
        .map(|env| {
            let pose = poses.iter().find(|(e, _)| e == env).unwrap().1;
            let goal = cells.iter().find(|(e, _)| e == env).unwrap().1;
            (world.get::<Episode>(*env).unwrap().clone(), world.get::<CaveMap>(*env).unwrap().clone(), pose, goal)
        })
        .collect()
}

#[test]
fn an_episode_started_by_hand_is_the_plans_episode() {
    let suite = Suite {
        name: "random".into(),
        seed_name: None,
        source: MapSource::Generated(Generator::Winding),
        max_steps: 50,
    };
    // By the plan: episodes 4, 5, 6 handed out in slot order.
    let (mut planned, envs) = app();
    planned.insert_resource(EpisodePlan::new(suite.clone(), 9, vec![4, 5, 6]));
    planned.world_mut().run_system_cached(start_next_episodes).unwrap();
    // By hand, in another order.
    let (mut by_hand, hand_envs) = app();
    for (slot, index) in [(2, 6), (0, 4), (1, 5)] {
        let setup = suite.setup(&Preset::paper(), 9, index).unwrap();
        assert!(start_episode(by_hand.world_mut(), hand_envs[slot], setup));
    }
    assert_eq!(snapshot(&mut planned, &envs), snapshot(&mut by_hand, &hand_envs));
    // An entity that is no environment is refused.
    let setup = suite.setup(&Preset::paper(), 9, 0).unwrap();
    let stray = by_hand.world_mut().spawn_empty().id();
    assert!(!start_episode(by_hand.world_mut(), stray, setup));
}
