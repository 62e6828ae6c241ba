//! The 1 kHz Jacobian-transpose torque controller of one arm.
//!
//! `tau = J^T F + N tau_posture + tau_limits` (plus joint damping `-D q'` in the joints),
//! clamped to the joint torque limits and to the PR2's velocity-dependent effort bounds
//! (no effort in the direction of motion at the URDF velocity limit, braking past it),
//! with the Cartesian wrench `F = K e + C (v_ref - v)` from the 6-D error `e` between the
//! gripper's tool frame and its reference pose. Gravity is compensated exactly by the
//! simulation (the PR2's arms are spring-counterbalanced), so `F` is all the arm pushes
//! with: when the gripper is blocked, the force it exerts grows with the distance between
//! target and actual pose, `K e`, until a joint reaches its torque limit.
//!
//! The reference moves from the previous target to the new one over the 100 ms of a
//! control tick (linear in position, slerp in rotation), with its velocity fed forward.

use nalgebra::{Isometry3, Matrix6, Translation3, Vector3, Vector6};

use crate::kinematics::{ARM_DOF, ArmJacobian, ArmKinematics, ArmVector, pose_error};

/// Gains of the controller.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ControllerConfig {
    /// Cartesian translational stiffness (N/m).
    pub stiffness_translation: f64,
    /// Cartesian rotational stiffness (N m/rad).
    pub stiffness_rotation: f64,
    /// Cartesian translational damping (N s/m).
    pub damping_translation: f64,
    /// Cartesian rotational damping (N m s/rad).
    pub damping_rotation: f64,
    /// Joint damping (N m s/rad), shoulder first. The simulation applies it in the joints
    /// themselves, integrated implicitly (stable at 1 kHz for the light wrist links).
    pub joint_damping: [f64; ARM_DOF],
    /// Null-space stiffness pulling the arm to its rest posture (N m/rad).
    pub posture_stiffness: f64,
    /// Null-space damping (N m s/rad).
    pub posture_damping: f64,
    /// Upward force on the elbow, in the null space (N): zero while the elbow hangs less
    /// than 5 cm below the wrist, full strength from 15 cm: keeps the forearm off the
    /// table without driving the arm into its limits.
    pub elbow_lift_n: f64,
    /// Distance from a joint limit at which the avoidance torque starts (rad).
    pub limit_margin_rad: f64,
    /// Stiffness of the avoidance torque inside the margin (N m/rad).
    pub limit_stiffness: f64,
    /// Width of the speed band, as a fraction of each joint's URDF velocity limit
    /// `v_max`, in which its effort bounds shrink (see [`speed_bounded_effort`]): no
    /// effort in the direction of motion at `(1 - band / 2) v_max`, full braking from
    /// `(1 + band / 2) v_max`.
    pub overspeed_band: f64,
    /// Motor rotor inertia reflected through the gears (kg m^2), shoulder first.
    pub armature: [f64; ARM_DOF],
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            stiffness_translation: 800.0,
            stiffness_rotation: 40.0,
            damping_translation: 160.0,
            damping_rotation: 4.0,
            joint_damping: [4.0, 4.0, 1.5, 1.5, 0.3, 0.3, 0.3],
            posture_stiffness: 3.0,
            posture_damping: 0.6,
            elbow_lift_n: 40.0,
            limit_margin_rad: 0.1,
            limit_stiffness: 30.0,
            overspeed_band: 0.1,
            armature: [0.15, 0.15, 0.06, 0.06, 0.03, 0.03, 0.03],
        }
    }
}

/// Measured state of one arm at a physics step.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ArmState {
    /// Joint positions (rad), shoulder first.
    pub q: ArmVector,
    /// Joint velocities (rad/s).
    pub qd: ArmVector,
    /// `base_from_tool` from forward kinematics of `q`.
    pub tool: Isometry3<f64>,
    /// Tool-point Jacobian at `q`.
    pub jacobian: ArmJacobian,
    /// Gradient of the elbow's height (m/rad).
    pub elbow_height_gradient: ArmVector,
    /// How far the elbow hangs below the wrist (m).
    pub elbow_drop_m: f64,
}

impl ArmState {
    /// State at `q`, `qd`.
    pub fn new(kin: &ArmKinematics, q: ArmVector, qd: ArmVector) -> Self {
        let (tool, jacobian, elbow_height_gradient, elbow_drop_m) = kin.controller_terms(&q);
        Self {
            q,
            qd,
            tool,
            jacobian,
            elbow_height_gradient,
            elbow_drop_m,
        }
    }

    /// Tool twist `(v, omega)` in the base frame.
    pub fn tool_twist(&self) -> Vector6<f64> {
        self.jacobian * self.qd
    }
}

/// The moving reference of one control tick.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Reference {
    from: Isometry3<f64>,
    to: Isometry3<f64>,
    /// Physics steps since the tick began.
    step: u32,
    steps_per_tick: u32,
}

impl Reference {
    /// A reference resting at `pose`.
    pub fn at(pose: Isometry3<f64>, steps_per_tick: u32) -> Self {
        Self {
            from: pose,
            to: pose,
            step: steps_per_tick,
            steps_per_tick,
        }
    }

