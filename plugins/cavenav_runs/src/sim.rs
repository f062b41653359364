//! Headless runs: N environments side by side in one App, ticked directly (no wall clock)
//! until a plan of episodes is done.

use bevy_app::App;
use bevy_ecs::prelude::*;
use cavenav_core::{EpisodeEnded, Preset, SimTick, TickSystems};

use crate::{Error, Result};
use cavenav_judge::EpisodeLog;
use cavenav_world::{spawn_environments, start_next_episodes, EpisodePlan, MapSource, Suite};
use std::time::{Duration, Instant};

use bevy_app::{PluginGroup, PluginGroupBuilder};

/// The plugins of a headless simulation: the tick, episodes, sensors, drivers, physics, judge.
///
/// Add your own sensor or driver plugins after it; they slot into [`cavenav_core::TickSystems`].
pub struct HeadlessPlugins;

impl PluginGroup for HeadlessPlugins {
    fn build(self) -> PluginGroupBuilder {
        PluginGroupBuilder::start::<Self>()
            .add(cavenav_core::CorePlugin)
            .add(cavenav_world::EpisodesPlugin)
            .add(cavenav_sensors::SensorsPlugin)
            .add(cavenav_drivers::DriversPlugin)
            .add(cavenav_physics::PhysicsPlugin)
            .add(cavenav_judge::JudgePlugin)
    }
}

/// What to run: a suite's episodes under a preset, with a driver, in `envs` environments.
#[derive(Clone, Debug)]
pub struct RunSpec {
    /// Settings.
    pub preset: Preset,
    /// Which maps and step limit.
    pub suite: Suite,
    /// Master seed: every episode seed derives from it, the suite and the episode index.
    pub seed: u64,
    /// Episode indices to run.
    pub episodes: Vec<u64>,
    /// Environments side by side (at most one per episode is used).
    pub envs: u32,
    /// Who drives: a driver name that a plugin of the App registered (`expert`, `oracle`,
    /// `policy` with the policy driver, or your own).
    pub driver: String,
}

/// The settings a suite's episodes run under: `preset`, except that on generated maps whose
/// generator's section says how the expert explores (caves and the mine families:
/// `expert_explore`), and on the hand-drawn maps (`handdrawn.expert_explore`), it explores so.
pub fn suite_preset(suite: &Suite, preset: &Preset) -> Preset {
    let mut preset = preset.clone();
    let explore = match &suite.source {
        MapSource::Generated(generator) => generator.expert_explore(&preset),
        _ if crate::suites::is_handdrawn(&suite.name) => Some(preset.handdrawn.expert_explore),
        _ => None,
    };
    if let Some(explore) = explore {
        preset.expert.explore = explore;
    }
    preset
}

/// A headless App running a [`RunSpec`].
pub struct EvalRun {
    app: App,
    total: usize,
    results: Vec<EpisodeEnded>,
}

impl EvalRun {
    /// Builds the App, spawns the environments and starts their first episodes.
    pub fn new(spec: RunSpec) -> Result<Self> {
        Self::with_plugins(spec, |_| {})
    }

    /// Like [`EvalRun::new`], letting `extend` add plugins or resources (a sensor, a recorder,
    /// a driver) before the environments are spawned. A driver no plugin registered is an
    /// error.
    pub fn with_plugins(spec: RunSpec, extend: impl FnOnce(&mut App)) -> Result<Self> {
        let mut app = App::new();
        app.insert_resource(suite_preset(&spec.suite, &spec.preset));
        app.add_plugins(HeadlessPlugins);
        extend(&mut app);
        app.finish();
        app.cleanup();
        let total = spec.episodes.len();
        let envs = spec.envs.max(1).min(total.max(1) as u32);
        app.insert_resource(EpisodePlan::new(spec.suite, spec.seed, spec.episodes));
        spawn_environments(app.world_mut(), envs, &spec.driver).map_err(|e| Error::Invalid(e.to_string()))?;
        app.world_mut()
            .run_system_cached(start_next_episodes)
            .map_err(|e| Error::Invalid(format!("cannot start the first episodes: {e}")))?;
        let mut run = Self { app, total, results: Vec::with_capacity(total) };
        run.check_starts()?;
        Ok(run)
    }

