//! The simulated world: rapier's physics, the robot, a table in front of it and loose
//! objects. Time is a count of 1 kHz physics ticks; one [`World::step`] is one 100 ms
//! control tick.

use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rapier3d::prelude::*;

use crate::SimError;
use crate::convert::{colour_user_data, from_rapier, to_rapier, vec3, vector3};
use crate::kinematics::Arm;
use crate::robot::{Robot, RobotConfig};
pub use crate::scene::ObjectId;
use crate::scene::{ClothMesh, Marker, ShapeKind};

mod draw;

/// The table in front of the robot.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TableConfig {
    /// Height of the top surface above the floor (m).
    pub height_m: f64,
    /// Distance from the robot base origin to the table's near edge, along x (m).
    pub near_edge_x_m: f64,
    /// Depth along x (m).
    pub depth_m: f64,
    /// Width along y (m).
    pub width_m: f64,
    /// Friction coefficient of the top.
    pub friction: f64,
}

impl Default for TableConfig {
    fn default() -> Self {
        Self {
            height_m: 0.66,
            near_edge_x_m: 0.4,
            depth_m: 0.7,
            width_m: 1.4,
            friction: 0.7,
        }
    }
}

/// Everything that defines a world.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct WorldConfig {
    /// The robot.
    pub robot: RobotConfig,
    /// The table.
    pub table: TableConfig,
    /// Physics rate (Hz); the controller runs at this rate too.
    pub physics_hz: u32,
    /// Velocity-solver iterations per physics step.
    pub solver_iterations: usize,
    /// Natural frequency of contacts between moving bodies (Hz). rapier's 30 Hz default
    /// lets the light finger pads sink centimetres into a squeezed object.
    pub contact_frequency_hz: f64,
    /// Natural frequency of contacts with fixed bodies (Hz).
    pub static_contact_frequency_hz: f64,
    /// Distance at which rapier starts predictive contacts (m). Its 2 cm default, meant
    /// for metre-sized bodies at 60 Hz, makes centimetre-sized parts stick at slot edges
    /// they do not touch; at 1 kHz bodies move about a millimetre per step.
    pub prediction_distance_m: f64,
    /// rapier's length unit (m). Its broad phase fattens every bounding box by 4 % of it,
    /// so at its 1 m default every pair of bodies within 8 cm is a candidate pair: for a
    /// 100-particle cloth, nearly all 4950 pairs. The other lengths keep their physical
    /// values whatever this is.
    pub length_unit_m: f64,
    /// Seed of everything random in the world (object placement).
    pub seed: u64,
}

impl Default for WorldConfig {
    fn default() -> Self {
        Self {
            robot: RobotConfig::default(),
            table: TableConfig::default(),
            physics_hz: 1000,
            solver_iterations: 1,
            contact_frequency_hz: 150.0,
            static_contact_frequency_hz: 150.0,
            prediction_distance_m: 0.002,
            length_unit_m: 0.1,
            seed: 0,
        }
    }
}

/// Wall time spent per part of a physics step (benchmarks only; never feeds back).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct StepProfile {
    /// Seconds in the controller: reading joint states, computing and applying torques.
    pub controller_s: f64,
    /// Seconds in rapier's step.
    pub physics_s: f64,
    /// Physics steps measured.
    pub steps: u64,
}

/// A named body of the scene that is not part of the robot.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Object {
    /// Name, for reports and the renderer.
    pub name: String,
    /// Its rigid body.
    pub body: RigidBodyHandle,
    /// Its colliders.
    pub colliders: Vec<ColliderHandle>,
    /// RGBA colour.
    pub colour: [f32; 4],
}

/// One primitive of an object, in the object's frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectPart {
    /// The primitive.
    pub kind: ShapeKind,
    /// Its pose in the object's frame.
    pub pose: Isometry3<f64>,
    /// Its colour.
    pub colour: [f32; 4],
}

impl ObjectPart {
    /// A part at `pose`.
    pub fn new(kind: ShapeKind, pose: Isometry3<f64>, colour: [f32; 4]) -> Self {
        Self { kind, pose, colour }
    }

    /// A part at the object's origin.
    pub fn at_origin(kind: ShapeKind, colour: [f32; 4]) -> Self {
        Self::new(kind, Isometry3::identity(), colour)
    }

    fn volume(&self) -> f64 {
        let pi = std::f64::consts::PI;
        match self.kind {
            ShapeKind::Box { half_extents: h } => 8.0 * f64::from(h[0] * h[1] * h[2]),
            ShapeKind::Sphere { radius } => 4.0 / 3.0 * pi * f64::from(radius).powi(3),
            ShapeKind::Cylinder {
                half_height,
                radius,
            } => 2.0 * pi * f64::from(radius).powi(2) * f64::from(half_height),
            ShapeKind::Capsule {
                half_height,
                radius,
            } => {
                let r = f64::from(radius);
                2.0 * pi * r * r * f64::from(half_height) + 4.0 / 3.0 * pi * r.powi(3)
            }
        }
    }

