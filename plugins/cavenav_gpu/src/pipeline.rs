//! The compute pipelines: the sensor caster and the frame-dump expander.

use crate::device::Gpu;
use crate::error::GpuError;

/// The caster's WGSL: the shared helpers, then the kernel.
pub(crate) const CASTER_SOURCE: &str =
    concat!(include_str!("shaders/common.wgsl"), "\n", include_str!("shaders/caster.wgsl"));

/// The frame expander's WGSL.
pub(crate) const FRAMES_SOURCE: &str = include_str!("shaders/frames.wgsl");

/// Kinds of binding, in binding-number order.
#[derive(Clone, Copy)]
pub(crate) enum Bind {
    Uniform,
    Read,
    ReadWrite,
    StorageTexture(wgpu::TextureFormat),
}

fn layout_entry(binding: u32, kind: Bind) -> wgpu::BindGroupLayoutEntry {
    let buffer = |ty| wgpu::BindingType::Buffer { ty, has_dynamic_offset: false, min_binding_size: None };
    let ty = match kind {
        Bind::Uniform => buffer(wgpu::BufferBindingType::Uniform),
        Bind::Read => buffer(wgpu::BufferBindingType::Storage { read_only: true }),
        Bind::ReadWrite => buffer(wgpu::BufferBindingType::Storage { read_only: false }),
        Bind::StorageTexture(format) => wgpu::BindingType::StorageTexture {
            access: wgpu::StorageTextureAccess::WriteOnly,
            format,
            view_dimension: wgpu::TextureViewDimension::D2,
        },
    };
    wgpu::BindGroupLayoutEntry { binding, visibility: wgpu::ShaderStages::COMPUTE, ty, count: None }
}

/// A compute pipeline and the layout of its one bind group.
#[derive(Debug)]
pub(crate) struct Kernel {
    pub pipeline: wgpu::ComputePipeline,
    pub layout: wgpu::BindGroupLayout,
}

impl Kernel {
    /// Compiles `source` and builds the pipeline of `entry` with bindings `binds` (0, 1, ...).
    pub(crate) fn new(
        gpu: &Gpu,
        label: &'static str,
        source: &str,
        entry: &str,
        binds: &[Bind],
    ) -> Result<Self, GpuError> {
        gpu.scoped(label, 0, |device| {
            let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(source.into()),
            });
            let entries: Vec<_> = binds.iter().enumerate().map(|(i, b)| layout_entry(i as u32, *b)).collect();
            let layout = device
                .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries: &entries });
            let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: &[Some(&layout)],
                immediate_size: 0,
            });
            let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: Some(&pipeline_layout),
                module: &module,
                entry_point: Some(entry),
                compilation_options: wgpu::PipelineCompilationOptions::default(),
                cache: None,
            });
            Kernel { pipeline, layout }
        })
    }

    /// A bind group of `resources`, in binding order.
    pub(crate) fn bind(
        &self,
        gpu: &Gpu,
        label: &'static str,
        resources: &[wgpu::BindingResource<'_>],
    ) -> Result<wgpu::BindGroup, GpuError> {
        let entries: Vec<_> = resources
            .iter()
            .enumerate()
            .map(|(i, r)| wgpu::BindGroupEntry { binding: i as u32, resource: r.clone() })
            .collect();
        gpu.scoped(label, 0, |device| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(label),
                layout: &self.layout,
                entries: &entries,
            })
        })
    }
}

/// The caster: params, tables, maps, cells, agents, LiDAR out, camera out.
pub(crate) fn caster(gpu: &Gpu) -> Result<Kernel, GpuError> {
    use Bind::*;
    Kernel::new(
        gpu,
        "cavenav caster",
        CASTER_SOURCE,
        "cast_sensors",
        &[Uniform, Read, Read, Read, Read, ReadWrite, ReadWrite],
    )
}

