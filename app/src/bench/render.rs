//! `vril bench render`: head-camera renders with readback at both sizes, the operator
//! view at 1280x720 and a stereo pair at the Vive's 2 x 1080x1200, each drawing the
//! 640x480 cloud with overlays; and the hole fraction of the operator's surface (and of
//! naive points) from free viewpoints near and far from the head camera.

use std::time::Instant;

use nalgebra::{Isometry3, Translation3, Vector3};
use serde::Serialize;
use vril_render::quality::{HoleProbe, far_offsets, near_offsets, offset_view};
use vril_render::{
    CloudStyle, Frustum, Gpu, GpuConfig, Hud, OffscreenTarget, OperatorView, Overlays, RenderError,
    RgbdFrame, RgbdTarget, SceneRenderer, ViewCamera,
};
use vril_sim::scene::Marker;
use vril_sim::{World, WorldConfig};

use crate::machine::Machine;

/// Result of `vril bench render`. Times are medians in milliseconds, GPU work waited
/// for (camera frames include the readback to the CPU).
#[derive(Clone, Debug, Serialize)]
pub struct RenderBench {
    /// The adapter: name (backend, device type).
    pub adapter: String,
    /// Whether the adapter is a CPU rasteriser (lavapipe, llvmpipe): figures are then
    /// CPU figures, not GPU ones.
    pub cpu_adapter: bool,
    /// Upload + render + readback of the 160x120 policy frame.
    pub camera_160_ms: f64,
    /// Upload + render + readback of the 640x480 operator frame.
    pub camera_640_ms: f64,
    /// Operator view 1280x720 from the 640x480 cloud, with overlays and HUD, each frame
    /// classified again (as for a new camera frame).
    pub operator_720p_ms: f64,
    /// The same view with the cloud drawn from every second sample (stride 2: the grid
    /// of the desktop's spacing 2, where it renders the head camera at 320x240 and draws
    /// all of it; on a software rasteriser it goes on to 2.5, 256x192).
    pub operator_720p_stride2_ms: f64,
    /// The 1280x720 view again from the mesh already classified (what a headset's
    /// frames between two camera frames cost): the difference to `operator_720p_ms` is
    /// the classification.
    pub operator_720p_mesh_reused_ms: f64,
    /// Triangles the 640x480 mesh draws, its flat blocks merged (a fan each).
    pub mesh_triangles: u64,
    /// Triangles the same mesh draws with no block merged.
    pub mesh_triangles_unmerged: u64,
    /// Both eyes at 1080x1200, one submission, each frame classified again.
    pub stereo_ms: f64,
    /// Worst hole fraction of the surface within 0.3 m and 20 degrees of the head.
    pub hole_fraction: f64,
    /// Mean hole fraction of naive one-pixel points at the same viewpoints.
    pub hole_fraction_points: f64,
    /// Worst hole fraction of the surface at 0.6 m and 40 degrees.
    pub hole_fraction_far: f64,
    /// Mean hole fraction of naive points there.
    pub hole_fraction_points_far: f64,
    /// Worst hole fraction of the stride-2 surface within 0.3 m and 20 degrees.
    pub hole_fraction_stride2: f64,
    /// Mean PSNR (dB) of the stride-2 surface, near viewpoints.
    pub psnr_db_stride2: f64,
    /// Mean PSNR (dB) of the surface's colour against the truth, near viewpoints.
    pub psnr_db: f64,
    /// Mean PSNR (dB) of naive points, near viewpoints.
    pub psnr_db_points: f64,
    /// Frames timed per figure.
    pub frames: usize,
    /// The host.
    pub machine: Machine,
}

fn median_ms(mut samples: Vec<f64>) -> f64 {
    samples.sort_by(f64::total_cmp);
    samples.get(samples.len() / 2).copied().unwrap_or(f64::NAN)
}

fn time_ms(
    frames: usize,
    mut f: impl FnMut() -> Result<(), RenderError>,
) -> Result<f64, RenderError> {
    f()?; // warm-up: pipelines, buffers
    let mut samples = Vec::with_capacity(frames);
    for _ in 0..frames {
        let start = Instant::now();
        f()?;
        samples.push(start.elapsed().as_secs_f64() * 1e3);
    }
    Ok(median_ms(samples))
}

