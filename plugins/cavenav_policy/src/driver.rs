//! The autonomous mode: a trained [`PolicyNet`] picks the action of every agent whose
//! [`Driver`] is [`Driver::Policy`], from that agent's own camera image and LiDAR scan.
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
use cavenav_core::{
    Action, Agent, Camera, Driver, Environment, Episode, EpisodeStatus, InEnv, Lidar, Preset,
    SimTick, TickSystems,
};

use crate::input::argmax;
use crate::{ImageData, InputBatch, PolicyError, PolicyNet, push_previous_action};

/// Number of past actions the oscillation nudge looks at.
pub const NUDGE_WINDOW: usize = 4;

/// Why a network cannot drive under a preset.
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
}

/// The network that drives agents with [`Driver::Policy`]: read-only, shared (cloning it clones
/// an `Arc`), so many Apps can use one loaded model.
///
/// Built with [`PolicyModel::new`], which checks the network against the preset it will drive
/// under. Insert it as a resource; replacing it (loading another model) takes effect next tick.
#[derive(Resource, Clone, Debug)]
pub struct PolicyModel {
    net: Arc<PolicyNet>,
}

impl PolicyModel {
    /// Wraps `net` after checking that it fits `preset`: camera width, height and 3 channels,
    /// LiDAR rays, 3 actions, and that its LiDAR divisor is the preset's `lidar.normaliser`
    /// (the network is fed with its own normalisation; a different one means it was trained
    /// under other settings). The error lists every mismatch.
    pub fn new(net: impl Into<Arc<PolicyNet>>, preset: &Preset) -> Result<Self, PolicyDriverError> {
        let net = net.into();
        check_fits(&net, preset)?;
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
                self.net.predict(&InputBatch {
                    images: ImageData::U8(&images),
                    lidar: &lidar,
                })
            }
            ImageData::F32(px) => {
                let images = [px, px].concat();
                self.net.predict(&InputBatch {
                    images: ImageData::F32(&images),
                    lidar: &lidar,
                })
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

/// Checks that `net` can read the preset's sensors and write its actions (see [`PolicyModel::new`]).
pub fn check_fits(net: &PolicyNet, preset: &Preset) -> Result<(), PolicyDriverError> {
    let c = net.config();
    let n = net.normalization();
    let mut mismatches = Vec::new();
    let mut compare = |what: &str, model: String, preset: String| {
        if model != preset {
            mismatches.push(format!("{what}: model {model}, preset {preset}"));
        }
    };
    compare(
        "camera width",
        c.image_width.to_string(),
        preset.camera.width.to_string(),
    );
    compare(
        "camera height",
        c.image_height.to_string(),
        preset.camera.height.to_string(),
    );
    compare("image channels", c.image_channels.to_string(), "3".into());
    compare(
        "LiDAR rays",
        c.lidar_rays.to_string(),
        preset.lidar.rays.to_string(),
    );
    compare(
        "actions",
        c.actions.to_string(),
        Action::ALL.len().to_string(),
    );
    compare(
        "LiDAR divisor",
        n.lidar_divisor.to_string(),
        preset.lidar.normaliser.to_string(),
    );
    if mismatches.is_empty() {
        Ok(())
    } else {
        Err(PolicyDriverError::Mismatch {
            model: c.name.clone(),
            preset: preset.name.clone(),
            mismatches,
        })
    }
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
        Self {
            chunk_size: 64,
            nudge_oscillation: false,
        }
    }
}

/// Adds the policy driver. The caller inserts a [`PolicyModel`] (before or after the plugin).
///
/// Resources: [`PolicyDriverSettings`] (this plugin's `settings`).
///
/// Systems, in [`SimTick`], inside [`TickSystems::Decide`]:
/// - [`decide_policy`]: writes the `Action` of every agent with `Driver::Policy` whose episode is
///   running: one batched forward pass per chunk of agents, the most probable action each.
#[derive(Clone, Debug, Default)]
pub struct PolicyDriverPlugin {
    /// How the driver runs.
    pub settings: PolicyDriverSettings,
}

impl Plugin for PolicyDriverPlugin {
    fn build(&self, app: &mut App) {
        app.insert_resource(self.settings.clone());
        app.add_systems(SimTick, decide_policy.in_set(TickSystems::Decide));
    }

