//! The paper's ten manipulation tasks (appendix A): scenes, seeded initial states in a
//! `train` and a `test` split, placement markers, success tests performed the way the
//! paper's people checked them, and the typical failures each task reports.
//!
//! An [`Episode`] is one task from one initial state; an [`crate::operator::Operator`]
//! (scripted, a person, a policy) drives it through the same 10 Hz target interface.

mod cloth;
mod insert;

pub use cloth::{
    REGION_A as CLOTH_REGION_A, REGION_B as CLOTH_REGION_B, REGION_BETWEEN as CLOTH_REGION_BETWEEN,
    SIDE as CLOTH_SIDE, SPEC as CLOTH_SPEC,
};
mod nail;
mod pick;
mod push;
mod reach;

use nalgebra::{Isometry3, Vector3};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use crate::SimError;
use crate::kinematics::Arm;
use crate::operator::{Segment, Style};
use crate::scene::Marker;
use crate::world::{ObjectId, World, WorldConfig};

/// The ten tasks, named as in the paper.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize,
)]
pub enum TaskName {
    /// (a) reach a bottle so that closing the gripper would grasp it.
    Reaching,
    /// (b) grasp a toy hammer.
    Grasping,
    /// (c) push a LEGO-like block into a target zone with a closed gripper.
    Pushing,
    /// (d) attach wheels to a toy plane held by the left gripper.
    Plane,
    /// (e) insert a block into the slot of a shape-sorting cube held by the left gripper.
    Cube,
    /// (f) align the claws of a held hammer under the head of a nail.
    Nail,
    /// (g) grasp a toy apple and place it on a paper plate.
    GraspAndPlace,
    /// (h) grasp an apple, drop it into a bowl, push the bowl next to a cup.
    GraspDropPush,
    /// (i) place an orange, then an apple, at two fixed points.
    GraspPlaceX2,
    /// (j) grasp a disheveled cloth and lift it.
    Cloth,
}

impl TaskName {
    /// All ten, in the paper's order.
    pub const ALL: [TaskName; 10] = [
        TaskName::Reaching,
        TaskName::Grasping,
        TaskName::Pushing,
        TaskName::Plane,
        TaskName::Cube,
        TaskName::Nail,
        TaskName::GraspAndPlace,
        TaskName::GraspDropPush,
        TaskName::GraspPlaceX2,
        TaskName::Cloth,
    ];

    /// The command-line name (kebab-case, as in the paper).
    pub fn as_str(self) -> &'static str {
        match self {
            TaskName::Reaching => "reaching",
            TaskName::Grasping => "grasping",
            TaskName::Pushing => "pushing",
            TaskName::Plane => "plane",
            TaskName::Cube => "cube",
            TaskName::Nail => "nail",
            TaskName::GraspAndPlace => "grasp-and-place",
            TaskName::GraspDropPush => "grasp-drop-push",
            TaskName::GraspPlaceX2 => "grasp-place-x2",
            TaskName::Cloth => "cloth",
        }
    }

    /// Whether vril implements this task yet.
    pub fn implemented(self) -> bool {
        self.info().is_some()
    }

    /// Description, split sizes, success rule and statistics; `None` for a task not yet
    /// built.
    pub fn info(self) -> Option<TaskInfo> {
        match self {
            TaskName::Reaching => Some(reach::INFO),
            TaskName::Pushing => Some(push::INFO),
            TaskName::Grasping => Some(pick::GRASPING_INFO),
            TaskName::GraspAndPlace => Some(pick::GRASP_AND_PLACE_INFO),
            TaskName::GraspPlaceX2 => Some(pick::GRASP_PLACE_X2_INFO),
            TaskName::GraspDropPush => Some(pick::GRASP_DROP_PUSH_INFO),
            TaskName::Nail => Some(nail::INFO),
            TaskName::Cube => Some(insert::CUBE_INFO),
            TaskName::Plane => Some(insert::PLANE_INFO),
            TaskName::Cloth => Some(cloth::INFO),
        }
    }
}

impl std::fmt::Display for TaskName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for TaskName {
    type Err = SimError;
    fn from_str(s: &str) -> Result<Self, SimError> {
        TaskName::ALL
            .into_iter()
            .find(|t| t.as_str() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = TaskName::ALL.iter().map(|t| t.as_str()).collect();
                SimError::Config(format!(
                    "unknown task {s:?}; the tasks are {}",
                    names.join(", ")
                ))
            })
    }
}

/// Which initial-state distribution.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Split {
    /// The demonstration regime.
    Train,
    /// Held-out states for evaluation (the appendix's test regime).
    Test,
}

