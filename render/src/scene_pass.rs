//! Drawing a scene snapshot: shapes as instanced unit meshes and cloths as meshes, into
//! an RGB-D target (colour + metric depth) from any camera pose.

use bytemuck::{Pod, Zeroable};
use nalgebra::{Isometry3, Translation3, Vector3};
use vril_sim::Scene;
use vril_sim::scene::ShapeKind;
use wgpu::util::DeviceExt;

use crate::Gpu;
use crate::mesh::{Instance, MeshSet, UnitMesh, Vertex, cloth_mesh};
use crate::projection::ViewCamera;
use crate::target::{COLOUR_FORMAT, DEPTH_FORMAT, METRIC_DEPTH_FORMAT, RgbdTarget};

/// WGSL of the scene pass.
pub const SCENE_WGSL: &str = concat!(
    include_str!("../../shaders/view.wgsl"),
    include_str!("../../shaders/scene.wgsl")
);

/// Colour where the camera sees nothing (linear RGB).
pub const BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.30,
    g: 0.34,
    b: 0.40,
    a: 1.0,
};

/// The `View` uniform every shader shares (layout matches the WGSL struct).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub(crate) struct ViewUniform {
    clip_from_world: [[f32; 4]; 4],
    view_from_world: [[f32; 4]; 4],
    light_dir_world: [f32; 4],
    params: [f32; 4],
    screen: [f32; 4],
}

/// Uniform slots are this far apart (a multiple of every adapter's offset alignment).
pub(crate) const UNIFORM_SLOT: u64 = 256;

fn columns(m: &nalgebra::Matrix4<f32>) -> [[f32; 4]; 4] {
    let c = |j: usize| [m[(0, j)], m[(1, j)], m[(2, j)], m[(3, j)]];
    [c(0), c(1), c(2), c(3)]
}

impl ViewUniform {
    pub(crate) fn new(
        camera: &ViewCamera,
        depth_range_m: (f64, f64),
        size_px: (u32, u32),
        hud_scale: f32,
    ) -> Self {
        let view_from_world = camera
            .world_from_view
            .inverse()
            .to_homogeneous()
            .cast::<f32>();
        // Light from above, a little from the robot's side and front.
        let light = Vector3::new(-0.3f32, 0.25, 1.0).normalize();
        Self {
            clip_from_world: columns(&camera.clip_from_world()),
            view_from_world: columns(&view_from_world),
            light_dir_world: [light.x, light.y, light.z, 0.0],
            params: [
                depth_range_m.0 as f32,
                depth_range_m.1 as f32,
                hud_scale,
                0.0,
            ],
            screen: [size_px.0 as f32, size_px.1 as f32, 0.0, 0.0],
        }
    }
}

/// The unit meshes on the GPU.
pub(crate) struct GpuMeshes {
    pub vertices: wgpu::Buffer,
    pub indices: wgpu::Buffer,
    pub set: MeshSet,
}

impl GpuMeshes {
    pub fn new(gpu: &Gpu) -> Self {
        let set = MeshSet::new();
        Self {
            vertices: gpu
                .device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("unit mesh vertices"),
                    contents: bytemuck::cast_slice(&set.vertices),
                    usage: wgpu::BufferUsages::VERTEX,
                }),
            indices: gpu
                .device
                .create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("unit mesh indices"),
                    contents: bytemuck::cast_slice(&set.indices),
                    usage: wgpu::BufferUsages::INDEX,
                }),
            set,
        }
    }
}

/// A buffer that grows (never shrinks) to hold what is written into it, so steady
/// frames allocate nothing.
pub(crate) struct GrowBuffer {
    label: &'static str,
    usage: wgpu::BufferUsages,
    pub buffer: wgpu::Buffer,
}

