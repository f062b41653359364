//! One dispatch: bind, record, submit, map, hand the readings over, unmap.

use std::ops::Range;
use std::time::Instant;

use crate::cast::{CastTimings, Readback, Reading, Want};
use crate::error::GpuError;
use crate::layout::{dispatch_grid, PassParams};
use crate::sensors::GpuSensors;

/// The sizes of one pass's outputs, and which agents of the pass (relative to its first) are
/// copied into the readback buffers.
struct Outputs {
    lidar_bytes: u64,
    camera_bytes: u64,
    /// Bytes of one agent's LiDAR output.
    ray_stride: u64,
    /// Bytes of one agent's image output (whole words).
    image_stride: u64,
    lidar_back: Range<usize>,
    camera_back: Range<usize>,
}

impl Outputs {
    /// The byte range of the output buffer holding the LiDAR of `lidar_back`.
    fn lidar_span(&self) -> Range<u64> {
        self.lidar_back.start as u64 * self.ray_stride..self.lidar_back.end as u64 * self.ray_stride
    }

    /// The byte range of the output buffer holding the images of `camera_back`.
    fn camera_span(&self) -> Range<u64> {
        self.camera_back.start as u64 * self.image_stride..self.camera_back.end as u64 * self.image_stride
    }

    /// Bytes of LiDAR read back.
    fn lidar_read(&self) -> u64 {
        let span = self.lidar_span();
        span.end - span.start
    }

    /// Bytes of images read back.
    fn camera_read(&self) -> u64 {
        let span = self.camera_span();
        span.end - span.start
    }
}

