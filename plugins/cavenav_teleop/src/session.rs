//! A teaching session: one environment, its agent driven by a person (or the scripted expert),
//! the paper's five controls, recording into a dataset, training in the background, and the
//! trace of every event so the session can be replayed exactly.
//!
//! The session advances in *session ticks* ([`TeleopSession::slot`]), one per simulation period
//! (1 / `episode.tick_hz`: 20 Hz in the paper preset). At each one it applies the events that
//! arrived, takes over a finished training press, and steps the world once when something
//! drives: the person's held direction (one action per tick), or the network in autonomous
//! mode, or the expert. When nothing drives, the world waits (the authors' simulator labelled
//! idle frames "forward"; cavenav records no idle frames).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use bevy_app::App;
use bevy_ecs::prelude::*;
use cavenav_core::{
    Agent, CaveMap, Episode, InEnv, Lidar, ObservationFeatures, Outcome, OverlayCanvas, Pose, Preset, SensorOverlays,
    SimTick,
};
use cavenav_judge::EpisodeLog;
use cavenav_policy::{Checkpoint, PolicyModel, PolicyNet};
use cavenav_recorder::{Dataset, DatasetError, DatasetInfo, DatasetWriter, Recorder, RecorderPlugin, Recording};
use cavenav_train::TrainError;
use cavenav_world::{spawn_environments, start_next_episodes, EpisodePlan, Suite};

use crate::{
    BackgroundTrainer, Control, EndlessPlan, InputMapper, SessionEvent, TeleopCommand, TeleopPlugin, TraceWriter,
    TrainSettings, TrainingResult, TrainingSet,
};

/// Notices kept for the screen.
const NOTICES_KEPT: usize = 5;

/// Who drives the session's agent.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SessionDriver {
    /// A person (keyboard, gamepad or a trace), with the network in autonomous mode.
    Person,
    /// The scripted expert, recording every tick (no person; the controls do nothing).
    Expert,
}

/// When a finished training press takes over.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Takeover {
    /// At the first session tick after it is done (live sessions); the tick is logged as a
    /// [`SessionEvent::TrainingDone`].
    WhenReady,
    /// Only at a [`SessionEvent::TrainingDone`] event (replays), waiting for it if needed.
    AsTraced,
}

/// Everything a session starts from.
#[derive(Debug)]
pub struct SessionConfig {
    /// The settings the episodes run under.
    pub preset: Preset,
    /// Where the maps come from.
    pub suite: Suite,
    /// Master seed of the episodes.
    pub seed: u64,
    /// Stop after this many episodes (`None`: never, the person quits).
    pub episodes: Option<u64>,
    /// Who drives.
    pub driver: SessionDriver,
    /// The dataset directory (created, or continued).
    pub data: PathBuf,
    /// The network autonomous mode starts with.
    pub net: PolicyNet,
    /// Where the save control writes the network and the load control reads it.
    pub model_file: PathBuf,
    /// How the training control trains.
    pub train: TrainSettings,
    /// When trained networks take over.
    pub takeover: Takeover,
    /// Where the session's events are logged, if anywhere.
    pub trace: Option<TraceWriter>,
}

/// A session could not start or go on.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// The dataset cannot be opened, read or written.
    #[error("dataset {}: {source}", dir.display())]
    Dataset {
        /// The dataset directory.
        dir: PathBuf,
        /// Why.
        source: DatasetError,
    },
    /// The network does not fit the preset's sensors.
    #[error(transparent)]
    Model(#[from] cavenav_policy::PolicyDriverError),
    /// The driver of the session is not registered in the App.
    #[error(transparent)]
    Driver(#[from] cavenav_core::UnknownDriver),
    /// The plan has no episode to start, or its first episode could not start.
    #[error("the session's first episode could not start (suite `{suite}`)")]
    NoEpisode {
        /// The suite.
        suite: String,
    },
    /// The episode limit is more than a session plans.
    #[error("an episode limit of {episodes} is more than the {} a session plans", crate::MAX_SESSION_EPISODES)]
    EpisodeLimit {
        /// The limit asked for.
        episodes: u64,
    },
    /// A replayed trace does not fit what the session does.
    #[error("replaying the trace, tick {tick}: {message}")]
    Replay {
        /// The session tick.
        tick: u64,
        /// What does not fit.
        message: String,
    },
}

/// Recording on, off, or paused because a gamepad went away.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RecordingState {
    /// Frames are not recorded.
    Off,
    /// Every tick's frame is recorded.
    On,
    /// A gamepad disconnected while recording: nothing is recorded until one connects again
    /// (recording resumes) or the record control is pressed.
    Paused,
}

