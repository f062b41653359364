//! The exploring expert as a labeller: its action on every state, whoever drives (DAgger with
//! the exploring expert as the teacher).

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{Agent, Camera, Episode, ExpertLabel, InEnv, Lidar, Preset, SensorReadback, SimTick, TickSystems};
use cavenav_drivers::OracleConfig;
use rayon::prelude::*;

use crate::explorer::running;
use crate::{explorer_action, Explorer, MapMemory, MemoryPlugin};

/// The exploring expert's own state while it labels (its plan and target), apart from the
/// [`Explorer`] of an agent it drives: a policy drives, the explorer only says what it would do.
///
/// It reads both sensors of its agent, which it declares ([`SensorReadback::BOTH`], required
/// with it).
#[derive(Component, Clone, Debug, Default)]
#[require(SensorReadback = SensorReadback::BOTH)]
pub struct ExplorerTeacher(pub Explorer);

/// Gives every agent an [`ExpertLabel`] and keeps it up to date with the exploring expert's
/// action in the agent's state, from the agent's own memory: with a recorder whose dataset has
/// expert labels, a policy's rollouts become DAgger data for a network that imitates the
/// exploring expert. Adds the [`MemoryPlugin`] if it is not there yet.
///
/// Systems, in [`SimTick`], in [`ExplorerLabelSystems`] (inside [`TickSystems::Label`]: after
/// the memory took this tick's readings, before any driver): [`label_explorer`].
pub struct ExplorerLabelsPlugin;

/// The system set of [`ExplorerLabelsPlugin`], inside [`TickSystems::Label`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct ExplorerLabelSystems;

impl Plugin for ExplorerLabelsPlugin {
    fn build(&self, app: &mut App) {
        if !app.is_plugin_added::<MemoryPlugin>() {
            app.add_plugins(MemoryPlugin);
        }
        app.init_resource::<OracleConfig>();
        app.register_required_components::<Agent, ExpertLabel>();
        app.register_required_components::<Agent, ExplorerTeacher>();
        app.configure_sets(SimTick, ExplorerLabelSystems.in_set(TickSystems::Label));
        app.add_systems(SimTick, label_explorer.in_set(ExplorerLabelSystems));
    }
}

/// Writes the exploring expert's action into the [`ExpertLabel`] of every agent in a running
/// episode (in parallel; each from its own memory and readings).
#[allow(clippy::type_complexity)]
pub fn label_explorer(
    preset: Res<Preset>,
    config: Res<OracleConfig>,
    episodes: Query<&Episode>,
    mut agents: Query<(&InEnv, &MapMemory, &Lidar, &Camera, &mut ExplorerTeacher, &mut ExpertLabel), With<Agent>>,
) {
    let (preset, config) = (&*preset, &*config);
    let mut jobs: Vec<_> = agents
        .iter_mut()
        .filter_map(|(in_env, memory, lidar, camera, teacher, label)| {
            Some((running(&episodes, in_env)?, memory, lidar, camera, teacher, label))
        })
        .collect();
    jobs.par_iter_mut().for_each(|(episode, memory, lidar, camera, teacher, label)| {
        let state = &mut teacher.as_mut().0;
        state.start_episode(episode);
        let next = ExpertLabel(explorer_action(memory, state, lidar, camera, preset, config, episode.steps));
        if **label != next {
            **label = next;
        }
    });
}
