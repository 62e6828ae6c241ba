//! The operator's surface: no holes near the head camera, far better than naive points,
//! and drawn from the head camera itself it gives back the camera's own image.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use vril_render::quality::{HoleProbe, near_offsets, offset_view};
use vril_render::{CloudStyle, Frustum, OperatorView, RgbdFrame, RgbdTarget, SceneRenderer};
use vril_sim::Scene;

/// The table scene seen by the head camera, and what measures holes from elsewhere.
struct Probing {
    scene: Scene,
    renderer: SceneRenderer,
    source: RgbdTarget,
    head: RgbdFrame,
    view: OperatorView,
    probe: HoleProbe,
}

fn probing() -> Probing {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (renderer, source) = common::head_rgbd(&gpu, &scene);
    let head = source.read().unwrap();
    let view = OperatorView::new(&gpu);
    let probe = HoleProbe::new(
        &gpu,
        640,
        480,
        &Frustum::from_intrinsics(&scene.head_camera.intrinsics),
    )
    .unwrap();
    Probing {
        scene,
        renderer,
        source,
        head,
        view,
        probe,
    }
}

#[test]
fn surface_has_at_most_one_percent_holes_within_30_cm_and_20_degrees_and_points_do_far_worse() {
    let Probing {
        scene,
        mut renderer,
        source,
        head,
        mut view,
        mut probe,
    } = probing();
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
    let Probing {
        scene,
        mut renderer,
        source,
        head,
        mut view,
        mut probe,
    } = probing();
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

/// The worst hole fraction of `source` drawn by `view` from the near viewpoints, each
/// also asserted to follow the truth's colour (`what` names the case in failures).
fn worst_near_holes(
    scene: &Scene,
    renderer: &mut SceneRenderer,
    view: &mut OperatorView,
    source: &RgbdTarget,
    head: &RgbdFrame,
    probe: &mut HoleProbe,
    what: &str,
) -> f64 {
    let mut worst = 0.0f64;
    for (t, yaw, pitch) in &near_offsets() {
        let pose = offset_view(&scene.head_camera.world_from_camera, *t, *yaw, *pitch);
        let s = probe
            .measure(renderer, view, source, head, &pose, CloudStyle::Surface)
            .unwrap();
        assert!(s.psnr_db > 20.0, "{what}: colour follows the truth: {s:?}");
        worst = worst.max(s.hole_fraction);
    }
    println!("{what}: worst hole fraction {:.3} %", worst * 100.0);
    worst
}

#[test]
fn every_stride_the_view_draws_at_keeps_holes_under_one_percent_near_the_head() {
    let Probing {
        scene,
        mut renderer,
        source,
        head,
        mut view,
        mut probe,
    } = probing();
    for stride in 2..=vril_render::MAX_STRIDE {
        view.stride = stride;
        let what = format!("stride {stride}");
        let worst = worst_near_holes(
            &scene,
            &mut renderer,
            &mut view,
            &source,
            &head,
            &mut probe,
            &what,
        );
        assert!(
            worst <= 0.01,
            "{what}: {:.3} % holes near the head",
            worst * 100.0
        );
    }
}

/// What the desktop draws at sample spacing `s`: the head camera rendered at 1/s of its
/// resolution each way, drawn whole (a grid of samples `s` camera pixels apart, for a
/// fraction of the camera's render).
#[test]
fn the_head_camera_at_the_desktops_coarser_resolutions_keeps_holes_under_one_percent() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let mut view = OperatorView::new(&gpu);
    let full = scene.head_camera.intrinsics;
    for &spacing in &vril_render::CLOUD_SPACINGS[1..] {
        let k = vril_render::cloud_intrinsics(&full, spacing);
        let mut renderer = SceneRenderer::new(&gpu);
        let mut source = RgbdTarget::new(&gpu, k).unwrap();
        renderer.render_scene(&scene, &mut source);
        let head = source.read().unwrap();
        let mut probe = HoleProbe::new(&gpu, 640, 480, &Frustum::from_intrinsics(&full)).unwrap();
        let what = format!("head camera {}x{} (spacing {spacing})", k.width, k.height);
        let worst = worst_near_holes(
            &scene,
            &mut renderer,
            &mut view,
            &source,
            &head,
            &mut probe,
            &what,
        );
        assert!(
            worst <= 0.01,
            "{what}: {:.3} % holes near the head",
            worst * 100.0
        );
    }
}

#[test]
fn the_spacing_coarsens_over_budget_and_refines_once_the_finer_one_is_forgotten() {
    use vril_render::{CLOUD_SPACINGS, CloudSpacing};
    let coarsest = CLOUD_SPACINGS[CLOUD_SPACINGS.len() - 1];
    let mut c = CloudSpacing::new(0.045);
    let feed = |c: &mut CloudSpacing, s: f64| {
        for _ in 0..CloudSpacing::WINDOW {
            c.observe(s);
        }
        c.spacing()
    };
    assert_eq!(feed(&mut c, 0.100), 2.0, "over budget: coarser, one step");
    assert_eq!(feed(&mut c, 0.100), coarsest, "over budget again: coarser");
    assert_eq!(feed(&mut c, 0.100), coarsest, "never coarser than the last");
    // Inside the budget at the coarsest, but 2 was just measured over it: stay.
    assert_eq!(feed(&mut c, 0.030), coarsest);
    // One slow frame in a window changes nothing (the median decides).
    for i in 0..CloudSpacing::WINDOW {
        c.observe(if i == 0 { 1.0 } else { 0.030 });
    }
    assert_eq!(c.spacing(), coarsest);
    let mut waited = 0;
    while feed(&mut c, 0.030) == coarsest {
        waited += 1;
        assert!(
            waited <= CloudSpacing::MEMORY,
            "spacing 2 is never tried again"
        );
    }
    assert_eq!(
        c.spacing(),
        2.0,
        "the slow measurement at 2 expired: try it again"
    );
    // Spacing 2 was measured at the second of the five decisions above.
    assert_eq!(
        waited,
        CloudSpacing::MEMORY - 4,
        "retried when its measurement expired"
    );
    // 1 was measured over budget at the first decision, longer ago than 2: expired too.
    assert_eq!(feed(&mut c, 0.030), 1.0, "and then 1");
}