impl GrowBuffer {
    pub fn new(gpu: &Gpu, label: &'static str, usage: wgpu::BufferUsages) -> Self {
        let usage = usage | wgpu::BufferUsages::COPY_DST;
        Self {
            label,
            usage,
            buffer: gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: 4096,
                usage,
                mapped_at_creation: false,
            }),
        }
    }

    pub fn write(&mut self, gpu: &Gpu, bytes: &[u8]) {
        let size = (bytes.len() as u64).next_multiple_of(4);
        if size > self.buffer.size() {
            self.buffer = gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(self.label),
                size: size.next_power_of_two(),
                usage: self.usage,
                mapped_at_creation: false,
            });
        }
        if !bytes.is_empty() {
            gpu.queue.write_buffer(&self.buffer, 0, bytes);
        }
    }
}

/// Instances grouped by unit mesh, for one draw call per mesh.
#[derive(Default)]
pub(crate) struct InstanceBatch {
    per_mesh: [Vec<Instance>; 4],
    packed: Vec<Instance>,
    /// Instance ranges in the packed buffer, in [`UnitMesh::ALL`] order.
    pub ranges: [std::ops::Range<u32>; 4],
}

impl InstanceBatch {
    pub fn clear(&mut self) {
        for v in &mut self.per_mesh {
            v.clear();
        }
    }

    pub fn push(&mut self, mesh: UnitMesh, instance: Instance) {
        self.per_mesh[mesh as usize].push(instance);
    }

    /// Packs the groups (appending `extra` after them) and uploads.
    pub fn upload(&mut self, gpu: &Gpu, buffer: &mut GrowBuffer, extra: &[Instance]) {
        self.packed.clear();
        for (slot, v) in self.per_mesh.iter().enumerate() {
            let start = self.packed.len() as u32;
            self.packed.extend_from_slice(v);
            self.ranges[slot] = start..self.packed.len() as u32;
        }
        self.packed.extend_from_slice(extra);
        buffer.write(gpu, bytemuck::cast_slice(&self.packed));
    }

    /// Index of the first `extra` instance.
    pub fn extra_start(&self) -> u32 {
        self.ranges[3].end
    }

    pub fn draw<'a>(
        &self,
        pass: &mut wgpu::RenderPass<'a>,
        meshes: &'a GpuMeshes,
        instances: &'a wgpu::Buffer,
    ) {
        pass.set_vertex_buffer(0, meshes.vertices.slice(..));
        pass.set_vertex_buffer(1, instances.slice(..));
        pass.set_index_buffer(meshes.indices.slice(..), wgpu::IndexFormat::Uint32);
        for (slot, range) in self.ranges.iter().enumerate() {
            if range.is_empty() {
                continue;
            }
            let m = meshes.set.ranges[slot];
            pass.draw_indexed(
                m.first_index..m.first_index + m.index_count,
                m.base_vertex,
                range.clone(),
            );
        }
    }
}

pub(crate) fn vertex_layouts() -> [Option<wgpu::VertexBufferLayout<'static>>; 2] {
    const VERTEX: [wgpu::VertexAttribute; 2] =
        wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
    const INSTANCE: [wgpu::VertexAttribute; 6] = wgpu::vertex_attr_array![
        2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4, 6 => Float32x4, 7 => Float32x4
    ];
    [
        Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &VERTEX,
        }),
        Some(wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Instance>() as u64,
            step_mode: wgpu::VertexStepMode::Instance,
            attributes: &INSTANCE,
        }),
    ]
}

pub(crate) fn view_bind_group_layout(gpu: &Gpu) -> wgpu::BindGroupLayout {
    gpu.device
        .create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("view"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: true,
                    min_binding_size: wgpu::BufferSize::new(
                        std::mem::size_of::<ViewUniform>() as u64
                    ),
                },
                count: None,
            }],
        })
}

pub(crate) fn view_uniforms(
    gpu: &Gpu,
    layout: &wgpu::BindGroupLayout,
    slots: u64,
) -> (wgpu::Buffer, wgpu::BindGroup) {
    let buffer = gpu.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("view uniforms"),
        size: UNIFORM_SLOT * slots,
        usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let group = gpu.device.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("view uniforms"),
        layout,
        entries: &[wgpu::BindGroupEntry {
            binding: 0,
            resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                buffer: &buffer,
                offset: 0,
                size: wgpu::BufferSize::new(std::mem::size_of::<ViewUniform>() as u64),
            }),
        }],
    });
    (buffer, group)
}

