//! (f) Nail: align the claws of a hammer held in the right gripper underneath the head
//! of a nail standing in a board. Success: lifting the gripper by hand pulls the nail.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;
use rapier3d::prelude::*;

use super::{Episode, Failure, Outcome, Split, TaskInfo, TaskState, down};
use crate::SimError;
use crate::kinematics::Arm;
use crate::operator::{Segment, Style};
use crate::scene::{ShapeKind, colour_user_data};
use crate::world::{BodyKind, Object, ObjectPart, World};

pub(super) const INFO: TaskInfo = TaskInfo {
    description: "slide the claws of a hammer held in the gripper under the head of a nail",
    success_rule: "lifting the gripper 6 cm by hand pulls the nail at least 1.5 cm out of its board",
    typical_failures: &["missed the nail", "dropped the hammer"],
    train_states: Some(3),
    test_states: Some(2),
    time_limit_ticks: 100,
    table_i_length: 38,
    uses_left_arm: false,
};

/// The nail's fixed place (x, y).
pub const NAIL: [f64; 2] = [0.56, -0.10];
const BOARD_HALF: [f64; 3] = [0.06, 0.06, 0.015];
/// Shank above the board (m) and its radius.
const SHANK_OUT: f64 = 0.03;
const SHANK_R: f64 = 0.004;
const HEAD_R: f64 = 0.0175;
const HEAD_HALF: f64 = 0.003;
/// Force holding the nail in its board (N).
const NAIL_HOLD_N: f64 = 3.0;
/// The three training start poses of the gripper (x, y, yaw of the hammer's handle):
/// right of, behind-right of and behind the nail, as in the paper's Fig. 7a.
pub const STARTS: [[f64; 3]; 3] = [[0.36, -0.36, 0.9], [0.30, -0.18, 0.35], [0.40, -0.42, 1.25]];
/// Hammer geometry in its own frame (x along the handle, z up): grasp point behind the
/// handle's centre, claw slot centre ahead of it, slot's top below the handle's axis.
const GRASP_BEHIND: f64 = 0.05;
const SLOT_AHEAD: f64 = 0.156;
const SLOT_TOP_BELOW: f64 = 0.041;

fn board_top(world: &World) -> f64 {
    world.table_height() + 2.0 * BOARD_HALF[2]
}

pub(super) fn build(
    world: &mut World,
    split: Split,
    rng: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
    let top = world.table_height();
    let wood = [0.6, 0.45, 0.3, 1.0];
    let board = world.add_fixed_box(
        "board",
        Vector3::from(BOARD_HALF),
        &Isometry3::translation(NAIL[0], NAIL[1], top + BOARD_HALF[2]),
        0.8,
        wood,
    );
    // The nail: a body on a prismatic joint out of the board, held by friction (a motor
    // at zero speed with a force limit). Its shank does not collide with the board.
    let bt = board_top(world);
    let steel = [0.75, 0.75, 0.8, 1.0];
    let physics = world.physics_mut();
    let nail_body = physics.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(Vec3::new(NAIL[0] as f32, NAIL[1] as f32, bt as f32))
            .build(),
    );
    let upright = UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
    let mut nail_colliders = Vec::new();
    for (hh, r, z) in [
        (SHANK_OUT / 2.0, SHANK_R, SHANK_OUT / 2.0),
        (HEAD_HALF, HEAD_R, SHANK_OUT + HEAD_HALF),
    ] {
        let pose = crate::robot::to_rapier(&Isometry3::from_parts(
            Translation3::new(0.0, 0.0, z),
            upright,
        ));
        let c = ColliderBuilder::cylinder(hh as f32, r as f32)
            .position(pose)
            .density(7800.0)
            .friction(0.6)
            .collision_groups(InteractionGroups::new(
                Group::GROUP_3,
                Group::ALL ^ Group::GROUP_4,
                InteractionTestMode::And,
            ))
            .user_data(colour_user_data(steel))
            .build();
        nail_colliders.push(physics.colliders.insert_with_parent(
            c,
            nail_body,
            &mut physics.bodies,
        ));
    }
    let board_body = world
        .object(board)
        .map(|o| o.body)
        .ok_or_else(|| SimError::Build("no board".into()))?;
    if let Some(o) = world.object(board) {
        for c in o.colliders.clone() {
            if let Some(col) = world.physics_mut().colliders.get_mut(c) {
                col.set_collision_groups(InteractionGroups::new(
                    Group::GROUP_4,
                    Group::ALL ^ Group::GROUP_3,
                    InteractionTestMode::And,
                ));
            }
        }
    }
    let joint = PrismaticJointBuilder::new(Vec3::Z)
        .local_anchor1(Vec3::new(0.0, 0.0, BOARD_HALF[2] as f32))
        .local_anchor2(Vec3::ZERO)
        .limits([0.0, 0.05])
        .motor_velocity(0.0, 1.0)
        .motor_max_force(NAIL_HOLD_N as f32)
        .contacts_enabled(false)
        .build();
    world
        .physics_mut()
        .impulse_joints
        .insert(board_body, nail_body, joint, true);
    let nail = world.register_object(Object {
        name: "nail".into(),
        body: nail_body,
        colliders: nail_colliders,
        colour: steel,
    });

    // Start: one of three poses (train) or the midpoint of two neighbouring ones (test).
    let k = rng.random_range(0..3);
    let s = match split {
        Split::Train => STARTS[k],
        Split::Test => {
            let (a, b) = (STARTS[k.min(1)], STARTS[k.min(1) + 1]);
            [
                (a[0] + b[0]) / 2.0,
                (a[1] + b[1]) / 2.0,
                (a[2] + b[2]) / 2.0,
            ]
        }
    };
    let z = bt + SHANK_OUT + SLOT_TOP_BELOW + 0.03;
    Ok(TaskState {
        objects: vec![("nail", nail), ("board", board)],
        goals: vec![("nail", Isometry3::translation(NAIL[0], NAIL[1], bt))],
        start: down(s[0], s[1], z, s[2]),
        params: vec![],
        initial: vec![],
    })
}

