//! The head camera as the policy sees it: the [`vril_sim::observation::Camera`] that
//! renders a scene snapshot into the 160x120 RGB-D frame of an
//! [`vril_sim::observation::Observation`], optionally through the structured-light
//! noise model.

use vril_sim::SimError;
use vril_sim::observation::{CameraFrame, POLICY_FRAME_HEIGHT, POLICY_FRAME_WIDTH};

use crate::{Gpu, RenderError, RgbdFrame, RgbdTarget, SceneRenderer, SensorNoise};

/// Renders the head camera's policy frames (160x120, rendered directly: see
/// ARCHITECTURE.md's decisions).
pub struct PolicyCamera {
    renderer: SceneRenderer,
    target: RgbdTarget,
    noise: Option<SensorNoise>,
    frame: RgbdFrame,
}

impl PolicyCamera {
    /// A camera on `gpu`; `noise`, when given, is applied to every depth frame.
    pub fn new(gpu: &Gpu, noise: Option<SensorNoise>) -> Result<Self, RenderError> {
        Self::with_size(gpu, noise, POLICY_FRAME_WIDTH, POLICY_FRAME_HEIGHT)
    }

    /// The same head camera at another resolution (the Carmine's 640x480 for recording
    /// at 30 Hz; only 160x120 frames go into an `Observation`).
    pub fn with_size(
        gpu: &Gpu,
        noise: Option<SensorNoise>,
        width: u32,
        height: u32,
    ) -> Result<Self, RenderError> {
        let intrinsics = vril_sim::CameraIntrinsics::carmine_1_09().scaled(width, height);
        Ok(Self {
            renderer: SceneRenderer::new(gpu),
            target: RgbdTarget::new(gpu, intrinsics)?,
            noise,
            frame: RgbdFrame::default(),
        })
    }

    /// Width and height of the frames.
    pub fn size(&self) -> (u32, u32) {
        self.target.size()
    }
}

impl vril_sim::observation::Camera for PolicyCamera {
    fn capture(&mut self, scene: &vril_sim::Scene) -> Result<CameraFrame, SimError> {
        let (w, h) = self.target.size();
        let intrinsics = scene.head_camera.intrinsics.scaled(w, h);
        self.renderer.upload(scene);
        self.renderer
            .render(&mut self.target, &scene.head_camera.world_from_camera);
        self.target
            .read_into(&mut self.frame)
            .map_err(|e| SimError::Camera(e.to_string()))?;
        if let Some(noise) = &self.noise {
            noise.apply(&mut self.frame, &intrinsics, scene.tick);
        }
        CameraFrame::new(
            self.frame.width,
            self.frame.height,
            self.frame.rgb.clone(),
            self.frame.depth_m.clone(),
        )
    }
}
