//! Episode plans: which episodes run, on which maps, and starting each one in an environment.

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use cavenav_core::{
    derive_seed, set_driver, Action, Agent, Camera, CaveMap, Cell, Contacts, Environment, Episode, EpisodeStatus, Goal,
    InEnv, Lidar, Pose, Preset, SeedStream, SimTick, TickSystems, UnknownDriver,
};
use glam::UVec2;
use rayon::prelude::*;

use crate::{place_goal, start_near_goal, Generator, WorldError};

/// Where the maps of a suite's episodes come from.
#[derive(Clone, Debug)]
pub enum MapSource {
    /// The same map every episode (its start kept); its goal if it has one, else a goal drawn
    /// per episode.
    Fixed(CaveMap),
    /// Several maps in turn: episode `i` runs on map `i % n` (its start kept); its goal if it
    /// has one, else a goal drawn per episode. With no map, every episode fails to start.
    Cycle(Vec<CaveMap>),
    /// A fresh map per episode from a generator.
    Generated(Generator),
    /// A fresh map per episode from a generator, with the start moved a short drive from the
    /// goal, facing a random way (see [`crate::start_near_goal`]): episodes that end in an
    /// approach, for demonstrations.
    Approach(Generator),
}

/// A named family of episodes: the map source and the step limit.
#[derive(Clone, Debug)]
pub struct Suite {
    /// Name used in reports and, unless `seed_name` says otherwise, seeds (`test1`, `random`,
    /// `caves`, ...).
    pub name: String,
    /// The name the episode seeds derive from when it is not `name`: a map file's episodes
    /// derive from its contents (`map:<hash>`), wherever the file is and however its path is
    /// spelled.
    pub seed_name: Option<String>,
    /// Where maps come from.
    pub source: MapSource,
    /// Step limit of each episode.
    pub max_steps: u32,
}

/// Everything an episode starts from, derived from the suite, the master seed and its index.
#[derive(Clone, Debug)]
pub struct EpisodeSetup {
    /// Index in the plan.
    pub index: u64,
    /// The episode seed.
    pub seed: u64,
    /// The map, with its goal cell set.
    pub map: CaveMap,
    /// The goal cell.
    pub goal: UVec2,
    /// Step limit.
    pub max_steps: u32,
}

/// FNV-1a (64 bits): a stable hash of a suite name, so each suite gets its own seed stream, or
/// of a map's contents.
pub fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
}

impl Suite {
    /// The seed of episode `index` of this suite under `master_seed`.
    pub fn episode_seed(&self, master_seed: u64, index: u64) -> u64 {
        let name = self.seed_name.as_deref().unwrap_or(&self.name);
        derive_seed(master_seed ^ name_hash(name), SeedStream::Episode, index)
    }

    /// Builds episode `index`: its seed, map and goal. Pure: the same inputs give the same setup.
    pub fn setup(&self, preset: &Preset, master_seed: u64, index: u64) -> Result<EpisodeSetup, WorldError> {
        let seed = self.episode_seed(master_seed, index);
        let mut map = match &self.source {
            MapSource::Fixed(map) => map.clone(),
            MapSource::Cycle(maps) => match maps.get((index % maps.len().max(1) as u64) as usize) {
                Some(map) => map.clone(),
                None => {
                    let why = "the suite holds no map".into();
                    return Err(WorldError::GenerationFailed { generator: "cycle", seed, attempts: 0, why });
                }
            },
            MapSource::Generated(generator) | MapSource::Approach(generator) => generator.generate(preset, seed)?,
        };
        let goal = match (&self.source, map.goal()) {
            (MapSource::Fixed(_) | MapSource::Cycle(_), Some(goal)) => goal,
            _ => place_goal(&mut map, seed, preset.agent.radius)?,
        };
        if matches!(self.source, MapSource::Approach(_)) {
            start_near_goal(&mut map, seed, goal, preset.agent.radius)?;
        }
        Ok(EpisodeSetup { index, seed, map, goal, max_steps: self.max_steps })
    }
}

