//! The PR2-like robot in rapier: two 7-DoF arms with parallel grippers, each a multibody
//! rooted at the fixed torso, and a pan/tilt head of two kinematic bodies, built from the
//! URDF. The robot owns its controllers, governors and 10 Hz targets; [`crate::World`]
//! steps it.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use rapier3d::prelude::*;

use crate::camera::{CameraIntrinsics, HeadCamera};
use crate::controller::{ArmState, ControllerConfig, Reference, arm_torques};
use crate::convert::vec3;
pub use crate::convert::{from_rapier, to_rapier};
use crate::governor::{Governor, GovernorConfig, GovernorStats, Interventions};
use crate::kinematics::{ARM_DOF, ARM_JOINTS, Arm, ArmKinematics, ArmVector, joint_motion};
use crate::urdf::{Geometry, JointKind, Link, RobotDescription};
use crate::workspace::Workspace;
use crate::{PR2_LIKE_URDF, SimError};

/// Collision group of every robot collider; robot colliders do not collide with each other.
pub const ROBOT_GROUP: Group = Group::GROUP_1;

/// Number of gripper-point poses kept in the observation history.
pub const POINT_HISTORY: usize = 5;

/// Gripper settings.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct GripperConfig {
    /// Largest force each finger pushes with (N).
    pub max_force_n: f64,
    /// Finger position gain (N/m).
    pub stiffness: f64,
    /// Finger velocity gain (N s/m).
    pub damping: f64,
    /// Friction coefficient of the finger pads.
    pub pad_friction: f64,
    /// Stiffness (N/m) of the linkage that keeps the two fingers symmetric about the
    /// palm, as the PR2's single-motor gripper does. Without it, two fingers squeezing
    /// at their force limit let a held object slide freely along the closing axis.
    pub centring_stiffness: f64,
    /// Damping (N s/m) of that linkage.
    pub centring_damping: f64,
    /// Offset of the second and third gripper points from the tool point (m).
    pub point_offset_m: f64,
    /// Fastest the finger servo's setpoint moves (m/s). Driven straight at the command,
    /// a finger slammed shut at metres per second and its impact spun the wrist past its
    /// velocity limits. Faster than the URDF's 0.2 m/s: at that speed an object the
    /// tasks place into an open hand (hammer, plane, cube) falls out before the pads
    /// reach it.
    pub max_speed_m_s: f64,
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            max_force_n: 40.0,
            stiffness: 2000.0,
            damping: 20.0,
            pad_friction: 1.2,
            centring_stiffness: 20_000.0,
            centring_damping: 60.0,
            point_offset_m: 0.05,
            max_speed_m_s: 1.0,
        }
    }
}

/// Head settings. The head is position-controlled: its pan and tilt move to the
/// commanded angles at the URDF joints' velocity limits, and nothing pushes it off them
/// (it is kinematic, as the paper's head was frozen between resets).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct HeadConfig {
    /// Initial and default pan (rad).
    pub pan: f64,
    /// Initial and default tilt (rad, positive looks down).
    pub tilt: f64,
}

impl Default for HeadConfig {
    fn default() -> Self {
        Self {
            pan: 0.0,
            tilt: 1.0,
        }
    }
}

/// A pose as position + roll/pitch/yaw, for configuration files.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PoseConfig {
    /// Position in the base frame (m).
    pub position: [f64; 3],
    /// Fixed-axis roll, pitch, yaw (rad).
    pub rpy: [f64; 3],
}

impl PoseConfig {
    /// As an isometry.
    pub fn isometry(&self) -> Isometry3<f64> {
        let [x, y, z] = self.position;
        let [r, p, w] = self.rpy;
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_euler_angles(r, p, w),
        )
    }
}

/// Everything that defines the robot.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RobotConfig {
    /// URDF file; `None` uses the embedded `assets/pr2_like.urdf`.
    pub urdf_path: Option<String>,
    /// Fixed value of the PR2's prismatic torso lift (0..0.33 m).
    pub torso_lift_m: f64,
    /// Arm controller gains.
    pub controller: ControllerConfig,
    /// Safety governor limits.
    pub governor: GovernorConfig,
    /// Gripper settings.
    pub gripper: GripperConfig,
    /// Head settings.
    pub head: HeadConfig,
    /// Start (and rest) pose of the right gripper's tool frame, base frame.
    pub home_right: PoseConfig,
    /// Start (and rest) pose of the left gripper's tool frame, base frame.
    pub home_left: PoseConfig,
    /// Whether the left arm is simulated. When false it is parked: its links are fixed
    /// colliders at the start pose (still drawn, still in the way), and the physics costs
    /// about half as much per step. Tasks that do not use the left arm park it.
    pub left_arm_active: bool,
    /// Joint samples used to map the reachable workspace.
    pub workspace_samples: usize,
    /// Cell size of the workspace map (m).
    pub workspace_cell_m: f64,
}

/// Rotation of a gripper pointing straight down, fingers closing along the base y axis.
pub const POINTING_DOWN_RPY: [f64; 3] = [0.0, std::f64::consts::FRAC_PI_2, 0.0];

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            urdf_path: None,
            torso_lift_m: 0.15,
            controller: ControllerConfig::default(),
            governor: GovernorConfig::default(),
            gripper: GripperConfig::default(),
            head: HeadConfig::default(),
            home_right: PoseConfig {
                position: [0.55, -0.25, 0.95],
                rpy: POINTING_DOWN_RPY,
            },
            home_left: PoseConfig {
                position: [0.45, 0.35, 1.0],
                rpy: POINTING_DOWN_RPY,
            },
            left_arm_active: true,
            workspace_samples: 200_000,
            workspace_cell_m: 0.04,
        }
    }
}

