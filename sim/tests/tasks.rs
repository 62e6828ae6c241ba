//! The ten tasks as a user meets them: the scripted operator demonstrates each, holding
//! still fails, typical failures are recognised, episodes replay bit for bit, and initial
//! states stay inside the paper's regions.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use nalgebra::Vector3;
use vril_sim::operator::{
    DisturbanceScope, HoldStill, PrivilegedOperator, ScriptedOperator, demonstrate, run,
};
use vril_sim::tasks::{Episode, Split, TaskName};

fn success_rate(task: TaskName, split: Split, episodes: u64) -> (f64, f64) {
    let mut ok = 0;
    let mut ticks = 0;
    for seed in 0..episodes {
        let (_, demo) = demonstrate(task, split, seed).unwrap();
        ok += u64::from(demo.outcome.success);
        // The demonstration's length: ticks until the operator last moved the target or
        // changed the gripper (as an evaluation counts a policy's), so the final hold,
        // where the operator waits with the task done, is not counted.
        let c = &demo.commands;
        let still = c
            .windows(2)
            .rev()
            .take_while(|w| {
                w[0].closed == w[1].closed
                    && (w[0].target.translation.vector - w[1].target.translation.vector).norm()
                        < 1e-9
                    && w[0].target.rotation.angle_to(&w[1].target.rotation) < 1e-9
            })
            .count();
        ticks += c.len() - still;
        if !demo.outcome.success {
            println!(
                "{task} {} seed {seed}: {} {:?}",
                split.as_str(),
                demo.outcome.detail,
                demo.outcome.failures
            );
        }
    }
    (ok as f64 / episodes as f64, ticks as f64 / episodes as f64)
}

fn scripted_operator_succeeds(task: TaskName) {
    let (train_min, test_min) = (0.95, 0.90);
    let (train, train_len) = success_rate(task, Split::Train, 40);
    let (test, _) = success_rate(task, Split::Test, 40);
    let target = f64::from(task.info().table_i_length);
    println!(
        "{task}: train {:.0} %, test {:.0} %, mean length {train_len:.1} ticks (Table I: {target})",
        train * 100.0,
        test * 100.0
    );
    assert!(
        train >= train_min,
        "{task}: train success {train:.3} < {train_min}"
    );
    assert!(
        test >= test_min,
        "{task}: test success {test:.3} < {test_min}"
    );
    assert!(
        (train_len / target - 1.0).abs() <= 0.4,
        "{task}: demonstrations last {train_len:.1} ticks on average, Table I says {target}"
    );
}

#[test]
fn reaching_is_demonstrated() {
    scripted_operator_succeeds(TaskName::Reaching);
}

#[test]
fn grasping_is_demonstrated() {
    scripted_operator_succeeds(TaskName::Grasping);
}

#[test]
fn pushing_is_demonstrated() {
    scripted_operator_succeeds(TaskName::Pushing);
}

#[test]
fn grasp_and_place_is_demonstrated() {
    scripted_operator_succeeds(TaskName::GraspAndPlace);
}

#[test]
fn grasp_drop_push_is_demonstrated() {
    scripted_operator_succeeds(TaskName::GraspDropPush);
}

#[test]
fn grasp_place_x2_is_demonstrated() {
    scripted_operator_succeeds(TaskName::GraspPlaceX2);
}

#[test]
fn nail_is_demonstrated() {
    scripted_operator_succeeds(TaskName::Nail);
}

#[test]
fn cube_is_demonstrated() {
    scripted_operator_succeeds(TaskName::Cube);
}

#[test]
fn cloth_is_demonstrated() {
    scripted_operator_succeeds(TaskName::Cloth);
}

#[test]
fn plane_is_demonstrated() {
    scripted_operator_succeeds(TaskName::Plane);
}

#[test]
fn holding_still_fails_every_episode() {
    for task in TaskName::ALL {
        for seed in 0..6 {
            let mut ep = Episode::new(task, Split::Train, seed).unwrap();
            let demo = run(&mut ep, &mut HoldStill).unwrap();
            assert!(
                !demo.outcome.success,
                "{task} seed {seed}: holding still succeeded ({})",
                demo.outcome.detail
            );
        }
    }
}

