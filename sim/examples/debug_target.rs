//! Debug: hold one target and print the error, joints and torques.
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use vril_sim::{Arm, World, WorldConfig};
fn main() {
    let a: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let target = Isometry3::from_parts(Translation3::new(a[0], a[1], a[2]), UnitQuaternion::from_euler_angles(a[3], a[4], a[5]));
    let mut w = World::new(WorldConfig::default()).unwrap();
    let kin = w.robot().kinematics(Arm::Right).clone();
    for t in 0..20 {
        w.robot_mut().set_target(Arm::Right, &target, false).unwrap();
        w.step();
        let p = w.robot().tool_pose(Arm::Right);
        if t % 2 == 1 {
            let q = w.robot().joint_positions(Arm::Right);
            let lim: Vec<String> = (0..7).map(|i| match kin.joints[i].limits { Some((lo, hi)) => format!("{:.2}[{:.2},{:.2}]", q[i], lo, hi), None => format!("{:.2}", q[i]) }).collect();
            println!("t={:.1} err {:.4} m {:.2} deg q {} tau {:?}", w.time_s(), (p.translation.vector - target.translation.vector).norm(), p.rotation.angle_to(&target.rotation).to_degrees(), lim.join(" "), w.robot().joint_torques(Arm::Right).iter().map(|x| (x * 10.0).round() / 10.0).collect::<Vec<_>>());
        }
    }
}