/// The three gripper points of the observation, base frame: the tool point, a point
/// `point_offset_m` back toward the palm along the gripper's x axis, and a point
/// `point_offset_m` along its y axis (the closing direction).
pub type GripperPoints = [Vector3<f64>; 3];

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct JointRig {
    /// Rigid body of the joint's child link (its frame is the joint frame).
    child: RigidBodyHandle,
    /// Rigid body of the parent link.
    parent: RigidBodyHandle,
    /// Axis in the child frame.
    axis: Vector3<f64>,
    kind: JointKind,
    /// Joint frame in the parent link's frame.
    parent_from_joint: Isometry3<f64>,
    /// An impulse joint (the fingers) rather than a multibody joint.
    impulse: bool,
}

/// How a joint enters rapier.
#[derive(Clone, Copy, PartialEq, Eq)]
enum JointModel {
    /// Reduced coordinates: part of the arm's multibody.
    Multibody,
    /// A constraint between two bodies: used for the fingers, which keeps the arm's
    /// multibody at 7 degrees of freedom (its mass matrix is most of a step's cost).
    Impulse,
}

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct ArmRig {
    arm: Arm,
    /// Built as fixed colliders at its start pose (see `RobotConfig::left_arm_active`).
    parked: bool,
    kin: ArmKinematics,
    governor: Governor,
    joints: Vec<JointRig>,
    fingers: Vec<JointRig>,
    palm_from_tool: Isometry3<f64>,
    reference: Reference,
    gripper_closed: bool,
    state: ArmState,
    finger_q: [f64; 2],
    finger_qd: [f64; 2],
    /// Where the finger servo pulls each finger now: it moves toward the open or closed
    /// command at `GripperConfig::max_speed_m_s`.
    finger_setpoint: [f64; 2],
    rest: ArmVector,
    torques: ArmVector,
    history: VecDeque<GripperPoints>,
}

/// One head joint: where it sits on its parent link and what it turns about.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct HeadJoint {
    parent_from_joint: Isometry3<f64>,
    axis: Vector3<f64>,
    limits: (f64, f64),
    /// Speed the joint moves to its command at (rad/s, the URDF's velocity limit).
    max_speed: f64,
}

/// The head: pan then tilt, two kinematic bodies on the torso. A multibody of its own
/// cost a mass matrix every step for a part nothing touches and the paper held still.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
struct HeadRig {
    /// The pan link's and the tilt link's bodies.
    bodies: [RigidBodyHandle; 2],
    world_from_torso: Isometry3<f64>,
    joints: [HeadJoint; 2],
    /// Where the head is (pan, tilt), rad.
    angles: [f64; 2],
    command: [f64; 2],
    tilt_from_camera: Isometry3<f64>,
}

impl HeadRig {
    /// World poses of the pan and the tilt link at `angles`.
    fn link_poses(&self, angles: [f64; 2]) -> [Isometry3<f64>; 2] {
        let [pan, tilt] = &self.joints;
        let world_from_pan = self.world_from_torso
            * pan.parent_from_joint
            * joint_motion(JointKind::Revolute, &pan.axis, angles[0]);
        let world_from_tilt = world_from_pan
            * tilt.parent_from_joint
            * joint_motion(JointKind::Revolute, &tilt.axis, angles[1]);
        [world_from_pan, world_from_tilt]
    }

    /// Moves the angles one physics step of `dt` seconds toward the command and, when
    /// they moved, hands the bodies their next kinematic poses.
    fn advance(&mut self, bodies: &mut RigidBodySet, dt: f64) {
        let mut moved = false;
        for (k, j) in self.joints.iter().enumerate() {
            let step =
                (self.command[k] - self.angles[k]).clamp(-j.max_speed * dt, j.max_speed * dt);
            if step != 0.0 {
                self.angles[k] += step;
                moved = true;
            }
        }
        if moved {
            let poses = self.link_poses(self.angles);
            for (h, pose) in self.bodies.iter().zip(poses.iter()) {
                if let Some(b) = bodies.get_mut(*h) {
                    b.set_next_kinematic_position(to_rapier(pose));
                }
            }
        }
    }
}

/// The robot: its rapier bodies, controllers and targets.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Robot {
    config: RobotConfig,
    arms: Vec<ArmRig>,
    head: HeadRig,
    base_body: RigidBodyHandle,
    intrinsics: CameraIntrinsics,
    steps_per_tick: u32,
}

/// Rotation taking the x axis onto `axis` (rapier joints move along / about their x).
fn align_x(axis: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    })
}

fn shape_of(g: &Geometry) -> (SharedShape, Isometry3<f64>) {
    match g {
        Geometry::Box { size } => (
            SharedShape::cuboid(
                size.x as f32 / 2.0,
                size.y as f32 / 2.0,
                size.z as f32 / 2.0,
            ),
            Isometry3::identity(),
        ),
        // parry cylinders run along y; URDF cylinders along z.
        Geometry::Cylinder { radius, length } => (
            SharedShape::cylinder(*length as f32 / 2.0, *radius as f32),
            Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2),
        ),
        Geometry::Sphere { radius } => (SharedShape::ball(*radius as f32), Isometry3::identity()),
    }
}

fn robot_collider(shape: SharedShape, pose: Pose, friction: f32, colour: [f32; 4]) -> Collider {
    ColliderBuilder::new(shape)
        .position(pose)
        .user_data(crate::convert::colour_user_data(colour))
        .density(0.0)
        .friction(friction)
        .collision_groups(InteractionGroups::new(
            ROBOT_GROUP,
            Group::ALL ^ ROBOT_GROUP,
            InteractionTestMode::And,
        ))
        .build()
}

fn add_link_colliders(
    colliders: &mut ColliderSet,
    bodies: &mut RigidBodySet,
    body: RigidBodyHandle,
    link: &Link,
    body_from_link: &Isometry3<f64>,
    friction: f32,
) {
    let colour = link.visuals.first().map_or([0.7, 0.7, 0.7, 1.0], |v| v.1);
    for c in &link.collisions {
        let (shape, shape_fix) = shape_of(&c.geometry);
        let pose = to_rapier(&(body_from_link * c.link_from_shape * shape_fix));
        colliders.insert_with_parent(robot_collider(shape, pose, friction, colour), body, bodies);
    }
}

