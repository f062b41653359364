//! What can stop a run, with messages that name the setting or the file.

use std::fmt::Display;

/// Why a run could not start or did not finish. Its message is complete: it names the setting,
/// the file and what is wrong, with the context it happened in (`evaluating bc: cannot load
/// the model checkpoint: ...`).
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A setting of a spec is impossible or contradicts another.
    #[error("{0}")]
    Invalid(String),
    /// A file or folder cannot be read or written.
    #[error("{what}: {error}")]
    Io {
        /// The file and what was done with it.
        what: String,
        /// What the system said.
        error: std::io::Error,
    },
    /// A preset cannot be read or makes no sense.
    #[error(transparent)]
    Preset(#[from] cavenav_core::SettingsError),
    /// A map cannot be made, read or written.
    #[error(transparent)]
    World(#[from] cavenav_world::WorldError),
    /// A dataset cannot be opened, read or written.
    #[error(transparent)]
    Dataset(#[from] cavenav_recorder::DatasetError),
    /// A network, its config or checkpoint cannot be used.
    #[error(transparent)]
    Policy(#[from] cavenav_policy::PolicyError),
    /// A network does not fit the sensors of the run.
    #[error(transparent)]
    PolicyDriver(#[from] cavenav_policy::PolicyDriverError),
    /// A checkpoint cannot be written or read.
    #[error(transparent)]
    Checkpoint(#[from] cavenav_policy::CheckpointError),
    /// Training stopped.
    #[error(transparent)]
    Train(#[from] cavenav_train::TrainError),
    /// A report cannot be read or merged.
    #[error(transparent)]
    Report(#[from] crate::report::ReportError),
    /// The GPU sensors cannot be used.
    #[error(transparent)]
    Gpu(#[from] cavenav_gpu::GpuError),
    /// A file could not be encoded or decoded (JSON, TOML, PNG, SVG).
    #[error("{0}")]
    Format(String),
    /// Something failed in a context: what was being done, then why.
    #[error("{context}: {inner}")]
    Context {
        /// What was being done.
        context: String,
        /// Why it failed.
        inner: Box<Error>,
    },
}

/// A run's result.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl From<serde_json::Error> for Error {
    fn from(e: serde_json::Error) -> Self {
        Self::Format(format!("JSON: {e}"))
    }
}

impl From<toml::de::Error> for Error {
    fn from(e: toml::de::Error) -> Self {
        Self::Format(e.to_string())
    }
}

impl From<image::ImageError> for Error {
    fn from(e: image::ImageError) -> Self {
        Self::Format(e.to_string())
    }
}

impl From<std::io::Error> for Error {
    fn from(error: std::io::Error) -> Self {
        Self::Io { what: "I/O".into(), error }
    }
}

impl Error {
    /// The innermost error, below every context.
    pub fn root(&self) -> &Error {
        match self {
            Self::Context { inner, .. } => inner.root(),
            other => other,
        }
    }

    /// This error in a context: what was being done.
    pub fn within(self, context: impl Display) -> Error {
        Self::Context { context: context.to_string(), inner: Box::new(self) }
    }

    /// True when the run was refused for a setting of its spec (not for a file or the system).
    pub fn is_invalid_setting(&self) -> bool {
        matches!(self.root(), Self::Invalid(_))
    }
}

/// Adds what was being done to an error, as anyhow's `Context` does.
pub trait Context<T> {
    /// Wraps the error in `context`.
    fn context(self, context: impl Display) -> Result<T>;
    /// Wraps the error in the context `f` makes (only on error).
    fn with_context<D: Display>(self, f: impl FnOnce() -> D) -> Result<T>;
}

impl<T, E: Into<Error>> Context<T> for std::result::Result<T, E> {
    fn context(self, context: impl Display) -> Result<T> {
        self.map_err(|e| Error::Context { context: context.to_string(), inner: Box::new(e.into()) })
    }

    fn with_context<D: Display>(self, f: impl FnOnce() -> D) -> Result<T> {
        self.map_err(|e| Error::Context { context: f().to_string(), inner: Box::new(e.into()) })
    }
}

impl<T> Context<T> for Option<T> {
    fn context(self, context: impl Display) -> Result<T> {
        self.ok_or_else(|| Error::Invalid(context.to_string()))
    }

    fn with_context<D: Display>(self, f: impl FnOnce() -> D) -> Result<T> {
        self.ok_or_else(|| Error::Invalid(f().to_string()))
    }
}

/// An I/O error with the file it concerns: `io(path_what)(error)`.
pub(crate) fn io(what: impl Display) -> impl FnOnce(std::io::Error) -> Error {
    move |error| Error::Io { what: what.to_string(), error }
}

/// Refuses a run: `bail!("--episodes must be ...")` returns an [`Error::Invalid`].
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err($crate::Error::Invalid(format!($($arg)*)))
    };
}

/// Refuses a run unless `cond` holds.
macro_rules! ensure {
    ($cond:expr, $($arg:tt)*) => {
        if !$cond {
            $crate::error::bail!($($arg)*);
        }
    };
}

pub(crate) use {bail, ensure};

#[cfg(test)]
mod tests {
    use super::*;

    fn refuse(n: u64) -> Result<u64> {
        ensure!(n >= 1, "episodes must be at least 1, not {n}");
        Ok(n)
    }

    #[test]
    fn contexts_read_outside_in_and_keep_the_kind() {
        let e = refuse(0).context("evaluating expert").unwrap_err();
        assert_eq!(e.to_string(), "evaluating expert: episodes must be at least 1, not 0");
        assert!(e.is_invalid_setting());
        let io: std::result::Result<(), std::io::Error> = Err(std::io::Error::other("disk full"));
        let e = io.map_err(super::io("cannot write r.json")).context("the report").unwrap_err();
        assert_eq!(e.to_string(), "the report: cannot write r.json: disk full");
        assert!(!e.is_invalid_setting());
        assert_eq!(None::<u8>.context("no suite given").unwrap_err().to_string(), "no suite given");
    }
}
