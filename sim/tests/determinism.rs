//! Same inputs, same state, bit for bit: the *whole* world (its snapshot bytes) after
//! two runs, across a snapshot and restore, and an episode with its scripted operator
//! paused and resumed. (Across two processes: `app/tests/cli.rs`.)
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use common::{pose, world};
use vril_sim::operator::{PrivilegedOperator, ScriptedOperator, run};
use vril_sim::tasks::{Episode, Split, TaskName};
use vril_sim::{Arm, World};

fn drive(w: &mut World, from_tick: usize, ticks: usize) {
    for k in from_tick..from_tick + ticks {
        let s = k as f64 * 0.1;
        let target = pose(
            0.55 + 0.1 * s.sin(),
            -0.25 + 0.1 * (0.7 * s).cos(),
            0.9,
            0.0,
            1.4,
            0.3 * s.sin(),
        );
        w.robot_mut()
            .set_target(Arm::Right, &target, k % 20 > 10)
            .unwrap();
        w.robot_mut().set_head(0.2 * s.sin(), 0.8).unwrap();
        w.step();
    }
}

fn world_with_objects() -> World {
    let mut w = world();
    w.scatter_boxes(10);
    w
}

#[test]
fn two_runs_with_the_same_inputs_reach_the_same_whole_state() {
    let (mut a, mut b) = (world_with_objects(), world_with_objects());
    drive(&mut a, 0, 30);
    drive(&mut b, 0, 30);
    let (sa, sb) = (a.snapshot().unwrap(), b.snapshot().unwrap());
    assert!(sa.len() > 10_000, "a snapshot of {} bytes", sa.len());
    assert!(sa == sb, "the two worlds' snapshots differ");
    // And the state is not trivially constant: it moved.
    let mut c = world_with_objects();
    drive(&mut c, 0, 29);
    assert!(c.snapshot().unwrap() != sa);
}

#[test]
fn a_restored_snapshot_continues_to_the_same_whole_state() {
    let mut a = world_with_objects();
    drive(&mut a, 0, 10);
    let mut b = World::restore(&a.snapshot().unwrap()).unwrap();
    drive(&mut a, 10, 20);
    drive(&mut b, 10, 20);
    assert_eq!(a.tick(), b.tick());
    assert!(
        a.snapshot().unwrap() == b.snapshot().unwrap(),
        "restored world diverged"
    );
}

#[test]
fn a_corrupt_snapshot_is_an_error_not_a_panic() {
    let a = world();
    let mut bytes = a.snapshot().unwrap();
    assert!(World::restore(b"not a snapshot").is_err());
    bytes.truncate(bytes.len() / 2);
    assert!(World::restore(&bytes).is_err());
    assert!(Episode::restore(b"not an episode").is_err());
    assert!(ScriptedOperator::restore(&[0xff; 7]).is_err());
}

/// A scripted demonstration paused halfway (episode and operator snapshotted), resumed
/// from the bytes alone, ends in the same whole state with the same verdict.
fn paused_and_resumed(task: TaskName, split: Split, seed: u64) {
    let (whole, demo) = {
        let mut ep = Episode::new(task, split, seed).unwrap();
        let mut op = ScriptedOperator::new(task, split, seed);
        let demo = run(&mut ep, &mut op).unwrap();
        (ep, demo)
    };
    let half = demo.commands.len() / 2;
    assert!(half > 5, "{task}: {} commands", demo.commands.len());
    let mut ep = Episode::new(task, split, seed).unwrap();
    let mut op = ScriptedOperator::new(task, split, seed);
    for _ in 0..half {
        let c = op.next(&ep).unwrap();
        ep.command(&c.target, c.closed).unwrap();
    }
    let (ep_bytes, op_bytes) = (ep.snapshot().unwrap(), op.snapshot().unwrap());
    drop((ep, op));
    let mut ep = Episode::restore(&ep_bytes).unwrap();
    let mut op = ScriptedOperator::restore(&op_bytes).unwrap();
    assert_eq!(ep.ticks as usize, half);
    let rest = run(&mut ep, &mut op).unwrap();
    assert_eq!(half + rest.commands.len(), demo.commands.len(), "{task}");
    assert!(
        rest.commands[..] == demo.commands[half..],
        "{task}: the resumed operator commanded differently"
    );
    assert_eq!(rest.outcome, demo.outcome, "{task}");
    assert!(
        ep.world.snapshot().unwrap() == whole.world.snapshot().unwrap(),
        "{task}: the resumed episode ended in another state"
    );
}

#[test]
fn a_paused_cloth_demonstration_resumes_bit_identically() {
    paused_and_resumed(TaskName::Cloth, Split::Train, 4);
}

#[test]
fn a_paused_grasp_drop_push_demonstration_resumes_bit_identically() {
    paused_and_resumed(TaskName::GraspDropPush, Split::Test, 11);
}
