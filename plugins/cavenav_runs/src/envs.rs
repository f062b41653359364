//! Environments stepped from outside, one action each per step, as Gymnasium steps them: the
//! engine of the Python binding (`cavenav_py`), usable from Rust as well.
//!
//! N environments live in one App, driven by the external driver. A step is the tick turned
//! round so that it ends on an observation: the acting half of the tick (`Decide` ..
//! `Reset`) applies the actions handed in, then the sensing half (`Sense`, `Label`) reads the
//! sensors at the new poses and the expert labels that state. Each system still runs once per
//! step, in the tick's order, so an episode driven by the expert's label is the expert's own
//! episode, tick for tick.

use bevy_app::App;
use bevy_ecs::prelude::*;
use cavenav_core::{
    Camera, Episode, EpisodeStatus, ExpertLabel, FeatureSpec, FeatureValue, Lidar, ObservationFeatures, Outcome, Pose,
    Preset, SensorChoice, SimTick, TickSystems,
};
use cavenav_drivers::{ExternalAction, ExternalDriverPlugin, EXTERNAL};
use cavenav_judge::EpisodeLog;
use cavenav_world::{spawn_environments, start_episode, EpisodeSetup, Suite};
use rayon::prelude::*;
use std::collections::HashMap;
use std::sync::Arc;

use crate::error::{bail, ensure};
use crate::sim::{suite_preset, HeadlessPlugins};
use crate::Teacher;
use crate::{assets, sensors, suites, Result};

/// The reward of a step: `step` every step, plus `goal` on reaching it or `crash` on touching a
/// wall (a timeout adds nothing). The default is the scheme: +1, -1, 0.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rewards {
    /// Added when the agent touches the goal.
    pub goal: f32,
    /// Added when the agent touches a wall.
    pub crash: f32,
    /// Added on every step (a negative value is a per-step cost, as the paper's future work
    /// proposes).
    pub step: f32,
}

impl Default for Rewards {
    fn default() -> Self {
        Self { goal: 1.0, crash: -1.0, step: 0.0 }
    }
}

/// How [`Envs`] are built, besides their number and preset.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvOptions {
    /// The sensor backend (`None`: the preset's).
    pub sensors: Option<SensorChoice>,
    /// The reward scheme.
    pub rewards: Rewards,
    /// Who labels every state ([`EnvState::expert_action`]): the expert (the default), the
    /// exploring expert (from the agent's map memory, which it adds), or nobody (`None`: a step
    /// then skips the teacher's decision for every environment; with random actions and the
    /// expert, about a third of a step's time).
    pub labels: Option<Teacher>,
}

impl Default for EnvOptions {
    fn default() -> Self {
        Self { sensors: None, rewards: Rewards::default(), labels: Some(Teacher::Expert) }
    }
}

/// Which half of the tick runs.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Eq)]
enum Half {
    Act,
    Sense,
}

/// An episode to start in an environment: suite, master seed, index.
#[derive(Clone, Debug)]
pub struct EpisodeChoice {
    /// The suite (resolved once by [`Envs::suite`]).
    pub suite: Arc<Suite>,
    /// The master seed, as `cavenav eval --seed`.
    pub seed: u64,
    /// The episode index in the suite.
    pub episode: u64,
}

/// What one environment's last step or reset gave, besides its observation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EnvState {
    /// Reward of the last step (0 after a reset).
    pub reward: f32,
    /// The episode ended on the goal or a wall.
    pub terminated: bool,
    /// The episode ran out of steps.
    pub truncated: bool,
    /// How it ended, once it has.
    pub outcome: Option<Outcome>,
    /// Steps taken in the episode.
    pub steps: u32,
    /// The agent's pose: x, y (cells), heading (degrees).
    pub pose: [f32; 3],
    /// The teacher's action in this state (0 forward, 1 left, 2 right); `None` when the
    /// environments were built without labels.
    pub expert_action: Option<u8>,
    /// The episode index in its suite.
    pub episode: u64,
    /// The episode seed.
    pub episode_seed: u64,
}

/// N environments in one App, stepped with one action each.
pub struct Envs {
    world: World,
    preset: Preset,
    envs: Vec<Entity>,
    agents: Vec<Entity>,
    states: Vec<EnvState>,
    started: Vec<bool>,
    suites: HashMap<String, Arc<Suite>>,
    rewards: Rewards,
    labels: bool,
}

