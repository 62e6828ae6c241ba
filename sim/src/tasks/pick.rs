//! Grasp-based tasks: (b) grasping, (g) grasp-and-place, (h) grasp-drop-push,
//! (i) grasp-place-x2. All grasp top-down with the right gripper.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use super::{
    Episode, Failure, Outcome, Region, Split, TaskFns, TaskInfo, TaskState, down, grasp_segments,
    planar_distance, point_region, sample_region, table_marker, tilt_deg,
};
use crate::SimError;
use crate::kinematics::Arm;
use crate::motion::{Segment, Style};
use crate::scene::ShapeKind;
use crate::world::{BodyKind, ObjectId, ObjectPart, World};

const GRASPING_INFO: TaskInfo = TaskInfo {
    description: "grasp a toy hammer lying in a 15 x 15 cm area at up to 45 degrees from horizontal",
    success_rule: "moving the gripper 10 cm up and 10 cm sideways by hand, the hammer stays in it",
    typical_failures: &["did not close the gripper", "dropped the hammer"],
    train_states: None,
    test_states: None,
    time_limit_ticks: 100,
    table_i_length: 37,
    uses_left_arm: false,
};

const GRASP_AND_PLACE_INFO: TaskInfo = TaskInfo {
    description: "grasp a toy apple, lift it and place it on a paper plate",
    success_rule: "the gripper is open and the apple rests within the plate's rim",
    typical_failures: &[
        "failed to grasp the apple",
        "apple outside the plate",
        "did not release the apple",
        "collided with the plate",
    ],
    train_states: None,
    test_states: None,
    time_limit_ticks: 160,
    table_i_length: 68,
    uses_left_arm: false,
};

const GRASP_PLACE_X2_INFO: TaskInfo = TaskInfo {
    description: "carry an orange, then an apple, to two fixed points",
    success_rule: "at rest, both fruits lie within 4 cm of their points and the gripper is open; between the two placements the hand never stood still for more than 1.5 s",
    typical_failures: &[
        "failed to grasp the second fruit",
        "a fruit rolled away",
        "paused between the placements",
        "failed to grasp the first fruit",
    ],
    train_states: Some(1),
    test_states: None,
    time_limit_ticks: 220,
    table_i_length: 116,
    uses_left_arm: false,
};

const GRASP_DROP_PUSH_INFO: TaskInfo = TaskInfo {
    description: "grasp an apple, drop it into a bowl, push the bowl alongside a cup",
    success_rule: "at rest, the apple is in the upright bowl, the bowl stands within 4 cm of its place beside the cup as the cup stands at the end, and the cup is upright and moved at most 2 cm",
    typical_failures: &[
        "apple not in the bowl",
        "toppled the bowl",
        "bowl not alongside the cup",
        "knocked the cup",
    ],
    train_states: None,
    test_states: None,
    time_limit_ticks: 220,
    table_i_length: 87,
    uses_left_arm: false,
};

const RED: [f32; 4] = [0.85, 0.1, 0.1, 1.0];
const ORANGE: [f32; 4] = [1.0, 0.55, 0.05, 1.0];
/// Fruit radius (m): a 7 cm toy apple / orange.
const FRUIT_R: f64 = 0.035;
/// Angular damping of the fruits (1/s), their rolling resistance.
const FRUIT_ROLLING_DAMPING: f64 = 1.5;
/// Lift height of a carried object's tool point above the table (m).
const CARRY: f64 = 0.16;

fn fruit(
    world: &mut World,
    name: &str,
    x: f64,
    y: f64,
    colour: [f32; 4],
) -> Result<ObjectId, SimError> {
    let top = world.table_height();
    let id = world.add_object(
        name,
        BodyKind::Dynamic,
        &Isometry3::translation(x, y, top + FRUIT_R),
        &[ObjectPart::at_origin(
            ShapeKind::Sphere {
                radius: FRUIT_R as f32,
            },
            colour,
        )],
        0.08,
        0.9,
    );
    // A toy fruit is no perfect sphere: it has rolling resistance (rapier has none), so
    // it rolls and comes to rest instead of circling a bowl for ever.
    world.set_object_damping(id, 0.0, FRUIT_ROLLING_DAMPING)?;
    Ok(id)
}

