//! The recorder in the tick: buffers each recorded agent's frames during its episode and hands
//! each episode to the writer thread as soon as it ends, numbered by its place in the plan.

use std::collections::BTreeMap;
use std::sync::atomic::Ordering;
use std::sync::{Mutex, PoisonError};

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::system::SystemState;
use cavenav_core::{
    Action, Agent, Driver, Environment, Episode, EpisodeEnded, EpisodeStatus, ExpertLabel, FeatureValue, InEnv,
    ObservationFeatures, SimTick, TickSystems,
};
use cavenav_world::{EpisodePlan, EpisodesSystems};

use crate::sink::Sink;
use crate::{DatasetError, DatasetInfo, DatasetWriter, EpisodeFrames, EpisodeMeta};

/// Marks an agent whose frames are recorded (unless the plugin records every agent).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct Recording;

/// Records demonstrations into a dataset.
///
/// Resources: [`Recorder`] (owns the dataset writer, on a thread of its own), and
/// [`ObservationFeatures`] (the built-in ones, if absent).
///
/// Systems, in [`SimTick`], in [`RecorderSystems`]:
/// - [`record_observations`] in [`RecorderSystems::Record`] (inside [`TickSystems::Record`]): for every agent with [`Recording`]
///   (or every agent, see [`RecorderPlugin::recording_all_agents`]) whose episode is running,
///   appends the frame: each observation feature (what the driver decided from), the applied
///   [`Action`], the [`ExpertLabel`] if the dataset has expert labels, and the tick.
/// - [`hand_over_ended_episodes`] in [`RecorderSystems::HandOver`] (inside
///   [`TickSystems::Reset`], before `cavenav_world::EpisodesSystems` starts the next episodes):
///   takes the frames of the episodes that ended this tick ([`EpisodeEnded`]) and writes them
///   at once, each as episode `first + n` of the dataset, where `first` is the
///   writer's [`DatasetWriter::next_index`] and `n` the episode's place among the recorded
///   episodes in the order they started (the plan's order, whatever the number of
///   environments).
///
/// **What a crash loses.** The tick that ends an episode does not go on before the writer
/// thread has staged it (chunk renamed into place, index line appended: the bytes are the
/// operating system's, [`DatasetWriter::stage_episode_at`]), and the thread syncs staged
/// episodes to disk as soon as no other waits. So a `kill -9` loses only the episodes still
/// running, never one that ended; a power loss may also lose the few not yet synced. It never
/// loses an episode because an
/// earlier one is still running. The index then lists the episodes in the order they ended,
/// with the numbers of the lost ones missing; readers accept that, and the next writer goes on
/// after the highest number. [`Recorder::finish`] rewrites the index in episode order, so a
/// recording that finishes gives the same bytes whatever the number of environments. An
/// episode the recorder drops (a frame could not be recorded) leaves its number unused too.
pub struct RecorderPlugin {
    recorder: Mutex<Option<Recorder>>,
}

/// The system sets of [`RecorderPlugin`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum RecorderSystems {
    /// Frames are copied, in [`TickSystems::Record`].
    Record,
    /// Ended episodes go to the writer, in [`TickSystems::Reset`] before the next ones start.
    HandOver,
}

impl RecorderPlugin {
    /// A plugin recording into `writer`'s dataset, agents marked [`Recording`] only.
    /// Starts the writer thread.
    pub fn new(writer: DatasetWriter) -> Result<Self, DatasetError> {
        Ok(Self { recorder: Mutex::new(Some(Recorder::new(writer)?)) })
    }

    /// Records every agent, marked or not (data collection).
    pub fn recording_all_agents(self) -> Self {
        let mut recorder = self.recorder.into_inner().unwrap_or_else(PoisonError::into_inner);
        if let Some(recorder) = &mut recorder {
            recorder.all_agents = true;
        }
        Self { recorder: Mutex::new(recorder) }
    }
}

impl Plugin for RecorderPlugin {
    fn build(&self, app: &mut App) {
        ObservationFeatures::init(app.world_mut());
        match self.recorder.lock().unwrap_or_else(PoisonError::into_inner).take() {
            Some(recorder) => {
                app.insert_resource(recorder);
            }
            None => tracing::error!("RecorderPlugin was built twice; the second build records nothing"),
        }
        app.configure_sets(SimTick, RecorderSystems::Record.in_set(TickSystems::Record));
        app.configure_sets(SimTick, RecorderSystems::HandOver.in_set(TickSystems::Reset).before(EpisodesSystems));
        app.add_systems(SimTick, record_observations.in_set(RecorderSystems::Record));
        app.add_systems(SimTick, hand_over_ended_episodes.in_set(RecorderSystems::HandOver));
    }
}

/// Counts of what the recorder has done.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RecorderSummary {
    /// Episodes written to disk (chunk and index line).
    pub episodes_written: u64,
    /// Frames in those episodes.
    pub frames_written: u64,
    /// Episodes not recorded because a frame could not be read (a missing sensor reading, a
    /// missing `ExpertLabel`, ...); each is logged with its reason.
    pub episodes_dropped: u64,
    /// Episodes that ended and wait for the writer thread.
    pub episodes_pending: u64,
    /// Episodes being recorded.
    pub episodes_in_flight: u64,
}

