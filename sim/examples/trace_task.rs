//! Prints one scripted episode tick by tick: `trace_task TASK SEED [test]`.
use vril_sim::Arm;
use vril_sim::operator::{PrivilegedOperator, ScriptedOperator};
use vril_sim::tasks::{Episode, Split, TaskName};

fn main() -> Result<(), vril_sim::SimError> {
    let args: Vec<String> = std::env::args().collect();
    let task: TaskName = args.get(1).map_or("reaching", String::as_str).parse()?;
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let split = if args.get(3).map(String::as_str) == Some("test") {
        Split::Test
    } else {
        Split::Train
    };
    let mut ep = Episode::new(task, split, seed)?;
    let mut op = ScriptedOperator::new(task, split, seed);
    while !ep.timed_out() {
        let Some(c) = op.next(&ep) else { break };
        ep.command(&c.target, c.closed)?;
        let r = ep.world.robot();
        let t = r.target(Arm::Right).translation.vector;
        let p = r.tool_pose(Arm::Right).translation.vector;
        let cloth_top = ep.world.scene().cloths.first().map_or(0.0, |c| {
            c.positions.iter().map(|p| p[2]).fold(0.0f32, f32::max)
        });
        let near = ep.world.scene().cloths.first().map_or(0, |c| {
            c.positions
                .iter()
                .filter(|q| {
                    ((q[0] as f64 - p.x).powi(2) + (q[1] as f64 - p.y).powi(2)).sqrt() < 0.03
                })
                .count()
        });
        let yaws: Vec<String> = ep
            .state
            .objects
            .iter()
            .filter_map(|(n, id)| {
                ep.world.object_pose(*id).map(|q| {
                    let (r, pi, y) = q.rotation.euler_angles();
                    format!(
                        "{n} rpy({:.0},{:.0},{:.0})",
                        r.to_degrees(),
                        pi.to_degrees(),
                        y.to_degrees()
                    )
                })
            })
            .collect();
        print!("cloth top {cloth_top:.3} near {near} {} ", yaws.join(" "));
        let objs: Vec<String> = ep
            .state
            .objects
            .iter()
            .filter_map(|(n, id)| {
                ep.world.object_pose(*id).map(|q| {
                    format!(
                        "{n} ({:.3},{:.3},{:.3})",
                        q.translation.x, q.translation.y, q.translation.z
                    )
                })
            })
            .collect();
        println!(
            "{:3} cmd ({:.3},{:.3},{:.3}) {} | target ({:.3},{:.3},{:.3}) tool ({:.3},{:.3},{:.3}) gap {:.3} | {}",
            ep.ticks,
            c.target.translation.x,
            c.target.translation.y,
            c.target.translation.z,
            if c.closed { "C" } else { "o" },
            t.x,
            t.y,
            t.z,
            p.x,
            p.y,
            p.z,
            r.gripper_gap(Arm::Right),
            objs.join(" ")
        );
    }
    let q = ep.world.robot().joint_positions(Arm::Right);
    let o = ep.world.robot().kinematics(Arm::Right).joint_origins(&q);
    println!(
        "q {:?}\nelbow {:?} wrist {:?}",
        q.as_slice(),
        o[3].as_slice(),
        o[5].as_slice()
    );
    let phys = ep.world.physics();
    for pair in phys.narrow_phase.contact_pairs() {
        if pair.has_any_active_contact() {
            let name = |c| {
                let body = phys
                    .colliders
                    .get(c)
                    .and_then(|c: &vril_sim::rapier3d::prelude::Collider| c.parent());
                let obj = ep
                    .world
                    .objects()
                    .iter()
                    .find(|o| Some(o.body) == body)
                    .map(|o| o.name.clone());
                obj.unwrap_or_else(|| {
                    format!(
                        "robot {:?} at {:?}",
                        body,
                        phys.colliders.get(c).map(|c| c.position().translation)
                    )
                })
            };
            let c1 = phys
                .colliders
                .get(pair.collider1)
                .map(|c| c.position().translation);
            let c2 = phys
                .colliders
                .get(pair.collider2)
                .map(|c| c.position().translation);
            println!(
                "contact: {} <-> {} (collider centres {c1:?} {c2:?})",
                name(pair.collider1),
                name(pair.collider2)
            );
        }
    }
    if std::env::var("TRACE_CLOSE").is_ok() {
        let at = ep.world.robot().target(Arm::Right);
        for k in 0..16 {
            let mut t = at;
            if k >= 6 {
                t.translation.z += 0.01 * f64::from((k - 5).min(5));
            }
            ep.world.robot_mut().set_target(Arm::Right, &t, true)?;
            ep.world.step();
            let b = ep
                .world
                .object_pose(ep.state.objects[0].1)
                .unwrap_or_else(nalgebra::Isometry3::identity);
            println!(
                "check {k}: gap {:.4} tool z {:.3} obj z {:.3} tilt {:.1}",
                ep.world.robot().gripper_gap(Arm::Right),
                ep.world.robot().tool_pose(Arm::Right).translation.z,
                b.translation.z,
                (b.rotation * nalgebra::Vector3::z()).z.acos().to_degrees()
            );
        }
        return Ok(());
    }
    let out = ep.evaluate()?;
    println!("{out:?}");
    Ok(())
}
