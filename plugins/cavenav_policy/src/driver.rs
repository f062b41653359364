//! The autonomous mode: a trained [`PolicyNet`] picks the action of every agent it drives
//! (driver [`POLICY`], marker [`PolicyDriven`]), from that agent's own observation features: the ones the
//! model's config names in its `inputs` (the paper's camera image and LiDAR scan by default, or
//! any sensor plugin's), read through the App's [`ObservationFeatures`].
//!
//! Each tick, the agents of running episodes are sorted by environment slot and cut into
//! chunks of [`PolicyDriverSettings::chunk_size`]; each chunk is one batched forward pass, and
//! each agent takes its most probable action (the paper's "top predicted action"; the lowest
//! label on ties). An agent's decision depends on its own observation only: from two samples up,
//! the network's per-sample output does not depend on the batch it is computed in, and a lone
//! sample is computed as two copies of itself (see [`PolicyModel::probabilities`]; tested bit
//! for bit), so results are the same whatever the number of environments, running episodes or
//! threads.

use std::sync::Arc;

use bevy_app::{App, Plugin};
use bevy_ecs::prelude::*;
use bevy_ecs::system::SystemState;
use cavenav_core::{
    Action, Agent, DriverAppExt, Environment, Episode, EpisodeStatus, FeatureSpec, FeatureValue, InEnv,
    ObservationFeatures, Preset, SensorReadback, SimTick, TickSystems,
};

use crate::input::argmax;
use crate::{ImageData, InputBatch, InputRows, PolicyError, PolicyNet};

/// The driver name of a trained network.
pub const POLICY: &str = "policy";

/// Marks the agents a trained network drives (driver [`POLICY`]).
#[derive(Component, Clone, Copy, Debug, Default)]
pub struct PolicyDriven;

/// The system set of [`PolicyDriverPlugin`], inside [`TickSystems::Decide`].
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PolicySystems;

/// Number of past actions the oscillation nudge looks at.
pub const NUDGE_WINDOW: usize = 4;

/// Why a network cannot drive in an App.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolicyDriverError {
    /// The network's inputs or outputs do not fit the preset's sensors and actions.
    #[error(
        "model `{model}` does not fit preset `{preset}`: {}",
        .mismatches.join("; ")
    )]
    Mismatch {
        /// The model config's name.
        model: String,
        /// The preset's name.
        preset: String,
        /// One entry per differing quantity: `what: model X, preset Y`.
        mismatches: Vec<String>,
    },
    /// The network reads a feature that no sensor of the App provides.
    #[error(
        "model `{model}` reads the observation feature `{feature}`, which no sensor of this App provides \
         (it has: {}); add the plugin of the sensor that registers `{feature}`",
        .available.join(", ")
    )]
    MissingFeature {
        /// The model config's name.
        model: String,
        /// The feature the model reads.
        feature: String,
        /// The App's features, in order.
        available: Vec<String>,
    },
}

impl PolicyDriverError {
    /// `net` reads `feature`, which `features` lack.
    fn missing_feature(net: &PolicyNet, feature: &str, features: &ObservationFeatures) -> Self {
        Self::MissingFeature {
            model: net.config().name.clone(),
            feature: feature.to_string(),
            available: features.specs().map(|s| s.name.clone()).collect(),
        }
    }
}

/// The network that drives the [`PolicyDriven`] agents: read-only, shared (cloning it clones
/// an `Arc`), so many Apps can use one loaded model.
///
/// Built with [`PolicyModel::new`] (the built-in sensors of a preset) or
/// [`PolicyModel::for_features`] (an App's sensors, plugins included), which check that the App
/// provides every feature the network reads. Insert it as a resource; replacing it (loading
/// another model) takes effect next tick.
#[derive(Resource, Clone, Debug)]
pub struct PolicyModel {
    net: Arc<PolicyNet>,
}

impl PolicyModel {
    /// Wraps `net` after checking that the built-in sensors of `preset` feed it
    /// ([`check_fits`]): camera width, height and 3 channels, LiDAR rays, 3 actions, the
    /// normalisers it was trained with, and no feature beyond `camera` and `lidar` (a model
    /// that reads a sensor plugin's feature needs [`PolicyModel::for_features`]). The error
    /// lists every mismatch, or names the missing feature.
    pub fn new(net: impl Into<Arc<PolicyNet>>, preset: &Preset) -> Result<Self, PolicyDriverError> {
        let net = net.into();
        check_fits(&net, preset)?;
        Ok(Self { net })
    }