/// Appends the instances of one scene shape (a capsule is a cylinder and two spheres).
pub(crate) fn push_shape(
    batch: &mut InstanceBatch,
    kind: &ShapeKind,
    world_from_shape: &Isometry3<f64>,
    colour: [f32; 4],
) {
    match *kind {
        ShapeKind::Box { half_extents: h } => batch.push(
            UnitMesh::Box,
            Instance::new(
                world_from_shape,
                Vector3::new(f64::from(h[0]), f64::from(h[1]), f64::from(h[2])),
                colour,
            ),
        ),
        ShapeKind::Sphere { radius } => batch.push(
            UnitMesh::Sphere,
            Instance::new(world_from_shape, Vector3::repeat(f64::from(radius)), colour),
        ),
        ShapeKind::Cylinder {
            half_height,
            radius,
        } => batch.push(
            UnitMesh::Cylinder,
            Instance::new(
                world_from_shape,
                Vector3::new(f64::from(radius), f64::from(half_height), f64::from(radius)),
                colour,
            ),
        ),
        ShapeKind::Capsule {
            half_height,
            radius,
        } => {
            let (h, r) = (f64::from(half_height), f64::from(radius));
            batch.push(
                UnitMesh::Cylinder,
                Instance::new(world_from_shape, Vector3::new(r, h, r), colour),
            );
            for s in [-1.0, 1.0] {
                let cap = world_from_shape * Translation3::new(0.0, s * h, 0.0);
                batch.push(
                    UnitMesh::Sphere,
                    Instance::new(&cap, Vector3::repeat(r), colour),
                );
            }
        }
    }
}

/// Draws scene snapshots into RGB-D targets. Upload a scene once, render it from as
/// many poses as needed (head camera at two sizes, ground-truth free views).
pub struct SceneRenderer {
    gpu: Gpu,
    pipeline: wgpu::RenderPipeline,
    meshes: GpuMeshes,
    batch: InstanceBatch,
    instances: GrowBuffer,
    cloth_vertices: Vec<Vertex>,
    cloth_indices: Vec<u32>,
    /// (index range, colour) per cloth.
    cloth_draws: Vec<(std::ops::Range<u32>, [f32; 4])>,
    cloth_vertex_buffer: GrowBuffer,
    cloth_index_buffer: GrowBuffer,
    view_buffer: wgpu::Buffer,
    view_group: wgpu::BindGroup,
}

