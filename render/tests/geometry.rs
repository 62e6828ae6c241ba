//! Depth is metric, pixels unproject and reproject exactly, and the unprojected
//! surface lies on the true shapes.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use vril_render::projection::{project, unproject};
use vril_render::{RgbdTarget, SceneRenderer, SensorNoise};
use vril_sim::scene::ShapeKind;
use vril_sim::{CameraIntrinsics, Scene};

fn render(scene: &Scene, k: CameraIntrinsics) -> vril_render::RgbdFrame {
    let gpu = common::gpu();
    let mut renderer = SceneRenderer::new(&gpu);
    let mut target = RgbdTarget::new(&gpu, k).unwrap();
    renderer.render_scene(scene, &mut target);
    target.read().unwrap()
}

#[test]
fn a_wall_at_a_known_distance_reads_back_that_distance() {
    for distance in [0.5, 1.234, 3.0] {
        let scene = common::wall_scene(distance);
        let k = scene.head_camera.intrinsics;
        let frame = render(&scene, k);
        let centre = frame.depth(320, 240);
        assert!(
            (f64::from(centre) - distance).abs() < 1e-3,
            "{distance}: centre {centre}"
        );
        // A wall square to the axis is at the same depth everywhere.
        let worst = frame
            .depth_m
            .iter()
            .map(|d| (f64::from(*d) - distance).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-3, "{distance}: worst error {worst}");
    }
}

#[test]
fn a_tilted_plane_matches_the_analytic_depth_across_the_image() {
    let distance = 1.5;
    let tilt = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), 35f64.to_radians())
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), -20f64.to_radians());
    let mut scene = common::wall_scene(distance);
    // The box's near face is the plane through (0, 0, distance) with normal -n.
    let n = tilt * Vector3::z();
    scene.shapes[0].world_from_shape =
        Isometry3::from_parts((Vector3::new(0.0, 0.0, distance) + n * 0.01).into(), tilt);
    let k = scene.head_camera.intrinsics;
    let frame = render(&scene, k);
    let mut worst = 0.0f64;
    for y in (0..480).step_by(7) {
        for x in (0..640).step_by(7) {
            let ray = unproject(&k, f64::from(x) + 0.5, f64::from(y) + 0.5, 1.0).coords;
            let z = distance * n.z / n.dot(&ray);
            let d = f64::from(frame.depth(x, y));
            worst = worst.max((d - z).abs() / z);
        }
    }
    assert!(worst < 5e-4, "worst relative error {worst}");
}

#[test]
fn unprojected_pixels_reproject_to_their_own_pixel_centres() {
    let scene = common::table_scene();
    let k = scene.head_camera.intrinsics;
    let frame = render(&scene, k);
    let world_from_camera = scene.head_camera.world_from_camera;
    let mut n = 0;
    for y in 0..k.height {
        for x in 0..k.width {
            let d = f64::from(frame.depth(x, y));
            if d <= 0.0 {
                continue;
            }
            let (u, v) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
            let world = world_from_camera * unproject(&k, u, v, d);
            let back = world_from_camera.inverse() * world;
            let (pu, pv, pz) = project(&k, &back).unwrap();
            assert!((pu - u).abs() < 1e-6 && (pv - v).abs() < 1e-6 && (pz - d).abs() < 1e-9);
            n += 1;
        }
    }
    assert!(n > 250_000, "{n} pixels with a return");
}

/// Distance from a world point to the surface of a shape (0 on it).
fn surface_distance(kind: &ShapeKind, world_from_shape: &Isometry3<f64>, p: &Point3<f64>) -> f64 {
    let q = world_from_shape.inverse() * p;
    match *kind {
        ShapeKind::Box { half_extents: h } => {
            let h = Vector3::new(f64::from(h[0]), f64::from(h[1]), f64::from(h[2]));
            let d = q.coords.abs() - h;
            let outside = d.map(|x| x.max(0.0)).norm();
            (outside + d.max().min(0.0)).abs()
        }
        ShapeKind::Sphere { radius } => (q.coords.norm() - f64::from(radius)).abs(),
        ShapeKind::Cylinder {
            half_height,
            radius,
        } => {
            let dr = (q.x * q.x + q.z * q.z).sqrt() - f64::from(radius);
            let dy = q.y.abs() - f64::from(half_height);
            let outside = (dr.max(0.0).powi(2) + dy.max(0.0).powi(2)).sqrt();
            (outside + dr.max(dy).min(0.0)).abs()
        }
        ShapeKind::Capsule {
            half_height,
            radius,
        } => {
            let y = q.y.clamp(-f64::from(half_height), f64::from(half_height));
            ((q.coords - Vector3::new(0.0, y, 0.0)).norm() - f64::from(radius)).abs()
        }
    }
}

