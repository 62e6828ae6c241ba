//! (j) Cloth: reach a disheveled cloth on the table, grasp it and lift it into the air.
//!
//! The cloth is a 10 x 10 grid of balls linked by rope joints ([`World::add_cloth`]).
//! Each initial state drops it as a leaning, zigzagged curtain, thrown sideways, so it
//! lands in folds and piles of its own; then the settled cloth is moved, shape kept, so
//! its centre lies where the split says.

use nalgebra::{Isometry3, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use super::{Episode, Failure, Outcome, Region, Split, TaskInfo, TaskState, down, table_marker};
use crate::SimError;
use crate::kinematics::Arm;
use crate::operator::{Segment, Style};
use crate::world::{ClothSpec, World};

pub(super) const INFO: TaskInfo = TaskInfo {
    description: "grasp a disheveled cloth lying in one of two 10 x 10 cm regions 20 cm apart and lift it into the air",
    success_rule: "lifted 5 cm more by hand and held 1 s, the cloth is pinched between both pads and no part of it is on the table",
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

pub(super) fn build(
    world: &mut World,
    split: Split,
    rng: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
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
    world.set_cloth_velocities(cloth, &velocities);
    for _ in 0..10 {
        world.step();
    }
    let c = centroid(&world.cloth_positions(cloth));
    world.shift_cloth(cloth, Vector3::new(centre.0 - c.x, centre.1 - c.y, 0.0));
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
        params: vec![("cloth", cloth as f64)],
        initial: vec![],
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

fn centroid(points: &[Vector3<f64>]) -> Vector3<f64> {
    let sum: Vector3<f64> = points.iter().sum();
    sum / points.len().max(1) as f64
}

/// The cloth's index in the world.
fn cloth_index(ep: &Episode) -> usize {
    ep.state.param("cloth") as usize
}

/// Centre of the cloth once settled (its role in [`super::regions`]).
pub(super) fn settled_pose(ep: &Episode) -> Isometry3<f64> {
    let c = centroid(&ep.world.cloth_positions(cloth_index(ep)));
    Isometry3::translation(c.x, c.y, c.z)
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

pub(super) fn plan(
    ep: &Episode,
    stage: usize,
    from: &Isometry3<f64>,
    style: &Style,
    rng: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    let top = ep.world.table_height();
    match stage {
        0 => {
            let (at, yaw) = pinch(&ep.world.cloth_positions(cloth_index(ep)));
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

pub(super) fn evaluate(ep: &mut Episode) -> Result<Outcome, SimError> {
    let cloth = cloth_index(ep);
    let top = ep.world.table_height();
    let pinched = |ep: &Episode| {
        let pads = ep
            .world
            .robot()
            .finger_colliders(ep.world.physics(), Arm::Right);
        pads.iter().all(|pad| {
            !ep.world
                .cloth_touching(cloth, std::slice::from_ref(pad))
                .is_empty()
        })
    };
    let held_before = pinched(ep);
    let closed = ep.world.robot().gripper_closed(Arm::Right);
    // The paper's check: lift a little more by hand and hold.
    ep.manual_move(Vector3::new(0.0, 0.0, 0.05), 5, closed)?;
    ep.manual(&[ep.world.robot().target(Arm::Right); 10], closed)?;
    let held = pinched(ep);
    let lowest = ep
        .world
        .cloth_positions(cloth)
        .iter()
        .map(|p| p.z)
        .fold(f64::INFINITY, f64::min);
    let clearance = lowest - SPEC.radius_m - top;
    let fingertips = ep.lowest_tool_z - FINGERTIP - top;
    let mut failures = Vec::new();
    if !held {
        let (name, detail) = if fingertips > 2.0 * SPEC.radius_m {
            (
                "did not descend far enough to grasp the cloth",
                format!(
                    "fingertips came no lower than {:.1} cm above the table",
                    fingertips * 100.0
                ),
            )
        } else if held_before {
            (
                "cloth slipped out of the gripper",
                "pinched at the end of the episode, not after lifting".into(),
            )
        } else {
            ("missed the cloth", "no cloth between the pads".into())
        };
        failures.push(Failure { name, detail });
    } else if clearance <= 0.01 {
        failures.push(Failure {
            name: "cloth not lifted clear of the table",
            detail: format!(
                "lowest particle {:.1} cm above the table",
                clearance * 100.0
            ),
        });
    }
    Ok(Outcome {
        success: failures.is_empty(),
        detail: format!(
            "cloth pinched {held}, lowest part {:.1} cm above the table, fingertips came down to {:.1} cm",
            clearance * 100.0,
            fingertips * 100.0
        ),
        failures,
    })
}
