//! What can be wrong with sensor settings.

/// Sensor settings that cannot be rendered or scanned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SensorError {
    /// A setting is out of the range the sensor can work with.
    #[error("`{key}` = {value} is impossible: {why}")]
    InvalidSetting {
        /// The dotted preset key, e.g. `camera.fov_deg`.
        key: &'static str,
        /// The value, printed.
        value: String,
        /// The allowed range.
        why: &'static str,
    },
}

impl SensorError {
    pub(crate) fn invalid(key: &'static str, value: impl ToString, why: &'static str) -> Self {
        Self::InvalidSetting { key, value: value.to_string(), why }
    }
}

/// Checks that `value` is finite and positive.
pub(crate) fn positive(key: &'static str, value: f32) -> Result<(), SensorError> {
    if value > 0.0 && value.is_finite() {
        Ok(())
    } else {
        Err(SensorError::invalid(key, value, "must be positive and finite"))
    }
}