    /// Starts a tick that moves from the current reference to `target`.
    pub fn retarget(&mut self, target: Isometry3<f64>) {
        self.from = self.pose();
        self.to = target;
        self.step = 0;
    }

    /// Where the reference ends this tick (the latest accepted target).
    pub fn target(&self) -> &Isometry3<f64> {
        &self.to
    }

    /// Advances one physics step.
    pub fn advance(&mut self) {
        self.step = (self.step + 1).min(self.steps_per_tick);
    }

    /// Current reference pose.
    pub fn pose(&self) -> Isometry3<f64> {
        let s = f64::from(self.step) / f64::from(self.steps_per_tick);
        let p = self
            .from
            .translation
            .vector
            .lerp(&self.to.translation.vector, s);
        let r = self.from.rotation.slerp(&self.to.rotation, s);
        Isometry3::from_parts(Translation3::from(p), r)
    }

    /// Feed-forward twist `(v, omega)` of the reference (zero once the tick is done).
    pub fn twist(&self, tick_s: f64) -> Vector6<f64> {
        if self.step >= self.steps_per_tick {
            return Vector6::zeros();
        }
        let v: Vector3<f64> = (self.to.translation.vector - self.from.translation.vector) / tick_s;
        let w = (self.to.rotation * self.from.rotation.inverse()).scaled_axis() / tick_s;
        Vector6::new(v.x, v.y, v.z, w.x, w.y, w.z)
    }
}

/// Joint torques for one arm.
pub fn arm_torques(
    config: &ControllerConfig,
    kin: &ArmKinematics,
    state: &ArmState,
    reference: &Isometry3<f64>,
    reference_twist: &Vector6<f64>,
    rest_posture: &ArmVector,
) -> ArmVector {
    let e = pose_error(&state.tool, reference);
    let twist_err = reference_twist - state.tool_twist();
    let mut f = Vector6::zeros();
    for k in 0..3 {
        f[k] = config.stiffness_translation * e[k] + config.damping_translation * twist_err[k];
        f[k + 3] =
            config.stiffness_rotation * e[k + 3] + config.damping_rotation * twist_err[k + 3];
    }
    let j = &state.jacobian;
    let mut tau = j.transpose() * f;

    // Null-space posture: a pull toward the rest posture that does not disturb the tool.
    let jjt: Matrix6<f64> = j * j.transpose() + Matrix6::identity() * 1e-3;
    if let Some(inv) = jjt.try_inverse() {
        let mut posture = ArmVector::zeros();
        let lift = config.elbow_lift_n * ((state.elbow_drop_m - 0.05) / 0.1).clamp(0.0, 1.0);
        for i in 0..ARM_DOF {
            let dq = wrap_for(kin, i, rest_posture[i] - state.q[i]);
            posture[i] = config.posture_stiffness * dq - config.posture_damping * state.qd[i]
                + lift * state.elbow_height_gradient[i];
        }
        let projected = posture - j.transpose() * (inv * (j * posture));
        tau += projected;
        // The joints' own damping would resist commanded motion too: feed forward the
        // joint velocities the reference asks for, so it damps only deviations.
        let qd_ref = j.transpose() * (inv * reference_twist);
        for i in 0..ARM_DOF {
            tau[i] += config.joint_damping[i] * qd_ref[i];
        }
    }

    for i in 0..ARM_DOF {
        if let Some((lo, hi)) = kin.joints[i].limits {
            let m = config.limit_margin_rad;
            let q = state.q[i];
            if q < lo + m {
                tau[i] += config.limit_stiffness * (lo + m - q) - (2.0 * state.qd[i].min(0.0));
            }
            if q > hi - m {
                tau[i] -= config.limit_stiffness * (q - (hi - m)) + (2.0 * state.qd[i].max(0.0));
            }
        }
        // Centred half a band below the URDF limit: the speed a contact or a limit stop
        // adds within one step stays inside the limit plus half a band.
        let joint = &kin.joints[i];
        let band = config.overspeed_band;
        tau[i] = speed_bounded_effort(
            tau[i],
            state.qd[i],
            joint.velocity * (1.0 - 0.5 * band),
            joint.effort,
            band,
        );
    }
    tau
}

/// Clamps `effort` to the bounds with which the PR2's joints enforce their velocity
/// limits (pr2_mechanism's `enforceLimits`): the effort in the direction of motion shrinks
/// linearly from `limit` at `(1 - band) v_max` to zero at `v_max`, and past `v_max` the
/// joint brakes, with the full `limit` at `(1 + band) v_max`. The gain is
/// `limit / (band v_max)`; never beyond `[-limit, limit]`.
pub fn speed_bounded_effort(effort: f64, qd: f64, v_max: f64, limit: f64, band: f64) -> f64 {
    let kv = limit / (band * v_max).max(1e-9);
    let hi = (kv * (v_max - qd)).clamp(-limit, limit);
    let lo = (-kv * (v_max + qd)).clamp(-limit, limit);
    effort.clamp(lo, hi)
}

/// Posture error of continuous joints wrapped into (-pi, pi].
fn wrap_for(kin: &ArmKinematics, i: usize, d: f64) -> f64 {
    if kin.joints[i].limits.is_some() {
        d
    } else {
        let two_pi = std::f64::consts::TAU;
        d - two_pi * ((d + std::f64::consts::PI) / two_pi).floor()
    }
}