impl Envs {
    /// `n` idle environments under `preset` (a built-in name or a TOML file), built as
    /// `options` say. Call [`Envs::reset`] before stepping them.
    pub fn new(n: u32, preset: &str, options: EnvOptions) -> Result<Self> {
        Self::with_plugins(n, preset, options, |_| {})
    }

    /// Like [`Envs::new`], letting `extend` add plugins (a sensor plugin, whose registered
    /// observation features [`Envs::plugin_features`] then lists) before the environments are
    /// spawned.
    pub fn with_plugins(n: u32, preset: &str, options: EnvOptions, extend: impl FnOnce(&mut App)) -> Result<Self> {
        ensure!(n >= 1, "the number of environments must be at least 1");
        let preset = assets::load_preset(preset)?;
        let backend = sensors::resolve(options.sensors, &preset);
        sensors::check(backend, &crate::Silent)?;
        let mut app = App::new();
        app.insert_resource(preset.clone());
        app.add_plugins((HeadlessPlugins, ExternalDriverPlugin));
        if let Some(teacher) = options.labels {
            teacher.add_to(&mut app);
        }
        sensors::add(&mut app, backend);
        extend(&mut app);
        ObservationFeatures::init(app.world_mut());
        app.insert_resource(Half::Sense);
        let acting = |half: Res<Half>| *half == Half::Act;
        let sensing = |half: Res<Half>| *half == Half::Sense;
        app.configure_sets(SimTick, (TickSystems::Sense, TickSystems::Remember, TickSystems::Label).run_if(sensing));
        app.configure_sets(
            SimTick,
            (
                TickSystems::Decide,
                TickSystems::Perturb,
                TickSystems::Record,
                TickSystems::Physics,
                TickSystems::Judge,
                TickSystems::Reset,
            )
                .run_if(acting),
        );
        app.finish();
        app.cleanup();
        // The schedules live in the world; the App itself (its runner) is not `Send`.
        let mut world = std::mem::take(app.world_mut());
        let envs = spawn_environments(&mut world, n, EXTERNAL).map_err(|e| crate::Error::Invalid(e.to_string()))?;
        let mut agents = vec![Entity::PLACEHOLDER; envs.len()];
        let mut query = world.query::<(Entity, &cavenav_core::InEnv, &cavenav_core::Agent)>();
        for (agent, in_env, _) in query.iter(&world) {
            if let Some(slot) = envs.iter().position(|e| *e == in_env.0) {
                agents[slot] = agent;
            }
        }
        let count = envs.len();
        Ok(Self {
            world,
            preset,
            envs,
            agents,
            states: vec![EnvState::default(); count],
            started: vec![false; count],
            suites: HashMap::new(),
            rewards: options.rewards,
            labels: options.labels.is_some(),
        })
    }

    /// The number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Always false: there is at least one environment.
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The settings.
    pub fn preset(&self) -> &Preset {
        &self.preset
    }

    /// The suite called `name` (`test1`, `random`, `caves`, ... or a map file), resolved once.
    pub fn suite(&mut self, name: &str) -> Result<Arc<Suite>> {
        if let Some(suite) = self.suites.get(name) {
            return Ok(suite.clone());
        }
        let suite = Arc::new(suites::resolve_suite(name, &self.preset)?);
        self.suites.insert(name.to_string(), suite.clone());
        Ok(suite)
    }

    /// Each environment's state after the last step or reset, in slot order.
    pub fn states(&self) -> &[EnvState] {
        &self.states
    }

    /// Starts the chosen episodes (environment slot, episode) and senses them.
    pub fn reset(&mut self, choices: &[(usize, EpisodeChoice)]) -> Result<()> {
        on_pool(self.envs.len(), || {
            self.start(choices)?;
            self.sense(&[]);
            Ok(())
        })
    }

    fn start(&mut self, choices: &[(usize, EpisodeChoice)]) -> Result<()> {
        let n = self.envs.len();
        for (slot, _) in choices {
            ensure!(*slot < n, "environment {slot} does not exist (there are {n})");
        }
        // Each episode's setup is pure: the maps are made in parallel, then started in order.
        let base = &self.preset;
        let setups: Vec<Result<(usize, Preset, EpisodeSetup)>> = choices
            .par_iter()
            .map(|(slot, choice)| {
                let preset = suite_preset(&choice.suite, base);
                let setup = choice.suite.setup(&preset, choice.seed, choice.episode).map_err(|e| {
                    let seed = choice.suite.episode_seed(choice.seed, choice.episode);
                    crate::Error::Invalid(format!(
                        "episode {} of suite `{}` (episode seed {seed}) cannot start: {e}",
                        choice.episode, choice.suite.name
                    ))
                })?;
                Ok((*slot, preset, setup))
            })
            .collect();
        for setup in setups {
            let (slot, preset, setup) = setup?;
            // The expert on caves explores as the caves settings say (as in `cavenav eval`).
            if *self.world.resource::<Preset>() != preset {
                self.world.insert_resource(preset);
            }
            start_episode(&mut self.world, self.envs[slot], setup);
            self.started[slot] = true;
            self.states[slot] = EnvState::default();
        }
        Ok(())
    }

