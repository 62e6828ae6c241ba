//! The gripper goes where the operator points: step targets, a moving target stream.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, TAU};

use common::{error_to, pose, world};
use vril_sim::Arm;

#[test]
fn step_targets_across_the_workspace_are_reached_within_a_second() {
    let mut w = world();
    let mut targets = Vec::new();
    for (i, &x) in [0.45, 0.57, 0.69].iter().enumerate() {
        for (j, &y) in [-0.4, -0.25, -0.1].iter().enumerate() {
            for (k, &z) in [0.78, 0.9, 1.02].iter().enumerate() {
                // Orientation varies with the cell: straight down, tilted forward, yawed.
                let pitch = if (i + j + k) % 2 == 0 {
                    FRAC_PI_2
                } else {
                    FRAC_PI_4
                };
                let yaw = [-0.4, 0.0, 0.4][(i + 2 * j + k) % 3];
                let t = pose(x, y, z, 0.0, pitch, yaw);
                // Keep targets the arm reaches without stretching straight: Jacobian-
                // transpose control converges slowly at the straight-arm singularity.
                // The wrist must lie within 0.62 m (86 % of upper arm + forearm) of the
                // shoulder lift joint, which sits 0.1 m out from the pan axis.
                let wrist = t.translation.vector - t.rotation * nalgebra::Vector3::x() * 0.18;
                let pan_axis = nalgebra::Vector3::new(-0.05, -0.188, 0.94);
                if (wrist - pan_axis).norm() <= 0.72 {
                    targets.push(t);
                }
            }
        }
    }
    assert!(
        targets.len() >= 20,
        "only {} targets in the comfortable workspace",
        targets.len()
    );
    let home = w.robot().tool_pose(Arm::Right);
    let mut worst_settle = 0.0f64;
    for target in &targets {
        // Each step starts from the rest pose, as an operator's reach would.
        common::hold(&mut w, Arm::Right, &home, false, 15);
        let start = w.time_s();
        let mut last_outside = start;
        for _ in 0..15 {
            w.robot_mut().set_target(Arm::Right, target, false).unwrap();
            for _ in 0..w.robot().steps_per_tick() {
                w.step_physics();
                let (d, a) = error_to(&w, target);
                if d > 0.01 || a > 3.0 {
                    last_outside = w.time_s();
                }
            }
        }
        let settle = last_outside - start;
        worst_settle = worst_settle.max(settle);
        assert!(
            settle <= 1.0,
            "target {:?} settled only after {settle:.3} s (error now {:?}, table contact {:?} N, q {:?})",
            target.translation.vector.as_slice(),
            error_to(&w, target),
            w.contact_force_on(w.table()).as_slice(),
            w.robot().joint_positions(Arm::Right).as_slice()
        );
    }
    println!(
        "worst settling time over {} targets: {worst_settle:.3} s",
        targets.len()
    );
}

#[test]
fn a_figure_eight_stream_is_tracked_within_a_centimetre_rms() {
    let mut w = world();
    // Lissajous figure eight in a tilted plane, 0.2 m/s mean speed, changing orientation.
    let (ay, az) = (0.15, 0.06);
    let path = |s: f64| {
        (
            0.6 + 0.05 * (2.0 * s).sin(),
            -0.25 + ay * s.sin(),
            0.92 + az * (2.0 * s).sin(),
        )
    };
    // Mean speed: integrate the path length numerically to choose the rate.
    let n = 10_000;
    let length: f64 = (0..n)
        .map(|i| {
            let (s0, s1) = (TAU * i as f64 / n as f64, TAU * (i + 1) as f64 / n as f64);
            let (a, b) = (path(s0), path(s1));
            ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2) + (b.2 - a.2).powi(2)).sqrt()
        })
        .sum();
    let period_s = length / 0.2;
    let target_at = |t: f64| {
        let s = TAU * t / period_s;
        let (x, y, z) = path(s);
        pose(
            x,
            y,
            z,
            0.2 * s.sin(),
            FRAC_PI_2 - 0.3 * (0.5 * s).sin().abs(),
            0.3 * s.cos(),
        )
    };
    // Start on the path.
    for _ in 0..15 {
        common::hold(&mut w, Arm::Right, &target_at(0.0), false, 1);
    }
    let mut sq = 0.0;
    let mut count = 0;
    let ticks = (2.0 * period_s / 0.1).ceil() as usize;
    for k in 0..ticks {
        let t = k as f64 * 0.1;
        let target = target_at(t);
        w.robot_mut()
            .set_target(Arm::Right, &target, false)
            .unwrap();
        w.step();
        if t >= 1.0 {
            let (d, _) = error_to(&w, &target);
            sq += d * d;
            count += 1;
        }
    }
    let rms = (sq / count as f64).sqrt();
    println!(
        "figure eight: period {period_s:.2} s, RMS position error {:.2} mm",
        rms * 1000.0
    );
    assert!(rms <= 0.01, "RMS tracking error {rms:.4} m exceeds 1 cm");
}

