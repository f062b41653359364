//! `cavenav collect`: demonstrations of a scripted driver, recorded into a dataset.
//!
//! Every agent's (observation, action) pairs are recorded by the recorder plugin while the
//! episodes run; a dataset that exists is continued (refused if it was recorded with another
//! schema, other features or other sensor settings).
//!
//! Seeds: the default master seed is [`DEFAULT_COLLECT_SEED`] (1000), while `cavenav eval`
//! defaults to 0. Episode seeds are hashes of (master seed, suite, episode index), so the two
//! defaults give disjoint episodes and a policy trained on collected data is evaluated on maps
//! and goals it never saw.

use bevy_app::App;
use serde::{Deserialize, Serialize};
use std::collections::BTreeSet;
use std::path::PathBuf;

use cavenav_core::{EpisodeEnded, Outcome, Progress};
use cavenav_drivers::{DemoNoise, DemoNoisePlugin, ExpertLabelsPlugin};
use cavenav_recorder::{DatasetInfo, DatasetWriter, Recorder, RecorderPlugin, RecorderSummary};

use crate::error::{bail, ensure};
use crate::eval::{DriverChoice, Policy, Reflexes};
use crate::sim::{suite_preset, EvalRun, RunSpec};
use crate::{assets, sensors, suites, Context, Result, SensorChoice};

/// The master seed `collect` uses unless told otherwise; evaluations use 0.
pub const DEFAULT_COLLECT_SEED: u64 = 1000;

/// Ticks per window of `noise`.
const NOISE_WINDOW: u32 = 10;

/// Ticks between two checks of the recorder for a write error.
const ERROR_POLL_TICKS: u64 = 64;

/// A recording: who drives, on which suites, how many episodes, into which dataset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CollectSpec {
    /// Who demonstrates. With [`DriverChoice::Policy`] the network of `model` drives and the
    /// expert labels every frame (DAgger data: the dataset gets an `expert_action` column,
    /// which training learns instead of the action).
    pub driver: DriverChoice,
    /// The checkpoint that drives with [`DriverChoice::Policy`].
    pub model: Option<PathBuf>,
    /// The policy driver's rules beyond the network; the labels stay the expert's.
    pub reflexes: Reflexes,
    /// Suites: `test1`, `test2`, `test3`, `random`, `caves`, `approach`, or map files.
    pub suites: Vec<String>,
    /// Episodes per suite.
    pub episodes: u64,
    /// Environments simulated side by side (the dataset does not depend on it).
    pub envs: u32,
    /// Master seed of the episodes. The default ([`DEFAULT_COLLECT_SEED`]) differs from an
    /// evaluation's (0), so that a policy is evaluated on episodes it was not trained on.
    pub seed: u64,
    /// Preset: a built-in name (`paper`) or a TOML file.
    pub preset: String,
    /// Sensor backend (`None`: the preset's). The data are the same.
    pub sensors: Option<SensorChoice>,
    /// Exploration noise: the share of 10-tick windows that start with a burst of random
    /// actions (about half of it is the share of random ticks). With noise, the dataset gets
    /// the expert's label of every frame, which training learns (recovery from the states the
    /// noise leads to). 0: none.
    pub noise: f32,
    /// Dataset directory: created, or continued when it holds a dataset of the same schema.
    pub out: PathBuf,
    /// Who labels the frames when they are labelled (a policy drives, or noise): the paper's
    /// expert, or the exploring expert (which then also gives the dataset its map memory).
    #[serde(skip_serializing_if = "Teacher::is_expert")]
    pub teacher: Teacher,
}

/// Who labels a recording's frames (DAgger, noisy demonstrations).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Teacher {
    /// The scripted expert, the paper's teacher.
    #[default]
    Expert,
    /// The exploring expert, on the agent's map memory.
    Explorer,
}

impl Teacher {
    pub(crate) fn is_expert(&self) -> bool {
        *self == Teacher::Expert
    }

    /// Its name in messages and reports.
    pub fn name(self) -> &'static str {
        match self {
            Teacher::Expert => "expert",
            Teacher::Explorer => "exploring expert",
        }
    }

    /// The driver that demonstrates for it.
    pub fn driver(self) -> DriverChoice {
        match self {
            Teacher::Expert => DriverChoice::Expert,
            Teacher::Explorer => DriverChoice::Explorer,
        }
    }

    /// Its labelling plugin.
    pub(crate) fn add_to(self, app: &mut App) {
        match self {
            Teacher::Expert => app.add_plugins(ExpertLabelsPlugin),
            Teacher::Explorer => app.add_plugins(cavenav_memory::ExplorerLabelsPlugin),
        };
    }
}