fn link_body(link: &Link, world_from_link: &Isometry3<f64>) -> RigidBody {
    let mut b = RigidBodyBuilder::dynamic()
        .pose(to_rapier(world_from_link))
        .gravity_scale(0.0)
        .can_sleep(false);
    if let Some(i) = &link.inertial {
        let pi = &i.principal_inertia;
        b = b.additional_mass_properties(MassProperties::new(
            vec3(&i.center_of_mass),
            i.mass as f32,
            Vec3::new(pi.x as f32, pi.y as f32, pi.z as f32),
        ));
    } else {
        b = b.additional_mass(1e-3);
    }
    b.build()
}

struct ChainBuilder<'a> {
    desc: &'a RobotDescription,
    physics: &'a mut PhysicsWorld,
}

impl ChainBuilder<'_> {
    /// Adds the movable joint `name` (with its child link) under `parent`. Fixed children
    /// of the child link are merged into its body.
    fn add_joint(
        &mut self,
        name: &str,
        parent: RigidBodyHandle,
        world_from_parent: &Isometry3<f64>,
        q: f64,
        friction: f32,
        model: JointModel,
    ) -> Result<(JointRig, Isometry3<f64>), SimError> {
        let j = self.desc.joint(name).ok_or_else(|| SimError::Urdf {
            file: self.desc.name.clone(),
            msg: format!("no joint {name}"),
        })?;
        let link = self.desc.link(&j.child).ok_or_else(|| SimError::Urdf {
            file: self.desc.name.clone(),
            msg: format!("no link {}", j.child),
        })?;
        let world_from_child =
            world_from_parent * j.parent_from_joint * joint_motion(j.kind, &j.axis, q);
        let child = self
            .physics
            .bodies
            .insert(link_body(link, &world_from_child));
        add_link_colliders(
            &mut self.physics.colliders,
            &mut self.physics.bodies,
            child,
            link,
            &Isometry3::identity(),
            friction,
        );
        let align = align_x(&j.axis);
        let frame1 = j.parent_from_joint * Isometry3::from_parts(Translation3::identity(), align);
        let frame2 = Isometry3::from_parts(Translation3::identity(), align);
        let (mask, axis) = match j.kind {
            JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
            JointKind::Revolute | JointKind::Continuous => {
                (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX)
            }
            JointKind::Fixed => {
                return Err(SimError::Urdf {
                    file: self.desc.name.clone(),
                    msg: format!("joint {name} is fixed, expected movable"),
                });
            }
        };
        let mut data = GenericJointBuilder::new(mask)
            .local_frame1(to_rapier(&frame1))
            .local_frame2(to_rapier(&frame2))
            .contacts_enabled(false);
        if let Some((lo, hi)) = j.limits {
            data = data.limits(axis, [lo as f32, hi as f32]);
        }
        match model {
            JointModel::Multibody => {
                self.physics
                    .multibody_joints
                    .insert(parent, child, data.build(), true)
                    .ok_or_else(|| {
                        SimError::Build(format!("rapier refused multibody joint {name}"))
                    })?;
            }
            JointModel::Impulse => {
                self.physics
                    .impulse_joints
                    .insert(parent, child, data.build(), true);
            }
        }
        Ok((
            JointRig {
                child,
                parent,
                axis: j.axis,
                kind: j.kind,
                parent_from_joint: j.parent_from_joint,
                impulse: model == JointModel::Impulse,
            },
            world_from_child,
        ))
    }
}

/// Reads the coordinate and velocity of a one-DoF joint.
fn joint_coord(physics: &PhysicsWorld, rig: &JointRig) -> (f64, f64) {
    if rig.impulse {
        return impulse_joint_coord(physics, rig);
    }
    let Some(link_id) = physics.multibody_joints.rigid_body_link(rig.child) else {
        return (0.0, 0.0);
    };
    let Some(mb) = physics.multibody_joints.get_multibody(link_id.multibody) else {
        return (0.0, 0.0);
    };
    let Some(link) = mb.link(link_id.id) else {
        return (0.0, 0.0);
    };
    let coord_index = if rig.kind == JointKind::Prismatic {
        0
    } else {
        3
    };
    let q = link.joint().coords()[coord_index];
    let qd = mb.joint_velocity(link).get(0).copied().unwrap_or(0.0);
    (f64::from(q), f64::from(qd))
}

/// Coordinate and velocity of a one-DoF impulse joint, from the two bodies' motion.
fn impulse_joint_coord(physics: &PhysicsWorld, rig: &JointRig) -> (f64, f64) {
    let (Some(parent), Some(child)) = (
        physics.bodies.get(rig.parent),
        physics.bodies.get(rig.child),
    ) else {
        return (0.0, 0.0);
    };
    let world_from_joint = from_rapier(parent.position()) * rig.parent_from_joint;
    let joint_from_child = world_from_joint.inverse() * from_rapier(child.position());
    let axis_world = world_from_joint.rotation * rig.axis;
    let origin = child.position().translation;
    let v_rel = child.velocity_at_point(origin) - parent.velocity_at_point(origin);
    let v_rel = Vector3::new(f64::from(v_rel.x), f64::from(v_rel.y), f64::from(v_rel.z));
    if rig.kind == JointKind::Prismatic {
        (
            joint_from_child.translation.vector.dot(&rig.axis),
            v_rel.dot(&axis_world),
        )
    } else {
        let w = child.angvel() - parent.angvel();
        let w = Vector3::new(f64::from(w.x), f64::from(w.y), f64::from(w.z));
        (
            joint_from_child.rotation.scaled_axis().dot(&rig.axis),
            w.dot(&axis_world),
        )
    }
}

