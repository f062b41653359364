//! What can go wrong on the GPU path.

use cavenav_sensors::SensorError;

/// Why the GPU sensors cannot start or could not cast.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GpuError {
    /// No adapter at all: no Vulkan or GL driver (install `mesa-vulkan-drivers` for a software
    /// one), or none of the requested backends.
    #[error("no GPU adapter ({backends}): {reason}")]
    NoAdapter {
        /// The backends that were searched.
        backends: String,
        /// What wgpu said.
        reason: String,
    },
    /// An adapter exists but cannot run the caster (no compute shaders, or limits too small).
    #[error("GPU adapter {adapter} cannot run the sensor caster: {why}")]
    Unsuitable {
        /// The adapter, as [`crate::AdapterSummary`] prints it.
        adapter: String,
        /// What it lacks.
        why: String,
    },
    /// The adapter refused to open a device.
    #[error("GPU adapter {adapter} refused a device: {reason}")]
    RequestDevice {
        /// The adapter.
        adapter: String,
        /// What wgpu said.
        reason: String,
    },
    /// The device was lost (driver reset, GPU removed, or destroyed); build a new `GpuSensors`.
    #[error("GPU device lost: {0}")]
    DeviceLost(String),
    /// A buffer or texture could not be allocated.
    #[error("GPU out of memory allocating {what} ({bytes} bytes)")]
    OutOfMemory {
        /// Which buffer or texture.
        what: &'static str,
        /// Its size.
        bytes: u64,
    },
    /// A buffer request exceeds the device's limit on one buffer (`max_buffer_size`, or
    /// `max_storage_buffer_binding_size` for a storage buffer).
    #[error("{what} needs a buffer of {needed} bytes but the GPU allows at most {limit} bytes per buffer")]
    TooLarge {
        /// What was asked for.
        what: &'static str,
        /// How much was needed.
        needed: u64,
        /// The device's limit.
        limit: u64,
    },
    /// wgpu rejected a command or resource: a bug in this crate (please report it).
    #[error("GPU validation error in {during}: {message}")]
    Validation {
        /// What was being done.
        during: &'static str,
        /// What wgpu said.
        message: String,
    },
    /// The GPU did not finish within the poll timeout.
    #[error("the GPU did not finish {during} within {seconds} s")]
    Timeout {
        /// What was being waited for.
        during: &'static str,
        /// The timeout.
        seconds: u64,
    },
    /// Sensor settings the CPU caster rejects are rejected here too.
    #[error(transparent)]
    Settings(#[from] SensorError),
    /// Settings the CPU accepts but the GPU caster does not support.
    #[error("`{key}` = {value} is not supported by the GPU caster: {why}")]
    Unsupported {
        /// The dotted preset key.
        key: &'static str,
        /// The value, printed.
        value: String,
        /// The supported range.
        why: &'static str,
    },
    /// A call's arguments do not fit together (lengths, map indices, missing configuration).
    #[error("bad GPU sensor request: {0}")]
    BadRequest(String),
    /// Encoding a frame as PNG failed.
    #[error("PNG encoding failed: {0}")]
    Png(String),
}

impl GpuError {
    /// True when this `GpuSensors` cannot be trusted with more work: the device is lost, hung,
    /// or rejected a command (a bug); a new [`crate::GpuSensors`] is needed.
    pub fn is_fatal(&self) -> bool {
        matches!(self, GpuError::DeviceLost(_) | GpuError::Timeout { .. } | GpuError::Validation { .. })
    }

    /// True when the GPU cannot hold this run's work: an allocation failed or a buffer would
    /// exceed the device's limits. Unlike a bad request, retrying next tick fails the same way.
    pub fn is_out_of_memory(&self) -> bool {
        matches!(self, GpuError::OutOfMemory { .. } | GpuError::TooLarge { .. })
    }
}