    /// Wraps `net` after checking it against the features of an App (its
    /// [`ObservationFeatures`], built-in and plugins' alike; see [`check_features`]); `preset`
    /// names the settings in errors.
    pub fn for_features(
        net: impl Into<Arc<PolicyNet>>,
        features: &ObservationFeatures,
        preset: &Preset,
    ) -> Result<Self, PolicyDriverError> {
        let net = net.into();
        check_features(&net, features, &preset.name)?;
        Ok(Self { net })
    }

    /// The network.
    pub fn net(&self) -> &PolicyNet {
        &self.net
    }

    /// Action probabilities `[B, actions]` (row-major) of a batch: [`PolicyNet::predict`],
    /// made independent of the batch. A batch of one sample is computed as two copies of it:
    /// the `gemm` crate multiplies a single row by a matrix with its matrix-vector kernel, which
    /// sums in another order than its matrix-matrix kernels, so the last bit of a probability
    /// would otherwise change with the number of agents deciding together. From two rows up,
    /// each row's result depends on that row only (tested).
    pub fn probabilities(&self, batch: &InputBatch<'_>) -> Result<Vec<f32>, PolicyError> {
        let c = self.net.config();
        let image_len = c.image_height * c.image_width * c.image_channels;
        if batch.lidar.len() != c.vector_inputs() || batch.images.len() != image_len {
            // Not one sample: several, or a malformed batch that `predict` reports as such.
            return Ok(self.net.predict(batch)?.as_slice().to_vec());
        }
        let lidar = [batch.lidar, batch.lidar].concat();
        let two = match batch.images {
            ImageData::U8(px) => {
                let images = [px, px].concat();
                self.net.predict(&InputBatch { images: ImageData::U8(&images), lidar: &lidar })
            }
            ImageData::F32(px) => {
                let images = [px, px].concat();
                self.net.predict(&InputBatch { images: ImageData::F32(&images), lidar: &lidar })
            }
        }?;
        Ok(two.row(0).to_vec())
    }

    /// The most probable action of each sample of a batch (the lowest label on ties), from
    /// [`PolicyModel::probabilities`].
    pub fn top_actions(&self, batch: &InputBatch<'_>) -> Result<Vec<Action>, PolicyError> {
        let actions = self.net.config().actions;
        let probs = self.probabilities(batch)?;
        Ok(probs
            .chunks_exact(actions)
            // `actions == 3` was checked against the preset, so every label is an action.
            .map(|row| Action::from_label(argmax(row) as u8).unwrap_or_default())
            .collect())
    }
}

/// Checks that the built-in sensors of `preset` can feed `net` and that it writes the
/// preset's actions: [`check_features`] against `ObservationFeatures::builtin(preset)`.
pub fn check_fits(net: &PolicyNet, preset: &Preset) -> Result<(), PolicyDriverError> {
    check_features(net, &ObservationFeatures::builtin(preset), &preset.name)
}

/// Checks that `features` (an App's) provide every feature `net` reads, with the shape, dtype,
/// kind and normaliser the network was trained on, and that it writes 3 actions. A missing
/// feature is [`PolicyDriverError::MissingFeature`]; other differences are listed in
/// [`PolicyDriverError::Mismatch`] (`camera width: model 8, preset 64`, `LiDAR rays: ...`,
/// `` `beacon` shape: ... ``). `preset` names the settings in the error.
pub fn check_features(net: &PolicyNet, features: &ObservationFeatures, preset: &str) -> Result<(), PolicyDriverError> {
    let c = net.config();
    let mut mismatches = Vec::new();
    let mut compare = |what: String, model: String, preset: String| {
        if model != preset {
            mismatches.push(format!("{what}: model {model}, preset {preset}"));
        }
    };
    for spec in net.inputs().specs() {
        let Some(have) = features.get(&spec.name) else {
            return Err(PolicyDriverError::missing_feature(net, &spec.name, features));
        };
        compare_specs(spec, have, &mut compare);
    }
    compare("actions".into(), c.actions.to_string(), Action::ALL.len().to_string());
    if mismatches.is_empty() {
        Ok(())
    } else {
        Err(PolicyDriverError::Mismatch { model: c.name.clone(), preset: preset.to_string(), mismatches })
    }
}

