//! Initial states as the appendix describes them, checked against the paper's own
//! numbers (or a documented deviation), not against the constants the samplers use:
//! region sizes, start poses, the declared number of states per split, and test states
//! that lie between training states.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use std::collections::BTreeSet;

use nalgebra::{Isometry3, Vector3};
use vril_sim::tasks::{Split, TaskName, TaskState, draw_initial_state};

const SEEDS: u64 = 60;

/// Where each thing of an initial state is (x, y, base frame): the task's objects, the
/// held receivers' places (cube, plane) and the cloth's centre; plus the gripper start.
fn layout(task: TaskName, split: Split, seed: u64) -> (Vec<(String, [f64; 2])>, Isometry3<f64>) {
    let (world, state) = draw_initial_state(task, split, seed).unwrap();
    let mut out = Vec::new();
    for (role, id) in &state.objects {
        let p = world.object_pose(*id).unwrap().translation;
        out.push(((*role).to_owned(), [p.x, p.y]));
    }
    for role in ["cube", "plane"] {
        if let Ok(g) = state.goal(role) {
            out.push((role.to_owned(), [g.translation.x, g.translation.y]));
        }
    }
    if let Some(c) = state.cloth {
        let p = world.cloth_positions(c).unwrap();
        let n = p.len() as f64;
        let sum: Vector3<f64> = p.iter().sum();
        out.push(("cloth".to_owned(), [sum.x / n, sum.y / n]));
    }
    (out, state.start)
}

fn positions(task: TaskName, split: Split, role: &str) -> Vec<[f64; 2]> {
    (0..SEEDS)
        .map(|seed| {
            let (l, _) = layout(task, split, seed);
            l.into_iter().find(|(r, _)| r == role).unwrap().1
        })
        .collect()
}

fn starts(task: TaskName, split: Split) -> Vec<Isometry3<f64>> {
    (0..SEEDS).map(|seed| layout(task, split, seed).1).collect()
}

