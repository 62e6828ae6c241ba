use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use vril_sim::*;

#[test]
fn diag() {
    let t0 = std::time::Instant::now();
    let mut w = World::new(WorldConfig::default()).unwrap();
    println!("build {:?}", t0.elapsed());
    let r = w.robot();
    for arm in Arm::BOTH {
        let a = r.tool_pose(arm);
        let b = r.tool_pose_from_bodies(w.physics(), arm);
        println!("{arm:?} fk {:?} bodies {:?} q {:?}", a.translation.vector.as_slice(), b.translation.vector.as_slice(), r.joint_positions(arm).as_slice());
        println!("ws volume {}", r.workspace(arm).reachable_volume_m3());
    }
    let home = w.robot().tool_pose(Arm::Right);
    for i in 0..20 {
        w.step();
        let p = w.robot().tool_pose(Arm::Right);
        let b = w.robot().tool_pose_from_bodies(w.physics(), Arm::Right);
        if i % 4 == 0 { println!("t={:.1} err {:.4} fk-bodies {:.2e} tau {:?}", w.time_s(), (p.translation.vector - home.translation.vector).norm(), (p.translation.vector-b.translation.vector).norm(), w.robot().joint_torques(Arm::Right).as_slice()); }
    }
    // step target
    let target = Isometry3::from_parts(Translation3::new(0.65, -0.1, 0.85), UnitQuaternion::from_euler_angles(0.0, 1.2, 0.3));
    let t1 = std::time::Instant::now();
    for i in 0..15 {
        let iv = w.robot_mut().set_target(Arm::Right, &target, false).unwrap();
        w.step();
        let p = w.robot().tool_pose(Arm::Right);
        println!("t={:.1} {:?} pos err {:.4} rot err {:.2} deg", w.time_s(), iv, (p.translation.vector - target.translation.vector).norm(), p.rotation.angle_to(&target.rotation).to_degrees());
    }
    println!("1.5 s sim in {:?}", t1.elapsed());
    let _ = Vector3::<f64>::zeros();
}