impl SceneRenderer {
    /// Pipelines and buffers on `gpu`.
    pub fn new(gpu: &Gpu) -> Self {
        let shader = gpu
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("scene.wgsl"),
                source: wgpu::ShaderSource::Wgsl(SCENE_WGSL.into()),
            });
        let view_layout = view_bind_group_layout(gpu);
        let layout = gpu
            .device
            .create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("scene"),
                bind_group_layouts: &[Some(&view_layout)],
                immediate_size: 0,
            });
        let buffers = vertex_layouts();
        let pipeline = gpu
            .device
            .create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("scene camera"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &buffers,
                },
                primitive: wgpu::PrimitiveState::default(),
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Greater),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some("fs_camera"),
                    compilation_options: Default::default(),
                    targets: &[Some(COLOUR_FORMAT.into()), Some(METRIC_DEPTH_FORMAT.into())],
                }),
                multiview_mask: None,
                cache: None,
            });
        let (view_buffer, view_group) = view_uniforms(gpu, &view_layout, 1);
        Self {
            gpu: gpu.clone(),
            pipeline,
            meshes: GpuMeshes::new(gpu),
            batch: InstanceBatch::default(),
            instances: GrowBuffer::new(gpu, "scene instances", wgpu::BufferUsages::VERTEX),
            cloth_vertices: Vec::new(),
            cloth_indices: Vec::new(),
            cloth_draws: Vec::new(),
            cloth_vertex_buffer: GrowBuffer::new(gpu, "cloth vertices", wgpu::BufferUsages::VERTEX),
            cloth_index_buffer: GrowBuffer::new(gpu, "cloth indices", wgpu::BufferUsages::INDEX),
            view_buffer,
            view_group,
        }
    }

    /// Uploads the shapes and cloths of `scene` (markers and grippers are overlays:
    /// the camera does not see them).
    pub fn upload(&mut self, scene: &Scene) {
        self.batch.clear();
        for s in &scene.shapes {
            push_shape(&mut self.batch, &s.kind, &s.world_from_shape, s.colour);
        }
        self.cloth_vertices.clear();
        self.cloth_indices.clear();
        self.cloth_draws.clear();
        let mut extra = Vec::with_capacity(scene.cloths.len());
        for c in &scene.cloths {
            let start = self.cloth_indices.len() as u32;
            cloth_mesh(c, &mut self.cloth_vertices, &mut self.cloth_indices);
            self.cloth_draws
                .push((start..self.cloth_indices.len() as u32, c.colour));
            extra.push(Instance::new(
                &Isometry3::identity(),
                Vector3::repeat(1.0),
                c.colour,
            ));
        }
        self.batch.upload(&self.gpu, &mut self.instances, &extra);
        self.cloth_vertex_buffer
            .write(&self.gpu, bytemuck::cast_slice(&self.cloth_vertices));
        self.cloth_index_buffer
            .write(&self.gpu, bytemuck::cast_slice(&self.cloth_indices));
    }

    /// Renders the uploaded scene into `target` from `world_from_camera` (optical
    /// frame), with the target's intrinsics, and submits. Depth outside the
    /// intrinsics' range reads 0 (no return).
    pub fn render(&mut self, target: &mut RgbdTarget, world_from_camera: &Isometry3<f64>) {
        target.world_from_camera = *world_from_camera;
        target.generation += 1;
        let k = target.intrinsics;
        let camera = ViewCamera::from_intrinsics(*world_from_camera, &k);
        let uniform = ViewUniform::new(
            &camera,
            (k.min_depth_m, k.max_depth_m),
            (k.width, k.height),
            1.0,
        );
        self.gpu
            .queue
            .write_buffer(&self.view_buffer, 0, bytemuck::bytes_of(&uniform));
        let mut encoder = self
            .gpu
            .device
            .create_command_encoder(&wgpu::CommandEncoderDescriptor {
                label: Some("scene"),
            });
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &[
                    Some(wgpu::RenderPassColorAttachment {
                        view: &target.colour_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(BACKGROUND),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
                    Some(wgpu::RenderPassColorAttachment {
                        view: &target.depth_m_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: wgpu::Operations {
                            load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                            store: wgpu::StoreOp::Store,
                        },
                    }),
                ],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &target.zbuffer_view,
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
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.view_group, &[0]);
            self.batch
                .draw(&mut pass, &self.meshes, &self.instances.buffer);
            if !self.cloth_draws.is_empty() {
                pass.set_vertex_buffer(0, self.cloth_vertex_buffer.buffer.slice(..));
                pass.set_index_buffer(
                    self.cloth_index_buffer.buffer.slice(..),
                    wgpu::IndexFormat::Uint32,
                );
                let first = self.batch.extra_start();
                for (i, (range, _)) in self.cloth_draws.iter().enumerate() {
                    let inst = first + i as u32;
                    pass.draw_indexed(range.clone(), 0, inst..inst + 1);
                }
            }
        }
        self.gpu.queue.submit([encoder.finish()]);
    }

    /// The head camera's frame of `scene` into `target` (upload + render).
    pub fn render_scene(&mut self, scene: &Scene, target: &mut RgbdTarget) {
        self.upload(scene);
        self.render(target, &scene.head_camera.world_from_camera);
    }
}
