//! The simulated robot is the robot of the URDF: the controller's kinematics match the
//! rapier bodies, gravity is compensated, the head camera looks at the table.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use common::{hold, pose, world};
use vril_sim::Arm;

#[test]
fn controller_kinematics_match_the_simulated_bodies_while_moving() {
    let mut w = world();
    for k in 0..20 {
        let s = f64::from(k) * 0.1;
        let target = pose(
            0.55 + 0.1 * s.sin(),
            -0.25,
            0.9 + 0.05 * s.cos(),
            0.0,
            1.3,
            0.2 * s,
        );
        hold(&mut w, Arm::Right, &target, false, 1);
        for arm in Arm::BOTH {
            let model = w.robot().tool_pose(arm);
            let bodies = w.tool_pose_from_bodies(arm);
            assert!((model.translation.vector - bodies.translation.vector).norm() < 1e-4);
            assert!(model.rotation.angle_to(&bodies.rotation) < 1e-3);
        }
    }
}

#[test]
fn arms_hold_still_without_commands_because_gravity_is_compensated() {
    let mut w = world();
    let start = [
        w.robot().tool_pose(Arm::Right),
        w.robot().tool_pose(Arm::Left),
    ];
    for _ in 0..30 {
        w.step();
    }
    for (arm, s) in Arm::BOTH.iter().zip(start) {
        let d = (w.robot().tool_pose(*arm).translation.vector - s.translation.vector).norm();
        assert!(d < 0.003, "{arm:?} arm drifted {d:.4} m in 3 s");
    }
}

#[test]
fn head_camera_follows_pan_and_tilt_and_sees_the_table() {
    let mut w = world();
    let cam = w.head_camera();
    assert_eq!((cam.intrinsics.width, cam.intrinsics.height), (640, 480));
    assert!((cam.intrinsics.horizontal_fov().to_degrees() - 57.0).abs() < 1e-9);
    // Optical z (forward) points down toward the table in front of the robot.
    let fwd = cam.world_from_camera.rotation * nalgebra::Vector3::z();
    assert!(fwd.x > 0.4 && fwd.z < -0.4, "camera looks at {fwd:?}");
    let table_centre = nalgebra::Point3::new(0.75, 0.0, w.table_height());
    let in_cam = cam.world_from_camera.inverse() * table_centre;
    let u = cam.intrinsics.fx * in_cam.x / in_cam.z + cam.intrinsics.cx;
    let v = cam.intrinsics.fy * in_cam.y / in_cam.z + cam.intrinsics.cy;
    assert!(
        in_cam.z > 0.35 && (0.0..640.0).contains(&u) && (0.0..480.0).contains(&v),
        "table centre at ({u}, {v})"
    );
    w.robot_mut().set_head(0.5, 0.3).unwrap();
    for _ in 0..10 {
        w.step();
    }
    let (pan, tilt) = w.head_angles();
    assert!(
        (pan - 0.5).abs() < 0.02 && (tilt - 0.3).abs() < 0.02,
        "head at {pan}, {tilt}"
    );
    // The camera turned with the pan, and it rides on the head's drawn tilt link: the
    // link body sits where it sat before relative to the camera.
    let moved = w.head_camera();
    let fwd = moved.world_from_camera.rotation * nalgebra::Vector3::z();
    assert!(
        (fwd.y.atan2(fwd.x) - 0.5).abs() < 0.02,
        "camera looks at {fwd:?}"
    );
    let tilt_link = |w: &vril_sim::World, cam: &vril_sim::HeadCamera| {
        let bodies = w.robot().link_bodies();
        let body = bodies
            .last()
            .and_then(|h| w.physics().bodies.get(*h))
            .unwrap();
        cam.world_from_camera.inverse() * vril_sim::convert::from_rapier(body.position())
    };
    let mut fresh = world();
    let fresh_cam = fresh.head_camera();
    fresh.step();
    let (before, after) = (tilt_link(&fresh, &fresh_cam), tilt_link(&w, &moved));
    assert!(
        (before.translation.vector - after.translation.vector).norm() < 1e-4
            && before.rotation.angle_to(&after.rotation) < 1e-4,
        "the tilt link moved against the camera: {before:?} then {after:?}"
    );
}

#[test]
fn gripper_points_and_history_are_the_observation_layout() {
    let mut w = world();
    let target = pose(0.6, -0.2, 0.9, 0.0, std::f64::consts::FRAC_PI_2, 0.0);
    for _ in 0..6 {
        hold(&mut w, Arm::Right, &target, false, 1);
    }
    let h = w.robot().gripper_point_history(Arm::Right);
    let now = w.robot().gripper_points(Arm::Right);
    assert_eq!(&h[0..3], now[0].as_slice());
    // Pointing down: the second point is 5 cm above the tool point.
    assert!((now[1] - now[0] - nalgebra::Vector3::new(0.0, 0.0, 0.05)).norm() < 2e-3);
    assert_eq!(h.len(), 45);
}

#[test]
fn the_scene_snapshot_holds_robot_table_and_objects_with_their_colours() {
    let mut w = world();
    let cube = w.add_box(
        "cube",
        nalgebra::Vector3::repeat(0.02),
        &nalgebra::Isometry3::translation(0.6, -0.2, w.table_height() + 0.02),
        0.1,
        0.8,
        [0.9, 0.2, 0.2, 1.0],
    );
    let scene = w.scene();
    let robot = scene
        .shapes
        .iter()
        .filter(|s| s.part == vril_sim::scene::Part::Robot)
        .count();
    assert!(robot >= 20, "robot links drawn: {robot}");
    let c = scene
        .shapes
        .iter()
        .find(|s| s.part == vril_sim::scene::Part::Object(cube))
        .expect("cube in scene");
    assert!((c.colour[0] - 0.9).abs() < 0.01 && (c.colour[1] - 0.2).abs() < 0.01);
    assert!((c.world_from_shape.translation.z - (w.table_height() + 0.02)).abs() < 1e-3);
    assert_eq!(scene.grippers.len(), 2);
    assert_eq!(scene.head_camera, w.head_camera());
}

#[test]
fn a_parked_left_arm_stays_put_rejects_targets_and_the_right_arm_still_tracks() {
    let mut config = vril_sim::WorldConfig::default();
    config.robot.left_arm_active = false;
    let mut w = vril_sim::World::new(config).unwrap();
    assert!(!w.robot().arm_active(Arm::Left));
    let left = w.robot().tool_pose(Arm::Left);
    assert!(w.robot_mut().set_target(Arm::Left, &left, true).is_err());
    let target = pose(0.6, -0.2, 0.9, 0.0, std::f64::consts::FRAC_PI_2, 0.2);
    hold(&mut w, Arm::Right, &target, false, 10);
    let (d, a) = common::error_to(&w, &target);
    assert!(d < 0.01 && a < 3.0, "right arm error {d} m {a} deg");
    assert_eq!(w.robot().tool_pose(Arm::Left), left);
    // Its links are still in the scene, still drawn.
    let robot_shapes = w
        .scene()
        .shapes
        .iter()
        .filter(|s| s.part == vril_sim::scene::Part::Robot)
        .count();
    assert!(robot_shapes >= 20);
}
