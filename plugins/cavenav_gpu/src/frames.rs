//! Offscreen frame dump: the GPU's camera images copied into a texture and read back as
//! images, for looking at what the agents see.

use image::RgbImage;

use crate::cast::{Readback, Want};
use crate::error::GpuError;
use crate::layout::AgentPose;
use crate::sensors::GpuSensors;

/// Bytes per texel of the RGBA atlas.
const TEXEL_BYTES: u32 = 4;

impl GpuSensors {
    /// Renders the cameras of `agents` (on the uploaded maps) and returns one image per agent,
    /// read back through an RGBA texture atlas rather than the cast's buffers: the same pixels
    /// that [`GpuSensors::cast_each`] delivers, by another route.
    pub fn frames(&mut self, agents: &[AgentPose]) -> Result<Vec<RgbImage>, GpuError> {
        let (width, height) = self.layout.as_ref().map_or((0, 0), |l| l.image_size());
        if width == 0 {
            return Err(GpuError::BadRequest("frames need a configured camera".into()));
        }
        // One atlas per dispatch: the camera output buffer holds one pass's images.
        let max_side = self.gpu.limits.max_texture_dimension_2d;
        let camera_only = Want { lidar: false, camera: true };
        let per_atlas = ((max_side / height).max(1) as usize).min(self.agents_per_pass(camera_only)?);
        let mut images = Vec::with_capacity(agents.len());
        for chunk in agents.chunks(per_atlas) {
            // The cast leaves this chunk's images in the camera output buffer (nothing is read
            // back through the cast's buffers).
            self.run(chunk, camera_only, &Readback::none(), &mut |_, _| {})?;
            images.extend(self.read_atlas(chunk.len() as u32, width, height)?);
        }
        Ok(images)
    }

    /// Copies the first `count` images of the camera output buffer into an atlas texture and
    /// reads it back.
    fn read_atlas(&mut self, count: u32, width: u32, height: u32) -> Result<Vec<RgbImage>, GpuError> {
        let cam_words = self.layout.as_ref().map_or(0, |l| l.cam_words());
        let size = wgpu::Extent3d { width, height: height * count, depth_or_array_layers: 1 };
        let texture = self.gpu.scoped("frame atlas", u64::from(size.width * size.height * TEXEL_BYTES), |d| {
            d.create_texture(&wgpu::TextureDescriptor {
                label: Some("frame atlas"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8Uint,
                usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::COPY_SRC,
                view_formats: &[],
            })
        })?;
        let view = texture.create_view(&wgpu::TextureViewDescriptor::default());
        let row_bytes = (width * TEXEL_BYTES).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT);
        let read_bytes = u64::from(row_bytes) * u64::from(size.height);
        let read = self.gpu.buffer(
            "frame readback",
            read_bytes,
            wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        )?;
        let params = [width, height, cam_words, 0, count, 0, 0, 0];
        let params_buf =
            self.gpu.buffer("frame parameters", 32, wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST)?;
        self.gpu.queue.write_buffer(&params_buf, 0, bytemuck::cast_slice(&params));
        let bind_group = self.frames.bind(
            &self.gpu,
            "frames bind group",
            &[
                params_buf.as_entire_binding(),
                self.camera_out.buffer().as_entire_binding(),
                wgpu::BindingResource::TextureView(&view),
            ],
        )?;
        let mut encoder =
            self.gpu.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frames") });
        {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("expand frames"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.frames.pipeline);
            pass.set_bind_group(0, &bind_group, &[]);
            pass.dispatch_workgroups(width.div_ceil(8), size.height.div_ceil(8), 1);
        }
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &read,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(row_bytes),
                    rows_per_image: Some(size.height),
                },
            },
            size,
        );
        let commands = self.gpu.scoped("recording the frame dump", 0, |_| encoder.finish())?;
        self.gpu.queue.submit([commands]);
        let slice = read.slice(..);
        self.gpu.map_read(&[slice], "frame readback")?;
        let images = {
            let bytes = slice.get_mapped_range().map_err(|e| GpuError::DeviceLost(format!("reading frames: {e}")))?;
            (0..count).map(|j| atlas_image(&bytes, row_bytes, j * height, width, height)).collect()
        };
        read.unmap();
        Ok(images)
    }
}

/// The `width x height` RGB image whose first row is row `first_row` of an RGBA atlas with
/// rows of `row_bytes` bytes.
fn atlas_image(atlas: &[u8], row_bytes: u32, first_row: u32, width: u32, height: u32) -> RgbImage {
    let mut rgb = Vec::with_capacity((width * height * 3) as usize);
    for row in first_row..first_row + height {
        let start = (row * row_bytes) as usize;
        let texels = &atlas[start..start + (width * TEXEL_BYTES) as usize];
        rgb.extend(texels.chunks_exact(TEXEL_BYTES as usize).flat_map(|t| [t[0], t[1], t[2]]));
    }
    RgbImage::from_raw(width, height, rgb).unwrap_or_else(|| unreachable!("sized to fit"))
}

/// Encodes `image` as PNG bytes.
pub fn png_bytes(image: &RgbImage) -> Result<Vec<u8>, GpuError> {
    let mut bytes = Vec::new();
    image
        .write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|e| GpuError::Png(e.to_string()))?;
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atlas_rows_become_rgb_images() {
        // A 2 x 1 image per agent, two agents, rows padded to 256 bytes.
        let mut atlas = vec![0u8; 256 * 2];
        atlas[..8].copy_from_slice(&[1, 2, 3, 255, 4, 5, 6, 255]);
        atlas[256..264].copy_from_slice(&[7, 8, 9, 255, 10, 11, 12, 255]);
        let second = atlas_image(&atlas, 256, 1, 2, 1);
        assert_eq!(second.as_raw(), &vec![7, 8, 9, 10, 11, 12]);
        let png = png_bytes(&second).unwrap();
        assert_eq!(&png[1..4], b"PNG");
        let back = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!(back, second);
    }
}
