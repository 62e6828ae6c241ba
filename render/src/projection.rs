//! Cameras and projections. Every camera is an optical frame (x right, y down, z
//! forward); projections map it to wgpu clip space with reversed, infinite-far Z
//! (`z_ndc = near / z`), so depth precision is best where the robot works.

use nalgebra::{Isometry3, Matrix4, Point3, Rotation3, Vector3};
use vril_sim::CameraIntrinsics;

/// Near clipping distance of every view (m).
pub const NEAR_M: f64 = 0.02;

/// An off-axis viewing frustum by the tangents of its four half-angles, as OpenXR
/// reports an eye's field of view. Left and down are negative for a centred view.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frustum {
    /// tan of the angle to the left edge (negative when the edge is left of the axis).
    pub tan_left: f64,
    /// tan of the angle to the right edge.
    pub tan_right: f64,
    /// tan of the angle to the top edge (positive when above the axis).
    pub tan_up: f64,
    /// tan of the angle to the bottom edge (negative when below).
    pub tan_down: f64,
}

impl Frustum {
    /// A centred frustum with this vertical field of view (rad) and aspect (w / h).
    pub fn symmetric(fov_y: f64, aspect: f64) -> Self {
        let t = (fov_y / 2.0).tan();
        Self {
            tan_left: -t * aspect,
            tan_right: t * aspect,
            tan_up: t,
            tan_down: -t,
        }
    }

    /// From OpenXR's `XrFovf` angles (rad; left and down negative for a centred eye).
    pub fn from_openxr_angles(left: f64, right: f64, up: f64, down: f64) -> Self {
        Self {
            tan_left: left.tan(),
            tan_right: right.tan(),
            tan_up: up.tan(),
            tan_down: down.tan(),
        }
    }

    /// The frustum of a pinhole camera's image.
    pub fn from_intrinsics(k: &CameraIntrinsics) -> Self {
        Self {
            tan_left: -k.cx / k.fx,
            tan_right: (f64::from(k.width) - k.cx) / k.fx,
            tan_up: k.cy / k.fy,
            tan_down: -(f64::from(k.height) - k.cy) / k.fy,
        }
    }

    /// The pinhole intrinsics of this frustum on a `width` x `height` image.
    pub fn intrinsics(&self, width: u32, height: u32) -> CameraIntrinsics {
        let w = f64::from(width);
        let h = f64::from(height);
        let fx = w / (self.tan_right - self.tan_left);
        let fy = h / (self.tan_up - self.tan_down);
        CameraIntrinsics {
            width,
            height,
            fx,
            fy,
            cx: -self.tan_left * fx,
            cy: self.tan_up * fy,
            min_depth_m: NEAR_M,
            max_depth_m: 1.0e3,
            rate_hz: 0.0,
        }
    }

    /// `clip_from_view` for an optical view frame, reversed infinite Z.
    pub fn clip_from_view(&self) -> Matrix4<f64> {
        let (l, r, u, d) = (self.tan_left, self.tan_right, self.tan_up, self.tan_down);
        // x_ndc = (2 x/z - (r + l)) / (r - l); y_ndc = (2 (-y/z) - (u + d)) / (u - d).
        Matrix4::new(
            2.0 / (r - l),
            0.0,
            -(r + l) / (r - l),
            0.0,
            0.0,
            -2.0 / (u - d),
            -(u + d) / (u - d),
            0.0,
            0.0,
            0.0,
            0.0,
            NEAR_M,
            0.0,
            0.0,
            1.0,
            0.0,
        )
    }
}

/// A camera that draws a view: its pose and frustum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ViewCamera {
    /// Pose of the optical frame in the world.
    pub world_from_view: Isometry3<f64>,
    /// Its frustum.
    pub frustum: Frustum,
}

impl ViewCamera {
    /// The camera of an image with these intrinsics.
    pub fn from_intrinsics(world_from_view: Isometry3<f64>, k: &CameraIntrinsics) -> Self {
        Self {
            world_from_view,
            frustum: Frustum::from_intrinsics(k),
        }
    }

    /// A camera at `eye_world` looking at `target_world`, with world Z up on screen.
    pub fn look_at(
        eye_world: Point3<f64>,
        target_world: Point3<f64>,
        fov_y: f64,
        aspect: f64,
    ) -> Self {
        Self {
            world_from_view: world_from_optical_look_at(eye_world, target_world),
            frustum: Frustum::symmetric(fov_y, aspect),
        }
    }

    /// `clip_from_world` in f32 for the GPU.
    pub fn clip_from_world(&self) -> Matrix4<f32> {
        (self.frustum.clip_from_view() * self.world_from_view.inverse().to_homogeneous())
            .cast::<f32>()
    }
}

/// Optical frame (z forward, y down) at `eye` looking at `target`, with world Z up.
pub fn world_from_optical_look_at(eye: Point3<f64>, target: Point3<f64>) -> Isometry3<f64> {
    let z = (target - eye).normalize();
    let up = Vector3::z();
    // A view straight down or up has no defined roll: pick world x as "up" on screen.
    let x = if z.cross(&up).norm() < 1e-6 {
        z.cross(&Vector3::x()).normalize()
    } else {
        z.cross(&up).normalize()
    };
    let y = z.cross(&x);
    let r = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::from_columns(&[x, y, z]));
    Isometry3::from_parts(eye.coords.into(), r.into())
}

/// The rotation from an OpenXR view frame (x right, y up, z backward) to the optical
/// frame: `world_from_optical = world_from_openxr_view * openxr_from_optical()`.
pub fn openxr_from_optical() -> Isometry3<f64> {
    Isometry3::rotation(Vector3::x() * std::f64::consts::PI)
}

/// Pixel position (continuous; pixel `(i, j)` spans `[i, i + 1) x [j, j + 1)`) and
/// depth of a camera-frame point; `None` behind the camera.
pub fn project(k: &CameraIntrinsics, p_camera: &Point3<f64>) -> Option<(f64, f64, f64)> {
    if p_camera.z <= 0.0 {
        return None;
    }
    Some((
        k.fx * p_camera.x / p_camera.z + k.cx,
        k.fy * p_camera.y / p_camera.z + k.cy,
        p_camera.z,
    ))
}

/// The camera-frame point at pixel position `(u, v)` and depth `depth_m`.
pub fn unproject(k: &CameraIntrinsics, u: f64, v: f64, depth_m: f64) -> Point3<f64> {
    Point3::new(
        (u - k.cx) / k.fx * depth_m,
        (v - k.cy) / k.fy * depth_m,
        depth_m,
    )
}