/// Compares the spec a model reads with the one the App has, worded per feature: the camera's
/// and the LiDAR's as their settings, any other by field.
fn compare_specs(model: &FeatureSpec, have: &FeatureSpec, compare: &mut impl FnMut(String, String, String)) {
    let axis = |shape: &[usize], i: usize| shape.get(i).map_or("-".to_string(), usize::to_string);
    match model.name.as_str() {
        "camera" => {
            for (what, i) in [("camera width", 1), ("camera height", 0), ("image channels", 2)] {
                compare(what.into(), axis(&model.shape, i), axis(&have.shape, i));
            }
            compare("camera divisor".into(), model.normaliser.to_string(), have.normaliser.to_string());
        }
        "lidar" => {
            compare("LiDAR rays".into(), axis(&model.shape, 0), axis(&have.shape, 0));
            compare("LiDAR divisor".into(), model.normaliser.to_string(), have.normaliser.to_string());
        }
        name => {
            compare(format!("`{name}` shape"), format!("{:?}", model.shape), format!("{:?}", have.shape));
            compare(format!("`{name}` normaliser"), model.normaliser.to_string(), have.normaliser.to_string());
        }
    }
    compare(format!("`{}` dtype", model.name), model.dtype.name().into(), have.dtype.name().into());
    compare(format!("`{}` kind", model.name), format!("{:?}", model.kind), format!("{:?}", have.kind));
}

/// How the policy driver runs.
#[derive(Resource, Clone, Debug, PartialEq, Eq)]
pub struct PolicyDriverSettings {
    /// Samples per forward pass (at least 1; the network is fastest at batches of 64 or less).
    /// Only speed depends on it, never the actions.
    pub chunk_size: usize,
    /// The authors' evaluator's fix for dithering: when the last [`NUDGE_WINDOW`] applied actions
    /// alternate between the two turns (left, right, left, right, or the other way round), the
    /// agent moves forward instead of following the network. Off by default: it is not the
    /// network's behaviour. Needs `episode.oscillation_window >= 4` (the history it reads is
    /// [`Episode::recent_actions`]).
    pub nudge_oscillation: bool,
}

impl Default for PolicyDriverSettings {
    fn default() -> Self {
        Self { chunk_size: 64, nudge_oscillation: false }
    }
}

/// Adds the policy driver. The caller inserts a [`PolicyModel`] (before or after the plugin).
///
/// Resources: [`PolicyDriverSettings`] (this plugin's `settings`), [`ObservationFeatures`]
/// (the built-in ones, if absent).
///
/// Registers the driver [`POLICY`] (marker [`PolicyDriven`]; it reads both sensors).
///
/// Systems, in [`SimTick`], in [`PolicySystems`] (inside [`TickSystems::Decide`]):
/// - [`decide_policy`]: writes the `Action` of every [`PolicyDriven`] agent whose episode is
///   running: one batched forward pass per chunk of agents, the most probable action each.
///
/// At `finish`, a model that does not fit the App's features is logged as an error.
#[derive(Clone, Debug, Default)]
pub struct PolicyDriverPlugin {
    /// How the driver runs.
    pub settings: PolicyDriverSettings,
}

impl Plugin for PolicyDriverPlugin {
    fn build(&self, app: &mut App) {
        ObservationFeatures::init(app.world_mut());
        app.insert_resource(self.settings.clone());
        app.add_driver::<PolicyDriven>(POLICY, SensorReadback::BOTH);
        app.configure_sets(SimTick, PolicySystems.in_set(TickSystems::Decide));
        app.add_systems(SimTick, decide_policy.in_set(PolicySystems));
    }

    fn finish(&self, app: &mut App) {
        let world = app.world();
        let Some(preset) = world.get_resource::<Preset>() else {
            return;
        };
        if let (Some(model), Some(features)) =
            (world.get_resource::<PolicyModel>(), world.get_resource::<ObservationFeatures>())
            && let Err(e) = check_features(model.net(), features, &preset.name)
        {
            tracing::error!("policy driver: {e}");
        }
        if self.settings.nudge_oscillation && (preset.episode.oscillation_window as usize) < NUDGE_WINDOW {
            tracing::warn!(
                "policy driver: the oscillation nudge needs episode.oscillation_window >= {NUDGE_WINDOW} \
                 (it is {}); it will never fire",
                preset.episode.oscillation_window
            );
        }
    }
}

/// Whether the last [`NUDGE_WINDOW`] actions of `recent` (oldest first) alternate between left
/// and right turns.
pub fn alternates_turns(recent: &[Action]) -> bool {
    let Some(tail) = recent.len().checked_sub(NUDGE_WINDOW).map(|start| &recent[start..]) else {
        return false;
    };
    tail.iter().all(|a| *a != Action::Forward) && tail.windows(2).all(|w| w[0] != w[1])
}

/// Reused buffers of [`decide_policy`].
#[derive(Default)]
pub struct PolicyScratch {
    agents: Vec<(u32, Entity)>,
    batch: Vec<Entity>,
    rows: Option<InputRows>,
    decisions: Vec<(Entity, Action)>,
    problem_logged: bool,
}