impl Split {
    /// Name on the command line.
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Test => "test",
        }
    }
}

/// What a task is, for `vril tasks` and reports.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct TaskInfo {
    /// One line.
    pub description: &'static str,
    /// The success test.
    pub success_rule: &'static str,
    /// Typical failures (paper section V-B) the task detects.
    pub typical_failures: &'static [&'static str],
    /// Number of distinct initial states per split, when finite (`None`: continuous).
    pub train_states: Option<usize>,
    /// Same for the test split.
    pub test_states: Option<usize>,
    /// Episode time limit in 10 Hz ticks.
    pub time_limit_ticks: u32,
    /// Average demonstration length in Table I (10 Hz ticks).
    pub table_i_length: u32,
    /// Whether the left arm takes part (else it is parked).
    pub uses_left_arm: bool,
}

/// A typical failure that happened.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Failure {
    /// Its name, one of the task's `typical_failures`.
    pub name: &'static str,
    /// What was measured.
    pub detail: String,
}

/// How an episode ended.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Outcome {
    /// The task's success test passed.
    pub success: bool,
    /// What the test measured, for people.
    pub detail: String,
    /// Typical failures detected.
    pub failures: Vec<Failure>,
}

/// Named objects and goal poses of one initial state.
#[derive(Clone, Debug, Default)]
pub struct TaskState {
    /// Objects by role ("bottle", "apple", ...).
    pub objects: Vec<(&'static str, ObjectId)>,
    /// Goal points by role ("plate", "zone", ...), world frame.
    pub goals: Vec<(&'static str, Isometry3<f64>)>,
    /// The gripper's start pose (base frame).
    pub start: Isometry3<f64>,
    /// Numbers a success test needs (zone half sizes, radii), by name.
    pub params: Vec<(&'static str, f64)>,
    /// Object poses once the scene settled, before the first command.
    pub initial: Vec<(&'static str, Isometry3<f64>)>,
}

impl TaskState {
    /// The object with this role.
    pub fn object(&self, role: &str) -> Option<ObjectId> {
        self.objects
            .iter()
            .find(|(r, _)| *r == role)
            .map(|(_, id)| *id)
    }

    /// The goal with this role.
    pub fn goal(&self, role: &str) -> Option<Isometry3<f64>> {
        self.goals.iter().find(|(r, _)| *r == role).map(|(_, g)| *g)
    }

    /// The settled initial pose of an object.
    pub fn initial_pose(&self, role: &str) -> Option<Isometry3<f64>> {
        self.initial
            .iter()
            .find(|(r, _)| *r == role)
            .map(|(_, p)| *p)
    }

    /// The parameter with this name (0 if absent).
    pub fn param(&self, name: &str) -> f64 {
        self.params
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(0.0, |(_, v)| *v)
    }
}

/// One task from one initial state.
pub struct Episode {
    /// The task.
    pub task: TaskName,
    /// The split the initial state came from.
    pub split: Split,
    /// The seed of the initial state.
    pub seed: u64,
    /// The world.
    pub world: World,
    /// The task's objects and goals.
    pub state: TaskState,
    /// 10 Hz ticks commanded so far.
    pub ticks: u32,
    /// Lowest height (base frame z) the right tool point reached during the episode's
    /// commands, for failures like "did not descend far enough".
    pub lowest_tool_z: f64,
}

/// A generator for `(task, split, seed)`: the same triple always gives the same stream.
pub fn episode_rng(task: TaskName, split: Split, seed: u64, stream: u64) -> Pcg64Mcg {
    // SplitMix64 of the mixed inputs: portable and well spread.
    let index = TaskName::ALL.iter().position(|t| *t == task).unwrap_or(0) as u64;
    let mut z = seed
        ^ (index << 56)
        ^ (u64::from(split == Split::Test) << 55)
        ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    Pcg64Mcg::seed_from_u64(z ^ (z >> 31))
}

impl Episode {
    /// Builds the world and the initial state `seed` of `split` for `task`.
    pub fn new(task: TaskName, split: Split, seed: u64) -> Result<Self, SimError> {
        let info = task
            .info()
            .ok_or_else(|| SimError::Config(format!("task {task} is not implemented yet")))?;
        let mut config = WorldConfig {
            seed,
            ..WorldConfig::default()
        };
        config.robot.left_arm_active = info.uses_left_arm;
        let mut rng = episode_rng(task, split, seed, 0);
        let mut world = World::new(config)?;
        let state = match task {
            TaskName::Reaching => reach::build(&mut world, split, &mut rng)?,
            TaskName::Pushing => push::build(&mut world, split, &mut rng)?,
            TaskName::Grasping => pick::build_grasping(&mut world, split, &mut rng)?,
            TaskName::GraspAndPlace => pick::build_grasp_and_place(&mut world, split, &mut rng)?,
            TaskName::GraspPlaceX2 => pick::build_grasp_place_x2(&mut world, split, &mut rng)?,
            TaskName::GraspDropPush => pick::build_grasp_drop_push(&mut world, split, &mut rng)?,
            TaskName::Nail => nail::build(&mut world, split, &mut rng)?,
            TaskName::Cube => insert::build_cube(&mut world, split, &mut rng)?,
            TaskName::Plane => insert::build_plane(&mut world, split, &mut rng)?,
            TaskName::Cloth => cloth::build(&mut world, split, &mut rng)?,
        };
        let mut ep = Self {
            task,
            split,
            seed,
            world,
            state,
            ticks: 0,
            lowest_tool_z: f64::INFINITY,
        };
        ep.settle()?;
        match task {
            TaskName::Nail => nail::put_hammer_in_hand(&mut ep)?,
            TaskName::Cube => insert::put_cube_in_left_hand(&mut ep)?,
            TaskName::Plane => insert::put_plane_in_left_hand(&mut ep)?,
            _ => {}
        }
        ep.state.initial = ep
            .state
            .objects
            .iter()
            .filter_map(|(role, id)| ep.world.object_pose(*id).map(|p| (*role, p)))
            .collect();
        if task == TaskName::Cloth {
            ep.state.initial.push(("cloth", cloth::settled_pose(&ep)));
        }
        ep.lowest_tool_z = ep.world.robot().tool_pose(Arm::Right).translation.z;
        Ok(ep)
    }

    /// Lets objects come to rest with the gripper moved to its start pose, before the
    /// operator's first command (not counted in the episode's ticks).
    fn settle(&mut self) -> Result<(), SimError> {
        // Over the objects (1.1 m), above the start, down to it: never through the scene.
        let start = self.state.start;
        let closed = self.task == TaskName::Pushing;
        let here = self.world.robot().target(Arm::Right);
        let high = |p: &Isometry3<f64>| {
            let mut q = *p;
            q.translation.z = q.translation.z.max(1.1);
            q
        };
        let waypoints = [high(&here), high(&start), start];
        let mut from = here;
        for to in waypoints {
            for k in 1..=8 {
                let s = f64::from(k) / 8.0;
                let p = from.translation.vector.lerp(&to.translation.vector, s);
                let r = from.rotation.slerp(&to.rotation, s);
                let t = Isometry3::from_parts(nalgebra::Translation3::from(p), r);
                self.world.robot_mut().set_target(Arm::Right, &t, closed)?;
                self.world.step();
            }
            from = to;
        }
        for _ in 0..6 {
            self.world
                .robot_mut()
                .set_target(Arm::Right, &start, closed)?;
            self.world.step();
        }
        Ok(())
    }

    /// The task's description.
    pub fn info(&self) -> TaskInfo {
        // Invariant: an Episode is only built for implemented tasks (see `new`).
        self.task.info().unwrap_or(reach::INFO)
    }

    /// Sends one 10 Hz command and steps the world.
    pub fn command(
        &mut self,
        base_from_target: &Isometry3<f64>,
        closed: bool,
    ) -> Result<(), SimError> {
        self.world
            .robot_mut()
            .set_target(Arm::Right, base_from_target, closed)?;
        self.world.step();
        self.ticks += 1;
        let z = self.world.robot().tool_pose(Arm::Right).translation.z;
        self.lowest_tool_z = self.lowest_tool_z.min(z);
        Ok(())
    }

    /// Whether the time limit is reached.
    pub fn timed_out(&self) -> bool {
        self.ticks >= self.info().time_limit_ticks
    }

    /// The object with this role, or an error naming the role and the task.
    pub fn object_id(&self, role: &str) -> Result<ObjectId, SimError> {
        self.state
            .object(role)
            .ok_or_else(|| SimError::Config(format!("{} has no {role}", self.task)))
    }

    /// Pose of the object with this role, or an error naming it.
    pub fn require_pose(&self, role: &str) -> Result<Isometry3<f64>, SimError> {
        let id = self.object_id(role)?;
        self.world
            .object_pose(id)
            .ok_or_else(|| SimError::Config(format!("{} has no {role} body", self.task)))
    }

    /// Pose of a task object.
    pub fn pose_of(&self, role: &str) -> Option<Isometry3<f64>> {
        self.state
            .object(role)
            .and_then(|id| self.world.object_pose(id))
    }

    /// Runs the task's success test. Like the paper's people, it may act on the world
    /// (close the gripper, lift it, push): call it once, at the end.
    pub fn evaluate(&mut self) -> Result<Outcome, SimError> {
        match self.task {
            TaskName::Reaching => reach::evaluate(self),
            TaskName::Pushing => push::evaluate(self),
            TaskName::Grasping => pick::evaluate_grasping(self),
            TaskName::GraspAndPlace => pick::evaluate_grasp_and_place(self),
            TaskName::GraspPlaceX2 => pick::evaluate_grasp_place_x2(self),
            TaskName::GraspDropPush => pick::evaluate_grasp_drop_push(self),
            TaskName::Nail => nail::evaluate(self),
            TaskName::Cube => insert::evaluate_cube(self),
            TaskName::Plane => insert::evaluate_plane(self),
            TaskName::Cloth => cloth::evaluate(self),
        }
    }

    /// Moves the gripper through `targets` (one per tick) with the gripper as given; used
    /// by success tests that act like a person checking the result.
    pub(crate) fn manual(
        &mut self,
        targets: &[Isometry3<f64>],
        closed: bool,
    ) -> Result<(), SimError> {
        for t in targets {
            self.world.robot_mut().set_target(Arm::Right, t, closed)?;
            self.world.step();
        }
        Ok(())
    }

    /// Straight-line manual move of the gripper by `offset` over `ticks` ticks.
    pub(crate) fn manual_move(
        &mut self,
        offset: Vector3<f64>,
        ticks: u32,
        closed: bool,
    ) -> Result<(), SimError> {
        let start = self.world.robot().target(Arm::Right);
        let targets: Vec<_> = (1..=ticks)
            .map(|k| {
                let mut t = start;
                t.translation.vector += offset * (f64::from(k) / f64::from(ticks));
                t
            })
            .collect();
        self.manual(&targets, closed)
    }

    /// The placement markers of this initial state.
    pub fn markers(&self) -> &[Marker] {
        self.world.markers()
    }
}

/// An axis-aligned region of the table, `([x_min, x_max], [y_min, y_max])`, base frame.
pub type Region = ([f64; 2], [f64; 2]);

/// The start regions of a task's objects, `(role, ([x_min, x_max], [y_min, y_max]))` in
/// the base frame, as the appendix describes them (fixed objects: a point region).
pub fn regions(task: TaskName) -> Vec<(&'static str, Region)> {
    let point = |p: [f64; 2], r: f64| ([p[0] - r, p[0] + r], [p[1] - r, p[1] + r]);
    match task {
        TaskName::Reaching => vec![("bottle", reach::REGION)],
        TaskName::Pushing => vec![("block", push::REGION)],
        TaskName::Grasping => vec![("hammer", pick::HAMMER_AREA)],
        TaskName::GraspAndPlace => vec![
            ("apple", pick::APPLE_AREA),
            ("plate", point([pick::PLATE[0], pick::PLATE[1]], 0.0)),
        ],
        TaskName::GraspPlaceX2 => vec![
            ("orange", point(pick::X2_ORANGE, 0.015)),
            ("apple", point(pick::X2_APPLE, 0.015)),
        ],
        TaskName::GraspDropPush => vec![
            ("apple", pick::GDP_APPLE_AREA),
            ("bowl", pick::GDP_BOWL_AREA),
            ("cup", point(pick::GDP_CUP, 0.0)),
        ],
        TaskName::Nail => vec![("nail", point(nail::NAIL, 0.0))],
        // The cube's two places and the block's triangle (midpoints lie inside too).
        TaskName::Cube => vec![
            (
                "cube",
                (
                    [insert::CUBE_AT[0][0], insert::CUBE_AT[0][0]],
                    [insert::CUBE_AT[0][1], insert::CUBE_AT[1][1]],
                ),
            ),
            (
                "block",
                (
                    [insert::BLOCK_AT[0][0], insert::BLOCK_AT[1][0]],
                    [insert::BLOCK_AT[0][1], insert::BLOCK_AT[2][1]],
                ),
            ),
        ],
        TaskName::Plane => vec![
            (
                "plane",
                (
                    [insert::PLANE_AT[0], insert::PLANE_AT[1]],
                    [insert::PLANE_AT[2], insert::PLANE_AT[3]],
                ),
            ),
            (
                "wheels",
                (
                    [insert::WHEELS_AT[0], insert::WHEELS_AT[1]],
                    [insert::WHEELS_AT[2], insert::WHEELS_AT[3]],
                ),
            ),
        ],
        // The cloth's centre: the bounding box of both regions and the gap between them.
        TaskName::Cloth => vec![(
            "cloth",
            (
                [cloth::REGION_A.0[0], cloth::REGION_A.0[1]],
                [cloth::REGION_A.1[0], cloth::REGION_B.1[1]],
            ),
        )],
    }
}

/// Segments of a top-down pick at `at` (tool point), from `from`: over it, down, close
/// for `close_ticks`, lift to `lift_z` at `lift_speed` (a fraction of the nominal speed).
/// With `regrasp`, the operator opens once and grasps again.
pub(crate) fn grasp_segments(
    style: &Style,
    from: &Isometry3<f64>,
    at: &Isometry3<f64>,
    lift_z: f64,
    close_ticks: u32,
    lift_speed: f64,
    regrasp: bool,
) -> Vec<Segment> {
    let mut above = *at;
    above.translation.z += 0.10;
    let mut segs = vec![
        style.move_to(from, &above, false, 1.0, true),
        style.move_to(&above, at, false, 0.4, false),
    ];
    segs.push(Style::hold(at, false, 1));
    segs.push(Style::hold(at, true, close_ticks));
    if regrasp {
        let mut up = *at;
        up.translation.z += 0.015;
        segs.push(Style::hold(at, false, 3));
        segs.push(style.move_to(at, &up, false, 0.3, false));
        segs.push(style.move_to(&up, at, false, 0.3, false));
        segs.push(Style::hold(at, true, close_ticks));
    }
    let mut lifted = *at;
    lifted.translation.z = lift_z;
    segs.push(style.move_to(at, &lifted, true, lift_speed, false));
    segs
}

/// A point of `region`: uniform in it (train); uniform with a local variation of up to
/// 2 cm, kept inside it (test), as the paper's evaluation drew free-form objects.
pub(crate) fn sample_region(rng: &mut Pcg64Mcg, split: Split, region: Region) -> (f64, f64) {
    use rand::Rng;
    let (xr, yr) = region;
    let mut x = rng.random_range(xr[0]..=xr[1]);
    let mut y = rng.random_range(yr[0]..=yr[1]);
    if split == Split::Test {
        x = (x + rng.random_range(-0.02..0.02)).clamp(xr[0], xr[1]);
        y = (y + rng.random_range(-0.02..0.02)).clamp(yr[0], yr[1]);
    }
    (x, y)
}

/// The scripted operator's planner of a task.
pub(crate) fn planner(task: TaskName) -> Option<crate::operator::Planner> {
    match task {
        TaskName::Reaching => Some(reach::plan),
        TaskName::Pushing => Some(push::plan),
        TaskName::Grasping => Some(pick::plan_grasping),
        TaskName::GraspAndPlace => Some(pick::plan_grasp_and_place),
        TaskName::GraspPlaceX2 => Some(pick::plan_grasp_place_x2),
        TaskName::GraspDropPush => Some(pick::plan_grasp_drop_push),
        TaskName::Nail => Some(nail::plan),
        TaskName::Cube => Some(insert::plan_cube),
        TaskName::Plane => Some(insert::plan_plane),
        TaskName::Cloth => Some(cloth::plan),
    }
}

/// A gripper pose pointing straight down with yaw `yaw` (fingers close across `yaw`'s
/// direction + 90 degrees).
pub(crate) fn down(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        nalgebra::Translation3::new(x, y, z),
        nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)
            * nalgebra::UnitQuaternion::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0),
    )
}

/// A translucent marker box on the table top.
pub(crate) fn table_marker(
    world: &World,
    name: &str,
    x: f64,
    y: f64,
    half: [f32; 2],
    colour: [f32; 3],
) -> Marker {
    Marker {
        name: name.to_owned(),
        world_from_marker: Isometry3::translation(x, y, world.table_height() + 0.002),
        half_extents: [half[0], half[1], 0.002],
        colour: [colour[0], colour[1], colour[2], 0.35],
    }
}

/// Yaw (about the world's z) of a pose's x axis.
pub(crate) fn x_yaw(pose: &Isometry3<f64>) -> f64 {
    let axis = pose.rotation * Vector3::x();
    axis.y.atan2(axis.x)
}

/// Tilt of a body's z axis from the world's z axis, in degrees.
pub(crate) fn tilt_deg(pose: &Isometry3<f64>) -> f64 {
    let z = pose.rotation * Vector3::z();
    z.z.clamp(-1.0, 1.0).acos().to_degrees()
}

/// Horizontal distance between two poses.
pub(crate) fn planar_distance(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    let d = a.translation.vector - b.translation.vector;
    (d.x * d.x + d.y * d.y).sqrt()
}