    /// Steps every environment with its action (0 forward, 1 left, 2 right), first starting
    /// the episodes in `resets`, whose environments ignore their action this step (Gymnasium's
    /// next-step autoreset). Every other environment must be running an episode.
    pub fn step(&mut self, actions: &[i64], resets: &[(usize, EpisodeChoice)]) -> Result<()> {
        on_pool(self.envs.len(), || self.step_here(actions, resets))
    }

    /// [`Envs::step`], then [`Envs::observations`], in one hand-over to the pool (each costs
    /// about 0.1 ms on a 2-core VM whose workers have gone to sleep).
    pub fn step_observed(&mut self, actions: &[i64], resets: &[(usize, EpisodeChoice)]) -> Result<(Vec<u8>, Vec<f32>)> {
        on_pool(self.envs.len(), || {
            self.step_here(actions, resets)?;
            Ok(self.observations())
        })
    }

    /// [`Envs::reset`], then [`Envs::observations`], in one hand-over to the pool.
    pub fn reset_observed(&mut self, choices: &[(usize, EpisodeChoice)]) -> Result<(Vec<u8>, Vec<f32>)> {
        on_pool(self.envs.len(), || {
            self.reset(choices)?;
            Ok(self.observations())
        })
    }

    fn step_here(&mut self, actions: &[i64], resets: &[(usize, EpisodeChoice)]) -> Result<()> {
        let n = self.envs.len();
        ensure!(actions.len() == n, "expected {n} actions (one per environment), got {}", actions.len());
        let mut resetting = vec![false; n];
        for (slot, _) in resets {
            ensure!(*slot < n, "environment {slot} does not exist (there are {n})");
            resetting[*slot] = true;
        }
        let mut chosen = Vec::with_capacity(n);
        for (slot, &label) in actions.iter().enumerate() {
            let action = u8::try_from(label).ok().and_then(cavenav_core::Action::from_label);
            let Some(action) = action else {
                bail!("action {label} is out of range: choose 0 (forward), 1 (left) or 2 (right)")
            };
            if !resetting[slot] {
                self.check_running(slot)?;
            }
            chosen.push(action);
        }
        let world = &mut self.world;
        for (slot, action) in chosen.into_iter().enumerate() {
            if !resetting[slot]
                && let Some(mut next) = world.get_mut::<ExternalAction>(self.agents[slot])
            {
                next.0 = Some(action);
            }
        }
        *world.resource_mut::<Half>() = Half::Act;
        world.run_schedule(SimTick);
        let ended = std::mem::take(&mut world.resource_mut::<EpisodeLog>().ended);
        let mut finished = Vec::new();
        for end in ended {
            let Some(slot) = end.env.and_then(|env| self.envs.iter().position(|e| *e == env)) else { continue };
            let state = &mut self.states[slot];
            state.outcome = Some(end.outcome);
            state.terminated = end.outcome != Outcome::Timeout;
            state.truncated = end.outcome == Outcome::Timeout;
            finished.push(slot);
        }
        for (state, _) in self.states.iter_mut().zip(&resetting).filter(|(_, resetting)| !**resetting) {
            state.reward = self.rewards.step
                + match state.outcome {
                    Some(Outcome::Goal) => self.rewards.goal,
                    Some(Outcome::Crash) => self.rewards.crash,
                    _ => 0.0,
                };
        }
        self.start(resets)?;
        self.sense(&finished);
        Ok(())
    }

    fn check_running(&self, slot: usize) -> Result<()> {
        ensure!(self.started[slot], "environment {slot} has no episode yet: call reset() first");
        let state = &self.states[slot];
        ensure!(
            state.outcome.is_none(),
            "environment {slot}: its episode has ended ({}); call reset() before stepping it again",
            outcome_name(state.outcome)
        );
        Ok(())
    }