impl Default for CollectSpec {
    fn default() -> Self {
        Self {
            driver: DriverChoice::Expert,
            model: None,
            reflexes: Reflexes::default(),
            suites: vec!["random".into()],
            episodes: 100,
            envs: 64,
            seed: DEFAULT_COLLECT_SEED,
            preset: "paper".into(),
            sensors: None,
            noise: 0.0,
            out: PathBuf::from("data"),
            teacher: Teacher::Expert,
        }
    }
}

/// What a recording wrote.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CollectReport {
    /// Who drove.
    pub driver: String,
    /// Master seed of the episodes.
    pub seed: u64,
    /// Per suite, in order.
    pub suites: Vec<SuiteCollected>,
    /// Episodes in the dataset now, including earlier recordings.
    pub dataset_episodes: usize,
    /// Frames in the dataset now.
    pub dataset_frames: u64,
}

/// What one suite's recording wrote.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SuiteCollected {
    /// The suite.
    pub name: String,
    /// Episodes written.
    pub episodes: u64,
    /// Frames written.
    pub frames: u64,
    /// Episodes that ended at the goal, in a crash, at the step limit.
    pub outcomes: Outcomes,
}

/// Episodes per outcome.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Outcomes {
    /// Reached the goal.
    pub goal: u64,
    /// Touched a wall.
    pub crash: u64,
    /// Ran out of steps.
    pub timeout: u64,
}

impl Outcomes {
    fn count(results: &[EpisodeEnded]) -> Self {
        let mut counts = Self::default();
        for r in results {
            match r.outcome {
                Outcome::Goal => counts.goal += 1,
                Outcome::Crash => counts.crash += 1,
                Outcome::Timeout => counts.timeout += 1,
            }
        }
        counts
    }
}

/// Records the demonstrations `spec` describes into its dataset. `progress` hears one task
/// per suite (its episodes) and the warnings.
pub fn collect(spec: &CollectSpec, progress: &dyn Progress) -> Result<CollectReport> {
    run_collection(spec, progress, None)
}

/// [`collect`], with `extend` adding plugins or resources to each suite's App (a sensor
/// plugin, a driver of your own) before its environments are spawned: the dataset records
/// every feature of that App, plugins' included, and a model is checked against them.
pub fn collect_with(spec: &CollectSpec, progress: &dyn Progress, extend: &dyn Fn(&mut App)) -> Result<CollectReport> {
    run_collection(spec, progress, Some(extend))
}

fn run_collection(
    spec: &CollectSpec,
    progress: &dyn Progress,
    extend: Option<&dyn Fn(&mut App)>,
) -> Result<CollectReport> {
    ensure!(spec.episodes >= 1, "episodes must be at least 1");
    ensure!(spec.envs >= 1, "envs must be at least 1");
    if spec.seed == 0 {
        progress.warn(
            "seed 0 is the seed evaluations use by default; a policy trained on these data would be evaluated on its training episodes",
        );
    }
    let preset = assets::load_preset(&spec.preset)?;
    sensors::check(sensors::resolve(spec.sensors, &preset), progress)?;
    let suites = suites::resolve_suites(&spec.suites, &preset)?;
    check_noise(spec.noise)?;
    let policy =
        crate::eval::policy_plugin(spec.driver, spec.model.as_deref(), spec.reflexes, &preset, extend, progress)?;
    let mut collected = Vec::new();
    for suite in suites {
        collected.push(collect_suite(spec, &preset, policy.as_ref(), suite, extend, progress)?);
    }
    let dataset = cavenav_recorder::Dataset::open(&spec.out)
        .with_context(|| format!("reading back dataset {}", spec.out.display()))?;
    Ok(CollectReport {
        driver: spec.driver.name().to_string(),
        seed: spec.seed,
        suites: collected,
        dataset_episodes: dataset.len(),
        dataset_frames: dataset.total_frames(),
    })
}

/// `noise` is a share of windows.
pub(crate) fn check_noise(rate: f32) -> Result<()> {
    ensure!((0.0..=1.0).contains(&rate), "noise must be in [0, 1] (a share of windows), not {rate}");
    Ok(())
}