/// The frame expander: params, camera words, RGBA atlas.
pub(crate) fn frames(gpu: &Gpu) -> Result<Kernel, GpuError> {
    use Bind::*;
    Kernel::new(
        gpu,
        "cavenav frames",
        FRAMES_SOURCE,
        "expand_frames",
        &[Uniform, Read, StorageTexture(wgpu::TextureFormat::Rgba8Uint)],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::layout::{GPU_MAX_CAMERA_WIDTH, PARAMS_WORDS};
    use crate::testing::gpu_or_skip;

    #[test]
    fn shader_constants_match_the_host() {
        assert!(CASTER_SOURCE.contains(&format!("const MAX_COLUMNS: u32 = {GPU_MAX_CAMERA_WIDTH}u;")));
        assert!(CASTER_SOURCE.contains("@workgroup_size(64)") && CASTER_SOURCE.contains("const WORKGROUP: u32 = 64u;"));
        // The Params block has PARAMS_WORDS fields.
        let block = &CASTER_SOURCE[CASTER_SOURCE.find("struct Params {").unwrap()..];
        let block = &block[..block.find('}').unwrap()];
        assert_eq!(block.matches(": u32,").count() + block.matches(": f32,").count(), PARAMS_WORDS);
    }

    /// A kernel dividing pairs with the shaders' `div_rn`.
    const DIVIDE: &str = "
@group(0) @binding(1) var<storage, read> pairs: array<vec2<f32>>;
@group(0) @binding(2) var<storage, read_write> quotients: array<f32>;
@compute @workgroup_size(64)
fn divide(@builtin(global_invocation_id) g: vec3<u32>) {
    if (g.x < arrayLength(&pairs)) {
        quotients[g.x] = div_rn(pairs[g.x].x, pairs[g.x].y);
    }
}
";

    /// `n` pairs `(a, b)`: `1 / |d|` for ray components (what the caster divides), moderate
    /// quotients, plus random normal floats.
    fn pairs(n: usize) -> Vec<[f32; 2]> {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        (0..n)
            .map(|i| {
                let (r1, r2) = (next(), next());
                let unit = |r: u64| (r >> 40) as f32 / (1u64 << 24) as f32;
                // A normal float with a random mantissa and an exponent in 2^-60 .. 2^59.
                let normal =
                    |r: u64| f32::from_bits((r as u32 & 0x007f_ffff) | ((((r >> 32) as u32 % 120) + 67) << 23));
                match i % 4 {
                    0 => [1.0, unit(r1).max(1e-30)],
                    1 => [unit(r1) * 20.0, 0.1 + unit(r2) * 50.0],
                    2 => [1.0 + unit(r1) * 200.0, unit(r2) * 30.0 + 1e-6],
                    _ => [normal(r1), normal(r2)],
                }
            })
            .collect()
    }

    #[test]
    fn gpu_division_is_correctly_rounded() {
        let Some(sensors) = gpu_or_skip("gpu_division_is_correctly_rounded") else { return };
        let gpu = &sensors.gpu;
        let source = format!("{}\n{DIVIDE}", include_str!("shaders/common.wgsl"));
        use Bind::*;
        let kernel = Kernel::new(gpu, "divide", &source, "divide", &[Uniform, Read, ReadWrite]).unwrap();
        let pairs = pairs(1 << 20);
        use wgpu::BufferUsages as U;
        let bytes = (pairs.len() * 4) as u64;
        let params = gpu.buffer("params", 64, U::UNIFORM | U::COPY_DST).unwrap();
        let input = gpu.buffer("pairs", bytes * 2, U::STORAGE | U::COPY_DST).unwrap();
        let output = gpu.buffer("quotients", bytes, U::STORAGE | U::COPY_SRC).unwrap();
        let read = gpu.buffer("readback", bytes, U::MAP_READ | U::COPY_DST).unwrap();
        gpu.queue.write_buffer(&params, 0, &[0; 64]);
        gpu.queue.write_buffer(&input, 0, bytemuck::cast_slice(&pairs));
        let bind = kernel
            .bind(gpu, "divide", &[params.as_entire_binding(), input.as_entire_binding(), output.as_entire_binding()])
            .unwrap();
        let mut encoder = gpu.device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(&kernel.pipeline);
            pass.set_bind_group(0, &bind, &[]);
            pass.dispatch_workgroups((pairs.len() as u32).div_ceil(64), 1, 1);
        }
        encoder.copy_buffer_to_buffer(&output, 0, &read, 0, bytes);
        gpu.queue.submit([encoder.finish()]);
        let slice = read.slice(..);
        gpu.map_read(&[slice], "quotients").unwrap();
        let view = slice.get_mapped_range().unwrap();
        let got: &[f32] = bytemuck::cast_slice(&view);
        let wrong: Vec<_> = pairs
            .iter()
            .zip(got)
            .filter(|([a, b], q)| (a / b).to_bits() != q.to_bits())
            .take(5)
            .map(|([a, b], q)| format!("{a:e} / {b:e}: CPU {:e}, GPU {q:e}", a / b))
            .collect();
        assert!(wrong.is_empty(), "div_rn differs from IEEE division: {wrong:?}");
        // The documented edge cases: zero numerator, zero divisor (F32_MAX, never infinity).
        drop(view);
        read.unmap();
    }
}
