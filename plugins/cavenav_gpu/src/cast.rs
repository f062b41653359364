//! One batch: upload the poses, dispatch, read the readings back.

use std::ops::Range;
use std::time::{Duration, Instant};

use cavenav_core::{Camera, CaveMap, Lidar};

use crate::error::GpuError;
use rayon::prelude::*;

use crate::layout::{agent_record, decode_camera, decode_lidar, AgentPose};
use crate::sensors::GpuSensors;

/// Agents per rayon task when copying results out: one agent is a 12 KiB copy, so smaller tasks
/// would cost more in scheduling than they gain.
const MIN_AGENTS_PER_TASK: usize = 16;

/// Which sensors a batch renders (each also needs to be configured).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Want {
    /// Cast the LiDAR.
    pub lidar: bool,
    /// Render the camera.
    pub camera: bool,
}

impl Want {
    /// Both sensors.
    pub const BOTH: Want = Want { lidar: true, camera: true };
}

/// Which agents of a batch have their readings copied back to the host, as index ranges into
/// the batch: the dispatch computes every agent of the batch, and only these ranges leave the
/// GPU (an agent outside both costs no readback at all). Ranges reaching past the batch are cut
/// to it.
///
/// Order a batch so that the agents whose images are read come first and those whose LiDAR is
/// read form one run (e.g. camera only, both, LiDAR only, neither), and every case is two ranges.
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub struct Readback {
    /// Agents whose LiDAR comes back.
    pub lidar: Range<usize>,
    /// Agents whose image comes back.
    pub camera: Range<usize>,
}

impl Readback {
    /// Every agent of a batch of `agents`.
    pub fn all(agents: usize) -> Self {
        Self { lidar: 0..agents, camera: 0..agents }
    }

    /// No agent: the batch is computed and stays on the GPU.
    pub fn none() -> Self {
        Self::default()
    }

    /// The part of `range` inside the pass over agents `base .. base + count`, relative to `base`.
    pub(crate) fn within(range: &Range<usize>, base: usize, count: usize) -> Range<usize> {
        let start = range.start.clamp(base, base + count);
        let end = range.end.clamp(start, base + count);
        start - base..end - base
    }
}

/// Where the time of one batch went, measured on the host (and on the GPU's own clock where
/// the adapter has timestamp queries).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CastTimings {
    /// Agents in the batch.
    pub agents: usize,
    /// Dispatches (one unless the batch exceeds the device's buffer limits).
    pub passes: u32,
    /// Building the agent records and queueing their upload (and the parameters).
    pub upload: Duration,
    /// From submitting to the results being mapped: the upload's transfer, the dispatch, and
    /// the copies into the readback buffers.
    pub gpu: Duration,
    /// The compute pass alone, on the GPU's clock (`None` unless [`crate::GpuOptions::profile`]
    /// is set and the adapter has timestamp queries).
    pub dispatch: Option<Duration>,
    /// Copying the mapped results into the `Lidar` / `Camera` components.
    pub readback: Duration,
    /// Bytes copied back from the GPU (LiDAR and images of the agents in the [`Readback`]).
    pub readback_bytes: u64,
}

impl CastTimings {
    /// Upload, GPU and readback together.
    pub fn total(&self) -> Duration {
        self.upload + self.gpu + self.readback
    }

    pub(crate) fn add(&mut self, other: &CastTimings) {
        self.passes += other.passes;
        self.upload += other.upload;
        self.gpu += other.gpu;
        self.readback += other.readback;
        self.readback_bytes += other.readback_bytes;
        self.dispatch = match (self.dispatch, other.dispatch) {
            (Some(a), Some(b)) => Some(a + b),
            (a, b) => a.or(b),
        };
    }
}

/// One agent's results in mapped GPU memory, valid during the [`GpuSensors::cast_each`]
/// callback. A sensor that was not cast, or not read back for this agent, is absent.
#[derive(Clone, Copy, Debug)]
pub struct Reading<'a> {
    pub(crate) lidar: Option<&'a [u8]>,
    pub(crate) pixels: Option<&'a [u8]>,
    pub(crate) width: u32,
    pub(crate) height: u32,
}