/// Runs one suite's episodes with the recorder on, and closes the recorder.
fn collect_suite(
    spec: &CollectSpec,
    preset: &cavenav_core::Preset,
    policy: Option<&Policy>,
    suite: cavenav_world::Suite,
    extend: Option<&dyn Fn(&mut App)>,
    progress: &dyn Progress,
) -> Result<SuiteCollected> {
    let run_preset = suite_preset(&suite, preset);
    let noise = (spec.noise > 0.0).then_some(DemoNoise { rate: spec.noise, window: NOISE_WINDOW });
    let labelled = policy.is_some() || noise.is_some();
    // The plugins that decide what is recorded: the driver's (the explorer's memory), the
    // caller's, the memory a network reads, the teacher's labels. The run's App gets the same,
    // so the dataset's features are the App's.
    let recorded = |app: &mut App| {
        spec.driver.add_to(app);
        if let Some(extend) = extend {
            extend(app);
        }
        if let Some(policy) = policy {
            policy.add_memory_to(app);
        }
        if labelled {
            spec.teacher.add_to(app);
        }
    };
    let features = crate::eval::features_of(&run_preset, &recorded);
    let mut info = DatasetInfo::from_features(&run_preset, &features);
    if labelled {
        info = info.with_expert_labels();
    }
    let writer = DatasetWriter::create_or_append(&spec.out, &info)
        .with_context(|| format!("opening dataset {}", spec.out.display()))?;
    warn_about_repeats(spec, &suite, progress);
    let plugin = RecorderPlugin::new(writer)
        .with_context(|| format!("starting the writer of {}", spec.out.display()))?
        .recording_all_agents();
    let name = suite.name.clone();
    let run_spec = RunSpec {
        preset: preset.clone(),
        suite,
        seed: spec.seed,
        episodes: (0..spec.episodes).collect(),
        envs: spec.envs,
        driver: spec.driver.name().to_string(),
    };
    let backend = sensors::resolve(spec.sensors, preset);
    let mut run = EvalRun::with_plugins(run_spec, |app| {
        sensors::add(app, backend);
        recorded(app);
        if let Some(policy) = policy {
            policy.add_to(app);
        }
        if let Some(noise) = noise {
            app.add_plugins(DemoNoisePlugin(noise));
        }
        app.add_plugins(plugin);
    })
    .map_err(|e| assets::under_preset(e, &spec.preset))?;
    if let Some(problem) = recorder(&mut run).error() {
        bail!("cannot record into {}: {problem}", spec.out.display());
    }
    progress.start(&name, spec.episodes);
    let mut ticks = 0u64;
    while !run.is_done() {
        run.tick().map_err(|e| assets::under_preset(e, &spec.preset))?;
        ticks += 1;
        let mut status = None;
        if ticks.is_multiple_of(ERROR_POLL_TICKS) {
            let recorder = recorder(&mut run);
            if let Some(problem) = recorder.error() {
                progress.finish();
                bail!("recording into {} stopped: {problem}", spec.out.display());
            }
            status = Some(format!("{} frames written", recorder.summary().frames_written));
        }
        progress.update(run.finished() as u64, status.as_deref());
    }
    progress.finish();
    let summary: RecorderSummary =
        recorder(&mut run).finish().with_context(|| format!("finishing dataset {}", spec.out.display()))?;
    let outcomes = Outcomes::count(&run.into_results());
    if summary.episodes_dropped > 0 {
        progress
            .warn(&format!("suite {name}: {} episodes were not recorded (see the log, -v)", summary.episodes_dropped));
    }
    Ok(SuiteCollected { name, episodes: summary.episodes_written, frames: summary.frames_written, outcomes })
}

/// Warns when the dataset already holds some of these episodes (same suite, seed and
/// driver): appending with the same seed records the same maps and goals again.
fn warn_about_repeats(spec: &CollectSpec, suite: &cavenav_world::Suite, progress: &dyn Progress) {
    let Ok(dataset) = cavenav_recorder::Dataset::open(&spec.out) else {
        return;
    };
    let driver = spec.driver.name();
    let recorded: BTreeSet<u64> = dataset
        .episodes()
        .iter()
        .filter(|e| e.driver == driver && e.suite.as_deref() == Some(suite.name.as_str()))
        .map(|e| e.seed)
        .collect();
    if recorded.is_empty() {
        return;
    }
    let repeats = (0..spec.episodes).filter(|&i| recorded.contains(&suite.episode_seed(spec.seed, i))).count();
    if repeats > 0 {
        progress.warn(&format!(
            "{} already holds {repeats} of these {} {} episodes of suite {} (seed {}); give another seed for new ones",
            spec.out.display(),
            spec.episodes,
            driver,
            suite.name,
            spec.seed
        ));
    }
}

fn recorder(run: &mut EvalRun) -> bevy_ecs::prelude::Mut<'_, Recorder> {
    run.app_mut().world_mut().resource_mut::<Recorder>()
}