/// What the screen shows of a session.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionStatus {
    /// Session ticks so far.
    pub tick: u64,
    /// Autonomous mode.
    pub autonomous: bool,
    /// Recording state.
    pub recording: RecordingState,
    /// Gamepads connected.
    pub pads: usize,
    /// Episodes in the dataset on disk (as the writer has got so far).
    pub dataset_episodes: u64,
    /// Frames in those episodes.
    pub dataset_frames: u64,
    /// Frames recorded in the episode running (written when it ends).
    pub episode_frames: u64,
    /// Frames the training control trains on.
    pub training_frames: usize,
    /// Plan index of the episode running.
    pub episode: u64,
    /// Steps of the episode running.
    pub steps: u32,
    /// Episodes ended this session.
    pub episodes_ended: u64,
    /// How the last episode ended, and after how many steps.
    pub last_outcome: Option<(Outcome, u32)>,
    /// Mean loss of the last training press that took over.
    pub last_loss: Option<f64>,
    /// The round being trained, if any.
    pub training: Option<u32>,
    /// Who drives.
    pub driver: SessionDriver,
}

/// What the top-down and first-person views draw.
#[derive(Clone, Debug)]
pub struct SessionView<'a> {
    /// The map of the episode running (its goal cell marked).
    pub map: &'a CaveMap,
    /// The agent's pose now.
    pub pose: Pose,
    /// The last LiDAR scan.
    pub lidar: &'a Lidar,
}

/// A running session. See the module docs.
pub struct TeleopSession {
    app: App,
    env: Entity,
    agent: Entity,
    driver: SessionDriver,
    preset: Preset,
    mapper: InputMapper,
    recording: RecordingState,
    autonomous: bool,
    net: Arc<PolicyNet>,
    trainer: BackgroundTrainer,
    train: TrainSettings,
    rounds: u32,
    takeover: Takeover,
    model_file: PathBuf,
    data: PathBuf,
    trace: Option<TraceWriter>,
    tick: u64,
    episodes: Option<u64>,
    episodes_ended: u64,
    episode_frames: u64,
    initial: (u64, u64),
    last_outcome: Option<(Outcome, u32)>,
    last_loss: Option<f64>,
    notices: VecDeque<String>,
    fresh_notices: Vec<String>,
    recorder_failed: bool,
    quit: bool,
}

impl std::fmt::Debug for TeleopSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TeleopSession").field("status", &self.status()).finish_non_exhaustive()
    }
}

