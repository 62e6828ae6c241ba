//! Insertion tasks with the left gripper holding the receiving part: (e) cube, a block
//! into the slot of a shape-sorting cube. The left gripper holds the receiver by
//! friction, so it yields to enough force, as the paper's did.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use super::{Episode, Failure, Outcome, Split, TaskInfo, TaskState, down, planar_distance};
use crate::SimError;
use crate::kinematics::Arm;
use crate::operator::{Segment, Style};
use crate::scene::ShapeKind;
use crate::world::{BodyKind, ObjectPart, World};

pub(super) const CUBE_INFO: TaskInfo = TaskInfo {
    description: "insert a block into the matching slot of a shape-sorting cube held by the left gripper",
    success_rule: "the block's centre is below the cube's top, inside the slot",
    typical_failures: &["stopped short of the slot", "dropped the block"],
    train_states: Some(6),
    test_states: Some(5),
    time_limit_ticks: 110,
    table_i_length: 37,
    uses_left_arm: true,
};

/// The cube's two training positions (x, y), 14 cm apart.
pub const CUBE_AT: [[f64; 2]; 2] = [[0.50, 0.06], [0.50, 0.20]];
/// The block's three training positions, a triangle of 12 cm sides.
pub const BLOCK_AT: [[f64; 2]; 3] = [[0.44, -0.26], [0.56, -0.26], [0.50, -0.156]];
const CUBE_HALF: f64 = 0.04;
const WALL: f64 = 0.004;
/// Half width of the square slot in the cube's top (a 4.4 cm slot: 4 mm of play around
/// the 3.6 cm block).
const SLOT_HALF: f64 = 0.022;
/// Block half extents: 3.6 x 3.6 x 5 cm, standing.
const BLOCK_HALF: [f64; 3] = [0.018, 0.018, 0.025];
/// Height of the cube's bottom above the table while held.
const CUBE_LIFT: f64 = 0.01;

fn cube_parts() -> Vec<ObjectPart> {
    let red = [0.9, 0.2, 0.15, 1.0];
    let yellow = [1.0, 0.8, 0.1, 1.0];
    let h = CUBE_HALF;
    let w = WALL / 2.0;
    let mut parts = vec![
        // bottom and four walls
        ObjectPart::new(
            ShapeKind::Box {
                half_extents: [h as f32, h as f32, w as f32],
            },
            Isometry3::translation(0.0, 0.0, -h + w),
            red,
        ),
        ObjectPart::new(
            ShapeKind::Box {
                half_extents: [w as f32, h as f32, h as f32],
            },
            Isometry3::translation(h - w, 0.0, 0.0),
            red,
        ),
        ObjectPart::new(
            ShapeKind::Box {
                half_extents: [w as f32, h as f32, h as f32],
            },
            Isometry3::translation(-h + w, 0.0, 0.0),
            red,
        ),
        ObjectPart::new(
            ShapeKind::Box {
                half_extents: [h as f32, w as f32, h as f32],
            },
            Isometry3::translation(0.0, h - w, 0.0),
            red,
        ),
        ObjectPart::new(
            ShapeKind::Box {
                half_extents: [h as f32, w as f32, h as f32],
            },
            Isometry3::translation(0.0, -h + w, 0.0),
            red,
        ),
    ];
    // the top, in four plates around the slot
    let side = (h - SLOT_HALF) / 2.0;
    let off = SLOT_HALF + side;
    for (x, y, hx, hy) in [
        (off, 0.0, side, h),
        (-off, 0.0, side, h),
        (0.0, off, SLOT_HALF, side),
        (0.0, -off, SLOT_HALF, side),
    ] {
        parts.push(ObjectPart::new(
            ShapeKind::Box {
                half_extents: [hx as f32, hy as f32, w as f32],
            },
            Isometry3::translation(x, y, h - w),
            yellow,
        ));
    }
    parts
}