impl GpuSensors {
    /// One dispatch over agents `base .. base + count` (already uploaded); copies back the
    /// readings of `back` (ranges relative to `base`) and hands every agent's readings to
    /// `sink(base, readings)`.
    pub(crate) fn pass(
        &mut self,
        base: u32,
        count: u32,
        want: Want,
        back: &Readback,
        sink: &mut dyn FnMut(usize, &[Reading<'_>]),
    ) -> Result<CastTimings, GpuError> {
        let mut timings = CastTimings { passes: 1, ..Default::default() };
        let start = Instant::now();
        let layout = self.layout.as_ref().ok_or_else(|| GpuError::BadRequest("not configured".into()))?;
        let grid = dispatch_grid(count, self.gpu.limits.max_compute_workgroups_per_dimension);
        let params = layout.pass(base, count, grid.0, want.lidar, want.camera);
        let (ray_stride, image_stride) = (u64::from(params.lidar_rays) * 4, u64::from(params.cam_words) * 4);
        let out = Outputs {
            lidar_bytes: u64::from(count) * ray_stride,
            camera_bytes: u64::from(count) * image_stride,
            ray_stride,
            image_stride,
            lidar_back: if ray_stride > 0 { back.lidar.clone() } else { 0..0 },
            camera_back: if image_stride > 0 { back.camera.clone() } else { 0..0 },
        };
        timings.readback_bytes = out.lidar_read() + out.camera_read();
        self.prepare_outputs(&out)?;
        let commands = self.record(&params, grid, &out)?;
        timings.upload = start.elapsed();

        let start = Instant::now();
        self.gpu.queue.submit([commands]);
        let mapped = self.gpu.map_read(&self.read_slices(&out), "the cast");
        timings.gpu = start.elapsed();
        let start = Instant::now();
        let delivered = mapped.and_then(|()| self.deliver(&params, &out, sink));
        // Unmap whatever was mapped, also after a failure, so the next batch can map again.
        if out.lidar_read() > 0 {
            self.lidar_read.buffer().unmap();
        }
        if out.camera_read() > 0 {
            self.camera_read.buffer().unmap();
        }
        delivered?;
        timings.readback = start.elapsed();
        if let Some(t) = self.timestamps.as_ref() {
            timings.dispatch = t.read(&self.gpu)?;
        }
        Ok(timings)
    }

    /// Grows the output and readback buffers to fit, rebuilding the bind group if needed.
    fn prepare_outputs(&mut self, out: &Outputs) -> Result<(), GpuError> {
        let mut rebind = self.bind_group.is_none();
        rebind |= self.lidar_out.reserve(&self.gpu, out.lidar_bytes)?;
        rebind |= self.camera_out.reserve(&self.gpu, out.camera_bytes)?;
        self.lidar_read.reserve(&self.gpu, out.lidar_read())?;
        self.camera_read.reserve(&self.gpu, out.camera_read())?;
        if rebind {
            self.bind_group = Some(self.caster.bind(
                &self.gpu,
                "caster bind group",
                &[
                    self.params.as_entire_binding(),
                    self.tables.buffer().as_entire_binding(),
                    self.maps.info().as_entire_binding(),
                    self.maps.cells().as_entire_binding(),
                    self.agents.buffer().as_entire_binding(),
                    self.lidar_out.buffer().as_entire_binding(),
                    self.camera_out.buffer().as_entire_binding(),
                ],
            )?);
        }
        Ok(())
    }

    /// Writes the parameters and records the dispatch, the copies into the readback buffers
    /// and the timestamp resolve.
    fn record(&self, params: &PassParams, grid: (u32, u32), out: &Outputs) -> Result<wgpu::CommandBuffer, GpuError> {
        let bind_group = self.bind_group.as_ref().ok_or_else(|| GpuError::BadRequest("no bind group".into()))?;
        self.gpu.queue.write_buffer(&self.params, 0, bytemuck::cast_slice(&params.words()));
        let mut encoder =
            self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("cast") });
        {
            let timestamp_writes = self.timestamps.as_ref().map(|t| wgpu::ComputePassTimestampWrites {
                query_set: &t.set,
                beginning_of_pass_write_index: Some(0),
                end_of_pass_write_index: Some(1),
            });
            let mut pass = encoder
                .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("cast sensors"), timestamp_writes });
            pass.set_pipeline(&self.caster.pipeline);
            pass.set_bind_group(0, bind_group, &[]);
            pass.dispatch_workgroups(grid.0, grid.1, 1);
        }
        // Only the consumed agents' readings leave the GPU.
        let (lidar, camera) = (out.lidar_span(), out.camera_span());
        if out.lidar_read() > 0 {
            encoder.copy_buffer_to_buffer(
                self.lidar_out.buffer(),
                lidar.start,
                self.lidar_read.buffer(),
                0,
                out.lidar_read(),
            );
        }
        if out.camera_read() > 0 {
            encoder.copy_buffer_to_buffer(
                self.camera_out.buffer(),
                camera.start,
                self.camera_read.buffer(),
                0,
                out.camera_read(),
            );
        }
        if let Some(t) = self.timestamps.as_ref() {
            encoder.resolve_query_set(&t.set, 0..2, &t.resolve, 0);
            encoder.copy_buffer_to_buffer(&t.resolve, 0, &t.read, 0, 16);
        }
        self.gpu.scoped("recording the cast", 0, |_| encoder.finish())
    }

    /// The readback ranges this pass fills.
    fn read_slices(&self, out: &Outputs) -> Vec<wgpu::BufferSlice<'_>> {
        let mut slices = Vec::with_capacity(2);
        if out.lidar_read() > 0 {
            slices.push(self.lidar_read.buffer().slice(..out.lidar_read()));
        }
        if out.camera_read() > 0 {
            slices.push(self.camera_read.buffer().slice(..out.camera_read()));
        }
        slices
    }

    /// Cuts the mapped results into one [`Reading`] per agent and hands them to `sink`.
    fn deliver(
        &self,
        params: &PassParams,
        out: &Outputs,
        sink: &mut dyn FnMut(usize, &[Reading<'_>]),
    ) -> Result<(), GpuError> {
        let view = |bytes: u64, buffer: &wgpu::Buffer| -> Result<Option<wgpu::BufferView>, GpuError> {
            if bytes == 0 {
                return Ok(None);
            }
            let slice = buffer.slice(..bytes);
            slice.get_mapped_range().map(Some).map_err(|e| GpuError::DeviceLost(format!("reading results: {e}")))
        };
        let lidar_view = view(out.lidar_read(), self.lidar_read.buffer())?;
        let camera_view = view(out.camera_read(), self.camera_read.buffer())?;
        let (lidar, camera) = (lidar_view.as_deref(), camera_view.as_deref());
        let ray_bytes = out.ray_stride as usize;
        let word_bytes = out.image_stride as usize;
        let image_bytes = params.cam_width as usize * params.cam_height as usize * 3;
        let (lidar_back, camera_back) = (&out.lidar_back, &out.camera_back);
        let readings: Vec<Reading<'_>> = (0..params.agent_count as usize)
            .map(|i| Reading {
                lidar: lidar.filter(|_| lidar_back.contains(&i)).map(|v| {
                    let at = (i - lidar_back.start) * ray_bytes;
                    &v[at..at + ray_bytes]
                }),
                pixels: camera.filter(|_| camera_back.contains(&i)).map(|v| {
                    let at = (i - camera_back.start) * word_bytes;
                    &v[at..at + image_bytes]
                }),
                width: params.cam_width,
                height: params.cam_height,
            })
            .collect();
        sink(params.agent_base as usize, &readings);
        Ok(())
    }
}