/// Applies a generalized force to a one-DoF joint as an equal and opposite pair on the
/// child and parent bodies (a torque pair for revolute joints, a force pair acting at
/// one point for prismatic joints), so no other joint feels it.
fn apply_joint_effort(bodies: &mut RigidBodySet, rig: &JointRig, effort: f64) {
    let Some(child) = bodies.get(rig.child) else {
        return;
    };
    let axis_world = child.position().rotation * vec3(&rig.axis);
    let point = child.center_of_mass();
    let e = effort as f32;
    let prismatic = rig.kind == JointKind::Prismatic;
    for (handle, sign) in [(rig.child, 1.0f32), (rig.parent, -1.0)] {
        if let Some(b) = bodies.get_mut(handle) {
            if !b.is_dynamic() {
                continue;
            }
            if prismatic {
                b.add_force_at_point(axis_world * (sign * e), point, false);
            } else {
                b.add_torque(axis_world * (sign * e), false);
            }
        }
    }
}

fn set_multibody_coords(
    physics: &mut PhysicsWorld,
    rigs: &[&JointRig],
    values: &[f64],
    damping: &[f64],
    armature: &[f64],
) {
    // Per multibody: (link id, coordinate, damping, armature) of each joint to set.
    type LinkSettings = (usize, f64, f64, f64);
    let mut per_mb: Vec<(MultibodyIndex, Vec<LinkSettings>)> = Vec::new();
    for (k, rig) in rigs.iter().enumerate() {
        if let Some(id) = physics.multibody_joints.rigid_body_link(rig.child).copied() {
            let entry = match per_mb.iter_mut().position(|(m, _)| *m == id.multibody) {
                Some(i) => &mut per_mb[i].1,
                None => {
                    per_mb.push((id.multibody, Vec::new()));
                    let last = per_mb.len() - 1;
                    &mut per_mb[last].1
                }
            };
            entry.push((id.id, values[k], damping[k], armature[k]));
        }
    }
    for (index, links) in per_mb {
        let Some(mb) = physics.multibody_joints.get_multibody_mut(index) else {
            continue;
        };
        let mut disp = vec![0.0f32; mb.ndofs()];
        for (link_id, q, d, a) in links {
            if let Some(link) = mb.link(link_id) {
                let dof = link.assembly_id();
                disp[dof] = q as f32;
                mb.damping_mut()[dof] = d as f32;
                mb.armature_mut()[dof] = a as f32;
            }
        }
        mb.apply_displacements(&disp);
        mb.forward_kinematics(&physics.bodies, true);
        mb.update_rigid_bodies(&mut physics.bodies, true);
    }
}

/// A few deterministic starting points for the inverse kinematics of `arm`: shoulder
/// rolls and elbows that cover the arm's ways of reaching the table.
fn ik_seeds(arm: Arm) -> impl Iterator<Item = ArmVector> {
    let s = if arm == Arm::Right { 1.0 } else { -1.0 };
    [
        (-0.5, -1.6),
        (0.0, -1.2),
        (-1.5, -1.8),
        (0.5, -0.8),
        (-2.5, -1.6),
        (-3.0, -1.4),
    ]
    .into_iter()
    .map(move |(roll, elbow)| {
        ArmVector::from_column_slice(&[-0.3 * s, 0.3, roll * s, elbow, 0.0, -1.2, 0.0])
    })
}

/// The inverse kinematics of `base_from_tool` from each of `seeds`: among the solutions
/// that reach the pose, the one `prefer` scores highest; the smallest error when none
/// does. Returns `(q, position error, rotation error)`.
fn best_inverse(
    kin: &ArmKinematics,
    base_from_tool: &Isometry3<f64>,
    seeds: impl Iterator<Item = ArmVector>,
    prefer: impl Fn(&ArmVector) -> f64,
) -> (ArmVector, f64, f64) {
    let mut best = (ArmVector::zeros(), f64::INFINITY, f64::INFINITY);
    let mut best_score = f64::NEG_INFINITY;
    for seed in seeds {
        let sol = kin.inverse(base_from_tool, &seed, 500);
        let score = prefer(&sol.0);
        let converged = sol.1 < 1e-4 && sol.2 < 1e-4;
        let best_converged = best.1 < 1e-4 && best.2 < 1e-4;
        let better = if converged && best_converged {
            score > best_score
        } else {
            sol.1 + 0.1 * sol.2 < best.1 + 0.1 * best.2
        };
        if better {
            best = sol;
            best_score = score;
        }
    }
    best
}

/// Adds an arm as fixed colliders at joint positions `q` (fingers at `finger_q`).
fn add_parked_arm(
    physics: &mut PhysicsWorld,
    desc: &RobotDescription,
    prefix: &str,
    base_from_torso: &Isometry3<f64>,
    q: &ArmVector,
    finger_q: f64,
) -> Result<(), SimError> {
    let body = physics.bodies.insert(RigidBodyBuilder::fixed().build());
    let missing = |name: &str| SimError::Urdf {
        file: desc.name.clone(),
        msg: format!("no joint {name}"),
    };
    let mut world_from_parent = *base_from_torso;
    let add = |physics: &mut PhysicsWorld, name: &str, value: f64, from: &Isometry3<f64>| {
        let j = desc.joint(name).ok_or_else(|| missing(name))?;
        let pose = from * j.parent_from_joint * joint_motion(j.kind, &j.axis, value);
        if let Some(link) = desc.link(&j.child) {
            add_link_colliders(
                &mut physics.colliders,
                &mut physics.bodies,
                body,
                link,
                &pose,
                0.8,
            );
        }
        Ok::<_, SimError>(pose)
    };
    for (i, name) in ARM_JOINTS.iter().enumerate() {
        world_from_parent = add(
            physics,
            &format!("{prefix}{name}"),
            q[i],
            &world_from_parent,
        )?;
    }
    for side in ["l", "r"] {
        add(
            physics,
            &format!("{prefix}gripper_{side}_finger_joint"),
            finger_q,
            &world_from_parent,
        )?;
    }
    Ok(())
}