fn failure_names(task: TaskName, provoke: impl Fn(&mut Episode)) -> Vec<&'static str> {
    let mut ep = Episode::new(task, Split::Train, 3).unwrap();
    provoke(&mut ep);
    let demo = run(&mut ep, &mut HoldStill).unwrap();
    assert!(!demo.outcome.success);
    demo.outcome.failures.iter().map(|f| f.name).collect()
}

/// Knocks an object sideways near its top.
fn knock(ep: &mut Episode, role: &str, impulse: Vector3<f64>, height: f64) {
    let id = ep.state.object(role).unwrap();
    let p = ep.world.object_pose(id).unwrap().translation.vector + Vector3::new(0.0, 0.0, height);
    ep.world.apply_impulse_at(id, impulse, p);
}

/// Puts an object somewhere else (rotated by `roll` about x).
fn place(ep: &mut Episode, role: &str, x: f64, y: f64, z: f64, roll: f64) {
    let id = ep.state.object(role).unwrap();
    let pose = nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(x, y, z),
        nalgebra::UnitQuaternion::from_euler_angles(roll, 0.0, 0.0),
    );
    ep.world.set_object_pose(id, &pose);
}

#[test]
fn typical_failures_are_detected_when_provoked() {
    type Provoke = Box<dyn Fn(&mut Episode)>;
    let cases: Vec<(TaskName, &str, Provoke)> = vec![
        (
            TaskName::Reaching,
            "knocked over the bottle",
            Box::new(|ep| knock(ep, "bottle", Vector3::new(0.0, 0.25, 0.0), 0.08)),
        ),
        (
            TaskName::Grasping,
            "did not close the gripper",
            Box::new(|_| {}),
        ),
        (
            TaskName::Pushing,
            "block stuck at the zone's boundary",
            Box::new(|ep| {
                let top = ep.world.table_height();
                place(ep, "block", 0.52, 0.15 - 0.08 - 0.015, top + 0.012, 0.0);
            }),
        ),
        (
            TaskName::Pushing,
            "did not move the block",
            Box::new(|_| {}),
        ),
        (
            TaskName::GraspAndPlace,
            "failed to grasp the apple",
            Box::new(|_| {}),
        ),
        (
            TaskName::GraspPlaceX2,
            "failed to grasp the second fruit",
            Box::new(|_| {}),
        ),
        (
            TaskName::GraspPlaceX2,
            "failed to grasp the first fruit",
            Box::new(|_| {}),
        ),
        (
            TaskName::GraspPlaceX2,
            // Carried 10 cm from its start, but 10 cm short of its point.
            "a fruit rolled away",
            Box::new(|ep| {
                let o = ep.pose_of("orange").unwrap().translation;
                place(ep, "orange", o.x, o.y + 0.10, o.z, 0.0);
            }),
        ),
        (
            TaskName::GraspDropPush,
            "toppled the bowl",
            Box::new(|ep| {
                let top = ep.world.table_height();
                place(ep, "bowl", 0.55, 0.0, top + 0.06, std::f64::consts::PI);
            }),
        ),
        (
            TaskName::Cloth,
            "did not descend far enough to grasp the cloth",
            Box::new(|_| {}),
        ),
        (TaskName::Nail, "missed the nail", Box::new(|_| {})),
        (
            TaskName::Plane,
            "did not land the peg in the plane",
            Box::new(|_| {}),
        ),
        (
            TaskName::Cube,
            // Lying across the slot's mouth: 5 cm long over a 4.4 cm slot.
            "stopped short of the slot",
            Box::new(|ep| {
                let cube = ep.pose_of("cube").unwrap().translation;
                place(
                    ep,
                    "block",
                    cube.x,
                    cube.y,
                    cube.z + 0.04 + 0.02,
                    std::f64::consts::FRAC_PI_2,
                );
            }),
        ),
        (
            TaskName::Cube,
            "did not bring the block to the cube",
            Box::new(|_| {}),
        ),
        (
            TaskName::GraspDropPush,
            "knocked the cup",
            Box::new(|ep| knock(ep, "cup", Vector3::new(0.0, 0.3, 0.0), 0.0)),
        ),
    ];
    let covered: std::collections::BTreeSet<_> = cases.iter().map(|c| c.0).collect();
    assert_eq!(
        covered.len(),
        TaskName::ALL.len(),
        "every task has a provoked failure"
    );
    for (task, expected, provoke) in cases {
        let names = failure_names(task, provoke);
        assert!(
            names.contains(&expected),
            "{task}: expected {expected:?}, detected {names:?}"
        );
    }
}

