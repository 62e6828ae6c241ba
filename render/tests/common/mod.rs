//! Shared by the render tests: the GPU they use, fixed scenes, and the one helper that
//! owns the snapshot tolerance.
#![allow(dead_code)] // each test file uses a part

use std::path::PathBuf;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use vril_render::projection::world_from_optical_look_at;
use vril_render::{Gpu, GpuConfig, RgbdTarget, SceneRenderer};
use vril_sim::scene::{ClothMesh, GripperOverlay, Marker, Part, SceneShape, ShapeKind};
use vril_sim::{Arm, CameraIntrinsics, HeadCamera, Scene};

/// The CPU adapter (lavapipe in CI); a test without any adapter fails with the
/// renderer's own message.
pub fn gpu() -> Gpu {
    match Gpu::new(&GpuConfig::for_tests()) {
        Ok(g) => g,
        Err(e) => panic!("render tests need an adapter (lavapipe): {e}"),
    }
}

/// A renderer and the head camera's RGB-D target with `scene` drawn into it.
pub fn head_rgbd(gpu: &Gpu, scene: &Scene) -> (SceneRenderer, RgbdTarget) {
    let mut renderer = SceneRenderer::new(gpu);
    let mut target = RgbdTarget::new(gpu, scene.head_camera.intrinsics).unwrap();
    renderer.render_scene(scene, &mut target);
    (renderer, target)
}

pub fn shape(kind: ShapeKind, pose: Isometry3<f64>, colour: [f32; 4]) -> SceneShape {
    SceneShape {
        kind,
        world_from_shape: pose,
        colour,
        part: Part::Robot,
    }
}

pub fn head_camera() -> HeadCamera {
    HeadCamera {
        world_from_camera: world_from_optical_look_at(
            Point3::new(0.15, 0.0, 1.35),
            Point3::new(0.75, 0.0, 0.72),
        ),
        intrinsics: CameraIntrinsics::carmine_1_09(),
    }
}

/// A table with a cube, a sphere, an upright cylinder, a lying capsule and a cloth; one
/// marker and one gripper with its target.
pub fn table_scene() -> Scene {
    let t = |x: f64, y: f64, z: f64| Isometry3::translation(x, y, z);
    let upright = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2);
    let lying = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.4);
    let shapes = vec![
        shape(
            ShapeKind::Box {
                half_extents: [3.0, 3.0, 0.05],
            },
            t(0.0, 0.0, -0.05),
            [0.45, 0.45, 0.42, 1.0],
        ),
        shape(
            ShapeKind::Box {
                half_extents: [0.4, 0.6, 0.36],
            },
            t(0.8, 0.0, 0.36),
            [0.55, 0.4, 0.25, 1.0],
        ),
        shape(
            ShapeKind::Box {
                half_extents: [0.03, 0.03, 0.03],
            },
            t(0.7, 0.1, 0.75),
            [0.85, 0.1, 0.1, 1.0],
        ),
        shape(
            ShapeKind::Sphere { radius: 0.04 },
            t(0.72, -0.17, 0.76),
            [0.1, 0.7, 0.2, 1.0],
        ),
        shape(
            ShapeKind::Cylinder {
                half_height: 0.06,
                radius: 0.03,
            },
            Isometry3::from_parts(Translation3::new(0.9, 0.02, 0.78), upright),
            [0.15, 0.3, 0.85, 1.0],
        ),
        shape(
            ShapeKind::Capsule {
                half_height: 0.05,
                radius: 0.025,
            },
            Isometry3::from_parts(Translation3::new(0.58, -0.05, 0.745), lying),
            [0.9, 0.75, 0.1, 1.0],
        ),
    ];
    let (rows, cols) = (12, 12);
    let positions = (0..rows)
        .flat_map(|r| {
            (0..cols).map(move |c| {
                let x = 0.8 + 0.015 * r as f32;
                let y = 0.2 + 0.015 * c as f32;
                let z = 0.725 + 0.01 * ((r as f32) * 0.8).sin() * ((c as f32) * 0.6).cos().abs();
                [x, y, z]
            })
        })
        .collect();
    let down = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2);
    Scene {
        tick: 0,
        shapes,
        head_camera: head_camera(),
        grippers: vec![GripperOverlay {
            arm: Arm::Right,
            world_from_tool: Isometry3::from_parts(Translation3::new(0.5, 0.12, 0.95), down),
            world_from_target: Isometry3::from_parts(Translation3::new(0.62, 0.2, 0.84), down),
            closed: false,
            gap_m: 0.08,
        }],
        markers: vec![Marker {
            name: "cube goal".into(),
            world_from_marker: t(0.62, 0.28, 0.735),
            half_extents: [0.04, 0.04, 0.015],
            colour: [0.1, 1.0, 0.3, 0.45],
        }],
        cloths: vec![ClothMesh {
            cols,
            rows,
            positions,
            colour: [0.8, 0.3, 0.7, 1.0],
        }],
    }
}

