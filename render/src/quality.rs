//! How well the operator's surface shows the world: holes (pixels where the true scene
//! shows a surface the head camera saw but the reconstruction shows background) and
//! PSNR of colour on those pixels, measured from a free viewpoint.

use nalgebra::{Isometry3, Point3};
use vril_sim::CameraIntrinsics;

use crate::projection::{project, unproject};
use crate::target::RgbdFrame;

/// Holes and colour error of one reconstruction against the truth.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HoleReport {
    /// Pixels where the truth shows a surface the head camera saw.
    pub seen_pixels: usize,
    /// Those of them the reconstruction left empty.
    pub holes: usize,
    /// `holes / seen_pixels` (0 when nothing was seen).
    pub hole_fraction: f64,
    /// PSNR (dB) of the reconstruction's colour against the truth on seen pixels.
    pub psnr_db: f64,
}

/// Compares a reconstruction (`recon_rgba`, alpha 0 where empty) with the truth frame
/// rendered from the same view (`truth`, intrinsics `truth_k`, pose `world_from_truth`),
/// counting only truth pixels whose surface point the head camera saw (its depth at
/// the point's pixel matches within 1 cm + 1 %).
pub fn hole_report(
    truth: &RgbdFrame,
    truth_k: &CameraIntrinsics,
    world_from_truth: &Isometry3<f64>,
    head: &RgbdFrame,
    head_k: &CameraIntrinsics,
    world_from_head: &Isometry3<f64>,
    recon_rgba: &[u8],
) -> HoleReport {
    let head_from_truth = world_from_head.inverse() * world_from_truth;
    let (mut seen, mut holes, mut sq_err, mut n_err) = (0usize, 0usize, 0f64, 0usize);
    for y in 0..truth.height {
        for x in 0..truth.width {
            let i = (y * truth.width + x) as usize;
            let d = f64::from(truth.depth_m[i]);
            if d <= 0.0 {
                continue;
            }
            let p_truth = unproject(truth_k, f64::from(x) + 0.5, f64::from(y) + 0.5, d);
            let p_head: Point3<f64> = head_from_truth * p_truth;
            let Some((u, v, z)) = project(head_k, &p_head) else {
                continue;
            };
            if u < 0.0 || v < 0.0 || u >= f64::from(head.width) || v >= f64::from(head.height) {
                continue;
            }
            let dh = f64::from(head.depth(u as u32, v as u32));
            if dh <= 0.0 || (dh - z).abs() > 0.01 + 0.01 * z {
                continue;
            }
            seen += 1;
            if recon_rgba.get(i * 4 + 3).copied().unwrap_or(0) == 0 {
                holes += 1;
            } else {
                for c in 0..3 {
                    let e = f64::from(recon_rgba[i * 4 + c]) - f64::from(truth.rgb[i * 3 + c]);
                    sq_err += e * e;
                    n_err += 1;
                }
            }
        }
    }
    let mse = if n_err > 0 {
        sq_err / n_err as f64
    } else {
        0.0
    };
    HoleReport {
        seen_pixels: seen,
        holes,
        hole_fraction: if seen > 0 {
            holes as f64 / seen as f64
        } else {
            0.0
        },
        psnr_db: if mse > 0.0 {
            10.0 * (255.0f64 * 255.0 / mse).log10()
        } else {
            f64::INFINITY
        },
    }
}

/// Measures holes from free viewpoints: owns a ground-truth RGB-D target and a
/// reconstruction target of one size, reused for every viewpoint.
pub struct HoleProbe {
    truth: crate::RgbdTarget,
    recon: crate::OffscreenTarget,
    k: CameraIntrinsics,
}

impl HoleProbe {
    /// A probe of `width` x `height` pixels with the given frustum.
    pub fn new(
        gpu: &crate::Gpu,
        width: u32,
        height: u32,
        frustum: &crate::Frustum,
    ) -> Result<Self, crate::RenderError> {
        let k = frustum.intrinsics(width, height);
        Ok(Self {
            truth: crate::RgbdTarget::new(gpu, k)?,
            recon: crate::OffscreenTarget::new(gpu, width, height)?,
            k,
        })
    }

    /// Renders the truth (the scene last uploaded to `scene`) and the reconstruction
    /// of `source` (whose read-back frame is `head`) from `world_from_view`, without
    /// overlays, and compares them.
    pub fn measure(
        &mut self,
        scene: &mut crate::SceneRenderer,
        view: &mut crate::OperatorView,
        source: &crate::RgbdTarget,
        head: &RgbdFrame,
        world_from_view: &Isometry3<f64>,
        style: crate::CloudStyle,
    ) -> Result<HoleReport, crate::RenderError> {
        scene.render(&mut self.truth, world_from_view);
        let truth = self.truth.read()?;
        let camera = crate::ViewCamera::from_intrinsics(*world_from_view, &self.k);
        view.render(
            source,
            &crate::Overlays::none(),
            style,
            &[self.recon.eye(camera)],
        )?;
        let recon = self.recon.read_rgba()?;
        Ok(hole_report(
            &truth,
            &self.k,
            world_from_view,
            head,
            &source.intrinsics,
            &source.world_from_camera,
            &recon,
        ))
    }
}

/// The head camera moved by `translation_m` (camera frame) and turned by `yaw_rad`
/// (about its y axis) and `pitch_rad` (about its x axis).
pub fn offset_view(
    world_from_camera: &Isometry3<f64>,
    translation_m: nalgebra::Vector3<f64>,
    yaw_rad: f64,
    pitch_rad: f64,
) -> Isometry3<f64> {
    let r = nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::y_axis(), yaw_rad)
        * nalgebra::UnitQuaternion::from_axis_angle(&nalgebra::Vector3::x_axis(), pitch_rad);
    world_from_camera * Isometry3::from_parts(translation_m.into(), r)
}

/// Viewpoints at most 0.3 m and 20 degrees from the head camera (camera frame offsets
/// and yaw, pitch): the range the no-holes promise covers.
pub fn near_offsets() -> Vec<(nalgebra::Vector3<f64>, f64, f64)> {
    use nalgebra::Vector3 as V;
    let d = 20f64.to_radians();
    vec![
        (V::new(0.3, 0.0, 0.0), 0.0, 0.0),
        (V::new(-0.3, 0.0, 0.0), 0.0, 0.0),
        (V::new(0.0, 0.3, 0.0), 0.0, 0.0),
        (V::new(0.0, -0.3, 0.0), 0.0, 0.0),
        (V::new(0.0, 0.0, 0.3), 0.0, 0.0),
        (V::new(0.0, 0.0, -0.3), 0.0, 0.0),
        (V::zeros(), d, 0.0),
        (V::zeros(), 0.0, -d),
        (V::new(0.21, -0.21, 0.0), -d, 0.0),
        (V::new(-0.17, 0.17, 0.17), 0.0, d),
    ]
}

/// Farther viewpoints (0.6 m, 40 degrees), for the benchmark.
pub fn far_offsets() -> Vec<(nalgebra::Vector3<f64>, f64, f64)> {
    use nalgebra::Vector3 as V;
    let d = 40f64.to_radians();
    vec![
        (V::new(0.6, 0.0, 0.0), 0.0, 0.0),
        (V::new(0.0, -0.6, 0.0), 0.0, 0.0),
        (V::new(0.42, 0.0, 0.42), -d, 0.0),
        (V::new(0.0, -0.42, 0.0), 0.0, -d),
    ]
}
