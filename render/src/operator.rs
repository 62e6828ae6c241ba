//! The operator's view: the head camera's RGB-D frame turned, on the GPU, into a
//! gap-free coloured surface drawn from a free virtual camera, with overlays (placement
//! markers, intent arrow, target-gripper ghost, text HUD). One render call draws any
//! number of [`Eye`]s (a desktop view, the two eyes of a headset, an offscreen test
//! target) from the same uploaded frame: one draw of the cloud per eye.

use std::collections::HashMap;

use bytemuck::{Pod, Zeroable};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use vril_sim::Scene;
use vril_sim::scene::{GripperOverlay, Marker, ShapeKind};

use crate::cloud_mesh::{CloudMesh, classify};
use crate::mesh::{Instance, UnitMesh};
use crate::projection::ViewCamera;
use crate::scene_pass::{
    GpuMeshes, GrowBuffer, InstanceBatch, SCENE_WGSL, UNIFORM_SLOT, ViewUniform, push_shape,
    vertex_layouts, view_bind_group_layout, view_uniforms,
};
use crate::target::{
    COLOUR_FORMAT, DEPTH_FORMAT, RgbdFrame, RgbdTarget, copy_to_buffer, padded_row_bytes,
    readback_buffer, texture,
};
use crate::{Gpu, RenderError, font};

/// WGSL of the cloud.
pub const CLOUD_WGSL: &str = concat!(
    include_str!("../../shaders/view.wgsl"),
    include_str!("../../shaders/cloud.wgsl")
);
/// WGSL of the HUD.
pub const TEXT_WGSL: &str = concat!(
    include_str!("../../shaders/view.wgsl"),
    include_str!("../../shaders/text.wgsl")
);
/// WGSL of the world-space panels.
pub const PANEL_WGSL: &str = concat!(
    include_str!("../../shaders/view.wgsl"),
    include_str!("../../shaders/panel.wgsl")
);

/// Most eyes one render call draws.
pub const MAX_EYES: usize = 4;

/// Neighbouring samples whose depths differ by more than this fraction of the nearer
/// one are different surfaces: the mesh is cut between them.
pub const DEPTH_CUT_FRACTION: f32 = 0.04;

/// How the RGB-D frame becomes a picture.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CloudStyle {
    /// Depth mesh cut at discontinuities, plus pixel-footprint skirts on cuts: no gaps.
    #[default]
    Surface,
    /// One output pixel per sample: the naive cloud (for comparison).
    Points,
}

/// One target to draw into: a window's surface texture, an offscreen texture or one
/// eye's swapchain image of a headset.
pub struct Eye<'a> {
    /// Pose and frustum (asymmetric for headset eyes).
    pub camera: ViewCamera,
    /// Where to draw.
    pub target: &'a wgpu::TextureView,
    /// The target's format.
    pub format: wgpu::TextureFormat,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Only this rectangle `[x, y, width, height]` is drawn (a window's part that a panel
    /// does not cover); none: all of it.
    pub scissor: Option<[u32; 4]>,
}

/// Text in the corner of the view.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Hud {
    /// Lines, top to bottom, with their linear RGBA colour.
    pub lines: Vec<(String, [f32; 4])>,
}

impl Hud {
    /// The teleoperation status: task, recording state, episode count, elapsed time.
    pub fn status(task: &str, recording: bool, episodes: usize, elapsed_s: f64) -> Self {
        let white = [0.95, 0.95, 0.95, 1.0];
        let (rec, rec_colour) = if recording {
            ("RECORDING", [1.0, 0.15, 0.1, 1.0])
        } else {
            ("NOT RECORDING", [0.7, 0.7, 0.7, 1.0])
        };
        Self {
            lines: vec![
                (format!("TASK: {task}"), white),
                (rec.to_owned(), rec_colour),
                (format!("EPISODES: {episodes}"), white),
                (format!("TIME: {elapsed_s:.1} S"), white),
            ],
        }
    }
}

/// What is drawn over the cloud.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overlays {
    /// Translucent placement markers.
    pub markers: Vec<Marker>,
    /// Grippers: an intent arrow from each to its target and a ghost at the target.
    pub grippers: Vec<GripperOverlay>,
    /// Text.
    pub hud: Option<Hud>,
    /// Points (drawn as small spheres): a policy's feature points, its predictions.
    pub points: Vec<OverlayPoint>,
    /// Arrows: a policy's commanded velocity.
    pub arrows: Vec<OverlayArrow>,
    /// Textured rectangles in the scene (a headset's UI panels).
    pub panels: Vec<OverlayPanel>,
}

/// A texture registered with [`OperatorView::add_panel`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PanelId(usize);

/// A texture on a flat rectangle in the scene: a UI panel a headset's operator sees
/// and points at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverlayPanel {
    /// Which texture.
    pub panel: PanelId,
    /// The rectangle's centre and orientation: its face is the local x-y plane, x to
    /// the texture's right, y to its top, +z out of the front face.
    pub world_from_panel: Isometry3<f64>,
    /// Width and height (m).
    pub size_m: [f64; 2],
}

impl OverlayPanel {
    /// The world point at texture coordinates `uv` (`[0, 0]` the top-left corner,
    /// `[1, 1]` the bottom-right).
    pub fn point(&self, uv: [f64; 2]) -> Vector3<f64> {
        let local = Vector3::new(
            (uv[0] - 0.5) * self.size_m[0],
            (0.5 - uv[1]) * self.size_m[1],
            0.0,
        );
        (self.world_from_panel * nalgebra::Point3::from(local)).coords
    }

    /// Where the ray from `origin` along `direction` (world) meets the front face: its
    /// texture coordinates and the distance along the unit direction. `None` when it
    /// misses the rectangle, points away from it or meets the back face.
    pub fn hit(&self, origin: &Vector3<f64>, direction: &Vector3<f64>) -> Option<([f64; 2], f64)> {
        let d = direction.try_normalize(1e-12)?;
        let inverse = self.world_from_panel.inverse();
        let o = inverse * nalgebra::Point3::from(*origin);
        let d = inverse.rotation * d;
        // From the front (z > 0), towards the face.
        if o.z <= 0.0 || d.z >= -1e-9 {
            return None;
        }
        let t = -o.z / d.z;
        let at = o.coords + d * t;
        let uv = [at.x / self.size_m[0] + 0.5, 0.5 - at.y / self.size_m[1]];
        uv.iter()
            .all(|c| (0.0..=1.0).contains(c))
            .then_some((uv, t))
    }