/// A vertical cylinder part (parry cylinders run along y).
fn vertical_cylinder(half_height: f64, radius: f64, z: f64, colour: [f32; 4]) -> ObjectPart {
    ObjectPart::new(
        ShapeKind::Cylinder {
            half_height: half_height as f32,
            radius: radius as f32,
        },
        Isometry3::from_parts(
            Translation3::new(0.0, 0.0, z),
            UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
        ),
        colour,
    )
}

/// Segments that carry a held object to `place` (tool point), release it and back off.
fn place(
    style: &Style,
    from: &Isometry3<f64>,
    place: &Isometry3<f64>,
    retreat_z: f64,
) -> Vec<Segment> {
    let mut above = *place;
    above.translation.z = from.translation.z.max(place.translation.z + 0.06);
    let mut up = *place;
    up.translation.z = retreat_z;
    vec![
        style.move_to(from, &above, true, 0.8, true),
        style.move_to(&above, place, true, 0.4, false),
        Style::hold(place, true, 1),
        Style::hold(place, false, 3),
        style.move_to(place, &up, false, 0.8, false),
    ]
}

// ---------------------------------------------------------------- (b) grasping

/// Hammer area centre and half size (m); the hammer's yaw is within +-45 degrees of the
/// y axis ("horizontal" in the head camera's image).
pub const HAMMER_AREA: Region = ([0.475, 0.625], [-0.35, -0.20]);

