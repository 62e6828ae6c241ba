//! Bad input never reaches physics: adversarial target streams keep the arm inside its
//! joint limits and within its URDF velocity limits, and every intervention is reported.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use common::{pose, world};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vril_sim::{Arm, SimError};

/// The PR2's controllers enforce the URDF velocity limits; ours may overshoot them by at
/// most this fraction (a contact or a limit stop changes a speed within one step).
const SPEED_TOLERANCE: f64 = 0.1;

#[test]
fn adversarial_target_streams_stay_within_limits_and_are_reported() {
    for seed in [7, 11, 23] {
        adversarial_stream(seed);
    }
}

fn adversarial_stream(seed: u64) {
    let mut w = world();
    let kin = w.robot().kinematics(Arm::Right).clone();
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let mut sent_non_finite = 0u64;
    let mut rejected = 0u64;
    let mut clamped = 0u64;
    let mut limited = 0u64;
    let mut max_qd = 0.0f64;
    let mut speed_ratio = [0.0f64; vril_sim::ARM_DOF];
    let mut worst_violation = 0.0f64;
    for tick in 0..80 {
        let target: Isometry3<f64> = match tick % 4 {
            // 1 m jumps between far-apart points with random orientations.
            0 | 1 => {
                let sign = if tick % 8 < 4 { 1.0 } else { -1.0 };
                pose(
                    0.55 + 0.5 * sign,
                    -0.25 - 0.5 * sign,
                    0.9 + rng.random_range(-0.5..0.5),
                    rng.random_range(-3.0..3.0),
                    rng.random_range(-1.5..1.5),
                    rng.random_range(-3.0..3.0),
                )
            }
            // Far outside any reach.
            2 => pose(3.0, -2.0, 2.5, 0.0, 0.0, 0.0),
            // NaN and infinite numbers, in position or rotation.
            _ => {
                sent_non_finite += 1;
                if tick % 8 == 3 {
                    Isometry3::from_parts(
                        Translation3::new(f64::NAN, 0.0, 1.0),
                        UnitQuaternion::identity(),
                    )
                } else {
                    Isometry3::from_parts(
                        Translation3::new(0.5, -0.2, 0.9),
                        UnitQuaternion::new_unchecked(Quaternion::new(
                            f64::INFINITY,
                            0.0,
                            0.0,
                            0.0,
                        )),
                    )
                }
            }
        };
        match w.robot_mut().set_target(Arm::Right, &target, tick % 3 == 0) {
            Ok(iv) => {
                clamped += u64::from(iv.clamped_to_workspace);
                limited += u64::from(iv.limited_translation || iv.limited_rotation);
            }
            Err(SimError::InvalidTarget {
                arm: Arm::Right,
                msg,
            }) => {
                assert!(
                    msg.contains("non-finite"),
                    "error should say what was wrong: {msg}"
                );
                rejected += 1;
            }
            Err(e) => panic!("unexpected error {e}"),
        }
        for _ in 0..w.robot().steps_per_tick() {
            w.step_physics();
            let q = w.robot().joint_positions(Arm::Right);
            let qd = w.robot().joint_velocities(Arm::Right);
            assert!(
                q.iter().chain(qd.iter()).all(|x| x.is_finite()),
                "non-finite joint state at tick {tick}"
            );
            max_qd = max_qd.max(qd.amax());
            for (i, spec) in kin.joints.iter().enumerate() {
                speed_ratio[i] = speed_ratio[i].max(qd[i].abs() / spec.velocity);
            }
            for (i, spec) in kin.joints.iter().enumerate() {
                if let Some((lo, hi)) = spec.limits {
                    worst_violation = worst_violation.max(lo - q[i]).max(q[i] - hi);
                }
            }
        }
    }
    let stats = w.robot().governor_stats(Arm::Right);
    let worst_speed_ratio = speed_ratio.iter().copied().fold(0.0, f64::max);
    println!(
        "seed {seed}: rejected {rejected}, clamped {clamped}, limited {limited}, max |qd| {max_qd:.2} rad/s ({worst_speed_ratio:.2} x limit), worst limit violation {worst_violation:.4} rad; stats {stats:?}"
    );
    assert_eq!(
        rejected, sent_non_finite,
        "every non-finite target is rejected"
    );
    assert_eq!(stats.rejected_non_finite, sent_non_finite, "and counted");
    assert_eq!(stats.clamped_to_workspace, clamped);
    assert!(clamped >= 20, "unreachable targets are clamped ({clamped})");
    assert!(limited >= 40, "1 m jumps are rate-limited ({limited})");
    assert!(
        worst_violation < 0.02,
        "joint limits violated by {worst_violation:.4} rad"
    );
    assert!(
        worst_speed_ratio <= 1.0 + SPEED_TOLERANCE,
        "seed {seed}: joint speeds exceed the URDF limits by more than {:.0} %: max |qd_i| / limit_i per joint {:?} (max |qd| {max_qd:.2} rad/s)",
        SPEED_TOLERANCE * 100.0,
        speed_ratio.map(|r| (r * 100.0).round() / 100.0)
    );
    // After the storm, a sane target is still reached.
    let home = pose(0.55, -0.25, 0.95, 0.0, std::f64::consts::FRAC_PI_2, 0.0);
    common::hold(&mut w, Arm::Right, &home, false, 30);
    let (d, a) = common::error_to(&w, &home);
    assert!(
        d < 0.01 && a < 3.0,
        "robot recovers: error {d:.4} m, {a:.2} deg"
    );
}

#[test]
fn a_rejected_target_leaves_the_previous_target_in_place() {
    let mut w = world();
    let before = w.robot().target(Arm::Right);
    let bad = Isometry3::from_parts(
        Translation3::new(0.5, f64::INFINITY, 0.9),
        UnitQuaternion::identity(),
    );
    assert!(w.robot_mut().set_target(Arm::Right, &bad, true).is_err());
    assert_eq!(w.robot().target(Arm::Right), before);
    assert!(
        !w.robot().gripper_closed(Arm::Right),
        "a rejected command does not close the gripper"
    );
    assert!(w.robot_mut().set_head(f64::NAN, 0.3).is_err());
}

#[test]
fn a_missing_urdf_file_is_an_error_naming_it() {
    let mut config = vril_sim::WorldConfig::default();
    config.robot.urdf_path = Some("/nonexistent/robot.urdf".into());
    let e = vril_sim::World::new(config)
        .err()
        .expect("must fail")
        .to_string();
    assert!(e.contains("/nonexistent/robot.urdf"), "{e}");
}
