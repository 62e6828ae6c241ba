//! vril-sim owns the physics of vril: a rapier world with a PR2-like robot loaded from
//! `assets/pr2_like.urdf` as multibodies, its 1 kHz Jacobian-transpose torque controller
//! with exact gravity compensation, the safety governor between every input and that
//! controller, the 10 Hz target interface (gripper target pose and open/close, gripper
//! points `p_t` and their history, the recorded control `u_t`), the head camera's pose
//! and intrinsics, and (with later issues) the tasks and scripted operators. It knows
//! nothing of pixels or tensors: the renderer reads plain-data snapshots.
//!
//! Conventions: SI units, radians, Z up, x forward from the robot base. Simulation time
//! is a count of 1 kHz physics ticks; the same inputs give bit-identical trajectories.

/// rapier, re-exported for callers that inspect the physics state.
pub use rapier3d;

pub mod camera;
pub mod control;
pub mod controller;
pub mod convert;
pub mod floor;
pub mod governor;
pub mod kinematics;
mod memo;
pub mod motion;
pub mod observation;
pub mod operator;
pub mod policy;
pub mod robot;
pub mod scene;
pub mod tasks;
pub mod urdf;
pub mod verdicts;
pub mod workspace;
pub mod world;

pub use camera::{CameraIntrinsics, HeadCamera};
pub use control::{CONTROL_PERIOD_S, Control, compute_control, integrate_control};
pub use controller::ControllerConfig;
pub use governor::{GovernorConfig, GovernorStats, Interventions};
pub use kinematics::{ARM_DOF, Arm, ArmKinematics, ArmVector};
pub use robot::{GripperPoints, Robot, RobotConfig};
pub use scene::Scene;
pub use world::{BodyKind, ClothSpec, ObjectId, ObjectPart, StepProfile, World, WorldConfig};

use kinematics::Arm as ArmName;

/// The robot description shipped with vril (`assets/pr2_like.urdf`).
pub const PR2_LIKE_URDF: &str = include_str!("../../assets/pr2_like.urdf");

/// Errors of the simulation. Each names the thing that was wrong.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The robot description could not be read.
    #[error("robot description {file}: {msg}")]
    Urdf {
        /// File or robot name.
        file: String,
        /// What was wrong.
        msg: String,
    },
    /// A target given to the robot was rejected before it reached the controller.
    #[error("{arm:?} arm target rejected: {msg}")]
    InvalidTarget {
        /// Which arm.
        arm: ArmName,
        /// What was wrong.
        msg: String,
    },
    /// A head command was rejected.
    #[error("head command rejected: {0}")]
    InvalidHeadCommand(String),
    /// A configuration value is out of range.
    #[error("configuration: {0}")]
    Config(String),
    /// The physics engine refused a construction (a rapier invariant).
    #[error("building the physics model: {0}")]
    Build(String),
    /// An observation's parts have the wrong shape or values.
    #[error("observation: {0}")]
    Observation(String),
    /// The camera could not produce a frame.
    #[error("camera: {0}")]
    Camera(String),
    /// A policy failed to produce a control, or produced one that is not finite.
    #[error("policy at tick {tick}: {msg}")]
    Policy {
        /// The 10 Hz tick.
        tick: u32,
        /// What went wrong.
        msg: String,
    },
    /// A snapshot could not be written or read.
    #[error("snapshot: {0}")]
    Snapshot(String),
    /// An I/O error on a named file.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The error.
        source: std::io::Error,
    },
}
