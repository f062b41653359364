#![doc = include_str!("../README.md")]

mod expert;
mod external;
mod geometry;
mod guard;
mod label;
mod noise;
mod oracle;
mod plan;

#[cfg(test)]
mod test_maps;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{DriverAppExt, SensorReadback, SimTick, TickSystems};

pub use expert::{
    contact_guard, contact_test, decide_expert, expert_action, free_length, perceive, ExpertDriven, GoalSighting,
    Perception,
};
pub use external::{apply_external_actions, ExternalAction, ExternalDriven, ExternalDriverPlugin, EXTERNAL};
pub use geometry::{disk_is_clear, swept_disk_is_clear, wall_distance};
pub use guard::{guard_contacts, ContactGuard, ContactGuardPlugin, GuardSystems};
pub use label::{label_expert, ExpertLabelsPlugin, LabelSystems};
pub use noise::{perturb_actions, DemoNoise, DemoNoisePlugin, NoiseSystems};
pub use oracle::{decide_oracle, oracle_action, OracleConfig, OracleDriven, OraclePlan};
pub use plan::{path_length, plan_path, PlanError, PlanSettings, MAX_LATTICE_NODES};

/// The driver name of the scripted expert.
pub const EXPERT: &str = "expert";
/// The driver name of the oracle.
pub const ORACLE: &str = "oracle";

/// The system set of [`DriversPlugin`], inside [`TickSystems::Decide`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct DriverSystems;

/// Adds the scripted drivers: the expert (driver [`EXPERT`], marker [`ExpertDriven`]; it reads
/// both sensors) and the oracle (driver [`ORACLE`], marker [`OracleDriven`]; it reads neither,
/// planning on the map).
///
/// Resources: [`OracleConfig`] (its default, unless one is already present).
///
/// Systems, in [`SimTick`], in [`DriverSystems`]:
/// - [`decide_expert`]: writes the `Action` of every expert agent whose episode is running,
///   from its own LiDAR and camera only.
/// - [`decide_oracle`]: writes the `Action` of every oracle agent whose episode is running,
///   planning one [`OraclePlan`] per episode.
pub struct DriversPlugin;

impl Plugin for DriversPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<OracleConfig>();
        app.add_driver::<ExpertDriven>(EXPERT, SensorReadback::BOTH);
        app.add_driver::<OracleDriven>(ORACLE, SensorReadback::NONE);
        app.configure_sets(SimTick, DriverSystems.in_set(TickSystems::Decide));
        app.add_systems(SimTick, (decide_oracle, decide_expert).in_set(DriverSystems));
    }
}

/// The usual imports for using the drivers.
pub mod prelude {
    pub use crate::{
        oracle_action, plan_path, ContactGuardPlugin, DriversPlugin, ExpertLabelsPlugin, OracleConfig, OraclePlan,
        PlanError,
    };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::test_maps;
    use cavenav_core::{Action, Agent, CorePlugin, Environment, Episode, EpisodeStatus, InEnv, Pose, Preset};

    /// Applies the action to the pose like the physics plugin would (kinematics only).
    fn move_agents(preset: Res<Preset>, mut agents: Query<(&Action, &mut Pose)>) {
        let a = &preset.agent;
        for (action, mut pose) in &mut agents {
            match action {
                Action::Forward => {
                    let step = pose.forward() * a.forward_step;
                    pose.position += step;
                }
                Action::Left => pose.heading_deg -= a.turn_step_deg,
                Action::Right => pose.heading_deg += a.turn_step_deg,
            }
        }
    }

    fn test_app() -> App {
        let mut app = App::new();
        app.add_plugins((CorePlugin, DriversPlugin));
        app.add_systems(SimTick, move_agents.in_set(TickSystems::Physics));
        app
    }

    fn spawn_env(app: &mut App, slot: u32, map: cavenav_core::CaveMap, driver: &str) -> (Entity, Entity) {
        let pose = Pose { position: map.start, heading_deg: map.start_heading_deg };
        let episode =
            Episode { index: 0, seed: 7, max_steps: 2000, status: EpisodeStatus::Running, ..Default::default() };
        let env = app.world_mut().spawn((Environment { slot }, map, episode)).id();
        let agent = app.world_mut().spawn((Agent, InEnv(env), pose, Action::Forward)).id();
        if driver != "none" {
            cavenav_core::set_driver(app.world_mut(), agent, driver).unwrap();
        }
        (env, agent)
    }

