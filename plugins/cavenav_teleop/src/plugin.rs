//! The teleop agent in the tick: its action comes from the person, or from the network in
//! autonomous mode; the frames recorded for training are kept in memory.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    Action, Agent, Camera, Driver, Environment, Episode, EpisodeStatus, InEnv, Lidar, SimTick, TickSystems,
};
use cavenav_policy::{ImageData, InputBatch, PolicyModel};
use cavenav_recorder::Recording;
use cavenav_world::{start_next_episodes, EpisodePlan};

use crate::TrainingSet;

/// What the teleop agents do this tick (the session writes it before each tick).
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TeleopCommand {
    /// The direction the person holds, if any: it wins, in either mode.
    pub person: Option<Action>,
    /// Autonomous mode: without a person's input, the network drives.
    pub autonomous: bool,
}

/// Marks a plan that never runs out: a new episode index is appended whenever it is exhausted.
#[derive(Resource, Clone, Copy, Debug, Default)]
pub struct EndlessPlan;

/// Drives the agents whose [`Driver`] is [`Driver::Teleop`].
///
/// Resources: [`TeleopCommand`] (default: nobody drives).
///
/// Systems, in [`SimTick`]:
/// - [`decide_teleop`] in [`TickSystems::Decide`]: the `Action` of every teleop agent whose
///   episode runs: the person's direction; else, in autonomous mode, the most probable action
///   of the [`PolicyModel`] from the agent's own camera and LiDAR; else unchanged.
/// - [`collect_training_frames`] in [`TickSystems::Record`]: appends (camera, LiDAR, applied
///   action) of agents marked [`Recording`] to the [`TrainingSet`], when there is one.
/// - [`extend_endless_plan`] in [`TickSystems::Reset`], before `start_next_episodes`: with an
///   [`EndlessPlan`], the next episode index is always there.
pub struct TeleopPlugin;

impl Plugin for TeleopPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<TeleopCommand>();
        app.add_systems(SimTick, decide_teleop.in_set(TickSystems::Decide));
        app.add_systems(SimTick, collect_training_frames.in_set(TickSystems::Record));
        app.add_systems(SimTick, extend_endless_plan.in_set(TickSystems::Reset).before(start_next_episodes));
    }
}

/// See [`TeleopPlugin`].
pub fn decide_teleop(
    command: Res<TeleopCommand>,
    model: Option<Res<PolicyModel>>,
    mut agents: Query<(&InEnv, &Driver, &Camera, &Lidar, &mut Action), With<Agent>>,
    episodes: Query<&Episode>,
    mut lidar_scratch: Local<Vec<f32>>,
    mut logged: Local<bool>,
) {
    for (in_env, driver, camera, lidar, mut action) in &mut agents {
        let running = episodes.get(in_env.0).is_ok_and(|e| e.status == EpisodeStatus::Running);
        if *driver != Driver::Teleop || !running {
            continue;
        }
        let next = match (command.person, command.autonomous, &model) {
            (Some(person), _, _) => person,
            (None, true, Some(model)) => {
                let divisor = model.net().normalization().lidar_divisor;
                lidar_scratch.clear();
                lidar_scratch.extend(lidar.ranges.iter().map(|r| r / divisor));
                let batch = InputBatch { images: ImageData::U8(&camera.pixels), lidar: &lidar_scratch };
                match model.top_actions(&batch) {
                    Ok(top) if top.len() == 1 => top[0],
                    Ok(_) | Err(_) => {
                        if !*logged {
                            *logged = true;
                            tracing::error!("teleop: the network cannot read this agent's sensors; it does not drive");
                        }
                        continue;
                    }
                }
            }
            _ => continue,
        };
        if *action != next {
            *action = next;
        }
    }
}

/// The recorded agents whose frames [`collect_training_frames`] keeps.
type RecordedAgents<'w, 's> =
    Query<'w, 's, (&'static InEnv, &'static Camera, &'static Lidar, &'static Action), (With<Agent>, With<Recording>)>;

/// See [`TeleopPlugin`].
pub fn collect_training_frames(
    set: Option<ResMut<TrainingSet>>,
    agents: RecordedAgents,
    episodes: Query<&Episode>,
    mut logged: Local<bool>,
) {
    let Some(mut set) = set else { return };
    for (in_env, camera, lidar, action) in &agents {
        if !episodes.get(in_env.0).is_ok_and(|e| e.status == EpisodeStatus::Running) {
            continue;
        }
        if let Err(e) = set.push(&camera.pixels, &lidar.ranges, *action)
            && !*logged
        {
            *logged = true;
            tracing::error!("teleop: frame not kept for training: {e}");
        }
    }
}

/// See [`TeleopPlugin`].
pub fn extend_endless_plan(
    endless: Option<Res<EndlessPlan>>,
    plan: Option<ResMut<EpisodePlan>>,
    envs: Query<&Episode, With<Environment>>,
) {
    let waiting = envs.iter().filter(|e| e.status != EpisodeStatus::Running).count();
    let (Some(_), Some(mut plan)) = (endless, plan) else { return };
    while plan.indices.len().saturating_sub(plan.next) < waiting {
        let next = plan.indices.last().map_or(0, |i| i + 1);
        plan.indices.push(next);
    }
}
