//! Kinematics of one 7-DoF arm, derived from the robot description: forward kinematics
//! of the tool frame, its geometric Jacobian, and damped-least-squares inverse kinematics
//! (used to place the arm at a start pose; the running robot is driven by torques only).
//!
//! Everything here is in the robot's base frame (`base_footprint`), f64.

use nalgebra::{Isometry3, Matrix6, SMatrix, Translation3, UnitQuaternion, Vector3, Vector6};

use crate::SimError;
use crate::urdf::{JointKind, RobotDescription};

/// Number of arm joints.
pub const ARM_DOF: usize = 7;

/// Joint-space vector of one arm.
pub type ArmVector = SMatrix<f64, ARM_DOF, 1>;

/// Index of the elbow flex joint in [`ARM_JOINTS`].
pub const ELBOW: usize = 3;
/// Index of the wrist flex joint in [`ARM_JOINTS`].
pub const WRIST: usize = 5;

/// Geometric Jacobian of the tool point: rows 0..3 linear, 3..6 angular, base frame.
pub type ArmJacobian = SMatrix<f64, 6, ARM_DOF>;

/// Which arm.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Arm {
    /// The right arm (y < 0), the one the operator drives.
    Right,
    /// The left arm (y > 0).
    Left,
}

impl Arm {
    /// URDF name prefix of this arm's links and joints.
    pub fn prefix(self) -> &'static str {
        match self {
            Arm::Right => "r_",
            Arm::Left => "l_",
        }
    }

    /// Both arms.
    pub const BOTH: [Arm; 2] = [Arm::Right, Arm::Left];
}

/// URDF names of the seven arm joints (without the side prefix), shoulder first.
pub const ARM_JOINTS: [&str; ARM_DOF] = [
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "upper_arm_roll_joint",
    "elbow_flex_joint",
    "forearm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
];

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct Segment {
    /// Fixed transform from the previous joint frame (or the base) to this joint's frame.
    prev_from_joint: Isometry3<f64>,
    axis: Vector3<f64>,
}

/// Limits and effort of one arm joint.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct JointSpec {
    /// Position limits in rad; `None` for continuous joints.
    pub limits: Option<(f64, f64)>,
    /// Torque limit in N m.
    pub effort: f64,
    /// Velocity limit in rad/s.
    pub velocity: f64,
}

/// Forward/inverse kinematics of one arm from base to tool frame.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ArmKinematics {
    arm: Arm,
    segments: Vec<Segment>,
    last_from_tool: Isometry3<f64>,
    /// Joint specs, shoulder first.
    pub joints: [JointSpec; ARM_DOF],
}

impl ArmKinematics {
    /// Builds the chain `base_footprint -> <side>gripper_tool_frame` from the description.
    /// Joints listed in `frozen` (name, value) are treated as fixed at that value.
    pub fn new(
        desc: &RobotDescription,
        arm: Arm,
        frozen: &[(&str, f64)],
    ) -> Result<Self, SimError> {
        let p = arm.prefix();
        let tip = format!("{p}gripper_tool_frame");
        let chain = desc.chain("base_footprint", &tip)?;
        let mut segments = Vec::new();
        let mut acc = Isometry3::identity();
        let mut joints = Vec::new();
        for j in chain {
            let frozen_value = frozen.iter().find(|(n, _)| *n == j.name).map(|(_, v)| *v);
            let movable = j.kind != JointKind::Fixed && frozen_value.is_none();
            if movable {
                let idx = ARM_JOINTS.iter().position(|n| format!("{p}{n}") == j.name);
                if idx != Some(joints.len()) {
                    return Err(SimError::Urdf {
                        file: desc.name.clone(),
                        msg: format!(
                            "unexpected movable joint {} in the {arm:?} arm chain",
                            j.name
                        ),
                    });
                }
                segments.push(Segment {
                    prev_from_joint: acc * j.parent_from_joint,
                    axis: j.axis,
                });
                joints.push(JointSpec {
                    limits: j.limits,
                    effort: j.effort,
                    velocity: j.velocity,
                });
                acc = Isometry3::identity();
            } else {
                acc *= j.parent_from_joint
                    * joint_motion(j.kind, &j.axis, frozen_value.unwrap_or(0.0));
            }
        }
        let joints: [JointSpec; ARM_DOF] = joints.try_into().map_err(|_| SimError::Urdf {
            file: desc.name.clone(),
            msg: format!("the {arm:?} arm chain does not have {ARM_DOF} movable joints"),
        })?;
        Ok(Self {
            arm,
            segments,
            last_from_tool: acc,
            joints,
        })
    }