    fn quad(&self) -> PanelQuad {
        let corner = self.point([0.0, 0.0]);
        let right = self.point([1.0, 0.0]) - corner;
        let down = self.point([0.0, 1.0]) - corner;
        let v = |v: Vector3<f64>| [v.x as f32, v.y as f32, v.z as f32, 0.0];
        PanelQuad {
            corner: v(corner),
            right: v(right),
            down: v(down),
        }
    }
}

/// A point drawn over the cloud.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverlayPoint {
    /// Where (world).
    pub world: Vector3<f64>,
    /// Sphere radius (m).
    pub radius_m: f64,
    /// Linear RGBA.
    pub colour: [f32; 4],
}

/// An arrow drawn over the cloud.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverlayArrow {
    /// Its tail (world).
    pub from: Vector3<f64>,
    /// Its tip (world).
    pub to: Vector3<f64>,
    /// Linear RGBA.
    pub colour: [f32; 4],
}

impl Overlays {
    /// Nothing over the cloud.
    pub fn none() -> Self {
        Self::default()
    }

    /// The markers and grippers of `scene`, with `hud`.
    pub fn from_scene(scene: &Scene, hud: Option<Hud>) -> Self {
        Self {
            markers: scene.markers.clone(),
            grippers: scene.grippers.clone(),
            hud,
            points: Vec::new(),
            arrows: Vec::new(),
            panels: Vec::new(),
        }
    }
}

/// Colour of the intent arrow (linear RGBA).
pub const ARROW_COLOUR: [f32; 4] = [1.0, 0.8, 0.05, 0.95];
/// Colour of the target-gripper ghost.
pub const GHOST_COLOUR: [f32; 4] = [0.15, 0.85, 1.0, 0.4];

fn gripper_overlay(batch: &mut InstanceBatch, g: &GripperOverlay) {
    arrow(
        batch,
        g.world_from_tool.translation.vector,
        g.world_from_target.translation.vector,
        ARROW_COLOUR,
    );
    ghost(batch, g);
}

/// An arrow from `from` to `to` (nothing when shorter than 5 mm).
fn arrow(batch: &mut InstanceBatch, from: Vector3<f64>, to: Vector3<f64>, colour: [f32; 4]) {
    let d = to - from;
    let length = d.norm();
    if length > 0.005 {
        let dir = d / length;
        let rot = UnitQuaternion::rotation_between(&Vector3::y(), &dir).unwrap_or_else(|| {
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
        });
        let head = (0.4 * length).min(0.03);
        let shaft = length - head;
        let at = |s: f64| Isometry3::from_parts(Translation3::from(from + dir * s), rot);
        batch.push(
            UnitMesh::Cylinder,
            Instance::new(
                &at(shaft / 2.0),
                Vector3::new(0.004, shaft / 2.0, 0.004),
                colour,
            ),
        );
        batch.push(
            UnitMesh::Cone,
            Instance::new(
                &at(shaft + head / 2.0),
                Vector3::new(0.012, head / 2.0, 0.012),
                colour,
            ),
        );
    }
}