impl Robot {
    /// Builds the robot into `physics` with its base at the world origin.
    pub fn new(
        physics: &mut PhysicsWorld,
        config: RobotConfig,
        steps_per_tick: u32,
    ) -> Result<Self, SimError> {
        if !(0.0..=0.33).contains(&config.torso_lift_m) {
            return Err(SimError::Config(format!(
                "torso_lift_m = {} is outside the PR2's 0..0.33 m",
                config.torso_lift_m
            )));
        }
        let text = match &config.urdf_path {
            None => PR2_LIKE_URDF.to_owned(),
            Some(p) => std::fs::read_to_string(p).map_err(|source| SimError::Io {
                path: p.clone(),
                source,
            })?,
        };
        let source = config
            .urdf_path
            .clone()
            .unwrap_or_else(|| "assets/pr2_like.urdf (embedded)".into());
        let desc = RobotDescription::parse(&text, &source)?;
        let frozen = [("torso_lift_joint", config.torso_lift_m)];

        // Fixed base: base_link and the torso, one fixed body at the world origin.
        let base_body = physics.bodies.insert(RigidBodyBuilder::fixed().build());
        let torso_joint = desc
            .joint("torso_lift_joint")
            .ok_or_else(|| SimError::Urdf {
                file: source.clone(),
                msg: "no torso_lift_joint".into(),
            })?;
        let base_from_torso = torso_joint.parent_from_joint
            * joint_motion(torso_joint.kind, &torso_joint.axis, config.torso_lift_m);
        for (link_name, base_from_link) in [
            ("base_link", Isometry3::identity()),
            ("torso_lift_link", base_from_torso),
        ] {
            if let Some(link) = desc.link(link_name) {
                add_link_colliders(
                    &mut physics.colliders,
                    &mut physics.bodies,
                    base_body,
                    link,
                    &base_from_link,
                    0.5,
                );
            }
        }

        let mut arms = Vec::new();
        for arm in Arm::BOTH {
            let kin = ArmKinematics::new(&desc, arm, &frozen)?;
            let home = match arm {
                Arm::Right => config.home_right.isometry(),
                Arm::Left => config.home_left.isometry(),
            };
            // Among the solutions that reach the pose, the one with the highest elbow wins:
            // it keeps the forearm off the table, and it is the rest posture the
            // controller's null space holds.
            let best = best_inverse(&kin, &home, ik_seeds(arm), |q| kin.joint_origins(q)[3].z);
            let (q0, pos_err, rot_err) = best;
            if pos_err > 1e-3 || rot_err > 1e-3 {
                return Err(SimError::Config(format!(
                    "{arm:?} home pose {:?} is not reachable (IK error {pos_err:.3} m, {rot_err:.3} rad)",
                    home.translation.vector.as_slice()
                )));
            }
            let workspace =
                Workspace::cached(&kin, config.workspace_samples, config.workspace_cell_m);
            let governor = Governor::new(arm, config.governor.clone(), workspace);

            let p = arm.prefix();
            let mount = physics.bodies.insert(
                RigidBodyBuilder::fixed()
                    .pose(to_rapier(&base_from_torso))
                    .build(),
            );
            let parked = arm == Arm::Left && !config.left_arm_active;
            let open = 0.045;
            let (joints, fingers) = if parked {
                add_parked_arm(physics, &desc, p, &base_from_torso, &q0, open)?;
                (Vec::new(), Vec::new())
            } else {
                let mut b = ChainBuilder {
                    desc: &desc,
                    physics: &mut *physics,
                };
                let mut parent = mount;
                let mut world_from_parent = base_from_torso;
                let mut joints = Vec::new();
                for (i, name) in ARM_JOINTS.iter().enumerate() {
                    let (rig, pose) = b.add_joint(
                        &format!("{p}{name}"),
                        parent,
                        &world_from_parent,
                        q0[i],
                        0.8,
                        JointModel::Multibody,
                    )?;
                    parent = rig.child;
                    world_from_parent = pose;
                    joints.push(rig);
                }
                let mut fingers = Vec::new();
                for side in ["l", "r"] {
                    let (rig, _) = b.add_joint(
                        &format!("{p}gripper_{side}_finger_joint"),
                        parent,
                        &world_from_parent,
                        open,
                        config.gripper.pad_friction as f32,
                        JointModel::Impulse,
                    )?;
                    fingers.push(rig);
                }
                let all: Vec<&JointRig> = joints.iter().chain(fingers.iter()).collect();
                let mut values: Vec<f64> = q0.iter().copied().collect();
                values.extend([open, open]);
                let mut damping = config.controller.joint_damping.to_vec();
                damping.extend([0.0, 0.0]);
                let mut armature = config.controller.armature.to_vec();
                armature.extend([0.0, 0.0]);
                set_multibody_coords(physics, &all, &values, &damping, &armature);
                (joints, fingers)
            };
            let tool_joint = desc
                .joint(&format!("{p}gripper_tool_joint"))
                .ok_or_else(|| SimError::Urdf {
                    file: source.clone(),
                    msg: format!("no {p}gripper_tool_joint"),
                })?;
            let palm_from_tool = tool_joint.parent_from_joint;

            let state = ArmState::new(&kin, q0, ArmVector::zeros());
            let points = gripper_points(&state.tool, config.gripper.point_offset_m);
            arms.push(ArmRig {
                arm,
                parked,
                kin,
                governor,
                joints,
                fingers,
                palm_from_tool,
                reference: Reference::at(home, steps_per_tick),
                gripper_closed: false,
                state,
                finger_q: [open; 2],
                finger_qd: [0.0; 2],
                finger_setpoint: [open; 2],
                rest: q0,
                torques: ArmVector::zeros(),
                history: std::iter::repeat_n(points, POINT_HISTORY).collect(),
            });
        }

        // Head: pan and tilt, two kinematic bodies (see `HeadRig`).
        let head_joint = |name: &str| {
            let j = desc.joint(name).ok_or_else(|| SimError::Urdf {
                file: source.clone(),
                msg: format!("no {name}"),
            })?;
            let link = desc.link(&j.child).ok_or_else(|| SimError::Urdf {
                file: source.clone(),
                msg: format!("no link {}", j.child),
            })?;
            if !matches!(j.kind, JointKind::Revolute | JointKind::Continuous) {
                return Err(SimError::Urdf {
                    file: source.clone(),
                    msg: format!("joint {name} is {:?}, expected revolute", j.kind),
                });
            }
            let limits = j
                .limits
                .unwrap_or((-std::f64::consts::PI, std::f64::consts::PI));
            let max_speed = if j.velocity > 0.0 { j.velocity } else { 1.0 };
            Ok::<_, SimError>((
                HeadJoint {
                    parent_from_joint: j.parent_from_joint,
                    axis: j.axis,
                    limits,
                    max_speed,
                },
                link,
            ))
        };
        let (pan, pan_link) = head_joint("head_pan_joint")?;
        let (tilt, tilt_link) = head_joint("head_tilt_joint")?;
        let command = [
            config.head.pan.clamp(pan.limits.0, pan.limits.1),
            config.head.tilt.clamp(tilt.limits.0, tilt.limits.1),
        ];
        let mut tilt_from_camera = Isometry3::identity();
        for name in ["head_camera_joint", "head_camera_optical_joint"] {
            let j = desc.joint(name).ok_or_else(|| SimError::Urdf {
                file: source.clone(),
                msg: format!("no {name}"),
            })?;
            tilt_from_camera *= j.parent_from_joint;
        }
        let mut head = HeadRig {
            bodies: [RigidBodyHandle::invalid(); 2],
            world_from_torso: base_from_torso,
            joints: [pan, tilt],
            angles: command,
            command,
            tilt_from_camera,
        };
        let poses = head.link_poses(command);
        for (k, link) in [pan_link, tilt_link].into_iter().enumerate() {
            let body = physics.bodies.insert(
                RigidBodyBuilder::kinematic_position_based()
                    .pose(to_rapier(&poses[k]))
                    .build(),
            );
            add_link_colliders(
                &mut physics.colliders,
                &mut physics.bodies,
                body,
                link,
                &Isometry3::identity(),
                0.5,
            );
            head.bodies[k] = body;
        }

        Ok(Self {
            config,
            arms,
            head,
            base_body,
            intrinsics: CameraIntrinsics::carmine_1_09(),
            steps_per_tick,
        })
    }