    fn shape(&self) -> SharedShape {
        match self.kind {
            ShapeKind::Box { half_extents: h } => SharedShape::cuboid(h[0], h[1], h[2]),
            ShapeKind::Sphere { radius } => SharedShape::ball(radius),
            ShapeKind::Cylinder {
                half_height,
                radius,
            } => SharedShape::cylinder(half_height, radius),
            ShapeKind::Capsule {
                half_height,
                radius,
            } => SharedShape::capsule_y(half_height, radius),
        }
    }
}

/// How an object moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyKind {
    /// Moved by physics.
    Dynamic,
    /// Never moves.
    Fixed,
}

/// Stiffness of a clicked-in snap fit along its axis (N/m): 1 mm out takes 2 N.
const SNAP_STIFFNESS_N_M: f32 = 2000.0;
/// Its damping (N s/m), near critical for a 20 g part.
const SNAP_DAMPING_N_S_M: f32 = 10.0;

/// The simulated world.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct World {
    config: WorldConfig,
    physics: PhysicsWorld,
    robot: Robot,
    table: ObjectId,
    objects: Vec<Object>,
    markers: Vec<Marker>,
    cloths: Vec<Cloth>,
    snap_fits: Vec<SnapFit>,
    tick: u64,
    rng: Pcg64Mcg,
}

/// A snap fit between two objects ([`World::add_snap_fit`]): once the child sits in its
/// seat it clicks in and is held there along the seat's z axis by up to
/// `holding_force_n`; pulled further out than `release_m`, it lets go.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SnapFitSpec {
    /// The child's pose in the parent's frame when seated (z: the insertion axis, out).
    pub parent_from_seat: Isometry3<f64>,
    /// It clicks in within this distance of the seat along z (m)...
    pub capture_depth_m: f64,
    /// ...and this far from it across z (m).
    pub capture_lateral_m: f64,
    /// Force holding a clicked-in child in its seat along z (N).
    pub holding_force_n: f64,
    /// Pulled this far out of the seat (m), the fit lets go.
    pub release_m: f64,
}

#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
struct SnapFit {
    parent: ObjectId,
    child: ObjectId,
    spec: SnapFitSpec,
    joint: Option<ImpulseJointHandle>,
}

/// A friction-held slider between two objects ([`World::add_slider`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SliderSpec {
    /// Sliding direction in the parent's frame.
    pub axis: Vector3<f64>,
    /// The joint's point in the parent's frame.
    pub parent_anchor: Vector3<f64>,
    /// The joint's point in the child's frame.
    pub child_anchor: Vector3<f64>,
    /// Allowed travel along the axis (m), `[min, max]`.
    pub travel_m: [f64; 2],
    /// Friction force that holds the child in place (N).
    pub holding_force_n: f64,
}

/// Which cloth of a world: handed out by [`World::add_cloth`] only.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct ClothId(usize);

/// A cloth: a grid of small linked bodies.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Cloth {
    /// Particles per row.
    pub cols: usize,
    /// Rows.
    pub rows: usize,
    /// Particle bodies, row-major.
    pub bodies: Vec<RigidBodyHandle>,
    /// Particle colliders.
    pub colliders: Vec<ColliderHandle>,
    /// Colour.
    pub colour: [f32; 4],
}

/// The material of a cloth made by [`World::add_cloth`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClothSpec {
    /// Rest distance between neighbouring particles (m): the most a link stretches to.
    pub spacing_m: f64,
    /// Particle radius (m); under half the spacing, so a flat cloth has no
    /// self-contacts.
    pub radius_m: f64,
    /// Mass of one particle (kg).
    pub particle_mass_kg: f64,
    /// Friction coefficient of the particles.
    pub friction: f64,
    /// Linear damping of each particle (1/s), standing in for air drag.
    pub air_damping: f64,
    /// Colour.
    pub colour: [f32; 4],
}

fn box_shape(half_extents: &Vector3<f64>) -> ShapeKind {
    ShapeKind::Box {
        half_extents: [
            half_extents.x as f32,
            half_extents.y as f32,
            half_extents.z as f32,
        ],
    }
}

