//! The policy's mind in the view: a feature point the policy reports at a known pixel of
//! its observation lands on the surface the camera saw there, and the operator view
//! draws it at that pixel.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use nalgebra::Vector3;
use vril::teleop::mind::{self, Thoughts};
use vril_render::{
    CloudStyle, Gpu, GpuConfig, OffscreenTarget, OperatorView, Overlays, PolicyCamera, RgbdTarget,
    SceneRenderer, ViewCamera,
};
use vril_sim::Control;
use vril_sim::tasks::{Episode, Split, TaskName};

#[test]
fn a_feature_point_at_a_known_pixel_is_drawn_at_that_pixel_on_the_seen_surface() {
    let gpu = Gpu::new(&GpuConfig::for_tests()).unwrap();
    let ep = Episode::new(TaskName::Reaching, Split::Train, 0).unwrap();
    let mut camera = PolicyCamera::new(&gpu, None).unwrap();
    let observation = ep.observe(&mut camera).unwrap();
    let head = ep.world.head_camera();
    let (w, h) = (observation.frame().width(), observation.frame().height());
    let k = head.intrinsics.scaled(w, h);
    // A pixel on the table in front of the robot, and one off the frame.
    let pixel = [80.5, 90.5];
    let thoughts = Thoughts {
        feature_pixels: vec![pixel, [-3.0, 10.0]],
        ..Thoughts::default()
    };
    let control = Control {
        omega: Vector3::zeros(),
        v: Vector3::new(0.1, 0.0, 0.0),
        g: 0.0,
    };
    let view = mind::mind_view(
        &observation,
        &k,
        &head.world_from_camera,
        &thoughts,
        &control,
    );
    assert_eq!(
        view.feature_points.len(),
        1,
        "the pixel off the frame has no point"
    );
    let p = Vector3::from(view.feature_points[0]);
    let table = ep.world.table_height();
    assert!(
        (p.z - table).abs() < 0.01,
        "the point lies on the table top ({table} m): {p:?}"
    );
    let (u, v) = mind::pixel_of(&k, &head.world_from_camera, &p).unwrap();
    assert!(
        (u - pixel[0]).abs() < 0.01 && (v - pixel[1]).abs() < 0.01,
        "it reprojects to its pixel: ({u}, {v})"
    );
    assert_eq!(
        view.gripper_now_true.len(),
        3,
        "the true p_t from the observation"
    );

    // Drawn from the head camera at 640x480, the point covers the pixel it came from.
    let mut scene_renderer = SceneRenderer::new(&gpu);
    let mut rgbd = RgbdTarget::new(&gpu, head.intrinsics).unwrap();
    scene_renderer.upload(&ep.world.scene());
    scene_renderer.render(&mut rgbd, &head.world_from_camera);
    let (points, arrows) = mind::overlays(&view);
    assert_eq!(arrows.len(), 1, "the commanded velocity");
    let feature_only = Overlays {
        points: points
            .into_iter()
            .filter(|p| p.colour == mind::FEATURE_COLOUR)
            .collect(),
        ..Overlays::none()
    };
    let big = head.intrinsics;
    let target = OffscreenTarget::new(&gpu, big.width, big.height).unwrap();
    let mut operator = OperatorView::new(&gpu);
    let eye = target.eye(ViewCamera::from_intrinsics(head.world_from_camera, &big));
    for (overlays, expect_feature) in [(Overlays::none(), false), (feature_only, true)] {
        operator
            .render(
                &rgbd,
                &overlays,
                CloudStyle::Surface,
                std::slice::from_ref(&eye),
            )
            .unwrap();
        let rgba = target.read_rgba().unwrap();
        let scale = f64::from(big.width) / f64::from(w);
        let (x, y) = ((pixel[0] * scale) as usize, (pixel[1] * scale) as usize);
        let px = &rgba[(y * big.width as usize + x) * 4..][..4];
        // Magenta: red and blue high, green low; the table is a tan.
        let magenta = px[0] > 200 && px[2] > 200 && px[1] < 100;
        assert_eq!(
            magenta,
            expect_feature,
            "pixel ({x}, {y}) is {px:?} with{} the feature point",
            if expect_feature { "" } else { "out" }
        );
    }
}