impl TeleopSession {
    /// Starts a session in `app`, which holds the simulation's plugins (tick, episodes,
    /// sensors, drivers, physics, judge) and `config.preset` as its `Preset` resource, and has
    /// not been finished. Adds the recorder, the teleop plugin and the network, spawns the
    /// environment and starts its first episode.
    ///
    /// Fails when the dataset cannot be opened (or was recorded with other settings) or the
    /// network does not fit the preset.
    pub fn start(mut app: App, config: SessionConfig) -> Result<Self, SessionError> {
        let SessionConfig { preset, suite, seed, episodes, driver, data, net, model_file, train, takeover, trace } =
            config;
        let model = PolicyModel::new(net, &preset)?;
        let dataset_error = |source| SessionError::Dataset { dir: data.clone(), source };
        // Every feature of the App, sensor plugins' (the map memory's) included.
        let info = DatasetInfo::from_features(&preset, &ObservationFeatures::init(app.world_mut()));
        let existed = data.join("meta/info.json").is_file();
        // The writer first: it refuses a dataset recorded with other settings, saying how.
        let writer = DatasetWriter::create_or_append(&data, &info).map_err(dataset_error)?;
        let (initial, training) = match existed {
            true => read_existing(&data, driver, model.net())?,
            false => ((0, 0), TrainingSet::new(model.net().inputs(), &data).map_err(|e| training_error(&data, e))?),
        };
        app.add_plugins(RecorderPlugin::new(writer).map_err(dataset_error)?);
        app.add_plugins(TeleopPlugin);
        app.insert_resource(model.clone());
        SensorOverlays::init(app.world_mut());
        if driver == SessionDriver::Person {
            app.insert_resource(training);
        }
        app.finish();
        app.cleanup();
        let indices = match episodes {
            Some(n) if n > crate::MAX_SESSION_EPISODES => return Err(SessionError::EpisodeLimit { episodes: n }),
            Some(n) => (0..n).collect(),
            None => {
                app.insert_resource(EndlessPlan);
                vec![0]
            }
        };
        let suite_name = suite.name.clone();
        app.insert_resource(EpisodePlan::new(suite, seed, indices));
        let world = app.world_mut();
        let core_driver = match driver {
            SessionDriver::Person => crate::TELEOP,
            SessionDriver::Expert => "expert",
        };
        let env = *spawn_environments(world, 1, core_driver)?
            .first()
            .ok_or_else(|| SessionError::NoEpisode { suite: suite_name.clone() })?;
        let _ = world.run_system_cached(start_next_episodes);
        let agent = world
            .query_filtered::<(Entity, &InEnv), With<Agent>>()
            .iter(world)
            .find(|(_, e)| e.0 == env)
            .map(|(a, _)| a)
            .ok_or_else(|| SessionError::NoEpisode { suite: suite_name.clone() })?;
        if world.get::<Episode>(env).is_none_or(|e| e.status != cavenav_core::EpisodeStatus::Running) {
            return Err(SessionError::NoEpisode { suite: suite_name });
        }
        let mut session = Self {
            app,
            env,
            agent,
            driver,
            preset,
            mapper: InputMapper::new(),
            recording: RecordingState::Off,
            autonomous: false,
            net: Arc::new(model.net().clone()),
            trainer: BackgroundTrainer::new(),
            train,
            rounds: 0,
            takeover,
            model_file,
            data,
            trace,
            tick: 0,
            episodes,
            episodes_ended: 0,
            episode_frames: 0,
            initial,
            last_outcome: None,
            last_loss: None,
            notices: VecDeque::new(),
            fresh_notices: Vec::new(),
            recorder_failed: false,
            quit: false,
        };
        if initial.0 > 0 {
            session.notice(format!(
                "continuing dataset {}: {} episodes, {} frames",
                session.data.display(),
                initial.0,
                initial.1
            ));
        }
        if driver == SessionDriver::Expert {
            session.set_recording(RecordingState::On);
        }
        Ok(session)
    }

    /// One session tick: applies `events` in order, takes over a finished training press, and
    /// steps the world once if something drives.
    pub fn slot(&mut self, events: &[SessionEvent]) -> Result<(), SessionError> {
        for event in events {
            self.log(event);
            self.apply(event)?;
        }
        if self.takeover == Takeover::WhenReady
            && let Some((round, result)) = self.trainer.try_finish()
        {
            self.log(&SessionEvent::TrainingDone { round });
            self.training_done(round, result);
        }
        if !self.is_over() {
            let person = match self.driver {
                SessionDriver::Person => self.mapper.drive(),
                SessionDriver::Expert => None,
            };
            let drives = self.driver == SessionDriver::Expert || person.is_some() || self.autonomous;
            if drives {
                *self.app.world_mut().resource_mut::<TeleopCommand>() =
                    TeleopCommand { person, autonomous: self.autonomous };
                self.step();
            }
        }
        self.tick += 1;
        Ok(())
    }

    /// True once the person quit or the episode limit is reached.
    pub fn is_over(&self) -> bool {
        self.quit || self.episodes.is_some_and(|n| self.episodes_ended >= n)
    }

    /// Session ticks so far.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// The simulation period: one session tick lasts this long in a live session.
    pub fn tick_seconds(&self) -> f64 {
        1.0 / f64::from(self.preset.episode.tick_hz)
    }

    /// The preset of the session.
    pub fn preset(&self) -> &Preset {
        &self.preset
    }