/// rapier's step settings for `config`: its rate, solver iterations, contact softness,
/// and rapier's defaults in metres rescaled to the length unit. The one place they are
/// set: the robot's world and the floor it is measured against ([`crate::floor`]) share
/// them.
pub fn integration_parameters(config: &WorldConfig) -> Result<IntegrationParameters, SimError> {
    if !(config.length_unit_m > 0.0 && config.length_unit_m.is_finite()) {
        return Err(SimError::Config(format!(
            "length_unit_m = {} must be positive",
            config.length_unit_m
        )));
    }
    let mut params = IntegrationParameters {
        dt: 1.0 / config.physics_hz as f32,
        num_solver_iterations: config.solver_iterations.max(1),
        ..IntegrationParameters::default()
    };
    params.contact_softness.natural_frequency = config.contact_frequency_hz as f32;
    params.static_contact_softness.natural_frequency = config.static_contact_frequency_hz as f32;
    let unit = config.length_unit_m as f32;
    params.length_unit = unit;
    params.normalized_prediction_distance = config.prediction_distance_m as f32 / unit;
    params.normalized_allowed_linear_error = 0.005 / unit;
    params.normalized_max_corrective_velocity = 3.0 / unit;
    params.normalized_max_linear_velocity = 400.0 / unit;
    params.normalized_contact_recycle_distance = 0.05 / unit;
    Ok(params)
}

/// Speed below which a body may fall asleep (m/s): rapier's default at its 1 m unit.
pub const SLEEP_SPEED_M_S: f64 = 0.05;

const SNAPSHOT_MAGIC: &[u8; 8] = b"VRILSNP1";

impl World {
    /// A world with the robot and its table.
    pub fn new(config: WorldConfig) -> Result<Self, SimError> {
        if config.physics_hz < 100 || !config.physics_hz.is_multiple_of(10) {
            return Err(SimError::Config(format!(
                "physics_hz = {} must be a multiple of 10 and at least 100",
                config.physics_hz
            )));
        }
        let mut physics = PhysicsWorld::new();
        physics.gravity = Vec3::new(0.0, 0.0, -9.81);
        physics.integration_parameters = integration_parameters(&config)?;
        let steps_per_tick = config.physics_hz / 10;
        let robot = Robot::new(&mut physics, config.robot.clone(), steps_per_tick)?;
        let mut world = Self {
            rng: Pcg64Mcg::seed_from_u64(config.seed),
            config,
            physics,
            robot,
            table: ObjectId(0),
            objects: Vec::new(),
            markers: Vec::new(),
            cloths: Vec::new(),
            snap_fits: Vec::new(),
            tick: 0,
        };
        let t = world.config.table.clone();
        let centre = Vector3::new(t.near_edge_x_m + t.depth_m / 2.0, 0.0, t.height_m / 2.0);
        world.table = world.add_fixed_box(
            "table",
            Vector3::new(t.depth_m / 2.0, t.width_m / 2.0, t.height_m / 2.0),
            &Isometry3::translation(centre.x, centre.y, centre.z),
            t.friction,
            [0.55, 0.38, 0.22, 1.0],
        );
        // The floor: a 10 m slab under z = 0 (a half-space's unbounded box would pair with
        // every moving collider in the broad phase and cost a contact test per step each).
        world.add_fixed_box(
            "floor",
            Vector3::new(5.0, 5.0, 0.05),
            &Isometry3::translation(0.0, 0.0, -0.05),
            0.7,
            [0.5, 0.5, 0.5, 1.0],
        );
        world.robot.sense(&world.physics);
        world.keep_sleep_speed();
        Ok(world)
    }

    /// The configuration this world was built from.
    pub fn config(&self) -> &WorldConfig {
        &self.config
    }

    /// The robot.
    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// Puts `arm` at rest at joint positions `q` at once, its target `base_from_target`
    /// and its gripper commanded `gripper_closed`: the start of an episode, without
    /// driving the hand there. Positions outside the joint limits are an error.
    pub fn place_arm(
        &mut self,
        arm: Arm,
        q: &crate::ArmVector,
        base_from_target: &Isometry3<f64>,
        gripper_closed: bool,
    ) -> Result<(), SimError> {
        self.robot
            .place_arm(&mut self.physics, arm, q, base_from_target, gripper_closed)
    }

    /// The robot, to set targets.
    pub fn robot_mut(&mut self) -> &mut Robot {
        &mut self.robot
    }

    /// rapier's state, read-only.
    pub fn physics(&self) -> &PhysicsWorld {
        &self.physics
    }

    /// Physics ticks since the start.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated seconds since the start (tick count / physics rate).
    pub fn time_s(&self) -> f64 {
        self.tick as f64 / f64::from(self.config.physics_hz)
    }

    /// The seeded generator of this world (object placement, noise).
    pub fn rng(&mut self) -> &mut Pcg64Mcg {
        &mut self.rng
    }

    /// The table's object id.
    pub fn table(&self) -> ObjectId {
        self.table
    }

    /// Height of the table top (m).
    pub fn table_height(&self) -> f64 {
        self.config.table.height_m
    }

    /// All objects (table and floor included).
    pub fn objects(&self) -> &[Object] {
        &self.objects
    }

    /// Placement markers for the renderer's overlays.
    pub fn markers(&self) -> &[Marker] {
        &self.markers
    }

    /// Replaces the placement markers.
    pub fn set_markers(&mut self, markers: Vec<Marker>) {
        self.markers = markers;
    }

    /// Cloths in the world.
    pub fn cloths(&self) -> &[Cloth] {
        &self.cloths
    }

