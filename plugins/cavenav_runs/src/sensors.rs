//! The sensor backend of a run: the exact CPU caster, or the wgpu compute caster that gives
//! the same readings.

use bevy_app::App;
pub use cavenav_core::SensorChoice;
use cavenav_core::{Preset, Progress};

use crate::{Context, Result};

/// The backend of a run: `choice` when given, else the preset's `sensors.backend`.
pub(crate) fn resolve(choice: Option<SensorChoice>, preset: &Preset) -> SensorChoice {
    choice.unwrap_or(preset.sensors.backend)
}

/// Checks that the backend asked for can be had: `gpu` without a usable adapter is an error
/// here, before any work starts; `auto` and `cpu` always can.
pub(crate) fn check(choice: SensorChoice, progress: &dyn Progress) -> Result<()> {
    if choice == SensorChoice::Gpu {
        let gpu = cavenav_gpu::GpuSensors::new().context("sensors `gpu`: no usable GPU (try `auto` or `cpu`)")?;
        progress.note(&format!("sensors: GPU on {}", gpu.adapter()));
    }
    Ok(())
}

/// Adds the backend to a run's App: the CPU caster is always there; `gpu` and `auto` add the
/// wgpu caster, which takes over when it opens (`auto` falls back to the CPU, logged).
pub(crate) fn add(app: &mut App, choice: SensorChoice) {
    if choice != SensorChoice::Cpu {
        app.add_plugins(cavenav_gpu::GpuSensorsPlugin { choice });
    }
}
