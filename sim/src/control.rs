//! The recorded control `u_t = (omega, v, g)` and its inverse.
//!
//! With target gripper poses `(R_t, x_t)` in the robot base frame at the 10 Hz control
//! rate (`dt` = [`CONTROL_PERIOD_S`]):
//! `v_t = (x_{t+1} - x_t) / dt`, `omega_t = log(R_{t+1} R_t^T) / dt` (a rotation vector in
//! the base frame), `g_t` = 1 for a closed gripper. A policy's output is integrated back
//! into the next target with [`integrate_control`], the exact inverse of
//! [`compute_control`] (for rotations below pi per step).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// Period of the teleoperation / policy control loop: 100 ms (10 Hz).
pub const CONTROL_PERIOD_S: f64 = 0.1;

/// One recorded control.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Control {
    /// Angular velocity of the target, rad/s, base frame.
    pub omega: Vector3<f64>,
    /// Linear velocity of the target, m/s, base frame.
    pub v: Vector3<f64>,
    /// Gripper command: 1 closed, 0 open.
    pub g: f64,
}

impl Control {
    /// The seven numbers `(omega, v, g)` in that order.
    pub fn to_array(&self) -> [f64; 7] {
        [
            self.omega.x,
            self.omega.y,
            self.omega.z,
            self.v.x,
            self.v.y,
            self.v.z,
            self.g,
        ]
    }

    /// Inverse of [`Control::to_array`].
    pub fn from_array(a: [f64; 7]) -> Self {
        Self {
            omega: Vector3::new(a[0], a[1], a[2]),
            v: Vector3::new(a[3], a[4], a[5]),
            g: a[6],
        }
    }
}

/// `u_t` from consecutive targets `base_from_target_t`, `base_from_target_next` and the
/// gripper command of step `t`.
pub fn compute_control(
    target_t: &Isometry3<f64>,
    target_next: &Isometry3<f64>,
    gripper_closed: bool,
) -> Control {
    let v = (target_next.translation.vector - target_t.translation.vector) / CONTROL_PERIOD_S;
    let omega =
        (target_next.rotation * target_t.rotation.inverse()).scaled_axis() / CONTROL_PERIOD_S;
    Control {
        omega,
        v,
        g: if gripper_closed { 1.0 } else { 0.0 },
    }
}

/// The next target from the current target and a control: the inverse of
/// [`compute_control`]. The gripper part is `u.g >= 0.5` (closed).
pub fn integrate_control(target_t: &Isometry3<f64>, u: &Control) -> (Isometry3<f64>, bool) {
    let x = target_t.translation.vector + u.v * CONTROL_PERIOD_S;
    let r = UnitQuaternion::from_scaled_axis(u.omega * CONTROL_PERIOD_S) * target_t.rotation;
    (Isometry3::from_parts(Translation3::from(x), r), u.g >= 0.5)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn integrate_inverts_compute_to_1e_9() {
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut target = Isometry3::from_parts(
            Translation3::new(0.5, -0.2, 0.9),
            UnitQuaternion::from_euler_angles(0.1, 1.2, -0.3),
        );
        let mut targets = vec![target];
        for _ in 0..500 {
            let dp = Vector3::new(
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
            );
            let dr = Vector3::new(
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
                rng.random_range(-1.0..1.0),
            );
            target = Isometry3::from_parts(
                Translation3::from(target.translation.vector + dp),
                UnitQuaternion::from_scaled_axis(dr) * target.rotation,
            );
            targets.push(target);
        }
        // Integrate the whole stream from the first target, as a replayed policy would.
        let mut replayed = targets[0];
        for (k, pair) in targets.windows(2).enumerate() {
            let closed = k % 3 == 0;
            let u = compute_control(&pair[0], &pair[1], closed);
            assert_eq!(Control::from_array(u.to_array()), u);
            let (next, g) = integrate_control(&pair[0], &u);
            assert_eq!(g, closed);
            assert!((next.translation.vector - pair[1].translation.vector).norm() < 1e-9);
            assert!(next.rotation.angle_to(&pair[1].rotation) < 1e-9);
            replayed = integrate_control(&replayed, &u).0;
        }
        let last = targets[targets.len() - 1];
        assert!((replayed.translation.vector - last.translation.vector).norm() < 1e-9);
        assert!(replayed.rotation.angle_to(&last.rotation) < 1e-9);
    }

    #[test]
    fn control_is_in_the_base_frame_and_per_second() {
        let a = Isometry3::translation(0.5, 0.0, 1.0);
        let b = Isometry3::from_parts(
            Translation3::new(0.52, 0.0, 1.0),
            UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1),
        );
        let u = compute_control(&a, &b, true);
        assert!((u.v - Vector3::new(0.2, 0.0, 0.0)).norm() < 1e-12);
        assert!((u.omega - Vector3::new(0.0, 0.0, 1.0)).norm() < 1e-12);
        assert_eq!(u.g, 1.0);
    }
}
