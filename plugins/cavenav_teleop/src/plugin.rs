//! The teleop agent in the tick: its action comes from the person, or from the network in
//! autonomous mode; the frames recorded for training are kept in memory.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::system::SystemState;
use cavenav_core::{
    Action, Agent, Camera, DriverAppExt, Environment, Episode, EpisodeStatus, InEnv, Lidar, ObservationFeatures,
    SensorReadback, SimTick, TickSystems,
};
use cavenav_policy::{ImageData, InputBatch, PolicyModel};
use cavenav_recorder::Recording;
use cavenav_world::{EpisodePlan, EpisodesSystems};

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

/// Drives the agents a person drives ([`TeleopDriven`]).
///
/// Resources: [`TeleopCommand`] (default: nobody drives).
///
/// Systems, in [`SimTick`]:
/// - [`decide_teleop`] in [`TickSystems::Decide`]: the `Action` of every teleop agent whose
///   episode runs: the person's direction; else, in autonomous mode, the most probable action
///   of the [`PolicyModel`] from the agent's own camera and LiDAR; else unchanged.
/// - [`collect_training_frames`] in [`TickSystems::Record`]: appends the frame (the features
///   the network reads, the applied action as its label) of agents marked [`Recording`] to the
///   [`TrainingSet`], when there is one.
/// - [`extend_endless_plan`] in [`TickSystems::Reset`], before `cavenav_world::EpisodesSystems`:
///   with an [`EndlessPlan`], the next episode index is always there.
///
/// All three are in [`TeleopSystems`]. Registers the driver [`TELEOP`] (marker
/// [`TeleopDriven`]; a person watches the camera, the network reads both sensors).
pub struct TeleopPlugin;

/// The driver name of a person at the controls.
pub const TELEOP: &str = "teleop";

/// Marks the agents a person drives (driver [`TELEOP`]).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct TeleopDriven;

/// The system set of [`TeleopPlugin`] (its systems sit in the tick's Decide, Record and Reset).
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TeleopSystems;

impl Plugin for TeleopPlugin {
    fn build(&self, app: &mut App) {
        app.init_resource::<TeleopCommand>();
        app.add_driver::<TeleopDriven>(TELEOP, SensorReadback::BOTH);
        app.add_systems(SimTick, decide_teleop.in_set(TeleopSystems).in_set(TickSystems::Decide));
        app.add_systems(SimTick, collect_training_frames.in_set(TeleopSystems).in_set(TickSystems::Record));
        app.add_systems(
            SimTick,
            extend_endless_plan.in_set(TeleopSystems).in_set(TickSystems::Reset).before(EpisodesSystems),
        );
    }
}

/// The agents a person drives, as [`decide_teleop`] reads and writes them.
type TeleopAgents<'w, 's> = Query<
    'w,
    's,
    (&'static InEnv, &'static Camera, &'static Lidar, &'static mut Action),
    (With<Agent>, With<TeleopDriven>),
>;

/// See [`TeleopPlugin`].
pub fn decide_teleop(
    command: Res<TeleopCommand>,
    model: Option<Res<PolicyModel>>,
    mut agents: TeleopAgents,
    episodes: Query<&Episode>,
    mut lidar_scratch: Local<Vec<f32>>,
    mut logged: Local<bool>,
) {
    for (in_env, camera, lidar, mut action) in &mut agents {
        let running = episodes.get(in_env.0).is_ok_and(|e| e.status == EpisodeStatus::Running);
        if !running {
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
type RecordedAgents<'w, 's> = Query<'w, 's, (Entity, &'static InEnv, &'static Action), (With<Agent>, With<Recording>)>;

/// See [`TeleopPlugin`]. Exclusive: the features the network reads are extracted from whole
/// agent entities (`ObservationFeatures`).
pub fn collect_training_frames(
    world: &mut World,
    agents: &mut SystemState<(RecordedAgents, Query<&Episode>)>,
    mut logged: Local<bool>,
) {
    world.try_resource_scope(|world, mut set: Mut<TrainingSet>| {
        let world: &World = world;
        let Ok((agents, episodes)) = agents.get(world) else { return };
        let Some(features) = world.get_resource::<ObservationFeatures>() else { return };
        let indices: Option<Vec<usize>> =
            set.layout().specs().iter().map(|spec| features.index_of(&spec.name)).collect();
        let Some(indices) = indices else {
            log_once(&mut logged, "teleop: the App lacks a feature the network reads; no frame kept for training");
            return;
        };
        let mut values = Vec::with_capacity(indices.len());
        for (agent, in_env, action) in &agents {
            let Some(episode) = episodes.get(in_env.0).ok().filter(|e| e.status == EpisodeStatus::Running) else {
                continue;
            };
            let entity = world.entity(agent);
            values.clear();
            values.extend(indices.iter().filter_map(|&i| features.extract(i, entity).and_then(Result::ok)));
            let kept = if values.len() == indices.len() {
                set.push(agent, (episode.index, u64::from(episode.steps)), &values, *action).map_err(|e| e.to_string())
            } else {
                Err("a feature could not be read".to_string())
            };
            if let Err(e) = kept {
                log_once(&mut logged, &format!("teleop: frame not kept for training: {e}"));
            }
        }
    });
}

fn log_once(logged: &mut bool, message: &str) {
    if !*logged {
        *logged = true;
        tracing::error!("{message}");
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
