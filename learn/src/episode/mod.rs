//! One episode, one MCAP file: written while the episode runs ([`EpisodeWriter`]),
//! finalised atomically, read back sample by sample ([`read_episode`]).
//!
//! Topics (10 Hz, log time = tick x 100 ms): `/camera/rgb` and `/camera/depth`
//! (`foxglove.RawImage`, rgb8 and 32FC1 metres, 160x120), `/camera/calibration`
//! (`foxglove.CameraCalibration`), `/tf` (`foxglove.FrameTransforms`), `/target`
//! (`foxglove.PoseInFrame`), and vril's own ([`schema`], protobuf with descriptors):
//! `/vril/gripper_points`, `/vril/control`, `/vril/labels`, `/vril/governor`,
//! `/vril/control_source`, and at the end `/vril/final` (once) and `/vril/object_position`
//! (a tick each, for the tasks that have the label). Metadata records
//! `vril.episode` (the header) and `vril.outcome` (written at the end).

mod reader;
pub mod schema;
mod writer;

use std::collections::BTreeMap;

pub use reader::{EpisodeFile, Sample, parse_episode, read_episode};
pub use writer::{BASE_FRAME, CAMERA_FRAME, EpisodeWriter, TickRecord};

/// Suffix of a file still being written.
pub const PARTIAL_SUFFIX: &str = ".partial";
/// Head camera colour.
pub const TOPIC_RGB: &str = "/camera/rgb";
/// Head camera metric depth.
pub const TOPIC_DEPTH: &str = "/camera/depth";
/// Head camera intrinsics.
pub const TOPIC_CALIBRATION: &str = "/camera/calibration";
/// Robot and camera frames.
pub const TOPIC_TF: &str = "/tf";
/// The gripper target.
pub const TOPIC_TARGET: &str = "/target";
/// `p_{t-4:t}` and the gripper state.
pub const TOPIC_GRIPPER: &str = "/vril/gripper_points";
/// `u_t`.
pub const TOPIC_CONTROL: &str = "/vril/control";
/// Auxiliary labels.
pub const TOPIC_LABELS: &str = "/vril/labels";
/// Safety-governor counts.
pub const TOPIC_GOVERNOR: &str = "/vril/governor";
/// Who was in control.
pub const TOPIC_SOURCE: &str = "/vril/control_source";
/// Labels known at the end (`p_T`).
pub const TOPIC_FINAL: &str = "/vril/final";
/// The inferred object position (written at the end).
pub const TOPIC_OBJECT: &str = "/vril/object_position";
/// Name of the header metadata record.
pub const HEADER_METADATA: &str = "vril.episode";
/// Name of the outcome metadata record.
pub const OUTCOME_METADATA: &str = "vril.outcome";
/// Version of this layout, in every header.
pub const FORMAT_VERSION: u32 = 1;

/// Log time of a tick (ns).
pub fn tick_time_ns(tick: u32) -> u64 {
    u64::from(tick) * 100_000_000
}

/// The structured-light noise model an episode's depth went through.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseHeader {
    /// Model name (`structured-light`).
    pub model: String,
    /// Its seed.
    pub seed: u64,
    /// Its parameters, as configured.
    pub parameters: serde_json::Value,
}

/// The full-resolution head camera recorded beside the policy's frames (topics
/// `/camera_hd/rgb`, `/camera_hd/depth`, `/camera_hd/calibration`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HdCameraHeader {
    /// Width (pixels).
    pub width: u32,
    /// Height (pixels).
    pub height: u32,
    /// Frames per second.
    pub rate_hz: u32,
}

/// Full-resolution colour.
pub const TOPIC_HD_RGB: &str = "/camera_hd/rgb";
/// Full-resolution depth.
pub const TOPIC_HD_DEPTH: &str = "/camera_hd/depth";
/// Full-resolution intrinsics.
pub const TOPIC_HD_CALIBRATION: &str = "/camera_hd/calibration";

/// What an episode is and how to reproduce it (the `vril.episode` metadata record).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeHeader {
    /// [`FORMAT_VERSION`].
    pub format_version: u32,
    /// Task (command-line name).
    pub task: String,
    /// `train` or `test`.
    pub split: String,
    /// Initial-state seed.
    pub seed: u64,
    /// Who demonstrated: `scripted`, `person` or `policy`.
    pub operator: String,
    /// The initial state: object poses `(role, [x, y, z, qx, qy, qz, qw])`, base frame.
    pub initial_state: Vec<(String, [f64; 7])>,
    /// Camera frames' size.
    pub camera_width: u32,
    /// Camera frames' height.
    pub camera_height: u32,
    /// The depth noise model, if any.
    pub noise: Option<NoiseHeader>,
    /// The full-resolution camera recorded beside the policy's, if any.
    #[serde(default)]
    pub hd_camera: Option<HdCameraHeader>,
    /// vril's version.
    pub vril_version: String,
    /// The full configuration that made the episode (world, recording).
    pub config: serde_json::Value,
}

/// How an episode ended (the `vril.outcome` metadata record).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct EpisodeOutcome {
    /// The task's success test passed.
    pub success: bool,
    /// What the test measured.
    pub detail: String,
    /// Typical failures detected, by name.
    pub failures: Vec<String>,
    /// Ticks recorded.
    pub length_ticks: u32,
}

/// A serde struct as an MCAP metadata map: one entry per field, its value as JSON.
pub(crate) fn metadata_records(
    value: &impl serde::Serialize,
) -> Result<BTreeMap<String, String>, serde_json::Error> {
    let json = serde_json::to_value(value)?;
    let mut out = BTreeMap::new();
    if let serde_json::Value::Object(map) = json {
        for (k, v) in map {
            out.insert(k, serde_json::to_string(&v)?);
        }
    }
    Ok(out)
}

/// The inverse of [`metadata_records`].
pub(crate) fn from_metadata_records<T: serde::de::DeserializeOwned>(
    map: &BTreeMap<String, String>,
) -> Result<T, serde_json::Error> {
    let mut object = serde_json::Map::new();
    for (k, v) in map {
        object.insert(k.clone(), serde_json::from_str(v)?);
    }
    serde_json::from_value(serde_json::Value::Object(object))
}