impl Reading<'_> {
    /// Writes the LiDAR scan into `out` (reusing its allocations); false (leaving `out` alone)
    /// when the batch cast no LiDAR or did not read this agent's back.
    pub fn lidar_into(&self, out: &mut Lidar) -> bool {
        self.lidar.map(|bytes| decode_lidar(bytes, out)).is_some()
    }

    /// Writes the image into `out` (reusing its buffer); false (leaving `out` alone) when the
    /// batch rendered no camera or did not read this agent's back.
    pub fn camera_into(&self, out: &mut Camera) -> bool {
        self.pixels.map(|bytes| decode_camera(bytes, self.width, self.height, out)).is_some()
    }

    /// The image bytes, row-major `height x width x RGB`.
    pub fn pixels(&self) -> Option<&[u8]> {
        self.pixels
    }
}

impl GpuSensors {
    /// Casts the sensors of `agents` on the maps in `maps` (agent `a` stands on
    /// `maps[a.map]`), writing `lidars[i]` and `cameras[i]` for agent `i`. Either output slice
    /// may be empty to skip that sensor; otherwise it must have one entry per agent. Maps that
    /// differ from what their slot holds are uploaded first ([`Self::sync_maps`]).
    pub fn cast(
        &mut self,
        maps: &[&CaveMap],
        agents: &[AgentPose],
        lidars: &mut [Lidar],
        cameras: &mut [Camera],
    ) -> Result<CastTimings, GpuError> {
        for (name, len) in [("lidars", lidars.len()), ("cameras", cameras.len())] {
            if len != 0 && len != agents.len() {
                return Err(GpuError::BadRequest(format!("{name} has {len} entries for {} agents", agents.len())));
            }
        }
        if let Some((i, a)) = agents.iter().enumerate().find(|(_, a)| a.map as usize >= maps.len()) {
            return Err(GpuError::BadRequest(format!("agent {i} stands on map {} of {}", a.map, maps.len())));
        }
        self.sync_maps(maps)?;
        let want = Want { lidar: !lidars.is_empty(), camera: !cameras.is_empty() };
        let mut outputs: Vec<(Option<&mut Lidar>, Option<&mut Camera>)> =
            (0..agents.len()).map(|_| (None, None)).collect();
        for (out, lidar) in outputs.iter_mut().zip(lidars.iter_mut()) {
            out.0 = Some(lidar);
        }
        for (out, camera) in outputs.iter_mut().zip(cameras.iter_mut()) {
            out.1 = Some(camera);
        }
        self.cast_par(agents, want, &mut outputs, |(lidar, camera), reading| {
            if let Some(out) = lidar {
                reading.lidar_into(out);
            }
            if let Some(out) = camera {
                reading.camera_into(out);
            }
        })
    }