/// The frames of one agent's current episode.
#[derive(Debug)]
struct AgentBuffer {
    env: Entity,
    /// Position among the recorded episodes in the order they started: the plan's order.
    order: u64,
    plan_index: u64,
    seed: u64,
    driver: &'static str,
    frames: EpisodeFrames,
    /// Why the episode cannot be recorded, once a frame failed.
    broken: Option<String>,
}

/// The recorder's state: per-agent buffers and the writer thread. Call [`Recorder::finish`]
/// after a run to write what waits and learn whether every write succeeded; dropping it does
/// the same and logs errors.
#[derive(Resource, Debug)]
pub struct Recorder {
    info: DatasetInfo,
    all_agents: bool,
    sink: Sink,
    buffers: BTreeMap<Entity, AgentBuffer>,
    /// The dataset index of the first episode recorded.
    first_index: u64,
    next_order: u64,
    sent: u64,
    dropped: u64,
    /// A configuration error that stopped recording.
    failure: Option<DatasetError>,
    finished: bool,
}

impl Recorder {
    /// A recorder writing with `writer` on a thread of its own.
    pub fn new(writer: DatasetWriter) -> Result<Self, DatasetError> {
        let info = writer.info().clone();
        let first_index = writer.next_index();
        Ok(Self {
            info,
            all_agents: false,
            sink: Sink::start(writer)?,
            buffers: BTreeMap::new(),
            first_index,
            next_order: 0,
            sent: 0,
            dropped: 0,
            failure: None,
            finished: false,
        })
    }

    /// The dataset's description.
    pub fn info(&self) -> &DatasetInfo {
        &self.info
    }

    /// What has stopped recording, if anything: features that do not match the dataset, or a
    /// failed write. Poll it to stop a long run early.
    pub fn error(&self) -> Option<String> {
        if let Some(failure) = &self.failure {
            return Some(failure.to_string());
        }
        self.sink.progress().error.lock().unwrap_or_else(PoisonError::into_inner).clone()
    }

    /// Counts so far.
    pub fn summary(&self) -> RecorderSummary {
        let progress = self.sink.progress();
        let written = progress.episodes.load(Ordering::Relaxed);
        RecorderSummary {
            episodes_written: written,
            frames_written: progress.frames.load(Ordering::Relaxed),
            episodes_dropped: self.dropped,
            episodes_pending: self.sent.saturating_sub(written),
            episodes_in_flight: self.buffers.len() as u64,
        }
    }

    /// Discards the episodes still running, waits for the writer to write every ended one,
    /// and closes it (which puts the index in episode order). Returns the counts, or the first
    /// error that stopped recording.
    pub fn finish(&mut self) -> Result<RecorderSummary, DatasetError> {
        if self.finished {
            return Err(DatasetError::Recorder("finish was called twice".into()));
        }
        self.finished = true;
        let in_flight = self.buffers.len() as u64;
        self.buffers.clear();
        let closed = self.sink.close();
        if let Some(failure) = self.failure.take() {
            return Err(failure);
        }
        closed?;
        Ok(RecorderSummary { episodes_in_flight: in_flight, ..self.summary() })
    }

