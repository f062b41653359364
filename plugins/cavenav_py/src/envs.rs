//! `cavenav._cavenav.Envs`: N environments in one App, stepped with a numpy array of actions.
//! The Gymnasium classes (`cavenav.CaveEnv`, `cavenav.VectorCaveEnv`) are built on it.

use cavenav_runs::{EnvOptions, EnvState, EpisodeChoice, Rewards, Teacher};
use numpy::{PyArray1, PyArrayMethods, PyReadonlyArray1};
use pyo3::intern;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};

use crate::errors::to_py;

/// The outcome codes of `Envs.step`'s `outcome` array.
const RUNNING: u8 = 0;

/// N environments stepped from outside (see `cavenav_runs::Envs`).
#[pyclass(module = "cavenav._cavenav")]
pub struct Envs {
    inner: cavenav_runs::Envs,
    features: Vec<cavenav_core::FeatureSpec>,
}

/// The sensor plugins a Python user can add by name.
const PLUGINS: &[&str] = &["beacon", "memory"];

/// Episodes to start: environment slots, the suite, master seeds and episode indices.
fn choices(
    inner: &mut cavenav_runs::Envs,
    slots: &[usize],
    suite: &str,
    seeds: &[u64],
    episodes: &[u64],
) -> PyResult<Vec<(usize, EpisodeChoice)>> {
    if seeds.len() != slots.len() || episodes.len() != slots.len() {
        return Err(pyo3::exceptions::PyValueError::new_err("one seed and one episode per environment reset"));
    }
    if slots.is_empty() {
        return Ok(Vec::new());
    }
    let suite = inner.suite(suite).map_err(to_py)?;
    Ok(slots
        .iter()
        .zip(seeds.iter().zip(episodes))
        .map(|(&slot, (&seed, &episode))| (slot, EpisodeChoice { suite: suite.clone(), seed, episode }))
        .collect())
}

fn outcome_code(state: &EnvState) -> u8 {
    match state.outcome {
        None => RUNNING,
        Some(cavenav_core::Outcome::Goal) => 1,
        Some(cavenav_core::Outcome::Crash) => 2,
        Some(cavenav_core::Outcome::Timeout) => 3,
    }
}

impl Envs {
    /// Every plugin feature of every environment, into `obs` (`name: (N, *shape)` arrays, or
    /// `(*shape)` with `single`, for the one environment of a `CaveEnv`).
    fn plugin_arrays(&self, py: Python<'_>, obs: &Bound<'_, PyDict>, single: bool) -> PyResult<()> {
        let n = self.inner.len();
        for spec in &self.features {
            let mut shape = if single { Vec::new() } else { vec![n] };
            shape.extend(&spec.shape);
            let slice_err = |e: numpy::AsSliceError| pyo3::exceptions::PyRuntimeError::new_err(e.to_string());
            let array = match spec.dtype {
                cavenav_core::Dtype::F32 => {
                    let array = numpy::PyArrayDyn::<f32>::zeros(py, shape, false);
                    let mut rw = array.readwrite();
                    let out = rw.as_slice_mut().map_err(slice_err)?;
                    self.inner.observe_feature(&spec.name, cavenav_runs::FeatureOut::F32(out)).map_err(to_py)?;
                    drop(rw);
                    array.into_any()
                }
                cavenav_core::Dtype::U8 => {
                    let array = numpy::PyArrayDyn::<u8>::zeros(py, shape, false);
                    let mut rw = array.readwrite();
                    let out = rw.as_slice_mut().map_err(slice_err)?;
                    self.inner.observe_feature(&spec.name, cavenav_runs::FeatureOut::U8(out)).map_err(to_py)?;
                    drop(rw);
                    array.into_any()
                }
            };
            obs.set_item(&spec.name, array)?;
        }
        Ok(())
    }

