//! Same inputs, same trajectory, bit for bit: across two runs and across a snapshot.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use common::{pose, world};
use vril_sim::{Arm, World};

fn drive(w: &mut World, from_tick: usize, ticks: usize, trace: &mut Vec<u64>) {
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
        for arm in Arm::BOTH {
            trace.extend(w.robot().joint_positions(arm).iter().map(|q| q.to_bits()));
            trace.extend(w.robot().joint_velocities(arm).iter().map(|q| q.to_bits()));
        }
        trace.extend(
            w.object_pose(w.objects().len().saturating_sub(1).into())
                .iter()
                .flat_map(|p| {
                    p.translation
                        .vector
                        .iter()
                        .map(|x| x.to_bits())
                        .collect::<Vec<_>>()
                }),
        );
    }
}

fn world_with_objects() -> World {
    let mut w = world();
    w.scatter_boxes(10);
    w
}

#[test]
fn two_runs_with_the_same_inputs_are_bit_identical() {
    let (mut a, mut b) = (world_with_objects(), world_with_objects());
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    drive(&mut a, 0, 30, &mut ta);
    drive(&mut b, 0, 30, &mut tb);
    assert_eq!(ta.len(), tb.len());
    assert!(ta == tb, "trajectories differ");
}

#[test]
fn a_restored_snapshot_continues_bit_identically() {
    let mut a = world_with_objects();
    let mut ignore = Vec::new();
    drive(&mut a, 0, 10, &mut ignore);
    let bytes = a.snapshot().unwrap();
    let mut b = World::restore(&bytes).unwrap();
    let (mut ta, mut tb) = (Vec::new(), Vec::new());
    drive(&mut a, 10, 20, &mut ta);
    drive(&mut b, 10, 20, &mut tb);
    assert!(ta == tb, "restored world diverged");
    assert_eq!(a.tick(), b.tick());
}

#[test]
fn a_corrupt_snapshot_is_an_error_not_a_panic() {
    let a = world();
    let mut bytes = a.snapshot().unwrap();
    assert!(World::restore(b"not a snapshot").is_err());
    bytes.truncate(bytes.len() / 2);
    assert!(World::restore(&bytes).is_err());
}

#[test]
fn a_restored_cloth_episode_continues_bit_identically() {
    use vril_sim::operator::{Operator, ScriptedOperator};
    use vril_sim::tasks::{Episode, Split, TaskName};
    let mut ep = Episode::new(TaskName::Cloth, Split::Train, 4).unwrap();
    let mut op = ScriptedOperator::new(TaskName::Cloth, Split::Train, 4).unwrap();
    let mut commands = Vec::new();
    while let Some(c) = op.next(&ep) {
        commands.push(c);
        ep.command(&c.target, c.closed).unwrap();
    }
    // Restore from halfway (the cloth being pinched), replay the rest on both.
    let mut first = Episode::new(TaskName::Cloth, Split::Train, 4).unwrap();
    let half = commands.len() / 2;
    for c in &commands[..half] {
        first.command(&c.target, c.closed).unwrap();
    }
    let mut second = World::restore(&first.world.snapshot().unwrap()).unwrap();
    for c in &commands[half..] {
        first.command(&c.target, c.closed).unwrap();
        second
            .robot_mut()
            .set_target(Arm::Right, &c.target, c.closed)
            .unwrap();
        second.step();
    }
    let bits = |w: &World| -> Vec<u64> {
        w.cloth_positions(0)
            .iter()
            .flat_map(|p| p.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            .collect()
    };
    assert_eq!(bits(&first.world).len(), 300);
    assert!(
        bits(&first.world) == bits(&second),
        "restored cloth diverged"
    );
    assert!(
        bits(&ep.world) == bits(&second),
        "the replay differs from the run"
    );
}
