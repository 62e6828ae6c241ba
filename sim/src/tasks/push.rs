//! (c) Pushing: push a LEGO-like block into a fixed target zone with the closed gripper.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use super::{
    Episode, Failure, Outcome, Region, Split, TaskFns, TaskInfo, TaskState, down, table_marker,
    tilt_deg,
};
use crate::SimError;
use crate::motion::{Segment, Style};
use crate::world::World;

const PUSHING_INFO: TaskInfo = TaskInfo {
    description: "push a block from a 20 x 40 cm area into a fixed target zone with the closed gripper",
    success_rule: "at rest, the block's centre lies inside the 16 x 16 cm zone and the block is upright; the gripper stayed closed all episode and the block never left the table",
    typical_failures: &[
        "block stuck at the zone's boundary",
        "block toppled",
        "opened the gripper",
        "lifted the block off the table",
        "did not move the block",
    ],
    train_states: None,
    test_states: None,
    time_limit_ticks: 160,
    table_i_length: 58,
    uses_left_arm: false,
};

/// The target zone's centre (x, y).
pub const ZONE: [f64; 2] = [0.52, 0.15];
/// Half size of the zone (m).
pub const ZONE_HALF: f64 = 0.08;
/// Where the block starts: a 40 x 20 cm area to the right (-y) of the zone, 40 cm along
/// y and 20 cm along x (the PR2-like arm cannot push top-down beyond x = 0.65 m).
pub const REGION: Region = ([0.42, 0.62], [-0.45, -0.05]);
/// Block half extents (a 2x4 brick, 6.4 x 3.2 x 2.4 cm).
pub const BLOCK_HALF: [f64; 3] = [0.032, 0.016, 0.012];
/// The gripper starts right of the block area, at top / middle / bottom positions.
pub const START_X: [f64; 3] = [0.42, 0.52, 0.62];
const START_Y: f64 = -0.55;
/// How far the block's centre may rise above where it lay before it counts as lifted.
const LIFT_TOLERANCE_M: f64 = 0.008;
/// Tool-point height above the table while pushing (fingertips 1.3 cm above it).
const PUSH_HEIGHT: f64 = 0.028;

fn build(world: &mut World, split: Split, rng: &mut Pcg64Mcg) -> Result<TaskState, SimError> {
    let (x, y) = super::sample_region(rng, split, REGION);
    let yaw = rng.random_range(0.0..std::f64::consts::PI);
    let start_x = START_X[rng.random_range(0..3)];
    let top = world.table_height();
    let pose = Isometry3::from_parts(
        nalgebra::Translation3::new(x, y, top + BLOCK_HALF[2]),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    );
    let block = world.add_box(
        "block",
        Vector3::from(BLOCK_HALF),
        &pose,
        0.03,
        0.5,
        [0.85, 0.15, 0.12, 1.0],
    );
    world.set_markers(vec![table_marker(
        world,
        "zone",
        ZONE[0],
        ZONE[1],
        [ZONE_HALF as f32; 2],
        [1.0, 0.9, 0.1],
    )]);
    Ok(TaskState {
        objects: vec![("block", block)],
        goals: vec![("zone", Isometry3::translation(ZONE[0], ZONE[1], top))],
        start: down(start_x, START_Y, top + PUSH_HEIGHT, 0.0),
        ..TaskState::default()
    })
}