pub(super) fn build_cube(
    world: &mut World,
    split: Split,
    rng: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
    let (ci, bi) = (rng.random_range(0..2), rng.random_range(0..3));
    let (cube, block) = match split {
        Split::Train => (CUBE_AT[ci], BLOCK_AT[bi]),
        Split::Test => {
            // Midpoints of two adjacent training positions, for the cube or the block.
            let (a, b) = (BLOCK_AT[bi], BLOCK_AT[(bi + 1) % 3]);
            if rng.random_bool(0.4) {
                (
                    [
                        (CUBE_AT[0][0] + CUBE_AT[1][0]) / 2.0,
                        (CUBE_AT[0][1] + CUBE_AT[1][1]) / 2.0,
                    ],
                    BLOCK_AT[bi],
                )
            } else {
                (CUBE_AT[ci], [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0])
            }
        }
    };
    let top = world.table_height();
    let block_id = world.add_object(
        "block",
        BodyKind::Dynamic,
        &Isometry3::translation(block[0], block[1], top + BLOCK_HALF[2]),
        &[ObjectPart::at_origin(
            ShapeKind::Box {
                half_extents: BLOCK_HALF.map(|v| v as f32),
            },
            [0.1, 0.4, 0.95, 1.0],
        )],
        0.04,
        0.5,
    );
    Ok(TaskState {
        objects: vec![("block", block_id)],
        goals: vec![(
            "cube",
            Isometry3::translation(cube[0], cube[1], top + CUBE_LIFT + CUBE_HALF),
        )],
        start: down(0.42, -0.45, top + 0.22, 0.0),
        params: vec![],
        initial: vec![],
    })
}

/// The left gripper's pose holding the cube: pointing along -y from the cube's left,
/// fingers closing along x on the cube's walls.
fn left_hold_pose(cube: &Isometry3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(cube.translation.vector),
        UnitQuaternion::from_euler_angles(0.0, 0.0, -std::f64::consts::FRAC_PI_2),
    )
}

/// Moves the left gripper to the cube's place, puts the cube in it and closes it.
pub(super) fn put_cube_in_left_hand(ep: &mut Episode) -> Result<(), SimError> {
    let cube_pose = ep
        .state
        .goal("cube")
        .ok_or_else(|| SimError::Config("no cube place".into()))?;
    let hold = left_hold_pose(&cube_pose);
    let from = ep.world.robot().target(Arm::Left);
    let mut over = hold;
    over.translation.z += 0.15;
    let mut from_high = from;
    from_high.translation.z = from_high.translation.z.max(over.translation.z);
    let right = ep.state.start;
    for (a, b) in [(from, from_high), (from_high, over), (over, hold)] {
        for k in 1..=8 {
            let s = f64::from(k) / 8.0;
            let t = Isometry3::from_parts(
                Translation3::from(a.translation.vector.lerp(&b.translation.vector, s)),
                a.rotation.slerp(&b.rotation, s),
            );
            ep.world.robot_mut().set_target(Arm::Left, &t, false)?;
            ep.world.robot_mut().set_target(Arm::Right, &right, false)?;
            ep.world.step();
        }
    }
    for _ in 0..5 {
        ep.world.robot_mut().set_target(Arm::Left, &hold, false)?;
        ep.world.step();
    }
    let cube = ep.world.add_object(
        "cube",
        BodyKind::Dynamic,
        &cube_pose,
        &cube_parts(),
        0.2,
        0.6,
    );
    ep.state.objects.push(("cube", cube));
    for _ in 0..8 {
        ep.world.robot_mut().set_target(Arm::Left, &hold, true)?;
        ep.world.robot_mut().set_target(Arm::Right, &right, false)?;
        ep.world.step();
    }
    Ok(())
}