/// What [`decide_policy`] reads of agents and environments.
type DecideState = SystemState<(
    Query<'static, 'static, (Entity, &'static InEnv, &'static Action), (With<Agent>, With<PolicyDriven>)>,
    Query<'static, 'static, (&'static Environment, &'static Episode)>,
)>;

/// Writes the network's most probable action for every [`PolicyDriven`] agent whose
/// episode is running, in chunks of [`PolicyDriverSettings::chunk_size`] agents (by
/// environment slot), one forward pass per chunk. Each agent's input is made from the
/// features the model reads, extracted through [`ObservationFeatures`] and laid out by the
/// network's [`crate::InputLayout`]. With the nudge on, an agent whose last four actions
/// alternate left/right moves forward instead. With the contact guard on (and a [`Preset`] to
/// read the sensors by), a forward step onto a wall the agent sees becomes a turn away.
///
/// Without a [`PolicyModel`], when the App lacks a feature the model reads, or when an agent's
/// reading does not have the feature's shape, the actions concerned are left unchanged and the
/// problem is logged once as an error. Exclusive: feature extractors read whole agent entities.
pub fn decide_policy(world: &mut World, state: &mut DecideState, mut scratch: Local<PolicyScratch>) {
    let scratch = &mut *scratch;
    scratch.decisions.clear();
    {
        let world: &World = world;
        let Ok((agents, episodes)) = state.get(world) else { return };
        decide_in(world, &agents, &episodes, scratch);
    }
    for &(entity, next) in &scratch.decisions {
        if let Some(mut action) = world.get_mut::<Action>(entity)
            && *action != next
        {
            *action = next;
        }
    }
}

/// The read-only part of [`decide_policy`]: fills `scratch.decisions`.
#[allow(clippy::type_complexity)]
fn decide_in(
    world: &World,
    agents: &Query<(Entity, &InEnv, &Action), (With<Agent>, With<PolicyDriven>)>,
    episodes: &Query<(&Environment, &Episode)>,
    scratch: &mut PolicyScratch,
) {
    scratch.agents.clear();
    scratch.agents.extend(agents.iter().filter_map(|(entity, in_env, _)| {
        let (env, episode) = episodes.get(in_env.0).ok()?;
        (episode.status == EpisodeStatus::Running).then_some((env.slot, entity))
    }));
    if scratch.agents.is_empty() {
        return;
    }
    let Some(model) = world.get_resource::<PolicyModel>() else {
        log_once(&mut scratch.problem_logged, || {
            "policy driver: agents are policy-driven but no PolicyModel resource is present; \
             their actions are left unchanged"
                .to_string()
        });
        return;
    };
    let net = model.net();
    let layout = net.inputs();
    let Some(features) = world.get_resource::<ObservationFeatures>() else {
        log_once(&mut scratch.problem_logged, || {
            "policy driver: the App has no ObservationFeatures resource; actions left unchanged".to_string()
        });
        return;
    };
    let indices: Result<Vec<usize>, String> =
        layout.specs().iter().map(|spec| features.index_of(&spec.name).ok_or_else(|| spec.name.clone())).collect();
    let indices = match indices {
        Ok(indices) => indices,
        Err(feature) => {
            log_once(&mut scratch.problem_logged, || {
                let e = PolicyDriverError::missing_feature(net, &feature, features);
                format!("policy driver: {e}; actions left unchanged")
            });
            return;
        }
    };
    let settings = world.get_resource::<PolicyDriverSettings>().cloned().unwrap_or_default();
    // Slot order: chunk composition is fixed by the plan, not by the ECS storage order.
    scratch.agents.sort_unstable();
    let rows = match &mut scratch.rows {
        Some(rows) if rows.fits(layout) => rows,
        slot => slot.insert(InputRows::new(layout)),
    };
    let mut values: Vec<FeatureValue<'_>> = Vec::with_capacity(indices.len());
    let chunk_size = settings.chunk_size.max(1);
    for chunk in scratch.agents.chunks(chunk_size) {
        rows.clear();
        scratch.batch.clear();
        for &(slot, entity) in chunk {
            let Ok((_, _, previous)) = agents.get(entity) else {
                continue;
            };
            let agent = world.entity(entity);
            values.clear();
            let read = indices.iter().try_for_each(|&i| {
                let value = features.extract(i, agent).ok_or("no such feature")?;
                values.push(value.map_err(|e| e.to_string())?);
                Ok::<(), String>(())
            });
            // The Action component still holds last tick's action: this system writes it.
            let pushed = read.and_then(|()| layout.push(rows, &values, *previous).map_err(|e| e.to_string()));
            if let Err(e) = pushed {
                log_once(&mut scratch.problem_logged, || {
                    format!(
                        "policy driver: the agent of environment {slot} cannot feed model `{}`: {e}; \
                         its action is left unchanged",
                        net.config().name
                    )
                });
                continue;
            }
            scratch.batch.push(entity);
        }
        if scratch.batch.is_empty() {
            continue;
        }
        let top = match model.top_actions(&rows.batch()) {
            Ok(top) => top,
            Err(e) => {
                log_once(&mut scratch.problem_logged, || {
                    format!("policy driver: the forward pass failed: {e}; actions left unchanged")
                });
                continue;
            }
        };
        for (&entity, &predicted) in scratch.batch.iter().zip(&top) {
            let Ok((_, in_env, _)) = agents.get(entity) else {
                continue;
            };
            let nudge = settings.nudge_oscillation
                && episodes.get(in_env.0).is_ok_and(|(_, e)| alternates_turns(&e.recent_actions));
            let next = if nudge { Action::Forward } else { predicted };
            scratch.decisions.push((entity, next));
        }
    }
}

