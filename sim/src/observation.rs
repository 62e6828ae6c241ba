//! What a policy sees, defined once: the [`Observation`] that episodes store, training
//! reads and evaluation feeds (paper section III-C): the head camera's RGB-D frame at
//! 160x120 as the renderer draws it, the history `p_{t-4:t}` of the three gripper points
//! (45 numbers, base frame), whether the gripper is closed, and the tick.
//!
//! vril-sim never makes pixels: a [`Camera`] (the renderer's head camera, in
//! vril-render) turns a [`crate::Scene`] into a [`CameraFrame`]. The observation holds
//! them as plain data, with their shapes checked when it is made, so every consumer can
//! rely on them.

use crate::SimError;

/// Width of the policy's camera frames (pixels).
pub const POLICY_FRAME_WIDTH: u32 = 160;
/// Height of the policy's camera frames (pixels).
pub const POLICY_FRAME_HEIGHT: u32 = 120;
/// Numbers in the gripper-point history: 5 ticks x 3 points x 3 coordinates.
pub const GRIPPER_HISTORY_LEN: usize = 45;

/// One RGB-D frame: 8-bit sRGB colour and metric depth, row-major from the top-left,
/// optical frame.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CameraFrame {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
    depth_m: Vec<f32>,
}

impl CameraFrame {
    /// A frame from its pixels: `rgb` holds `3 * width * height` bytes, `depth_m` one
    /// depth (m; 0 where the camera returned nothing) per pixel.
    pub fn new(width: u32, height: u32, rgb: Vec<u8>, depth_m: Vec<f32>) -> Result<Self, SimError> {
        let pixels = width as usize * height as usize;
        if pixels == 0 || rgb.len() != 3 * pixels || depth_m.len() != pixels {
            return Err(SimError::Observation(format!(
                "a {width}x{height} frame needs {} colour bytes and {pixels} depths, got {} and {}",
                3 * pixels,
                rgb.len(),
                depth_m.len()
            )));
        }
        // A branch-free pass first (it vectorises), the search only when it failed.
        let any_bad = depth_m
            .iter()
            .fold(false, |bad, d| bad | !(d.is_finite() & (*d >= 0.0)));
        if let Some(bad) = depth_m
            .iter()
            .find(|d| any_bad && (!d.is_finite() || **d < 0.0))
        {
            return Err(SimError::Observation(format!(
                "depth {bad} in a {width}x{height} frame (depths are finite and >= 0)"
            )));
        }
        Ok(Self {
            width,
            height,
            rgb,
            depth_m,
        })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// sRGB colour, 3 bytes a pixel.
    pub fn rgb(&self) -> &[u8] {
        &self.rgb
    }

    /// Metric depth (m), one a pixel; 0 where the camera returned nothing.
    pub fn depth_m(&self) -> &[f32] {
        &self.depth_m
    }
}

/// Turns the scene into the head camera's frame (implemented by the renderer).
pub trait Camera {
    /// The head camera's RGB-D frame of `scene`.
    fn capture(&mut self, scene: &crate::Scene) -> Result<CameraFrame, SimError>;
}

/// Everything a policy receives at one 10 Hz tick, and nothing else.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Observation {
    tick: u32,
    frame: CameraFrame,
    gripper_history: Vec<f64>,
    gripper_closed: bool,
}

impl Observation {
    /// An observation at `tick` (10 Hz ticks since the episode started). The frame must
    /// be the policy's 160x120 and the history 45 finite numbers, newest first (as
    /// [`crate::Robot::gripper_point_history`] gives them).
    pub fn new(
        tick: u32,
        frame: CameraFrame,
        gripper_history: &[f64],
        gripper_closed: bool,
    ) -> Result<Self, SimError> {
        if (frame.width, frame.height) != (POLICY_FRAME_WIDTH, POLICY_FRAME_HEIGHT) {
            return Err(SimError::Observation(format!(
                "policy frames are {POLICY_FRAME_WIDTH}x{POLICY_FRAME_HEIGHT}, got {}x{}",
                frame.width, frame.height
            )));
        }
        if gripper_history.len() != GRIPPER_HISTORY_LEN
            || gripper_history.iter().any(|x| !x.is_finite())
        {
            return Err(SimError::Observation(format!(
                "the gripper-point history is {GRIPPER_HISTORY_LEN} finite numbers, got {} ({} not finite)",
                gripper_history.len(),
                gripper_history.iter().filter(|x| !x.is_finite()).count()
            )));
        }
        Ok(Self {
            tick,
            frame,
            gripper_history: gripper_history.to_vec(),
            gripper_closed,
        })
    }

    /// 10 Hz ticks since the episode started.
    pub fn tick(&self) -> u32 {
        self.tick
    }

    /// The head camera's RGB-D frame.
    pub fn frame(&self) -> &CameraFrame {
        &self.frame
    }

    /// `p_{t-4:t}`: five ticks of the three gripper points (x, y, z each, base frame),
    /// newest first.
    pub fn gripper_history(&self) -> &[f64] {
        &self.gripper_history
    }

    /// The current gripper points `p_t` (the first 9 numbers of the history).
    pub fn gripper_points(&self) -> &[f64] {
        &self.gripper_history[..9]
    }

    /// Whether the gripper is closed.
    pub fn gripper_closed(&self) -> bool {
        self.gripper_closed
    }
}