/// Puts the hammer into the closed gripper at its start pose (after the arm got there).
pub(super) fn put_hammer_in_hand(ep: &mut Episode) -> Result<(), SimError> {
    let tool = ep.world.robot().tool_pose(Arm::Right);
    let dir = tool.rotation * Vector3::z();
    let yaw = dir.y.atan2(dir.x);
    let centre = tool.translation.vector + dir * GRASP_BEHIND;
    let wood = [0.9, 0.75, 0.35, 1.0];
    let steel = [0.35, 0.35, 0.4, 1.0];
    let head_x = 0.11;
    let prong = |y: f64| {
        ObjectPart::new(
            ShapeKind::Box {
                half_extents: [0.025, 0.003, 0.004],
            },
            Isometry3::translation(head_x + 0.016 + 0.025, y, -0.045),
            steel,
        )
    };
    let hammer = ep.world.add_object(
        "hammer",
        BodyKind::Dynamic,
        &Isometry3::from_parts(
            Translation3::from(centre),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        ),
        &[
            ObjectPart::at_origin(
                ShapeKind::Box {
                    half_extents: [0.11, 0.0125, 0.0125],
                },
                wood,
            ),
            ObjectPart::new(
                ShapeKind::Box {
                    half_extents: [0.016, 0.016, 0.045],
                },
                Isometry3::translation(head_x, 0.0, 0.0),
                steel,
            ),
            prong(0.0075),
            prong(-0.0075),
        ],
        0.15,
        0.9,
    );
    ep.state.objects.push(("hammer", hammer));
    for _ in 0..8 {
        ep.world
            .robot_mut()
            .set_target(Arm::Right, &ep.state.start, true)?;
        ep.world.step();
    }
    Ok(())
}

pub(super) fn plan(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    _rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    let bt = board_top(&ep.world);
    let dir = from.rotation * Vector3::z();
    let dir = Vector3::new(dir.x, dir.y, 0.0).normalize();
    let yaw = dir.y.atan2(dir.x);
    let nail = Vector3::new(NAIL[0], NAIL[1], 0.0);
    // The slot's top 4 mm under the nail head.
    let z = bt + SHANK_OUT - 0.004 + SLOT_TOP_BELOW;
    let end = nail - dir * (GRASP_BEHIND + SLOT_AHEAD);
    let pre = end - dir * 0.07;
    match stage {
        0 => {
            let p = down(pre.x, pre.y, z + 0.02, yaw);
            let q = down(pre.x, pre.y, z, yaw);
            // Careful, like a person lining up a tool: slow, with a look before sliding in.
            Some(vec![
                style.move_to(from, &p, true, 0.5, true),
                style.move_to(&p, &q, true, 0.25, false),
                Style::hold(&q, true, 4),
            ])
        }
        1 => {
            let e = down(end.x, end.y, z, yaw);
            Some(vec![
                style.move_to(from, &e, true, 0.12, false),
                Style::hold(&e, true, 3),
            ])
        }
        _ => None,
    }
}

pub(super) fn evaluate(ep: &mut Episode) -> Result<Outcome, SimError> {
    let nail = ep.object_id("nail")?;
    let hammer = ep.object_id("hammer")?;
    let before = ep.world.object_pose(nail).map_or(0.0, |p| p.translation.z);
    ep.manual_move(Vector3::new(0.0, 0.0, 0.06), 8, true)?;
    ep.manual(&[ep.world.robot().target(Arm::Right); 4], true)?;
    let rise = ep.world.object_pose(nail).map_or(0.0, |p| p.translation.z) - before;
    let mut failures = Vec::new();
    if !ep.world.grasped_by(hammer, Arm::Right) {
        failures.push(Failure {
            name: "dropped the hammer",
            detail: "the pads no longer touch the hammer".into(),
        });
    }
    if rise < 0.015 {
        failures.push(Failure {
            name: "missed the nail",
            detail: format!("the nail rose {:.1} cm", rise * 100.0),
        });
    }
    Ok(Outcome {
        success: rise >= 0.015,
        detail: format!(
            "the nail rose {:.1} cm when the gripper was lifted",
            rise * 100.0
        ),
        failures,
    })
}
