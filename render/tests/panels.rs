//! A headset's UI panels: a texture drawn on a rectangle in the scene, where the ray
//! test says it is, hidden by what stands in front of it.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use vril_render::{
    CloudStyle, Gpu, OffscreenTarget, OperatorView, OverlayPanel, Overlays, ViewCamera, wgpu,
};

const W: u32 = 640;
const H: u32 = 360;

/// A 64x32 texture: its left half red, its right half blue.
fn red_blue(gpu: &Gpu) -> wgpu::TextureView {
    let (w, h) = (64u32, 32u32);
    let texture = vril_render::texture(
        gpu,
        "red and blue",
        w,
        h,
        wgpu::TextureFormat::Rgba8UnormSrgb,
        wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
    );
    let texels: Vec<u8> = (0..w * h)
        .flat_map(|i| {
            if i % w < w / 2 {
                [255, 0, 0, 255]
            } else {
                [0, 0, 255, 255]
            }
        })
        .collect();
    gpu.queue.write_texture(
        texture.as_image_copy(),
        &texels,
        wgpu::TexelCopyBufferLayout {
            offset: 0,
            bytes_per_row: Some(4 * w),
            rows_per_image: Some(h),
        },
        texture.size(),
    );
    texture.create_view(&Default::default())
}

/// The pixel `world` projects to.
fn pixel(camera: &ViewCamera, world: &Vector3<f64>) -> (u32, u32) {
    let clip = camera.clip_from_world() * world.cast::<f32>().push(1.0);
    let (x, y) = (clip.x / clip.w, clip.y / clip.w);
    (
        ((x + 1.0) / 2.0 * W as f32) as u32,
        ((1.0 - y) / 2.0 * H as f32) as u32,
    )
}

fn rgb(rgba: &[u8], (x, y): (u32, u32)) -> [u8; 3] {
    let i = 4 * (y * W + x) as usize;
    [rgba[i], rgba[i + 1], rgba[i + 2]]
}

/// A panel centred at `centre`, facing `eye`, upright.
fn facing(
    view: &mut OperatorView,
    texture: &wgpu::TextureView,
    centre: Point3<f64>,
    eye: Point3<f64>,
) -> OverlayPanel {
    let rotation = UnitQuaternion::face_towards(&(eye - centre), &Vector3::z());
    OverlayPanel {
        panel: view.add_panel(texture),
        world_from_panel: Isometry3::from_parts(Translation3::from(centre.coords), rotation),
        size_m: [0.2, 0.1],
    }
}

#[test]
fn a_panel_is_drawn_where_its_ray_test_says_and_is_hidden_behind_the_table() {
    let gpu = common::gpu();
    let scene = common::table_scene();
    let (_, source) = common::head_rgbd(&gpu, &scene);
    let mut view = OperatorView::new(&gpu);
    let texture = red_blue(&gpu);
    let eye = Point3::new(0.15, 0.0, 1.35);
    let looked_at = Point3::new(0.75, 0.0, 0.72);
    let camera = ViewCamera::look_at(eye, looked_at, 55f64.to_radians(), W as f64 / H as f64);
    let out = OffscreenTarget::new(&gpu, W, H).unwrap();
    let draw = |view: &mut OperatorView, panels: Vec<OverlayPanel>| {
        let overlays = Overlays {
            panels,
            ..Overlays::from_scene(&scene, None)
        };
        view.render(&source, &overlays, CloudStyle::Surface, &[out.eye(camera)])
            .unwrap();
        out.read_rgba().unwrap()
    };
    // In front of the table, 40 % of the way from the eye to what it looks at.
    let front = facing(&mut view, &texture, eye + 0.4 * (looked_at - eye), eye);
    let rgba = draw(&mut view, vec![front]);
    for (uv, want) in [([0.25, 0.5], [255, 0, 0]), ([0.75, 0.5], [0, 0, 255])] {
        let p = front.point(uv);
        let got = rgb(&rgba, pixel(&camera, &p));
        assert!(
            got.iter().zip(want).all(|(g, w)| g.abs_diff(w) < 8),
            "at uv {uv:?}: {got:?}, the texture has {want:?}"
        );
        // The ray from the eye through that point meets the panel there.
        let (hit, distance) = front
            .hit(&eye.coords, &(p - eye.coords))
            .expect("the ray through the panel hits it");
        assert!(
            (hit[0] - uv[0]).abs() < 1e-9 && (hit[1] - uv[1]).abs() < 1e-9,
            "{hit:?}"
        );
        assert!((distance - (p - eye.coords).norm()).abs() < 1e-9);
    }
    // Beside the panel the ray misses, and so does one from behind it.
    let beside = front.point([1.3, 0.5]);
    assert!(front.hit(&eye.coords, &(beside - eye.coords)).is_none());
    let behind = front.point([0.5, 0.5]) * 2.0 - eye.coords;
    assert!(front.hit(&behind, &(eye.coords - behind)).is_none());
    // Under the table top (the cloud's surface is nearer): hidden, the table shows.
    let plain = draw(&mut view, Vec::new());
    let under = facing(
        &mut view,
        &texture,
        looked_at + 0.3 * (looked_at - eye),
        eye,
    );
    let rgba = draw(&mut view, vec![under]);
    let at = pixel(&camera, &under.point([0.25, 0.5]));
    assert_eq!(
        rgb(&rgba, at),
        rgb(&plain, at),
        "the hidden panel shows through"
    );
}