/// The episodes an App runs, handed out to environments as they become free.
#[derive(Resource, Clone, Debug)]
pub struct EpisodePlan {
    /// The suite.
    pub suite: Suite,
    /// Master seed of the run.
    pub master_seed: u64,
    /// Episode indices to run, in order.
    pub indices: Vec<u64>,
    /// How many have been handed out.
    pub next: usize,
    /// Episodes that could not start (their map or goal could not be made): index, seed and
    /// why. A runner stops at the first one instead of waiting for an episode that never ends.
    pub failed: Vec<(u64, u64, String)>,
}

impl EpisodePlan {
    /// A plan running `indices` of `suite`.
    pub fn new(suite: Suite, master_seed: u64, indices: Vec<u64>) -> Self {
        Self { suite, master_seed, indices, next: 0, failed: Vec::new() }
    }

    /// True when every episode has been handed out.
    pub fn exhausted(&self) -> bool {
        self.next >= self.indices.len()
    }
}

/// The system set of [`EpisodesPlugin`], in [`TickSystems::Reset`]: order a system
/// `.before(EpisodesSystems)` to see ended episodes before their environments start the next.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct EpisodesSystems;

/// Starts episodes from the [`EpisodePlan`] in free environments.
///
/// Systems, in [`SimTick`], in [`EpisodesSystems`] (inside [`TickSystems::Reset`]):
/// - [`start_next_episodes`]: every environment whose episode ended (or that has none) takes
///   the next episode of the plan, or goes idle when the plan is exhausted.
pub struct EpisodesPlugin;

impl Plugin for EpisodesPlugin {
    fn build(&self, app: &mut App) {
        app.configure_sets(SimTick, EpisodesSystems.in_set(TickSystems::Reset));
        app.add_systems(SimTick, start_next_episodes.in_set(EpisodesSystems));
    }
}

/// Spawns `n` idle environments (environment, agent and goal entities) whose agents the driver
/// registered as `driver` drives (see `cavenav_core::DriverAppExt`), and returns the
/// environment entities in slot order. Run [`start_next_episodes`] (or a tick) to give them
/// episodes. A driver that no plugin registered is an error, and nothing is spawned.
pub fn spawn_environments(world: &mut World, n: u32, driver: &str) -> Result<Vec<Entity>, UnknownDriver> {
    if world.get_resource::<cavenav_core::Drivers>().and_then(|d| d.get(driver)).is_none() {
        let known = world.get_resource::<cavenav_core::Drivers>().map(|d| d.names()).unwrap_or_default();
        return Err(UnknownDriver { name: driver.to_string(), known });
    }
    let preset = world.get_resource::<Preset>().cloned().unwrap_or_else(Preset::paper);
    let placeholder = CaveMap::filled(preset.world.width, preset.world.height, Cell::Wall);
    let mut envs = Vec::with_capacity(n as usize);
    for slot in 0..n {
        let env = world.spawn((Environment { slot }, placeholder.clone(), Episode::default())).id();
        let agent = world
            .spawn((
                Agent,
                InEnv(env),
                Pose::default(),
                Action::default(),
                Lidar::default(),
                Camera::default(),
                Contacts::default(),
            ))
            .id();
        set_driver(world, agent, driver)?;
        world.spawn((Goal { cell: UVec2::ZERO }, InEnv(env)));
        envs.push(env);
    }
    Ok(envs)
}