pub(super) fn plan_cube(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    _rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    let top = ep.world.table_height();
    match stage {
        0 => {
            let b = ep.pose_of("block")?;
            let axis = b.rotation * Vector3::x();
            let yaw = axis.y.atan2(axis.x);
            let at = down(
                b.translation.x,
                b.translation.y,
                top + 2.0 * BLOCK_HALF[2] - 0.012,
                yaw,
            );
            let mut above = at;
            above.translation.z += 0.10;
            let mut lifted = at;
            lifted.translation.z = top + 0.17;
            Some(vec![
                style.move_to(from, &above, false, 1.0, true),
                style.move_to(&above, &at, false, 0.4, false),
                Style::hold(&at, false, 1),
                Style::hold(&at, true, 3),
                style.move_to(&at, &lifted, true, 0.8, false),
            ])
        }
        1 => {
            // Over the slot, the block's edges aligned with it (the measured grasp offset
            // is corrected), then down through it.
            let cube = ep.pose_of("cube")?;
            let block = ep.pose_of("block")?;
            let tool = ep.world.robot().tool_pose(Arm::Right);
            let offset = block.translation.vector - tool.translation.vector;
            let cube_axis = cube.rotation * Vector3::x();
            let block_axis = block.rotation * Vector3::x();
            let gripper_yaw = {
                let z = tool.rotation * Vector3::z();
                z.y.atan2(z.x)
            };
            // Turn the gripper by the block's misalignment with the slot (mod 90 deg).
            let mis = (block_axis.y.atan2(block_axis.x) - cube_axis.y.atan2(cube_axis.x)
                + std::f64::consts::FRAC_PI_4)
                .rem_euclid(std::f64::consts::FRAC_PI_2)
                - std::f64::consts::FRAC_PI_4;
            let yaw = gripper_yaw - mis;
            let slot = cube.translation.vector + cube.rotation * Vector3::new(0.0, 0.0, CUBE_HALF);
            let xy = slot - Vector3::new(offset.x, offset.y, 0.0);
            let tool_above = slot.z + 0.03 + BLOCK_HALF[2] - offset.z;
            let over = down(xy.x, xy.y, tool_above, yaw);
            // Down into the slot while circling 2.5 mm around its axis (a person's
            // wiggle), until the block's bottom is 3 cm in; then let go.
            let depth = 0.03;
            let z_end = slot.z - depth + BLOCK_HALF[2] - offset.z;
            let mut segs = vec![
                style.move_to(from, &over, true, 1.0, true),
                Style::hold(&over, true, 1),
            ];
            let mut last = over;
            let steps = 7;
            for k in 1..=steps {
                let s = f64::from(k) / f64::from(steps);
                let a = std::f64::consts::TAU * 2.0 * s;
                let r = 0.0025 * (1.0 - s);
                let p = down(
                    xy.x + r * a.cos(),
                    xy.y + r * a.sin(),
                    tool_above + (z_end - tool_above) * s,
                    yaw,
                );
                segs.push(Segment {
                    to: p,
                    closed: true,
                    ticks: 1,
                    noisy: false,
                });
                last = p;
            }
            segs.push(Style::hold(&last, true, 1));
            segs.push(Style::hold(&last, false, 3));
            Some(segs)
        }
        2 => {
            let mut up = *from;
            up.translation.z += 0.08;
            Some(vec![style.move_to(from, &up, false, 0.8, false)])
        }
        _ => None,
    }
}

pub(super) fn evaluate_cube(ep: &mut Episode) -> Result<Outcome, SimError> {
    let block = ep
        .pose_of("block")
        .ok_or_else(|| SimError::Config("no block".into()))?;
    let cube = ep
        .pose_of("cube")
        .ok_or_else(|| SimError::Config("no cube".into()))?;
    let local = cube.inverse() * block;
    let inside = local.translation.z < CUBE_HALF
        && local.translation.x.abs() < SLOT_HALF
        && local.translation.y.abs() < SLOT_HALF;
    let mut failures = Vec::new();
    let above = local.translation.z - CUBE_HALF;
    if !inside {
        if planar_distance(&block, &cube) < 0.05 && above < 0.05 {
            failures.push(Failure {
                name: "stopped short of the slot",
                detail: format!("block {:.1} cm above the slot", above * 100.0),
            });
        } else if ep
            .state
            .initial_pose("block")
            .is_some_and(|b0| planar_distance(&b0, &block) > 0.03)
            && block.translation.z < ep.world.table_height() + BLOCK_HALF[2] + 0.01
        {
            failures.push(Failure {
                name: "dropped the block",
                detail: "block back on the table, away from its start".into(),
            });
        }
    }
    Ok(Outcome {
        success: inside,
        detail: format!(
            "block centre {:.1} cm from the slot axis, {:.1} cm below the cube's top",
            planar_distance(&block, &cube) * 100.0,
            -above * 100.0
        ),
        failures,
    })
}