#[test]
fn the_unprojected_depth_frame_lies_on_the_true_surfaces() {
    let mut scene = common::table_scene();
    scene.cloths.clear();
    let k = scene.head_camera.intrinsics;
    let frame = render(&scene, k);
    let (mut n, mut off) = (0usize, 0usize);
    let mut worst = 0.0f64;
    for y in 0..k.height {
        for x in 0..k.width {
            let d = f64::from(frame.depth(x, y));
            if d <= 0.0 {
                continue;
            }
            let p = scene.head_camera.world_from_camera
                * unproject(&k, f64::from(x) + 0.5, f64::from(y) + 0.5, d);
            let dist = scene
                .shapes
                .iter()
                .map(|s| surface_distance(&s.kind, &s.world_from_shape, &p))
                .fold(f64::INFINITY, f64::min);
            n += 1;
            worst = worst.max(dist);
            // Tessellation of round shapes is within 0.3 mm of the true surface.
            if dist > 1e-3 {
                off += 1;
            }
        }
    }
    assert!(n > 250_000);
    assert!(
        off == 0,
        "{off} of {n} points more than 1 mm off a surface; worst {worst}"
    );
}

#[test]
fn sensor_noise_is_off_by_default_seeded_and_grows_with_distance() {
    let scene = common::wall_scene(1.0);
    let k = scene.head_camera.intrinsics;
    let near = render(&scene, k);
    // The ideal camera: exact.
    assert!(near.depth_m.iter().all(|d| (d - 1.0).abs() < 1e-4));
    let noise = SensorNoise {
        seed: 7,
        ..SensorNoise::default()
    };
    let mut a = near.clone();
    let mut b = near.clone();
    noise.apply(&mut a, &k, 3);
    noise.apply(&mut b, &k, 3);
    assert_eq!(a, b, "same seed and tick, same frame");
    let mut c = near.clone();
    noise.apply(&mut c, &k, 4);
    assert_ne!(a.depth_m, c.depth_m, "another tick, other noise");
    let spread = |f: &vril_render::RgbdFrame, z: f32| {
        let v: Vec<f32> = f.depth_m.iter().copied().filter(|d| *d > 0.0).collect();
        (v.iter().map(|d| (d - z).powi(2)).sum::<f32>() / v.len() as f32).sqrt()
    };
    let far_scene = common::wall_scene(3.0);
    let mut far = render(&far_scene, k);
    noise.apply(&mut far, &k, 3);
    let (s_near, s_far) = (spread(&a, 1.0), spread(&far, 3.0));
    assert!(
        s_near > 1e-4 && s_far > 4.0 * s_near,
        "error near {s_near} m, far {s_far} m"
    );
}

#[test]
fn the_160_frame_sees_what_the_640_frame_sees() {
    let scene = common::table_scene();
    let k = scene.head_camera.intrinsics;
    let big = render(&scene, k);
    let small = render(&scene, k.scaled(160, 120));
    // Each small pixel's centre is the centre of a 4x4 block: compare with its mean.
    let mut bad = 0;
    for y in 0..120u32 {
        for x in 0..160u32 {
            let d = small.depth(x, y);
            let block: Vec<f32> = (0..16)
                .map(|i| big.depth(4 * x + i % 4, 4 * y + i / 4))
                .collect();
            let (lo, hi) = block
                .iter()
                .fold((f32::MAX, f32::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
            if d < lo - 1e-3 || d > hi + 1e-3 {
                bad += 1;
            }
        }
    }
    assert!(
        bad < 60,
        "{bad} of 19200 small pixels outside their block's depth range"
    );
}