/// (x extent, y extent) of points.
fn span(points: &[[f64; 2]]) -> [f64; 2] {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    for p in points {
        for i in 0..2 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    [hi[0] - lo[0], hi[1] - lo[1]]
}

/// Distinct points, to the millimetre.
fn distinct(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for p in points {
        let key = (
            (p[0] * 1000.0).round() as i64,
            (p[1] * 1000.0).round() as i64,
        );
        if seen.insert(key) {
            out.push(*p);
        }
    }
    out
}

/// A uniform region of the paper's size `[a, b]` (either orientation) is covered: the
/// samples span at least 85 % of each side and no more than the side.
fn assert_region(task: TaskName, role: &str, paper_cm: [f64; 2]) {
    let s = span(&positions(task, Split::Train, role));
    let mut got = [s[0] * 100.0, s[1] * 100.0];
    let mut want = paper_cm;
    got.sort_by(f64::total_cmp);
    want.sort_by(f64::total_cmp);
    for i in 0..2 {
        assert!(
            got[i] >= 0.85 * want[i] && got[i] <= want[i] + 0.5,
            "{task} {role}: train positions span {got:?} cm, the appendix says {want:?} cm"
        );
    }
}

fn dist(a: [f64; 2], b: [f64; 2]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

#[test]
fn free_form_objects_cover_the_appendix_regions() {
    assert_region(TaskName::Reaching, "bottle", [30.0, 50.0]);
    assert_region(TaskName::Grasping, "hammer", [15.0, 15.0]);
    assert_region(TaskName::Pushing, "block", [40.0, 20.0]);
    assert_region(TaskName::GraspDropPush, "apple", [20.0, 30.0]);
    assert_region(TaskName::GraspDropPush, "bowl", [20.0, 20.0]);
    // Fixed objects do not move between initial states.
    for (task, role) in [
        (TaskName::GraspDropPush, "cup"),
        (TaskName::GraspAndPlace, "plate"),
        (TaskName::Nail, "nail"),
        (TaskName::GraspPlaceX2, "orange"),
        (TaskName::GraspPlaceX2, "apple"),
    ] {
        let s = span(&positions(task, Split::Train, role));
        assert!(s[0] < 1e-9 && s[1] < 1e-9, "{task} {role} moves: {s:?}");
    }
}

#[test]
fn test_states_of_free_form_objects_lie_within_the_training_regime() {
    for (task, role) in [
        (TaskName::Reaching, "bottle"),
        (TaskName::Grasping, "hammer"),
        (TaskName::Pushing, "block"),
        (TaskName::GraspAndPlace, "apple"),
        (TaskName::GraspDropPush, "apple"),
        (TaskName::GraspDropPush, "bowl"),
    ] {
        let train = positions(task, Split::Train, role);
        let lo = |i: usize| train.iter().map(|p| p[i]).fold(f64::INFINITY, f64::min);
        let hi = |i: usize| train.iter().map(|p| p[i]).fold(f64::NEG_INFINITY, f64::max);
        for p in positions(task, Split::Test, role) {
            for i in 0..2 {
                // Sampled train extremes fall short of the region's edge by up to ~2 cm.
                assert!(
                    p[i] >= lo(i) - 0.02 && p[i] <= hi(i) + 0.02,
                    "{task} {role}: test position {p:?} outside the training regime"
                );
            }
        }
    }
}

#[test]
fn gripper_starts_are_the_appendix_poses() {
    // Reaching: one fixed pose.
    let s = starts(TaskName::Reaching, Split::Train);
    assert!(s.iter().all(|p| *p == s[0]), "reaching starts vary");
    // Grasping: pointing 45 degrees up, 45 degrees down, or horizontal.
    let pitches: BTreeSet<i64> = starts(TaskName::Grasping, Split::Train)
        .iter()
        .map(|p| {
            let axis = p.rotation * Vector3::x();
            (axis.z.asin().to_degrees()).round() as i64
        })
        .collect();
    assert_eq!(
        pitches,
        BTreeSet::from([-45, 0, 45]),
        "grasping start pitches"
    );
    // Pushing: top, middle and bottom positions, right of the block area.
    let push = starts(TaskName::Pushing, Split::Train);
    let xs: BTreeSet<i64> = push
        .iter()
        .map(|p| (p.translation.x * 1000.0).round() as i64)
        .collect();
    assert_eq!(xs.len(), 3, "pushing starts {xs:?}");
    let block_right = positions(TaskName::Pushing, Split::Train, "block")
        .iter()
        .map(|p| p[1])
        .fold(f64::INFINITY, f64::min);
    assert!(push.iter().all(|p| p.translation.y < block_right));
    // Nail: three training poses.
    let nail: BTreeSet<i64> = starts(TaskName::Nail, Split::Train)
        .iter()
        .map(|p| {
            (p.translation.x * 1e4).round() as i64 * 100_000
                + (p.translation.y * 1e4).round() as i64
        })
        .collect();
    assert_eq!(nail.len(), 3);
}

#[test]
fn cube_plane_and_cloth_places_have_the_appendix_geometry() {
    // Cube: two places 14 cm apart; the block at the corners of a 12 cm triangle.
    let cube = distinct(&positions(TaskName::Cube, Split::Train, "cube"));
    assert_eq!(cube.len(), 2);
    assert!((dist(cube[0], cube[1]) - 0.14).abs() < 1e-6);
    let block = distinct(&positions(TaskName::Cube, Split::Train, "block"));
    assert_eq!(block.len(), 3);
    for i in 0..3 {
        let d = dist(block[i], block[(i + 1) % 3]);
        assert!((d - 0.12).abs() < 0.002, "triangle side {d:.3}");
    }
    // Plane: the corners of a 5 x 8 cm rectangle; wheels: of a 7 x 9 cm one.
    for (role, paper) in [("plane", [5.0, 8.0]), ("wheels", [7.0, 9.0])] {
        let p = distinct(&positions(TaskName::Plane, Split::Train, role));
        assert_eq!(p.len(), 4, "{role} places {p:?}");
        let s = span(&p);
        let mut got = [s[0] * 100.0, s[1] * 100.0];
        got.sort_by(f64::total_cmp);
        assert!(
            (got[0] - paper[0]).abs() < 0.05 && (got[1] - paper[1]).abs() < 0.05,
            "{role} corners span {got:?} cm"
        );
    }
    // Cloth: two regions 20 cm apart. Deviation (ARCHITECTURE.md): each is 10 x 10 cm,
    // not the appendix's 50 x 50, because the arm reaches the table top-down only there.
    const CLOTH_REGION_CM: f64 = 10.0;
    let cloth = positions(TaskName::Cloth, Split::Train, "cloth");
    let mid = cloth.iter().map(|p| p[1]).sum::<f64>() / cloth.len() as f64;
    let (a, b): (Vec<[f64; 2]>, Vec<[f64; 2]>) = cloth.iter().copied().partition(|p| p[1] < mid);
    assert!(a.len() > 10 && b.len() > 10, "both regions used");
    let gap = b.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min)
        - a.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
    for r in [&a, &b] {
        let s = span(r);
        assert!(s[0] * 100.0 <= CLOTH_REGION_CM + 0.5 && s[1] * 100.0 <= CLOTH_REGION_CM + 0.5);
    }
    assert!((0.19..=0.23).contains(&gap), "gap {gap:.3} m");
    // Test: between the regions, in neither.
    for p in positions(TaskName::Cloth, Split::Test, "cloth") {
        let a_top = a.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max);
        let b_low = b.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        assert!(p[1] > a_top && p[1] < b_low, "test cloth at {p:?}");
    }
}