    /// Casts the sensors of `agents` on the uploaded maps and hands each agent's results to
    /// `deliver(index, reading)`, in index order. Renders the sensors in `want` (each must be
    /// configured). Every agent's map slot must hold a map.
    pub fn cast_each(
        &mut self,
        agents: &[AgentPose],
        want: Want,
        mut deliver: impl FnMut(usize, Reading<'_>),
    ) -> Result<CastTimings, GpuError> {
        self.run(agents, want, &Readback::all(agents.len()), &mut |base, readings| {
            for (i, reading) in readings.iter().enumerate() {
                deliver(base + i, *reading);
            }
        })
    }

    /// As [`Self::cast_each`], but hands agent `i`'s results to `deliver(&mut items[i],
    /// reading)` on rayon's threads: copying the images out of mapped memory is most of the
    /// host's work in a large batch. `items` must have one entry per agent.
    pub fn cast_par<T: Send>(
        &mut self,
        agents: &[AgentPose],
        want: Want,
        items: &mut [T],
        deliver: impl Fn(&mut T, Reading<'_>) + Sync,
    ) -> Result<CastTimings, GpuError> {
        self.cast_par_readback(agents, want, &Readback::all(agents.len()), items, deliver)
    }

    /// As [`Self::cast_par`], copying back only the readings `readback` names: every agent is
    /// computed, and `deliver` is called for every agent, with the sensors outside `readback`
    /// absent from its [`Reading`].
    pub fn cast_par_readback<T: Send>(
        &mut self,
        agents: &[AgentPose],
        want: Want,
        readback: &Readback,
        items: &mut [T],
        deliver: impl Fn(&mut T, Reading<'_>) + Sync,
    ) -> Result<CastTimings, GpuError> {
        if items.len() != agents.len() {
            return Err(GpuError::BadRequest(format!("{} items for {} agents", items.len(), agents.len())));
        }
        self.run(agents, want, readback, &mut |base, readings| {
            items[base..base + readings.len()]
                .par_iter_mut()
                .zip(readings.par_iter())
                .with_min_len(MIN_AGENTS_PER_TASK)
                .for_each(|(item, reading)| deliver(item, *reading));
        })
    }

    /// Checks the request, uploads the agents and runs the passes; `sink(base, readings)`
    /// receives each pass's readings (agents `base ..`).
    pub(crate) fn run(
        &mut self,
        agents: &[AgentPose],
        want: Want,
        readback: &Readback,
        sink: &mut dyn FnMut(usize, &[Reading<'_>]),
    ) -> Result<CastTimings, GpuError> {
        self.gpu.check_alive()?;
        let Some(layout) = self.layout.as_ref() else {
            return Err(GpuError::BadRequest("cast before configure: no sensor settings".into()));
        };
        if want.lidar && layout.lidar.is_none() {
            return Err(GpuError::BadRequest("the LiDAR was asked for but not configured".into()));
        }
        if want.camera && layout.camera.is_none() {
            return Err(GpuError::BadRequest("the camera was asked for but not configured".into()));
        }
        if let Some((i, a)) = agents.iter().enumerate().find(|(_, a)| !self.maps.has(a.map)) {
            return Err(GpuError::BadRequest(format!("agent {i} stands on map slot {} which holds no map", a.map)));
        }
        let mut total = CastTimings { agents: agents.len(), ..Default::default() };
        if agents.is_empty() || !(want.lidar || want.camera) {
            return Ok(total);
        }
        let start = Instant::now();
        self.scratch.clear();
        self.scratch.extend(agents.iter().flat_map(agent_record));
        if self.agents.reserve(&self.gpu, (self.scratch.len() * 4) as u64)? {
            self.bind_group = None;
        }
        self.gpu.queue.write_buffer(self.agents.buffer(), 0, bytemuck::cast_slice(&self.scratch));
        total.upload += start.elapsed();
        let per_pass = self.agents_per_pass(want)?;
        let mut base = 0;
        while base < agents.len() {
            let count = per_pass.min(agents.len() - base);
            let back = Readback {
                lidar: Readback::within(&readback.lidar, base, count),
                camera: Readback::within(&readback.camera, base, count),
            };
            let timings = self.pass(base as u32, count as u32, want, &back, sink)?;
            total.add(&timings);
            base += count;
        }
        Ok(total)
    }

    /// The most agents one dispatch can hold within the device's buffer limits.
    pub(crate) fn agents_per_pass(&self, want: Want) -> Result<usize, GpuError> {
        let layout = self.layout.as_ref().ok_or_else(|| GpuError::BadRequest("not configured".into()))?;
        let limits = &self.gpu.limits;
        let max_bytes = limits.max_storage_buffer_binding_size.min(limits.max_buffer_size);
        let mut per_pass = u64::from(limits.max_compute_workgroups_per_dimension).pow(2);
        for (on, bytes, what) in [
            (want.lidar, u64::from(layout.rays()) * 4, "one agent's LiDAR output"),
            (want.camera, u64::from(layout.cam_words()) * 4, "one agent's image"),
        ] {
            if on && bytes > 0 {
                if bytes > max_bytes {
                    return Err(GpuError::TooLarge { what, needed: bytes, limit: max_bytes });
                }
                per_pass = per_pass.min(max_bytes / bytes);
            }
        }
        if let Some(cap) = self.gpu.max_agents_per_pass {
            per_pass = per_pass.min(u64::from(cap.max(1)));
        }
        Ok(per_pass as usize)
    }
}
