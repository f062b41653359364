//! [`GpuSensors`]: the device, the pipelines, and every buffer the caster uses.

use bevy_ecs::resource::Resource;
use cavenav_core::{CameraSettings, CaveMap, LidarSettings};
use cavenav_sensors::{CameraRenderer, LidarScanner};

use crate::buffers::{Growable, MapStore};
use crate::device::{self, AdapterSummary, Gpu, GpuOptions};
use crate::error::GpuError;
use crate::layout::{SensorLayout, PARAMS_WORDS};
use crate::pipeline::{self, Kernel};

/// The GPU ray caster of every agent's camera and LiDAR: one compute dispatch per batch,
/// bit-identical to the CPU caster of `cavenav_sensors` (see the crate docs for how).
///
/// Usage: [`GpuSensors::new`], [`configure`](Self::configure) with the CPU's own
/// [`LidarScanner`] / [`CameraRenderer`], then per batch [`cast`](Self::cast) (maps are
/// re-uploaded only when they change), or [`upload_map`](Self::upload_map) once per episode and
/// [`cast_each`](Self::cast_each) per tick.
#[derive(Resource, Debug)]
pub struct GpuSensors {
    pub(crate) gpu: Gpu,
    pub(crate) caster: Kernel,
    pub(crate) frames: Kernel,
    pub(crate) layout: Option<SensorLayout>,
    pub(crate) params: wgpu::Buffer,
    pub(crate) tables: Growable,
    pub(crate) maps: MapStore,
    pub(crate) agents: Growable,
    pub(crate) lidar_out: Growable,
    pub(crate) camera_out: Growable,
    pub(crate) lidar_read: Growable,
    pub(crate) camera_read: Growable,
    pub(crate) timestamps: Option<crate::timestamps::Timestamps>,
    /// Rebuilt whenever a bound buffer is replaced.
    pub(crate) bind_group: Option<wgpu::BindGroup>,
    pub(crate) scratch: Vec<u32>,
}

impl GpuSensors {
    /// Opens the best adapter with compute shaders (see [`GpuOptions::default`]).
    ///
    /// Errors: [`GpuError::NoAdapter`] when no Vulkan or GL driver is found (on Debian,
    /// `apt-get install mesa-vulkan-drivers` gives a software one), [`GpuError::Unsuitable`]
    /// when the adapter has no compute shaders, and device or allocation failures.
    pub fn new() -> Result<Self, GpuError> {
        Self::with_options(&GpuOptions::default())
    }

    /// Opens the adapter `options` pick.
    pub fn with_options(options: &GpuOptions) -> Result<Self, GpuError> {
        let gpu = device::open(options)?;
        let caster = pipeline::caster(&gpu)?;
        let frames = pipeline::frames(&gpu)?;
        use wgpu::BufferUsages as U;
        let storage_in = U::STORAGE | U::COPY_DST;
        let storage_out = U::STORAGE | U::COPY_SRC;
        let read = U::MAP_READ | U::COPY_DST;
        let params = gpu.buffer("pass parameters", (PARAMS_WORDS * 4) as u64, U::UNIFORM | U::COPY_DST)?;
        let timestamps = crate::timestamps::Timestamps::new(&gpu)?;
        Ok(Self {
            tables: Growable::new(&gpu, "ray tables", storage_in, 4096)?,
            maps: MapStore::new(&gpu)?,
            agents: Growable::new(&gpu, "agents", storage_in, 1 << 12)?,
            lidar_out: Growable::new(&gpu, "LiDAR output", storage_out, 1 << 12)?,
            camera_out: Growable::new(&gpu, "camera output", storage_out, 1 << 16)?,
            lidar_read: Growable::new(&gpu, "LiDAR readback", read, 1 << 12)?,
            camera_read: Growable::new(&gpu, "camera readback", read, 1 << 16)?,
            params,
            timestamps,
            layout: None,
            bind_group: None,
            scratch: Vec::new(),
            gpu,
            caster,
            frames,
        })
    }

    /// The adapter in use.
    pub fn adapter(&self) -> &AdapterSummary {
        &self.gpu.summary
    }

    /// Sets the sensors to render, from the CPU's own tables (so both backends use the same
    /// ray directions, bit for bit). `None` skips that sensor. Uploads the tables only when
    /// they changed.
    ///
    /// Errors: [`GpuError::Unsupported`] for a camera wider than
    /// [`crate::GPU_MAX_CAMERA_WIDTH`] or taller than [`crate::GPU_MAX_CAMERA_HEIGHT`].
    pub fn configure(&mut self, lidar: Option<&LidarScanner>, camera: Option<&CameraRenderer>) -> Result<(), GpuError> {
        let same = self.layout.as_ref().is_some_and(|l| l.lidar.as_ref() == lidar && l.camera.as_ref() == camera);
        if same {
            return Ok(());
        }
        let layout = SensorLayout::new(lidar, camera)?;
        if self.tables.reserve(&self.gpu, (layout.tables.len() * 4) as u64)? {
            self.bind_group = None;
        }
        self.gpu.queue.write_buffer(self.tables.buffer(), 0, bytemuck::cast_slice(&layout.tables));
        self.layout = Some(layout);
        Ok(())
    }

    /// [`configure`](Self::configure) from preset settings (checked as the CPU checks them).
    pub fn configure_settings(&mut self, lidar: &LidarSettings, camera: &CameraSettings) -> Result<(), GpuError> {
        let scanner = LidarScanner::new(lidar)?;
        let renderer = CameraRenderer::new(camera)?;
        self.configure(Some(&scanner), Some(&renderer))
    }

    /// Uploads `map` into `slot` (agents name it in [`crate::AgentPose::map`]); call it when an
    /// episode starts or the map changes, not every tick.
    pub fn upload_map(&mut self, slot: u32, map: &CaveMap) -> Result<(), GpuError> {
        self.gpu.check_alive()?;
        if self.maps.upload(&self.gpu, slot, map)? {
            self.bind_group = None;
        }
        Ok(())
    }

    /// Uploads `maps[i]` into slot `i` for each map that differs from what the slot holds;
    /// returns how many were uploaded.
    pub fn sync_maps(&mut self, maps: &[&CaveMap]) -> Result<usize, GpuError> {
        let mut uploaded = 0;
        for (slot, map) in maps.iter().enumerate() {
            if !self.maps.holds(slot as u32, map) {
                self.upload_map(slot as u32, map)?;
                uploaded += 1;
            }
        }
        Ok(uploaded)
    }

    /// True when `slot` holds a map.
    pub fn has_map(&self, slot: u32) -> bool {
        self.maps.has(slot)
    }

    /// Map slots in use (holding a map or not), i.e. one more than the highest slot uploaded.
    pub fn map_slots(&self) -> usize {
        self.maps.len()
    }
}
