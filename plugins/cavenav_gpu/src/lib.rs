#![doc = include_str!("../README.md")]

mod buffers;
mod cast;
mod device;
mod error;
mod frames;
mod layout;
mod pass;
mod pipeline;
mod plugin;
mod sensors;
pub mod testing;
mod timestamps;

pub use cast::{CastTimings, Readback, Reading, Want};
pub use device::{AdapterSummary, GpuOptions};
pub use error::GpuError;
pub use frames::png_bytes;
pub use layout::{AgentPose, GPU_MAX_CAMERA_HEIGHT, GPU_MAX_CAMERA_WIDTH};
pub use plugin::{
    cast_sensors_on_gpu, open_backend, senses_on_gpu, GpuSensorStatus, GpuSensorSystems, GpuSensorsPlugin, SensorChoice,
};
pub use sensors::GpuSensors;

/// The usual imports for sensing on the GPU.
pub mod prelude {
    pub use crate::{open_backend, AgentPose, GpuError, GpuSensors, GpuSensorsPlugin, SensorChoice};
}