#[test]
fn the_same_seed_replays_the_same_episode_bit_for_bit() {
    for task in [TaskName::GraspDropPush, TaskName::Pushing, TaskName::Cloth] {
        let trace = || {
            let mut ep = Episode::new(task, Split::Test, 11).unwrap();
            let mut op = ScriptedOperator::new(task, Split::Test, 11);
            let mut bits = Vec::new();
            while let Some(c) = op.next(&ep) {
                ep.command(&c.target, c.closed).unwrap();
                if let Some(cloth) = ep.state.cloth {
                    bits.extend(
                        ep.world
                            .cloth_positions(cloth)
                            .unwrap()
                            .iter()
                            .flat_map(|p| p.iter().map(|x| x.to_bits()).collect::<Vec<_>>()),
                    );
                }
                for (_, id) in &ep.state.objects {
                    let p = ep.world.object_pose(*id).unwrap();
                    bits.extend(
                        p.translation
                            .vector
                            .iter()
                            .chain(p.rotation.coords.iter())
                            .map(|x| x.to_bits()),
                    );
                }
                bits.extend(
                    ep.world
                        .robot()
                        .joint_positions(vril_sim::Arm::Right)
                        .iter()
                        .map(|x| x.to_bits()),
                );
                if ep.timed_out() {
                    break;
                }
            }
            bits
        };
        let (a, b) = (trace(), trace());
        assert!(!a.is_empty());
        assert!(a == b, "{task}: two runs of the same seed differ");
    }
}

/// The largest distance between linked neighbours of the cloth, over its rest length.
fn cloth_stretch(ep: &Episode) -> f64 {
    let p = ep.world.cloth_positions(ep.state.cloth().unwrap()).unwrap();
    let n = vril_sim::tasks::CLOTH_SIDE;
    let mut worst: f64 = 0.0;
    for r in 0..n {
        for c in 0..n {
            let here = p[r * n + c];
            if c + 1 < n {
                worst = worst.max((p[r * n + c + 1] - here).norm());
            }
            if r + 1 < n {
                worst = worst.max((p[(r + 1) * n + c] - here).norm());
            }
        }
    }
    worst / vril_sim::tasks::CLOTH_SPEC.spacing_m
}

#[test]
fn the_cloth_lies_disheveled_in_its_regions_and_hangs_unstretched_when_lifted() {
    use vril_sim::tasks::{CLOTH_REGION_A, CLOTH_REGION_B, CLOTH_REGION_BETWEEN, Region};
    let inside = |(x, y): (f64, f64), (xr, yr): Region| {
        let slack = 0.005;
        x >= xr[0] - slack && x <= xr[1] + slack && y >= yr[0] - slack && y <= yr[1] + slack
    };
    let mut heights = Vec::new();
    let mut regions_used = [0; 2];
    for split in [Split::Train, Split::Test] {
        for seed in 0..12 {
            let ep = Episode::new(TaskName::Cloth, split, seed).unwrap();
            let c = ep.state.initial_pose("cloth").unwrap().translation;
            let at = (c.x, c.y);
            match split {
                Split::Train => {
                    let (a, b) = (inside(at, CLOTH_REGION_A), inside(at, CLOTH_REGION_B));
                    assert!(
                        a || b,
                        "train seed {seed}: cloth centre {at:?} in neither region"
                    );
                    regions_used[usize::from(b)] += 1;
                }
                Split::Test => assert!(
                    inside(at, CLOTH_REGION_BETWEEN),
                    "test seed {seed}: cloth centre {at:?} not between the regions"
                ),
            }
            let top = ep.world.table_height();
            let high = ep
                .world
                .cloth_positions(ep.state.cloth().unwrap())
                .unwrap()
                .iter()
                .map(|p| p.z - top)
                .fold(0.0, f64::max);
            heights.push(high);
            assert!(
                cloth_stretch(&ep) < 1.05,
                "seed {seed}: cloth stretched at rest"
            );
        }
    }
    assert!(
        regions_used[0] > 0 && regions_used[1] > 0,
        "{regions_used:?}"
    );
    // Disheveled: some states lie nearly flat, others are piled in folds.
    let (lo, hi) = heights.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), h| {
        (lo.min(*h), hi.max(*h))
    });
    assert!(
        lo < 0.02 && hi > 0.05,
        "pile heights from {lo:.3} to {hi:.3} m"
    );

    // Lifted by its scripted operator, it hangs from the gripper without stretching.
    let (ep, demo) = demonstrate(TaskName::Cloth, Split::Train, 2).unwrap();
    assert!(demo.outcome.success, "{}", demo.outcome.detail);
    let stretch = cloth_stretch(&ep);
    assert!(
        stretch < 1.15,
        "a link of the hanging cloth is at {stretch:.2} x its length"
    );
}