fn log_once(logged: &mut bool, message: impl FnOnce() -> String) {
    if !*logged {
        *logged = true;
        tracing::error!("{}", message());
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ModelConfig, Predictions};
    use cavenav_core::{Camera, CorePlugin, Dtype, FeatureKind, Lidar, SensorAppExt};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A network small enough for unit tests whose fusion layer still reads more than one of
    /// the dense op's 2048-row chunks: one conv layer of 48 filters on an 8 x 6 image gives
    /// 2304 image features.
    fn small_config() -> ModelConfig {
        ModelConfig {
            name: "small".into(),
            image_height: 6,
            image_width: 8,
            lidar_rays: 5,
            conv_filters: vec![48],
            conv_kernel: 3,
            lidar_widths: vec![7],
            head_widths: vec![9],
            ..ModelConfig::paper()
        }
    }

    fn small_preset() -> Preset {
        let mut preset = Preset::paper();
        preset.name = "small".into();
        preset.camera.width = 8;
        preset.camera.height = 6;
        preset.lidar.rays = 5;
        preset
    }

    /// A random observation of the small preset's shapes.
    fn observation(rng: &mut ChaCha8Rng) -> (Lidar, Camera) {
        let ranges = (0..5).map(|_| rng.random_range(0.0f32..12.4)).collect();
        let pixels = (0..8 * 6 * 3).map(|_| rng.random::<u8>()).collect();
        (Lidar { ranges, hit_goal: vec![false; 5] }, Camera { width: 8, height: 6, pixels })
    }

    /// The network's probabilities for one observation, predicted alone.
    fn predict_one(net: &PolicyNet, lidar: &Lidar, camera: &Camera) -> Predictions {
        let mut scan = lidar.ranges.clone();
        net.normalization().normalize_lidar(&mut scan);
        net.predict(&InputBatch { images: ImageData::U8(&camera.pixels), lidar: &scan }).unwrap()
    }

    fn test_app(net: &PolicyNet, settings: PolicyDriverSettings) -> App {
        let mut app = App::new();
        let preset = small_preset();
        app.insert_resource(PolicyModel::new(net.clone(), &preset).unwrap());
        app.insert_resource(preset);
        app.add_plugins((CorePlugin, PolicyDriverPlugin { settings }));
        app.finish();
        app
    }

    /// Spawns an environment with a running episode and its agent; returns the agent.
    fn spawn_agent(app: &mut App, slot: u32, obs: (Lidar, Camera)) -> Entity {
        let episode = Episode { status: EpisodeStatus::Running, max_steps: 100, ..Default::default() };
        let env = app.world_mut().spawn((Environment { slot }, episode)).id();
        let (lidar, camera) = obs;
        app.world_mut().spawn((Agent, InEnv(env), PolicyDriven, lidar, camera, Action::Left)).id()
    }

    fn tick(app: &mut App) {
        app.world_mut().run_schedule(SimTick);
    }

    #[test]
    fn a_model_that_does_not_fit_the_preset_is_refused_with_every_mismatch() {
        let net = PolicyNet::init(&ModelConfig { lidar_rays: 10, ..small_config() }, 1).unwrap();
        let mut preset = small_preset();
        preset.lidar.normaliser = 20.0;
        let err = PolicyModel::new(net, &preset).unwrap_err();
        let PolicyDriverError::Mismatch { model, mismatches, .. } = &err else { panic!("{err}") };
        assert_eq!(model, "small");
        assert_eq!(mismatches, &["LiDAR rays: model 10, preset 5", "LiDAR divisor: model 13.3, preset 20"]);
        let text = err.to_string();
        assert!(text.contains("preset `small`") && text.contains("LiDAR rays"), "{text}");
        let net = PolicyNet::init(&small_config(), 1).unwrap();
        assert!(PolicyModel::new(net.clone(), &small_preset()).is_ok());
        let e = PolicyModel::new(net, &Preset::paper()).unwrap_err().to_string();
        assert!(e.contains("camera width: model 8, preset 64"), "{e}");
        assert!(e.contains("camera height: model 6, preset 64"), "{e}");
    }

    #[test]
    fn only_strictly_alternating_turns_count_as_dithering() {
        use Action::*;
        assert!(alternates_turns(&[Left, Right, Left, Right]));
        assert!(alternates_turns(&[Forward, Right, Left, Right, Left]));
        assert!(!alternates_turns(&[Right, Left, Right]), "too short");
        assert!(!alternates_turns(&[Left, Right, Right, Left]));
        assert!(!alternates_turns(&[Left, Forward, Left, Right]));
        assert!(!alternates_turns(&[Left, Right, Left, Right, Forward]));
    }

    /// The bits of every sample's probabilities, predicted in batches of `size` taken in
    /// `order`, with the network's own `predict` or through the model.
    fn bits_in_batches(
        model: &PolicyModel,
        raw: bool,
        obs: &[(Lidar, Camera)],
        order: &[usize],
        size: usize,
    ) -> Vec<Vec<u32>> {
        let mut out = vec![Vec::new(); obs.len()];
        for chunk in order.chunks(size) {
            let images: Vec<u8> = chunk.iter().flat_map(|&i| obs[i].1.pixels.clone()).collect();
            let mut lidar: Vec<f32> = chunk.iter().flat_map(|&i| obs[i].0.ranges.clone()).collect();
            model.net().normalization().normalize_lidar(&mut lidar);
            let batch = InputBatch { images: ImageData::U8(&images), lidar: &lidar };
            let probs = if raw {
                model.net().predict(&batch).unwrap().as_slice().to_vec()
            } else {
                model.probabilities(&batch).unwrap()
            };
            for (row, &i) in chunk.iter().enumerate() {
                out[i] = probs[row * 3..row * 3 + 3].iter().map(|v| v.to_bits()).collect();
            }
        }
        out
    }

    /// Checks that each sample's probabilities are the same bits in batches of every size and
    /// order, and returns how many samples `PolicyNet::predict` alone changes.
    fn check_batch_independence(model: &PolicyModel, obs: &[(Lidar, Camera)], sizes: &[usize]) -> usize {
        let n = obs.len();
        let forward: Vec<usize> = (0..n).collect();
        let reversed: Vec<usize> = forward.iter().rev().copied().collect();
        let reference = bits_in_batches(model, true, obs, &forward, n);
        for order in [&forward, &reversed] {
            for &size in sizes {
                let got = bits_in_batches(model, size == 1, obs, order, size);
                if size > 1 {
                    assert_eq!(got, reference, "PolicyNet::predict, batches of {size}");
                }
                let got = bits_in_batches(model, false, obs, order, size);
                assert_eq!(got, reference, "PolicyModel::probabilities, batches of {size}");
            }
        }
        let single = bits_in_batches(model, true, obs, &forward, 1);
        (0..n).filter(|&i| single[i] != reference[i]).count()
    }

    #[test]
    fn per_sample_predictions_do_not_depend_on_the_batch() {
        let net = PolicyNet::init(&small_config(), 3).unwrap();
        let model = PolicyModel::new(net, &small_preset()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let obs: Vec<_> = (0..67).map(|_| observation(&mut rng)).collect();
        let changed = check_batch_independence(&model, &obs, &[1, 2, 3, 5, 8, 16, 17, 33, 64, 66]);
        // Why `probabilities` pads single samples: gemm's matrix-vector kernel rounds otherwise.
        assert!(changed > 0, "batch-1 predictions now match; the padding could go");
    }

    #[test]
    fn paper_network_predictions_do_not_depend_on_the_batch() {
        let model = PolicyModel::new(PolicyNet::init(&ModelConfig::paper(), 9).unwrap(), &Preset::paper()).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let obs: Vec<(Lidar, Camera)> = (0..5)
            .map(|_| {
                let ranges = (0..20).map(|_| rng.random_range(0.0f32..12.4)).collect();
                let pixels = (0..64 * 64 * 3).map(|_| rng.random::<u8>()).collect();
                (Lidar { ranges, hit_goal: vec![false; 20] }, Camera { width: 64, height: 64, pixels })
            })
            .collect();
        check_batch_independence(&model, &obs, &[1, 2, 3]);
    }

    #[test]
    fn batched_decisions_equal_per_agent_predictions_whatever_the_chunk_size() {
        let net = PolicyNet::init(&small_config(), 5).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let obs: Vec<_> = (0..9).map(|_| observation(&mut rng)).collect();
        let expected: Vec<Action> =
            obs.iter().map(|(l, c)| Action::from_label(predict_one(&net, l, c).argmax(0) as u8).unwrap()).collect();
        // The random network must not answer the same for everyone, or the test proves little.
        assert!(expected.iter().any(|a| *a != expected[0]), "{expected:?}");
        for chunk_size in [1, 4, 64] {
            let mut app = test_app(&net, PolicyDriverSettings { chunk_size, ..Default::default() });
            // Spawned in reverse slot order: decisions must not depend on storage order.
            let agents: Vec<Entity> = (0..obs.len())
                .rev()
                .map(|i| spawn_agent(&mut app, i as u32, obs[i].clone()))
                .collect::<Vec<_>>()
                .into_iter()
                .rev()
                .collect();
            // Tick 1: every agent takes its own top action.
            tick(&mut app);
            for (i, &agent) in agents.iter().enumerate() {
                let action = *app.world().get::<Action>(agent).unwrap();
                assert_eq!(action, expected[i], "agent {i}, chunk size {chunk_size}");
            }
        }
    }

    #[test]
    fn other_drivers_and_ended_episodes_are_left_alone() {
        let net = PolicyNet::init(&small_config(), 5).unwrap();
        let mut app = test_app(&net, PolicyDriverSettings::default());
        let mut rng = ChaCha8Rng::seed_from_u64(4);
        // Observations whose top action is not the agents' initial `Left`.
        let obs = std::iter::repeat_with(|| observation(&mut rng))
            .find(|(l, c)| predict_one(&net, l, c).argmax(0) != Action::Left.label() as usize)
            .unwrap();
        let expert = spawn_agent(&mut app, 0, obs.clone());
        app.world_mut().entity_mut(expert).remove::<PolicyDriven>();
        let ended = spawn_agent(&mut app, 1, obs.clone());
        let env = app.world().get::<InEnv>(ended).unwrap().0;
        app.world_mut().get_mut::<Episode>(env).unwrap().status = EpisodeStatus::Ended;
        let running = spawn_agent(&mut app, 2, obs);
        tick(&mut app);
        assert_eq!(*app.world().get::<Action>(expert).unwrap(), Action::Left);
        assert_eq!(*app.world().get::<Action>(ended).unwrap(), Action::Left);
        assert_ne!(*app.world().get::<Action>(running).unwrap(), Action::Left);
    }

    #[test]
    fn the_nudge_breaks_left_right_dithering_only_when_enabled() {
        use Action::*;
        let net = PolicyNet::init(&small_config(), 5).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(6);
        // An observation the network answers with a turn.
        let obs = std::iter::repeat_with(|| observation(&mut rng))
            .find(|(l, c)| predict_one(&net, l, c).argmax(0) != Forward.label() as usize)
            .unwrap();
        let top = Action::from_label(predict_one(&net, &obs.0, &obs.1).argmax(0) as u8).unwrap();
        for nudge in [false, true] {
            let settings = PolicyDriverSettings { nudge_oscillation: nudge, ..Default::default() };
            let mut app = test_app(&net, settings);
            let agent = spawn_agent(&mut app, 0, obs.clone());
            let env = app.world().get::<InEnv>(agent).unwrap().0;
            // Tick 1: history left, right, left, right -> forward with the nudge.
            app.world_mut().get_mut::<Episode>(env).unwrap().recent_actions = vec![Forward, Left, Right, Left, Right];
            tick(&mut app);
            let expected = if nudge { Forward } else { top };
            assert_eq!(*app.world().get::<Action>(agent).unwrap(), expected, "nudge {nudge}");
            // Tick 2: the history no longer alternates -> the network's choice again.
            app.world_mut().get_mut::<Episode>(env).unwrap().recent_actions = vec![Left, Right, Left, Right, Forward];
            tick(&mut app);
            assert_eq!(*app.world().get::<Action>(agent).unwrap(), top, "nudge {nudge}");
        }
    }

    #[test]
    fn without_a_model_or_with_wrong_sensors_actions_stay() {
        let net = PolicyNet::init(&small_config(), 5).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(8);
        let (lidar, camera) = observation(&mut rng);
        // No model: nothing happens, nothing panics.
        let mut app = App::new();
        app.insert_resource(small_preset());
        app.add_plugins((CorePlugin, PolicyDriverPlugin::default()));
        let agent = spawn_agent(&mut app, 0, (lidar.clone(), camera.clone()));
        tick(&mut app);
        assert_eq!(*app.world().get::<Action>(agent).unwrap(), Action::Left);
        // A camera of another size: that agent is skipped, the others still decide.
        let mut app = test_app(&net, PolicyDriverSettings::default());
        let small = Camera { width: 4, height: 6, pixels: vec![0; 4 * 6 * 3] };
        let odd = spawn_agent(&mut app, 0, (lidar.clone(), small));
        let good = spawn_agent(&mut app, 1, (lidar.clone(), camera.clone()));
        tick(&mut app);
        let top = Action::from_label(predict_one(&net, &lidar, &camera).argmax(0) as u8).unwrap();
        assert_eq!(*app.world().get::<Action>(odd).unwrap(), Action::Left);
        assert_eq!(*app.world().get::<Action>(good).unwrap(), top);
    }

    /// A third-party reading for the tests: two values per agent.
    #[derive(Component, Clone)]
    struct Extra([f32; 2]);

    fn extra_spec() -> FeatureSpec {
        FeatureSpec::new("extra", vec![2], Dtype::F32, FeatureKind::Vector, 4.0)
    }

    /// The small network reading `camera`, `lidar` and `extra`.
    fn extra_net() -> PolicyNet {
        let preset = small_preset();
        let mut features = ObservationFeatures::builtin(&preset);
        features.register(extra_spec(), |_| None).unwrap();
        let config = small_config().with_inputs(&["camera", "lidar", "extra"]);
        let (config, specs) = config.resolve(features.specs()).unwrap();
        assert_eq!(config.vector_inputs(), 5 + 2);
        let mut net = PolicyNet::init(&config, 5).unwrap();
        net.set_inputs(&specs).unwrap();
        net
    }

    #[test]
    fn a_model_reading_a_missing_feature_is_refused_by_name() {
        let net = extra_net();
        let err = PolicyModel::new(net.clone(), &small_preset()).unwrap_err();
        assert!(matches!(&err, PolicyDriverError::MissingFeature { feature, .. } if feature == "extra"), "{err}");
        let text = err.to_string();
        assert!(text.contains("`extra`") && text.contains("camera, lidar"), "{text}");
        let mut features = ObservationFeatures::builtin(&small_preset());
        let mut wrong = extra_spec();
        wrong.shape = vec![3];
        features.register(wrong, |_| None).unwrap();
        let err = PolicyModel::for_features(net, &features, &small_preset()).unwrap_err().to_string();
        assert!(err.contains("`extra` shape: model [2], preset [3]"), "{err}");
    }

    #[test]
    fn a_sensor_plugins_feature_reaches_the_network_through_the_registry() {
        let net = extra_net();
        let mut app = App::new();
        app.insert_resource(small_preset());
        app.add_plugins((CorePlugin, PolicyDriverPlugin::default()));
        app.add_observation_feature(extra_spec(), |agent| agent.get::<Extra>().map(|e| FeatureValue::F32(&e.0)))
            .unwrap();
        let features = app.world().resource::<ObservationFeatures>();
        let model = PolicyModel::for_features(net.clone(), features, &small_preset()).unwrap();
        app.insert_resource(model);
        app.finish();
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        // Two agents with the same camera and LiDAR but different extra readings: the
        // network's inputs differ only in `extra`, so the decisions follow it.
        let obs = observation(&mut rng);
        let expected = |extra: [f32; 2]| {
            let mut scan: Vec<f32> = obs.0.ranges.iter().map(|r| r / 13.3).collect();
            // The vector input: LiDAR / 13.3, then `extra` / 4 (no previous action in this config).
            scan.extend(extra.iter().map(|v| v / 4.0));
            net.predict(&InputBatch { images: ImageData::U8(&obs.1.pixels), lidar: &scan }).unwrap().argmax(0)
        };
        let readings: Vec<[f32; 2]> = (0..40).map(|i| [i as f32 * 100.0 - 2000.0, 2000.0 - i as f32 * 70.0]).collect();
        let agents: Vec<Entity> = readings
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let agent = spawn_agent(&mut app, i as u32, obs.clone());
                app.world_mut().entity_mut(agent).insert(Extra(*r));
                agent
            })
            .collect();
        tick(&mut app);
        let decided: Vec<usize> =
            agents.iter().map(|&a| app.world().get::<Action>(a).unwrap().label() as usize).collect();
        let wanted: Vec<usize> = readings.iter().map(|r| expected(*r)).collect();
        assert_eq!(decided, wanted);
        assert!(wanted.iter().any(|a| *a != wanted[0]), "the extra reading changes decisions: {wanted:?}");
    }
}
