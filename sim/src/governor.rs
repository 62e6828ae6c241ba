//! The safety governor: every gripper target passes through it before the controller sees
//! it. It rejects non-finite poses with an error (they never reach physics), clamps the
//! position to the arm's reachable workspace, and limits how far one 10 Hz target may move
//! from the previous one in translation and rotation. Each intervention is counted.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::SimError;
use crate::kinematics::Arm;
use crate::workspace::Workspace;

/// Limits of the governor.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct GovernorConfig {
    /// Largest translation of the target in one 10 Hz tick (m); 0.1 m = 1 m/s.
    pub max_translation_per_tick_m: f64,
    /// Largest rotation of the target in one 10 Hz tick (rad); 0.3 rad = 3 rad/s, below
    /// the PR2's wrist velocity limits.
    pub max_rotation_per_tick_rad: f64,
}

impl Default for GovernorConfig {
    fn default() -> Self {
        Self {
            max_translation_per_tick_m: 0.1,
            max_rotation_per_tick_rad: 0.3,
        }
    }
}

/// What the governor did to one target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Interventions {
    /// The position was outside the reachable workspace and was moved onto it.
    pub clamped_to_workspace: bool,
    /// The step from the previous target was longer than allowed and was shortened.
    pub limited_translation: bool,
    /// The rotation from the previous target was larger than allowed and was reduced.
    pub limited_rotation: bool,
}

impl Interventions {
    /// Whether anything was changed.
    pub fn any(&self) -> bool {
        self.clamped_to_workspace || self.limited_translation || self.limited_rotation
    }
}

/// Running counts of interventions, reported to the caller.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct GovernorStats {
    /// Targets accepted (possibly changed).
    pub accepted: u64,
    /// Targets rejected because a number was NaN or infinite.
    pub rejected_non_finite: u64,
    /// Targets moved onto the reachable workspace.
    pub clamped_to_workspace: u64,
    /// Targets whose translation step was limited.
    pub limited_translation: u64,
    /// Targets whose rotation step was limited.
    pub limited_rotation: u64,
}

impl GovernorStats {
    /// Total number of interventions (rejections included).
    pub fn interventions(&self) -> u64 {
        self.rejected_non_finite
            + self.clamped_to_workspace
            + self.limited_translation
            + self.limited_rotation
    }
}

/// The governor of one arm.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Governor {
    arm: Arm,
    config: GovernorConfig,
    workspace: Workspace,
    stats: GovernorStats,
}

impl Governor {
    /// A governor for `arm` over its reachable `workspace`.
    pub fn new(arm: Arm, config: GovernorConfig, workspace: Workspace) -> Self {
        Self {
            arm,
            config,
            workspace,
            stats: GovernorStats::default(),
        }
    }

    /// The reachable workspace it clamps to.
    pub fn workspace(&self) -> &Workspace {
        &self.workspace
    }

    /// Counts so far.
    pub fn stats(&self) -> GovernorStats {
        self.stats
    }

    /// Checks and limits `requested` given the previous accepted target. Returns the
    /// target the controller may use, or an error (and no change) for non-finite input.
    pub fn govern(
        &mut self,
        previous: &Isometry3<f64>,
        requested: &Isometry3<f64>,
    ) -> Result<(Isometry3<f64>, Interventions), SimError> {
        let t = requested.translation.vector;
        let q = requested.rotation.quaternion();
        let qn = q.norm();
        if !finite_pose(requested) || qn < 1e-6 {
            self.stats.rejected_non_finite += 1;
            return Err(SimError::InvalidTarget {
                arm: self.arm,
                msg: format!(
                    "target pose has non-finite or degenerate numbers: position {t:?}, quaternion {:?}",
                    q.coords
                ),
            });
        }
        let rotation = UnitQuaternion::new_normalize(Quaternion::from(q.coords));
        let mut out = Interventions::default();

        let mut position = self.workspace.clamp(&t);
        if position != t {
            out.clamped_to_workspace = true;
        }
        let step: Vector3<f64> = position - previous.translation.vector;
        let max_t = self.config.max_translation_per_tick_m;
        if step.norm() > max_t {
            position = previous.translation.vector + step * (max_t / step.norm());
            out.limited_translation = true;
        }
        let mut rot = rotation;
        let delta = rotation * previous.rotation.inverse();
        let angle = delta.angle();
        let max_r = self.config.max_rotation_per_tick_rad;
        if angle > max_r {
            rot = UnitQuaternion::from_scaled_axis(delta.scaled_axis() * (max_r / angle))
                * previous.rotation;
            out.limited_rotation = true;
        }
        self.stats.accepted += 1;
        self.stats.clamped_to_workspace += u64::from(out.clamped_to_workspace);
        self.stats.limited_translation += u64::from(out.limited_translation);
        self.stats.limited_rotation += u64::from(out.limited_rotation);
        Ok((
            Isometry3::from_parts(Translation3::from(position), rot),
            out,
        ))
    }
}

/// Whether every number of `pose` (position and quaternion) is finite.
pub(crate) fn finite_pose(pose: &Isometry3<f64>) -> bool {
    let t = pose.translation.vector;
    let q = pose.rotation.quaternion();
    t.iter().chain(q.coords.iter()).all(|x| x.is_finite())
}
