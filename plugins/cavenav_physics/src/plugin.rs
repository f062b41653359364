//! The physics systems: `SyncBackend -> StepSimulation -> Writeback`, as in bevy_rapier.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    Action, Agent, CaveMap, Contacts, Environment, Episode, EpisodeStatus, InEnv, Pose, Preset, SimTick, TickSystems,
};
use rayon::prelude::*;

use crate::kinematics::integrate;
use crate::world::{AgentStep, PhysicsWorld};

/// Steps every environment's rapier world once per tick.
///
/// Needs [`cavenav_core::CorePlugin`] (added first: it creates [`SimTick`] and inserts the
/// [`Preset`], whose `agent` settings give the step, turn and body radius). Adds, chained, in
/// [`SimTick`], in [`TickSystems::Physics`]:
/// 1. [`sync_physics_worlds`]: an environment whose [`CaveMap`] changed (a new episode) or that
///    has no [`PhysicsWorld`] yet gets a fresh one, with the agent's body at its current [`Pose`];
/// 2. [`step_physics`]: each agent of a running episode moves by its [`Action`] through its
///    environment's rapier world; environments step in parallel;
/// 3. [`write_back_poses`]: each stepped agent's [`Pose`] and [`Contacts`] are written, each
///    only when its value changed.
pub struct PhysicsPlugin;

impl Plugin for PhysicsPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(
            SimTick,
            (sync_physics_worlds, step_physics, write_back_poses).chain().in_set(TickSystems::Physics),
        );
    }
}

/// Below this many environments to step, [`step_physics`] steps them on the calling thread:
/// a step costs well under a microsecond, and handing work to rayon's pool costs tens of
/// microseconds when its threads sleep between ticks. Above it, rayon tasks hold at least half
/// this many environments each.
pub const PARALLEL_MIN_WORLDS: usize = 32;

/// An environment's map and its physics world, if it has one yet.
type EnvMap = (Entity, Ref<'static, CaveMap>, Option<&'static mut PhysicsWorld>);

/// Builds a [`PhysicsWorld`] for each environment whose [`CaveMap`] changed since this system
/// last ran (including a newly spawned one) or that has none, with the agent's body at the
/// agent's current [`Pose`] (the map's start when the environment has no agent). A new world is
/// inserted with [`Commands`]; an existing one is replaced in place. Worlds build in parallel.
///
/// A map that cannot host a world (no cells, or a bad radius in the preset) is logged once and
/// retried when the map changes.
pub fn sync_physics_worlds(
    mut commands: Commands,
    preset: Res<Preset>,
    mut envs: Query<EnvMap, With<Environment>>,
    agents: Query<(Entity, &InEnv, &Pose), With<Agent>>,
    mut rejected: Local<Vec<Entity>>,
) {
    let mut stale: Vec<Entity> = envs
        .iter()
        .filter(|(env, map, world)| map.is_changed() || (world.is_none() && !rejected.contains(env)))
        .map(|(env, ..)| env)
        .collect();
    if stale.is_empty() {
        return;
    }
    stale.sort_unstable();
    // The start pose of each stale environment: its agent's (the lowest agent entity if several).
    let mut starts: Vec<Option<(Entity, Pose)>> = vec![None; stale.len()];
    for (agent, in_env, pose) in &agents {
        if let Ok(i) = stale.binary_search(&in_env.0)
            && starts[i].is_none_or(|(other, _)| agent < other)
        {
            starts[i] = Some((agent, *pose));
        }
    }
    let radius = preset.agent.radius;
    let jobs: Vec<(Entity, &CaveMap, Pose)> = stale
        .iter()
        .zip(&starts)
        .filter_map(|(env, start)| {
            let (_, map, _) = envs.get(*env).ok()?;
            let map = map.into_inner();
            let pose =
                start.map(|(_, pose)| pose).unwrap_or(Pose { position: map.start, heading_deg: map.start_heading_deg });
            Some((*env, map, pose))
        })
        .collect();
    let built: Vec<_> =
        jobs.par_iter().map(|(env, map, pose)| (*env, PhysicsWorld::build(map, pose, radius))).collect();
    for (env, result) in built {
        rejected.retain(|e| *e != env);
        match result {
            Ok(fresh) => match envs.get_mut(env) {
                Ok((_, _, Some(mut world))) => *world = fresh,
                _ => {
                    commands.entity(env).insert(fresh);
                }
            },
            Err(error) => {
                tracing::warn!(?env, %error, "environment has no physics world");
                rejected.push(env);
            }
        }
    }
}

/// For each agent whose environment's [`Episode`] is [`EpisodeStatus::Running`]: computes the
/// next pose with [`integrate`] from its [`Pose`] and [`Action`] and the preset's agent settings,
/// then steps that environment's rapier world to it. Environments step in parallel (rayon) once
/// there are [`PARALLEL_MIN_WORLDS`] of them; each world is stepped by one thread, so results
/// do not depend on the thread count. The result waits in the world for [`write_back_poses`];
/// an environment that is not running keeps none.
///
/// An environment has one agent; a second agent pointing at the same environment is not stepped
/// (logged), since the world holds one body.
pub fn step_physics(
    preset: Res<Preset>,
    agents: Query<(Entity, &InEnv, &Pose, &Action), With<Agent>>,
    mut envs: Query<(&mut PhysicsWorld, &Episode), With<Environment>>,
) {
    for (mut world, _) in &mut envs {
        world.bypass_change_detection().tick = None;
    }
    for (agent, in_env, pose, action) in &agents {
        let Ok((mut world, episode)) = envs.get_mut(in_env.0) else {
            continue;
        };
        if episode.status != EpisodeStatus::Running {
            continue;
        }
        if let Some(first) = world.tick {
            tracing::warn!(?agent, first = ?first.agent, env = ?in_env.0, "second agent in one environment is not stepped");
            continue;
        }
        let target = integrate(pose, *action, &preset.agent);
        world.tick = Some(AgentStep { agent, target, result: None });
    }
    let mut due: Vec<Mut<PhysicsWorld>> =
        envs.iter_mut().filter_map(|(world, _)| world.tick.is_some().then_some(world)).collect();
    let step_one = |world: &mut Mut<PhysicsWorld>| {
        let world: &mut PhysicsWorld = world;
        let Some(mut tick) = world.tick else { return };
        match world.step(tick.target) {
            Ok(contacts) => tick.result = Some((world.agent_pose(), contacts)),
            Err(error) => tracing::warn!(agent = ?tick.agent, %error, "agent not stepped"),
        }
        world.tick = Some(tick);
    };
    if due.len() < PARALLEL_MIN_WORLDS {
        due.iter_mut().for_each(step_one);
    } else {
        due.par_iter_mut().with_min_len(PARALLEL_MIN_WORLDS / 2).for_each(step_one);
    }
}

/// Writes each stepped agent's [`Pose`] and [`Contacts`] from its environment's rapier world,
/// each only when its value changed, so `Changed<Pose>` and `Changed<Contacts>` stay meaningful.
pub fn write_back_poses(
    envs: Query<&PhysicsWorld, With<Environment>>,
    mut agents: Query<(Entity, &InEnv, &mut Pose, &mut Contacts), With<Agent>>,
) {
    for (agent, in_env, mut pose, mut contacts) in &mut agents {
        let Ok(world) = envs.get(in_env.0) else {
            continue;
        };
        let Some(AgentStep { agent: stepped, result: Some((new_pose, new_contacts)), .. }) = world.tick else {
            continue;
        };
        if stepped != agent {
            continue;
        }
        pose.set_if_neq(new_pose);
        contacts.set_if_neq(new_contacts);
    }
}
