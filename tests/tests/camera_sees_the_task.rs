//! Simulation to pixels: the head camera, rendered from a task's scene snapshot, sees the
//! task's objects where the physics has them, at their metric depth.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use nalgebra::{Point3, Vector3};
use vril_render::{Gpu, GpuConfig, RgbdTarget, SceneRenderer};
use vril_sim::tasks::{Episode, Split, TaskName};

#[test]
fn the_head_camera_sees_the_bottle_of_a_reaching_episode_at_its_depth() {
    let ep = Episode::new(TaskName::Reaching, Split::Train, 4).unwrap();
    let scene = ep.world.scene();
    let gpu = Gpu::new(&GpuConfig::for_tests()).unwrap();
    let mut renderer = SceneRenderer::new(&gpu);
    let mut target = RgbdTarget::new(&gpu, scene.head_camera.intrinsics).unwrap();
    renderer.render_scene(&scene, &mut target);
    let frame = target.read().unwrap();

    // Project the point of the bottle's surface that faces the camera.
    let cam = scene.head_camera;
    let bottle = ep.pose_of("bottle").unwrap().translation.vector;
    let eye = cam.world_from_camera.translation.vector;
    let towards_eye = Vector3::new(eye.x - bottle.x, eye.y - bottle.y, 0.0).normalize();
    let surface = bottle + towards_eye * 0.033;
    let in_cam = cam.world_from_camera.inverse() * Point3::from(surface);
    let k = cam.intrinsics;
    let (u, v) = (
        k.fx * in_cam.x / in_cam.z + k.cx,
        k.fy * in_cam.y / in_cam.z + k.cy,
    );
    assert!(
        (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v),
        "bottle projects to ({u}, {v})"
    );
    let depth = f64::from(frame.depth(u as u32, v as u32));
    assert!(
        (depth - in_cam.z).abs() < 0.02,
        "depth {depth:.3} m at the bottle, expected {:.3} m",
        in_cam.z
    );
    // The bottle is green: green dominates its pixel.
    let i = ((v as u32) * frame.width + u as u32) as usize * 3;
    let (r, g, b) = (frame.rgb[i], frame.rgb[i + 1], frame.rgb[i + 2]);
    assert!(g > r && g > b, "bottle pixel is ({r}, {g}, {b}), not green");
}

#[test]
fn the_head_camera_sees_the_cloth_on_the_table() {
    let ep = Episode::new(TaskName::Cloth, Split::Train, 1).unwrap();
    let scene = ep.world.scene();
    assert_eq!(scene.cloths.len(), 1);
    let gpu = Gpu::new(&GpuConfig::for_tests()).unwrap();
    let mut renderer = SceneRenderer::new(&gpu);
    let mut target = RgbdTarget::new(&gpu, scene.head_camera.intrinsics).unwrap();
    renderer.render_scene(&scene, &mut target);
    let frame = target.read().unwrap();

    // Every particle on top of the pile (nothing above it within 1 cm) projects to a
    // blue pixel at its depth: the camera sees the cloth, drawn where the physics has it.
    let cam = scene.head_camera;
    let k = cam.intrinsics;
    let points = ep.world.cloth_positions(0);
    let mut seen = 0;
    let mut on_top = 0;
    for p in &points {
        let covered = points.iter().any(|q| {
            q.z > p.z + 0.005 && ((q.x - p.x).powi(2) + (q.y - p.y).powi(2)).sqrt() < 0.01
        });
        if covered {
            continue;
        }
        on_top += 1;
        let in_cam = cam.world_from_camera.inverse() * Point3::from(*p);
        let (u, v) = (
            k.fx * in_cam.x / in_cam.z + k.cx,
            k.fy * in_cam.y / in_cam.z + k.cy,
        );
        assert!(
            (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v),
            "cloth particle projects to ({u}, {v}), outside the image"
        );
        let depth = f64::from(frame.depth(u as u32, v as u32));
        let i = ((v as u32) * frame.width + u as u32) as usize * 3;
        let (r, g, b) = (frame.rgb[i], frame.rgb[i + 1], frame.rgb[i + 2]);
        // The mesh runs through the particle centres; the depth there is within a
        // particle radius of the centre, or nearer where a fold leans over it.
        if b > r && b > g && depth < in_cam.z + 0.01 && depth > in_cam.z - 0.05 {
            seen += 1;
        }
    }
    assert!(on_top >= 30, "only {on_top} particles on top");
    assert!(
        f64::from(seen) >= 0.9 * f64::from(on_top),
        "{seen} of {on_top} uncovered cloth particles seen in blue at their depth"
    );
}