    /// Runs the sensing half, the environments whose episode just ended included (their final
    /// observation), and reads every environment's state.
    fn sense(&mut self, finished: &[usize]) {
        let world = &mut self.world;
        for &slot in finished {
            if let Some(mut episode) = world.get_mut::<Episode>(self.envs[slot]) {
                episode.status = EpisodeStatus::Running;
            }
        }
        *world.resource_mut::<Half>() = Half::Sense;
        world.run_schedule(SimTick);
        for &slot in finished {
            if let Some(mut episode) = world.get_mut::<Episode>(self.envs[slot]) {
                episode.status = EpisodeStatus::Ended;
            }
        }
        for slot in 0..self.envs.len() {
            let state = &mut self.states[slot];
            if let Some(episode) = world.get::<Episode>(self.envs[slot]) {
                state.steps = episode.steps;
                state.episode = episode.index;
                state.episode_seed = episode.seed;
            }
            let agent = world.entity(self.agents[slot]);
            if let Some(pose) = agent.get::<Pose>() {
                state.pose = [pose.position.x, pose.position.y, pose.heading_deg];
            }
            state.expert_action = if self.labels { agent.get::<ExpertLabel>().map(|l| l.0.label()) } else { None };
        }
    }

    /// Camera height, width and channels.
    pub fn camera_shape(&self) -> [usize; 3] {
        [self.preset.camera.height as usize, self.preset.camera.width as usize, 3]
    }

    /// LiDAR rays.
    pub fn lidar_rays(&self) -> usize {
        self.preset.lidar.rays as usize
    }

    /// Whether a teacher labels every state ([`EnvOptions::labels`]).
    pub fn labelled(&self) -> bool {
        self.labels
    }

    /// Copies every environment's camera image (`n x h x w x 3`) and LiDAR ranges divided by
    /// the max range (`n x rays`, in [0, 1]) into `camera` and `lidar`.
    pub fn observe(&self, camera: &mut [u8], lidar: &mut [f32]) -> Result<()> {
        let [h, w, c] = self.camera_shape();
        let (frame, rays) = (h * w * c, self.lidar_rays());
        let n = self.envs.len();
        ensure!(camera.len() == n * frame && lidar.len() == n * rays, "observation buffers of the wrong size");
        let max_range = self.preset.lidar.max_range;
        let world = &self.world;
        for (slot, agent) in self.agents.iter().enumerate() {
            let agent = world.entity(*agent);
            let out = &mut camera[slot * frame..(slot + 1) * frame];
            match agent.get::<Camera>() {
                Some(cam) if cam.pixels.len() == frame => out.copy_from_slice(&cam.pixels),
                _ => out.fill(0),
            }
            let out = &mut lidar[slot * rays..(slot + 1) * rays];
            match agent.get::<Lidar>() {
                Some(scan) if scan.ranges.len() == rays => {
                    for (o, r) in out.iter_mut().zip(&scan.ranges) {
                        *o = (r / max_range).clamp(0.0, 1.0);
                    }
                }
                _ => out.fill(1.0),
            }
        }
        Ok(())
    }

    /// The observation features of sensor plugins (every registered feature but the built-in
    /// `camera` and `lidar`), in registration order.
    pub fn plugin_features(&self) -> Vec<FeatureSpec> {
        let Some(features) = self.world.get_resource::<ObservationFeatures>() else { return Vec::new() };
        features.specs().filter(|s| s.name != "camera" && s.name != "lidar").cloned().collect()
    }

    /// Copies plugin feature `name` of every environment (`n x elements`) into `out` (`f32`
    /// features into `f32`, `u8` into `u8`); an agent without the reading (an idle
    /// environment) gets zeros.
    pub fn observe_feature(&self, name: &str, out: FeatureOut<'_>) -> Result<()> {
        let features = self.world.get_resource::<ObservationFeatures>();
        let Some((features, index)) = features.and_then(|f| Some((f, f.index_of(name)?))) else {
            bail!("no observation feature `{name}` in these environments")
        };
        let size = features.get(name).map_or(0, |s| s.elements());
        let n = self.agents.len();
        let len = match &out {
            FeatureOut::F32(o) => o.len(),
            FeatureOut::U8(o) => o.len(),
        };
        ensure!(len == n * size, "feature `{name}`: a buffer of {len} values for {n} x {size}");
        let mut out = out;
        for (slot, agent) in self.agents.iter().enumerate() {
            let value = features.extract(index, self.world.entity(*agent)).and_then(|v| v.ok());
            let range = slot * size..(slot + 1) * size;
            match (&mut out, value) {
                (FeatureOut::F32(o), Some(FeatureValue::F32(v))) => o[range].copy_from_slice(v),
                (FeatureOut::U8(o), Some(FeatureValue::U8(v))) => o[range].copy_from_slice(v),
                (FeatureOut::F32(o), _) => o[range].fill(0.0),
                (FeatureOut::U8(o), _) => o[range].fill(0),
            }
        }
        Ok(())
    }

