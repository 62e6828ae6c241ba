//! The floor the robot's physics step is measured against (`vril bench sim`'s
//! `rtf_bare_chain`): rapier alone, built as vril builds it (1 kHz, gravity,
//! `enhanced-determinism`), on a bare 7-link chain beside a table with one box. The
//! ratio of the robot's step to this one is the robot's overhead, measured in one run.
//! Also the robot scene's parts the benchmark and `examples/profile_scene` share: its
//! one cube, its hundred boxes and the sweep the right gripper follows.

use std::time::Instant;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, Group, InteractionGroups, InteractionTestMode, PhysicsWorld,
    RevoluteJointBuilder, RigidBodyBuilder, Vector,
};

/// The floor the robot's step is measured against: rapier alone, with vril's rate
/// and step settings, gravity and build, on a bare 7-link chain.
#[derive(Clone, Debug, serde::Serialize)]
pub struct BareChain {
    /// What it is.
    pub name: String,
    /// Simulated seconds run.
    pub simulated_s: f64,
    /// Wall seconds for them.
    pub wall_s: f64,
    /// Real-time factor.
    pub rtf: f64,
    /// Microseconds per 1 kHz step (setting the torques included).
    pub us_per_step: f64,
    /// Whether the chain touched the box.
    pub touched_box: bool,
    /// Most contact pairs with active contacts at one sampled step (every 100th).
    pub max_active_contact_pairs: usize,
}

/// rapier alone: a 7-link multibody chain of capsules (revolute joints alternating about
/// z, y and x, 5 kg in all, rapier's default joint settings) hanging from a fixed mount
/// beside a table with one 4 cm box, its tip sweeping over the box. Every step sets a
/// sinusoidal torque on each joint (equal and opposite on its two links, as the robot's
/// actuation does) and steps the world.
pub fn bare_chain(seconds: f64) -> BareChain {
    let mut w = PhysicsWorld::new();
    w.gravity = Vector::new(0.0, 0.0, -9.81);
    // The robot world's step settings (rate, solver iterations, contact softness, unit).
    let config = crate::WorldConfig::default();
    if let Ok(params) = crate::world::integration_parameters(&config) {
        w.integration_parameters = params;
    }
    let dt = f64::from(w.integration_parameters.dt);
    let table = w
        .bodies
        .insert(RigidBodyBuilder::fixed().translation(Vector::new(0.8, 0.0, 0.35)));
    w.colliders.insert_with_parent(
        ColliderBuilder::cuboid(0.3, 0.5, 0.35).friction(0.7),
        table,
        &mut w.bodies,
    );
    let cube = w
        .bodies
        .insert(RigidBodyBuilder::dynamic().translation(Vector::new(0.56, 0.0, 0.72)));
    let cube_collider = w.colliders.insert_with_parent(
        ColliderBuilder::cuboid(0.02, 0.02, 0.02)
            .density(500.0)
            .friction(0.8),
        cube,
        &mut w.bodies,
    );
    let mount = w
        .bodies
        .insert(RigidBodyBuilder::fixed().translation(Vector::new(0.2, 0.0, 1.25)));
    let axes = [
        Vector::Z,
        Vector::Y,
        Vector::X,
        Vector::Y,
        Vector::X,
        Vector::Y,
        Vector::X,
    ];
    let link_half = 0.035_f32;
    let mut links = Vec::new();
    let mut parent = mount;
    let mut z = 1.25_f32;
    for axis in axes {
        z -= 2.0 * link_half;
        let body = w.bodies.insert(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.2, 0.0, z))
                .angular_damping(0.5),
        );
        w.colliders.insert_with_parent(
            ColliderBuilder::capsule_z(link_half, 0.025)
                .density(2500.0)
                // As the robot's links: no contacts among themselves.
                .collision_groups(InteractionGroups::new(
                    Group::GROUP_1,
                    Group::ALL ^ Group::GROUP_1,
                    InteractionTestMode::And,
                )),
            body,
            &mut w.bodies,
        );
        let joint = RevoluteJointBuilder::new(axis)
            .local_anchor1(Vector::new(0.0, 0.0, -link_half))
            .local_anchor2(Vector::new(0.0, 0.0, link_half))
            .contacts_enabled(false);
        w.multibody_joints.insert(parent, body, joint, true);
        links.push((parent, body, axis));
        parent = body;
    }
    let link_colliders: Vec<ColliderHandle> = links
        .iter()
        .filter_map(|l| w.bodies.get(l.1))
        .flat_map(|b| b.colliders().iter().copied())
        .collect();
    let steps = (seconds / dt).round() as u64;
    let mut touched_box = false;
    let mut max_active = 0;
    let start = Instant::now();
    for k in 0..steps {
        let t = (k as f64 * dt) as f32;
        for (i, &(parent, child, axis)) in links.iter().enumerate() {
            let tau = 0.6 * (1.3 * t + i as f32).sin();
            let axis_world = match w.bodies.get(child) {
                Some(b) => b.position().rotation * axis,
                None => continue,
            };
            for (h, sign) in [(child, 1.0f32), (parent, -1.0)] {
                if let Some(b) = w.bodies.get_mut(h) {
                    b.reset_torques(false);
                    if b.is_dynamic() {
                        b.add_torque(axis_world * (sign * tau), true);
                    }
                }
            }
        }
        w.step();
        if k % 100 == 0 {
            max_active = max_active.max(
                w.narrow_phase
                    .contact_pairs()
                    .filter(|p| p.has_any_active_contact())
                    .count(),
            );
            touched_box |= w.narrow_phase.contact_pairs_with(cube_collider).any(|p| {
                p.has_any_active_contact()
                    && (link_colliders.contains(&p.collider1)
                        || link_colliders.contains(&p.collider2))
            });
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    let simulated_s = steps as f64 * dt;
    BareChain {
        name: "rapier alone: bare 7-link chain + table + 1 box".into(),
        simulated_s,
        wall_s,
        rtf: simulated_s / wall_s,
        us_per_step: wall_s * 1e6 / steps.max(1) as f64,
        touched_box,
        max_active_contact_pairs: max_active,
    }
}

/// Where the operator points at tick `k`: a sweep over the table with the closed gripper
/// pointing down, its fingertips 1.5 cm above the top, through the boxes (3 to 5 cm tall).
/// It starts in front of them (x = 0.47 m) and ploughs through their first rows.
pub fn sweep_target(k: u64, top: f64) -> Isometry3<f64> {
    let s = k as f64 * 0.1;
    Isometry3::from_parts(
        Translation3::new(
            0.56 - 0.09 * (0.9 * s).cos(),
            -0.25 + 0.16 * (0.6 * s).sin(),
            top + 0.03,
        ),
        UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.3 * (0.5 * s).sin()),
    )
}