    fn rig(&self, arm: Arm) -> &ArmRig {
        // Invariant: `arms` holds Right then Left (built from Arm::BOTH in `new`).
        &self.arms[usize::from(arm == Arm::Left)]
    }

    fn rig_mut(&mut self, arm: Arm) -> &mut ArmRig {
        &mut self.arms[usize::from(arm == Arm::Left)]
    }

    /// The configuration the robot was built from.
    pub fn config(&self) -> &RobotConfig {
        &self.config
    }

    /// Sets the gripper target of `arm` (base frame) and its open/close command for the
    /// next 10 Hz tick. The governor checks and limits it first: a non-finite pose is an
    /// error and leaves the previous target in place; otherwise the interventions made
    /// are returned (and counted in [`Robot::governor_stats`]).
    pub fn set_target(
        &mut self,
        arm: Arm,
        base_from_target: &Isometry3<f64>,
        gripper_closed: bool,
    ) -> Result<Interventions, SimError> {
        let rig = self.rig_mut(arm);
        if rig.parked {
            return Err(SimError::InvalidTarget {
                arm,
                msg: "the arm is parked (RobotConfig::left_arm_active = false)".into(),
            });
        }
        let previous = *rig.reference.target();
        let (target, interventions) = rig.governor.govern(&previous, base_from_target)?;
        rig.reference.retarget(target);
        rig.gripper_closed = gripper_closed;
        Ok(interventions)
    }