fn plan(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    if stage > 12 {
        return None;
    }
    let block = ep.pose_of("block")?.translation.vector;
    let top = ep.world.table_height();
    let goal = Vector3::new(ZONE[0], ZONE[1], block.z);
    let to_goal = goal - block;
    let dist = to_goal.norm();
    let low = top + PUSH_HEIGHT;
    if dist < 0.03 {
        // Done: back off and up.
        let up = down(from.translation.x, from.translation.y, top + 0.10, 0.0);
        return if from.translation.z > top + 0.08 {
            None
        } else {
            Some(vec![style.move_to(from, &up, true, 1.0, false)])
        };
    }
    let dir = to_goal / dist;
    // Stand behind the block (half its diagonal plus the fingers' half width).
    let behind = block - dir * (0.036 + 0.02 + rng.random_range(0.0..0.01));
    let yaw = dir.y.atan2(dir.x);
    let behind_pose = down(behind.x, behind.y, low, yaw);
    let mut segs = Vec::new();
    let here = from.translation.vector;
    // If the way to the push point crosses the block, go over it. Only a block between
    // here and there is in the way: after a push the gripper stands just behind the
    // block, and the next push point is a few centimetres from it (a person slides on,
    // they do not hop over a block that is not in the way).
    let to_behind = behind - here;
    let crosses = {
        let t = (block - here).dot(&to_behind) / to_behind.norm_squared().max(1e-9);
        let closest = here + to_behind * t.clamp(0.0, 1.0);
        to_behind.norm() > 0.03
            && (0.0..1.0).contains(&t)
            && (Vector3::new(closest.x - block.x, closest.y - block.y, 0.0)).norm() < 0.06
    };
    // Otherwise the hand slides there at pushing height, as a person would: going
    // over the top only when needed keeps the hand's height one mode, not two.
    if crosses {
        let up = down(here.x, here.y, top + 0.07, yaw);
        let over = down(behind.x, behind.y, top + 0.07, yaw);
        segs.push(style.move_to(from, &up, true, 1.0, false));
        segs.push(style.move_to(&up, &over, true, 1.0, true));
        segs.push(style.move_to(&over, &behind_pose, true, 0.7, false));
    } else {
        segs.push(style.move_to(from, &behind_pose, true, 0.7, false));
    }
    // Push toward the zone's centre, in one go (the next stage corrects the direction
    // when the block turned on the way).
    let end = behind + dir * (dist + 0.005);
    let end_pose = down(end.x, end.y, low, yaw);
    segs.push(style.move_to(&behind_pose, &end_pose, true, 0.6, false));
    Some(segs)
}

fn evaluate(ep: &mut Episode) -> Result<Outcome, SimError> {
    let block = ep.require_pose("block")?;
    let (dx, dy) = (block.translation.x - ZONE[0], block.translation.y - ZONE[1]);
    let inside = dx.abs() <= ZONE_HALF && dy.abs() <= ZONE_HALF;
    let tilt = tilt_deg(&block);
    // A brick lying on its side has its z axis horizontal; on its end, too: both "toppled".
    let upright = !(30.0..=150.0).contains(&tilt);
    let mut failures = Vec::new();
    if !upright {
        failures.push(Failure {
            name: "block toppled",
            detail: format!("block tilted {tilt:.0} degrees"),
        });
    }
    // Pushed, not carried: the gripper closed at every tick, the block's centre never
    // more than 8 mm above where it lay (a brick tipping onto an edge rises 1.4 cm).
    let opened = ep.log.iter().filter(|t| !t.closed).count();
    if opened > 0 {
        failures.push(Failure {
            name: "opened the gripper",
            detail: format!("gripper open at {opened} ticks"),
        });
    }
    let rest_z = ep.state.initial_pose("block")?.translation.z;
    let highest = ep
        .trajectory_of("block")?
        .iter()
        .map(|p| p.translation.z)
        .fold(rest_z, f64::max);
    let lifted = highest - rest_z > LIFT_TOLERANCE_M;
    if lifted {
        failures.push(Failure {
            name: "lifted the block off the table",
            detail: format!("block rose {:.1} cm", (highest - rest_z) * 100.0),
        });
    }
    let start = ep.state.initial_pose("block")?.translation.vector;
    let moved = (block.translation.vector - start).xy().norm();
    if moved < 0.01 {
        failures.push(Failure {
            name: "did not move the block",
            detail: format!("block moved {:.1} cm", moved * 100.0),
        });
    }
    let outside_by = (dx.abs() - ZONE_HALF).max(dy.abs() - ZONE_HALF);
    if !inside && outside_by < 0.03 {
        failures.push(Failure {
            name: "block stuck at the zone's boundary",
            detail: format!("{:.1} cm outside", outside_by * 100.0),
        });
    }
    Ok(Outcome {
        success: inside && upright && opened == 0 && !lifted,
        detail: format!(
            "block {:.1} cm, {:.1} cm from the zone centre",
            dx * 100.0,
            dy * 100.0
        ),
        failures,
    })
}

/// (c) Pushing.
pub(super) const PUSHING_TASK: TaskFns = TaskFns {
    info: PUSHING_INFO,
    build,
    prepare: super::nothing_to_prepare,
    plan,
    judge: evaluate,
    regions: || vec![("block", REGION)],
    rests_in: super::rests_in_world,
};