#[test]
fn a_cloth_moved_after_the_operator_planned_is_missed() {
    let mut ep = Episode::new(TaskName::Cloth, Split::Train, 5).unwrap();
    let mut op = ScriptedOperator::new(TaskName::Cloth, Split::Train, 5);
    let first = op.next(&ep).unwrap();
    ep.command(&first.target, first.closed).unwrap();
    let cloth = ep.state.cloth().unwrap();
    ep.world
        .shift_cloth(cloth, Vector3::new(0.0, 0.15, 0.0))
        .unwrap();
    let demo = run(&mut ep, &mut op).unwrap();
    let names: Vec<_> = demo.outcome.failures.iter().map(|f| f.name).collect();
    assert!(!demo.outcome.success);
    assert!(
        names.contains(&"missed the cloth"),
        "{names:?}: {}",
        demo.outcome.detail
    );
}

/// The scripted operator with a person's mistake spliced in: `tamper` is given the
/// operator and returns this tick's command (privileged, like the operator: a fixture).
struct Tampered<F: FnMut(&Episode, &mut ScriptedOperator) -> Option<Command>> {
    inner: ScriptedOperator,
    tamper: F,
}

impl<F: FnMut(&Episode, &mut ScriptedOperator) -> Option<Command>> PrivilegedOperator
    for Tampered<F>
{
    fn next(&mut self, ep: &Episode) -> Option<Command> {
        (self.tamper)(ep, &mut self.inner)
    }
}

use vril_sim::operator::Command;

fn tampered_failures(
    task: TaskName,
    seed: u64,
    tamper: impl FnMut(&Episode, &mut ScriptedOperator) -> Option<Command>,
) -> Vec<&'static str> {
    // The same seed untampered succeeds, so the tampering is what fails it.
    let (_, clean) = demonstrate(task, Split::Train, seed).unwrap();
    assert!(
        clean.outcome.success,
        "{task} seed {seed}: {}",
        clean.outcome.detail
    );
    let mut ep = Episode::new(task, Split::Train, seed).unwrap();
    let mut op = Tampered {
        inner: ScriptedOperator::new(task, Split::Train, seed),
        tamper,
    };
    let demo = run(&mut ep, &mut op).unwrap();
    assert!(!demo.outcome.success, "{task}: {}", demo.outcome.detail);
    demo.outcome.failures.iter().map(|f| f.name).collect()
}

#[test]
fn pushing_with_the_gripper_opened_on_the_way_fails() {
    let names = tampered_failures(TaskName::Pushing, 2, |ep, op| {
        let mut c = op.next(ep)?;
        if (8..11).contains(&ep.ticks) {
            c.closed = false;
        }
        Some(c)
    });
    assert!(names.contains(&"opened the gripper"), "{names:?}");
}

#[test]
fn grasp_and_place_holding_the_apple_over_the_plate_fails() {
    let mut closed_once = false;
    let names = tampered_failures(TaskName::GraspAndPlace, 1, move |ep, op| {
        let mut c = op.next(ep)?;
        // Once the gripper has closed on the apple, it never opens again.
        closed_once |= c.closed;
        c.closed |= closed_once;
        Some(c)
    });
    assert_eq!(names, ["did not release the apple"]);
}

#[test]
fn grasp_place_x2_with_a_pause_between_the_placements_fails() {
    let mut paused = 0;
    let names = tampered_failures(TaskName::GraspPlaceX2, 1, move |ep, op| {
        let orange_placed = {
            let p = ep.pose_of("orange").unwrap();
            let g = ep.state.goal("orange").unwrap();
            (p.translation.vector - g.translation.vector).xy().norm() < 0.04
                && !ep.world.robot().gripper_closed(vril_sim::Arm::Right)
        };
        if orange_placed && paused < 25 {
            // Stand still 2.5 s, then carry on.
            paused += 1;
            return Some(Command {
                target: ep.world.robot().target(vril_sim::Arm::Right),
                closed: false,
            });
        }
        op.next(ep)
    });
    assert!(
        names.contains(&"paused between the placements"),
        "{names:?}"
    );
}

