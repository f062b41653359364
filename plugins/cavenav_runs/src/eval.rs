//! Monte-Carlo evaluation: a driver over suites of episodes, into an [`EvalReport`].

use bevy_app::App;
use cavenav_core::{ObservationFeatures, Preset, Progress};
use cavenav_drivers::{ContactGuard, ContactGuardPlugin};
use cavenav_policy::{Checkpoint, PolicyDriven, PolicyDriverPlugin, PolicyDriverSettings, PolicyModel};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use crate::error::{bail, ensure, io};
use crate::report::{EvalReport, PolicyInfo, Shard, SuiteReport, REPORT_SCHEMA};
use crate::sim::{EvalRun, RunSpec};
use crate::{assets, sensors, suites, Context, Result, SensorChoice};

/// The suites an evaluation runs unless told otherwise: the paper's three maps, its Monte
/// Carlo on fresh winding maps, and caves.
pub const DEFAULT_SUITES: [&str; 5] = ["test1", "test2", "test3", "random", "caves"];

/// Who drives a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DriverChoice {
    /// The scripted expert (sees only its own sensors): the paper's teacher.
    #[default]
    Expert,
    /// The planner that knows the map and the goal: the ceiling.
    Oracle,
    /// A trained network (`model`), from the agent's own camera and LiDAR.
    Policy,
    /// The exploring expert: frontier exploration on the agent's map memory (beyond the paper).
    Explorer,
}

impl DriverChoice {
    /// Its driver name, as in reports and datasets.
    pub fn name(self) -> &'static str {
        match self {
            DriverChoice::Expert => cavenav_drivers::EXPERT,
            DriverChoice::Oracle => cavenav_drivers::ORACLE,
            DriverChoice::Policy => cavenav_policy::POLICY,
            DriverChoice::Explorer => cavenav_memory::EXPLORER,
        }
    }

    /// Adds the plugins the driver needs beyond the headless ones (the exploring expert and
    /// its map memory; a policy's are added with its model).
    pub(crate) fn add_to(self, app: &mut App) {
        if self == DriverChoice::Explorer {
            app.add_plugins(cavenav_memory::ExplorerPlugin);
        }
    }
}

/// A network that drives a run: the model, the policy driver, and the rules under it.
#[derive(Clone)]
pub(crate) struct Policy {
    model: PolicyModel,
    plugin: PolicyDriverPlugin,
    contact_guard: bool,
}

impl Policy {
    /// Whether the network reads the map memory.
    pub(crate) fn reads_memory(&self) -> bool {
        reads_memory(self.model.net())
    }

    /// Adds the map memory when the network reads it.
    pub(crate) fn add_memory_to(&self, app: &mut App) {
        add_memory(app, self.reads_memory());
    }

    /// Adds the model, the policy driver, the memory when the network reads it and (when
    /// asked for) the contact guard under it.
    pub(crate) fn add_to(&self, app: &mut App) {
        self.add_memory_to(app);
        app.insert_resource(self.model.clone());
        app.add_plugins(self.plugin.clone());
        if self.contact_guard {
            app.add_plugins(ContactGuardPlugin);
            app.register_required_components::<PolicyDriven, ContactGuard>();
        }
    }
}

/// The policy driver's rules beyond the network, for runs where a policy drives.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Reflexes {
    /// Move forward whenever the last four actions alternate left and right, as the authors'
    /// evaluator does. Off by default.
    pub nudge_oscillation: bool,
    /// The scripted expert's contact guard as a reflex under the network: a forward step that
    /// would bring the body (0.1 cells wider) onto a wall, as the sensors show it, becomes a
    /// turn away from it. On by default (the paper's networks drove without it).
    pub contact_guard: bool,
}

impl Default for Reflexes {
    fn default() -> Self {
        Self { nudge_oscillation: false, contact_guard: true }
    }
}

impl Reflexes {
    /// The network alone decides, as in the paper.
    pub const NONE: Self = Self { nudge_oscillation: false, contact_guard: false };

    /// The policy driver's settings with these rules.
    pub fn settings(self) -> PolicyDriverSettings {
        PolicyDriverSettings { nudge_oscillation: self.nudge_oscillation, ..Default::default() }
    }
}

