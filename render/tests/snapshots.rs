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

/// A view beside and a little above the head, looking at the table, for a `w` x `h`
/// target.
fn beside_the_head(w: u32, h: u32) -> ViewCamera {
    ViewCamera::look_at(
        Point3::new(0.25, 0.35, 1.4),
        Point3::new(0.75, 0.0, 0.74),
        55f64.to_radians(),
        f64::from(w) / f64::from(h),
    )
}

#[test]
fn operator_view_with_overlays_and_hud_matches_its_snapshot() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (_, target) = common::head_rgbd(&gpu, &scene);
    let mut view = OperatorView::new(&gpu);
    let out = OffscreenTarget::new(&gpu, 1280, 720).unwrap();
    let camera = beside_the_head(1280, 720);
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

/// The mesh is classified once per camera frame and stride, and a frame drawn again
/// reuses it: after the camera frame changes, or the stride does, the view must draw
/// exactly what a fresh view draws from that frame, never the old mesh.
#[test]
fn the_view_follows_a_new_camera_frame_and_a_new_stride_exactly_as_a_fresh_view_draws_them() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (mut renderer, mut target) = common::head_rgbd(&gpu, &scene);
    let out = OffscreenTarget::new(&gpu, 320, 180).unwrap();
    let camera = beside_the_head(320, 180);
    let draw = |view: &mut OperatorView, target: &RgbdTarget| {
        view.render(
            target,
            &Overlays::default(),
            CloudStyle::Surface,
            &[out.eye(camera)],
        )
        .unwrap();
        out.read_rgba().unwrap()
    };
    // Pixels that differ (an image's bytes in a failure message would be megabytes).
    let differing = |a: &[u8], b: &[u8]| {
        a.chunks_exact(4)
            .zip(b.chunks_exact(4))
            .filter(|(p, q)| p != q)
            .count()
    };
    let mut view = OperatorView::new(&gpu);
    let first = draw(&mut view, &target);
    let again = draw(&mut view, &target);
    assert_eq!(differing(&again, &first), 0, "the same frame drawn again");
    assert_eq!(view.classifications(), 1, "from the mesh classified once");

    // Every shape but the floor 12 cm to the side: a camera frame with other cuts.
    let mut moved = scene.clone();
    for s in moved.shapes.iter_mut().skip(1) {
        s.world_from_shape.translation.vector.y += 0.12;
    }
    renderer.render_scene(&moved, &mut target);
    let after = draw(&mut view, &target);
    assert!(differing(&after, &first) > 1000, "the moved shapes show");
    let fresh = draw(&mut OperatorView::new(&gpu), &target);
    assert_eq!(
        differing(&after, &fresh),
        0,
        "the new camera frame, as a fresh view draws it"
    );
    assert_eq!(view.classifications(), 2);

    view.stride = 2;
    let coarse = draw(&mut view, &target);
    let mut fresh_view = OperatorView::new(&gpu);
    fresh_view.stride = 2;
    let fresh = draw(&mut fresh_view, &target);
    assert_eq!(differing(&coarse, &fresh), 0, "the new stride, as fresh");
    assert!(
        differing(&coarse, &after) > 0,
        "stride 2 draws another mesh"
    );
    view.stride = 1;
    let back = draw(&mut view, &target);
    assert_eq!(differing(&back, &after), 0, "and back at stride 1");
    assert_eq!(view.classifications(), 4, "once for each stride change");
}

/// Per pixel of two RGBA images, the largest difference of a channel (0-255).
fn differences(a: &[u8], b: &[u8]) -> Vec<u8> {
    a.chunks_exact(4)
        .zip(b.chunks_exact(4))
        .map(|(p, q)| (0..4).map(|c| p[c].abs_diff(q[c])).max().unwrap_or(0))
        .collect()
}