    /// Adds a cloth: a `rows` x `cols` grid of balls (row-major `positions`, world frame)
    /// linked to their row and column neighbours by rope joints of length `spec.spacing_m`
    /// (the cloth cannot stretch, bends and folds freely). The balls collide with
    /// everything, each other included, so a cloth piles in layers; they do not rotate,
    /// so friction holds a pile. Returns the cloth's id.
    pub fn add_cloth(
        &mut self,
        rows: usize,
        cols: usize,
        positions: &[Vector3<f64>],
        spec: &ClothSpec,
    ) -> Result<ClothId, SimError> {
        if rows < 2 || cols < 2 || positions.len() != rows * cols {
            return Err(SimError::Config(format!(
                "cloth of {rows} x {cols} particles given {} positions",
                positions.len()
            )));
        }
        let radius = spec.radius_m as f32;
        let volume = 4.0 / 3.0 * std::f32::consts::PI * radius.powi(3);
        let mut bodies = Vec::with_capacity(positions.len());
        let mut colliders = Vec::with_capacity(positions.len());
        for p in positions {
            let body = self.physics.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .translation(vec3(p))
                    .lock_rotations()
                    .linear_damping(spec.air_damping as f32)
                    .build(),
            );
            let collider = ColliderBuilder::ball(radius)
                .density(spec.particle_mass_kg as f32 / volume)
                .friction(spec.friction as f32)
                .user_data(colour_user_data(spec.colour))
                .build();
            colliders.push(self.physics.colliders.insert_with_parent(
                collider,
                body,
                &mut self.physics.bodies,
            ));
            bodies.push(body);
        }
        for r in 0..rows {
            for c in 0..cols {
                let here = bodies[r * cols + c];
                let mut link = |other: RigidBodyHandle| {
                    let rope = RopeJointBuilder::new(spec.spacing_m as f32).contacts_enabled(false);
                    self.physics.impulse_joints.insert(here, other, rope, true);
                };
                if c + 1 < cols {
                    link(bodies[r * cols + c + 1]);
                }
                if r + 1 < rows {
                    link(bodies[(r + 1) * cols + c]);
                }
            }
        }
        self.keep_sleep_speed();
        self.cloths.push(Cloth {
            cols,
            rows,
            bodies,
            colliders,
            colour: spec.colour,
        });
        Ok(ClothId(self.cloths.len() - 1))
    }

    /// The cloth `id`, or an error naming it (an id from another world).
    fn cloth(&self, id: ClothId) -> Result<&Cloth, SimError> {
        self.cloths
            .get(id.0)
            .ok_or_else(|| SimError::Config(format!("no cloth {} in this world", id.0)))
    }

    /// Positions of cloth `id`'s particles (row-major, world frame).
    pub fn cloth_positions(&self, id: ClothId) -> Result<Vec<Vector3<f64>>, SimError> {
        let cloth = self.cloth(id)?;
        Ok(cloth
            .bodies
            .iter()
            .filter_map(|b| self.physics.bodies.get(*b))
            .map(|b| vector3(b.translation()))
            .collect())
    }

    /// Linear velocities of cloth `id`'s particles (row-major, world frame).
    pub fn cloth_velocities(&self, id: ClothId) -> Result<Vec<Vector3<f64>>, SimError> {
        let cloth = self.cloth(id)?;
        Ok(cloth
            .bodies
            .iter()
            .filter_map(|b| self.physics.bodies.get(*b))
            .map(|b| vector3(b.linvel()))
            .collect())
    }

    /// Moves every particle of cloth `id` by `offset` and stops it (placing a cloth
    /// that has come to rest, keeping its shape).
    pub fn shift_cloth(&mut self, id: ClothId, offset: Vector3<f64>) -> Result<(), SimError> {
        let cloth = self.cloth(id)?;
        let bodies = cloth.bodies.clone();
        let d = vec3(&offset);
        for handle in &bodies {
            if let Some(b) = self.physics.bodies.get_mut(*handle) {
                let t = b.translation() + d;
                b.set_translation(t, true);
                b.set_linvel(Vec3::ZERO, true);
            }
        }
        Ok(())
    }

    /// Sets the velocities of cloth `id`'s particles (row-major, one per particle).
    pub fn set_cloth_velocities(
        &mut self,
        id: ClothId,
        velocities: &[Vector3<f64>],
    ) -> Result<(), SimError> {
        let cloth = self.cloth(id)?;
        if velocities.len() != cloth.bodies.len() {
            return Err(SimError::Config(format!(
                "cloth {} has {} particles, given {} velocities",
                id.0,
                cloth.bodies.len(),
                velocities.len()
            )));
        }
        let bodies = cloth.bodies.clone();
        for (handle, v) in bodies.iter().zip(velocities) {
            if let Some(b) = self.physics.bodies.get_mut(*handle) {
                b.set_linvel(vec3(v), true);
            }
        }
        Ok(())
    }

    /// Indices of cloth `id`'s particles in contact with any of `others`.
    pub fn cloth_touching(
        &self,
        id: ClothId,
        others: &[ColliderHandle],
    ) -> Result<Vec<usize>, SimError> {
        let cloth = self.cloth(id)?;
        Ok(cloth
            .colliders
            .iter()
            .enumerate()
            .filter(|(_, c)| {
                self.physics.narrow_phase.contact_pairs_with(**c).any(|p| {
                    p.has_any_active_contact()
                        && (others.contains(&p.collider1) || others.contains(&p.collider2))
                })
            })
            .map(|(i, _)| i)
            .collect())
    }

    /// Joins `child` to `parent` by a slider along `spec.axis` (parent frame), held in
    /// place by friction: a motor at zero speed whose force is limited to
    /// `spec.holding_force_n`, so a pull stronger than that slides it out (a nail in its
    /// board). The two bodies do not collide with each other.
    pub fn add_slider(
        &mut self,
        parent: ObjectId,
        child: ObjectId,
        spec: &SliderSpec,
    ) -> Result<(), SimError> {
        let body_of = |id: ObjectId| {
            self.objects
                .get(id.0)
                .map(|o| o.body)
                .ok_or_else(|| SimError::Config(format!("no object {} in this world", id.0)))
        };
        let (a, b) = (body_of(parent)?, body_of(child)?);
        if !(spec.holding_force_n.is_finite() && spec.holding_force_n >= 0.0) {
            return Err(SimError::Config(format!(
                "slider holding force {} N",
                spec.holding_force_n
            )));
        }
        let axis = spec
            .axis
            .try_normalize(1e-9)
            .ok_or_else(|| SimError::Config("slider axis is the zero vector".into()))?;
        let joint = PrismaticJointBuilder::new(vec3(&axis))
            .local_anchor1(vec3(&spec.parent_anchor))
            .local_anchor2(vec3(&spec.child_anchor))
            .limits([spec.travel_m[0] as f32, spec.travel_m[1] as f32])
            .motor_velocity(0.0, 1.0)
            .motor_max_force(spec.holding_force_n as f32)
            .contacts_enabled(false)
            .build();
        self.physics.impulse_joints.insert(a, b, joint, true);
        Ok(())
    }

    /// Bodies fall asleep below [`SLEEP_SPEED_M_S`] whatever the length unit (rapier
    /// scales its sleep threshold by the unit).
    fn keep_sleep_speed(&mut self) {
        let threshold = (SLEEP_SPEED_M_S / self.config.length_unit_m) as f32;
        for (_, body) in self.physics.bodies.iter_mut() {
            body.activation_mut().normalized_linear_threshold = threshold;
        }
    }

    pub(crate) fn cloth_colliders(&self) -> std::collections::HashSet<ColliderHandle> {
        self.cloths
            .iter()
            .flat_map(|c| c.colliders.iter().copied())
            .collect()
    }

    pub(crate) fn cloth_meshes(&self) -> Vec<ClothMesh> {
        self.cloths
            .iter()
            .map(|c| ClothMesh {
                cols: c.cols,
                rows: c.rows,
                positions: c
                    .bodies
                    .iter()
                    .filter_map(|b| self.physics.bodies.get(*b))
                    .map(|b| {
                        let t = b.translation();
                        [t.x, t.y, t.z]
                    })
                    .collect(),
                colour: c.colour,
            })
            .collect()
    }

    /// One object.
    pub fn object(&self, id: ObjectId) -> Option<&Object> {
        self.objects.get(id.0)
    }

    /// Pose of an object's body in the world.
    pub fn object_pose(&self, id: ObjectId) -> Option<Isometry3<f64>> {
        let o = self.objects.get(id.0)?;
        self.physics
            .bodies
            .get(o.body)
            .map(|b| from_rapier(b.position()))
    }

    /// Linear velocity of an object (m/s).
    pub fn object_velocity(&self, id: ObjectId) -> Option<Vector3<f64>> {
        let o = self.objects.get(id.0)?;
        self.physics.bodies.get(o.body).map(|b| {
            let v = b.linvel();
            Vector3::new(f64::from(v.x), f64::from(v.y), f64::from(v.z))
        })
    }

    /// The head camera's optical-frame pose and intrinsics.
    pub fn head_camera(&self) -> crate::HeadCamera {
        self.robot.head_camera()
    }

    /// Head (pan, tilt) in rad, where it is now: it moves toward [`crate::Robot::set_head`]'s
    /// command at the joints' velocity limits.
    pub fn head_angles(&self) -> (f64, f64) {
        self.robot.head_angles()
    }

    /// `base_from_tool` of `arm` read from the simulated bodies (not from the model):
    /// to check that the controller's kinematics match the physics.
    pub fn tool_pose_from_bodies(&self, arm: Arm) -> Isometry3<f64> {
        self.robot.tool_pose_from_bodies(&self.physics, arm)
    }

    /// Sets an object's linear and angular velocity damping (1/s).
    pub fn set_object_damping(
        &mut self,
        id: ObjectId,
        linear: f64,
        angular: f64,
    ) -> Result<(), SimError> {
        let body = self
            .objects
            .get(id.0)
            .and_then(|o| self.physics.bodies.get_mut(o.body))
            .ok_or_else(|| SimError::Config(format!("no object {} in this world", id.0)))?;
        body.set_linear_damping(linear as f32);
        body.set_angular_damping(angular as f32);
        Ok(())
    }

    /// Angular velocity of an object's body (rad/s, world frame).
    pub fn object_angular_velocity(&self, id: ObjectId) -> Option<Vector3<f64>> {
        let o = self.objects.get(id.0)?;
        self.physics.bodies.get(o.body).map(|b| vector3(b.angvel()))
    }

    /// Adds an object made of `parts` (one collider each), of total `mass_kg` spread by
    /// volume. `friction` applies to every part.
    pub fn add_object(
        &mut self,
        name: &str,
        kind: BodyKind,
        pose: &Isometry3<f64>,
        parts: &[ObjectPart],
        mass_kg: f64,
        friction: f64,
    ) -> ObjectId {
        let builder = match kind {
            BodyKind::Dynamic => RigidBodyBuilder::dynamic(),
            BodyKind::Fixed => RigidBodyBuilder::fixed(),
        };
        let body = self
            .physics
            .bodies
            .insert(builder.pose(to_rapier(pose)).build());
        let volume: f64 = parts.iter().map(ObjectPart::volume).sum::<f64>().max(1e-12);
        let density = if kind == BodyKind::Dynamic {
            mass_kg / volume
        } else {
            0.0
        };
        let mut colliders = Vec::new();
        for part in parts {
            let c = ColliderBuilder::new(part.shape())
                .position(to_rapier(&part.pose))
                .density(density as f32)
                .friction(friction as f32)
                .user_data(colour_user_data(part.colour))
                .build();
            colliders.push(self.physics.colliders.insert_with_parent(
                c,
                body,
                &mut self.physics.bodies,
            ));
        }
        let colour = parts.first().map_or([0.7, 0.7, 0.7, 1.0], |p| p.colour);
        self.keep_sleep_speed();
        self.objects.push(Object {
            name: name.into(),
            body,
            colliders,
            colour,
        });
        ObjectId(self.objects.len() - 1)
    }

    /// Applies an impulse (N s) at an object's centre of mass.
    pub fn apply_impulse(&mut self, id: ObjectId, impulse: Vector3<f64>) {
        if let Some(o) = self.objects.get(id.0)
            && let Some(b) = self.physics.bodies.get_mut(o.body)
        {
            b.apply_impulse(vec3(&impulse), true);
        }
    }

    /// Applies an impulse (N s) at a world point of an object (a knock).
    pub fn apply_impulse_at(&mut self, id: ObjectId, impulse: Vector3<f64>, point: Vector3<f64>) {
        if let Some(o) = self.objects.get(id.0)
            && let Some(b) = self.physics.bodies.get_mut(o.body)
        {
            b.apply_impulse_at_point(vec3(&impulse), vec3(&point), true);
        }
    }

    /// Moves an object to `pose` at rest (tasks' initial states, tests that provoke).
    pub fn set_object_pose(&mut self, id: ObjectId, pose: &Isometry3<f64>) {
        if let Some(o) = self.objects.get(id.0)
            && let Some(b) = self.physics.bodies.get_mut(o.body)
        {
            b.set_position(to_rapier(pose), true);
            b.set_linvel(Vec3::ZERO, true);
            b.set_angvel(Vec3::ZERO, true);
        }
    }

    /// Adds a loose box of the given half extents and mass.
    pub fn add_box(
        &mut self,
        name: &str,
        half_extents: Vector3<f64>,
        pose: &Isometry3<f64>,
        mass_kg: f64,
        friction: f64,
        colour: [f32; 4],
    ) -> ObjectId {
        let part = ObjectPart::at_origin(box_shape(&half_extents), colour);
        self.add_object(name, BodyKind::Dynamic, pose, &[part], mass_kg, friction)
    }

    /// Adds a fixed box (a wall, the table).
    pub fn add_fixed_box(
        &mut self,
        name: &str,
        half_extents: Vector3<f64>,
        pose: &Isometry3<f64>,
        friction: f64,
        colour: [f32; 4],
    ) -> ObjectId {
        let part = ObjectPart::at_origin(box_shape(&half_extents), colour);
        self.add_object(name, BodyKind::Fixed, pose, &[part], 0.0, friction)
    }

    /// Scatters `count` small boxes (3..6 cm) on the table, seeded by the world's seed.
    pub fn scatter_boxes(&mut self, count: usize) -> Vec<ObjectId> {
        let t = self.config.table.clone();
        (0..count)
            .map(|i| {
                let s = self.rng.random_range(0.015..0.03);
                let x = self
                    .rng
                    .random_range(t.near_edge_x_m + 0.05..t.near_edge_x_m + t.depth_m - 0.05);
                let y = self
                    .rng
                    .random_range(-t.width_m / 2.0 + 0.05..t.width_m / 2.0 - 0.05);
                // Stacked in layers so they start apart and settle.
                let z = t.height_m + s + 0.07 * (i / 25) as f64 + 0.01;
                let colour = [self.rng.random(), self.rng.random(), self.rng.random(), 1.0];
                self.add_box(
                    &format!("box{i}"),
                    Vector3::repeat(s),
                    &Isometry3::translation(x, y, z),
                    0.05,
                    0.6,
                    colour,
                )
            })
            .collect()
    }

    /// One physics tick (1 ms at the default rate): controller, then physics.
    pub fn step_physics(&mut self) {
        self.robot.actuate(&mut self.physics);
        self.physics.step();
        self.robot.sense(&self.physics);
        self.update_snap_fits();
        self.tick += 1;
    }

    /// Adds a snap fit of `child` into `parent` (see [`SnapFitSpec`]): a toy's press-fit
    /// part, which clicks in when pushed home and then takes a pull to come out.
    pub fn add_snap_fit(
        &mut self,
        parent: ObjectId,
        child: ObjectId,
        spec: SnapFitSpec,
    ) -> Result<(), SimError> {
        for id in [parent, child] {
            if self.objects.get(id.0).is_none() {
                return Err(SimError::Config(format!(
                    "no object {} in this world",
                    id.0
                )));
            }
        }
        let numbers = [
            spec.capture_depth_m,
            spec.capture_lateral_m,
            spec.holding_force_n,
            spec.release_m,
        ];
        if !numbers.iter().all(|x| x.is_finite() && *x > 0.0) {
            return Err(SimError::Config(format!(
                "snap fit capture, force and release must be finite and positive: {numbers:?}"
            )));
        }
        self.snap_fits.push(SnapFit {
            parent,
            child,
            spec,
            joint: None,
        });
        Ok(())
    }

    /// Whether the snap fit of `child` is clicked in.
    pub fn snapped_in(&self, child: ObjectId) -> bool {
        self.snap_fits
            .iter()
            .any(|s| s.child == child && s.joint.is_some())
    }

    /// Clicks snap fits in whose child reached its seat, lets go of those pulled out.
    fn update_snap_fits(&mut self) {
        for k in 0..self.snap_fits.len() {
            let s = self.snap_fits[k];
            let (Some(parent), Some(child)) =
                (self.object_pose(s.parent), self.object_pose(s.child))
            else {
                continue;
            };
            let seat_from_child = s.spec.parent_from_seat.inverse() * parent.inverse() * child;
            let e = seat_from_child.translation.vector;
            match s.joint {
                None => {
                    if e.z.abs() <= s.spec.capture_depth_m
                        && e.xy().norm() <= s.spec.capture_lateral_m
                    {
                        let (Some(pb), Some(cb)) = (
                            self.objects.get(s.parent.0).map(|o| o.body),
                            self.objects.get(s.child.0).map(|o| o.body),
                        ) else {
                            continue;
                        };
                        let f = s.spec.holding_force_n as f32;
                        let joint = GenericJointBuilder::new(JointAxesMask::empty())
                            .local_frame1(to_rapier(&s.spec.parent_from_seat))
                            .local_frame2(Pose::IDENTITY)
                            .motor_model(JointAxis::LinZ, MotorModel::ForceBased)
                            .motor_position(
                                JointAxis::LinZ,
                                0.0,
                                SNAP_STIFFNESS_N_M,
                                SNAP_DAMPING_N_S_M,
                            )
                            .motor_max_force(JointAxis::LinZ, f)
                            .contacts_enabled(true)
                            .build();
                        let handle = self.physics.impulse_joints.insert(pb, cb, joint, true);
                        self.snap_fits[k].joint = Some(handle);
                    }
                }
                Some(handle) => {
                    if e.z > s.spec.release_m {
                        self.physics.impulse_joints.remove(handle, true);
                        self.snap_fits[k].joint = None;
                    }
                }
            }
        }
    }

    /// Adds a steady force (N, world frame) on an object's centre of mass until
    /// [`World::clear_forces`] (a person's pull during a judge's check).
    pub fn add_force(&mut self, id: ObjectId, force: Vector3<f64>) -> Result<(), SimError> {
        let body = self
            .objects
            .get(id.0)
            .and_then(|o| self.physics.bodies.get_mut(o.body))
            .ok_or_else(|| SimError::Config(format!("no object {} in this world", id.0)))?;
        body.add_force(vec3(&force), true);
        Ok(())
    }

    /// Removes the forces added by [`World::add_force`] from an object.
    pub fn clear_forces(&mut self, id: ObjectId) -> Result<(), SimError> {
        let body = self
            .objects
            .get(id.0)
            .and_then(|o| self.physics.bodies.get_mut(o.body))
            .ok_or_else(|| SimError::Config(format!("no object {} in this world", id.0)))?;
        body.reset_forces(true);
        Ok(())
    }

    /// [`World::step_physics`], adding the wall time spent in the controller (sensing
    /// and actuation) and in rapier's step to `profile` (for benchmarks).
    pub fn step_physics_profiled(&mut self, profile: &mut StepProfile) {
        let t0 = std::time::Instant::now();
        self.robot.actuate(&mut self.physics);
        let t1 = std::time::Instant::now();
        self.physics.step();
        let t2 = std::time::Instant::now();
        self.robot.sense(&self.physics);
        self.tick += 1;
        let t3 = std::time::Instant::now();
        profile.controller_s += (t1 - t0).as_secs_f64() + (t3 - t2).as_secs_f64();
        profile.physics_s += (t2 - t1).as_secs_f64();
        profile.steps += 1;
    }

    /// One 100 ms control tick: the physics ticks of one period, then the gripper
    /// points are recorded into the observation history.
    pub fn step(&mut self) {
        for _ in 0..self.robot.steps_per_tick() {
            self.step_physics();
        }
        self.robot.record_tick();
    }

    /// [`World::step`], calling `between(self)` before each physics step `k` listed in
    /// `at_steps` (1 ms steps into the tick): to watch the world between 10 Hz ticks, as
    /// a 30 Hz camera does. An error from `between` stops the tick there.
    pub fn step_observing(
        &mut self,
        at_steps: &[u32],
        between: &mut dyn FnMut(&World) -> Result<(), SimError>,
    ) -> Result<(), SimError> {
        for k in 0..self.robot.steps_per_tick() {
            if at_steps.contains(&k) {
                between(self)?;
            }
            self.step_physics();
        }
        self.robot.record_tick();
        Ok(())
    }

    /// Sum of the contact forces (N) between the colliders of `object` and anything
    /// else, from the last physics step's impulses.
    pub fn contact_force_on(&self, object: ObjectId) -> Vector3<f64> {
        let Some(o) = self.objects.get(object.0) else {
            return Vector3::zeros();
        };
        let dt = f64::from(self.physics.integration_parameters.dt);
        let mut total = Vector3::zeros();
        for &c in &o.colliders {
            for pair in self.physics.narrow_phase.contact_pairs_with(c) {
                let imp = pair.total_impulse();
                let sign = if pair.collider1 == c { -1.0 } else { 1.0 };
                total += Vector3::new(f64::from(imp.x), f64::from(imp.y), f64::from(imp.z))
                    * (sign / dt);
            }
        }
        total
    }

    /// Whether the colliders of `object` touch any of `others`.
    pub fn touching(&self, object: ObjectId, others: &[ColliderHandle]) -> bool {
        let Some(o) = self.objects.get(object.0) else {
            return false;
        };
        o.colliders.iter().any(|&c| {
            self.physics.narrow_phase.contact_pairs_with(c).any(|p| {
                p.has_any_active_contact()
                    && (others.contains(&p.collider1) || others.contains(&p.collider2))
            })
        })
    }

    /// Whether both finger pads of `arm` touch `object`.
    pub fn grasped_by(&self, object: ObjectId, arm: Arm) -> bool {
        let pads = self.robot.finger_colliders(&self.physics, arm);
        pads.iter()
            .all(|p| self.touching(object, std::slice::from_ref(p)))
    }

    /// The whole state as bytes: physics, robot (controller, governor, targets), objects,
    /// tick and generator. [`World::restore`] continues bit-identically.
    pub fn snapshot(&self) -> Result<Vec<u8>, SimError> {
        let mut out = SNAPSHOT_MAGIC.to_vec();
        let body = bincode::serde::encode_to_vec(self, bincode::config::standard())
            .map_err(|e| SimError::Snapshot(format!("encoding: {e}")))?;
        out.extend(body);
        Ok(out)
    }

    /// A world from [`World::snapshot`] bytes.
    pub fn restore(bytes: &[u8]) -> Result<Self, SimError> {
        let Some(body) = bytes.strip_prefix(SNAPSHOT_MAGIC.as_slice()) else {
            return Err(SimError::Snapshot(
                "not a vril world snapshot (bad magic)".into(),
            ));
        };
        let (world, used): (World, usize) =
            bincode::serde::decode_from_slice(body, bincode::config::standard())
                .map_err(|e| SimError::Snapshot(format!("decoding: {e}")))?;
        if used != body.len() {
            return Err(SimError::Snapshot(format!(
                "{} trailing bytes",
                body.len() - used
            )));
        }
        Ok(world)
    }
}