    /// Puts `arm` at rest at joint positions `q` at once: every link and finger moved
    /// with them at zero velocity, the target `base_from_target`, the gripper-point
    /// history at the tool's new pose, the gripper commanded `gripper_closed`. An
    /// episode's start, in place of driving the hand there through the scene. Positions
    /// outside the joint limits or not finite are an error, and the arm is left as it was.
    pub(crate) fn place_arm(
        &mut self,
        physics: &mut PhysicsWorld,
        arm: Arm,
        q: &ArmVector,
        base_from_target: &Isometry3<f64>,
        gripper_closed: bool,
    ) -> Result<(), SimError> {
        let steps_per_tick = self.steps_per_tick;
        let offset = self.config.gripper.point_offset_m;
        let rig = self.rig_mut(arm);
        if rig.parked {
            return Err(SimError::InvalidTarget {
                arm,
                msg: "the arm is parked (RobotConfig::left_arm_active = false)".into(),
            });
        }
        let mut clamped = *q;
        rig.kin.clamp_to_limits(&mut clamped);
        if clamped != *q || q.iter().any(|v| !v.is_finite()) {
            return Err(SimError::InvalidTarget {
                arm,
                msg: format!(
                    "joint positions {:?} are not finite or outside the joint limits",
                    q.as_slice()
                ),
            });
        }
        if !crate::governor::finite_pose(base_from_target) {
            return Err(SimError::InvalidTarget {
                arm,
                msg: format!("the target {base_from_target:?} is not finite"),
            });
        }
        let q = *q;
        let palm = rig.joints.get(ARM_DOF - 1).map(|j| j.child);
        let palm_before = palm
            .and_then(|h| physics.bodies.get(h))
            .map(|b| from_rapier(b.position()));
        // The arm's multibody: displace each joint by its change, stop it, and write the
        // links' poses back to their bodies.
        let Some(link) = rig
            .joints
            .first()
            .and_then(|j| physics.multibody_joints.rigid_body_link(j.child).copied())
        else {
            return Err(SimError::InvalidTarget {
                arm,
                msg: "the arm has no multibody".into(),
            });
        };
        let links: Vec<Option<usize>> = rig
            .joints
            .iter()
            .map(|j| {
                physics
                    .multibody_joints
                    .rigid_body_link(j.child)
                    .map(|l| l.id)
            })
            .collect();
        let Some(mb) = physics.multibody_joints.get_multibody_mut(link.multibody) else {
            return Err(SimError::InvalidTarget {
                arm,
                msg: "the arm's multibody is missing".into(),
            });
        };
        let mut disp = vec![0.0f32; mb.ndofs()];
        for (i, id) in links.iter().enumerate() {
            if let Some(l) = id.and_then(|id| mb.link(id)) {
                disp[l.assembly_id()] = (q[i] - rig.state.q[i]) as f32;
            }
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(&physics.bodies, true);
        mb.update_rigid_bodies(&mut physics.bodies, true);
        for joint in &rig.joints {
            if let Some(b) = physics.bodies.get_mut(joint.child) {
                b.set_linvel(Vec3::ZERO, true);
                b.set_angvel(Vec3::ZERO, true);
            }
        }
        // The fingers hang on the palm by impulse joints: carry them along.
        let palm_after = palm
            .and_then(|h| physics.bodies.get(h))
            .map(|b| from_rapier(b.position()));
        if let (Some(before), Some(after)) = (palm_before, palm_after) {
            let moved = after * before.inverse();
            for finger in &rig.fingers {
                if let Some(b) = physics.bodies.get_mut(finger.child) {
                    let pose = moved * from_rapier(b.position());
                    b.set_position(to_rapier(&pose), true);
                    b.set_linvel(Vec3::ZERO, true);
                    b.set_angvel(Vec3::ZERO, true);
                }
            }
        }
        rig.state = ArmState::new(&rig.kin, q, ArmVector::zeros());
        rig.reference = Reference::at(*base_from_target, steps_per_tick);
        rig.gripper_closed = gripper_closed;
        rig.torques = ArmVector::zeros();
        let points = gripper_points(&rig.state.tool, offset);
        rig.history = std::iter::repeat_n(points, POINT_HISTORY).collect();
        Ok(())
    }

    /// The last accepted target of `arm` (base frame).
    pub fn target(&self, arm: Arm) -> Isometry3<f64> {
        *self.rig(arm).reference.target()
    }

    /// Whether `arm` is simulated (false for a parked left arm).
    pub fn arm_active(&self, arm: Arm) -> bool {
        !self.rig(arm).parked
    }

    /// Whether `arm`'s gripper is commanded closed.
    pub fn gripper_closed(&self, arm: Arm) -> bool {
        self.rig(arm).gripper_closed
    }

    /// Governor counts of `arm`.
    pub fn governor_stats(&self, arm: Arm) -> GovernorStats {
        self.rig(arm).governor.stats()
    }

    /// The reachable workspace of `arm`'s tool point.
    pub fn workspace(&self, arm: Arm) -> &Workspace {
        self.rig(arm).governor.workspace()
    }

    /// Kinematic model of `arm`.
    pub fn kinematics(&self, arm: Arm) -> &ArmKinematics {
        &self.rig(arm).kin
    }

    /// Measured joint positions of `arm` (rad), shoulder first.
    pub fn joint_positions(&self, arm: Arm) -> ArmVector {
        self.rig(arm).state.q
    }

    /// Measured joint velocities of `arm` (rad/s).
    pub fn joint_velocities(&self, arm: Arm) -> ArmVector {
        self.rig(arm).state.qd
    }

    /// Joint torques the controller applied at the last physics step (N m).
    pub fn joint_torques(&self, arm: Arm) -> ArmVector {
        self.rig(arm).torques
    }

    /// Measured `base_from_tool` of `arm`'s gripper.
    pub fn tool_pose(&self, arm: Arm) -> Isometry3<f64> {
        self.rig(arm).state.tool
    }

    /// Measured gap between the finger pads (m).
    pub fn gripper_gap(&self, arm: Arm) -> f64 {
        let r = self.rig(arm);
        r.finger_q[0] + r.finger_q[1]
    }

    /// The three gripper points `p_t` of `arm` now (base frame).
    pub fn gripper_points(&self, arm: Arm) -> GripperPoints {
        gripper_points(
            &self.rig(arm).state.tool,
            self.config.gripper.point_offset_m,
        )
    }

    /// `p_t` and the four before it at the 10 Hz rate, newest first: 5 x 3 points = 45
    /// numbers, as the policy observes them.
    pub fn gripper_point_history(&self, arm: Arm) -> [f64; 45] {
        let mut out = [0.0; 45];
        for (k, pts) in self.rig(arm).history.iter().enumerate().take(POINT_HISTORY) {
            for (m, p) in pts.iter().enumerate() {
                out[k * 9 + m * 3..k * 9 + m * 3 + 3].copy_from_slice(p.as_slice());
            }
        }
        out
    }

    /// Commands the head pan and tilt (rad); values outside the joint limits are clamped,
    /// non-finite values rejected.
    pub fn set_head(&mut self, pan: f64, tilt: f64) -> Result<(), SimError> {
        if !pan.is_finite() || !tilt.is_finite() {
            return Err(SimError::InvalidHeadCommand(format!(
                "pan {pan}, tilt {tilt} must be finite"
            )));
        }
        let [p, t] = &self.head.joints;
        self.head.command = [
            pan.clamp(p.limits.0, p.limits.1),
            tilt.clamp(t.limits.0, t.limits.1),
        ];
        Ok(())
    }

    /// Head (pan, tilt) in rad, where it is now (it moves toward the command).
    pub(crate) fn head_angles(&self) -> (f64, f64) {
        (self.head.angles[0], self.head.angles[1])
    }

    /// The head camera's optical-frame pose and intrinsics, from the head's angles (the
    /// poses its bodies are moved to).
    pub(crate) fn head_camera(&self) -> HeadCamera {
        let [_, world_from_tilt] = self.head.link_poses(self.head.angles);
        HeadCamera {
            world_from_camera: world_from_tilt * self.head.tilt_from_camera,
            intrinsics: self.intrinsics,
        }
    }

    /// `base_from_tool` of `arm` read from the simulated bodies (not from the model):
    /// used to check that the controller's kinematics match the physics.
    pub(crate) fn tool_pose_from_bodies(&self, physics: &PhysicsWorld, arm: Arm) -> Isometry3<f64> {
        // Invariant: the robot's bodies live in its world's physics, which only `World`
        // mutates and never removes a robot body from; the fallback is unreachable.
        let r = self.rig(arm);
        let Some(palm) = r.joints.get(ARM_DOF - 1).map(|j| j.child) else {
            return r.state.tool;
        };
        physics
            .bodies
            .get(palm)
            .map_or_else(Isometry3::identity, |b| from_rapier(b.position()))
            * r.palm_from_tool
    }

    /// Rigid bodies of the robot's moving links (arms, fingers, head).
    pub fn link_bodies(&self) -> Vec<RigidBodyHandle> {
        let mut v: Vec<_> = self
            .arms
            .iter()
            .flat_map(|a| a.joints.iter().chain(a.fingers.iter()).map(|j| j.child))
            .collect();
        v.extend(self.head.bodies);
        v
    }

    /// Colliders of `arm`'s finger pads.
    pub fn finger_colliders(&self, physics: &PhysicsWorld, arm: Arm) -> Vec<ColliderHandle> {
        self.rig(arm)
            .fingers
            .iter()
            .filter_map(|f| physics.bodies.get(f.child))
            .flat_map(|b| b.colliders().iter().copied())
            .collect()
    }

    /// The fixed body carrying the base and torso colliders.
    pub fn base_body(&self) -> RigidBodyHandle {
        self.base_body
    }

    /// Reads joint states from the physics (call after each physics step).
    pub(crate) fn sense(&mut self, physics: &PhysicsWorld) {
        for rig in self.arms.iter_mut().filter(|r| !r.parked) {
            let mut q = ArmVector::zeros();
            let mut qd = ArmVector::zeros();
            for (i, j) in rig.joints.iter().enumerate() {
                (q[i], qd[i]) = joint_coord(physics, j);
            }
            rig.state = ArmState::new(&rig.kin, q, qd);
            for (k, f) in rig.fingers.iter().enumerate() {
                (rig.finger_q[k], rig.finger_qd[k]) = joint_coord(physics, f);
            }
        }
    }

    /// Computes and applies all joint efforts for one physics step.
    pub(crate) fn actuate(&mut self, physics: &mut PhysicsWorld) {
        // The dynamic bodies of `link_bodies` (not the kinematic head), without collecting
        // them (this runs every step).
        let links = self
            .arms
            .iter()
            .flat_map(|a| a.joints.iter().chain(a.fingers.iter()))
            .map(|j| j.child);
        for h in links {
            if let Some(b) = physics.bodies.get_mut(h) {
                b.reset_forces(false);
                b.reset_torques(false);
            }
        }
        let tick_s = crate::CONTROL_PERIOD_S;
        let cfg = &self.config;
        for rig in self.arms.iter_mut().filter(|r| !r.parked) {
            let reference = rig.reference.pose();
            let twist = rig.reference.twist(tick_s);
            rig.torques = arm_torques(
                &cfg.controller,
                &rig.kin,
                &rig.state,
                &reference,
                &twist,
                &rig.rest,
            );
            for (j, &tau) in rig.joints.iter().zip(rig.torques.iter()) {
                apply_joint_effort(&mut physics.bodies, j, tau);
            }
            let g = &cfg.gripper;
            let target = if rig.gripper_closed { 0.0 } else { 0.045 };
            let (q, qd) = (rig.finger_q, rig.finger_qd);
            // The setpoint runs toward the command at a bounded speed; blocked by an
            // object, the squeeze still grows to the same force as before.
            let max_step = g.max_speed_m_s * tick_s / f64::from(self.steps_per_tick);
            for sp in &mut rig.finger_setpoint {
                *sp += (target - *sp).clamp(-max_step, max_step);
            }
            let setpoint = rig.finger_setpoint;
            for (k, f) in rig.fingers.iter().enumerate() {
                let squeeze = (g.stiffness * (setpoint[k] - q[k]) - g.damping * qd[k])
                    .clamp(-g.max_force_n, g.max_force_n);
                // Equal and opposite on the two fingers: it moves neither the gap nor
                // the hand, only keeps the fingers centred.
                let o = 1 - k;
                let centring = -0.5
                    * (g.centring_stiffness * (q[k] - q[o]) + g.centring_damping * (qd[k] - qd[o]));
                apply_joint_effort(&mut physics.bodies, f, squeeze + centring);
            }
            rig.reference.advance();
        }
        let dt = tick_s / f64::from(self.steps_per_tick.max(1));
        self.head.advance(&mut physics.bodies, dt);
    }

    /// Records the gripper points of this 10 Hz tick into the history.
    pub(crate) fn record_tick(&mut self) {
        let offset = self.config.gripper.point_offset_m;
        for rig in &mut self.arms {
            let pts = gripper_points(&rig.state.tool, offset);
            rig.history.push_front(pts);
            rig.history.truncate(POINT_HISTORY);
        }
    }

    /// Physics steps per 10 Hz control tick.
    pub fn steps_per_tick(&self) -> u32 {
        self.steps_per_tick
    }
}

fn gripper_points(tool: &Isometry3<f64>, offset: f64) -> GripperPoints {
    let p = tool.translation.vector;
    [
        p,
        p - tool.rotation * Vector3::x() * offset,
        p + tool.rotation * Vector3::y() * offset,
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rapier_pose_round_trip_is_close() {
        let p = Isometry3::from_parts(
            Translation3::new(0.3, -0.2, 1.1),
            UnitQuaternion::from_euler_angles(0.3, -0.7, 2.0),
        );
        let back = from_rapier(&to_rapier(&p));
        assert!((back.translation.vector - p.translation.vector).norm() < 1e-6);
        assert!(back.rotation.angle_to(&p.rotation) < 1e-6);
    }

    #[test]
    fn align_x_maps_x_onto_axis() {
        for a in [
            Vector3::x(),
            -Vector3::x(),
            Vector3::y(),
            -Vector3::y(),
            Vector3::z(),
        ] {
            assert!((align_x(&a) * Vector3::x() - a).norm() < 1e-12);
        }
    }
}