    /// What the screen shows.
    pub fn status(&self) -> SessionStatus {
        let world = self.app.world();
        let summary = world.get_resource::<Recorder>().map(|r| r.summary()).unwrap_or_default();
        let episode = world.get::<Episode>(self.env).cloned().unwrap_or_default();
        SessionStatus {
            tick: self.tick,
            autonomous: self.autonomous,
            recording: self.recording,
            pads: self.mapper.pads().count(),
            dataset_episodes: self.initial.0 + summary.episodes_written,
            dataset_frames: self.initial.1 + summary.frames_written,
            episode_frames: self.episode_frames,
            training_frames: world.get_resource::<TrainingSet>().map_or(0, |s| s.len()),
            episode: episode.index,
            steps: episode.steps,
            episodes_ended: self.episodes_ended,
            last_outcome: self.last_outcome,
            last_loss: self.last_loss,
            training: self.trainer.running().map(|(round, _)| round),
            driver: self.driver,
        }
    }

    /// Draws the overlays of the agent's sensors that `keep` accepts (by feature name), as
    /// registered with `SensorAppExt::add_sensor_overlay`: how plugin sensors appear in the
    /// window.
    pub fn draw_overlays(&self, canvas: &mut dyn OverlayCanvas, keep: impl Fn(&str) -> bool) {
        let world = self.app.world();
        if let (Some(overlays), Ok(agent)) = (world.get_resource::<SensorOverlays>(), world.get_entity(self.agent)) {
            overlays.draw_where(agent, canvas, keep);
        }
    }