    fn finish(&self, app: &mut App) {
        let world = app.world();
        let Some(preset) = world.get_resource::<Preset>() else {
            return;
        };
        if let Some(model) = world.get_resource::<PolicyModel>()
            && let Err(e) = check_fits(model.net(), preset)
        {
            tracing::error!("policy driver: {e}");
        }
        if self.settings.nudge_oscillation
            && (preset.episode.oscillation_window as usize) < NUDGE_WINDOW
        {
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
    let Some(tail) = recent
        .len()
        .checked_sub(NUDGE_WINDOW)
        .map(|start| &recent[start..])
    else {
        return false;
    };
    tail.iter().all(|a| *a != Action::Forward) && tail.windows(2).all(|w| w[0] != w[1])
}

/// Reused buffers of [`decide_policy`].
#[derive(Default)]
pub struct PolicyScratch {
    agents: Vec<(u32, Entity)>,
    batch: Vec<Entity>,
    images: Vec<u8>,
    lidar: Vec<f32>,
    problem_logged: bool,
}

/// Writes the network's most probable action for every agent with [`Driver::Policy`] whose
/// episode is running, in chunks of [`PolicyDriverSettings::chunk_size`] agents (by
/// environment slot), one forward pass per chunk. With the nudge on, an agent whose last four
/// actions alternate left/right moves forward instead.
///
/// Without a [`PolicyModel`], or when an agent's sensors do not have the model's shapes, the
/// actions concerned are left unchanged and the problem is logged once as an error.
#[allow(clippy::type_complexity)]
pub fn decide_policy(
    model: Option<Res<PolicyModel>>,
    settings: Res<PolicyDriverSettings>,
    mut agents: Query<(Entity, &InEnv, &Driver, &Lidar, &Camera, &mut Action), With<Agent>>,
    episodes: Query<(&Environment, &Episode)>,
    mut scratch: Local<PolicyScratch>,
) {
    let scratch = &mut *scratch;
    scratch.agents.clear();
    scratch
        .agents
        .extend(agents.iter().filter_map(|(entity, in_env, driver, ..)| {
            let (env, episode) = episodes.get(in_env.0).ok()?;
            (*driver == Driver::Policy && episode.status == EpisodeStatus::Running)
                .then_some((env.slot, entity))
        }));
    if scratch.agents.is_empty() {
        return;
    }
    let Some(model) = model else {
        log_once(&mut scratch.problem_logged, || {
            "policy driver: agents use Driver::Policy but no PolicyModel resource is present; \
             their actions are left unchanged"
                .to_string()
        });
        return;
    };
    // Slot order: chunk composition is fixed by the plan, not by the ECS storage order.
    scratch.agents.sort_unstable();
    let net = model.net();
    let config = net.config();
    let image_len = config.image_height * config.image_width * config.image_channels;
    let rays = config.lidar_rays;
    let divisor = net.normalization().lidar_divisor;
    let chunk_size = settings.chunk_size.max(1);
    let mut start = 0;
    while start < scratch.agents.len() {
        let end = (start + chunk_size).min(scratch.agents.len());
        let chunk = &scratch.agents[start..end];
        start = end;
        scratch.images.clear();
        scratch.lidar.clear();
        scratch.batch.clear();
        for &(slot, entity) in chunk {
            let Ok((_, _, _, lidar, camera, previous)) = agents.get(entity) else {
                continue;
            };
            if camera.pixels.len() != image_len || lidar.ranges.len() != rays {
                log_once(&mut scratch.problem_logged, || {
                    format!(
                        "policy driver: the agent of environment {slot} senses a {}x{} image \
                         ({} bytes) and {} LiDAR rays; model `{}` reads {}x{}x{} and {rays}; \
                         its action is left unchanged",
                        camera.width,
                        camera.height,
                        camera.pixels.len(),
                        lidar.ranges.len(),
                        config.name,
                        config.image_width,
                        config.image_height,
                        config.image_channels,
                    )
                });
                continue;
            }
            scratch.images.extend_from_slice(&camera.pixels);
            scratch
                .lidar
                .extend(lidar.ranges.iter().map(|r| r / divisor));
            if config.previous_action {
                // The Action component still holds last tick's action: this system writes it.
                push_previous_action(&mut scratch.lidar, usize::from(previous.label()), config.actions);
            }
            scratch.batch.push(entity);
        }
        if scratch.batch.is_empty() {
            continue;
        }
        let input = InputBatch {
            images: ImageData::U8(&scratch.images),
            lidar: &scratch.lidar,
        };
        let top = match model.top_actions(&input) {
            Ok(top) => top,
            Err(e) => {
                log_once(&mut scratch.problem_logged, || {
                    format!("policy driver: the forward pass failed: {e}; actions left unchanged")
                });
                continue;
            }
        };
        for (&entity, &predicted) in scratch.batch.iter().zip(&top) {
            let Ok((_, in_env, _, _, _, mut action)) = agents.get_mut(entity) else {
                continue;
            };
            let nudge = settings.nudge_oscillation
                && episodes
                    .get(in_env.0)
                    .is_ok_and(|(_, e)| alternates_turns(&e.recent_actions));
            let next = if nudge { Action::Forward } else { predicted };
            if *action != next {
                *action = next;
            }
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
    use cavenav_core::CorePlugin;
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
        (
            Lidar {
                ranges,
                hit_goal: vec![false; 5],
            },
            Camera {
                width: 8,
                height: 6,
                pixels,
            },
        )
    }

    /// The network's probabilities for one observation, predicted alone.
    fn predict_one(net: &PolicyNet, lidar: &Lidar, camera: &Camera) -> Predictions {
        let mut scan = lidar.ranges.clone();
        net.normalization().normalize_lidar(&mut scan);
        net.predict(&InputBatch {
            images: ImageData::U8(&camera.pixels),
            lidar: &scan,
        })
        .unwrap()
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
    fn spawn_agent(app: &mut App, slot: u32, driver: Driver, obs: (Lidar, Camera)) -> Entity {
        let episode = Episode {
            status: EpisodeStatus::Running,
            max_steps: 100,
            ..Default::default()
        };
        let env = app.world_mut().spawn((Environment { slot }, episode)).id();
        let (lidar, camera) = obs;
        app.world_mut()
            .spawn((Agent, InEnv(env), driver, lidar, camera, Action::Left))
            .id()
    }

    fn tick(app: &mut App) {
        app.world_mut().run_schedule(SimTick);
    }

    #[test]
    fn a_model_that_does_not_fit_the_preset_is_refused_with_every_mismatch() {
        let net = PolicyNet::init(
            &ModelConfig {
                lidar_rays: 10,
                ..small_config()
            },
            1,
        )
        .unwrap();
        let mut preset = small_preset();
        preset.lidar.normaliser = 20.0;
        let err = PolicyModel::new(net, &preset).unwrap_err();
        let PolicyDriverError::Mismatch {
            model, mismatches, ..
        } = &err;
        assert_eq!(model, "small");
        assert_eq!(
            mismatches,
            &[
                "LiDAR rays: model 10, preset 5",
                "LiDAR divisor: model 13.3, preset 20"
            ]
        );
        let text = err.to_string();
        assert!(
            text.contains("preset `small`") && text.contains("LiDAR rays"),
            "{text}"
        );
        let net = PolicyNet::init(&small_config(), 1).unwrap();
        assert!(PolicyModel::new(net.clone(), &small_preset()).is_ok());
        let e = PolicyModel::new(net, &Preset::paper())
            .unwrap_err()
            .to_string();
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
            let images: Vec<u8> = chunk
                .iter()
                .flat_map(|&i| obs[i].1.pixels.clone())
                .collect();
            let mut lidar: Vec<f32> = chunk
                .iter()
                .flat_map(|&i| obs[i].0.ranges.clone())
                .collect();
            model.net().normalization().normalize_lidar(&mut lidar);
            let batch = InputBatch {
                images: ImageData::U8(&images),
                lidar: &lidar,
            };
            let probs = if raw {
                model.net().predict(&batch).unwrap().as_slice().to_vec()
            } else {
                model.probabilities(&batch).unwrap()
            };
            for (row, &i) in chunk.iter().enumerate() {
                out[i] = probs[row * 3..row * 3 + 3]
                    .iter()
                    .map(|v| v.to_bits())
                    .collect();
            }
        }
        out
    }

    /// Checks that each sample's probabilities are the same bits in batches of every size and
    /// order, and returns how many samples `PolicyNet::predict` alone changes.
    fn check_batch_independence(
        model: &PolicyModel,
        obs: &[(Lidar, Camera)],
        sizes: &[usize],
    ) -> usize {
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
                assert_eq!(
                    got, reference,
                    "PolicyModel::probabilities, batches of {size}"
                );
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
        assert!(
            changed > 0,
            "batch-1 predictions now match; the padding could go"
        );
    }

    #[test]
    fn paper_network_predictions_do_not_depend_on_the_batch() {
        let model = PolicyModel::new(
            PolicyNet::init(&ModelConfig::paper(), 9).unwrap(),
            &Preset::paper(),
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let obs: Vec<(Lidar, Camera)> = (0..5)
            .map(|_| {
                let ranges = (0..20).map(|_| rng.random_range(0.0f32..12.4)).collect();
                let pixels = (0..64 * 64 * 3).map(|_| rng.random::<u8>()).collect();
                (
                    Lidar {
                        ranges,
                        hit_goal: vec![false; 20],
                    },
                    Camera {
                        width: 64,
                        height: 64,
                        pixels,
                    },
                )
            })
            .collect();
        check_batch_independence(&model, &obs, &[1, 2, 3]);
    }

    #[test]
    fn batched_decisions_equal_per_agent_predictions_whatever_the_chunk_size() {
        let net = PolicyNet::init(&small_config(), 5).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let obs: Vec<_> = (0..9).map(|_| observation(&mut rng)).collect();
        let expected: Vec<Action> = obs
            .iter()
            .map(|(l, c)| Action::from_label(predict_one(&net, l, c).argmax(0) as u8).unwrap())
            .collect();
        // The random network must not answer the same for everyone, or the test proves little.
        assert!(expected.iter().any(|a| *a != expected[0]), "{expected:?}");
        for chunk_size in [1, 4, 64] {
            let mut app = test_app(
                &net,
                PolicyDriverSettings {
                    chunk_size,
                    ..Default::default()
                },
            );
            // Spawned in reverse slot order: decisions must not depend on storage order.
            let agents: Vec<Entity> = (0..obs.len())
                .rev()
                .map(|i| spawn_agent(&mut app, i as u32, Driver::Policy, obs[i].clone()))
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
        let expert = spawn_agent(&mut app, 0, Driver::Expert, obs.clone());
        let ended = spawn_agent(&mut app, 1, Driver::Policy, obs.clone());
        let env = app.world().get::<InEnv>(ended).unwrap().0;
        app.world_mut().get_mut::<Episode>(env).unwrap().status = EpisodeStatus::Ended;
        let running = spawn_agent(&mut app, 2, Driver::Policy, obs);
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
            let settings = PolicyDriverSettings {
                nudge_oscillation: nudge,
                ..Default::default()
            };
            let mut app = test_app(&net, settings);
            let agent = spawn_agent(&mut app, 0, Driver::Policy, obs.clone());
            let env = app.world().get::<InEnv>(agent).unwrap().0;
            // Tick 1: history left, right, left, right -> forward with the nudge.
            app.world_mut()
                .get_mut::<Episode>(env)
                .unwrap()
                .recent_actions = vec![Forward, Left, Right, Left, Right];
            tick(&mut app);
            let expected = if nudge { Forward } else { top };
            assert_eq!(
                *app.world().get::<Action>(agent).unwrap(),
                expected,
                "nudge {nudge}"
            );
            // Tick 2: the history no longer alternates -> the network's choice again.
            app.world_mut()
                .get_mut::<Episode>(env)
                .unwrap()
                .recent_actions = vec![Left, Right, Left, Right, Forward];
            tick(&mut app);
            assert_eq!(
                *app.world().get::<Action>(agent).unwrap(),
                top,
                "nudge {nudge}"
            );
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
        let agent = spawn_agent(&mut app, 0, Driver::Policy, (lidar.clone(), camera.clone()));
        tick(&mut app);
        assert_eq!(*app.world().get::<Action>(agent).unwrap(), Action::Left);
        // A camera of another size: that agent is skipped, the others still decide.
        let mut app = test_app(&net, PolicyDriverSettings::default());
        let small = Camera {
            width: 4,
            height: 6,
            pixels: vec![0; 4 * 6 * 3],
        };
        let odd = spawn_agent(&mut app, 0, Driver::Policy, (lidar.clone(), small));
        let good = spawn_agent(&mut app, 1, Driver::Policy, (lidar.clone(), camera.clone()));
        tick(&mut app);
        let top = Action::from_label(predict_one(&net, &lidar, &camera).argmax(0) as u8).unwrap();
        assert_eq!(*app.world().get::<Action>(odd).unwrap(), Action::Left);
        assert_eq!(*app.world().get::<Action>(good).unwrap(), top);
    }
}