    /// Which arm this is.
    pub fn arm(&self) -> Arm {
        self.arm
    }

    /// `base_from_tool` for joint positions `q`.
    pub fn forward(&self, q: &ArmVector) -> Isometry3<f64> {
        let mut t = Isometry3::identity();
        for (s, &qi) in self.segments.iter().zip(q.iter()) {
            t *= s.prev_from_joint * revolute(&s.axis, qi);
        }
        t * self.last_from_tool
    }

    /// Tool pose and the geometric Jacobian of the tool point at `q`.
    pub fn jacobian(&self, q: &ArmVector) -> (Isometry3<f64>, ArmJacobian) {
        let (tool, axes) = self.joint_axes(q);
        (tool, tool_jacobian(&tool, &axes))
    }

    /// Tool pose, the joints' origins and axes (base frame) at `q`: one pass of the
    /// forward kinematics for everything the controller needs.
    fn joint_axes(&self, q: &ArmVector) -> (Isometry3<f64>, JointAxes) {
        let mut t = Isometry3::identity();
        let mut axes = [(Vector3::zeros(), Vector3::zeros()); ARM_DOF];
        for (i, (s, &qi)) in self.segments.iter().zip(q.iter()).enumerate() {
            t *= s.prev_from_joint;
            axes[i] = (t.translation.vector, t.rotation * s.axis);
            t *= revolute(&s.axis, qi);
        }
        (t * self.last_from_tool, axes)
    }

    /// What the controller reads of the arm at `q`, from one pass of the forward
    /// kinematics: the tool pose, its Jacobian, and the elbow's height gradient and drop
    /// (see [`ArmKinematics::elbow_height_gradient`]).
    pub fn controller_terms(&self, q: &ArmVector) -> (Isometry3<f64>, ArmJacobian, ArmVector, f64) {
        let (tool, axes) = self.joint_axes(q);
        let (g, drop) = elbow_terms(&axes);
        (tool, tool_jacobian(&tool, &axes), g, drop)
    }

    /// Positions of the seven joint origins (base frame) at `q`, shoulder first.
    pub fn joint_origins(&self, q: &ArmVector) -> [Vector3<f64>; ARM_DOF] {
        self.joint_axes(q).1.map(|(origin, _)| origin)
    }

    /// Gradient of the elbow's height with respect to the joint positions (m/rad): how
    /// much each joint above the elbow raises it; and how far the elbow hangs below the
    /// wrist (m, negative when above).
    pub fn elbow_height_gradient(&self, q: &ArmVector) -> (ArmVector, f64) {
        elbow_terms(&self.joint_axes(q).1)
    }

    /// Clamps `q` into the joint limits.
    pub fn clamp_to_limits(&self, q: &mut ArmVector) {
        for (qi, spec) in q.iter_mut().zip(self.joints.iter()) {
            if let Some((lo, hi)) = spec.limits {
                *qi = qi.clamp(lo, hi);
            }
        }
    }

    /// Damped-least-squares inverse kinematics from `seed`, respecting joint limits.
    /// Returns the joint positions and the remaining (position, angle) error.
    pub fn inverse(
        &self,
        base_from_tool: &Isometry3<f64>,
        seed: &ArmVector,
        iterations: usize,
    ) -> (ArmVector, f64, f64) {
        let mut q = *seed;
        self.clamp_to_limits(&mut q);
        let lambda2 = 1e-4;
        for _ in 0..iterations {
            let (tool, j) = self.jacobian(&q);
            let e = pose_error(&tool, base_from_tool);
            if e.fixed_rows::<3>(0).norm() < 1e-6 && e.fixed_rows::<3>(3).norm() < 1e-6 {
                break;
            }
            let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * lambda2;
            let Some(inv) = jjt.try_inverse() else { break };
            let j_pinv = j.transpose() * inv;
            // Null-space motion toward the middle of the joint ranges keeps the solution
            // away from limits (the controller's rest posture comes from here).
            let mut centre = ArmVector::zeros();
            for (i, spec) in self.joints.iter().enumerate() {
                if let Some((lo, hi)) = spec.limits {
                    centre[i] = 0.1 * ((lo + hi) / 2.0 - q[i]) / (hi - lo).max(1e-3);
                }
            }
            let null = centre - j_pinv * (j * centre);
            let dq = j_pinv * e + null;
            let step = dq.amax();
            let scale = if step > 0.2 { 0.2 / step } else { 1.0 };
            q += dq * scale;
            self.clamp_to_limits(&mut q);
        }
        let e = pose_error(&self.forward(&q), base_from_tool);
        (q, e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm())
    }
}

