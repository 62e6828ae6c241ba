//! The operator's surface: no holes near the head camera, far better than naive points,
//! and drawn from the head camera itself it gives back the camera's own image.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use vril_render::quality::{HoleProbe, near_offsets, offset_view};
use vril_render::{CloudStyle, Frustum, OperatorView};

#[test]
fn surface_has_at_most_one_percent_holes_within_30_cm_and_20_degrees_and_points_do_far_worse() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (mut renderer, source) = common::head_rgbd(&gpu, &scene);
    let head = source.read().unwrap();
    let mut view = OperatorView::new(&gpu);
    let mut probe = HoleProbe::new(
        &gpu,
        640,
        480,
        &Frustum::from_intrinsics(&scene.head_camera.intrinsics),
    )
    .unwrap();
    let mut worst_surface = 0.0f64;
    let mut mean_points = 0.0f64;
    let offsets = near_offsets();
    for (t, yaw, pitch) in &offsets {
        let pose = offset_view(&scene.head_camera.world_from_camera, *t, *yaw, *pitch);
        let surface = probe
            .measure(
                &mut renderer,
                &mut view,
                &source,
                &head,
                &pose,
                CloudStyle::Surface,
            )
            .unwrap();
        let points = probe
            .measure(
                &mut renderer,
                &mut view,
                &source,
                &head,
                &pose,
                CloudStyle::Points,
            )
            .unwrap();
        println!(
            "offset {t:?} yaw {yaw:.2} pitch {pitch:.2}: surface {surface:?}, points {points:?}"
        );
        assert!(
            surface.seen_pixels > 50_000,
            "viewpoint sees the scene: {surface:?}"
        );
        assert!(
            surface.hole_fraction <= 0.01,
            "offset {t:?} yaw {yaw} pitch {pitch}: {:.3} % holes",
            surface.hole_fraction * 100.0
        );
        assert!(
            surface.psnr_db > 20.0,
            "colour follows the truth: {surface:?}"
        );
        worst_surface = worst_surface.max(surface.hole_fraction);
        mean_points += points.hole_fraction / offsets.len() as f64;
    }
    assert!(
        mean_points > 5.0 * worst_surface.max(0.002),
        "naive points should leave far more holes: points {mean_points}, surface {worst_surface}"
    );
}

#[test]
fn surface_drawn_from_the_head_camera_gives_back_the_camera_image() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (mut renderer, source) = common::head_rgbd(&gpu, &scene);
    let head = source.read().unwrap();
    let mut view = OperatorView::new(&gpu);
    let mut probe = HoleProbe::new(
        &gpu,
        640,
        480,
        &Frustum::from_intrinsics(&scene.head_camera.intrinsics),
    )
    .unwrap();
    let r = probe
        .measure(
            &mut renderer,
            &mut view,
            &source,
            &head,
            &scene.head_camera.world_from_camera,
            CloudStyle::Surface,
        )
        .unwrap();
    // Every pixel with a return lands on its own pixel again, with its own colour.
    let with_return = head.depth_m.iter().filter(|d| **d > 0.0).count();
    assert!(
        r.seen_pixels as f64 > 0.999 * with_return as f64,
        "{r:?} vs {with_return}"
    );
    assert!(r.hole_fraction < 1e-4, "{r:?}");
    assert!(r.psnr_db > 35.0, "{r:?}");
}