    /// An episode that could not start is an error: its map or goal cannot be made.
    fn check_starts(&mut self) -> Result<()> {
        let Some(plan) = self.app.world().get_resource::<EpisodePlan>() else { return Ok(()) };
        match plan.failed.first() {
            None => Ok(()),
            Some((index, seed, why)) => Err(Error::Invalid(format!(
                "episode {index} of suite `{}` (episode seed {seed}) cannot start: {why}",
                plan.suite.name
            ))),
        }
    }

    /// The App, to inspect or extend.
    pub fn app_mut(&mut self) -> &mut App {
        &mut self.app
    }

    /// Runs one tick of every environment. An episode that could not start (its map cannot
    /// be made) is an error.
    pub fn tick(&mut self) -> Result<()> {
        self.app.world_mut().run_schedule(SimTick);
        let mut log = self.app.world_mut().resource_mut::<EpisodeLog>();
        self.results.append(&mut log.ended);
        self.check_starts()
    }

    /// Episodes finished so far.
    pub fn finished(&self) -> usize {
        self.results.len()
    }

    /// Episodes in the plan.
    pub fn total(&self) -> usize {
        self.total
    }

    /// True when every episode of the plan has ended.
    pub fn is_done(&self) -> bool {
        self.results.len() >= self.total
    }

    /// Ticks until every episode has ended; `progress` hears the count after each tick that
    /// finished some. Returns the results sorted by episode index.
    pub fn run(mut self, mut progress: impl FnMut(usize)) -> Result<Vec<EpisodeEnded>> {
        while !self.is_done() {
            let before = self.results.len();
            self.tick()?;
            if self.results.len() != before {
                progress(self.results.len());
            }
        }
        Ok(self.into_results())
    }

    /// The results so far, sorted by episode index.
    pub fn into_results(mut self) -> Vec<EpisodeEnded> {
        self.results.sort_by_key(|r| r.episode);
        self.results
    }
}

/// The phases measured by [`TickProfile`], in tick order, with their names.
pub const PHASES: [(&str, TickSystems); 8] = [
    ("sense", TickSystems::Sense),
    ("label", TickSystems::Label),
    ("decide", TickSystems::Decide),
    ("perturb", TickSystems::Perturb),
    ("record", TickSystems::Record),
    ("physics", TickSystems::Physics),
    ("judge", TickSystems::Judge),
    ("reset", TickSystems::Reset),
];

/// Wall-clock time spent in each phase of the tick, summed over ticks (for `cavenav bench`).
#[derive(Resource, Default, Debug, Clone)]
pub struct TickProfile {
    last: Option<Instant>,
    /// Time per phase, in [`PHASES`] order.
    pub spent: [Duration; PHASES.len()],
}

impl TickProfile {
    /// Adds the time since the last lap to phase `phase` (none before the first lap).
    fn lap(&mut self, phase: Option<usize>) {
        let now = Instant::now();
        if let (Some(i), Some(last)) = (phase, self.last) {
            self.spent[i] += now - last;
        }
        self.last = Some(now);
    }
}

/// Adds clock systems between the phases of the tick, filling [`TickProfile`].
pub fn add_tick_profiler(app: &mut App) {
    app.init_resource::<TickProfile>();
    app.add_systems(SimTick, (|mut p: ResMut<TickProfile>| p.lap(None)).before(PHASES[0].1));
    for (i, (_, set)) in PHASES.iter().enumerate() {
        let lap = move |mut p: ResMut<TickProfile>| p.lap(Some(i));
        match PHASES.get(i + 1) {
            Some((_, next)) => app.add_systems(SimTick, lap.after(*set).before(*next)),
            None => app.add_systems(SimTick, lap.after(*set)),
        };
    }
}