    /// Checks the App's features against the dataset's; a mismatch stops recording.
    fn features<'w>(&mut self, world: &'w World) -> Option<&'w ObservationFeatures> {
        let problem = match world.get_resource::<ObservationFeatures>() {
            None => "the App has no ObservationFeatures resource".to_string(),
            Some(features) if features.specs().eq(self.info.observations.iter()) => return Some(features),
            Some(features) => format!(
                "the App's observation features {:?} are not the dataset's {:?} (same names, shapes, dtypes \
                 and normalisers, in the same order, are needed)",
                features.specs().map(|s| &s.name).collect::<Vec<_>>(),
                self.info.observations.iter().map(|s| &s.name).collect::<Vec<_>>()
            ),
        };
        tracing::error!("recorder stopped: {problem}");
        self.failure = Some(DatasetError::Recorder(problem));
        None
    }

    fn record(&mut self, world: &World, agents: &Query<AgentItem, With<Agent>>) {
        let writer_failed = self.sink.progress().failed.load(Ordering::Acquire);
        if self.finished || self.failure.is_some() || writer_failed {
            return;
        }
        let Some(features) = self.features(world) else { return };
        let mut values: Vec<FeatureValue<'_>> = Vec::with_capacity(features.len());
        let mut started = Vec::new();
        for (agent, in_env, action, driver, expert, marked) in agents {
            if !(marked || self.all_agents) {
                continue;
            }
            let Some(episode) = world.get::<Episode>(in_env.0) else { continue };
            if episode.status != EpisodeStatus::Running {
                continue;
            }
            let same = |b: &AgentBuffer| b.env == in_env.0 && b.plan_index == episode.index && b.seed == episode.seed;
            if !self.buffers.get(&agent).is_some_and(same) {
                if let Some(stale) = self.buffers.remove(&agent) {
                    self.drop_episode(&stale, "its episode was replaced without an EpisodeEnded message");
                }
                let slot = world.get::<Environment>(in_env.0).map_or(u32::MAX, |e| e.slot);
                started.push((slot, agent));
                let buffer = AgentBuffer {
                    env: in_env.0,
                    order: u64::MAX,
                    plan_index: episode.index,
                    seed: episode.seed,
                    driver: driver.name(),
                    frames: EpisodeFrames::new(&self.info),
                    broken: None,
                };
                self.buffers.insert(agent, buffer);
            }
            let Some(buffer) = self.buffers.get_mut(&agent) else { continue };
            if buffer.broken.is_some() {
                continue;
            }
            let expert = if self.info.has_expert_labels() { expert.map(|e| e.0) } else { None };
            let pushed = features
                .extract_all(world.entity(agent), &mut values)
                .map_err(DatasetError::from)
                .and_then(|()| buffer.frames.push_frame(&values, *action, expert, i64::from(episode.steps)));
            if let Err(e) = pushed {
                buffer.broken = Some(format!("tick {}: {e}", episode.steps));
                buffer.frames = EpisodeFrames::new(&self.info);
            }
        }
        // Episodes start in slot order within a tick, and later ticks start later episodes:
        // numbering them this way reproduces the plan's order whatever the number of envs.
        started.sort_unstable();
        for (_, agent) in started {
            if let Some(buffer) = self.buffers.get_mut(&agent) {
                buffer.order = self.next_order;
                self.next_order += 1;
            }
        }
    }

    fn hand_over(
        &mut self,
        ended: impl IntoIterator<Item = EpisodeEnded>,
        running: impl Fn(Entity) -> Option<(u64, u64)>,
        suite: Option<String>,
    ) {
        if self.finished {
            return;
        }
        for message in ended {
            let Some(env) = message.env else { continue };
            let done: Vec<Entity> = self
                .buffers
                .iter()
                .filter(|(_, b)| b.env == env && b.plan_index == message.episode && b.seed == message.seed)
                .map(|(agent, _)| *agent)
                .collect();
            for agent in done {
                let Some(buffer) = self.buffers.remove(&agent) else { continue };
                if buffer.broken.is_some() {
                    self.drop_episode(&buffer, "a frame could not be recorded");
                    continue;
                }
                let meta = EpisodeMeta {
                    plan_index: buffer.plan_index,
                    seed: buffer.seed,
                    outcome: message.outcome,
                    driver: buffer.driver.to_string(),
                    suite: suite.clone(),
                };
                self.send(buffer.order, meta, buffer.frames);
            }
        }
        let stale: Vec<Entity> = self
            .buffers
            .iter()
            .filter(|(_, b)| running(b.env) != Some((b.plan_index, b.seed)))
            .map(|(agent, _)| *agent)
            .collect();
        for agent in stale {
            if let Some(buffer) = self.buffers.remove(&agent) {
                self.drop_episode(&buffer, "its episode stopped without an EpisodeEnded message");
            }
        }
    }

    /// Queues the ended episode that started `order`-th for writing.
    fn send(&mut self, order: u64, meta: EpisodeMeta, frames: EpisodeFrames) {
        if self.sink.send(self.first_index.saturating_add(order), meta, frames) {
            self.sent += 1;
        } else {
            // The writer stopped on an error (see `error`): the episode cannot be written.
            self.dropped += 1;
        }
    }

    fn drop_episode(&mut self, buffer: &AgentBuffer, why: &str) {
        self.dropped += 1;
        let detail = buffer.broken.as_deref().unwrap_or("");
        tracing::warn!("episode {} (seed {}) is not recorded: {why} {detail}", buffer.plan_index, buffer.seed);
    }
}

impl Drop for Recorder {
    fn drop(&mut self) {
        if !self.finished
            && let Err(e) = self.finish()
        {
            tracing::error!("recorder: {e}");
        }
    }
}

/// What the recorder reads from an agent besides its observation features.
type AgentItem =
    (Entity, &'static InEnv, &'static Action, &'static Driver, Option<&'static ExpertLabel>, Has<Recording>);

/// See [`RecorderPlugin`]. Exclusive: observation extractors read whole agent entities.
pub fn record_observations(world: &mut World, agents: &mut SystemState<Query<AgentItem, With<Agent>>>) {
    world.try_resource_scope(|world, mut recorder: Mut<Recorder>| {
        let world: &World = world;
        if let Ok(agents) = agents.get(world) {
            recorder.record(world, &agents);
        }
    });
}

/// See [`RecorderPlugin`].
pub fn hand_over_ended_episodes(
    mut ended: MessageReader<EpisodeEnded>,
    recorder: Option<ResMut<Recorder>>,
    episodes: Query<&Episode>,
    plan: Option<Res<EpisodePlan>>,
) {
    let messages: Vec<EpisodeEnded> = ended.read().cloned().collect();
    let Some(mut recorder) = recorder else { return };
    let running = |env: Entity| {
        let episode = episodes.get(env).ok()?;
        (episode.status == EpisodeStatus::Running).then_some((episode.index, episode.seed))
    };
    recorder.hand_over(messages, running, plan.map(|p| p.suite.name.clone()));
}
