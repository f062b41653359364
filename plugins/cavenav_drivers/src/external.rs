//! The external driver: actions chosen outside the App (a Python learner, a remote controller)
//! and handed in before each tick.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{Action, Agent, DriverAppExt, Episode, EpisodeStatus, InEnv, SensorReadback, SimTick};

use crate::DriverSystems;

/// The driver name of actions from outside.
pub const EXTERNAL: &str = "external";

/// Marks the agents driven from outside (driver [`EXTERNAL`]).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct ExternalDriven;

/// The action the outside world chose for this agent's next tick: set it before the tick,
/// [`apply_external_actions`] takes it (`None` afterwards). An agent without one keeps its last
/// action.
#[derive(Component, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ExternalAction(pub Option<Action>);

/// Adds the external driver: driver [`EXTERNAL`], marker [`ExternalDriven`] (which requires an
/// [`ExternalAction`]); it reads both sensors, since whoever drives from outside sees them.
///
/// Systems, in [`SimTick`], in [`DriverSystems`]:
/// - [`apply_external_actions`]: writes the `ExternalAction` handed in into the agent's
///   `Action`, for every external agent whose episode is running.
pub struct ExternalDriverPlugin;

impl Plugin for ExternalDriverPlugin {
    fn build(&self, app: &mut App) {
        app.add_driver::<ExternalDriven>(EXTERNAL, SensorReadback::BOTH);
        app.register_required_components::<ExternalDriven, ExternalAction>();
        app.add_systems(SimTick, apply_external_actions.in_set(DriverSystems));
    }
}

/// See [`ExternalDriverPlugin`].
#[allow(clippy::type_complexity)]
pub fn apply_external_actions(
    mut agents: Query<(&InEnv, &mut ExternalAction, &mut Action), (With<Agent>, With<ExternalDriven>)>,
    episodes: Query<&Episode>,
) {
    for (in_env, mut next, mut action) in &mut agents {
        if !episodes.get(in_env.0).is_ok_and(|e| e.status == EpisodeStatus::Running) {
            continue;
        }
        if let Some(chosen) = next.0.take()
            && *action != chosen
        {
            *action = chosen;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cavenav_core::{CorePlugin, Environment};

    #[test]
    fn the_handed_in_action_is_applied_once_and_only_while_running() {
        let mut app = App::new();
        app.add_plugins((CorePlugin, crate::DriversPlugin, ExternalDriverPlugin));
        let episode = Episode { status: EpisodeStatus::Running, max_steps: 10, ..Default::default() };
        let env = app.world_mut().spawn((Environment { slot: 0 }, episode)).id();
        let agent = app.world_mut().spawn((Agent, InEnv(env), Action::Forward)).id();
        cavenav_core::set_driver(app.world_mut(), agent, EXTERNAL).unwrap();
        // Tick 1: a left turn handed in becomes the action, and is used up.
        app.world_mut().get_mut::<ExternalAction>(agent).unwrap().0 = Some(Action::Left);
        app.world_mut().run_schedule(SimTick);
        assert_eq!(*app.world().get::<Action>(agent).unwrap(), Action::Left);
        assert_eq!(app.world().get::<ExternalAction>(agent).unwrap().0, None);
        // Tick 2: nothing handed in: the last action stays.
        app.world_mut().run_schedule(SimTick);
        assert_eq!(*app.world().get::<Action>(agent).unwrap(), Action::Left);
        // Tick 3: the episode ended: a right turn handed in waits, the action is left alone.
        app.world_mut().get_mut::<Episode>(env).unwrap().status = EpisodeStatus::Ended;
        app.world_mut().get_mut::<ExternalAction>(agent).unwrap().0 = Some(Action::Right);
        app.world_mut().run_schedule(SimTick);
        assert_eq!(*app.world().get::<Action>(agent).unwrap(), Action::Left);
    }
}
