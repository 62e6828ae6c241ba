//! vril-render owns every pixel vril makes: it tessellates a `vril_sim` scene snapshot
//! (plain data: shapes, poses, colours, camera) and draws it with wgpu into the robot's
//! RGB-D head camera (colour and metric depth), builds the gap-filled surface the
//! operator sees from a free virtual camera out of that RGB-D frame on the GPU, and draws
//! overlays (target markers, intent arrow, target-gripper ghost, text HUD) for the
//! desktop view, the two eyes of a headset and offscreen tests, all through one code
//! path ([`OperatorView::render`] into caller-supplied [`Eye`] targets). It never
//! touches physics.
//!
//! Frames: every camera and eye is an optical frame (x right, y down, z forward); pixel
//! `(i, j)` has its centre at `(i + 0.5, j + 0.5)`. Depth is metres along the optical
//! axis, 0 where there is no return. Projections use reversed, infinite-far Z.
//!
//! Start with [`Gpu::new`] (a clear [`RenderError::NoAdapter`] without any adapter),
//! then [`SceneRenderer`], [`RgbdTarget`] and [`OperatorView`].

mod cloud_mesh;
pub mod font;
mod gpu;
mod head_camera;
pub mod image;
mod mesh;
pub mod noise;
mod operator;
pub mod projection;
pub mod quality;
mod scene_pass;
mod target;

pub use gpu::{Gpu, GpuConfig, block_on};
pub use head_camera::PolicyCamera;
pub use noise::SensorNoise;
pub use operator::{
    CLOUD_SPACINGS, ClassifiedMesh, CloudSpacing, CloudStyle, Eye, Hud, MAX_STRIDE,
    OffscreenTarget, OperatorView, OverlayArrow, OverlayPanel, OverlayPoint, Overlays, PanelId,
    cloud_intrinsics, encodes_in_shader, read_colour_texture,
};
pub use projection::{Frustum, ViewCamera};
pub use scene_pass::SceneRenderer;
pub use target::{RgbdFrame, RgbdTarget, texture};
/// The wgpu this crate uses (callers hand it textures and formats).
pub use wgpu;

/// Errors of the renderer. None of them is a panic: a machine without a GPU gets
/// [`RenderError::NoAdapter`].
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No graphics adapter matched (no GPU, no software rasteriser installed).
    #[error(
        "no graphics adapter found ({wanted}); adapters seen: [{seen}]. Install a GPU \
         driver or Mesa's lavapipe (Debian: mesa-vulkan-drivers), or unset \
         WGPU_ADAPTER_NAME / WGPU_BACKEND"
    )]
    NoAdapter {
        /// What was asked for.
        wanted: String,
        /// Names of the adapters that exist.
        seen: String,
    },
    /// The adapter refused to create a device.
    #[error("creating a device on {adapter}: {msg}")]
    Device {
        /// Adapter name.
        adapter: String,
        /// wgpu's message.
        msg: String,
    },
    /// Waiting for the GPU or mapping a readback buffer failed.
    #[error("reading back from the GPU: {0}")]
    Readback(String),
    /// A caller-supplied argument does not fit (sizes, formats).
    #[error("invalid argument: {0}")]
    Invalid(String),
    /// Reading or writing an image file.
    #[error("image {path}: {msg}")]
    Image {
        /// File.
        path: String,
        /// What went wrong.
        msg: String,
    },
}
