//! (j) Cloth: reach a disheveled cloth on the table, grasp it and lift it into the air.
//!
//! The cloth is a 10 x 10 grid of balls linked by rope joints ([`World::add_cloth`]).
//! Each initial state drops it as a leaning, zigzagged curtain, thrown sideways, so it
//! lands in folds and piles of its own; then the settled cloth is moved, shape kept, so
//! its centre lies where the split says.

use nalgebra::{Isometry3, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use super::{
    Episode, Failure, Outcome, Region, Split, TaskFns, TaskInfo, TaskState, centroid, down,
    table_marker,
};
use crate::SimError;
use crate::kinematics::Arm;
use crate::motion::{Segment, Style};
use crate::world::{ClothSpec, World};

const CLOTH_INFO: TaskInfo = TaskInfo {
    description: "grasp a disheveled cloth lying in one of two 10 x 10 cm regions 20 cm apart and lift it into the air",
    success_rule: "judged where the robot left it, at rest: the cloth is pinched between both pads and no particle touches the table",
    typical_failures: &[
        "did not descend far enough to grasp the cloth",
        "missed the cloth",
        "cloth slipped out of the gripper",
        "cloth not lifted clear of the table",
    ],
    train_states: None,
    test_states: None,
    time_limit_ticks: 140,
    table_i_length: 60,
    uses_left_arm: false,
};

/// Particles per side.
pub const SIDE: usize = 10;
/// The cloth's material: 20 cm square, 100 g.
pub const SPEC: ClothSpec = ClothSpec {
    spacing_m: 0.022,
    radius_m: 0.008,
    particle_mass_kg: 0.001,
    friction: 0.8,
    air_damping: 0.5,
    colour: [0.2, 0.35, 0.85, 1.0],
};
/// The two training regions of the cloth's centre (base frame). The appendix's are
/// 50 x 50 cm, 20 cm apart; the PR2-like arm reaches the table top-down over about
/// 25 x 45 cm, so these are 10 x 10 cm, still 20 cm apart.
pub const REGION_A: Region = ([0.54, 0.64], [-0.50, -0.40]);
/// The second training region.
pub const REGION_B: Region = ([0.54, 0.64], [-0.20, -0.10]);
/// Test states: between the two regions, where no demonstration placed the cloth.
pub const REGION_BETWEEN: Region = ([0.54, 0.64], [-0.35, -0.25]);
/// The gripper's fixed start, pointing down above the regions.
const START: [f64; 3] = [0.50, -0.30, 0.98];
/// Head pan (rad) that centres the regions in the head camera's view.
const HEAD_PAN: f64 = -0.45;
/// Fingertips lie this far below the tool point.
const FINGERTIP: f64 = 0.015;
/// Half the width of a finger pad across its closing direction (m).
const PAD_HALF_WIDTH: f64 = 0.0175;
/// Half the open gripper's gap (m).
const OPEN_HALF_GAP: f64 = 0.045;

fn build(world: &mut World, split: Split, rng: &mut Pcg64Mcg) -> Result<TaskState, SimError> {
    let centre = match split {
        Split::Train => {
            let region = if rng.random_bool(0.5) {
                REGION_A
            } else {
                REGION_B
            };
            super::sample_region(rng, Split::Train, region)
        }
        Split::Test => super::sample_region(rng, Split::Train, REGION_BETWEEN),
    };
    let top = world.table_height();
    // The regions lie right of the head's default view: look at the middle one.
    let tilt = world.config().robot.head.tilt;
    world.robot_mut().set_head(HEAD_PAN, tilt)?;
    let positions = curtain(rng, Vector3::new(centre.0, centre.1, top));
    let cloth = world.add_cloth(SIDE, SIDE, &positions, &SPEC)?;
    // Thrown sideways and swirled as it falls, so it lands folded and twisted.
    let heading: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let speed: f64 = rng.random_range(0.2..0.6);
    let throw = Vector3::new(heading.cos() * speed, heading.sin() * speed, 0.0);
    let swirl = Vector3::new(
        rng.random_range(-3.0..3.0),
        rng.random_range(-3.0..3.0),
        rng.random_range(-8.0..8.0),
    );
    let middle = centroid(&positions);
    let velocities: Vec<Vector3<f64>> = positions
        .iter()
        .map(|p| throw + swirl.cross(&(p - middle)))
        .collect();
    world.set_cloth_velocities(cloth, &velocities)?;
    for _ in 0..10 {
        world.step();
    }
    let c = centroid(&world.cloth_positions(cloth)?);
    world.shift_cloth(cloth, Vector3::new(centre.0 - c.x, centre.1 - c.y, 0.0))?;
    let mark = |name: &str, (xr, yr): Region, colour: [f32; 3]| {
        table_marker(
            world,
            name,
            (xr[0] + xr[1]) / 2.0,
            (yr[0] + yr[1]) / 2.0,
            [
                ((xr[1] - xr[0]) / 2.0) as f32,
                ((yr[1] - yr[0]) / 2.0) as f32,
            ],
            colour,
        )
    };
    let markers = vec![
        mark("cloth region A", REGION_A, [0.3, 0.5, 0.9]),
        mark("cloth region B", REGION_B, [0.3, 0.5, 0.9]),
    ];
    world.set_markers(markers);
    Ok(TaskState {
        objects: vec![],
        goals: vec![],
        start: down(START[0], START[1], START[2], 0.0),
        cloth: Some(cloth),
        ..TaskState::default()
    })
}

/// A 10 x 10 curtain standing on the table around `at`: a random heading, columns
/// zigzagged, rows leaning, every link at its rest length.
fn curtain(rng: &mut Pcg64Mcg, at: Vector3<f64>) -> Vec<Vector3<f64>> {
    let s = SPEC.spacing_m;
    let heading: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let zig: f64 = rng.random_range(0.0..1.1);
    let lean: f64 = rng.random_range(-0.6..0.6);
    let along = Vector3::new(heading.cos(), heading.sin(), 0.0);
    let across = Vector3::new(-heading.sin(), heading.cos(), 0.0);
    let mut positions = Vec::with_capacity(SIDE * SIDE);
    for r in 0..SIDE {
        let height = (SIDE - 1 - r) as f64;
        for c in 0..SIDE {
            let sign = if c % 2 == 0 { 0.5 } else { -0.5 };
            let w = c as f64 - (SIDE - 1) as f64 / 2.0;
            positions.push(
                at + along * (w * s * zig.cos())
                    + across * (sign * s * zig.sin() + height * s * lean.sin())
                    + Vector3::z() * (0.02 + height * s * lean.cos()),
            );
        }
    }
    positions
}

/// Where to pinch: the point with the most cloth within reach of the pads (the thickest
/// pile), and the yaw whose closing sweep gathers the most particles.
fn pinch(points: &[Vector3<f64>]) -> (Vector3<f64>, f64) {
    let mut best = (0.0, Vector3::zeros());
    for p in points {
        let weight: f64 = points
            .iter()
            .map(|q| {
                let d = ((q.x - p.x).powi(2) + (q.y - p.y).powi(2)).sqrt();
                (1.0 - d / 0.03).max(0.0)
            })
            .sum();
        if weight > best.0 {
            best = (weight, *p);
        }
    }
    let at = best.1;
    let mut yaw_best = (0usize, 0.0);
    for k in 0..12 {
        let yaw = std::f64::consts::PI * f64::from(k) / 12.0;
        let (closing, width) = (
            Vector3::new(-yaw.sin(), yaw.cos(), 0.0),
            Vector3::new(yaw.cos(), yaw.sin(), 0.0),
        );
        let swept = points
            .iter()
            .filter(|q| {
                let d = *q - at;
                d.dot(&closing).abs() < OPEN_HALF_GAP && d.dot(&width).abs() < PAD_HALF_WIDTH
            })
            .count();
        if swept > yaw_best.0 {
            yaw_best = (swept, yaw);
        }
    }
    (at, yaw_best.1)
}

fn plan(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    let top = ep.world.table_height();
    match stage {
        0 => {
            let points = ep.world.cloth_positions(ep.state.cloth?).ok()?;
            let (at, yaw) = pinch(&points);
            // Fingertips 1-4 mm above the table: under the bottom layer's centres.
            let z = top + FINGERTIP + rng.random_range(0.001..0.004);
            let grasp = down(at.x, at.y, z, yaw);
            let regrasp = rng.random_bool(style.regrasp_probability.clamp(0.0, 1.0));
            let mut segs = vec![Style::hold(from, false, rng.random_range(2..5))];
            segs.extend(super::grasp_segments(
                style,
                from,
                &grasp,
                top + 0.36,
                5,
                0.5,
                regrasp,
            ));
            Some(segs)
        }
        1 => Some(vec![Style::hold(from, true, rng.random_range(3..7))]),
        _ => None,
    }
}

fn evaluate(ep: &mut Episode) -> Result<Outcome, SimError> {
    // Judged where the robot left it: pinched between both pads, no particle on the
    // table. The judge does not lift it any further.
    let cloth = ep.state.cloth()?;
    let top = ep.world.table_height();
    let pads = ep
        .world
        .robot()
        .finger_colliders(ep.world.physics(), Arm::Right);
    let mut pinched = true;
    for pad in &pads {
        pinched &= !ep
            .world
            .cloth_touching(cloth, std::slice::from_ref(pad))?
            .is_empty();
    }
    let table = ep
        .world
        .object(ep.world.table())
        .map(|o| o.colliders.clone())
        .ok_or_else(|| SimError::Config("the world has no table".into()))?;
    let on_table = ep.world.cloth_touching(cloth, &table)?.len();
    let lowest = ep
        .world
        .cloth_positions(cloth)?
        .iter()
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    let clearance = lowest - SPEC.radius_m - top;
    let fingertips = ep.lowest_tool_z() - FINGERTIP - top;
    // Lifted at some tick: its centre rose 5 cm above where it lay.
    let start_z = ep.state.initial_pose("cloth")?.translation.z;
    let was_lifted = ep
        .log
        .iter()
        .filter_map(|t| t.cloth_centre)
        .any(|c| c.z > start_z + 0.05);
    let mut failures = Vec::new();
    if !pinched {
        let (name, detail) = if fingertips > 2.0 * SPEC.radius_m {
            (
                "did not descend far enough to grasp the cloth",
                format!(
                    "fingertips came no lower than {:.1} cm above the table",
                    fingertips * 100.0
                ),
            )
        } else if was_lifted {
            (
                "cloth slipped out of the gripper",
                "lifted, but no longer between both pads".into(),
            )
        } else {
            ("missed the cloth", "no cloth between the pads".into())
        };
        failures.push(Failure { name, detail });
    } else if on_table > 0 || clearance <= 0.0 {
        failures.push(Failure {
            name: "cloth not lifted clear of the table",
            detail: format!(
                "{on_table} particles touch the table, lowest {:.1} cm above it",
                clearance * 100.0
            ),
        });
    }
    Ok(Outcome {
        success: failures.is_empty(),
        detail: format!(
            "cloth pinched {pinched}, {on_table} particles on the table, lowest part {:.1} cm above it, fingertips came down to {:.1} cm",
            clearance * 100.0,
            fingertips * 100.0
        ),
        failures,
    })
}

/// (j) Cloth.
pub(super) const CLOTH_TASK: TaskFns = TaskFns {
    info: CLOTH_INFO,
    build,
    prepare: super::nothing_to_prepare,
    plan,
    judge: evaluate,
    regions: || {
        // The cloth's centre: the bounding box of both regions and the gap between them.
        vec![(
            "cloth",
            (
                [REGION_A.0[0], REGION_A.0[1]],
                [REGION_A.1[0], REGION_B.1[1]],
            ),
        )]
    },
    rests_in: super::rests_in_world,
};
