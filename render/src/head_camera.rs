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
        let intrinsics = vril_sim::CameraIntrinsics::carmine_1_09()
            .scaled(POLICY_FRAME_WIDTH, POLICY_FRAME_HEIGHT);
        Ok(Self {
            renderer: SceneRenderer::new(gpu),
            target: RgbdTarget::new(gpu, intrinsics)?,
            noise,
            frame: RgbdFrame::default(),
        })
    }
}

impl vril_sim::observation::Camera for PolicyCamera {
    fn capture(&mut self, scene: &vril_sim::Scene) -> Result<CameraFrame, SimError> {
        let intrinsics = scene
            .head_camera
            .intrinsics
            .scaled(POLICY_FRAME_WIDTH, POLICY_FRAME_HEIGHT);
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
