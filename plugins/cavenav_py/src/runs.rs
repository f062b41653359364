//! The library's runs from Python: a spec as JSON in (the keyword arguments), the report as
//! JSON out; the GIL is released while they run.

use pyo3::prelude::*;

use crate::errors::{bad_spec, to_py};

/// Parses `spec` (a JSON object of the spec's fields), runs `run` without the GIL on a worker
/// of rayon's pool and returns its report as JSON.
fn run_json<S, R>(
    py: Python<'_>,
    name: &str,
    spec: &str,
    run: impl Send + FnOnce(&S) -> cavenav_runs::Result<R>,
) -> PyResult<String>
where
    S: serde::de::DeserializeOwned + Sync,
    R: serde::Serialize + Send,
{
    let spec: S = serde_json::from_str(spec).map_err(|e| bad_spec(name, e))?;
    // On a worker of the pool, as the CLI runs it (see `cavenav_runs::on_pool`).
    let report = py.detach(|| cavenav_runs::on_pool(|| run(&spec))).map_err(to_py)?;
    serde_json::to_string(&report).map_err(|e| pyo3::exceptions::PyRuntimeError::new_err(e.to_string()))
}

/// `cavenav_runs::evaluate` of an `EvalSpec` given as JSON; the `EvalReport` as JSON.
#[pyfunction]
pub fn eval(py: Python<'_>, spec: &str) -> PyResult<String> {
    run_json(py, "eval", spec, |s: &cavenav_runs::EvalSpec| cavenav_runs::evaluate(s, &cavenav_runs::Silent))
}

/// `cavenav_runs::collect` of a `CollectSpec` given as JSON; the `CollectReport` as JSON.
#[pyfunction]
pub fn collect(py: Python<'_>, spec: &str) -> PyResult<String> {
    run_json(py, "collect", spec, |s: &cavenav_runs::CollectSpec| cavenav_runs::collect(s, &cavenav_runs::Silent))
}

/// `cavenav_runs::train` of a `TrainSpec` given as JSON; the `TrainReport` as JSON.
#[pyfunction]
pub fn train(py: Python<'_>, spec: &str) -> PyResult<String> {
    run_json(py, "train", spec, |s: &cavenav_runs::TrainSpec| cavenav_runs::train(s, &cavenav_runs::Silent))
}

/// `cavenav_runs::bench` (what `cavenav bench` runs) of a `BenchSpec` given as JSON; the
/// `BenchReport` as JSON.
#[pyfunction]
pub fn bench(py: Python<'_>, spec: &str) -> PyResult<String> {
    run_json(py, "bench", spec, |s: &cavenav_runs::BenchSpec| cavenav_runs::bench(s, &cavenav_runs::Silent))
}

/// The suites known by name.
#[pyfunction]
pub fn suite_names() -> Vec<&'static str> {
    cavenav_runs::suites::SUITE_NAMES.to_vec()
}