    /// The map, pose and LiDAR of the episode running.
    pub fn view(&self) -> SessionView<'_> {
        let world = self.app.world();
        SessionView {
            map: world.get::<CaveMap>(self.env).expect("the environment has a map"),
            pose: world.get::<Pose>(self.agent).copied().unwrap_or_default(),
            lidar: world.get::<Lidar>(self.agent).expect("the agent has a LiDAR"),
        }
    }

    /// The last few notices, oldest first (for the screen).
    pub fn notices(&self) -> impl Iterator<Item = &str> {
        self.notices.iter().map(String::as_str)
    }

    /// Notices raised since the last call (for the terminal).
    pub fn take_new_notices(&mut self) -> Vec<String> {
        std::mem::take(&mut self.fresh_notices)
    }

    /// Raises a notice: on screen and, through [`TeleopSession::take_new_notices`], on the
    /// terminal.
    pub fn notice(&mut self, text: impl Into<String>) {
        let text = text.into();
        if self.notices.len() == NOTICES_KEPT {
            self.notices.pop_front();
        }
        self.notices.push_back(text.clone());
        self.fresh_notices.push(text);
    }

    /// Ends the session: waits for a replayed training press, writes every ended episode,
    /// closes the dataset. The episode running is not written (a dataset holds whole
    /// episodes); the summary says how many of its frames were dropped.
    pub fn finish(mut self) -> Result<SessionSummary, SessionError> {
        if !self.quit {
            // The end of the trace: a replay runs up to here, then stops.
            self.log(&SessionEvent::Quit);
        }
        let summary = self
            .app
            .world_mut()
            .resource_mut::<Recorder>()
            .finish()
            .map_err(|source| SessionError::Dataset { dir: self.data.clone(), source })?;
        Ok(SessionSummary {
            ticks: self.tick,
            episodes_ended: self.episodes_ended,
            episodes_written: summary.episodes_written,
            frames_written: summary.frames_written,
            frames_dropped: self.episode_frames,
            dataset_episodes: self.initial.0 + summary.episodes_written,
            dataset_frames: self.initial.1 + summary.frames_written,
        })
    }

    fn log(&mut self, event: &SessionEvent) {
        let Some(trace) = &mut self.trace else { return };
        if let Err(e) = trace.push(self.tick, event) {
            self.trace = None;
            self.notice(format!("trace not saved any more: {e}"));
        }
    }

    fn apply(&mut self, event: &SessionEvent) -> Result<(), SessionError> {
        match event {
            SessionEvent::PadConnected { pad, name } => {
                let known = self.mapper.pads().any(|p| p == *pad);
                self.mapper.apply(event);
                if !known {
                    self.notice(format!("gamepad {pad} connected ({name})"));
                }
                if self.recording == RecordingState::Paused {
                    self.set_recording(RecordingState::On);
                    self.notice("recording resumed");
                }
                return Ok(());
            }
            SessionEvent::PadDisconnected { pad } => {
                self.mapper.apply(event);
                if self.recording == RecordingState::On && self.driver == SessionDriver::Person {
                    self.set_recording(RecordingState::Paused);
                    self.notice(format!(
                        "gamepad {pad} disconnected: recording PAUSED, nothing lost; reconnect or press R to resume"
                    ));
                } else {
                    self.notice(format!("gamepad {pad} disconnected"));
                }
                return Ok(());
            }
            SessionEvent::TrainingDone { round } => {
                if self.takeover == Takeover::WhenReady {
                    tracing::warn!("a training_done event is only replayed from traces; ignored");
                    return Ok(());
                }
                let Some((running, result)) = self.trainer.wait() else {
                    return Err(self.replay_error(format!("training round {round} is done, but none was started")));
                };
                if running != *round {
                    return Err(self.replay_error(format!("training round {round} is done, but round {running} ran")));
                }
                self.training_done(running, result);
                return Ok(());
            }
            _ => {}
        }
        let Some(control) = self.mapper.apply(event) else { return Ok(()) };
        if self.driver == SessionDriver::Expert && control != Control::Quit {
            return Ok(());
        }
        self.control(control);
        Ok(())
    }

    fn replay_error(&self, message: String) -> SessionError {
        SessionError::Replay { tick: self.tick, message }
    }

    fn control(&mut self, control: Control) {
        match control {
            Control::ToggleRecording => {
                let next = match self.recording {
                    RecordingState::On => RecordingState::Off,
                    RecordingState::Off | RecordingState::Paused => RecordingState::On,
                };
                self.set_recording(next);
                self.notice(if next == RecordingState::On { "recording ON" } else { "recording off" });
            }
            Control::Train => self.start_training(),
            Control::ToggleAutonomous => {
                self.autonomous = !self.autonomous;
                self.notice(if self.autonomous { "autonomous ON: the network drives" } else { "manual: you drive" });
            }
            Control::SaveModel => self.save_model(),
            Control::LoadModel => self.load_model(),
            Control::Quit => self.quit = true,
        }
    }

    fn set_recording(&mut self, state: RecordingState) {
        if self.recorder_failed && state == RecordingState::On {
            self.notice("recording is impossible: the dataset writer failed (see above)");
            return;
        }
        self.recording = state;
        let mut agent = self.app.world_mut().entity_mut(self.agent);
        if state == RecordingState::On {
            agent.insert(Recording);
        } else {
            agent.remove::<Recording>();
        }
    }

    fn start_training(&mut self) {
        if self.recording != RecordingState::Off {
            self.set_recording(RecordingState::Off);
        }
        if let Some((round, frames)) = self.trainer.running() {
            self.notice(format!("training round {round} ({frames} frames) is still running"));
            return;
        }
        let snapshot = match self.app.world().get_resource::<TrainingSet>() {
            Some(set) if !set.is_empty() => match set.snapshot() {
                Ok(frames) => frames,
                Err(e) => {
                    self.notice(format!("the frames could not be copied for training: {e}"));
                    return;
                }
            },
            _ => {
                self.notice("nothing to train on yet: press R and drive to record");
                return;
            }
        };
        let round = self.rounds + 1;
        let frames = snapshot.len();
        if self.trainer.start(round, &self.net, snapshot, self.train) {
            self.rounds = round;
            self.notice(format!("recording off; training round {round} on {frames} frames (in the background)"));
        } else {
            self.notice("the training thread could not start");
        }
    }

    fn training_done(&mut self, round: u32, result: TrainingResult) {
        match result.map_err(|e| e.to_string()).and_then(|(net, report)| {
            PolicyModel::new(net, &self.preset).map(|m| (m, report)).map_err(|e| e.to_string())
        }) {
            Ok((model, report)) => {
                self.net = Arc::new(model.net().clone());
                self.app.world_mut().insert_resource(model);
                self.last_loss = Some(report.mean_loss);
                self.notice(format!(
                    "training round {round} took over: loss {:.4}, accuracy {:.1}% on {} frames",
                    report.mean_loss,
                    100.0 * report.accuracy,
                    report.frames
                ));
            }
            Err(e) => self.notice(format!("training round {round} failed, the network is unchanged: {e}")),
        }
    }

    fn save_model(&mut self) {
        let provenance = [
            ("trainer".to_string(), format!("cavenav teleop {}", env!("CARGO_PKG_VERSION"))),
            ("training_rounds".to_string(), self.rounds.to_string()),
            ("dataset".to_string(), self.data.display().to_string()),
        ]
        .into_iter()
        .collect();
        match self.net.save(&self.model_file, &provenance) {
            Ok(()) => self.notice(format!("model saved to {}", self.model_file.display())),
            Err(e) => self.notice(format!("model NOT saved: {e}")),
        }
    }

    fn load_model(&mut self) {
        if let Some((round, _)) = self.trainer.running() {
            self.notice(format!("wait for training round {round} before loading a model"));
            return;
        }
        match load_fitting(&self.model_file, &self.preset) {
            Ok(model) => {
                self.net = Arc::new(model.net().clone());
                self.app.world_mut().insert_resource(model);
                self.notice(format!("model loaded from {}", self.model_file.display()));
            }
            Err(e) => self.notice(format!("model NOT loaded: {e}")),
        }
    }

    fn step(&mut self) {
        let recording = self.app.world().get::<Recording>(self.agent).is_some();
        self.app.world_mut().run_schedule(SimTick);
        if recording {
            self.episode_frames += 1;
        }
        let ended = std::mem::take(&mut self.app.world_mut().resource_mut::<EpisodeLog>().ended);
        for e in ended {
            self.episodes_ended += 1;
            self.last_outcome = Some((e.outcome, e.steps));
            let kept = std::mem::take(&mut self.episode_frames);
            let saved = if kept > 0 { format!("; {kept} frames recorded") } else { String::new() };
            let outcome = match e.outcome {
                Outcome::Goal => "reached the goal",
                Outcome::Crash => "crashed",
                Outcome::Timeout => "timed out",
            };
            self.notice(format!("episode {} {outcome} after {} steps{saved}", e.episode, e.steps));
        }
        if !self.recorder_failed
            && self.tick.is_multiple_of(32)
            && let Some(problem) = self.app.world().resource::<Recorder>().error()
        {
            self.recorder_failed = true;
            self.set_recording(RecordingState::Off);
            self.notice(format!("recording stopped: {problem}"));
        }
    }
}