    fn tick(app: &mut App) {
        app.world_mut().run_schedule(SimTick);
    }

    #[test]
    fn oracle_agents_follow_the_pure_controller() {
        let mut app = test_app();
        let map = test_maps::l_bend();
        let (_, agent) = spawn_env(&mut app, 0, map.clone(), ORACLE);
        let settings = Preset::paper().agent;
        let mut shadow = OraclePlan::plan(&map, map.start, &settings, &OracleConfig::default());
        let mut pose = Pose { position: map.start, heading_deg: map.start_heading_deg };
        for t in 0..300 {
            // Tick t: the system decides from the pose, the test's physics moves the agent.
            let expected = oracle_action(&mut shadow, &pose, &settings);
            tick(&mut app);
            let world = app.world();
            assert_eq!(*world.get::<Action>(agent).unwrap(), expected, "tick {t}");
            pose = *world.get::<Pose>(agent).unwrap();
        }
        let plan = app.world().get::<OraclePlan>(agent).expect("the plan lives on the agent");
        assert_eq!(plan.waypoints, shadow.waypoints);
        assert_eq!((plan.episode, plan.seed), (0, 7));
    }

    #[test]
    fn other_drivers_and_idle_envs_are_left_alone() {
        let mut app = test_app();
        let (_, teleop) = spawn_env(&mut app, 0, test_maps::corridor(), "none");
        let (idle_env, idle) = spawn_env(&mut app, 1, test_maps::corridor(), ORACLE);
        app.world_mut().get_mut::<Episode>(idle_env).unwrap().status = EpisodeStatus::Ended;
        app.world_mut().get_mut::<Action>(idle).unwrap().clone_from(&Action::Left);
        tick(&mut app);
        // The oracle would turn right first (heading -90, goal to the +x side); neither moved.
        assert_eq!(*app.world().get::<Action>(teleop).unwrap(), Action::Forward);
        assert_eq!(*app.world().get::<Action>(idle).unwrap(), Action::Left);
        assert!(app.world().get::<OraclePlan>(idle).is_none());
    }

    #[test]
    fn a_new_episode_or_map_replans() {
        let mut app = test_app();
        let (env, agent) = spawn_env(&mut app, 0, test_maps::corridor(), ORACLE);
        tick(&mut app);
        let first = app.world().get::<OraclePlan>(agent).unwrap().clone();
        assert_eq!(first.failure, None);
        // A new episode on another map, the agent moved to that map's start.
        let map = test_maps::l_bend();
        app.world_mut().get_mut::<Pose>(agent).unwrap().position = map.start;
        app.world_mut().entity_mut(env).insert(map.clone());
        {
            let mut episode = app.world_mut().get_mut::<Episode>(env).unwrap();
            episode.index = 1;
            episode.seed = 99;
        }
        tick(&mut app);
        let second = app.world().get::<OraclePlan>(agent).unwrap().clone();
        assert_eq!((second.episode, second.seed), (1, 99));
        assert_eq!(second.waypoints[0], map.start);
        assert_ne!(second.waypoints, first.waypoints);
        // Same episode, map edited (the corridor sealed): replanned, and it fails cleanly.
        {
            let mut map = app.world_mut().get_mut::<cavenav_core::CaveMap>(env).unwrap();
            for x in 1..6 {
                map.set(x, 12, cavenav_core::Cell::Wall);
            }
        }
        tick(&mut app);
        let third = app.world().get::<OraclePlan>(agent).unwrap();
        assert!(matches!(third.failure, Some(PlanError::Unreachable { .. })), "{third:?}");
        assert_eq!(*app.world().get::<Action>(agent).unwrap(), Action::Left);
    }

    #[test]
    fn results_do_not_depend_on_thread_count() {
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
            pool.install(|| {
                let mut app = test_app();
                let agents: Vec<Entity> =
                    (0..12).map(|s| spawn_env(&mut app, s as u32, test_maps::winding(s), ORACLE).1).collect();
                let mut trace = Vec::new();
                for _ in 0..200 {
                    tick(&mut app);
                    for &a in &agents {
                        let pose = app.world().get::<Pose>(a).unwrap();
                        trace.push((pose.position.x.to_bits(), pose.position.y.to_bits(), pose.heading_deg.to_bits()));
                    }
                }
                trace
            })
        };
        assert_eq!(run(1), run(4));
    }
}