/// The robot at its table with a cube and a placement marker.
fn bench_scene() -> Result<vril_sim::Scene, vril_sim::SimError> {
    let mut world = World::new(WorldConfig {
        seed: 1,
        ..WorldConfig::default()
    })?;
    let top = world.table_height();
    world.add_box(
        "cube",
        Vector3::repeat(0.025),
        &Isometry3::translation(0.65, 0.05, top + 0.025),
        0.1,
        0.8,
        [0.85, 0.15, 0.1, 1.0],
    );
    world.add_box(
        "block",
        Vector3::new(0.04, 0.08, 0.05),
        &Isometry3::translation(0.75, -0.2, top + 0.05),
        0.3,
        0.8,
        [0.15, 0.35, 0.85, 1.0],
    );
    let mut scene = world.scene();
    scene.markers.push(Marker {
        name: "cube goal".into(),
        world_from_marker: Isometry3::translation(0.6, 0.25, top + 0.01),
        half_extents: [0.04, 0.04, 0.01],
        colour: [0.1, 1.0, 0.3, 0.45],
    });
    Ok(scene)
}

/// Errors of the render benchmark.
#[derive(Debug, thiserror::Error)]
pub enum BenchRenderError {
    /// The renderer failed (no adapter, readback).
    #[error(transparent)]
    Render(#[from] RenderError),
    /// The simulation scene could not be built.
    #[error(transparent)]
    Sim(#[from] vril_sim::SimError),
}

/// Runs the render benchmark with `frames` timed frames per figure.
pub fn render(frames: usize) -> Result<RenderBench, BenchRenderError> {
    let gpu = Gpu::new(&GpuConfig::default())?;
    let scene = bench_scene()?;
    let head = scene.head_camera;
    let mut renderer = SceneRenderer::new(&gpu);
    let mut small = RgbdTarget::new(&gpu, head.intrinsics.scaled(160, 120))?;
    let mut big = RgbdTarget::new(&gpu, head.intrinsics)?;
    let mut frame = RgbdFrame::default();

    let camera_160_ms = time_ms(frames, || {
        renderer.upload(&scene);
        renderer.render(&mut small, &head.world_from_camera);
        small.read_into(&mut frame)
    })?;
    let camera_640_ms = time_ms(frames, || {
        renderer.upload(&scene);
        renderer.render(&mut big, &head.world_from_camera);
        big.read_into(&mut frame)
    })?;
    let head_frame = frame.clone();

    let mut view = OperatorView::new(&gpu);
    let overlays = Overlays::from_scene(&scene, Some(Hud::status("bench", true, 3, 12.3)));
    // A free camera behind and above the head, turned a little.
    let operator_pose = offset_view(
        &head.world_from_camera,
        Vector3::new(0.15, -0.1, -0.2),
        -10f64.to_radians(),
        0.0,
    );
    let desktop = OffscreenTarget::new(&gpu, 1280, 720)?;
    let desktop_camera = ViewCamera {
        world_from_view: operator_pose,
        frustum: Frustum::symmetric(60f64.to_radians(), 1280.0 / 720.0),
    };
    let draw_desktop = |view: &mut OperatorView| {
        view.render(
            &big,
            &overlays,
            CloudStyle::Surface,
            &[desktop.eye(desktop_camera)],
        )
    };
    let operator_ms = |view: &mut OperatorView, stride: u32| {
        view.stride = stride;
        let ms = time_ms(frames, || {
            view.forget_mesh();
            draw_desktop(view)?;
            gpu.wait()
        });
        view.stride = 1;
        ms
    };
    let operator_720p_ms = operator_ms(&mut view, 1)?;
    let mesh_triangles = view.mesh_triangles()?;
    let operator_720p_mesh_reused_ms = time_ms(frames, || {
        draw_desktop(&mut view)?;
        gpu.wait()
    })?;
    let mesh_triangles_unmerged = {
        let mut unmerged = OperatorView::new(&gpu);
        unmerged.largest_flat_block = 1;
        draw_desktop(&mut unmerged)?;
        unmerged.mesh_triangles()?
    };
    let operator_720p_stride2_ms = operator_ms(&mut view, 2)?;
    let left = OffscreenTarget::new(&gpu, 1080, 1200)?;
    let right = OffscreenTarget::new(&gpu, 1080, 1200)?;
    let eye = |side: f64| ViewCamera {
        world_from_view: operator_pose * Translation3::new(side * 0.032, 0.0, 0.0),
        frustum: Frustum::from_openxr_angles(
            if side < 0.0 { -0.96 } else { -0.80 },
            if side < 0.0 { 0.80 } else { 0.96 },
            0.91,
            -0.93,
        ),
    };
    let stereo_ms = time_ms(frames, || {
        view.forget_mesh();
        view.render(
            &big,
            &overlays,
            CloudStyle::Surface,
            &[left.eye(eye(-1.0)), right.eye(eye(1.0))],
        )?;
        gpu.wait()
    })?;

    let mut probe = HoleProbe::new(&gpu, 640, 480, &Frustum::from_intrinsics(&head.intrinsics))?;
    let mut measure = |view: &mut OperatorView,
                       offsets: &[(Vector3<f64>, f64, f64)]|
     -> Result<[f64; 4], RenderError> {
        let (mut worst, mut mean_pts, mut psnr, mut psnr_pts) = (0.0f64, 0.0, 0.0, 0.0);
        let n = offsets.len().max(1) as f64;
        for (t, yaw, pitch) in offsets {
            let pose = offset_view(&head.world_from_camera, *t, *yaw, *pitch);
            let s = probe.measure(
                &mut renderer,
                view,
                &big,
                &head_frame,
                &pose,
                CloudStyle::Surface,
            )?;
            let p = probe.measure(
                &mut renderer,
                view,
                &big,
                &head_frame,
                &pose,
                CloudStyle::Points,
            )?;
            worst = worst.max(s.hole_fraction);
            mean_pts += p.hole_fraction / n;
            psnr += s.psnr_db.min(99.0) / n;
            psnr_pts += p.psnr_db.min(99.0) / n;
        }
        Ok([worst, mean_pts, psnr, psnr_pts])
    };
    let near = measure(&mut view, &near_offsets())?;
    let far = measure(&mut view, &far_offsets())?;
    view.stride = 2;
    let near_stride2 = measure(&mut view, &near_offsets())?;
    view.stride = 1;
    let adapter = gpu.adapter_line();
    let mut machine = Machine::detect();
    machine.gpu = Some(adapter.clone());
    Ok(RenderBench {
        cpu_adapter: gpu.info.device_type == vril_render::wgpu::DeviceType::Cpu,
        adapter,
        camera_160_ms,
        camera_640_ms,
        operator_720p_ms,
        operator_720p_stride2_ms,
        operator_720p_mesh_reused_ms,
        mesh_triangles,
        mesh_triangles_unmerged,
        stereo_ms,
        hole_fraction_stride2: near_stride2[0],
        psnr_db_stride2: near_stride2[2],
        hole_fraction: near[0],
        hole_fraction_points: near[1],
        hole_fraction_far: far[0],
        hole_fraction_points_far: far[1],
        psnr_db: near[2],
        psnr_db_points: near[3],
        frames,
        machine,
    })
}

impl RenderBench {
    /// The human-readable report.
    pub fn report(&self) -> String {
        let mut s = format!("vril bench render — adapter {}\n", self.adapter);
        if self.cpu_adapter {
            s += "(a CPU rasteriser: these are CPU figures, not GPU ones)\n";
        }
        s += &format!("machine: {}\n", self.machine.line());
        s += &format!(
            "camera 160x120 render + readback   {:>8.2} ms\n",
            self.camera_160_ms
        );
        s += &format!(
            "camera 640x480 render + readback   {:>8.2} ms\n",
            self.camera_640_ms
        );
        s += &format!(
            "operator view 1280x720             {:>8.2} ms\n",
            self.operator_720p_ms
        );
        s += &format!(
            "  the same, mesh reused            {:>8.2} ms  ({} triangles, {} unmerged)\n",
            self.operator_720p_mesh_reused_ms, self.mesh_triangles, self.mesh_triangles_unmerged
        );
        s += &format!(
            "operator view 1280x720, stride 2   {:>8.2} ms  (holes {:.3} % worst near, PSNR {:.1} dB)\n",
            self.operator_720p_stride2_ms,
            self.hole_fraction_stride2 * 100.0,
            self.psnr_db_stride2
        );
        s += &format!(
            "stereo pair 2 x 1080x1200          {:>8.2} ms  (a headset needs 11.1 ms)\n",
            self.stereo_ms
        );
        s += &format!(
            "holes within 0.3 m / 20 deg: surface {:.3} % (worst), points {:.2} % (mean); PSNR {:.1} / {:.1} dB\n",
            self.hole_fraction * 100.0,
            self.hole_fraction_points * 100.0,
            self.psnr_db,
            self.psnr_db_points
        );
        s += &format!(
            "holes at 0.6 m / 40 deg:     surface {:.3} % (worst), points {:.2} % (mean)\n",
            self.hole_fraction_far * 100.0,
            self.hole_fraction_points_far * 100.0
        );
        s
    }
}