/// See [`EpisodesPlugin`].
#[allow(clippy::type_complexity)]
pub fn start_next_episodes(
    preset: Res<Preset>,
    plan: Option<ResMut<EpisodePlan>>,
    mut envs: Query<(Entity, &Environment, &mut Episode, &mut CaveMap)>,
    mut agents: Query<(&InEnv, &mut Pose, &mut Action, &mut Contacts), With<Agent>>,
    mut goals: Query<(&InEnv, &mut Goal)>,
) {
    let Some(mut plan) = plan else { return };
    let mut free: Vec<(u32, Entity)> = envs
        .iter()
        .filter(|(_, _, e, _)| e.status != EpisodeStatus::Running)
        .map(|(entity, env, _, _)| (env.slot, entity))
        .collect();
    if free.is_empty() {
        return;
    }
    free.sort_unstable();
    // Hand out indices in slot order, then build the maps in parallel (pure per episode).
    let mut jobs = Vec::new();
    for (_, entity) in free {
        if plan.exhausted() {
            if let Ok((_, _, mut episode, _)) = envs.get_mut(entity) {
                episode.status = EpisodeStatus::Idle;
            }
            continue;
        }
        jobs.push((entity, plan.indices[plan.next]));
        plan.next += 1;
    }
    let setups: Vec<(Entity, u64, Result<EpisodeSetup, WorldError>)> = jobs
        .into_par_iter()
        .map(|(entity, index)| (entity, index, plan.suite.setup(&preset, plan.master_seed, index)))
        .collect();
    let mut started = std::collections::HashMap::with_capacity(setups.len());
    for (entity, index, setup) in setups {
        let Ok((_, _, mut episode, mut map)) = envs.get_mut(entity) else { continue };
        let setup = match setup {
            Ok(setup) => setup,
            Err(err) => {
                // A generator that cannot make this episode's map (settings that leave no
                // room): the plan records it, and the runner stops with its reason.
                let seed = plan.suite.episode_seed(plan.master_seed, index);
                plan.failed.push((index, seed, err.to_string()));
                episode.status = EpisodeStatus::Idle;
                continue;
            }
        };
        let start = begin_episode(setup, &mut episode, &mut map);
        started.insert(entity, start);
    }
    for (in_env, mut pose, mut action, mut contacts) in &mut agents {
        if let Some((start, _)) = started.get(&in_env.0) {
            *pose = *start;
            *action = Action::default();
            *contacts = Contacts::default();
        }
    }
    for (in_env, mut goal) in &mut goals {
        if let Some((_, cell)) = started.get(&in_env.0) {
            goal.cell = *cell;
        }
    }
}

/// Starts `setup` in an environment: its [`Episode`] running from step 0 and its map in place.
/// Returns the agent's start pose and the goal cell, which the caller gives the environment's
/// agents (with a default `Action` and no `Contacts`) and goal, as [`start_next_episodes`] does.
pub fn begin_episode(setup: EpisodeSetup, episode: &mut Episode, map: &mut CaveMap) -> (Pose, UVec2) {
    *episode = Episode {
        index: setup.index,
        seed: setup.seed,
        steps: 0,
        max_steps: setup.max_steps,
        distance: 0.0,
        status: EpisodeStatus::Running,
        recent_actions: Vec::new(),
    };
    let start = Pose { position: setup.map.start, heading_deg: setup.map.start_heading_deg };
    *map = setup.map;
    (start, setup.goal)
}

/// Starts `setup` in environment `env` of `world` now, outside the tick and the plan (for a
/// runner that chooses each environment's episodes itself, such as a Gymnasium binding): the
/// environment's episode and map, and its agents and goal, exactly as [`start_next_episodes`]
/// sets them. Returns false when `env` is not an environment.
pub fn start_episode(world: &mut World, env: Entity, setup: EpisodeSetup) -> bool {
    let Ok(mut entity) = world.get_entity_mut(env) else { return false };
    let (start, cell) = match entity.get_components_mut::<(&mut Episode, &mut CaveMap)>() {
        Ok((mut episode, mut map)) => begin_episode(setup, &mut episode, &mut map),
        Err(_) => return false,
    };
    let mut agents = world.query_filtered::<(&InEnv, &mut Pose, &mut Action, &mut Contacts), With<Agent>>();
    for (in_env, mut pose, mut action, mut contacts) in agents.iter_mut(world) {
        if in_env.0 == env {
            *pose = start;
            *action = Action::default();
            *contacts = Contacts::default();
        }
    }
    let mut goals = world.query::<(&InEnv, &mut Goal)>();
    for (in_env, mut goal) in goals.iter_mut(world) {
        if in_env.0 == env {
            goal.cell = cell;
        }
    }
    true
}
