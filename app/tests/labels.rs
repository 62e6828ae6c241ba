//! The inferred object position (appendix B): from the right gripper's pose history and
//! open/close status alone, it tracks the simulator's true position of a pushed block
//! within 2 cm once the gripper has touched it, and of a carried apple.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use vril::demo::{DemoConfig, record_one};
use vril_render::{Gpu, GpuConfig};
use vril_sim::operator::{ScriptedOperator, run};
use vril_sim::tasks::{Episode, Split, TaskName};

/// Worst distance between label and truth (m) from the first tick `role` moved, and how
/// many ticks that covered.
fn worst_error(task: TaskName, role: &str, seed: u64) -> (f64, usize) {
    let dir =
        std::env::temp_dir().join(format!("vril-labels-{task}-{seed}-{}", std::process::id()));
    let config = DemoConfig {
        task,
        split: Split::Train,
        first_seed: seed,
        episodes: 1,
        out: dir.clone(),
        jobs: 1,
        shard: vril::episodes::Shard::ALL,
        noise: true,
        keep_failures: false,
        hd_camera: false,
        disturbance_m: 0.0,
        disturbance_scope: vril_sim::operator::DisturbanceScope::Everywhere,
        rerun: None,
    };
    let gpu = Gpu::new(&GpuConfig::for_tests()).unwrap();
    let (path, outcome) = record_one(&gpu, &config, seed, &dir).unwrap();
    assert!(outcome.success, "{}", outcome.detail);
    let file = vril_learn::episode::read_episode(&path).unwrap();
    // The same demonstration again, for the truth (the physics is deterministic).
    let mut ep = Episode::new(task, Split::Train, seed).unwrap();
    let demo = run(
        &mut ep,
        &mut ScriptedOperator::new(task, Split::Train, seed),
    )
    .unwrap();
    assert_eq!(demo.commands.len(), file.samples.len());
    let start = ep.state.initial_pose(role).unwrap().translation.vector;
    let after = ep.trajectory_of(role).unwrap();
    // Sample t is observed before command t: the object is where command t-1 left it.
    let truth = |t: usize| {
        if t == 0 {
            start
        } else {
            after[t - 1].translation.vector
        }
    };
    let touched = (0..file.samples.len())
        .find(|&t| (truth(t) - start).norm() > 0.002)
        .expect("the object moved");
    let mut worst: f64 = 0.0;
    for t in touched..file.samples.len() {
        let label = file.samples[t]
            .object_position
            .expect("a label once touched");
        let e = (label - truth(t)).norm();
        if std::env::var_os("VRIL_DEBUG_LABELS").is_some() {
            let p = &file.samples[t].gripper_points;
            let q = truth(t);
            eprintln!(
                "{t}: tool ({:.3} {:.3} {:.3}) label ({:.3} {:.3} {:.3}) truth ({:.3} {:.3} {:.3}) err {e:.3}",
                p[0], p[1], p[2], label.x, label.y, label.z, q.x, q.y, q.z
            );
        }
        worst = worst.max(e);
    }
    (worst, file.samples.len() - touched)
}

#[test]
fn the_inferred_position_of_a_pushed_block_is_within_2_cm_once_touched() {
    for seed in [0, 3] {
        let (worst, ticks) = worst_error(TaskName::Pushing, "block", seed);
        assert!(
            ticks > 10,
            "seed {seed}: only {ticks} ticks after the first touch"
        );
        assert!(
            worst <= 0.02,
            "seed {seed}: the inferred block was {worst:.3} m off"
        );
    }
}

#[test]
fn the_inferred_position_of_a_carried_apple_is_within_2_cm_once_grasped() {
    let (worst, ticks) = worst_error(TaskName::GraspAndPlace, "apple", 1);
    assert!(ticks > 10);
    assert!(worst <= 0.02, "the inferred apple was {worst:.3} m off");
}