/// An evaluation: who drives, on which suites, how many episodes, under which seed and preset.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EvalSpec {
    /// Who drives.
    pub driver: DriverChoice,
    /// The network that drives with [`DriverChoice::Policy`]: a checkpoint written by cavenav.
    pub model: Option<PathBuf>,
    /// The policy driver's rules (used only when a policy drives).
    pub reflexes: Reflexes,
    /// Suites: `test1`, `test2`, `test3`, `random`, `caves`, `approach`, or map files.
    pub suites: Vec<String>,
    /// Episodes per suite.
    pub episodes: u64,
    /// Environments simulated side by side (results do not depend on it).
    pub envs: u32,
    /// Master seed of the episodes.
    pub seed: u64,
    /// Preset: a built-in name (`paper`) or a TOML file.
    pub preset: String,
    /// Sensor backend (`None`: the preset's `sensors.backend`). The results are the same.
    pub sensors: Option<SensorChoice>,
    /// Run only this shard of the episodes (for a job array; `report::merge` joins them).
    pub shard: Option<Shard>,
}

impl Default for EvalSpec {
    fn default() -> Self {
        Self {
            driver: DriverChoice::Expert,
            model: None,
            reflexes: Reflexes::default(),
            suites: DEFAULT_SUITES.iter().map(|s| s.to_string()).collect(),
            episodes: 200,
            envs: 64,
            seed: 0,
            preset: "paper".into(),
            sensors: None,
            shard: None,
        }
    }
}

/// Runs the evaluation `spec` describes and returns its report. `progress` hears one task per
/// suite (its episodes).
pub fn evaluate(spec: &EvalSpec, progress: &dyn Progress) -> Result<EvalReport> {
    run_evaluation(spec, progress, None)
}

/// [`evaluate`], with `extend` adding plugins or resources to each suite's App (a sensor
/// plugin, a driver of your own) before its environments are spawned. A model is checked
/// against the features of that App, plugins' included.
pub fn evaluate_with(spec: &EvalSpec, progress: &dyn Progress, extend: &dyn Fn(&mut App)) -> Result<EvalReport> {
    run_evaluation(spec, progress, Some(extend))
}

fn run_evaluation(spec: &EvalSpec, progress: &dyn Progress, extend: Option<&dyn Fn(&mut App)>) -> Result<EvalReport> {
    ensure!(spec.episodes >= 1, "episodes must be at least 1");
    ensure!(spec.envs >= 1, "envs must be at least 1");
    let preset = assets::load_preset(&spec.preset)?;
    let backend = sensors::resolve(spec.sensors, &preset);
    sensors::check(backend, progress)?;
    let suites = suites::resolve_suites(&spec.suites, &preset)?;
    let driver = spec.driver.name();
    let policy = policy_plugin(spec.driver, spec.model.as_deref(), spec.reflexes, &preset, extend, progress)?;
    let policy_info = spec.model.as_deref().map(|path| policy_info(path, spec.reflexes)).transpose()?;
    let episodes = spec.shard.unwrap_or(Shard::WHOLE).episodes(spec.episodes);
    if let Some(shard) = spec.shard {
        progress.note(&format!("shard {shard}: {} of {} episodes per suite", episodes.len(), spec.episodes));
    }
    let mut reports = Vec::new();
    for suite in suites {
        let (name, max_steps) = (suite.name.clone(), suite.max_steps);
        if episodes.is_empty() {
            reports.push(SuiteReport::new(&name, max_steps, Vec::new()));
            continue;
        }
        progress.start(&format!("{driver} {}", suite.name), episodes.len() as u64);
        let run_spec = RunSpec {
            preset: preset.clone(),
            suite,
            seed: spec.seed,
            episodes: episodes.clone(),
            envs: spec.envs,
            driver: driver.to_string(),
        };
        let results = EvalRun::with_plugins(run_spec, |app| {
            sensors::add(app, backend);
            spec.driver.add_to(app);
            if let Some(extend) = extend {
                extend(app);
            }
            if let Some(policy) = &policy {
                policy.add_to(app);
            }
        })
        .and_then(|run| run.run(|done| progress.update(done as u64, None)))
        .map_err(|e| assets::under_preset(e, &spec.preset))?;
        progress.finish();
        reports.push(SuiteReport::new(&name, max_steps, results));
    }
    Ok(EvalReport {
        schema: REPORT_SCHEMA,
        driver: driver.into(),
        policy: policy_info,
        preset: preset.name.clone(),
        seed: spec.seed,
        episodes: spec.episodes,
        shard: spec.shard,
        suites: reports,
    })
}