/// A wall perpendicular to the head camera's axis at `distance_m` in front of it.
pub fn wall_scene(distance_m: f64) -> Scene {
    let camera = HeadCamera {
        world_from_camera: Isometry3::identity(),
        intrinsics: CameraIntrinsics::carmine_1_09(),
    };
    Scene {
        tick: 0,
        shapes: vec![shape(
            ShapeKind::Box {
                half_extents: [5.0, 5.0, 0.01],
            },
            Isometry3::translation(0.0, 0.0, distance_m + 0.01),
            [0.6, 0.6, 0.6, 1.0],
        )],
        head_camera: camera,
        grippers: vec![],
        markers: vec![],
        cloths: vec![],
    }
}

/// The tolerance of every snapshot: a pixel differs when a channel is off by more than
/// this many levels (of 255) ...
pub const SNAPSHOT_CHANNEL_TOLERANCE: u8 = 24;
/// ... and a snapshot fails when more than this fraction of its pixels differ.
pub const SNAPSHOT_MAX_DIFFERING: f64 = 0.005;

fn snapshot_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots")
}

/// Compares an RGBA image with `tests/snapshots/<name>.png`. On a mismatch writes
/// `<name>.actual.png` and `<name>.diff.png` beside it and fails. With
/// `VRIL_UPDATE_SNAPSHOTS=1` (or when the expected file is missing) writes the expected
/// image instead; a missing file still fails so a forgotten snapshot is noticed.
pub fn assert_snapshot(name: &str, width: u32, height: u32, rgba: &[u8]) {
    let dir = snapshot_dir();
    let expected_path = dir.join(format!("{name}.png"));
    let update = std::env::var("VRIL_UPDATE_SNAPSHOTS").is_ok_and(|v| v == "1");
    if update || !expected_path.exists() {
        std::fs::create_dir_all(&dir).unwrap();
        vril_render::image::write_png_rgba(&expected_path, width, height, rgba).unwrap();
        assert!(
            update,
            "snapshot {name} was missing: wrote {}; check it in",
            expected_path.display()
        );
        return;
    }
    let (ew, eh, expected) = vril_render::image::read_png_rgba(&expected_path).unwrap();
    let actual_path = dir.join(format!("{name}.actual.png"));
    let diff_path = dir.join(format!("{name}.diff.png"));
    let mut differing = 0usize;
    let mut diff = vec![0u8; rgba.len()];
    let same_size = (ew, eh) == (width, height);
    if same_size {
        for (i, (a, e)) in rgba
            .chunks_exact(4)
            .zip(expected.chunks_exact(4))
            .enumerate()
        {
            let off = a
                .iter()
                .zip(e)
                .any(|(x, y)| x.abs_diff(*y) > SNAPSHOT_CHANNEL_TOLERANCE);
            if off {
                differing += 1;
                diff[i * 4..i * 4 + 4].copy_from_slice(&[255, 0, 255, 255]);
            } else {
                let g = e[0] / 3 + e[1] / 3 + e[2] / 3;
                diff[i * 4..i * 4 + 4].copy_from_slice(&[g / 2, g / 2, g / 2, 255]);
            }
        }
    }
    let fraction = differing as f64 / f64::from(width * height);
    if !same_size || fraction > SNAPSHOT_MAX_DIFFERING {
        vril_render::image::write_png_rgba(&actual_path, width, height, rgba).unwrap();
        if same_size {
            vril_render::image::write_png_rgba(&diff_path, width, height, &diff).unwrap();
        }
        panic!(
            "snapshot {name}: {} ({:.3} % of pixels differ by more than {SNAPSHOT_CHANNEL_TOLERANCE}, \
             limit {:.3} %); wrote {} and {}",
            if same_size {
                "mismatch".to_owned()
            } else {
                format!("size {width}x{height} vs expected {ew}x{eh}")
            },
            fraction * 100.0,
            SNAPSHOT_MAX_DIFFERING * 100.0,
            actual_path.display(),
            diff_path.display()
        );
    }
    let _ = std::fs::remove_file(actual_path);
    let _ = std::fs::remove_file(diff_path);
}