/// A window's UNORM surface (the desktop's choice: the shaders encode to sRGB there,
/// which on lavapipe costs less than an sRGB surface's encoding of every fragment) shows
/// the cloud and its opaque overlays in the colours an sRGB target shows. Translucent
/// overlays blend in sRGB space there, as egui's panel does, so they may mix darker.
#[test]
fn a_unorm_surface_shows_the_colours_an_srgb_target_shows() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (_, target) = common::head_rgbd(&gpu, &scene);
    let (w, h) = (640, 360);
    let camera = beside_the_head(w, h);
    let srgb = OffscreenTarget::new(&gpu, w, h).unwrap();
    let unorm = OffscreenTarget::with_format(&gpu, w, h, wgpu::TextureFormat::Rgba8Unorm).unwrap();
    let mut view = OperatorView::new(&gpu);
    view.background.a = 1.0;
    let draw = |view: &mut OperatorView, out: &OffscreenTarget, overlays: &Overlays| {
        view.render(&target, overlays, CloudStyle::Surface, &[out.eye(camera)])
            .unwrap();
        out.read_rgba().unwrap()
    };
    // The cloud and the background alone: the same picture within rounding. Colours
    // interpolate in sRGB space between the samples, a change of a level or two.
    let d = differences(
        &draw(&mut view, &srgb, &Overlays::none()),
        &draw(&mut view, &unorm, &Overlays::none()),
    );
    let within_2 = d.iter().filter(|&&x| x <= 2).count() as f64 / d.len() as f64;
    let mean = d.iter().map(|&x| f64::from(x)).sum::<f64>() / d.len() as f64;
    assert!(
        within_2 >= 0.99 && mean < 0.1,
        "the cloud on a UNORM surface: {:.3} % of pixels within 2 levels of the sRGB \
         target's, a mean difference of {mean:.3} levels",
        100.0 * within_2
    );

    // With the markers, the grippers' ghosts and arrows and the HUD.
    let overlays = Overlays::from_scene(&scene, Some(Hud::status("stack cube", true, 12, 34.5)));
    let a = draw(&mut view, &srgb, &overlays);
    let b = draw(&mut view, &unorm, &overlays);
    let d = differences(&a, &b);
    let mean = d.iter().map(|&x| f64::from(x)).sum::<f64>() / d.len() as f64;
    let within_2 = d.iter().filter(|&&x| x <= 2).count() as f64 / d.len() as f64;
    assert!(
        mean < 2.0 && within_2 >= 0.9,
        "with overlays: a mean difference of {mean:.2} levels, {:.1} % of pixels within 2",
        100.0 * within_2
    );
}

/// Flat blocks of the mesh (a table top, a wall) are drawn as fans of few triangles, which
/// on a software rasteriser is most of the view's cost, and the picture stays the one
/// the full mesh draws.
#[test]
fn flat_blocks_draw_the_full_meshs_picture_from_far_fewer_triangles() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (_, target) = common::head_rgbd(&gpu, &scene);
    let (w, h) = (640, 360);
    let out = OffscreenTarget::new(&gpu, w, h).unwrap();
    let camera = beside_the_head(w, h);
    let draw = |largest: u32| {
        let mut view = OperatorView::new(&gpu);
        view.largest_flat_block = largest;
        view.render(
            &target,
            &Overlays::none(),
            CloudStyle::Surface,
            &[out.eye(camera)],
        )
        .unwrap();
        (out.read_rgba().unwrap(), view.mesh_triangles().unwrap())
    };
    let (full, all) = draw(1);
    let (merged, fewer) = draw(8);
    assert!(
        fewer * 2 < all,
        "the flat blocks drawn as fans: {fewer} triangles, the full mesh {all}"
    );
    let d = differences(&full, &merged);
    let within_2 = d.iter().filter(|&&x| x <= 2).count() as f64 / d.len() as f64;
    let mean = d.iter().map(|&x| f64::from(x)).sum::<f64>() / d.len() as f64;
    assert!(
        within_2 >= 0.995 && mean < 0.1,
        "the merged mesh's picture: {:.3} % of pixels within 2 levels of the full mesh's, a \
         mean difference of {mean:.3}",
        100.0 * within_2
    );
}

