//! Simulation to pixels: the head camera, rendered from a task's scene snapshot, sees the
//! task's objects where the physics has them, at their metric depth.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use nalgebra::{Point3, Vector3};
use vril_render::{Gpu, GpuConfig, RgbdTarget, SceneRenderer};
use vril_sim::tasks::{Episode, Split, TaskName};

/// The episode's scene and the head camera's RGB-D frame of it.
fn head_camera_view(ep: &Episode) -> (vril_sim::Scene, vril_render::RgbdFrame) {
    let scene = ep.world.scene();
    let gpu = Gpu::new(&GpuConfig::for_tests()).unwrap();
    let mut renderer = SceneRenderer::new(&gpu);
    let mut target = RgbdTarget::new(&gpu, scene.head_camera.intrinsics).unwrap();
    renderer.render_scene(&scene, &mut target);
    let frame = target.read().unwrap();
    (scene, frame)
}

#[test]
fn the_head_camera_sees_the_bottle_of_a_reaching_episode_at_its_depth() {
    let ep = Episode::new(TaskName::Reaching, Split::Train, 4).unwrap();
    let (scene, frame) = head_camera_view(&ep);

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
fn the_head_camera_sees_the_cloth_on_the_table_where_the_physics_has_it() {
    let ep = Episode::new(TaskName::Cloth, Split::Train, 1).unwrap();
    let (scene, frame) = head_camera_view(&ep);
    assert_eq!(scene.cloths.len(), 1);

    // The cloth is the only blue thing: every blue pixel, unprojected with its depth,
    // lies on the cloth (within 2 cm of a particle: a grid cell's half diagonal is 1.6).
    let cam = scene.head_camera;
    let k = cam.intrinsics;
    let particles = ep.world.cloth_positions(ep.state.cloth().unwrap()).unwrap();
    let (mut blue, mut on_cloth) = (0u32, 0u32);
    for y in 0..frame.height {
        for x in 0..frame.width {
            let i = (y * frame.width + x) as usize * 3;
            let (r, g, b) = (
                i32::from(frame.rgb[i]),
                i32::from(frame.rgb[i + 1]),
                i32::from(frame.rgb[i + 2]),
            );
            let depth = f64::from(frame.depth(x, y));
            if b < r + 40 || b < g + 20 || depth <= 0.0 {
                continue;
            }
            blue += 1;
            let in_cam = vril_render::projection::unproject(
                &k,
                f64::from(x) + 0.5,
                f64::from(y) + 0.5,
                depth,
            );
            let world = (cam.world_from_camera * in_cam).coords;
            if particles.iter().any(|p| (p - world).norm() < 0.02) {
                on_cloth += 1;
            }
        }
    }
    assert!(
        blue > 1000,
        "only {blue} blue pixels: the camera does not see the cloth"
    );
    assert!(
        f64::from(on_cloth) >= 0.98 * f64::from(blue),
        "{on_cloth} of {blue} blue pixels lie on the cloth"
    );

    // And it sees all of the cloth that nothing hides: most particles with nothing of
    // the cloth above them project onto blue.
    let mut uncovered = 0u32;
    let mut seen = 0u32;
    for p in &particles {
        if particles.iter().any(|q| {
            q.z > p.z + 0.005 && ((q.x - p.x).powi(2) + (q.y - p.y).powi(2)).sqrt() < 0.015
        }) {
            continue;
        }
        uncovered += 1;
        let c = cam.world_from_camera.inverse() * Point3::from(*p);
        let (u, v) = (k.fx * c.x / c.z + k.cx, k.fy * c.y / c.z + k.cy);
        assert!(
            (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v),
            "cloth particle projects to ({u}, {v}), outside the image"
        );
        // Within two pixels (the mesh's edge runs through the border particles).
        let near_blue = (-2i32..=2).any(|dy| {
            (-2i32..=2).any(|dx| {
                let (x, y) = (u as i32 + dx, v as i32 + dy);
                let i =
                    (y.clamp(0, 479) as u32 * frame.width + x.clamp(0, 639) as u32) as usize * 3;
                frame.rgb[i + 2] > frame.rgb[i] && frame.rgb[i + 2] > frame.rgb[i + 1]
            })
        });
        seen += u32::from(near_blue);
    }
    println!(
        "{on_cloth} of {blue} blue pixels on the cloth; {seen} of {uncovered} uncovered particles seen"
    );
    assert!(uncovered >= 30, "only {uncovered} particles uncovered");
    assert!(
        f64::from(seen) >= 0.9 * f64::from(uncovered),
        "{seen} of {uncovered} uncovered cloth particles seen in blue"
    );
}