/// Largest steady-state position error with a held load: the same centimetre the
/// unloaded figure eight is held to.
const LOADED_TOLERANCE_M: f64 = 0.01;

#[test]
fn holding_half_a_kilogram_the_gripper_still_reaches_its_targets_within_a_centimetre() {
    // Exact gravity compensation removes the arm links' weight, not the load's: a held
    // mass m pulls the tool down by about m g / K, which the stiffness must keep small.
    let mass = 0.5;
    let stiffness = vril_sim::ControllerConfig::default().stiffness_translation;
    let expected_sag = mass * 9.81 / stiffness;
    let mut w = world();
    let top = w.table_height();
    let (x, y) = (0.58, -0.25);
    let cube = w.add_box(
        "load",
        nalgebra::Vector3::repeat(0.02),
        &nalgebra::Isometry3::translation(x, y, top + 0.02),
        mass,
        0.8,
        [0.9, 0.2, 0.2, 1.0],
    );
    let down = |x: f64, y: f64, z: f64| pose(x, y, z, 0.0, FRAC_PI_2, 0.0);
    common::hold(&mut w, Arm::Right, &down(x, y, top + 0.15), false, 10);
    for k in 0..=10 {
        let z = top + 0.15 - 0.013 * f64::from(k);
        common::hold(&mut w, Arm::Right, &down(x, y, z), false, 1);
    }
    common::hold(&mut w, Arm::Right, &down(x, y, top + 0.02), false, 5);
    common::hold(&mut w, Arm::Right, &down(x, y, top + 0.02), true, 5);
    assert!(w.grasped_by(cube, Arm::Right), "the load is grasped");

    // Targets spread over the table, each held 2 s; the error is averaged over the last
    // 0.5 s of each (steady state).
    let targets = [
        down(0.58, -0.25, 0.85),
        down(0.50, -0.35, 0.80),
        down(0.65, -0.15, 0.90),
        down(0.62, -0.35, 0.95),
        down(0.50, -0.15, 0.85),
    ];
    let mut worst = 0.0f64;
    let mut sags = Vec::new();
    // Lift 10 cm at 0.1 m/s, then move between targets at an operator's 0.2 m/s.
    for k in 1..=10 {
        let z = top + 0.02 + 0.01 * f64::from(k);
        common::hold(&mut w, Arm::Right, &down(x, y, z), true, 1);
    }
    let mut at = w.robot().target(Arm::Right).translation.vector;
    for target in &targets {
        let to = target.translation.vector;
        let ticks = ((to - at).norm() / 0.02).ceil().max(1.0);
        for k in 1..=ticks as usize {
            let p = at.lerp(&to, k as f64 / ticks);
            common::hold(&mut w, Arm::Right, &down(p.x, p.y, p.z), true, 1);
        }
        at = to;
        common::hold(&mut w, Arm::Right, target, true, 15);
        let (mut err, mut sag, mut n) = (0.0, 0.0, 0.0);
        for _ in 0..5 {
            w.robot_mut().set_target(Arm::Right, target, true).unwrap();
            for _ in 0..w.robot().steps_per_tick() {
                w.step_physics();
                let tool = w.robot().tool_pose(Arm::Right).translation.vector;
                err += (tool - target.translation.vector).norm();
                sag += target.translation.z - tool.z;
                n += 1.0;
            }
        }
        let (err, sag) = (err / n, sag / n);
        println!(
            "load {mass} kg at {:?}: steady-state error {:.2} mm, sag {:.2} mm (m g / K = {:.2} mm)",
            target.translation.vector.as_slice(),
            err * 1000.0,
            sag * 1000.0,
            expected_sag * 1000.0
        );
        let load = w.object_pose(cube).unwrap().translation.vector;
        let tool = w.robot().tool_pose(Arm::Right).translation.vector;
        assert!(
            (load - tool).norm() < 0.015,
            "load slipped in the gripper: {:.1} mm from the tool point",
            (load - tool).norm() * 1000.0
        );
        worst = worst.max(err);
        sags.push(sag);
    }
    assert!(
        worst <= LOADED_TOLERANCE_M,
        "with {mass} kg held the steady-state error reached {:.2} mm (tolerance {:.0} mm)",
        worst * 1000.0,
        LOADED_TOLERANCE_M * 1000.0
    );
    // And the load really weighs: the gripper sags by m g / K (+- 50 %), so the figure
    // above is measured with the weight acting, not with it compensated away.
    let mean_sag = sags.iter().sum::<f64>() / sags.len() as f64;
    assert!(
        (mean_sag - expected_sag).abs() <= 0.5 * expected_sag,
        "mean sag {:.2} mm is not m g / K = {:.2} mm: is the load's weight acting?",
        mean_sag * 1000.0,
        expected_sag * 1000.0
    );
}

