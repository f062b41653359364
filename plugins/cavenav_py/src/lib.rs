//! cavenav from Python: the native module `cavenav._cavenav` behind the `cavenav` package.
//!
//! Thin by design: [`envs::Envs`] wraps `cavenav_runs::Envs` (N environments stepped from
//! outside) and [`runs`] calls the library's runs; the Gymnasium classes are Python code in
//! `python/cavenav/`. Every library error becomes a Python exception with its message
//! ([`errors`]); nothing here panics.

mod envs;
mod errors;
mod runs;

use pyo3::prelude::*;

/// The native module.
#[pymodule]
fn _cavenav(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<envs::Envs>()?;
    m.add_function(wrap_pyfunction!(runs::eval, m)?)?;
    m.add_function(wrap_pyfunction!(runs::collect, m)?)?;
    m.add_function(wrap_pyfunction!(runs::train, m)?)?;
    m.add_function(wrap_pyfunction!(runs::bench, m)?)?;
    m.add_function(wrap_pyfunction!(runs::suite_names, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