    /// The observation and state arrays: `(camera, lidar, reward, terminated, truncated,
    /// outcome, steps, pose, expert_action, episode, episode_seed)`; `expert_action` is None
    /// without expert labels.
    fn arrays<'py>(&self, py: Python<'py>, (camera, lidar): (Vec<u8>, Vec<f32>)) -> PyResult<Bound<'py, PyTuple>> {
        let n = self.inner.len();
        let [h, w, c] = self.inner.camera_shape();
        let camera = PyArray1::from_vec(py, camera).reshape([n, h, w, c])?;
        let lidar = PyArray1::from_vec(py, lidar).reshape([n, self.inner.lidar_rays()])?;
        let states = self.inner.states();
        let column = |f: &dyn Fn(&EnvState) -> f32| states.iter().map(f).collect::<Vec<_>>();
        let reward = PyArray1::from_vec(py, column(&|s| s.reward));
        let terminated = PyArray1::from_vec(py, states.iter().map(|s| s.terminated).collect());
        let truncated = PyArray1::from_vec(py, states.iter().map(|s| s.truncated).collect());
        let outcome = PyArray1::from_vec(py, states.iter().map(outcome_code).collect());
        let steps = PyArray1::from_vec(py, states.iter().map(|s| s.steps as i64).collect());
        let pose = PyArray1::from_vec(py, states.iter().flat_map(|s| s.pose).collect()).reshape([n, 3])?;
        let expert = if self.inner.labelled() {
            PyArray1::from_vec(py, states.iter().map(|s| s.expert_action.map_or(0, i64::from)).collect()).into_any()
        } else {
            py.None().into_bound(py)
        };
        let episode = PyArray1::from_vec(py, states.iter().map(|s| s.episode).collect());
        let seed = PyArray1::from_vec(py, states.iter().map(|s| s.episode_seed).collect());
        let plugins = PyDict::new(py);
        self.plugin_arrays(py, &plugins, false)?;
        PyTuple::new(
            py,
            [
                camera.into_any(),
                lidar.into_any(),
                reward.into_any(),
                terminated.into_any(),
                truncated.into_any(),
                outcome.into_any(),
                steps.into_any(),
                pose.into_any(),
                expert,
                episode.into_any(),
                seed.into_any(),
                plugins.into_any(),
            ],
        )
    }
}

impl Envs {
    /// Environment 0 as Gymnasium's single-env values: `(obs, reward, terminated, truncated,
    /// info)`, with native Python numbers and strings (the fast path of `CaveEnv`).
    fn single<'py>(&self, py: Python<'py>, (camera, lidar): (Vec<u8>, Vec<f32>)) -> PyResult<Bound<'py, PyTuple>> {
        let [h, w, c] = self.inner.camera_shape();
        let camera = PyArray1::from_vec(py, camera).reshape([h, w, c])?;
        let lidar = PyArray1::from_vec(py, lidar);
        let state = self.inner.states()[0];
        let obs = PyDict::new(py);
        obs.set_item(intern!(py, "camera"), camera)?;
        obs.set_item(intern!(py, "lidar"), lidar)?;
        self.plugin_arrays(py, &obs, true)?;
        let info = PyDict::new(py);
        info.set_item(intern!(py, "outcome"), cavenav_runs::envs::outcome_name(state.outcome))?;
        info.set_item(intern!(py, "steps"), state.steps)?;
        info.set_item(intern!(py, "pose"), PyArray1::from_slice(py, &state.pose))?;
        if let Some(label) = state.expert_action {
            info.set_item(intern!(py, "expert_action"), label)?;
        }
        info.set_item(intern!(py, "episode"), state.episode)?;
        info.set_item(intern!(py, "episode_seed"), state.episode_seed)?;
        (obs, state.reward, state.terminated, state.truncated, info).into_pyobject(py)
    }
}

