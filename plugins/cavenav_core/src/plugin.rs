//! The tick: one schedule, one chained set of system sets.

use bevy_app::{App, Plugin};
use bevy_ecs::{
    prelude::*,
    schedule::{ScheduleLabel, SingleThreadedExecutor},
};

use crate::{EpisodeEnded, Preset};

/// The schedule that runs one simulation tick. Headless runners call
/// `world.run_schedule(SimTick)` directly (no wall clock); an interactive app runs it from
/// `FixedUpdate` at the preset's rate.
#[derive(ScheduleLabel, Clone, Debug, PartialEq, Eq, Hash)]
pub struct SimTick;

/// The phases of a tick, chained in this order inside [`SimTick`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TickSystems {
    /// Every sensor writes its reading into its component.
    Sense,
    /// Memories built from this tick's readings (the `cavenav_memory` map of what the agent has
    /// sensed): after every sensor, before anyone reads them.
    Remember,
    /// Teachers label the sensed state before any driver acts (DAgger: the expert's action on
    /// the states a policy visits, in `ExpertLabel`).
    Label,
    /// Exactly one driver per agent writes the agent's `Action`.
    Decide,
    /// Optional exploration noise replaces some decided actions (noisy demonstrations).
    Perturb,
    /// Recorders copy (observation, action) of the agents being recorded.
    Record,
    /// Apply actions, step the physics, write poses and contacts back.
    Physics,
    /// Goal reached, crash or timeout: `EpisodeEnded`.
    Judge,
    /// Environments whose episode ended get their next one.
    Reset,
}

/// Creates the [`SimTick`] schedule, chains [`TickSystems`], registers the shared messages and
/// inserts the [`Preset`] (the paper's, unless one is already present).
///
/// Systems: none of its own besides message upkeep (`EpisodeEnded` is updated at the end of each
/// tick, after `Reset`).
pub struct CorePlugin;

impl Plugin for CorePlugin {
    fn build(&self, app: &mut App) {
        if !app.world().contains_resource::<Preset>() {
            app.insert_resource(Preset::paper());
        }
        let mut schedule = Schedule::new(SimTick);
        // Parallelism lives inside systems (over environments); a single-threaded executor keeps
        // system order fixed and the per-tick overhead small.
        schedule.set_executor(SingleThreadedExecutor::new());
        app.add_schedule(schedule);
        app.configure_sets(
            SimTick,
            (
                TickSystems::Sense,
                TickSystems::Remember,
                TickSystems::Label,
                TickSystems::Decide,
                TickSystems::Perturb,
                TickSystems::Record,
                TickSystems::Physics,
                TickSystems::Judge,
                TickSystems::Reset,
            )
                .chain(),
        );
        app.init_resource::<Messages<EpisodeEnded>>();
        app.add_systems(SimTick, update_episode_messages.after(TickSystems::Reset));
    }
}

/// Rotates the double buffer of [`EpisodeEnded`], so a reader sees each message for two ticks
/// and memory stays bounded however long a headless run goes.
fn update_episode_messages(mut messages: ResMut<Messages<EpisodeEnded>>) {
    messages.update();
}