/// A train-split episode of `seed` and its scripted operator, disturbed by `sigma`.
fn disturbed(
    task: TaskName,
    seed: u64,
    sigma: f64,
    scope: DisturbanceScope,
) -> (Episode, ScriptedOperator) {
    let ep = Episode::new(task, Split::Train, seed).unwrap();
    let op = ScriptedOperator::disturbed(task, Split::Train, seed, sigma, scope).unwrap();
    (ep, op)
}

/// A disturbed demonstration (DART) means the undisturbed one's path: until the hand
/// touches anything, each tick's intended target is the undisturbed operator's command
/// of the same seed, while the commanded target strays from it by about the
/// disturbance, never by much more.
#[test]
fn a_disturbed_scripted_hand_means_the_undisturbed_path_and_strays_from_it_by_the_disturbance() {
    let (task, seed, sigma) = (TaskName::Reaching, 3, 0.01);
    let mut plain_ep = Episode::new(task, Split::Train, seed).unwrap();
    let mut plain = ScriptedOperator::new(task, Split::Train, seed);
    let (mut ep, mut op) = disturbed(task, seed, sigma, DisturbanceScope::Everywhere);
    assert_eq!(op.style(), plain.style());
    let (mut worst, mut squares, mut ticks) = (0.0f64, 0.0, 0u32);
    // The hand is in free space for the first 15 ticks (1.5 s) of a reach.
    for _ in 0..15 {
        let c = plain.next(&plain_ep).unwrap();
        let d = op.next(&ep).unwrap();
        let meant = op
            .intended()
            .expect("a disturbed command says what it meant");
        assert!(
            (meant.translation.vector - c.target.translation.vector).norm() < 1e-12
                && meant.rotation.angle_to(&c.target.rotation) < 1e-12,
            "the intended target left the undisturbed path"
        );
        assert_eq!(d.closed, c.closed);
        assert!(d.target.rotation.angle_to(&meant.rotation) < 1e-12);
        let off = (d.target.translation.vector - meant.translation.vector).norm();
        worst = worst.max(off);
        squares += off * off;
        ticks += 1;
        plain_ep.command(&c.target, c.closed).unwrap();
        ep.command(&d.target, d.closed).unwrap();
    }
    let rms = (squares / f64::from(ticks)).sqrt();
    assert!(rms > 0.002, "the hand was hardly disturbed: {rms} m rms");
    assert!(
        worst < 6.0 * sigma,
        "the hand strayed {worst} m from its path"
    );
    assert!(
        plain.intended().is_none(),
        "an undisturbed command means itself"
    );
    for bad in [f64::NAN, -0.01, 0.5] {
        let err = ScriptedOperator::disturbed(
            task,
            Split::Train,
            seed,
            bad,
            DisturbanceScope::Everywhere,
        )
        .expect_err("a disturbance out of range");
        assert!(err.to_string().contains("disturbance"), "{err}");
    }
}

/// A disturbance kept to free space dies out on the fine moves: the hand that drifted
/// on the way closes on the hammer where the undisturbed demonstration closes.
#[test]
fn a_disturbance_kept_to_free_space_has_died_out_when_the_gripper_closes() {
    let (task, sigma) = (TaskName::Grasping, 0.01);
    for seed in [0, 3] {
        let (mut ep, mut op) = disturbed(task, seed, sigma, DisturbanceScope::FreeSpace);
        let mut strayed: f64 = 0.0;
        loop {
            let c = op
                .next(&ep)
                .expect("the demonstration closes before it ends");
            let meant = op.intended().unwrap();
            let off = (c.target.translation.vector - meant.translation.vector).norm();
            if c.closed {
                assert!(
                    off < 0.1 * sigma,
                    "seed {seed}: closed {off} m off the path"
                );
                break;
            }
            strayed = strayed.max(off);
            ep.command(&c.target, c.closed).unwrap();
        }
        assert!(
            strayed > 0.5 * sigma,
            "seed {seed}: never strayed ({strayed} m)"
        );
    }
    assert_eq!(
        DisturbanceScope::parse("free-space").unwrap(),
        DisturbanceScope::FreeSpace
    );
    let err = DisturbanceScope::parse("fine").unwrap_err().to_string();
    assert!(err.contains("everywhere, free-space"), "{err}");
}