/// An episode's start: the arm driven to a pose once and then put at those joints at once
/// (no sweep through the scene) is at rest there, the simulated bodies agree with the
/// controller's model, the fingers came along, and it stays put when held; joints outside
/// their limits are refused and the arm is left untouched.
#[test]
fn an_arm_placed_at_driven_joints_rests_there_with_its_fingers() {
    let mut w = world();
    let gap = w.robot().gripper_gap(Arm::Right);
    for target in [
        pose(0.55, -0.2, 0.85, 0.0, FRAC_PI_2, 0.0),
        pose(0.65, -0.35, 0.95, 0.0, FRAC_PI_4, 0.3),
        pose(0.5, -0.05, 0.8, 0.0, FRAC_PI_2, -0.4),
    ] {
        let q = vril_sim::tasks::driven_start(w.config(), &target, false).expect("reachable");
        w.place_arm(Arm::Right, &q, &target, false)
            .expect("within the limits");
        assert_eq!(w.robot().joint_positions(Arm::Right), q);
        let (dp, da) = error_to(&w, &target);
        assert!(dp < 0.005 && da < 1.0, "placed {dp} m, {da} deg off");
        let bodies = w.tool_pose_from_bodies(Arm::Right);
        let model = w.robot().tool_pose(Arm::Right);
        assert!(
            (bodies.translation.vector - model.translation.vector).norm() < 1e-3,
            "bodies {bodies:?} and model {model:?} disagree"
        );
        // An episode's objects settle for SETTLE_TICKS with the hand held there.
        common::hold(
            &mut w,
            Arm::Right,
            &target,
            false,
            vril_sim::tasks::SETTLE_TICKS as usize,
        );
        let (dp, da) = error_to(&w, &target);
        assert!(dp < 0.005 && da < 1.0, "held: {dp} m, {da} deg off");
        // At rest: the tool moves under 1 mm in the next tick.
        let before = w.robot().tool_pose(Arm::Right).translation.vector;
        common::hold(&mut w, Arm::Right, &target, false, 1);
        let moved = (w.robot().tool_pose(Arm::Right).translation.vector - before).norm();
        assert!(moved < 1e-3, "the tool still moved {moved} m in a tick");
        let now = w.robot().gripper_gap(Arm::Right);
        assert!((now - gap).abs() < 2e-3, "finger gap {gap} -> {now}");
        let history = w.robot().gripper_point_history(Arm::Right);
        assert!(history.iter().all(|v| v.is_finite()), "history {history:?}");
    }
    let before = w.robot().joint_positions(Arm::Right);
    let target = w.robot().target(Arm::Right);
    let mut bent_backwards = before;
    bent_backwards[3] = 1.0; // the elbow flexes only to 0
    let mut nan = before;
    nan[0] = f64::NAN;
    for bad in [bent_backwards, nan] {
        assert!(
            w.place_arm(Arm::Right, &bad, &target, false).is_err(),
            "{bad:?} was placed"
        );
        assert_eq!(w.robot().joint_positions(Arm::Right), before);
    }
}