    /// Every environment's camera image and LiDAR ranges as [`Envs::observe`] writes them, in
    /// new vectors. The images are copied in parallel into memory not zeroed first: at 256
    /// environments their 3 MB took a third of a step to copy on one thread (2-core host).
    pub fn observations(&self) -> (Vec<u8>, Vec<f32>) {
        let [h, w, c] = self.camera_shape();
        let (frame, rays) = (h * w * c, self.lidar_rays());
        let n = self.envs.len();
        let world = &self.world;
        let mut camera = Vec::with_capacity(n * frame);
        // `frame` > 0: a preset's camera is at least 1 x 2 pixels.
        on_pool(n, || {
            camera.spare_capacity_mut()[..n * frame].par_chunks_mut(frame).zip(&self.agents).for_each(
                |(out, agent)| match world.get::<Camera>(*agent) {
                    Some(cam) if cam.pixels.len() == frame => {
                        out.write_copy_of_slice(&cam.pixels);
                    }
                    _ => out.iter_mut().for_each(|p| {
                        p.write(0);
                    }),
                },
            );
        });
        // SAFETY: the loop above wrote each of the first `n * frame` bytes (every chunk of
        // `frame` bytes is a copy of an image or zeros), within the capacity reserved.
        #[allow(unsafe_code)]
        unsafe {
            camera.set_len(n * frame);
        }
        let mut lidar = Vec::with_capacity(n * rays);
        let max_range = self.preset.lidar.max_range;
        for agent in &self.agents {
            match world.get::<Lidar>(*agent) {
                Some(scan) if scan.ranges.len() == rays => {
                    lidar.extend(scan.ranges.iter().map(|r| (r / max_range).clamp(0.0, 1.0)));
                }
                _ => lidar.resize(lidar.len() + rays, 1.0),
            }
        }
        (camera, lidar)
    }

    /// A picture of environment `slot`: its camera scaled to `size` pixels high beside the
    /// top-down view of its map at the same height (`size x width x 3`, row-major RGB).
    pub fn render(&self, slot: usize, size: u32) -> Result<image::RgbImage> {
        ensure!(slot < self.envs.len(), "environment {slot} does not exist (there are {})", self.envs.len());
        let world = &self.world;
        let camera = world.get::<Camera>(self.agents[slot]).cloned().unwrap_or_default();
        let map = world.get::<cavenav_core::CaveMap>(self.envs[slot]);
        let cells = map.map_or(1, |m| m.height().max(1));
        let px = size.div_ceil(cells).max(1);
        let view = crate::draw::agent_top_down(world, self.agents[slot], &[], &self.preset, px)
            .unwrap_or_else(|| image::RgbImage::new(px, px));
        let scale = (view.height() / camera.height.max(1)).max(1);
        let cam =
            if camera.height > 0 { crate::draw::camera_image(&camera, scale) } else { image::RgbImage::new(1, 1) };
        let height = view.height().max(cam.height());
        let mut out = image::RgbImage::new(cam.width() + view.width(), height);
        image::imageops::replace(&mut out, &cam, 0, 0);
        image::imageops::replace(&mut out, &view, cam.width() as i64, 0);
        Ok(out)
    }
}

/// Where [`Envs::observe_feature`] writes, by the feature's element type.
pub enum FeatureOut<'a> {
    /// An `f32` feature.
    F32(&'a mut [f32]),
    /// A `u8` feature.
    U8(&'a mut [u8]),
}

/// [`crate::on_pool`] when there are several environments: one environment's parallel loops
/// do not split, so it stays on this thread, without the hand-over.
fn on_pool<R: Send>(envs: usize, work: impl FnOnce() -> R + Send) -> R {
    if envs < 2 {
        work()
    } else {
        crate::on_pool(work)
    }
}

/// `goal`, `crash`, `timeout`, or `running` when there is no outcome.
pub fn outcome_name(outcome: Option<Outcome>) -> &'static str {
    match outcome {
        Some(Outcome::Goal) => "goal",
        Some(Outcome::Crash) => "crash",
        Some(Outcome::Timeout) => "timeout",
        None => "running",
    }
}