/// The ghost of the commanded gripper.
fn ghost(batch: &mut InstanceBatch, g: &GripperOverlay) {
    // Ghost of the commanded gripper: palm behind the tool point (tool x points out of
    // the gripper), fingers either side along y.
    let t = g.world_from_target;
    let gap = if g.closed { 0.01 } else { 0.08 };
    let boxes = [
        (Vector3::new(-0.075, 0.0, 0.0), [0.03, 0.045, 0.02]),
        (
            Vector3::new(-0.02, gap / 2.0 + 0.005, 0.0),
            [0.025, 0.005, 0.008],
        ),
        (
            Vector3::new(-0.02, -gap / 2.0 - 0.005, 0.0),
            [0.025, 0.005, 0.008],
        ),
    ];
    for (offset, half) in boxes {
        push_shape(
            batch,
            &ShapeKind::Box { half_extents: half },
            &(t * Translation3::from(offset)),
            GHOST_COLOUR,
        );
    }
    push_shape(
        batch,
        &ShapeKind::Sphere { radius: 0.008 },
        &t,
        [GHOST_COLOUR[0], GHOST_COLOUR[1], GHOST_COLOUR[2], 0.8],
    );
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct CloudUniform {
    world_from_camera: [[f32; 4]; 4],
    intrinsics: [f32; 4],
    size: [f32; 4],
    merge: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct PanelQuad {
    corner: [f32; 4],
    right: [f32; 4],
    down: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct TextQuad {
    rect: [f32; 4],
    colour: [f32; 4],
    glyph: i32,
}

/// The buffers a classification of the cloud writes (`cs_classify` in cloud.wgsl), as
/// [`OperatorView::classified_mesh`] reads them back.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ClassifiedMesh {
    /// Six per quad of the grid: its two triangles, its share of a flat block's fan, or
    /// zeros (dropped).
    pub mesh_indices: Vec<u32>,
    /// Six per grid sample: its skirt's two triangles, or zeros.
    pub skirt_indices: Vec<u32>,
    /// Four words per grid sample: world x, y, z (f32 bits) and RGBA8 sRGB colour.
    pub vertices: Vec<u32>,
}

/// Bytes of one mesh vertex `cs_classify` writes: world x, y, z (f32) and RGBA8 sRGB.
const MESH_VERTEX_BYTES: u64 = 16;
const MESH_VERTEX: [wgpu::VertexAttribute; 2] =
    wgpu::vertex_attr_array![0 => Float32x3, 1 => Unorm8x4];

/// HUD layout, in 1280x720 reference pixels.
const HUD_MARGIN: f32 = 16.0;
const HUD_FONT_PX: f32 = 3.0;

struct Pipelines {
    mesh: wgpu::RenderPipeline,
    skirt: wgpu::RenderPipeline,
    points: wgpu::RenderPipeline,
    overlay: wgpu::RenderPipeline,
    text: wgpu::RenderPipeline,
    panel: wgpu::RenderPipeline,
}

struct CloudBinding {
    colour: wgpu::Texture,
    depth: wgpu::Texture,
    group: wgpu::BindGroup,
    /// The mesh's and the skirts' index buffers and the group `cs_classify` writes them
    /// through.
    mesh_indices: wgpu::Buffer,
    skirt_indices: wgpu::Buffer,
    /// The mesh's vertices, one per grid sample (see `MESH_VERTEX`).
    mesh_vertices: wgpu::Buffer,
    indices_group: wgpu::BindGroup,
    /// The source's frame, the stride and the largest flat block the index buffers were
    /// classified for (none: not yet). They depend on nothing else, so a frame drawn
    /// again from the same camera frame reuses them (a headset at 90 Hz draws each 30 Hz
    /// camera frame three times; the desktop on lavapipe, at about 20 Hz, gets a new
    /// camera frame every time).
    classified: Option<(u64, u32, u32)>,
    /// The grid (samples a side) the buffers were last classified for ((0, 0): not yet).
    grid: (u32, u32),
}

/// Draws the operator's view. Holds its pipelines (one set per target format), Z
/// buffers (one per target size) and buffers; steady frames allocate nothing.
pub struct OperatorView {
    gpu: Gpu,
    cloud_shader: wgpu::ShaderModule,
    scene_shader: wgpu::ShaderModule,
    text_shader: wgpu::ShaderModule,
    panel_shader: wgpu::ShaderModule,
    cloud_layout: wgpu::BindGroupLayout,
    indices_layout: wgpu::BindGroupLayout,
    classify: wgpu::ComputePipeline,
    /// Times the mesh was classified (see [`OperatorView::classifications`]).
    classifications: u64,
    cloud_pipeline_layout: wgpu::PipelineLayout,
    overlay_pipeline_layout: wgpu::PipelineLayout,
    text_pipeline_layout: wgpu::PipelineLayout,
    panel_layout: wgpu::BindGroupLayout,
    panel_pipeline_layout: wgpu::PipelineLayout,
    panel_sampler: wgpu::Sampler,
    /// Each registered panel texture's bind group, by [`PanelId`].
    panel_groups: Vec<wgpu::BindGroup>,
    panel_quads: Vec<PanelQuad>,
    panel_buffer: GrowBuffer,
    pipelines: HashMap<wgpu::TextureFormat, Pipelines>,
    zbuffers: HashMap<(u32, u32), wgpu::TextureView>,
    view_buffer: wgpu::Buffer,
    view_group: wgpu::BindGroup,
    cloud_buffer: wgpu::Buffer,
    cloud_binding: Option<CloudBinding>,
    text_group: wgpu::BindGroup,
    meshes: GpuMeshes,
    batch: InstanceBatch,
    overlay_instances: GrowBuffer,
    quads: Vec<TextQuad>,
    quad_buffer: GrowBuffer,
    /// Clear colour of the view (alpha 0: pixels the cloud leaves empty stay
    /// transparent, which the hole metric reads).
    pub background: wgpu::Color,
    /// Pixels between the camera samples the surface is drawn from: 1 draws every
    /// pixel; 2 draws a quarter of the triangles (a window instead renders the head
    /// camera coarser and draws it at 1: see [`CloudSpacing`]).
    pub stride: u32,
    /// The largest block of quads a side that may be drawn as one fan of triangles where it is
    /// flat (`FLAT_DEPTH_STEP` and `FLAT_COLOUR_STEP` in cloud.wgsl: one plane of one
    /// colour, within rounding): 1 (never), 2, 4 or 8 (the default).
    pub largest_flat_block: u32,
    /// Whether the mesh is classified on the CPU (the default on a CPU adapter, where a
    /// compute dispatch runs on the submitting thread, one workgroup after another, and
    /// costs more than the loop in `cloud_mesh` does) rather than by `cs_classify`. Both
    /// build the same mesh.
    pub mesh_on_cpu: bool,
    cpu_frame: RgbdFrame,
    cpu_mesh: CloudMesh,
}

/// Most pixels between the samples the surface is drawn from: at 3 the hole fraction
/// near the head passes 1 % (1.1 % measured), at 2 it stays under (0.85 %).
pub const MAX_STRIDE: u32 = 2;

/// The sample spacings (camera pixels between the samples the cloud is drawn from) a
/// window may draw at, finest first. At spacing `s` it renders the head camera at 1/s of
/// its resolution each way ([`cloud_intrinsics`]) and draws all of it: 640x480, 320x240
/// and 256x192 for the Carmine. The hole fraction near the head stays under 1 % at each
/// (0.60 % at 2 and 0.64 % at 2.5 measured; 240x180, spacing 2.67, gave 0.86 % and
/// 213x160, spacing 3, 1.12 %), while the mesh has 1, 1/4 and 4/25 of the triangles.
pub const CLOUD_SPACINGS: [f32; 3] = [1.0, 2.0, 2.5];

/// The head camera `full` rendered at sample spacing `spacing` (one of
/// [`CLOUD_SPACINGS`]): 1/spacing of its resolution each way, rounded.
pub fn cloud_intrinsics(
    full: &vril_sim::CameraIntrinsics,
    spacing: f32,
) -> vril_sim::CameraIntrinsics {
    let side = |n: u32| ((n as f32 / spacing).round() as u32).max(1);
    full.scaled(side(full.width), side(full.height))
}

/// Chooses the cloud's sample spacing from measured frame times, among
/// [`CLOUD_SPACINGS`]: coarser when frames take longer than the budget; finer again when
/// the finer spacing has not been measured over budget lately (a measurement expires
/// after [`CloudSpacing::MEMORY`] decisions, so a transient slow spell does not pin the
/// view coarse for ever).
#[derive(Clone, Debug, PartialEq)]
pub struct CloudSpacing {
    /// The frame time wanted (s).
    pub budget_s: f64,
    /// Index of the spacing now in [`CLOUD_SPACINGS`].
    level: usize,
    recent: Vec<f64>,
    /// Per spacing: the last median measured there and the decision it was made at.
    measured: [Option<(f64, u64)>; CLOUD_SPACINGS.len()],
    decisions: u64,
}

impl CloudSpacing {
    /// Frames per decision (their median decides).
    pub const WINDOW: usize = 8;
    /// Decisions a measurement is remembered for.
    pub const MEMORY: u64 = 30;

    /// Starts at the finest spacing (1) with a budget of `budget_s` a frame.
    pub fn new(budget_s: f64) -> Self {
        Self {
            budget_s,
            level: 0,
            recent: Vec::new(),
            measured: [None; CLOUD_SPACINGS.len()],
            decisions: 0,
        }
    }

    /// The spacing now (camera pixels).
    pub fn spacing(&self) -> f32 {
        CLOUD_SPACINGS[self.level]
    }

    /// Counts one frame that took `frame_s`; returns the spacing for the next frame.
    pub fn observe(&mut self, frame_s: f64) -> f32 {
        self.recent.push(frame_s);
        if self.recent.len() < Self::WINDOW {
            return self.spacing();
        }
        self.recent.sort_by(f64::total_cmp);
        let median = self.recent[self.recent.len() / 2];
        self.recent.clear();
        self.decisions += 1;
        self.measured[self.level] = Some((median, self.decisions));
        if median > self.budget_s {
            self.level = (self.level + 1).min(CLOUD_SPACINGS.len() - 1);
        } else if self.level > 0 {
            let finer = self.measured[self.level - 1];
            let over = finer
                .is_some_and(|(m, at)| m > self.budget_s && self.decisions - at < Self::MEMORY);
            if !over {
                self.level -= 1;
            }
        }
        self.spacing()
    }
}

/// Whether a target of `format` stores the values it is given as sRGB-encoded colour (an
/// 8-bit UNORM window surface), so the shaders must encode: an sRGB format encodes in
/// hardware, and a float one holds linear colour.
pub fn encodes_in_shader(format: wgpu::TextureFormat) -> bool {
    matches!(
        format,
        wgpu::TextureFormat::Rgba8Unorm | wgpu::TextureFormat::Bgra8Unorm
    )
}

/// `linear` as a clear of a target of `format` must give it: sRGB-encoded where the
/// shaders encode ([`encodes_in_shader`]), else unchanged.
fn clear_colour(linear: wgpu::Color, format: wgpu::TextureFormat) -> wgpu::Color {
    if !encodes_in_shader(format) {
        return linear;
    }
    let encode = |c: f64| {
        let c = c.clamp(0.0, 1.0);
        if c <= 0.003_130_8 {
            c * 12.92
        } else {
            1.055 * c.powf(1.0 / 2.4) - 0.055
        }
    };
    wgpu::Color {
        r: encode(linear.r),
        g: encode(linear.g),
        b: encode(linear.b),
        a: linear.a,
    }
}

fn depth_state(write: bool, compare: wgpu::CompareFunction) -> Option<wgpu::DepthStencilState> {
    Some(wgpu::DepthStencilState {
        format: DEPTH_FORMAT,
        depth_write_enabled: Some(write),
        depth_compare: Some(compare),
        stencil: Default::default(),
        bias: Default::default(),
    })
}

impl OperatorView {
    /// How many times this view has classified a mesh: once per camera frame and stride
    /// drawn, however many frames draw it.
    pub fn classifications(&self) -> u64 {
        self.classifications
    }

    /// Forgets the mesh classified from the source's last camera frame: the next
    /// [`OperatorView::render`] classifies it again, as it does for a new camera frame
    /// (for benchmarks that time what a new frame costs while drawing one frame over).
    pub fn forget_mesh(&mut self) {
        if let Some(b) = self.cloud_binding.as_mut() {
            b.classified = None;
        }
    }

    /// The triangles the last classified mesh draws (degenerate ones, for cut or merged
    /// quads, not counted): 0 before the first render. Reads the index buffer back: for
    /// tests and benchmarks, not for a frame loop.
    pub fn mesh_triangles(&self) -> Result<u64, RenderError> {
        Ok(self
            .classified_mesh()?
            .mesh_indices
            .chunks_exact(3)
            .filter(|t| t[0] != t[1] || t[1] != t[2])
            .count() as u64)
    }

    /// The buffers of the last classified mesh, read back (empty before the first
    /// render): for tests and benchmarks, not for a frame loop.
    pub fn classified_mesh(&self) -> Result<ClassifiedMesh, RenderError> {
        let Some(cloud) = &self.cloud_binding else {
            return Ok(ClassifiedMesh::default());
        };
        let (w, h) = cloud.grid;
        let read = |buffer: &wgpu::Buffer, words: u32| {
            let size = u64::from(words) * 4;
            if size == 0 {
                return Ok(Vec::new());
            }
            let readback = self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cloud mesh readback"),
                size,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let mut encoder =
                self.gpu
                    .device
                    .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                        label: Some("cloud mesh readback"),
                    });
            encoder.copy_buffer_to_buffer(buffer, 0, &readback, 0, size);
            self.gpu.queue.submit([encoder.finish()]);
            self.gpu.read_buffer(&readback, |bytes| {
                bytemuck::cast_slice::<u8, u32>(bytes).to_vec()
            })
        };
        Ok(ClassifiedMesh {
            mesh_indices: read(
                &cloud.mesh_indices,
                w.saturating_sub(1) * h.saturating_sub(1) * 6,
            )?,
            skirt_indices: read(&cloud.skirt_indices, w * h * 6)?,
            vertices: read(&cloud.mesh_vertices, w * h * 4)?,
        })
    }

    /// Shaders, layouts and buffers on `gpu`.
    pub fn new(gpu: &Gpu) -> Self {
        let device = &gpu.device;
        let module = |label: &str, src: &str| {
            device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            })
        };
        let cloud_shader = module("cloud.wgsl", CLOUD_WGSL);
        let scene_shader = module("scene.wgsl", SCENE_WGSL);
        let text_shader = module("text.wgsl", TEXT_WGSL);
        let panel_shader = module("panel.wgsl", PANEL_WGSL);
        let view_layout = view_bind_group_layout(gpu);
        let tex_entry = |binding: u32, filterable: bool| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::VERTEX_FRAGMENT | wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable },
                view_dimension: wgpu::TextureViewDimension::D2,
                multisampled: false,
            },
            count: None,
        };
        let cloud_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cloud"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                tex_entry(1, true),
                tex_entry(2, false),
            ],
        });
        let text_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("font atlas"),
            entries: &[tex_entry(0, true)],
        });
        let pl = |label: &str, groups: &[Option<&wgpu::BindGroupLayout>]| {
            device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some(label),
                bind_group_layouts: groups,
                immediate_size: 0,
            })
        };
        let storage = |binding: u32| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: false },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let indices_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("cloud indices"),
            entries: &[storage(0), storage(1), storage(2)],
        });
        let cloud_pipeline_layout = pl("cloud", &[Some(&view_layout), Some(&cloud_layout)]);
        let classify_layout = pl(
            "cloud classify",
            &[None, Some(&cloud_layout), Some(&indices_layout)],
        );
        let classify = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("cloud classify"),
            layout: Some(&classify_layout),
            module: &cloud_shader,
            entry_point: Some("cs_classify"),
            compilation_options: Default::default(),
            cache: None,
        });
        let overlay_pipeline_layout = pl("overlay", &[Some(&view_layout)]);
        let text_pipeline_layout = pl("text", &[Some(&view_layout), Some(&text_layout)]);
        let panel_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("panel texture"),
            entries: &[
                tex_entry(0, true),
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let panel_pipeline_layout = pl("panel", &[Some(&view_layout), Some(&panel_layout)]);
        let panel_sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("panel"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let (view_buffer, view_group) = view_uniforms(gpu, &view_layout, MAX_EYES as u64);
        let cloud_buffer = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("cloud uniform"),
            size: std::mem::size_of::<CloudUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let (aw, ah) = font::atlas_size();
        let atlas = texture(
            gpu,
            "font atlas",
            aw,
            ah,
            wgpu::TextureFormat::R8Unorm,
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
        );
        gpu.queue.write_texture(
            atlas.as_image_copy(),
            &font::atlas(),
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(aw),
                rows_per_image: Some(ah),
            },
            atlas.size(),
        );
        let atlas_view = atlas.create_view(&Default::default());
        let text_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("font atlas"),
            layout: &text_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(&atlas_view),
            }],
        });
        Self {
            gpu: gpu.clone(),
            cloud_shader,
            scene_shader,
            text_shader,
            panel_shader,
            cloud_layout,
            indices_layout,
            classify,
            classifications: 0,
            cloud_pipeline_layout,
            overlay_pipeline_layout,
            text_pipeline_layout,
            panel_layout,
            panel_pipeline_layout,
            panel_sampler,
            panel_groups: Vec::new(),
            panel_quads: Vec::new(),
            panel_buffer: GrowBuffer::new(gpu, "panel quads", wgpu::BufferUsages::VERTEX),
            pipelines: HashMap::new(),
            zbuffers: HashMap::new(),
            view_buffer,
            view_group,
            cloud_buffer,
            cloud_binding: None,
            text_group,
            meshes: GpuMeshes::new(gpu),
            batch: InstanceBatch::default(),
            overlay_instances: GrowBuffer::new(
                gpu,
                "overlay instances",
                wgpu::BufferUsages::VERTEX,
            ),
            quads: Vec::new(),
            quad_buffer: GrowBuffer::new(gpu, "hud quads", wgpu::BufferUsages::VERTEX),
            background: wgpu::Color {
                r: 0.05,
                g: 0.05,
                b: 0.07,
                a: 0.0,
            },
            stride: 1,
            largest_flat_block: 8,
            mesh_on_cpu: gpu.info.device_type == wgpu::DeviceType::Cpu,
            cpu_frame: RgbdFrame::default(),
            cpu_mesh: CloudMesh::default(),
        }
    }

    fn pipelines(&mut self, format: wgpu::TextureFormat) -> &Pipelines {
        let device = &self.gpu.device;
        let cloud_shader = &self.cloud_shader;
        let scene_shader = &self.scene_shader;
        let text_shader = &self.text_shader;
        let panel_shader = &self.panel_shader;
        let panel_layout = &self.panel_pipeline_layout;
        let cloud_layout = &self.cloud_pipeline_layout;
        let overlay_layout = &self.overlay_pipeline_layout;
        let text_layout = &self.text_pipeline_layout;
        self.pipelines.entry(format).or_insert_with(|| {
            // A UNORM target stores what the shaders give it, so they encode to sRGB
            // themselves (see `target_colour` in view.wgsl).
            let encode = if encodes_in_shader(format) { 1.0 } else { 0.0 };
            let constants = [("ENCODE_SRGB", encode)];
            let options = || wgpu::PipelineCompilationOptions {
                constants: &constants,
                ..Default::default()
            };
            let blend = Some(wgpu::ColorTargetState {
                format,
                blend: Some(wgpu::BlendState::ALPHA_BLENDING),
                write_mask: wgpu::ColorWrites::ALL,
            });
            let cloud = |label: &str, entry: &str, topology, buffers| {
                device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                    label: Some(label),
                    layout: Some(cloud_layout),
                    vertex: wgpu::VertexState {
                        module: cloud_shader,
                        entry_point: Some(entry),
                        compilation_options: options(),
                        buffers,
                    },
                    primitive: wgpu::PrimitiveState {
                        topology,
                        ..Default::default()
                    },
                    depth_stencil: depth_state(true, wgpu::CompareFunction::Greater),
                    multisample: Default::default(),
                    fragment: Some(wgpu::FragmentState {
                        module: cloud_shader,
                        entry_point: Some("fs_cloud"),
                        compilation_options: options(),
                        targets: &[Some(format.into())],
                    }),
                    multiview_mask: None,
                    cache: None,
                })
            };
            let buffers = vertex_layouts();
            let overlay = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("overlay"),
                layout: Some(overlay_layout),
                vertex: wgpu::VertexState {
                    module: scene_shader,
                    entry_point: Some("vs_main"),
                    compilation_options: options(),
                    buffers: &buffers,
                },
                primitive: Default::default(),
                // Overlays lie on the cloud's surfaces (a marker's bottom face on the
                // table): biased towards the viewer (reversed Z: larger is nearer) so a
                // face on a surface always passes instead of fighting it pixel by pixel.
                depth_stencil: depth_state(false, wgpu::CompareFunction::GreaterEqual).map(
                    |mut d| {
                        d.bias = wgpu::DepthBiasState {
                            constant: 64,
                            slope_scale: 2.0,
                            clamp: 0.0,
                        };
                        d
                    },
                ),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: scene_shader,
                    entry_point: Some("fs_overlay"),
                    compilation_options: options(),
                    targets: std::slice::from_ref(&blend),
                }),
                multiview_mask: None,
                cache: None,
            });
            const QUAD: [wgpu::VertexAttribute; 3] =
                wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4, 2 => Sint32];
            let text = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("hud"),
                layout: Some(text_layout),
                vertex: wgpu::VertexState {
                    module: text_shader,
                    entry_point: Some("vs_text"),
                    compilation_options: options(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<TextQuad>() as u64,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &QUAD,
                    })],
                },
                primitive: Default::default(),
                depth_stencil: depth_state(false, wgpu::CompareFunction::Always),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: text_shader,
                    entry_point: Some("fs_text"),
                    compilation_options: options(),
                    targets: &[blend],
                }),
                multiview_mask: None,
                cache: None,
            });
            const PANEL: [wgpu::VertexAttribute; 3] =
                wgpu::vertex_attr_array![0 => Float32x4, 1 => Float32x4, 2 => Float32x4];
            let panel = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("panel"),
                layout: Some(panel_layout),
                vertex: wgpu::VertexState {
                    module: panel_shader,
                    entry_point: Some("vs_panel"),
                    compilation_options: options(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<PanelQuad>() as u64,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &PANEL,
                    })],
                },
                primitive: Default::default(),
                // Hidden by what stands in front of it, and hides what is behind it.
                depth_stencil: depth_state(true, wgpu::CompareFunction::GreaterEqual),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: panel_shader,
                    entry_point: Some("fs_panel"),
                    compilation_options: options(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend: Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            });
            Pipelines {
                panel,
                mesh: cloud(
                    "cloud mesh",
                    "vs_mesh",
                    wgpu::PrimitiveTopology::TriangleList,
                    &[Some(wgpu::VertexBufferLayout {
                        array_stride: MESH_VERTEX_BYTES,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &MESH_VERTEX,
                    })],
                ),
                skirt: cloud(
                    "cloud skirt",
                    "vs_skirt",
                    wgpu::PrimitiveTopology::TriangleList,
                    &[],
                ),
                points: cloud(
                    "cloud points",
                    "vs_points",
                    wgpu::PrimitiveTopology::PointList,
                    &[],
                ),
                overlay,
                text,
            }
        })
    }

    fn bind_source(&mut self, source: &RgbdTarget) {
        let fresh = match &self.cloud_binding {
            Some(b) => b.colour != source.colour || b.depth != source.depth_m,
            None => true,
        };
        if fresh {
            let (w, h) = source.size();
            let index_buffer = |label: &str, count: u32| {
                self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                    label: Some(label),
                    size: u64::from(count) * 6 * 4,
                    usage: wgpu::BufferUsages::STORAGE
                        | wgpu::BufferUsages::INDEX
                        | wgpu::BufferUsages::COPY_SRC
                        | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                })
            };
            let mesh_indices = index_buffer("cloud mesh indices", (w - 1) * (h - 1));
            let skirt_indices = index_buffer("cloud skirt indices", w * h);
            let mesh_vertices = self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("cloud mesh vertices"),
                size: u64::from(w * h) * MESH_VERTEX_BYTES,
                usage: wgpu::BufferUsages::STORAGE
                    | wgpu::BufferUsages::VERTEX
                    | wgpu::BufferUsages::COPY_SRC
                    | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            let indices_group = self
                .gpu
                .device
                .create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("cloud indices"),
                    layout: &self.indices_layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: mesh_indices.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: skirt_indices.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 2,
                            resource: mesh_vertices.as_entire_binding(),
                        },
                    ],
                });
            let group = self
                .gpu
                .device
                .create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("cloud source"),
                    layout: &self.cloud_layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: self.cloud_buffer.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: wgpu::BindingResource::TextureView(
                                &source.colour_srgb_bytes_view,
                            ),
                        },
                        wgpu::BindGroupEntry {
                            binding: 2,
                            resource: wgpu::BindingResource::TextureView(&source.depth_m_view),
                        },
                    ],
                });
            self.cloud_binding = Some(CloudBinding {
                colour: source.colour.clone(),
                depth: source.depth_m.clone(),
                group,
                mesh_indices,
                skirt_indices,
                mesh_vertices,
                indices_group,
                classified: None,
                grid: (0, 0),
            });
        }
        let k = source.intrinsics;
        let m = source.world_from_camera.to_homogeneous().cast::<f32>();
        let c = |j: usize| [m[(0, j)], m[(1, j)], m[(2, j)], m[(3, j)]];
        let uniform = CloudUniform {
            world_from_camera: [c(0), c(1), c(2), c(3)],
            intrinsics: [k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32],
            size: [
                k.width as f32,
                k.height as f32,
                DEPTH_CUT_FRACTION,
                self.stride as f32,
            ],
            merge: [self.largest_flat_block as f32, 0.0, 0.0, 0.0],
        };
        self.gpu
            .queue
            .write_buffer(&self.cloud_buffer, 0, bytemuck::bytes_of(&uniform));
    }

    /// The mesh of `source`'s frame built on the CPU and uploaded into the buffers
    /// `cs_classify` would write.
    fn classify_on_cpu(&mut self, source: &RgbdTarget) -> Result<(), RenderError> {
        source.read_into(&mut self.cpu_frame)?;
        let world_from_camera = source.world_from_camera.to_homogeneous().cast::<f32>();
        classify(
            &self.cpu_frame,
            &source.intrinsics,
            &world_from_camera,
            self.stride,
            self.largest_flat_block,
            &mut self.cpu_mesh,
        );
        let Some(cloud) = &self.cloud_binding else {
            return Err(RenderError::Invalid("no cloud source bound".into()));
        };
        let queue = &self.gpu.queue;
        queue.write_buffer(
            &cloud.mesh_indices,
            0,
            bytemuck::cast_slice(&self.cpu_mesh.mesh_indices),
        );
        queue.write_buffer(
            &cloud.skirt_indices,
            0,
            bytemuck::cast_slice(&self.cpu_mesh.skirt_indices),
        );
        queue.write_buffer(
            &cloud.mesh_vertices,
            0,
            bytemuck::cast_slice(&self.cpu_mesh.vertices),
        );
        Ok(())
    }

    fn layout_overlays(&mut self, overlays: &Overlays) {
        self.batch.clear();
        for m in &overlays.markers {
            push_shape(
                &mut self.batch,
                &ShapeKind::Box {
                    half_extents: m.half_extents,
                },
                &m.world_from_marker,
                m.colour,
            );
        }
        for g in &overlays.grippers {
            gripper_overlay(&mut self.batch, g);
        }
        for p in &overlays.points {
            push_shape(
                &mut self.batch,
                &ShapeKind::Sphere {
                    radius: p.radius_m as f32,
                },
                &Isometry3::from_parts(Translation3::from(p.world), UnitQuaternion::identity()),
                p.colour,
            );
        }
        for a in &overlays.arrows {
            arrow(&mut self.batch, a.from, a.to, a.colour);
        }
        self.batch
            .upload(&self.gpu, &mut self.overlay_instances, &[]);
        self.panel_quads.clear();
        self.panel_quads
            .extend(overlays.panels.iter().map(OverlayPanel::quad));
        self.panel_buffer
            .write(&self.gpu, bytemuck::cast_slice(&self.panel_quads));
        self.quads.clear();
        if let Some(hud) = &overlays.hud {
            let cell_w = (font::GLYPH_W + 1) as f32 * HUD_FONT_PX;
            let cell_h = (font::GLYPH_H + 3) as f32 * HUD_FONT_PX;
            let longest = hud
                .lines
                .iter()
                .map(|(s, _)| s.chars().count())
                .max()
                .unwrap_or(0);
            if longest > 0 {
                let pad = 2.0 * HUD_FONT_PX;
                self.quads.push(TextQuad {
                    rect: [
                        HUD_MARGIN - pad,
                        HUD_MARGIN - pad,
                        longest as f32 * cell_w + 2.0 * pad,
                        hud.lines.len() as f32 * cell_h + pad,
                    ],
                    colour: [0.0, 0.0, 0.0, 0.6],
                    glyph: -1,
                });
            }
            for (row, (line, colour)) in hud.lines.iter().enumerate() {
                for (col, ch) in line.chars().enumerate() {
                    if ch == ' ' {
                        continue;
                    }
                    self.quads.push(TextQuad {
                        rect: [
                            HUD_MARGIN + col as f32 * cell_w,
                            HUD_MARGIN + row as f32 * cell_h,
                            font::GLYPH_W as f32 * HUD_FONT_PX,
                            font::GLYPH_H as f32 * HUD_FONT_PX,
                        ],
                        colour: *colour,
                        glyph: font::glyph_index(ch) as i32,
                    });
                }
            }
        }
        self.quad_buffer
            .write(&self.gpu, bytemuck::cast_slice(&self.quads));
    }

    /// Registers a texture (filterable, sampled in the fragment stage) that
    /// [`Overlays::panels`] can show; it is drawn from whatever the texture holds at
    /// each render.
    pub fn add_panel(&mut self, texture: &wgpu::TextureView) -> PanelId {
        let group = self
            .gpu
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("panel texture"),
                layout: &self.panel_layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(texture),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(&self.panel_sampler),
                    },
                ],
            });
        self.panel_groups.push(group);
        PanelId(self.panel_groups.len() - 1)
    }

    /// Draws the cloud of `source` (its last rendered RGB-D frame, still on the GPU) and
    /// `overlays` into every eye, in one submission. Returns when the work is submitted,
    /// not when it is done ([`Gpu::wait`] for that).
    pub fn render(
        &mut self,
        source: &RgbdTarget,
        overlays: &Overlays,
        style: CloudStyle,
        eyes: &[Eye<'_>],
    ) -> Result<(), RenderError> {
        if eyes.len() > MAX_EYES {
            return Err(RenderError::Invalid(format!(
                "{} eyes in one call, at most {MAX_EYES}",
                eyes.len()
            )));
        }
        let max = self.gpu.device.limits().max_texture_dimension_2d;
        for (i, eye) in eyes.iter().enumerate() {
            if eye.width == 0 || eye.height == 0 || eye.width > max || eye.height > max {
                return Err(RenderError::Invalid(format!(
                    "eye {i} is {}x{}, outside 1..={max}",
                    eye.width, eye.height
                )));
            }
            let uniform = ViewUniform::new(
                &eye.camera,
                (0.0, f64::MAX),
                (eye.width, eye.height),
                eye.height as f32 / 720.0,
            );
            self.gpu.queue.write_buffer(
                &self.view_buffer,
                i as u64 * UNIFORM_SLOT,
                bytemuck::bytes_of(&uniform),
            );
            self.pipelines(eye.format);
            let gpu = &self.gpu;
            self.zbuffers
                .entry((eye.width, eye.height))
                .or_insert_with(|| {
                    texture(
                        gpu,
                        "operator z",
                        eye.width,
                        eye.height,
                        DEPTH_FORMAT,
                        wgpu::TextureUsages::RENDER_ATTACHMENT,
                    )
                    .create_view(&Default::default())
                });
        }
        if !(1..=MAX_STRIDE).contains(&self.stride) {
            return Err(RenderError::Invalid(format!(
                "cloud stride {} outside 1..={MAX_STRIDE}",
                self.stride
            )));
        }
        if ![1, 2, 4, 8].contains(&self.largest_flat_block) {
            return Err(RenderError::Invalid(format!(
                "largest flat block {}: 1, 2, 4 or 8 quads a side",
                self.largest_flat_block
            )));
        }
        let (w, h) = source.size();
        let groups = w.max(h).div_ceil(8);
        if w < 2
            || h < 2
            || groups
                > self
                    .gpu
                    .device
                    .limits()
                    .max_compute_workgroups_per_dimension
        {
            return Err(RenderError::Invalid(format!(
                "a {w}x{h} camera frame is outside what the cloud draws (at least 2x2)"
            )));
        }
        if let Some(p) = overlays
            .panels
            .iter()
            .find(|p| p.panel.0 >= self.panel_groups.len())
        {
            return Err(RenderError::Invalid(format!(
                "panel {} was not added to this view ({} were)",
                p.panel.0,
                self.panel_groups.len()
            )));
        }
        self.bind_source(source);
        self.layout_overlays(overlays);
        let (gw, gh) = (w.div_ceil(self.stride), h.div_ceil(self.stride));
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("operator view"),
            });
        // Marked classified only once submitted (an error below drops the encoder).
        let classified = Some((source.generation, self.stride, self.largest_flat_block));
        let classify = style == CloudStyle::Surface
            && self
                .cloud_binding
                .as_ref()
                .is_some_and(|c| c.classified != classified);
        if classify && self.mesh_on_cpu {
            self.classify_on_cpu(source)?;
        }
        let Some(cloud) = &self.cloud_binding else {
            return Err(RenderError::Invalid("no cloud source bound".into()));
        };
        if classify && !self.mesh_on_cpu {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("cloud classify"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.classify);
            pass.set_bind_group(1, &cloud.group, &[]);
            pass.set_bind_group(2, &cloud.indices_group, &[]);
            pass.dispatch_workgroups(gw.div_ceil(8), gh.div_ceil(8), 1);
        }
        for (i, eye) in eyes.iter().enumerate() {
            let (Some(p), Some(z)) = (
                self.pipelines.get(&eye.format),
                self.zbuffers.get(&(eye.width, eye.height)),
            ) else {
                return Err(RenderError::Invalid("eye resources missing".into()));
            };
            let offset = [(i as u64 * UNIFORM_SLOT) as u32];
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("operator eye"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: eye.target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(clear_colour(self.background, eye.format)),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: z,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(0.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            if let Some([x, y, w, h]) = eye.scissor {
                let x = x.min(eye.width - 1);
                let y = y.min(eye.height - 1);
                pass.set_scissor_rect(x, y, w.clamp(1, eye.width - x), h.clamp(1, eye.height - y));
            }
            pass.set_bind_group(0, &self.view_group, &offset);
            pass.set_bind_group(1, &cloud.group, &[]);
            match style {
                CloudStyle::Surface => {
                    pass.set_pipeline(&p.mesh);
                    pass.set_vertex_buffer(0, cloud.mesh_vertices.slice(..));
                    pass.set_index_buffer(cloud.mesh_indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..(gw - 1) * (gh - 1) * 6, 0, 0..1);
                    pass.set_pipeline(&p.skirt);
                    pass.set_index_buffer(cloud.skirt_indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..gw * gh * 6, 0, 0..1);
                }
                CloudStyle::Points => {
                    pass.set_pipeline(&p.points);
                    pass.draw(0..w * h, 0..1);
                }
            }
            // The panels after the cloud (which hides them where it is nearer) and
            // before the overlays (a pointer on a panel is drawn over it).
            if !overlays.panels.is_empty() {
                pass.set_pipeline(&p.panel);
                pass.set_vertex_buffer(0, self.panel_buffer.buffer.slice(..));
                for (k, panel) in overlays.panels.iter().enumerate() {
                    pass.set_bind_group(1, &self.panel_groups[panel.panel.0], &[]);
                    pass.draw(0..6, k as u32..k as u32 + 1);
                }
            }
            pass.set_pipeline(&p.overlay);
            self.batch
                .draw(&mut pass, &self.meshes, &self.overlay_instances.buffer);
            if !self.quads.is_empty() {
                pass.set_pipeline(&p.text);
                pass.set_bind_group(1, &self.text_group, &[]);
                pass.set_vertex_buffer(0, self.quad_buffer.buffer.slice(..));
                pass.draw(0..6, 0..self.quads.len() as u32);
            }
        }
        self.gpu.queue.submit([encoder.finish()]);
        if classify && let Some(cloud) = self.cloud_binding.as_mut() {
            cloud.classified = classified;
            self.classifications += 1;
            cloud.grid = (gw, gh);
        }
        Ok(())
    }
}

