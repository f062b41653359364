//! Timing the compute pass on the GPU's own clock, where the adapter has timestamp queries.

use std::time::Duration;

use crate::device::Gpu;
use crate::error::GpuError;

/// A two-entry timestamp query (start and end of the compute pass) and its readback.
#[derive(Debug)]
pub(crate) struct Timestamps {
    pub set: wgpu::QuerySet,
    pub resolve: wgpu::Buffer,
    pub read: wgpu::Buffer,
}

impl Timestamps {
    /// The queries, where the device has timestamp queries.
    pub(crate) fn new(gpu: &Gpu) -> Result<Option<Self>, GpuError> {
        if !gpu.timestamps {
            return Ok(None);
        }
        use wgpu::BufferUsages as U;
        let set = gpu.scoped("timestamp queries", 16, |d| {
            d.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("cast timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            })
        })?;
        let resolve = gpu.buffer("timestamp resolve", 16, U::QUERY_RESOLVE | U::COPY_SRC)?;
        let read = gpu.buffer("timestamp readback", 16, U::MAP_READ | U::COPY_DST)?;
        Ok(Some(Self { set, resolve, read }))
    }

    /// The pass's duration on the GPU clock, from the last resolved queries.
    pub(crate) fn read(&self, gpu: &Gpu) -> Result<Option<Duration>, GpuError> {
        let slice = self.read.slice(..);
        gpu.map_read(&[slice], "timestamps")?;
        let ticks = {
            let view = slice.get_mapped_range().map_err(|e| GpuError::DeviceLost(e.to_string()))?;
            let start = u64::from_le_bytes(view[0..8].try_into().unwrap_or_default());
            let end = u64::from_le_bytes(view[8..16].try_into().unwrap_or_default());
            end.saturating_sub(start)
        };
        self.read.unmap();
        let ns = ticks as f64 * f64::from(gpu.timestamp_period_ns);
        Ok((ns > 0.0).then(|| Duration::from_nanos(ns as u64)))
    }
}
