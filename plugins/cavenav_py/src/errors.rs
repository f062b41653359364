//! Library errors as Python exceptions, with the library's messages (the CLI's).

use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::PyErr;

/// `ValueError` for a setting, a file's contents or an argument; `OSError` for a file that
/// cannot be read or written; `RuntimeError` for a run that stopped for another reason (a
/// state such as stepping an ended episode included).
pub fn to_py(err: cavenav_runs::Error) -> PyErr {
    use cavenav_runs::Error;
    let message = err.to_string();
    match err.root() {
        Error::Io { .. } => PyOSError::new_err(message),
        Error::Invalid(text) if text.contains("call reset()") => PyRuntimeError::new_err(message),
        Error::Train(_) | Error::Gpu(_) => PyRuntimeError::new_err(message),
        _ => PyValueError::new_err(message),
    }
}

/// A spec that does not parse: `ValueError` naming the run and serde's reason (an unknown
/// keyword argument, a value of the wrong type).
pub fn bad_spec(run: &str, err: serde_json::Error) -> PyErr {
    PyValueError::new_err(format!("cavenav.{run}: {err}"))
}