#[pymethods]
impl Envs {
    /// `num_envs` idle environments under `preset` (a built-in name or a TOML file), sensed
    /// by `sensors` (`cpu`, `gpu`, `auto`; None: the preset's), with the reward scheme
    /// `reward_goal`, `reward_crash`, `reward_step`, and `teacher`'s label of every state
    /// (`expert` or `explorer`) unless `expert_labels` is false.
    #[new]
    #[pyo3(signature = (num_envs, preset="paper", sensors=None, reward_goal=1.0, reward_crash=-1.0, reward_step=0.0, plugins=Vec::new(), expert_labels=true, teacher="expert"))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        num_envs: u32,
        preset: &str,
        sensors: Option<&str>,
        reward_goal: f32,
        reward_crash: f32,
        reward_step: f32,
        plugins: Vec<String>,
        expert_labels: bool,
        teacher: &str,
    ) -> PyResult<Self> {
        for name in &plugins {
            if !PLUGINS.contains(&name.as_str()) {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "no sensor plugin `{name}`: choose from {}",
                    PLUGINS.join(", ")
                )));
            }
        }
        let sensors = match sensors {
            None => None,
            Some("cpu") => Some(cavenav_core::SensorChoice::Cpu),
            Some("gpu") => Some(cavenav_core::SensorChoice::Gpu),
            Some("auto") => Some(cavenav_core::SensorChoice::Auto),
            Some(other) => {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "no sensor backend `{other}`: choose from cpu, gpu, auto"
                )));
            }
        };
        let rewards = Rewards { goal: reward_goal, crash: reward_crash, step: reward_step };
        let teacher = match teacher {
            "expert" => Teacher::Expert,
            "explorer" => Teacher::Explorer,
            other => {
                return Err(pyo3::exceptions::PyValueError::new_err(format!(
                    "no teacher `{other}`: choose from expert, explorer"
                )));
            }
        };
        let options = EnvOptions { sensors, rewards, labels: expert_labels.then_some(teacher) };
        let extend = move |app: &mut bevy_app::App| {
            if plugins.iter().any(|p| p == "beacon") {
                app.add_plugins(cavenav_beacon::BeaconPlugin::default());
            }
            if plugins.iter().any(|p| p == "memory") {
                app.add_plugins(cavenav_memory::MemoryPlugin);
            }
        };
        let inner = py.detach(|| cavenav_runs::Envs::with_plugins(num_envs, preset, options, extend)).map_err(to_py)?;
        let features = inner.plugin_features();
        Ok(Self { inner, features })
    }

    /// The number of environments.
    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Camera shape `(height, width, 3)`.
    #[getter]
    fn camera_shape(&self) -> (usize, usize, usize) {
        let [h, w, c] = self.inner.camera_shape();
        (h, w, c)
    }

    /// The sensor plugins' observation features: `(name, shape, dtype)` with dtype `f32` or
    /// `u8`.
    #[getter]
    fn plugin_features(&self) -> Vec<(String, Vec<usize>, &'static str)> {
        self.features.iter().map(|f| (f.name.clone(), f.shape.clone(), f.dtype.name())).collect()
    }

    /// LiDAR rays.
    #[getter]
    fn lidar_rays(&self) -> usize {
        self.inner.lidar_rays()
    }

    /// The step limit of `suite`'s episodes (resolving it, so a bad name or map file raises).
    fn max_steps(&mut self, py: Python<'_>, suite: &str) -> PyResult<u32> {
        let inner = &mut self.inner;
        py.detach(|| inner.suite(suite)).map(|s| s.max_steps).map_err(to_py)
    }

    /// The suite's name in reports (a map file's includes its content hash).
    fn suite_name(&mut self, py: Python<'_>, suite: &str) -> PyResult<String> {
        let inner = &mut self.inner;
        py.detach(|| inner.suite(suite)).map(|s| s.name.clone()).map_err(to_py)
    }

    /// Starts episode `episodes[i]` of `suite` under master seed `seeds[i]` in environment
    /// `slots[i]`, and returns the arrays (see `step`).
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        slots: Vec<usize>,
        suite: &str,
        seeds: Vec<u64>,
        episodes: Vec<u64>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let inner = &mut self.inner;
        let observed = py.detach(|| {
            let chosen = choices(inner, &slots, suite, &seeds, &episodes)?;
            inner.reset_observed(&chosen).map_err(to_py)
        })?;
        self.arrays(py, observed)
    }

    /// Steps every environment with its action (int64 array of length N), after starting the
    /// episodes given as in `reset` (those environments ignore their action). Returns
    /// `(camera, lidar, reward, terminated, truncated, outcome, steps, pose, expert_action,
    /// episode, episode_seed)`; `outcome` is 0 running, 1 goal, 2 crash, 3 timeout.
    #[pyo3(signature = (actions, slots=Vec::new(), suite="", seeds=Vec::new(), episodes=Vec::new()))]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: PyReadonlyArray1<'py, i64>,
        slots: Vec<usize>,
        suite: &str,
        seeds: Vec<u64>,
        episodes: Vec<u64>,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let actions = actions.to_vec().map_err(|e| pyo3::exceptions::PyValueError::new_err(e.to_string()))?;
        let inner = &mut self.inner;
        let observed = py.detach(|| {
            let chosen = choices(inner, &slots, suite, &seeds, &episodes)?;
            inner.step_observed(&actions, &chosen).map_err(to_py)
        })?;
        self.arrays(py, observed)
    }

    /// Starts episode `episode` of `suite` under master seed `seed` in the only environment;
    /// returns `(obs, info)` (`CaveEnv.reset`).
    fn reset_one<'py>(
        &mut self,
        py: Python<'py>,
        suite: &str,
        seed: u64,
        episode: u64,
    ) -> PyResult<Bound<'py, PyTuple>> {
        let inner = &mut self.inner;
        let observed = py.detach(|| {
            let chosen = choices(inner, &[0], suite, &[seed], &[episode])?;
            inner.reset_observed(&chosen).map_err(to_py)
        })?;
        let out = self.single(py, observed)?;
        (out.get_item(0)?, out.get_item(4)?).into_pyobject(py)
    }

    /// Steps the only environment with `action`; returns `(obs, reward, terminated,
    /// truncated, info)` (`CaveEnv.step`).
    fn step_one<'py>(&mut self, py: Python<'py>, action: i64) -> PyResult<Bound<'py, PyTuple>> {
        let inner = &mut self.inner;
        let observed = py.detach(|| inner.step_observed(&[action], &[])).map_err(to_py)?;
        self.single(py, observed)
    }

    /// Environment `slot`'s picture: its camera beside the top-down view, `size` pixels high,
    /// as a `(height, width, 3)` uint8 array.
    fn render<'py>(&self, py: Python<'py>, slot: usize, size: u32) -> PyResult<Bound<'py, PyAny>> {
        let img = self.inner.render(slot, size).map_err(to_py)?;
        let (w, h) = img.dimensions();
        let flat = PyArray1::from_vec(py, img.into_raw());
        Ok(flat.reshape([h as usize, w as usize, 3])?.into_any())
    }
}
