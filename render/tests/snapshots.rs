//! Snapshot images of the camera's colour and depth and of the operator view.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use nalgebra::Point3;
use vril_render::image::{depth_to_rgba, rgb_to_rgba};
use vril_render::{
    CloudStyle, Hud, OffscreenTarget, OperatorView, Overlays, RgbdTarget, ViewCamera,
};

#[test]
fn camera_colour_and_depth_match_their_snapshots() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (mut renderer, target) = common::head_rgbd(&gpu, &scene);
    let frame = target.read().unwrap();
    common::assert_snapshot("camera_colour_640", 640, 480, &rgb_to_rgba(&frame.rgb));
    common::assert_snapshot(
        "camera_depth_640",
        640,
        480,
        &depth_to_rgba(&frame.depth_m, 0.5, 2.0),
    );

    let mut small = RgbdTarget::new(&gpu, scene.head_camera.intrinsics.scaled(160, 120)).unwrap();
    renderer.render(&mut small, &scene.head_camera.world_from_camera);
    let frame = small.read().unwrap();
    common::assert_snapshot("camera_colour_160", 160, 120, &rgb_to_rgba(&frame.rgb));
}

#[test]
fn operator_view_with_overlays_and_hud_matches_its_snapshot() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (_, target) = common::head_rgbd(&gpu, &scene);
    let mut view = OperatorView::new(&gpu);
    let out = OffscreenTarget::new(&gpu, 1280, 720).unwrap();
    // Beside and a little above the head, looking at the table.
    let camera = ViewCamera::look_at(
        Point3::new(0.25, 0.35, 1.4),
        Point3::new(0.75, 0.0, 0.74),
        55f64.to_radians(),
        1280.0 / 720.0,
    );
    let hud = Hud::status("stack cube", true, 12, 34.5);
    view.render(
        &target,
        &Overlays::from_scene(&scene, Some(hud)),
        CloudStyle::Surface,
        &[out.eye(camera)],
    )
    .unwrap();
    let rgba = out.read_rgba().unwrap();
    common::assert_snapshot("operator_1280x720", 1280, 720, &rgba);
}

#[test]
fn a_stereo_pair_with_asymmetric_frustums_draws_each_eye_as_a_single_view_would() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (_, target) = common::head_rgbd(&gpu, &scene);
    let mut view = OperatorView::new(&gpu);
    let head = scene.head_camera.world_from_camera;
    // Vive-like eyes: 64 mm apart, frusta wider towards the outside.
    let eye = |side: f64| ViewCamera {
        world_from_view: head * nalgebra::Translation3::new(side * 0.032, 0.0, 0.0),
        frustum: vril_render::Frustum::from_openxr_angles(
            if side < 0.0 { -0.96 } else { -0.80 },
            if side < 0.0 { 0.80 } else { 0.96 },
            0.91,
            -0.93,
        ),
    };
    let (w, h) = (540, 600);
    let left = OffscreenTarget::new(&gpu, w, h).unwrap();
    let right = OffscreenTarget::new(&gpu, w, h).unwrap();
    let overlays = Overlays::from_scene(&scene, Some(Hud::status("stereo", false, 0, 0.0)));
    view.render(
        &target,
        &overlays,
        CloudStyle::Surface,
        &[left.eye(eye(-1.0)), right.eye(eye(1.0))],
    )
    .unwrap();
    let (l, r) = (left.read_rgba().unwrap(), right.read_rgba().unwrap());
    let single = OffscreenTarget::new(&gpu, w, h).unwrap();
    view.render(
        &target,
        &overlays,
        CloudStyle::Surface,
        &[single.eye(eye(1.0))],
    )
    .unwrap();
    assert_eq!(
        single.read_rgba().unwrap(),
        r,
        "the right eye is the single view of that eye"
    );
    let differing = l
        .chunks_exact(4)
        .zip(r.chunks_exact(4))
        .filter(|(a, b)| a != b)
        .count();
    assert!(
        differing > (w * h / 20) as usize,
        "the eyes see different pictures: {differing}"
    );
    common::assert_snapshot("stereo_left_540x600", w, h, &l);
}
