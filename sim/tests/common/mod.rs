//! Helpers shared by the robot tests.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use vril_sim::{Arm, World, WorldConfig};

pub fn world() -> World {
    World::new(WorldConfig::default()).expect("default world builds")
}

pub fn pose(x: f64, y: f64, z: f64, roll: f64, pitch: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

/// Position (m) and angle (deg) between the right gripper and `target`.
pub fn error_to(world: &World, target: &Isometry3<f64>) -> (f64, f64) {
    let p = world.robot().tool_pose(Arm::Right);
    (
        (p.translation.vector - target.translation.vector).norm(),
        p.rotation.angle_to(&target.rotation).to_degrees(),
    )
}

/// Sends `target` every 10 Hz tick for `ticks` ticks.
pub fn hold(world: &mut World, arm: Arm, target: &Isometry3<f64>, closed: bool, ticks: usize) {
    for _ in 0..ticks {
        world
            .robot_mut()
            .set_target(arm, target, closed)
            .expect("finite target");
        world.step();
    }
}
