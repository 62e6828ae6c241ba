//! (f) Nail: align the claws of a hammer held in the right gripper underneath the head
//! of a nail standing in a board. Success: lifting the gripper by hand pulls the nail.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use super::{Episode, Failure, Outcome, Split, TaskFns, TaskInfo, TaskState, down, point_region};
use crate::SimError;
use crate::kinematics::Arm;
use crate::motion::{Segment, Style};
use crate::scene::ShapeKind;
use crate::world::{BodyKind, ObjectPart, SliderSpec, World};

const NAIL_INFO: TaskInfo = TaskInfo {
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
/// Steel nail: shank and head, 57 g.
const NAIL_MASS_KG: f64 = 0.057;
/// The three training start poses of the gripper (x, y, yaw of the hammer's handle):
/// right of, behind-right of and behind the nail, as in the paper's Fig. 7a.
pub const STARTS: [[f64; 3]; 3] = [[0.36, -0.36, 0.9], [0.30, -0.18, 0.35], [0.40, -0.42, 1.25]];
/// Hammer geometry in its own frame (x along the handle, z up): grasp point behind the
/// handle's centre, claw slot centre ahead of it, slot's top below the handle's axis.
const GRASP_BEHIND: f64 = 0.05;
const SLOT_AHEAD: f64 = 0.156;
const SLOT_TOP_BELOW: f64 = 0.041;

/// Bearing (rad, about the world's z) of a start's tool point seen from the nail.
fn bearing(start: [f64; 3]) -> f64 {
    (start[1] - NAIL[1]).atan2(start[0] - NAIL[0])
}

/// The pairs of training starts that are neighbours around the nail: the starts ordered
/// by their bearing from the nail, each with the next (not the first with the last: the
/// starts span less than a half turn, so those two lie across the whole fan).
pub fn neighbour_pairs() -> Vec<(usize, usize)> {
    let mut order: Vec<usize> = (0..STARTS.len()).collect();
    order.sort_by(|a, b| bearing(STARTS[*a]).total_cmp(&bearing(STARTS[*b])));
    order.windows(2).map(|w| (w[0], w[1])).collect()
}

/// The test start between two training starts: the midpoint of position and yaw.
pub fn midpoint(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        (a[0] + b[0]) / 2.0,
        (a[1] + b[1]) / 2.0,
        (a[2] + b[2]) / 2.0,
    ]
}

fn board_top(world: &World) -> f64 {
    world.table_height() + 2.0 * BOARD_HALF[2]
}

fn build(world: &mut World, split: Split, rng: &mut Pcg64Mcg) -> Result<TaskState, SimError> {
    let top = world.table_height();
    let wood = [0.6, 0.45, 0.3, 1.0];
    let board = world.add_fixed_box(
        "board",
        Vector3::from(BOARD_HALF),
        &Isometry3::translation(NAIL[0], NAIL[1], top + BOARD_HALF[2]),
        0.8,
        wood,
    );
    // The nail: a body on a slider out of the board, held by friction. Slider-joined
    // bodies do not collide, so the shank passes into the board.
    let bt = board_top(world);
    let steel = [0.75, 0.75, 0.8, 1.0];
    let upright = UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
    let part = |hh: f64, r: f64, z: f64| {
        ObjectPart::new(
            ShapeKind::Cylinder {
                half_height: hh as f32,
                radius: r as f32,
            },
            Isometry3::from_parts(Translation3::new(0.0, 0.0, z), upright),
            steel,
        )
    };
    let parts = [
        part(SHANK_OUT / 2.0, SHANK_R, SHANK_OUT / 2.0),
        part(HEAD_HALF, HEAD_R, SHANK_OUT + HEAD_HALF),
    ];
    let nail = world.add_object(
        "nail",
        BodyKind::Dynamic,
        &Isometry3::translation(NAIL[0], NAIL[1], bt),
        &parts,
        NAIL_MASS_KG,
        0.6,
    );
    world.add_slider(
        board,
        nail,
        &SliderSpec {
            axis: Vector3::z(),
            parent_anchor: Vector3::new(0.0, 0.0, BOARD_HALF[2]),
            child_anchor: Vector3::zeros(),
            travel_m: [0.0, 0.05],
            holding_force_n: NAIL_HOLD_N,
        },
    )?;

    // Start: one of three poses (train) or the midpoint of two neighbouring ones (test).
    let s = match split {
        Split::Train => STARTS[rng.random_range(0..STARTS.len())],
        Split::Test => {
            let pairs = neighbour_pairs();
            // Drawn as before the seeds went round the pairs, so the rest of the stream
            // is unchanged.
            let _ = rng.random_range(0..pairs.len());
            let (a, b) = pairs[super::test_state_index(world, pairs.len())];
            midpoint(STARTS[a], STARTS[b])
        }
    };
    let z = bt + SHANK_OUT + SLOT_TOP_BELOW + 0.03;
    Ok(TaskState {
        objects: vec![("nail", nail), ("board", board)],
        goals: vec![("nail", Isometry3::translation(NAIL[0], NAIL[1], bt))],
        start: down(s[0], s[1], z, s[2]),
        ..TaskState::default()
    })
}

/// Puts the hammer into the closed gripper at its start pose (after the arm got there).
fn put_hammer_in_hand(ep: &mut Episode) -> Result<(), SimError> {
    let tool = ep.world.robot().tool_pose(Arm::Right);
    let dir = tool.rotation * Vector3::z();
    let yaw = dir.y.atan2(dir.x);
    let centre = tool.translation.vector + dir * GRASP_BEHIND;
    let hammer = super::props::hammer(
        &mut ep.world,
        &Isometry3::from_parts(
            Translation3::from(centre),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
        ),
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

fn plan(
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

fn evaluate(ep: &mut Episode) -> Result<Outcome, SimError> {
    let hammer = ep.object_id("hammer")?;
    let before = ep.require_pose("nail")?.translation.z;
    ep.manual_move(Vector3::new(0.0, 0.0, 0.06), 8, true)?;
    ep.manual_hold(4, true)?;
    let rise = ep.require_pose("nail")?.translation.z - before;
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

/// (f) Nail.
pub(super) const NAIL_TASK: TaskFns = TaskFns {
    info: NAIL_INFO,
    build,
    prepare: put_hammer_in_hand,
    plan,
    judge: evaluate,
    regions: || vec![("nail", point_region(NAIL, 0.0))],
    rests_in: super::rests_in_world,
};