/// On a CPU adapter the mesh is built on the CPU (a compute dispatch there runs on one
/// thread, slower than the same loop in Rust); it is the mesh `cs_classify` builds, at
/// every stride and flat-block size, on frames that fill whole 8x8 tiles and on one
/// that does not.
#[test]
fn the_mesh_built_on_the_cpu_is_the_one_the_gpu_builds() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (mut renderer, target) = common::head_rgbd(&gpu, &scene);
    let mut odd = RgbdTarget::new(&gpu, scene.head_camera.intrinsics.scaled(250, 190)).unwrap();
    renderer.render(&mut odd, &scene.head_camera.world_from_camera);
    let (w, h) = (320, 180);
    let out = OffscreenTarget::new(&gpu, w, h).unwrap();
    let camera = beside_the_head(w, h);
    for (source, name) in [(&target, "640x480"), (&odd, "250x190")] {
        for (stride, largest) in [(1, 8), (2, 8), (1, 4), (1, 2), (1, 1)] {
            let build = |on_cpu: bool| {
                let mut view = OperatorView::new(&gpu);
                view.mesh_on_cpu = on_cpu;
                view.stride = stride;
                view.largest_flat_block = largest;
                view.render(
                    source,
                    &Overlays::none(),
                    CloudStyle::Surface,
                    &[out.eye(camera)],
                )
                .unwrap();
                (
                    view.classified_mesh().unwrap(),
                    view.mesh_triangles().unwrap(),
                )
            };
            let (on_gpu, triangles) = build(false);
            let (on_cpu, _) = build(true);
            let case = format!("{name} at stride {stride}, blocks up to {largest}");
            assert!(
                triangles > 1000,
                "{case}: the mesh has {triangles} triangles"
            );
            assert!(
                on_gpu.mesh_indices == on_cpu.mesh_indices,
                "{case}: {} of {} mesh indices differ",
                on_gpu
                    .mesh_indices
                    .iter()
                    .zip(&on_cpu.mesh_indices)
                    .filter(|(a, b)| a != b)
                    .count(),
                on_gpu.mesh_indices.len()
            );
            assert!(
                on_gpu.skirt_indices == on_cpu.skirt_indices,
                "{case}: the skirts differ"
            );
            // World points may round differently in their last bit (a fused multiply-add);
            // colours and the return flags are exact.
            let close = on_gpu
                .vertices
                .chunks_exact(4)
                .zip(on_cpu.vertices.chunks_exact(4))
                .all(|(a, b)| {
                    a[3] == b[3]
                        && (0..3)
                            .all(|k| (f32::from_bits(a[k]) - f32::from_bits(b[k])).abs() <= 1e-5)
                });
            assert!(
                close && on_gpu.vertices.len() == on_cpu.vertices.len(),
                "{case}: the vertices differ"
            );
        }
    }
}

/// Merged blocks meet unmerged neighbours at T-junctions (a vertex of the neighbour on
/// the block's straight edge). They open no holes: from views around the head, the
/// merged mesh leaves no more background showing than the full mesh does.
#[test]
fn merged_blocks_open_no_cracks_where_they_meet_finer_neighbours() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (_, target) = common::head_rgbd(&gpu, &scene);
    let (w, h) = (1280, 720);
    let out = OffscreenTarget::new(&gpu, w, h).unwrap();
    let eyes = [
        beside_the_head(w, h),
        ViewCamera::look_at(
            Point3::new(0.05, -0.3, 1.3),
            Point3::new(0.8, 0.1, 0.72),
            50f64.to_radians(),
            f64::from(w) / f64::from(h),
        ),
        ViewCamera::look_at(
            Point3::new(0.5, 0.0, 1.5),
            Point3::new(0.85, 0.0, 0.72),
            40f64.to_radians(),
            f64::from(w) / f64::from(h),
        ),
    ];
    for (k, camera) in eyes.iter().enumerate() {
        // Background (alpha 0) pixels with the surface on both sides of them, across or
        // up and down: a crack one pixel wide, or a pinhole.
        let holes = |largest: u32| {
            let mut view = OperatorView::new(&gpu);
            view.largest_flat_block = largest;
            view.render(
                &target,
                &Overlays::none(),
                CloudStyle::Surface,
                &[out.eye(*camera)],
            )
            .unwrap();
            let rgba = out.read_rgba().unwrap();
            let empty = |x: u32, y: u32| rgba[((y * w + x) * 4 + 3) as usize] == 0;
            let mut n = 0;
            for y in 1..h - 1 {
                for x in 1..w - 1 {
                    if empty(x, y)
                        && ((!empty(x - 1, y) && !empty(x + 1, y))
                            || (!empty(x, y - 1) && !empty(x, y + 1)))
                    {
                        n += 1;
                    }
                }
            }
            n
        };
        let (full, merged) = (holes(1), holes(8));
        assert!(
            merged <= full,
            "view {k}: {merged} one-pixel cracks in the merged mesh, {full} in the full one"
        );
    }
}
