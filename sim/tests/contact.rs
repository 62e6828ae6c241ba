//! Pushing and holding: the force on a blocked gripper grows with the distance to its
//! target (how operators push and insert), and a closed gripper holds a cube.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::f64::consts::FRAC_PI_2;

use common::{hold, pose, world};
use nalgebra::{Isometry3, Vector3};
use vril_sim::Arm;

/// How far the measured push may be from `K e` (the README's 8, 16, 32 N at 1, 2, 4 cm).
const FORCE_TOLERANCE: f64 = 0.10;

#[test]
fn blocked_gripper_pushes_a_wall_with_the_stiffness_times_the_target_depth() {
    let stiffness = vril_sim::ControllerConfig::default().stiffness_translation;
    assert_eq!(stiffness, 800.0, "the README promises K = 800 N/m");
    let mut forces = Vec::new();
    for depth in [0.01, 0.02, 0.04] {
        let mut w = world();
        // Gripper pointing forward (along x); a wall 4 cm in front of its fingertips.
        let start = pose(0.55, -0.25, 0.92, 0.0, 0.0, 0.0);
        hold(&mut w, Arm::Right, &start, true, 15);
        let fingertip_x = 0.55 + 0.015;
        let wall_face_x = fingertip_x + 0.04;
        let wall = w.add_fixed_box(
            "wall",
            Vector3::new(0.02, 0.3, 0.3),
            &Isometry3::translation(wall_face_x + 0.02, -0.25, 0.92),
            0.5,
            [0.8, 0.8, 0.8, 1.0],
        );
        // Target: the fingertips (1.5 cm ahead of the tool point) `depth` behind the face.
        let target = pose(wall_face_x - 0.015 + depth, -0.25, 0.92, 0.0, 0.0, 0.0);
        hold(&mut w, Arm::Right, &target, true, 20);
        let mut f = 0.0;
        let samples = 300;
        for _ in 0..samples {
            w.robot_mut().set_target(Arm::Right, &target, true).unwrap();
            w.step_physics();
            f += w.contact_force_on(wall).x.abs();
        }
        forces.push(f / f64::from(samples));
    }
    println!("contact forces at 1, 2, 4 cm: {forces:?} N");
    for (depth, f) in [0.01, 0.02, 0.04].into_iter().zip(&forces) {
        let expected = stiffness * depth;
        assert!(
            (f - expected).abs() <= FORCE_TOLERANCE * expected,
            "{:.0} cm behind the wall the gripper pushes {f:.2} N, not K e = {expected:.1} N +- {:.0} %",
            depth * 100.0,
            FORCE_TOLERANCE * 100.0
        );
    }
}

#[test]
fn closed_gripper_lifts_a_cube_and_holds_it_for_five_seconds() {
    let mut w = world();
    let top = w.table_height();
    let (x, y) = (0.58, -0.25);
    let cube = w.add_box(
        "cube",
        Vector3::repeat(0.02),
        &Isometry3::translation(x, y, top + 0.02),
        0.1,
        0.8,
        [0.9, 0.2, 0.2, 1.0],
    );
    let down = |z: f64| pose(x, y, z, 0.0, FRAC_PI_2, 0.0);
    // Above, down around it (tool point at the cube's centre), close, lift 10 cm.
    hold(&mut w, Arm::Right, &down(top + 0.15), false, 10);
    for k in 0..=10 {
        hold(
            &mut w,
            Arm::Right,
            &down(top + 0.15 - 0.013 * f64::from(k)),
            false,
            1,
        );
    }
    hold(&mut w, Arm::Right, &down(top + 0.02), false, 5);
    hold(&mut w, Arm::Right, &down(top + 0.02), true, 5);
    assert!(
        w.grasped_by(cube, Arm::Right),
        "both pads should touch the cube after closing"
    );
    let gap = w.robot().gripper_gap(Arm::Right);
    assert!(
        (gap - 0.04).abs() < 0.005,
        "closed on a 4 cm cube the gap should be ~4 cm, got {gap:.4}"
    );
    for k in 1..=10 {
        hold(
            &mut w,
            Arm::Right,
            &down(top + 0.02 + 0.01 * f64::from(k)),
            true,
            1,
        );
    }
    let lifted = top + 0.02 + 0.10;
    for _ in 0..50 {
        hold(&mut w, Arm::Right, &down(lifted), true, 1);
        let z = w.object_pose(cube).unwrap().translation.z;
        assert!(
            z > lifted - 0.02,
            "cube slipped: at {z:.3} m, gripper target at {lifted:.3} m, t = {:.1} s",
            w.time_s()
        );
    }
    assert!(w.grasped_by(cube, Arm::Right), "cube still held after 5 s");
}