/// What the report records of the network: file name, content hash, nudge and guard.
fn policy_info(path: &Path, reflexes: Reflexes) -> Result<PolicyInfo> {
    let bytes = cavenav_core::read_capped(path, cavenav_policy::MAX_CHECKPOINT_BYTES)
        .map_err(io(format!("cannot read model {}", path.display())))?;
    let hash = bytes.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3));
    Ok(PolicyInfo {
        checkpoint: path.file_name().map_or_else(|| path.display().to_string(), |n| n.to_string_lossy().into_owned()),
        checkpoint_fnv1a64: format!("{hash:016x}"),
        nudge_oscillation: reflexes.nudge_oscillation,
        contact_guard: reflexes.contact_guard,
    })
}

/// The model and driver plugin of a policy run (`None` for other drivers, which must not be
/// given a model or the oscillation nudge).
pub(crate) fn policy_plugin(
    driver: DriverChoice,
    model: Option<&Path>,
    reflexes: Reflexes,
    preset: &Preset,
    extend: Option<&dyn Fn(&mut App)>,
    progress: &dyn Progress,
) -> Result<Option<Policy>> {
    let Some(path) = model else {
        ensure!(driver != DriverChoice::Policy, "the policy driver needs a model (a checkpoint file)");
        ensure!(!reflexes.nudge_oscillation, "the oscillation nudge is only used when a policy drives");
        return Ok(None);
    };
    if driver != DriverChoice::Policy {
        bail!("a model is only used when a policy drives (the driver is {})", driver.name());
    }
    let model = load_model(path, preset, extend, progress)?;
    let plugin = PolicyDriverPlugin { settings: reflexes.settings() };
    Ok(Some(Policy { model, plugin, contact_guard: reflexes.contact_guard }))
}

/// Loads a checkpoint once (the Apps of all suites share it) and checks it against the
/// preset's sensors, or against the features of an App that `extend` builds.
pub(crate) fn load_model(
    path: &Path,
    preset: &Preset,
    extend: Option<&dyn Fn(&mut App)>,
    progress: &dyn Progress,
) -> Result<PolicyModel> {
    let checkpoint = Checkpoint::load(path).context("cannot load the model checkpoint")?;
    let net = checkpoint.net;
    let summary = format!("`{}`, {} parameters", net.config().name, net.num_params());
    // A network that reads the map memory gets the memory plugin in its Apps.
    let reads_memory = reads_memory(&net);
    let model = match extend {
        None if !reads_memory => PolicyModel::new(net, preset),
        extend => {
            let with_memory = |app: &mut App| {
                add_memory(app, reads_memory);
                if let Some(extend) = extend {
                    extend(app);
                }
            };
            PolicyModel::for_features(net, &features_of(preset, &with_memory), preset)
        }
    };
    let model = model.with_context(|| format!("model {}", path.display()))?;
    progress.note(&format!("policy: {} ({summary})", path.display()));
    Ok(model)
}

/// Whether a network reads the map memory's feature.
fn reads_memory(net: &cavenav_policy::PolicyNet) -> bool {
    net.inputs().specs().iter().any(|spec| spec.name == cavenav_memory::FEATURE)
}

/// Adds the map memory to an App when `memory` (a network reads it).
fn add_memory(app: &mut App, memory: bool) {
    if memory && !app.is_plugin_added::<cavenav_memory::MemoryPlugin>() {
        app.add_plugins(cavenav_memory::MemoryPlugin);
    }
}

/// The observation features of an App with `preset` that `extend` adds plugins to: the
/// built-in ones, then every sensor plugin's.
pub(crate) fn features_of(preset: &Preset, extend: &dyn Fn(&mut App)) -> ObservationFeatures {
    let mut app = App::new();
    app.insert_resource(preset.clone());
    extend(&mut app);
    ObservationFeatures::init(app.world_mut());
    app.world_mut().remove_resource::<ObservationFeatures>().unwrap_or_else(|| ObservationFeatures::builtin(preset))
}