/// An offscreen colour target (RGBA8, sRGB unless made [`OffscreenTarget::with_format`])
/// that can be read back: the operator view in tests and benchmarks, or a texture a
/// desktop app shows.
pub struct OffscreenTarget {
    gpu: Gpu,
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    format: wgpu::TextureFormat,
    readback: wgpu::Buffer,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl OffscreenTarget {
    /// A `width` x `height` target (sRGB RGBA8, [`COLOUR_FORMAT`]).
    pub fn new(gpu: &Gpu, width: u32, height: u32) -> Result<Self, RenderError> {
        Self::with_format(gpu, width, height, COLOUR_FORMAT)
    }

    /// A `width` x `height` target of `format`: `Rgba8UnormSrgb` or `Rgba8Unorm` (what a
    /// window's surface may be; the view draws the same colours into either).
    pub fn with_format(
        gpu: &Gpu,
        width: u32,
        height: u32,
        format: wgpu::TextureFormat,
    ) -> Result<Self, RenderError> {
        use wgpu::TextureFormat as F;
        if !matches!(format, F::Rgba8UnormSrgb | F::Rgba8Unorm) {
            return Err(RenderError::Invalid(format!(
                "an offscreen target of {format:?}: only Rgba8UnormSrgb and Rgba8Unorm"
            )));
        }
        let max = gpu.device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::Invalid(format!(
                "offscreen target {width}x{height} outside 1..={max}"
            )));
        }
        use wgpu::TextureUsages as U;
        let texture = texture(
            gpu,
            "offscreen",
            width,
            height,
            format,
            U::RENDER_ATTACHMENT | U::COPY_SRC | U::TEXTURE_BINDING,
        );
        Ok(Self {
            gpu: gpu.clone(),
            format,
            view: texture.create_view(&Default::default()),
            readback: readback_buffer(gpu, "offscreen readback", width, height),
            texture,
            width,
            height,
        })
    }

    /// The eye that draws into this target from `camera`.
    pub fn eye(&self, camera: ViewCamera) -> Eye<'_> {
        Eye {
            camera,
            target: &self.view,
            format: self.format,
            width: self.width,
            height: self.height,
            scissor: None,
        }
    }

    /// The texture (to show in a desktop window).
    pub fn texture(&self) -> &wgpu::Texture {
        &self.texture
    }

    /// A view of the texture (to sample it, e.g. as an egui image).
    pub fn view(&self) -> &wgpu::TextureView {
        &self.view
    }

    /// Reads the image back: RGBA8 (sRGB-encoded values, whichever the format),
    /// row-major from the top-left.
    pub fn read_rgba(&self) -> Result<Vec<u8>, RenderError> {
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("offscreen readback"),
            });
        copy_to_buffer(
            &mut encoder,
            &self.texture,
            &self.readback,
            self.width,
            self.height,
        );
        self.gpu.queue.submit([encoder.finish()]);
        let row = padded_row_bytes(self.width, 4) as usize;
        let unpadded = self.width as usize * 4;
        self.gpu.read_buffer(&self.readback, |bytes| {
            let mut out = Vec::with_capacity(unpadded * self.height as usize);
            for y in 0..self.height as usize {
                out.extend_from_slice(&bytes[y * row..y * row + unpadded]);
            }
            out
        })
    }
}