/// A whole initial state as a key: every position to the millimetre and the start pose.
fn state_key(task: TaskName, split: Split, seed: u64) -> Vec<i64> {
    let (l, start) = layout(task, split, seed);
    let mut key: Vec<i64> = l
        .iter()
        .flat_map(|(_, p)| {
            [
                (p[0] * 1000.0).round() as i64,
                (p[1] * 1000.0).round() as i64,
            ]
        })
        .collect();
    key.extend(
        start
            .translation
            .vector
            .iter()
            .map(|x| (x * 1000.0).round() as i64),
    );
    key.extend(
        start
            .rotation
            .coords
            .iter()
            .map(|x| (x * 1000.0).round() as i64),
    );
    // Orientation of the objects matters too (the plane's wheels, the pushed block).
    let (world, state): (_, TaskState) = draw_initial_state(task, split, seed).unwrap();
    for (_, id) in &state.objects {
        let q = world.object_pose(*id).unwrap().rotation.coords;
        key.extend(q.iter().map(|x| (x * 1e6).round() as i64));
    }
    key
}

#[test]
fn every_task_produces_the_number_of_states_it_declares() {
    for task in TaskName::ALL {
        let info = task.info();
        for (split, declared) in [
            (Split::Train, info.train_states),
            (Split::Test, info.test_states),
        ] {
            let keys: BTreeSet<Vec<i64>> = (0..SEEDS)
                .map(|seed| state_key(task, split, seed))
                .collect();
            match declared {
                Some(n) => assert_eq!(
                    keys.len(),
                    n,
                    "{task} {}: {n} states declared, {} drawn in {SEEDS} seeds",
                    split.as_str(),
                    keys.len()
                ),
                None => assert!(
                    keys.len() as u64 >= SEEDS - 1,
                    "{task} {}: declared continuous, only {} distinct states in {SEEDS} seeds",
                    split.as_str(),
                    keys.len()
                ),
            }
        }
    }
}

#[test]
fn nail_test_starts_are_midpoints_of_neighbouring_training_starts_drawn_equally() {
    let train = starts(TaskName::Nail, Split::Train);
    let nail = positions(TaskName::Nail, Split::Train, "nail")[0];
    let mut train_poses: Vec<Isometry3<f64>> = Vec::new();
    for p in &train {
        if !train_poses
            .iter()
            .any(|q| (q.translation.vector - p.translation.vector).norm() < 1e-9)
        {
            train_poses.push(*p);
        }
    }
    assert_eq!(train_poses.len(), 3);
    // Neighbours, geometrically: adjacent in bearing around the nail.
    let bearing = |p: &Isometry3<f64>| (p.translation.y - nail[1]).atan2(p.translation.x - nail[0]);
    train_poses.sort_by(|a, b| bearing(a).total_cmp(&bearing(b)));
    let yaw = |p: &Isometry3<f64>| {
        let z = p.rotation * Vector3::z();
        z.y.atan2(z.x)
    };
    let mut counts = [0usize; 2];
    for p in starts(TaskName::Nail, Split::Test) {
        let pair = (0..2).find(|&k| {
            let (a, b) = (&train_poses[k], &train_poses[k + 1]);
            let mid = (a.translation.vector + b.translation.vector) / 2.0;
            (p.translation.vector - mid).norm() < 1e-6
                && (yaw(&p) - (yaw(a) + yaw(b)) / 2.0).abs() < 1e-6
        });
        let Some(k) = pair else {
            panic!(
                "test start {:?} is not between two neighbouring training starts",
                p.translation
            );
        };
        counts[k] += 1;
        for t in &train_poses {
            let d = (p.translation.vector - t.translation.vector).xy().norm();
            assert!(
                d >= 0.03,
                "a test start lies {d:.3} m from a training start"
            );
        }
    }
    assert!(
        counts.iter().all(|&c| c as u64 >= SEEDS / 3),
        "neighbouring pairs drawn {counts:?} times"
    );
}

#[test]
fn test_splits_of_few_states_go_round_them_so_an_evaluation_visits_each_equally() {
    // Cube's nine test states and nail's two test starts, in turn by seed: any `n`
    // consecutive seeds visit each once. Plane's test positions (two plane midpoints by
    // two wheel midpoints; the yaw is drawn) likewise, four in turn.
    for (task, n, role) in [
        (TaskName::Cube, 9, None),
        (TaskName::Nail, 2, None),
        (TaskName::Plane, 4, Some("wheels")),
    ] {
        let key = |seed: u64| -> Vec<i64> {
            match role {
                None => state_key(task, Split::Test, seed),
                Some(_) => {
                    let (l, _) = layout(task, Split::Test, seed);
                    l.iter()
                        .flat_map(|(_, p)| p.iter().map(|x| (x * 1e6).round() as i64))
                        .collect()
                }
            }
        };
        let first: Vec<Vec<i64>> = (0..n).map(&key).collect();
        let distinct: BTreeSet<&Vec<i64>> = first.iter().collect();
        assert_eq!(
            distinct.len(),
            n as usize,
            "{task}: seeds 0..{n} repeat a state"
        );
        for seed in n..3 * n {
            assert_eq!(
                key(seed),
                first[(seed % n) as usize],
                "{task}: seed {seed} is not the state of seed {}",
                seed % n
            );
        }
    }
}