fn build_grasping(
    world: &mut World,
    split: Split,
    rng: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
    let (x, y) = sample_region(rng, split, HAMMER_AREA);
    let yaw = std::f64::consts::FRAC_PI_2
        + rng.random_range(-std::f64::consts::FRAC_PI_4..std::f64::consts::FRAC_PI_4);
    let top = world.table_height();
    // Lying on the table: the head (the hammer's z) horizontal, across the handle.
    let hammer = super::props::hammer(
        world,
        &Isometry3::from_parts(
            Translation3::new(x, y, top + 0.016),
            UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
                * UnitQuaternion::from_euler_angles(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
        ),
    );
    // The gripper starts pointing 45 degrees up, 45 degrees down or horizontally, toward
    // the area's centre.
    let pitch = [
        -std::f64::consts::FRAC_PI_4,
        std::f64::consts::FRAC_PI_4,
        0.0,
    ][rng.random_range(0..3)];
    let start = Isometry3::from_parts(
        Translation3::new(0.40, -0.45, top + 0.22),
        UnitQuaternion::from_euler_angles(0.0, pitch, 0.6),
    );
    let (cx, cy) = (
        (HAMMER_AREA.0[0] + HAMMER_AREA.0[1]) / 2.0,
        (HAMMER_AREA.1[0] + HAMMER_AREA.1[1]) / 2.0,
    );
    world.set_markers(vec![table_marker(
        world,
        "hammer area",
        cx,
        cy,
        [0.075, 0.075],
        [0.9, 0.7, 0.3],
    )]);
    Ok(TaskState {
        objects: vec![("hammer", hammer)],
        goals: vec![],
        start,
        ..TaskState::default()
    })
}

/// Top-down grasp pose across the hammer's handle, near its balance point.
fn handle_grasp(hammer: &Isometry3<f64>, top: f64) -> Isometry3<f64> {
    let axis = hammer.rotation * Vector3::x();
    // Fingers close across the handle: pointing down with yaw psi, the gripper's y axis
    // is (-sin psi, cos psi), perpendicular to the handle when psi is the handle's yaw.
    let theta = super::x_yaw(hammer);
    let yaw = (theta + std::f64::consts::FRAC_PI_2).rem_euclid(std::f64::consts::PI)
        - std::f64::consts::FRAC_PI_2;
    let p = hammer.translation.vector + axis * 0.03;
    down(p.x, p.y, top + 0.02, yaw)
}

fn plan_grasping(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    let top = ep.world.table_height();
    match stage {
        0 => {
            let at = handle_grasp(&ep.pose_of("hammer")?, top);
            let regrasp = rng.random_bool(style.regrasp_probability.clamp(0.0, 1.0));
            Some(grasp_segments(
                style,
                from,
                &at,
                top + 0.07,
                4,
                0.6,
                regrasp,
            ))
        }
        _ => None,
    }
}

fn evaluate_grasping(ep: &mut Episode) -> Result<Outcome, SimError> {
    let hammer = ep.object_id("hammer")?;
    let closed = ep.world.robot().gripper_closed(Arm::Right);
    let mut failures = Vec::new();
    if !closed {
        failures.push(Failure {
            name: "did not close the gripper",
            detail: "gripper open at the end".into(),
        });
    }
    // The paper's check: move the gripper by hand; the tool must come along.
    ep.manual_move(Vector3::new(0.0, 0.0, 0.10), 8, closed)?;
    ep.manual_move(Vector3::new(0.0, 0.10, 0.0), 8, closed)?;
    ep.manual_hold(5, closed)?;
    let pose = ep.require_pose("hammer")?;
    let held = ep.world.grasped_by(hammer, Arm::Right)
        && pose.translation.z > ep.world.table_height() + 0.08;
    if closed && !held {
        failures.push(Failure {
            name: "dropped the hammer",
            detail: format!("hammer at z {:.3} m", pose.translation.z),
        });
    }
    Ok(Outcome {
        success: held && closed,
        detail: format!(
            "hammer {:.1} cm above the table after the check",
            (pose.translation.z - ep.world.table_height()) * 100.0
        ),
        failures,
    })
}

// ---------------------------------------------------------------- (g) grasp-and-place

/// Where the apple may start (m).
pub const APPLE_AREA: Region = ([0.45, 0.62], [-0.45, -0.15]);
/// The plate's fixed centre (x, y) and radius.
pub const PLATE: [f64; 3] = [0.55, 0.05, 0.10];

fn add_plate(world: &mut World) -> ObjectId {
    let top = world.table_height();
    world.add_object(
        "plate",
        BodyKind::Dynamic,
        &Isometry3::translation(PLATE[0], PLATE[1], top + 0.004),
        &[vertical_cylinder(
            0.004,
            PLATE[2],
            0.0,
            [0.95, 0.95, 0.9, 1.0],
        )],
        0.04,
        0.6,
    )
}

fn build_grasp_and_place(
    world: &mut World,
    split: Split,
    rng: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
    let (x, y) = sample_region(rng, split, APPLE_AREA);
    let apple = fruit(world, "apple", x, y, RED)?;
    let plate = add_plate(world);
    let top = world.table_height();
    world.set_markers(vec![table_marker(
        world,
        "plate",
        PLATE[0],
        PLATE[1],
        [0.07, 0.07],
        [0.2, 0.9, 0.2],
    )]);
    Ok(TaskState {
        objects: vec![("apple", apple), ("plate", plate)],
        goals: vec![("plate", Isometry3::translation(PLATE[0], PLATE[1], top))],
        start: down(0.45, -0.5, top + 0.25, 0.0),
        ..TaskState::default()
    })
}

fn fruit_grasp(pose: &Isometry3<f64>, top: f64, yaw: f64) -> Isometry3<f64> {
    down(
        pose.translation.x,
        pose.translation.y,
        top + FRUIT_R + 0.005,
        yaw,
    )
}

fn plan_grasp_and_place(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    let top = ep.world.table_height();
    let yaw = rng.random_range(-0.3..0.3);
    match stage {
        0 => {
            let at = fruit_grasp(&ep.pose_of("apple")?, top, yaw);
            let regrasp = rng.random_bool(style.regrasp_probability.clamp(0.0, 1.0));
            Some(grasp_segments(
                style,
                from,
                &at,
                top + CARRY,
                4,
                0.6,
                regrasp,
            ))
        }
        1 => {
            let plate = ep.pose_of("plate")?;
            let at = down(
                plate.translation.x,
                plate.translation.y,
                top + 0.008 + FRUIT_R + 0.012,
                from.rotation.euler_angles().2,
            );
            Some(place(style, from, &at, top + CARRY))
        }
        _ => None,
    }
}

fn evaluate_grasp_and_place(ep: &mut Episode) -> Result<Outcome, SimError> {
    let apple = ep.require_pose("apple")?;
    let plate = ep.require_pose("plate")?;
    let plate0 = ep.state.initial_pose("plate")?;
    let apple0 = ep.state.initial_pose("apple")?;
    let open = !ep.world.robot().gripper_closed(Arm::Right);
    let off = planar_distance(&apple, &plate);
    let on_plate =
        off < PLATE[2] - 0.02 && apple.translation.z > ep.world.table_height() + FRUIT_R + 0.003;
    let shifted = planar_distance(&plate, &plate0);
    let mut failures = Vec::new();
    if planar_distance(&apple, &apple0) < 0.03 {
        failures.push(Failure {
            name: "failed to grasp the apple",
            detail: "apple still where it started".into(),
        });
    } else if !on_plate {
        failures.push(Failure {
            name: "apple outside the plate",
            detail: format!("apple {:.1} cm from the plate centre", off * 100.0),
        });
    } else if !open {
        // Over the plate, and held there until the time ran out.
        failures.push(Failure {
            name: "did not release the apple",
            detail: format!(
                "apple {:.1} cm from the plate centre, still in the closed gripper",
                off * 100.0
            ),
        });
    }
    if shifted > 0.03 {
        failures.push(Failure {
            name: "collided with the plate",
            detail: format!("plate moved {:.1} cm", shifted * 100.0),
        });
    }
    Ok(Outcome {
        success: open && on_plate,
        detail: format!(
            "apple {:.1} cm from the plate centre, plate moved {:.1} cm, gripper {}",
            off * 100.0,
            shifted * 100.0,
            if open { "open" } else { "closed" }
        ),
        failures,
    })
}

// ---------------------------------------------------------------- (i) grasp-place-x2

/// Fixed start points of the orange and the apple, and their target points.
pub const X2_ORANGE: [f64; 2] = [0.48, -0.40];
/// The apple's fixed start.
pub const X2_APPLE: [f64; 2] = [0.60, -0.25];
/// A fruit within this distance of its point (m) is placed.
const X2_PLACED_M: f64 = 0.04;
/// The longest the hand may stand still between the two placements (10 Hz ticks).
const X2_MAX_PAUSE_TICKS: u32 = 15;
/// Where the orange goes.
pub const X2_ORANGE_GOAL: [f64; 2] = [0.45, 0.00];
/// Where the apple goes.
pub const X2_APPLE_GOAL: [f64; 2] = [0.58, 0.10];

fn build_grasp_place_x2(
    world: &mut World,
    split: Split,
    rng: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
    // Positions are fixed; the test split adds a local variation of up to 1.5 cm.
    let jitter = |rng: &mut Pcg64Mcg| {
        if split == Split::Test {
            rng.random_range(-0.015..0.015)
        } else {
            0.0
        }
    };
    let orange = fruit(
        world,
        "orange",
        X2_ORANGE[0] + jitter(rng),
        X2_ORANGE[1] + jitter(rng),
        ORANGE,
    )?;
    let apple = fruit(
        world,
        "apple",
        X2_APPLE[0] + jitter(rng),
        X2_APPLE[1] + jitter(rng),
        RED,
    )?;
    let top = world.table_height();
    world.set_markers(vec![
        table_marker(
            world,
            "orange",
            X2_ORANGE_GOAL[0],
            X2_ORANGE_GOAL[1],
            [0.04, 0.04],
            [1.0, 0.6, 0.1],
        ),
        table_marker(
            world,
            "apple",
            X2_APPLE_GOAL[0],
            X2_APPLE_GOAL[1],
            [0.04, 0.04],
            [0.9, 0.15, 0.15],
        ),
    ]);
    Ok(TaskState {
        objects: vec![("orange", orange), ("apple", apple)],
        goals: vec![
            (
                "orange",
                Isometry3::translation(X2_ORANGE_GOAL[0], X2_ORANGE_GOAL[1], top),
            ),
            (
                "apple",
                Isometry3::translation(X2_APPLE_GOAL[0], X2_APPLE_GOAL[1], top),
            ),
        ],
        start: down(0.42, -0.52, top + 0.25, 0.0),
        ..TaskState::default()
    })
}

fn plan_grasp_place_x2(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    let top = ep.world.table_height();
    let fruit_for = |k: usize| if k == 0 { "orange" } else { "apple" };
    let (k, step) = (stage / 2, stage % 2);
    if k > 1 {
        return None;
    }
    let role = fruit_for(k);
    if step == 0 {
        let at = fruit_grasp(&ep.pose_of(role)?, top, rng.random_range(-0.3..0.3));
        let regrasp = rng.random_bool(style.regrasp_probability.clamp(0.0, 1.0) / 2.0);
        Some(grasp_segments(
            style,
            from,
            &at,
            top + CARRY,
            4,
            0.6,
            regrasp,
        ))
    } else {
        let goal = ep.state.goal(role).ok()?;
        let at = down(
            goal.translation.x,
            goal.translation.y,
            top + FRUIT_R + 0.01,
            from.rotation.euler_angles().2,
        );
        Some(place(style, from, &at, top + CARRY))
    }
}

fn evaluate_grasp_place_x2(ep: &mut Episode) -> Result<Outcome, SimError> {
    let open = !ep.world.robot().gripper_closed(Arm::Right);
    let mut failures = Vec::new();
    let mut ok = open;
    let mut detail = Vec::new();
    let mut placed_at = Vec::new();
    for role in ["orange", "apple"] {
        let p = ep.require_pose(role)?;
        let goal = ep.state.goal(role)?;
        let start = ep.state.initial_pose(role)?;
        let d = planar_distance(&p, &goal);
        detail.push(format!("{role} {:.1} cm from its point", d * 100.0));
        if d > X2_PLACED_M {
            ok = false;
            // A fruit still where it started was never carried: that is no roll.
            if planar_distance(&p, &start) < 0.03 {
                failures.push(Failure {
                    name: if role == "apple" {
                        "failed to grasp the second fruit"
                    } else {
                        "failed to grasp the first fruit"
                    },
                    detail: format!("{role} never moved"),
                });
            } else {
                failures.push(Failure {
                    name: "a fruit rolled away",
                    detail: format!("{role} {:.1} cm off", d * 100.0),
                });
            }
        }
        // The tick it was set down: first within reach of its point with the hand open.
        let trajectory = ep.trajectory_of(role)?;
        placed_at.push(
            trajectory
                .iter()
                .zip(&ep.log)
                .position(|(pose, t)| !t.closed && planar_distance(pose, &goal) <= X2_PLACED_M),
        );
    }
    // "Without pausing": between setting down the orange and setting down the apple the
    // hand never stands still (tool slower than 1 cm/s) for longer than X2_MAX_PAUSE_TICKS.
    if let [Some(first), Some(second)] = placed_at[..] {
        let mut still = 0u32;
        let mut longest = 0u32;
        for k in (first + 1)..=second.min(ep.log.len().saturating_sub(1)) {
            let speed = (ep.log[k].tool - ep.log[k - 1].tool).norm() / crate::CONTROL_PERIOD_S;
            still = if speed < 0.01 { still + 1 } else { 0 };
            longest = longest.max(still);
        }
        detail.push(format!(
            "longest stop between the placements {:.1} s",
            f64::from(longest) * crate::CONTROL_PERIOD_S
        ));
        if longest > X2_MAX_PAUSE_TICKS {
            ok = false;
            failures.push(Failure {
                name: "paused between the placements",
                detail: format!(
                    "the hand stood still {:.1} s",
                    f64::from(longest) * crate::CONTROL_PERIOD_S
                ),
            });
        }
    }
    Ok(Outcome {
        success: ok,
        detail: detail.join(", "),
        failures,
    })
}

// ---------------------------------------------------------------- (h) grasp-drop-push

/// Apple area (20 x 30 cm).
pub const GDP_APPLE_AREA: Region = ([0.42, 0.62], [-0.50, -0.20]);
/// Bowl area (20 x 20 cm).
pub const GDP_BOWL_AREA: Region = ([0.45, 0.65], [-0.12, 0.08]);
/// The cup's fixed place.
pub const GDP_CUP: [f64; 2] = [0.50, 0.36];
const BOWL_R: f64 = 0.075;
const BOWL_WALL: f64 = 0.045;
const CUP_R: f64 = 0.04;

fn add_bowl(world: &mut World, x: f64, y: f64) -> ObjectId {
    let top = world.table_height();
    let blue = [0.2, 0.35, 0.9, 1.0];
    let mut parts = vec![vertical_cylinder(0.005, BOWL_R, 0.005, blue)];
    let n = 16;
    for i in 0..n {
        let a = std::f64::consts::TAU * f64::from(i) / f64::from(n);
        let half_chord = (BOWL_R * (std::f64::consts::PI / f64::from(n)).tan()) as f32 + 0.002;
        parts.push(ObjectPart::new(
            ShapeKind::Box {
                half_extents: [0.004, half_chord, (BOWL_WALL / 2.0) as f32],
            },
            Isometry3::from_parts(
                Translation3::new(BOWL_R * a.cos(), BOWL_R * a.sin(), BOWL_WALL / 2.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, a),
            ),
            blue,
        ));
    }
    world.add_object(
        "bowl",
        BodyKind::Dynamic,
        &Isometry3::translation(x, y, top),
        &parts,
        0.12,
        0.5,
    )
}

/// The most the cup may move before it counts as knocked (m).
const CUP_MAX_MOVE_M: f64 = 0.02;

/// Where the bowl must end: beside the cup, toward the robot's right.
fn bowl_goal() -> [f64; 2] {
    bowl_goal_beside(&Isometry3::translation(GDP_CUP[0], GDP_CUP[1], 0.0))
}

/// The bowl's place beside a cup standing at `cup`.
fn bowl_goal_beside(cup: &Isometry3<f64>) -> [f64; 2] {
    [
        cup.translation.x,
        cup.translation.y - (BOWL_R + CUP_R + 0.03),
    ]
}

fn build_grasp_drop_push(
    world: &mut World,
    split: Split,
    rng: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
    let (ax, ay) = sample_region(rng, split, GDP_APPLE_AREA);
    let (bx, by) = sample_region(rng, split, GDP_BOWL_AREA);
    let apple = fruit(world, "apple", ax, ay, RED)?;
    let bowl = add_bowl(world, bx, by);
    let top = world.table_height();
    let cup = world.add_object(
        "cup",
        BodyKind::Dynamic,
        &Isometry3::translation(GDP_CUP[0], GDP_CUP[1], top + 0.05),
        &[vertical_cylinder(0.05, CUP_R, 0.0, [0.95, 0.85, 0.2, 1.0])],
        0.3,
        0.6,
    );
    let g = bowl_goal();
    world.set_markers(vec![table_marker(
        world,
        "bowl",
        g[0],
        g[1],
        [0.05, 0.05],
        [0.3, 0.5, 1.0],
    )]);
    Ok(TaskState {
        objects: vec![("apple", apple), ("bowl", bowl), ("cup", cup)],
        goals: vec![("bowl", Isometry3::translation(g[0], g[1], top))],
        start: down(0.42, -0.55, top + 0.25, 0.0),
        ..TaskState::default()
    })
}

fn plan_grasp_drop_push(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    let top = ep.world.table_height();
    match stage {
        0 => {
            let at = fruit_grasp(&ep.pose_of("apple")?, top, rng.random_range(-0.3..0.3));
            Some(grasp_segments(style, from, &at, top + CARRY, 4, 0.6, false))
        }
        1 => {
            // Drop gently: the apple's bottom 2 cm above the bowl's floor.
            let bowl = ep.pose_of("bowl")?;
            let at = down(
                bowl.translation.x,
                bowl.translation.y,
                top + 0.01 + 0.02 + FRUIT_R,
                0.0,
            );
            Some(place(style, from, &at, top + CARRY))
        }
        k if k < 12 => {
            // Push the bowl from its far side toward its place beside the cup.
            let bowl = ep.pose_of("bowl")?.translation.vector;
            let g = bowl_goal();
            let goal = Vector3::new(g[0], g[1], bowl.z);
            let to_goal = goal - bowl;
            let dist = to_goal.norm();
            if dist < 0.02 {
                return None;
            }
            let dir = to_goal / dist;
            let low = top + 0.03;
            let behind = bowl - dir * (BOWL_R + 0.03);
            let yaw = dir.y.atan2(dir.x);
            let behind_pose = down(behind.x, behind.y, low, yaw);
            let over = down(behind.x, behind.y, top + 0.12, yaw);
            let mut segs = Vec::new();
            let here = from.translation.vector;
            let to_behind = behind - here;
            // Over the bowl only when coming from above (after the drop) or when the
            // bowl is in the way; after a push the hand slides on to the next push
            // point, as a person's would, instead of hopping over a bowl beside it.
            let in_the_way = {
                let t = (bowl - here).dot(&to_behind) / to_behind.norm_squared().max(1e-9);
                let closest = here + to_behind * t.clamp(0.0, 1.0);
                (0.0..1.0).contains(&t)
                    && Vector3::new(closest.x - bowl.x, closest.y - bowl.y, 0.0).norm()
                        < BOWL_R + 0.03
            };
            let high = here.z > low + 0.05;
            if to_behind.norm() > 0.03 && (high || in_the_way) {
                let mut up = *from;
                up.translation.z = top + 0.12;
                segs.push(style.move_to(from, &up, true, 1.0, false));
                segs.push(style.move_to(&up, &over, true, 1.0, true));
                segs.push(style.move_to(&over, &behind_pose, true, 0.6, false));
            } else if to_behind.norm() > 0.03 {
                segs.push(style.move_to(from, &behind_pose, true, 0.6, false));
            }
            // The whole way in one push; the next stage corrects a bowl that turned.
            let end = behind + dir * dist;
            let start = if segs.is_empty() { *from } else { behind_pose };
            segs.push(style.move_to(&start, &down(end.x, end.y, low, yaw), true, 0.5, false));
            Some(segs)
        }
        _ => None,
    }
}

fn evaluate_grasp_drop_push(ep: &mut Episode) -> Result<Outcome, SimError> {
    let apple = ep.require_pose("apple")?;
    let bowl = ep.require_pose("bowl")?;
    let cup = ep.require_pose("cup")?;
    let cup0 = ep.state.initial_pose("cup")?;
    // Alongside the cup as it stands now, not where it stood.
    let g = bowl_goal_beside(&cup);
    let goal = Isometry3::translation(g[0], g[1], 0.0);
    let in_bowl = planar_distance(&apple, &bowl) < BOWL_R - 0.01
        && apple.translation.z < ep.world.table_height() + 0.06;
    let upright = tilt_deg(&bowl) < 20.0;
    let off = planar_distance(&bowl, &goal);
    let placed = off < 0.04;
    let cup_moved = planar_distance(&cup, &cup0);
    let cup_tilt = tilt_deg(&cup);
    let cup_ok = cup_moved <= CUP_MAX_MOVE_M && cup_tilt < 20.0;
    let mut failures = Vec::new();
    if !upright {
        failures.push(Failure {
            name: "toppled the bowl",
            detail: format!("bowl tilted {:.0} degrees", tilt_deg(&bowl)),
        });
    }
    if !in_bowl {
        failures.push(Failure {
            name: "apple not in the bowl",
            detail: format!(
                "apple {:.1} cm from the bowl centre",
                planar_distance(&apple, &bowl) * 100.0
            ),
        });
    }
    if !placed {
        failures.push(Failure {
            name: "bowl not alongside the cup",
            detail: format!("bowl {:.1} cm from its place beside the cup", off * 100.0),
        });
    }
    if !cup_ok {
        failures.push(Failure {
            name: "knocked the cup",
            detail: format!(
                "cup moved {:.1} cm, tilted {cup_tilt:.0} degrees",
                cup_moved * 100.0
            ),
        });
    }
    Ok(Outcome {
        success: in_bowl && upright && placed && cup_ok,
        detail: format!(
            "apple in bowl: {in_bowl}, bowl {:.1} cm from its place beside the cup, cup moved {:.1} cm",
            off * 100.0,
            cup_moved * 100.0
        ),
        failures,
    })
}

/// (b) Grasping.
pub(super) const GRASPING_TASK: TaskFns = TaskFns {
    info: GRASPING_INFO,
    build: build_grasping,
    prepare: super::nothing_to_prepare,
    plan: plan_grasping,
    judge: evaluate_grasping,
    regions: || vec![("hammer", HAMMER_AREA)],
    rests_in: super::rests_in_world,
};

/// (g) Grasp-and-place.
pub(super) const GRASP_AND_PLACE_TASK: TaskFns = TaskFns {
    info: GRASP_AND_PLACE_INFO,
    build: build_grasp_and_place,
    prepare: super::nothing_to_prepare,
    plan: plan_grasp_and_place,
    judge: evaluate_grasp_and_place,
    regions: || {
        vec![
            ("apple", APPLE_AREA),
            ("plate", point_region([PLATE[0], PLATE[1]], 0.0)),
        ]
    },
    rests_in: super::rests_in_world,
};

/// (i) Grasp-place-x2.
pub(super) const GRASP_PLACE_X2_TASK: TaskFns = TaskFns {
    info: GRASP_PLACE_X2_INFO,
    build: build_grasp_place_x2,
    prepare: super::nothing_to_prepare,
    plan: plan_grasp_place_x2,
    judge: evaluate_grasp_place_x2,
    regions: || {
        vec![
            ("orange", point_region(X2_ORANGE, 0.015)),
            ("apple", point_region(X2_APPLE, 0.015)),
        ]
    },
    rests_in: super::rests_in_world,
};

/// (h) Grasp-drop-push.
pub(super) const GRASP_DROP_PUSH_TASK: TaskFns = TaskFns {
    info: GRASP_DROP_PUSH_INFO,
    build: build_grasp_drop_push,
    prepare: super::nothing_to_prepare,
    plan: plan_grasp_drop_push,
    judge: evaluate_grasp_drop_push,
    regions: || {
        vec![
            ("apple", GDP_APPLE_AREA),
            ("bowl", GDP_BOWL_AREA),
            ("cup", point_region(GDP_CUP, 0.0)),
        ]
    },
    rests_in: super::rests_in_world,
};