/// Each joint's origin and axis in the base frame, shoulder first.
type JointAxes = [(Vector3<f64>, Vector3<f64>); ARM_DOF];

/// The geometric Jacobian of the tool point from the joints' origins and axes.
fn tool_jacobian(tool: &Isometry3<f64>, axes: &JointAxes) -> ArmJacobian {
    let p = tool.translation.vector;
    let mut j = ArmJacobian::zeros();
    for (i, (o, a)) in axes.iter().enumerate() {
        let lin = a.cross(&(p - o));
        j.fixed_view_mut::<3, 1>(0, i).copy_from(&lin);
        j.fixed_view_mut::<3, 1>(3, i).copy_from(a);
    }
    j
}

/// The elbow's height gradient and how far it hangs below the wrist, from the joints'
/// origins and axes.
fn elbow_terms(axes: &JointAxes) -> (ArmVector, f64) {
    let elbow = axes[ELBOW].0;
    let mut g = ArmVector::zeros();
    for (i, (o, a)) in axes.iter().enumerate().take(ELBOW) {
        g[i] = a.cross(&(elbow - o)).z;
    }
    (g, axes[WRIST].0.z - elbow.z)
}

/// 6-D error `(position, rotation vector)` that takes `actual` to `target`, base frame.
pub fn pose_error(actual: &Isometry3<f64>, target: &Isometry3<f64>) -> Vector6<f64> {
    let dp = target.translation.vector - actual.translation.vector;
    let dr = (target.rotation * actual.rotation.inverse()).scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
}

fn revolute(axis: &Vector3<f64>, angle: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_scaled_axis(axis * angle),
    )
}

/// Motion of a joint of `kind` at `value` (used for frozen joints).
pub(crate) fn joint_motion(kind: JointKind, axis: &Vector3<f64>, value: f64) -> Isometry3<f64> {
    match kind {
        JointKind::Fixed => Isometry3::identity(),
        JointKind::Prismatic => {
            Isometry3::from_parts(Translation3::from(axis * value), UnitQuaternion::identity())
        }
        JointKind::Revolute | JointKind::Continuous => revolute(axis, value),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PR2_LIKE_URDF;

    fn kin(arm: Arm) -> ArmKinematics {
        let desc = RobotDescription::parse(PR2_LIKE_URDF, "embedded").unwrap();
        ArmKinematics::new(&desc, arm, &[("torso_lift_joint", 0.15)]).unwrap()
    }

    #[test]
    fn zero_configuration_matches_the_pr2_link_lengths() {
        // Torso at (-0.05, 0, 0.79 + 0.15); shoulder pan 0.188 m to the side; then
        // 0.1 + 0.4 + 0.321 + 0.18 m straight forward to the tool point.
        for (arm, y) in [(Arm::Right, -0.188), (Arm::Left, 0.188)] {
            let tool = kin(arm).forward(&ArmVector::zeros());
            let expect = Vector3::new(-0.05 + 0.1 + 0.4 + 0.321 + 0.18, y, 0.94);
            assert!(
                (tool.translation.vector - expect).norm() < 1e-9,
                "{arm:?}: {:?}",
                tool.translation.vector
            );
            assert!(tool.rotation.angle() < 1e-9);
        }
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let k = kin(Arm::Right);
        let q = ArmVector::from_column_slice(&[-0.4, 0.3, -1.0, -1.2, 0.5, -0.9, 0.7]);
        let (tool, j) = k.jacobian(&q);
        let h = 1e-6;
        for i in 0..ARM_DOF {
            let mut q2 = q;
            q2[i] += h;
            let d = pose_error(&tool, &k.forward(&q2)) / h;
            assert!(
                (d - j.column(i)).norm() < 1e-4,
                "column {i}: {d:?} vs {:?}",
                j.column(i)
            );
        }
    }

    #[test]
    fn inverse_kinematics_finds_a_reachable_pose_within_limits() {
        let k = kin(Arm::Right);
        let q_true = ArmVector::from_column_slice(&[-0.5, 0.2, -1.2, -1.5, -1.0, -1.0, 0.4]);
        let target = k.forward(&q_true);
        let (q, dp, dr) = k.inverse(
            &target,
            &ArmVector::from_column_slice(&[0.0, 0.3, -0.5, -1.0, 0.0, -1.0, 0.0]),
            500,
        );
        assert!(dp < 1e-5 && dr < 1e-5, "IK error {dp} m {dr} rad");
        for (i, s) in k.joints.iter().enumerate() {
            if let Some((lo, hi)) = s.limits {
                assert!(q[i] >= lo - 1e-12 && q[i] <= hi + 1e-12);
            }
        }
    }
}