/// Reads back any 8-bit RGBA colour texture made with `COPY_SRC` (a headset's swapchain
/// image), row-major from the top-left, and leaves it in `then` (the state its owner
/// expects next: `COLOR_TARGET` for an OpenXR swapchain image before its release).
pub fn read_colour_texture(
    gpu: &Gpu,
    texture: &wgpu::Texture,
    then: wgpu::TextureUses,
) -> Result<Vec<u8>, RenderError> {
    let (width, height) = (texture.width(), texture.height());
    if texture.format().block_copy_size(None) != Some(4) {
        return Err(RenderError::Invalid(format!(
            "reading back a {:?} texture: only 4-byte colour formats",
            texture.format()
        )));
    }
    let buffer = readback_buffer(gpu, "colour texture readback", width, height);
    let mut encoder = gpu
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("colour texture readback"),
        });
    copy_to_buffer(&mut encoder, texture, &buffer, width, height);
    encoder.transition_resources(
        std::iter::empty(),
        std::iter::once(wgpu::TextureTransition {
            texture,
            selector: None,
            state: then,
        }),
    );
    gpu.queue.submit([encoder.finish()]);
    let row = padded_row_bytes(width, 4) as usize;
    let unpadded = width as usize * 4;
    gpu.read_buffer(&buffer, |bytes| {
        let mut out = Vec::with_capacity(unpadded * height as usize);
        for y in 0..height as usize {
            out.extend_from_slice(&bytes[y * row..y * row + unpadded]);
        }
        out
    })
}
