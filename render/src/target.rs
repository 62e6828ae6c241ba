//! Render targets of the RGB-D camera and the frames read back from them.

use nalgebra::Isometry3;
use vril_sim::CameraIntrinsics;

use crate::{Gpu, RenderError};

/// Colour format of camera images: 8-bit sRGB (what a camera delivers); shaders write
/// linear colour and the hardware encodes.
pub const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
/// Metric depth: f32 metres along the optical axis.
pub const METRIC_DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;
/// Z buffer of every pass (reversed Z: greater is nearer).
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// An RGB-D frame on the CPU, row-major from the top-left pixel.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RgbdFrame {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// sRGB colour, 3 bytes a pixel.
    pub rgb: Vec<u8>,
    /// Depth along the optical axis (m), 0 where there is no return.
    pub depth_m: Vec<f32>,
}

impl RgbdFrame {
    /// Depth at pixel `(x, y)`.
    pub fn depth(&self, x: u32, y: u32) -> f32 {
        self.depth_m[(y * self.width + x) as usize]
    }
}

/// Bytes per row of a readback buffer: wgpu wants multiples of 256.
pub(crate) fn padded_row_bytes(width: u32, bytes_per_pixel: u32) -> u32 {
    let unpadded = width * bytes_per_pixel;
    let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
    unpadded.div_ceil(align) * align
}

/// A 2D texture of one mip level and one sample: a render target, a panel's picture.
pub fn texture(
    gpu: &Gpu,
    label: &str,
    width: u32,
    height: u32,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    gpu.device.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
        mip_level_count: 1,
        sample_count: 1,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

pub(crate) fn readback_buffer(gpu: &Gpu, label: &str, width: u32, height: u32) -> wgpu::Buffer {
    gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: u64::from(padded_row_bytes(width, 4)) * u64::from(height),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    })
}

pub(crate) fn copy_to_buffer(
    encoder: &mut wgpu::CommandEncoder,
    texture: &wgpu::Texture,
    buffer: &wgpu::Buffer,
    width: u32,
    height: u32,
) {
    encoder.copy_texture_to_buffer(
        wgpu::TexelCopyTextureInfo {
            texture,
            mip_level: 0,
            origin: wgpu::Origin3d::ZERO,
            aspect: wgpu::TextureAspect::All,
        },
        wgpu::TexelCopyBufferInfo {
            buffer,
            layout: wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(padded_row_bytes(width, 4)),
                rows_per_image: Some(height),
            },
        },
        wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        },
    );
}

/// The GPU side of an RGB-D camera: colour, metric depth and Z buffer of one size,
/// and the buffers they are read back through. Allocated once, reused every frame.
/// The operator view reads its colour and depth textures directly (no CPU round trip).
pub struct RgbdTarget {
    gpu: Gpu,
    /// Intrinsics of the image.
    pub intrinsics: CameraIntrinsics,
    /// Pose the last frame was rendered from.
    pub world_from_camera: Isometry3<f64>,
    /// Frames rendered into it so far: what was derived from one frame (the operator
    /// view's mesh) holds while this stays the same.
    pub(crate) generation: u64,
    pub(crate) colour: wgpu::Texture,
    pub(crate) colour_view: wgpu::TextureView,
    /// The colour texture viewed as UNORM: the sRGB-encoded values as stored, with no
    /// decoding (the operator view's cloud works on them).
    pub(crate) colour_srgb_bytes_view: wgpu::TextureView,
    pub(crate) depth_m: wgpu::Texture,
    pub(crate) depth_m_view: wgpu::TextureView,
    pub(crate) zbuffer_view: wgpu::TextureView,
    colour_readback: wgpu::Buffer,
    depth_readback: wgpu::Buffer,
}

impl RgbdTarget {
    /// Targets for an image with these intrinsics.
    pub fn new(gpu: &Gpu, intrinsics: CameraIntrinsics) -> Result<Self, RenderError> {
        let (w, h) = (intrinsics.width, intrinsics.height);
        let max = gpu.device.limits().max_texture_dimension_2d;
        if w < 2 || h < 2 || w > max || h > max {
            return Err(RenderError::Invalid(format!(
                "camera image {w}x{h} outside 2..={max}"
            )));
        }
        use wgpu::TextureUsages as U;
        let usage = U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC;
        let colour = gpu.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("camera colour"),
            size: wgpu::Extent3d {
                width: w,
                height: h,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: COLOUR_FORMAT,
            usage,
            view_formats: &[wgpu::TextureFormat::Rgba8Unorm],
        });
        let depth_m = texture(gpu, "camera depth", w, h, METRIC_DEPTH_FORMAT, usage);
        let zbuffer = texture(gpu, "camera z", w, h, DEPTH_FORMAT, U::RENDER_ATTACHMENT);
        Ok(Self {
            gpu: gpu.clone(),
            intrinsics,
            world_from_camera: Isometry3::identity(),
            generation: 0,
            colour_view: colour.create_view(&Default::default()),
            colour_srgb_bytes_view: colour.create_view(&wgpu::TextureViewDescriptor {
                label: Some("camera colour, sRGB values"),
                format: Some(wgpu::TextureFormat::Rgba8Unorm),
                ..Default::default()
            }),
            depth_m_view: depth_m.create_view(&Default::default()),
            zbuffer_view: zbuffer.create_view(&Default::default()),
            colour,
            depth_m,
            colour_readback: readback_buffer(gpu, "camera colour readback", w, h),
            depth_readback: readback_buffer(gpu, "camera depth readback", w, h),
        })
    }

    /// Width, height.
    pub fn size(&self) -> (u32, u32) {
        (self.intrinsics.width, self.intrinsics.height)
    }

    /// The colour texture (sRGB, for display or further passes; for reading: the frame
    /// in it is [`crate::SceneRenderer::render`]'s).
    pub fn colour_texture(&self) -> &wgpu::Texture {
        &self.colour
    }

    /// The metric depth texture (R32Float metres; for reading, as the colour texture).
    pub fn depth_texture(&self) -> &wgpu::Texture {
        &self.depth_m
    }

    /// Copies the last rendered frame to the CPU into `out` (its buffers are reused).
    pub fn read_into(&self, out: &mut RgbdFrame) -> Result<(), RenderError> {
        let (w, h) = self.size();
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("camera readback"),
            });
        copy_to_buffer(&mut encoder, &self.colour, &self.colour_readback, w, h);
        copy_to_buffer(&mut encoder, &self.depth_m, &self.depth_readback, w, h);
        self.gpu.queue.submit([encoder.finish()]);
        let row = padded_row_bytes(w, 4) as usize;
        let (wu, hu) = (w as usize, h as usize);
        out.width = w;
        out.height = h;
        out.rgb.clear();
        out.rgb.reserve(wu * hu * 3);
        self.gpu.read_buffer(&self.colour_readback, |bytes| {
            for y in 0..hu {
                for px in bytes[y * row..y * row + wu * 4].chunks_exact(4) {
                    out.rgb.extend_from_slice(&px[..3]);
                }
            }
        })?;
        out.depth_m.clear();
        out.depth_m.reserve(wu * hu);
        self.gpu.read_buffer(&self.depth_readback, |bytes| {
            for y in 0..hu {
                out.depth_m.extend(
                    bytes[y * row..y * row + wu * 4]
                        .chunks_exact(4)
                        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
                );
            }
        })?;
        Ok(())
    }

    /// Copies the last rendered frame to the CPU.
    pub fn read(&self) -> Result<RgbdFrame, RenderError> {
        let mut out = RgbdFrame::default();
        self.read_into(&mut out)?;
        Ok(out)
    }
}