/// What a finished session did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SessionSummary {
    /// Session ticks.
    pub ticks: u64,
    /// Episodes that ended.
    pub episodes_ended: u64,
    /// Episodes written to the dataset this session.
    pub episodes_written: u64,
    /// Frames in them.
    pub frames_written: u64,
    /// Frames of the unfinished last episode, not written.
    pub frames_dropped: u64,
    /// Episodes in the dataset now.
    pub dataset_episodes: u64,
    /// Frames in the dataset now.
    pub dataset_frames: u64,
}

/// Loads a checkpoint and checks that it can drive under `preset`; the error names the file.
pub fn load_fitting(path: &Path, preset: &Preset) -> Result<PolicyModel, String> {
    let checkpoint = Checkpoint::load(path).map_err(|e| e.to_string())?;
    PolicyModel::new(checkpoint.net, preset).map_err(|e| format!("{}: {e}", path.display()))
}

/// Counts the episodes and frames of the dataset at `dir`; a person's session also keeps its
/// frames for training, as `net` reads them (the paper trains on all the data so far).
fn read_existing(
    dir: &Path,
    driver: SessionDriver,
    net: &PolicyNet,
) -> Result<((u64, u64), TrainingSet), SessionError> {
    let dataset = Dataset::open(dir).map_err(|source| SessionError::Dataset { dir: dir.to_path_buf(), source })?;
    let counts = (dataset.len() as u64, dataset.total_frames());
    let training = match driver {
        SessionDriver::Person if !dataset.is_empty() => TrainingSet::load(&dataset, net.inputs()),
        _ => TrainingSet::new(net.inputs(), dir),
    };
    Ok((counts, training.map_err(|e| training_error(dir, e))?))
}

/// A training set that cannot be read or kept, as an error of the session's dataset.
fn training_error(dir: &Path, e: TrainError) -> SessionError {
    SessionError::Dataset { dir: dir.to_path_buf(), source: DatasetError::Recorder(e.to_string()) }
}
