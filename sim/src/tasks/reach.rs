//! (a) Reaching: bring the open gripper around a bottle so that closing it would grasp it.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use super::{
    Episode, Failure, Outcome, Region, Split, TaskFns, TaskInfo, TaskState, table_marker, tilt_deg,
};
use crate::SimError;
use crate::kinematics::Arm;
use crate::motion::{Segment, Style};
use crate::scene::ShapeKind;
use crate::world::{BodyKind, ObjectPart, World};

const INFO: TaskInfo = TaskInfo {
    description: "reach a bottle placed anywhere in a 30 x 50 cm region left of the gripper",
    success_rule: "closing the gripper at the end (then lifting 5 cm) holds the bottle",
    typical_failures: &["knocked over the bottle", "bottle not between the fingers"],
    train_states: None,
    test_states: None,
    time_limit_ticks: 100,
    table_i_length: 41,
    uses_left_arm: false,
};

/// Bottle region (x range, y range), base frame: 30 cm deep, 50 cm wide, left (+y) of the
/// gripper's start.
pub const REGION: Region = ([0.45, 0.75], [-0.40, 0.10]);
/// The gripper's fixed start: horizontal, pointing forward, at the bottle's mid-height.
pub const START: [f64; 3] = [0.42, -0.52, 0.78];
const RADIUS: f64 = 0.033;
const HALF_HEIGHT: f64 = 0.09;
/// The operator approaches the bottle along the line from this point (behind and right
/// of the region), which keeps far bottles reachable and near ones clear of the torso.
const APPROACH_FROM: [f64; 2] = [0.1, -0.45];
/// Ticks the operator holds still at the end.
const FINAL_HOLD_TICKS: u32 = 10;

fn build(world: &mut World, split: Split, rng: &mut Pcg64Mcg) -> Result<TaskState, SimError> {
    let (x, y) = super::sample_region(rng, split, REGION);
    let (xr, yr) = REGION;
    let top = world.table_height();
    let upright = UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
    let green = [0.15, 0.65, 0.35, 1.0];
    let bottle = world.add_object(
        "bottle",
        BodyKind::Dynamic,
        &Isometry3::translation(x, y, top + HALF_HEIGHT),
        &[
            ObjectPart::new(
                ShapeKind::Cylinder {
                    half_height: HALF_HEIGHT as f32,
                    radius: RADIUS as f32,
                },
                Isometry3::from_parts(Translation3::identity(), upright),
                green,
            ),
            ObjectPart::new(
                ShapeKind::Cylinder {
                    half_height: 0.025,
                    radius: 0.014,
                },
                Isometry3::from_parts(Translation3::new(0.0, 0.0, HALF_HEIGHT + 0.025), upright),
                [0.9, 0.9, 0.95, 1.0],
            ),
        ],
        0.25,
        0.6,
    );
    world.set_markers(vec![table_marker(
        world,
        "bottle region",
        (xr[0] + xr[1]) / 2.0,
        (yr[0] + yr[1]) / 2.0,
        [0.15, 0.25],
        [0.2, 0.8, 0.4],
    )]);
    Ok(TaskState {
        objects: vec![("bottle", bottle)],
        goals: vec![],
        start: Isometry3::translation(START[0], START[1], START[2]),
        ..TaskState::default()
    })
}

/// Gripper pose with its tool point at `p`, pointing horizontally along `yaw`.
fn horizontal(p: Vector3<f64>, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(p),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    )
}

fn plan(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    let bottle = ep.pose_of("bottle")?.translation.vector;
    let top = ep.world.table_height();
    let dir = Vector3::new(
        bottle.x - APPROACH_FROM[0],
        bottle.y - APPROACH_FROM[1],
        0.0,
    )
    .normalize();
    let yaw = dir.y.atan2(dir.x);
    let grasp_z = top + 1.25 * HALF_HEIGHT + rng.random_range(-0.01..0.01);
    let at = Vector3::new(bottle.x, bottle.y, grasp_z);
    let pre = at - dir * rng.random_range(0.11..0.14);
    match stage {
        0 => {
            // Over the bottle's height, to the pre-grasp, down to it.
            let above = horizontal(
                Vector3::new(pre.x, pre.y, top + 2.0 * HALF_HEIGHT + 0.08),
                yaw,
            );
            let lift = horizontal(
                Vector3::new(from.translation.x, from.translation.y, above.translation.z),
                yaw,
            );
            Some(vec![
                style.move_to(from, &lift, false, 1.0, true),
                style.move_to(&lift, &above, false, 1.0, true),
                style.move_to(&above, &horizontal(pre, yaw), false, 0.8, false),
            ])
        }
        1 => {
            let end = horizontal(at, yaw);
            // The operator holds the gripper still around the bottle before ending the
            // recording (1 s, as a person confirms the pose): a policy run to the time
            // limit learns from these ticks that the reach is over.
            Some(vec![
                style.move_to(from, &end, false, 0.35, false),
                Style::hold(&end, false, FINAL_HOLD_TICKS),
            ])
        }
        _ => None,
    }
}

fn evaluate(ep: &mut Episode) -> Result<Outcome, SimError> {
    let mut failures = Vec::new();
    let bottle = ep.object_id("bottle")?;
    let before = ep.require_pose("bottle")?;
    let tilt = tilt_deg(&before);
    let tool = ep.world.robot().tool_pose(Arm::Right);
    let off = super::planar_distance(&tool, &before);
    let dz = tool.translation.z - before.translation.z;
    if tilt > 30.0 {
        failures.push(Failure {
            name: "knocked over the bottle",
            detail: format!("bottle tilted {tilt:.0} degrees"),
        });
    }
    // The paper's check: close the gripper by hand; the bottle must be grasped.
    ep.manual_hold(6, true)?;
    ep.manual_move(Vector3::new(0.0, 0.0, 0.05), 5, true)?;
    ep.manual_hold(3, true)?;
    let after = ep.require_pose("bottle")?;
    let rise = after.translation.z - before.translation.z;
    let held = ep.world.grasped_by(bottle, Arm::Right) && rise > 0.03;
    if !held && failures.is_empty() {
        failures.push(Failure {
            name: "bottle not between the fingers",
            detail: format!("bottle rose {rise:.3} m"),
        });
    }
    Ok(Outcome {
        success: held && failures.is_empty(),
        detail: format!(
            "tool {:.1} cm from the bottle axis ({:.1} cm above its centre), bottle tilt {tilt:.0} deg, rose {:.1} cm after closing and lifting",
            off * 100.0,
            dz * 100.0,
            rise * 100.0
        ),
        failures,
    })
}

/// (a) Reaching.
pub(super) const REACHING_TASK: TaskFns = TaskFns {
    info: INFO,
    build,
    prepare: super::nothing_to_prepare,
    plan,
    judge: evaluate,
    regions: || vec![("bottle", REGION)],
    rests_in: super::rests_in_world,
};
