//! The head's RGB-D camera: intrinsics modelled on the Primesense Carmine 1.09 and the
//! pose of its optical frame (x right, y down, z forward) in the world.

use nalgebra::Isometry3;

/// Pinhole intrinsics and range of a depth camera.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraIntrinsics {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length in pixels, x.
    pub fx: f64,
    /// Focal length in pixels, y.
    pub fy: f64,
    /// Principal point, x (pixels).
    pub cx: f64,
    /// Principal point, y (pixels).
    pub cy: f64,
    /// Nearest depth returned (m).
    pub min_depth_m: f64,
    /// Farthest depth returned (m).
    pub max_depth_m: f64,
    /// Frame rate (Hz).
    pub rate_hz: f64,
}

impl CameraIntrinsics {
    /// Primesense Carmine 1.09: 640x480, 57 degrees horizontal field of view, square
    /// pixels, 30 Hz, depth about 0.35..5 m.
    pub fn carmine_1_09() -> Self {
        let width = 640;
        let height = 480;
        let fx = (f64::from(width) / 2.0) / (57f64.to_radians() / 2.0).tan();
        Self {
            width,
            height,
            fx,
            fy: fx,
            cx: f64::from(width) / 2.0,
            cy: f64::from(height) / 2.0,
            min_depth_m: 0.35,
            max_depth_m: 5.0,
            rate_hz: 30.0,
        }
    }

    /// The same camera at another resolution (same field of view).
    pub fn scaled(&self, width: u32, height: u32) -> Self {
        let sx = f64::from(width) / f64::from(self.width);
        let sy = f64::from(height) / f64::from(self.height);
        Self {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
            ..*self
        }
    }

    /// Horizontal field of view in radians.
    pub fn horizontal_fov(&self) -> f64 {
        2.0 * (f64::from(self.width) / 2.0 / self.fx).atan()
    }
}

/// The head camera at one instant.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HeadCamera {
    /// Pose of the optical frame in the world.
    pub world_from_camera: Isometry3<f64>,
    /// Intrinsics.
    pub intrinsics: CameraIntrinsics,
}
