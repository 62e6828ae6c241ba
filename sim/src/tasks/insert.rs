//! Insertion tasks with the left gripper holding the receiving part: (e) cube, a block
//! into the slot of a shape-sorting cube. The left gripper holds the receiver by
//! friction, so it yields to enough force, as the paper's did.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use super::{
    Episode, Failure, Outcome, Split, TaskFns, TaskInfo, TaskState, down, grasp_segments,
    planar_distance, x_yaw,
};
use crate::SimError;
use crate::kinematics::Arm;
use crate::motion::{Profile, Segment, Style, straight_line};
use crate::scene::ShapeKind;
use crate::world::{BodyKind, ObjectPart, SnapFitSpec, World};

const CUBE_INFO: TaskInfo = TaskInfo {
    description: "insert a block into the matching slot of a shape-sorting cube held by the left gripper",
    success_rule: "at rest, the whole block (every corner) is below the cube's top face, its centre inside the cube's walls, and released (gripper open, pads off it)",
    typical_failures: &[
        "stopped short of the slot",
        "dropped the block",
        "block half in the slot",
        "block still in the gripper",
        "did not bring the block to the cube",
    ],
    train_states: Some(6),
    test_states: Some(9),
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

fn mid(a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    [(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]
}

/// The split's initial states, `(cube, block)` positions, each drawn equally often.
/// Train: both cube places with the three block places (6). Test (the appendix: "we
/// additionally placed the cube and the block at the midpoints of two adjacent initial
/// positions"): the cube midway between its places with the block at each of its three,
/// and the cube at each place with the block midway between two adjacent ones (3 + 6 =
/// 9).
fn cube_states(split: Split) -> Vec<([f64; 2], [f64; 2])> {
    let mut states = Vec::new();
    match split {
        Split::Train => {
            for c in CUBE_AT {
                for b in BLOCK_AT {
                    states.push((c, b));
                }
            }
        }
        Split::Test => {
            for b in BLOCK_AT {
                states.push((mid(CUBE_AT[0], CUBE_AT[1]), b));
            }
            for c in CUBE_AT {
                for k in 0..BLOCK_AT.len() {
                    states.push((c, mid(BLOCK_AT[k], BLOCK_AT[(k + 1) % BLOCK_AT.len()])));
                }
            }
        }
    }
    states
}

fn build_cube(world: &mut World, split: Split, rng: &mut Pcg64Mcg) -> Result<TaskState, SimError> {
    let states = cube_states(split);
    let drawn = rng.random_range(0..states.len());
    let (cube, block) = states[match split {
        Split::Train => drawn,
        Split::Test => super::test_state_index(world, states.len()),
    }];
    let top = world.table_height();
    let block_id = world.add_box(
        "block",
        Vector3::from(BLOCK_HALF),
        &Isometry3::translation(block[0], block[1], top + BLOCK_HALF[2]),
        0.04,
        0.5,
        [0.1, 0.4, 0.95, 1.0],
    );
    Ok(TaskState {
        objects: vec![("block", block_id)],
        goals: vec![(
            "cube",
            Isometry3::translation(cube[0], cube[1], top + CUBE_LIFT + CUBE_HALF),
        )],
        start: down(0.50, -0.23, top + 0.17, 0.0),
        ..TaskState::default()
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

/// Where to put the right gripper so the part it holds (`held`) is centred over `point`
/// with its x axis aligned to the receiver's modulo `symmetry` (rad): the tool point's
/// x, y (z is `point`'s), the gripper's yaw, and the held part's offset from the tool
/// point (measured now, so a grasp that slipped is corrected).
fn align_over(
    ep: &Episode,
    receiver: &Isometry3<f64>,
    held: &Isometry3<f64>,
    point: &Vector3<f64>,
    symmetry: f64,
) -> (Vector3<f64>, f64, Vector3<f64>) {
    let tool = ep.world.robot().tool_pose(Arm::Right);
    let offset = held.translation.vector - tool.translation.vector;
    let yaw_of = |v: Vector3<f64>| v.y.atan2(v.x);
    let receiver_yaw = x_yaw(receiver);
    let held_yaw = x_yaw(held);
    let gripper_yaw = yaw_of(tool.rotation * Vector3::z());
    // Turning the gripper by the misalignment turns the held part with it.
    let mis = (held_yaw - receiver_yaw + symmetry / 2.0).rem_euclid(symmetry) - symmetry / 2.0;
    (
        point - Vector3::new(offset.x, offset.y, 0.0),
        gripper_yaw - mis,
        offset,
    )
}

/// Moves the left gripper to `hold`, puts the object in it and closes the gripper.
fn put_in_left_hand(
    ep: &mut Episode,
    role: &'static str,
    pose: &Isometry3<f64>,
    hold: &Isometry3<f64>,
    parts: &[ObjectPart],
    mass_kg: f64,
) -> Result<(), SimError> {
    let hold = *hold;
    let from = ep.world.robot().target(Arm::Left);
    let mut over = hold;
    over.translation.z += 0.15;
    let mut from_high = from;
    from_high.translation.z = from_high.translation.z.max(over.translation.z);
    let right = ep.state.start;
    for (a, b) in [(from, from_high), (from_high, over), (over, hold)] {
        for t in straight_line(&a, &b, 8) {
            ep.world.robot_mut().set_target(Arm::Left, &t, false)?;
            ep.world.robot_mut().set_target(Arm::Right, &right, false)?;
            ep.world.step();
        }
    }
    for _ in 0..5 {
        ep.world.robot_mut().set_target(Arm::Left, &hold, false)?;
        ep.world.step();
    }
    let id = ep
        .world
        .add_object(role, BodyKind::Dynamic, pose, parts, mass_kg, 0.6);
    ep.state.objects.push((role, id));
    for _ in 0..8 {
        ep.world.robot_mut().set_target(Arm::Left, &hold, true)?;
        ep.world.robot_mut().set_target(Arm::Right, &right, false)?;
        ep.world.step();
    }
    Ok(())
}

/// Moves the left gripper to the cube's place, puts the cube in it and closes it.
fn put_cube_in_left_hand(ep: &mut Episode) -> Result<(), SimError> {
    let cube_pose = ep.state.goal("cube")?;
    put_in_left_hand(
        ep,
        "cube",
        &cube_pose,
        &left_hold_pose(&cube_pose),
        &cube_parts(),
        0.2,
    )
}

fn plan_cube(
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
            let at = down(
                b.translation.x,
                b.translation.y,
                top + 2.0 * BLOCK_HALF[2] - 0.012,
                x_yaw(&b),
            );
            Some(halting_above(grasp_segments(
                style,
                from,
                &at,
                top + 0.17,
                3,
                0.8,
                false,
            )))
        }
        1 => {
            // Over the slot, the block's edges aligned with it, then down through it.
            let (xy, yaw, tool_above, z_end) = cube_insertion(ep)?;
            let over = down(xy.x, xy.y, tool_above, yaw);
            let mut segs = vec![
                style.move_to(from, &over, true, 1.0, true),
                Style::hold(&over, true, 1),
            ];
            segs.extend(wiggle_down(&xy, yaw, tool_above, z_end, 7));
            Some(segs)
        }
        // A look: in the slot, let go and leave; stuck at its mouth (the paper's typical
        // failure), lift it clear, then align again from where it now sits in the hand
        // and go down again, up to twice.
        2..=7 => {
            let cube = ep.pose_of("cube")?;
            let slot_top = cube.translation.z + CUBE_HALF;
            if !ep.world.robot().gripper_closed(Arm::Right) {
                if from.translation.z > slot_top + 0.06 {
                    return None;
                }
                let mut up = *from;
                up.translation.z += 0.08;
                return Some(vec![style.move_to(from, &up, false, 0.8, false)]);
            }
            let bottom = ep.pose_of("block")?.translation.z - BLOCK_HALF[2];
            if bottom > slot_top + 0.02 {
                let (xy, yaw, _, z_end) = cube_insertion(ep)?;
                let over = down(xy.x, xy.y, from.translation.z, yaw);
                let mut segs = vec![style.move_to(from, &over, true, 0.4, false)];
                segs.extend(wiggle_down(&xy, yaw, over.translation.z, z_end, 5));
                return Some(segs);
            }
            if bottom < slot_top - 0.003 || stage >= 6 {
                return Some(vec![Style::hold(from, false, 3)]);
            }
            let mut up = *from;
            up.translation.z += 0.025;
            Some(vec![Segment {
                to: up,
                closed: true,
                ticks: 3,
                noisy: false,
                profile: Profile::MinimumJerk,
            }])
        }
        _ => None,
    }
}

/// A pick ([`grasp_segments`]) whose approach and descent become one straight line at
/// constant speed from `from` to 3 cm above the grasp (over and down at once, turning as
/// it goes) and the last 3 cm down at the same speed. Where the start is already near
/// the part (plane's wheels, 3.5 cm off in x from the start), the separate approach does
/// the whole sideways move in its first two ticks and then comes straight down: the
/// demonstrations show sideways motion at two samples an episode, all from the start
/// pose, and none after, and the policies learnt to come straight down wherever the part
/// was. Here every tick of the way down moves toward the part.
fn slanted(style: &Style, from: &Isometry3<f64>, mut segs: Vec<Segment>) -> Vec<Segment> {
    if segs.len() < 2 {
        return segs;
    }
    let at = segs[1].to;
    let mut above = at;
    above.translation.z += 0.03;
    segs[0] = style.cruise_to(from, &above, false, 0.4);
    segs[1] = style.cruise_to(&above, &at, false, 0.4);
    segs
}

/// A pick whose approach halts above the part (minimum jerk, as before the flowing
/// approach): an insertion needs the part grasped square, and with the flowing approach
/// 3 of 40 scripted cube insertions jammed at the slot's mouth ("stopped short").
fn halting_above(mut segs: Vec<Segment>) -> Vec<Segment> {
    if let Some(approach) = segs.first_mut() {
        approach.profile = Profile::MinimumJerk;
    }
    segs
}

/// Where the tool goes to put the held block into the cube's slot: the point over the
/// slot (the measured grasp offset corrected), the yaw that aligns the block's edges
/// with the slot's (modulo 90 degrees: the block is square), the tool height 3 cm above
/// the slot and the one with the block's bottom 3 cm in.
fn cube_insertion(ep: &Episode) -> Option<(Vector3<f64>, f64, f64, f64)> {
    let cube = ep.pose_of("cube")?;
    let block = ep.pose_of("block")?;
    let slot = cube.translation.vector + cube.rotation * Vector3::new(0.0, 0.0, CUBE_HALF);
    let (xy, yaw, offset) = align_over(ep, &cube, &block, &slot, std::f64::consts::FRAC_PI_2);
    let tool_above = slot.z + 0.03 + BLOCK_HALF[2] - offset.z;
    let z_end = slot.z - 0.03 + BLOCK_HALF[2] - offset.z;
    Some((xy, yaw, tool_above, z_end))
}

/// Down from `z_from` to `z_end` over `xy` in `steps` ticks while circling 2.5 mm around
/// the axis (a person's wiggle), then a tick to settle.
fn wiggle_down(xy: &Vector3<f64>, yaw: f64, z_from: f64, z_end: f64, steps: u32) -> Vec<Segment> {
    let mut segs = Vec::new();
    let mut last = down(xy.x, xy.y, z_end, yaw);
    for k in 1..=steps {
        let s = f64::from(k) / f64::from(steps);
        let a = std::f64::consts::TAU * 2.0 * s;
        let r = 0.0025 * (1.0 - s);
        last = down(
            xy.x + r * a.cos(),
            xy.y + r * a.sin(),
            z_from + (z_end - z_from) * s,
            yaw,
        );
        segs.push(Segment {
            to: last,
            closed: true,
            ticks: 1,
            noisy: false,
            profile: Profile::MinimumJerk,
        });
    }
    segs.push(Style::hold(&last, true, 1));
    segs
}

fn evaluate_cube(ep: &mut Episode) -> Result<Outcome, SimError> {
    let block = ep.require_pose("block")?;
    let cube = ep.require_pose("cube")?;
    let block_id = ep.object_id("block")?;
    // Every corner of the block, in the cube's frame.
    let local = cube.inverse() * block;
    let corners: Vec<Vector3<f64>> = (0..8)
        .map(|k| {
            let sign = |bit: usize| if k & bit == 0 { -1.0 } else { 1.0 };
            let c = Vector3::new(
                sign(1) * BLOCK_HALF[0],
                sign(2) * BLOCK_HALF[1],
                sign(4) * BLOCK_HALF[2],
            );
            local.translation.vector + local.rotation * c
        })
        .collect();
    let highest = corners
        .iter()
        .map(|c| c.z)
        .fold(f64::NEG_INFINITY, f64::max);
    // Inside the hollow cube: every corner below its top face, the centre within its
    // walls (corners may press into a 4 mm wall by solver slop; a block beside the
    // cube has its centre outside them).
    let inner = CUBE_HALF - WALL;
    let in_footprint = local.translation.x.abs() < inner && local.translation.y.abs() < inner;
    let fully_in = highest < CUBE_HALF && in_footprint;
    let centre_in = local.translation.z < CUBE_HALF
        && local.translation.x.abs() < inner
        && local.translation.y.abs() < inner;
    let released =
        !ep.world.robot().gripper_closed(Arm::Right) && !ep.world.grasped_by(block_id, Arm::Right);
    let mut failures = Vec::new();
    let above = local.translation.z - CUBE_HALF;
    if !released && (fully_in || centre_in) {
        failures.push(Failure {
            name: "block still in the gripper",
            detail: "the block is in the slot but the gripper holds it".into(),
        });
    }
    if centre_in && !fully_in {
        failures.push(Failure {
            name: "block half in the slot",
            detail: format!(
                "its top {:.1} cm above the cube's top",
                (highest - CUBE_HALF) * 100.0
            ),
        });
    } else if !centre_in {
        if planar_distance(&block, &cube) < 0.05 && above < 0.05 {
            failures.push(Failure {
                name: "stopped short of the slot",
                detail: format!("block {:.1} cm above the slot", above * 100.0),
            });
        } else if ep
            .state
            .initial_pose("block")
            .is_ok_and(|b0| planar_distance(&b0, &block) > 0.03)
            && block.translation.z < ep.world.table_height() + BLOCK_HALF[2] + 0.01
        {
            failures.push(Failure {
                name: "dropped the block",
                detail: "block back on the table, away from its start".into(),
            });
        } else if planar_distance(&block, &cube) >= 0.05 {
            // Never carried over: still at its start, or held away from the cube (a
            // policy that lifts it, lets go and grasps it again does this).
            failures.push(Failure {
                name: "did not bring the block to the cube",
                detail: format!(
                    "block {:.1} cm from the cube",
                    planar_distance(&block, &cube) * 100.0
                ),
            });
        } else {
            failures.push(Failure {
                name: "stopped short of the slot",
                detail: format!("block held {:.1} cm above the slot", above * 100.0),
            });
        }
    }
    Ok(Outcome {
        success: fully_in && released,
        detail: format!(
            "block centre {:.1} cm from the slot axis, its top {:.1} cm below the cube's top, released {released}",
            planar_distance(&block, &cube) * 100.0,
            (CUBE_HALF - highest) * 100.0
        ),
        failures,
    })
}

// ---------------------------------------------------------------- (d) plane

const PLANE_INFO: TaskInfo = TaskInfo {
    description: "fit the wheels (a peg under a rectangular base) into the socket of a toy plane held by the left gripper",
    success_rule: "at rest, peg and base sit fully in the socket (within 3 mm) and stay there through knocks on the hub from four sides and a 1 N pull straight up",
    typical_failures: &[
        "did not land the peg in the plane",
        "wheels knocked out by the push",
        "wheels pulled out",
    ],
    // 4 x 4 corner pairs, but the wheels' yaw varies continuously.
    train_states: None,
    test_states: None,
    time_limit_ticks: 120,
    table_i_length: 47,
    uses_left_arm: true,
};

/// Plane centre positions: the corners of a 5 x 8 cm rectangle.
pub const PLANE_AT: [f64; 4] = [0.46, 0.51, 0.08, 0.16];
/// Wheels (in their holder) at the corners of a 7 x 9 cm region.
pub const WHEELS_AT: [f64; 4] = [0.45, 0.52, -0.30, -0.21];
const PLANE_HALF: [f64; 3] = [0.03, 0.07, 0.02];
/// Socket: base recess (half sizes, 2 mm play around the 3 x 2 cm base), 1 cm deep, and
/// the peg hole (1.2 cm square for the 0.8 cm round peg), 2.1 cm deeper. As on a toy,
/// the peg's round tip slides into the hole from up to 6 mm off and a 45-degree lead-in
/// around the recess (`LEAD_IN` wide and high) turns and slides the base into it.
const RECESS_HALF: [f64; 2] = [0.017, 0.012];
const RECESS_DEPTH: f64 = 0.01;
const HOLE_HALF: f64 = 0.006;
/// The holder's hole: looser, so lifting the wheels out never jams.
const HOLDER_HOLE_HALF: f64 = 0.006;
const LEAD_IN: f64 = 0.003;
const WHEEL_RAISE: f64 = 0.003;
/// Friction of the wheels (0.3, nearer ABS on ABS, let a knock push a seated base 4 mm).
const WHEELS_FRICTION: f64 = 0.6;
const HOLE_DEPTH: f64 = 0.021;
const BASE_HALF: [f64; 3] = [0.015, 0.010, 0.005];
/// Peg: a capsule of this radius, 2 cm long in all.
const PEG_RADIUS: f64 = 0.004;
const PEG_LENGTH: f64 = 0.02;
const HUB_HALF: [f64; 3] = [0.01, 0.008, 0.01];
/// Tool point above the base's centre when holding the hub (fingertips 1 mm above the
/// base's top).
const HUB_GRASP: f64 = 0.005 + 0.01 + 0.006;
/// Each of the judge's four knocks on the seated wheels (N s).
const KNOCK_IMPULSE_N_S: f64 = 0.01;
/// The judge's upward pull on the seated wheels (N): five times their weight.
const PULL_N: f64 = 1.0;
/// The force that holds clicked-in wheels in the socket (N).
const SNAP_HOLD_N: f64 = 3.0;
/// Where the socket is along the fuselage (y, plane frame): the front half.
const SOCKET_Y: f64 = -0.03;

/// Boxes filling the slab `z[0]..z[1]` of `[-hx, hx] x [y[0], y[1]]` except a rectangle
/// of half sizes `hole` centred at `(0, cy)`.
fn slab_with_hole(
    hx: f64,
    y: [f64; 2],
    cy: f64,
    hole: [f64; 2],
    z: [f64; 2],
    colour: [f32; 4],
) -> Vec<ObjectPart> {
    let ([y0, y1], [z0, z1]) = (y, z);
    let hz = (z1 - z0) / 2.0;
    let zc = (z0 + z1) / 2.0;
    let mut parts = Vec::new();
    let mut push = |xa: f64, xb: f64, ya: f64, yb: f64| {
        if xb - xa > 1e-6 && yb - ya > 1e-6 {
            parts.push(ObjectPart::new(
                ShapeKind::Box {
                    half_extents: [
                        ((xb - xa) / 2.0) as f32,
                        ((yb - ya) / 2.0) as f32,
                        hz as f32,
                    ],
                },
                Isometry3::translation((xa + xb) / 2.0, (ya + yb) / 2.0, zc),
                colour,
            ));
        }
    };
    push(-hx, hx, y0, cy - hole[1]);
    push(-hx, hx, cy + hole[1], y1);
    push(-hx, -hole[0], cy - hole[1], cy + hole[1]);
    push(hole[0], hx, cy - hole[1], cy + hole[1]);
    parts
}

/// The plane, upside down (its belly and socket up), in its own frame.
fn plane_parts() -> Vec<ObjectPart> {
    let white = [0.95, 0.95, 0.97, 1.0];
    let blue = [0.2, 0.45, 0.95, 1.0];
    let [hx, hy, hz] = PLANE_HALF;
    let top = hz;
    let mut parts = slab_with_hole(
        hx,
        [-hy, hy],
        SOCKET_Y,
        RECESS_HALF,
        [top - RECESS_DEPTH, top],
        white,
    );
    // The lead-in: four plates sloping up and out from the recess's rim.
    let t = 0.001; // half thickness
    let slope = LEAD_IN * std::f64::consts::SQRT_2 / 2.0;
    for (axis, sign) in [(0, 1.0), (0, -1.0), (1, 1.0), (1, -1.0)] {
        let (edge, along) = (RECESS_HALF[axis], RECESS_HALF[1 - axis] + LEAD_IN);
        // Midpoint of the sloped face, then half a thickness behind it.
        let out = edge + LEAD_IN / 2.0 + t / std::f64::consts::SQRT_2;
        let up = top + LEAD_IN / 2.0 - t / std::f64::consts::SQRT_2;
        let tilt = -sign * std::f64::consts::FRAC_PI_4;
        let (offset, half, rotation) = if axis == 0 {
            (
                Vector3::new(sign * out, SOCKET_Y, up),
                [slope as f32, along as f32, t as f32],
                UnitQuaternion::from_euler_angles(0.0, tilt, 0.0),
            )
        } else {
            (
                Vector3::new(0.0, SOCKET_Y + sign * out, up),
                [along as f32, slope as f32, t as f32],
                UnitQuaternion::from_euler_angles(-tilt, 0.0, 0.0),
            )
        };
        parts.push(ObjectPart::new(
            ShapeKind::Box { half_extents: half },
            Isometry3::from_parts(Translation3::from(offset), rotation),
            white,
        ));
    }
    let hole_bottom = top - RECESS_DEPTH - HOLE_DEPTH;
    parts.extend(slab_with_hole(
        hx,
        [-hy, hy],
        SOCKET_Y,
        [HOLE_HALF, HOLE_HALF],
        [hole_bottom, top - RECESS_DEPTH],
        white,
    ));
    parts.push(ObjectPart::new(
        ShapeKind::Box {
            half_extents: [hx as f32, hy as f32, ((hole_bottom + hz) / 2.0) as f32],
        },
        Isometry3::translation(0.0, 0.0, (hole_bottom - hz) / 2.0),
        white,
    ));
    // wings and tail fin, below (the plane is upside down)
    parts.push(ObjectPart::new(
        ShapeKind::Box {
            half_extents: [0.09, 0.025, 0.003],
        },
        Isometry3::translation(0.0, -0.01, -hz + 0.003),
        blue,
    ));
    parts
}

fn wheels_parts() -> Vec<ObjectPart> {
    let black = [0.1, 0.1, 0.1, 1.0];
    let orange = [1.0, 0.5, 0.1, 1.0];
    // Two wheels on a hub above the base; the hub (narrower than the base) is where the
    // gripper holds it, so the fingers stay above the plane when the base is seated. The
    // wheels are smaller than the hub is wide: the pads touch only the hub's flat sides,
    // so opening them lets go without turning the wheels. They sit `WHEEL_RAISE` above the
    // hub's middle, so a seated base keeps them clear of the lead-in.
    let wheel = |x: f64| {
        ObjectPart::new(
            ShapeKind::Cylinder {
                half_height: 0.004,
                radius: 0.0075,
            },
            Isometry3::from_parts(
                Translation3::new(x, 0.0, BASE_HALF[2] + HUB_HALF[2] + WHEEL_RAISE),
                UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2),
            ),
            black,
        )
    };
    vec![
        ObjectPart::at_origin(
            ShapeKind::Box {
                half_extents: BASE_HALF.map(|v| v as f32),
            },
            orange,
        ),
        ObjectPart::new(
            ShapeKind::Box {
                half_extents: HUB_HALF.map(|v| v as f32),
            },
            Isometry3::translation(0.0, 0.0, BASE_HALF[2] + HUB_HALF[2]),
            orange,
        ),
        ObjectPart::new(
            ShapeKind::Capsule {
                half_height: (PEG_LENGTH / 2.0 - PEG_RADIUS) as f32,
                radius: PEG_RADIUS as f32,
            },
            Isometry3::from_parts(
                Translation3::new(0.0, 0.0, -BASE_HALF[2] - PEG_LENGTH / 2.0),
                UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
            ),
            orange,
        ),
        wheel(HUB_HALF[0] + 0.004),
        wheel(-HUB_HALF[0] - 0.004),
    ]
}

/// A holder on the table: a rail with a hole the peg stands in, narrower than the base
/// so the fingers reach past it.
fn holder_parts() -> Vec<ObjectPart> {
    let grey = [0.5, 0.5, 0.55, 1.0];
    let mut parts = slab_with_hole(
        0.025,
        [-0.008, 0.008],
        0.0,
        [HOLDER_HOLE_HALF, HOLDER_HOLE_HALF],
        [-0.011, 0.011],
        grey,
    );
    parts.push(ObjectPart::new(
        ShapeKind::Box {
            half_extents: [0.025, 0.008, 0.002],
        },
        Isometry3::translation(0.0, 0.0, -0.013),
        grey,
    ));
    parts
}

fn build_plane(world: &mut World, split: Split, rng: &mut Pcg64Mcg) -> Result<TaskState, SimError> {
    let corner = |r: [f64; 4], k: usize| [r[k & 1], r[2 + (k >> 1)]];
    let (mut pk, mut wk) = (rng.random_range(0..4), rng.random_range(0..4));
    if split == Split::Test {
        // The four test positions (two plane midpoints by two wheel midpoints) in turn.
        let i = super::test_state_index(world, 4);
        (pk, wk) = ((i & 1) * 2, i >> 1);
    }
    let mut plane = corner(PLANE_AT, pk);
    let mut wheels = corner(WHEELS_AT, wk);
    if split == Split::Test {
        // Midpoints of two neighbouring corners.
        let p2 = corner(PLANE_AT, pk ^ 1);
        let w2 = corner(WHEELS_AT, wk ^ 2);
        plane = [(plane[0] + p2[0]) / 2.0, (plane[1] + p2[1]) / 2.0];
        wheels = [(wheels[0] + w2[0]) / 2.0, (wheels[1] + w2[1]) / 2.0];
    }
    let top = world.table_height();
    let yaw = rng.random_range(-0.5..0.5);
    let holder_pose = Isometry3::from_parts(
        Translation3::new(wheels[0], wheels[1], top + 0.015),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw),
    );
    world.add_object(
        "holder",
        BodyKind::Fixed,
        &holder_pose,
        &holder_parts(),
        0.0,
        0.5,
    );
    let wheels_pose = holder_pose * Isometry3::translation(0.0, 0.0, 0.011 + BASE_HALF[2] + 0.001);
    let wheels_id = world.add_object(
        "wheels",
        BodyKind::Dynamic,
        &wheels_pose,
        &wheels_parts(),
        0.02,
        WHEELS_FRICTION,
    );
    Ok(TaskState {
        objects: vec![("wheels", wheels_id)],
        goals: vec![(
            "plane",
            Isometry3::translation(plane[0], plane[1], top + 0.10),
        )],
        start: down(0.485, -0.255, top + 0.17, 0.0),
        ..TaskState::default()
    })
}

/// Moves the left gripper to the plane's place, puts the plane (upside down) in it.
fn put_plane_in_left_hand(ep: &mut Episode) -> Result<(), SimError> {
    let pose = ep.state.goal("plane")?;
    // Held by the tail: pointing along -y, fingers on the fuselage's sides.
    let hold = Isometry3::from_parts(
        Translation3::from(pose.translation.vector + Vector3::new(0.0, 0.045, 0.0)),
        UnitQuaternion::from_euler_angles(0.0, 0.0, -std::f64::consts::FRAC_PI_2),
    );
    put_in_left_hand(ep, "plane", &pose, &hold, &plane_parts(), 0.15)?;
    // The wheels click into the socket when pushed home, as a toy's press fit does.
    let (plane, wheels) = (ep.object_id("plane")?, ep.object_id("wheels")?);
    ep.world.add_snap_fit(
        plane,
        wheels,
        SnapFitSpec {
            parent_from_seat: Isometry3::translation(0.0, SOCKET_Y, seat_height()),
            capture_depth_m: 0.0015,
            capture_lateral_m: 0.002,
            holding_force_n: SNAP_HOLD_N,
            release_m: 0.004,
        },
    )
}

/// The base centre's height in the plane's frame when seated.
fn seat_height() -> f64 {
    PLANE_HALF[2] - RECESS_DEPTH + BASE_HALF[2]
}

fn plan_plane(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    _rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    let top = ep.world.table_height();
    match stage {
        0 => {
            let w = ep.pose_of("wheels")?;
            // Pads on the base's long sides: the closing axis is the base's y. The
            // wheels are a few centimetres from the start: the hand goes over and down
            // at once, so every tick of the descent moves toward them (with the
            // separate approach, the sideways move took the first two ticks and the
            // policies came straight down wherever the wheels were).
            let at = down(
                w.translation.x,
                w.translation.y,
                w.translation.z + HUB_GRASP,
                x_yaw(&w),
            );
            Some(slanted(
                style,
                from,
                grasp_segments(style, from, &at, top + 0.22, 3, 0.6, false),
            ))
        }
        1..=4 => {
            // Align the base with the socket (rotation mod 180 degrees, measured grasp
            // offset corrected) and come down in steps, re-aiming at the socket each time
            // (the plane yields a little in the left hand); stage 1 stops 5 cm above.
            let plane = ep.pose_of("plane")?;
            let wheels = ep.pose_of("wheels")?;
            let socket = plane.translation.vector
                + plane.rotation * Vector3::new(0.0, SOCKET_Y, PLANE_HALF[2]);
            // The base is a rectangle: it fits the recess modulo 180 degrees.
            let (xy, yaw, offset) = align_over(ep, &plane, &wheels, &socket, std::f64::consts::PI);
            // Base centre when seated: half its height below the plane's top; the last
            // step aims 4 mm lower, so the controller presses the base home (~3 N).
            let tool_seated = socket.z - RECESS_DEPTH + BASE_HALF[2] - offset.z;
            let heights = [0.05, 0.03, 0.018, 0.008];
            let z = tool_seated + heights[stage - 1];
            let to = down(xy.x, xy.y, z, yaw);
            let seg = if stage == 1 {
                style.move_to(from, &to, true, 1.0, true)
            } else {
                Segment {
                    to,
                    closed: true,
                    ticks: 2,
                    noisy: false,
                    profile: Profile::MinimumJerk,
                }
            };
            Some(vec![
                seg,
                Style::hold(&to, true, if stage == 1 { 2 } else { 1 }),
            ])
        }
        // Let go with the peg 1.2 cm into its hole: the wheels drop the last 8 mm,
        // guided by it; then press the hub home with the closed fingertips.
        5 => Some(vec![
            Style::hold(from, true, 1),
            Style::hold(from, false, 2),
        ]),
        // A look: seated, the hand leaves; else it rises, closes and presses the hub with
        // its fingertips, up to three times, each harder and further toward the seat
        // (the operator sees it sit crooked), then leaves closed, opening once clear:
        // fingers opening on the hub would drag it out sideways.
        6..=10 => {
            let plane = ep.pose_of("plane")?;
            let wheels = ep.pose_of("wheels")?;
            let hub_top = wheels.translation.z + BASE_HALF[2] + 2.0 * HUB_HALF[2];
            let fingertips = from.translation.z - 0.015 - hub_top;
            if fingertips > 0.04 {
                return None;
            }
            let lift = |dz: f64| {
                let mut p = *from;
                p.translation.z += dz;
                p
            };
            let e = plane.rotation * seat_error(&plane, &wheels);
            let pressing = stage > 6;
            if seated(ep) || stage == 10 {
                let off = lift(0.015);
                let up = lift(0.06);
                let mut segs = vec![style.move_to(&off, &up, false, 0.8, false)];
                if pressing {
                    segs.insert(
                        0,
                        Segment {
                            to: off,
                            closed: true,
                            ticks: 2,
                            noisy: false,
                            profile: Profile::MinimumJerk,
                        },
                    );
                }
                return Some(segs);
            }
            let mut segs = Vec::new();
            let mut at = *from;
            if !pressing {
                at = lift(0.02);
                segs.push(style.move_to(from, &at, false, 1.0, false));
                segs.push(Style::hold(&at, true, 1));
            }
            let k = stage.saturating_sub(7).min(2) as f64;
            let push = if pressing { 1.0 + k } else { 0.0 };
            let mut press = at;
            press.translation.x = wheels.translation.x - e.x * push;
            press.translation.y = wheels.translation.y - e.y * push;
            // Fingertips 4 mm into the hub's top (~3 N), 2 mm more each time.
            press.translation.z = hub_top + 0.015 - 0.004 - 0.002 * push;
            segs.push(style.move_to(&at, &press, true, 0.4, false));
            segs.push(Style::hold(&press, true, 2));
            Some(segs)
        }
        _ => None,
    }
}

/// Whether the base sits in its seat, as far as the operator can see: within 1.5 mm of
/// its depth and 2 mm of its place.
fn seated(ep: &Episode) -> bool {
    match (ep.pose_of("plane"), ep.pose_of("wheels")) {
        (Some(p), Some(w)) => {
            let e = seat_error(&p, &w);
            e.z.abs() < 0.0015 && e.x.hypot(e.y) < 0.002
        }
        _ => false,
    }
}

/// Base centre in the plane's frame minus its seated place (m).
fn seat_error(plane: &Isometry3<f64>, wheels: &Isometry3<f64>) -> Vector3<f64> {
    let local = plane.inverse() * wheels;
    local.translation.vector - Vector3::new(0.0, SOCKET_Y, seat_height())
}

fn evaluate_plane(ep: &mut Episode) -> Result<Outcome, SimError> {
    let plane_id = ep.object_id("plane")?;
    let wheels_id = ep.object_id("wheels")?;
    let pose = |ep: &Episode, id| {
        ep.world
            .object_pose(id)
            .ok_or_else(|| SimError::Config("no body".into()))
    };
    let e = seat_error(&pose(ep, plane_id)?, &pose(ep, wheels_id)?);
    // Fully in: the base's depth within 3 mm, its centre within the 2 mm play plus 1 mm.
    let seated = e.z.abs() < 0.003 && e.x.abs() < 0.003 && e.y.abs() < 0.003;
    let mut failures = Vec::new();
    if !seated {
        failures.push(Failure {
            name: "did not land the peg in the plane",
            detail: format!(
                "base off its seat by ({:.1}, {:.1}, {:.1}) mm",
                e.x * 1000.0,
                e.y * 1000.0,
                e.z * 1000.0
            ),
        });
        return Ok(Outcome {
            success: false,
            detail: format!("base {:.1} mm from its seat", e.norm() * 1000.0),
            failures,
        });
    }
    // The paper's check: the wheels cannot be moved. Knocks on the hub from four
    // sides, each followed by a look; the base must stay seated after every one.
    let mut worst = e.norm();
    let mut knocked_out = None;
    for (name, dir) in [
        ("+x", Vector3::x()),
        ("-x", -Vector3::x()),
        ("+y", Vector3::y()),
        ("-y", -Vector3::y()),
    ] {
        let w = pose(ep, wheels_id)?.translation.vector;
        ep.world.apply_impulse_at(
            wheels_id,
            dir * KNOCK_IMPULSE_N_S,
            w + Vector3::new(0.0, 0.0, 0.01),
        );
        ep.manual_hold(5, false)?;
        let e2 = seat_error(&pose(ep, plane_id)?, &pose(ep, wheels_id)?);
        worst = worst.max(e2.norm());
        if !(e2.z.abs() < 0.003 && e2.x.abs() < 0.003 && e2.y.abs() < 0.003) {
            knocked_out = Some((name, e2.norm()));
            break;
        }
    }
    // And a pull straight up, five times the wheels' weight, for half a second.
    let mut pulled_out = None;
    if knocked_out.is_none() {
        ep.world
            .add_force(wheels_id, Vector3::new(0.0, 0.0, PULL_N))?;
        ep.manual_hold(5, false)?;
        ep.world.clear_forces(wheels_id)?;
        ep.manual_hold(3, false)?;
        let e3 = seat_error(&pose(ep, plane_id)?, &pose(ep, wheels_id)?);
        worst = worst.max(e3.norm());
        if !(e3.z.abs() < 0.003 && e3.x.abs() < 0.003 && e3.y.abs() < 0.003) {
            pulled_out = Some(e3.norm());
        }
    }
    if let Some(err) = pulled_out {
        failures.push(Failure {
            name: "wheels pulled out",
            detail: format!(
                "base {:.1} mm from its seat after a {PULL_N} N pull",
                err * 1000.0
            ),
        });
    }
    if let Some((side, err)) = knocked_out {
        failures.push(Failure {
            name: "wheels knocked out by the push",
            detail: format!(
                "base {:.1} mm from its seat after a knock from {side}",
                err * 1000.0
            ),
        });
    }
    Ok(Outcome {
        success: knocked_out.is_none() && pulled_out.is_none(),
        detail: format!(
            "base {:.1} mm from its seat, at most {:.1} mm through four knocks and a pull",
            e.norm() * 1000.0,
            worst * 1000.0
        ),
        failures,
    })
}

/// (e) Cube.
pub(super) const CUBE_TASK: TaskFns = TaskFns {
    info: CUBE_INFO,
    build: build_cube,
    prepare: put_cube_in_left_hand,
    plan: plan_cube,
    judge: evaluate_cube,
    regions: || {
        // The cube's two places and the block's triangle (midpoints lie inside too).
        vec![
            (
                "cube",
                (
                    [CUBE_AT[0][0], CUBE_AT[0][0]],
                    [CUBE_AT[0][1], CUBE_AT[1][1]],
                ),
            ),
            (
                "block",
                (
                    [BLOCK_AT[0][0], BLOCK_AT[1][0]],
                    [BLOCK_AT[0][1], BLOCK_AT[2][1]],
                ),
            ),
        ]
    },
    rests_in: |role| (role == "block").then_some("cube"),
};

/// (d) Plane.
pub(super) const PLANE_TASK: TaskFns = TaskFns {
    info: PLANE_INFO,
    build: build_plane,
    prepare: put_plane_in_left_hand,
    plan: plan_plane,
    judge: evaluate_plane,
    regions: || {
        vec![
            (
                "plane",
                ([PLANE_AT[0], PLANE_AT[1]], [PLANE_AT[2], PLANE_AT[3]]),
            ),
            (
                "wheels",
                ([WHEELS_AT[0], WHEELS_AT[1]], [WHEELS_AT[2], WHEELS_AT[3]]),
            ),
        ]
    },
    rests_in: |role| (role == "wheels").then_some("plane"),
};