/// The benchmark's one loose object: a 4 cm, 100 g cube on the table in reach of the
/// right arm.
pub fn add_cube(world: &mut crate::World) -> crate::ObjectId {
    let top = world.table_height();
    world.add_box(
        "cube",
        Vector3::repeat(0.02),
        &Isometry3::translation(0.7, 0.1, top + 0.02),
        0.1,
        0.8,
        [0.9, 0.2, 0.2, 1.0],
    )
}

/// `count` boxes, 3 to 5 cm, one layer on a 6 cm grid from 0.52 m over the table in
/// front of the right arm (10 columns; the sweep crosses the first rows).
pub fn place_boxes(world: &mut crate::World, count: usize) -> Vec<crate::ObjectId> {
    let top = world.table_height();
    let spacing = 0.06;
    (0..count)
        .map(|i| {
            // A low-discrepancy sequence: sizes and offsets vary, the same every run.
            let u = (i as f64 * 0.618_033_988_75).fract();
            let v = (i as f64 * 0.754_877_666_2).fract();
            let half = 0.015 + 0.01 * u;
            let (row, col) = ((i / 10) as f64, (i % 10) as f64);
            let x = 0.52 + spacing * row + 0.01 * (v - 0.5);
            let y = -0.25 + spacing * (col - 4.5) + 0.01 * (u - 0.5);
            world.add_box(
                &format!("box{i}"),
                Vector3::repeat(half),
                &Isometry3::translation(x, y, top + half + 0.001),
                0.05,
                0.6,
                [u as f32, v as f32, 0.5, 1.0],
            )
        })
        .collect()
}
