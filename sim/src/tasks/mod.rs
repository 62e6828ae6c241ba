//! The paper's ten manipulation tasks (appendix A): scenes, seeded initial states in a
//! `train` and a `test` split, placement markers, success tests performed the way the
//! paper's people checked them, and the typical failures each task reports.
//!
//! Each task is a [`Task`] (scene, scripted planner, success test, regions), reached
//! through [`TaskName::task`]. An [`Episode`] is one task from one initial state; a
//! privileged operator ([`crate::operator::PrivilegedOperator`]: the scripted
//! demonstrator) or a policy ([`crate::policy::Policy`], which sees only an
//! [`crate::observation::Observation`]) drives it through the same 10 Hz target
//! interface, and [`Episode::evaluate`] judges it once its objects are at rest.

mod cloth;
mod insert;

pub use cloth::{
    REGION_A as CLOTH_REGION_A, REGION_B as CLOTH_REGION_B, REGION_BETWEEN as CLOTH_REGION_BETWEEN,
    SIDE as CLOTH_SIDE, SPEC as CLOTH_SPEC,
};
mod nail;
mod pick;
mod props;
mod push;
mod reach;

use nalgebra::{Isometry3, Vector3};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

use crate::SimError;
use crate::kinematics::{Arm, ArmVector};
use crate::memo::Memo;
use crate::motion::{Profile, Segment, Style, straight_line};
use crate::scene::Marker;
use crate::world::{ClothId, ObjectId, World, WorldConfig};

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

    /// The task's behaviour: its scene, scripted planner and success test.
    pub fn task(self) -> &'static dyn Task {
        match self {
            TaskName::Reaching => &reach::REACHING_TASK,
            TaskName::Pushing => &push::PUSHING_TASK,
            TaskName::Grasping => &pick::GRASPING_TASK,
            TaskName::GraspAndPlace => &pick::GRASP_AND_PLACE_TASK,
            TaskName::GraspPlaceX2 => &pick::GRASP_PLACE_X2_TASK,
            TaskName::GraspDropPush => &pick::GRASP_DROP_PUSH_TASK,
            TaskName::Nail => &nail::NAIL_TASK,
            TaskName::Cube => &insert::CUBE_TASK,
            TaskName::Plane => &insert::PLANE_TASK,
            TaskName::Cloth => &cloth::CLOTH_TASK,
        }
    }

    /// Description, split sizes, success rule and statistics.
    pub fn info(self) -> TaskInfo {
        self.task().info()
    }

    /// The task's index in [`TaskName::ALL`].
    pub fn index(self) -> usize {
        self as usize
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
    /// The task's cloth, if it has one.
    pub cloth: Option<ClothId>,
    /// Goal points by role ("plate", "zone", ...), world frame.
    pub goals: Vec<(&'static str, Isometry3<f64>)>,
    /// The gripper's start pose (base frame).
    pub start: Isometry3<f64>,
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

    /// The goal with this role, or an error naming it.
    pub fn goal(&self, role: &str) -> Result<Isometry3<f64>, SimError> {
        self.goals
            .iter()
            .find(|(r, _)| *r == role)
            .map(|(_, g)| *g)
            .ok_or_else(|| SimError::Config(format!("no goal {role:?} in this initial state")))
    }

    /// The settled initial pose of an object, or an error naming it.
    pub fn initial_pose(&self, role: &str) -> Result<Isometry3<f64>, SimError> {
        self.initial
            .iter()
            .find(|(r, _)| *r == role)
            .map(|(_, p)| *p)
            .ok_or_else(|| SimError::Config(format!("no initial pose of {role:?}")))
    }

    /// The cloth, or an error (the task has none).
    pub fn cloth(&self) -> Result<ClothId, SimError> {
        self.cloth
            .ok_or_else(|| SimError::Config("this task has no cloth".into()))
    }
}

/// One task of the paper: its scene and initial states, its scripted planner (privileged:
/// it reads object poses) and its success test. [`TaskName::task`] gives each.
pub trait Task: Sync {
    /// Description, split sizes, success rule and statistics.
    fn info(&self) -> TaskInfo;

    /// Builds the scene of initial state `rng` draws from `split` into `world`.
    fn build(
        &self,
        world: &mut World,
        split: Split,
        rng: &mut Pcg64Mcg,
    ) -> Result<TaskState, SimError>;

    /// Runs once the scene settled and the gripper reached its start: puts what the
    /// robot holds from the start into its hands (hammer, cube, plane).
    fn prepare(&self, _episode: &mut Episode) -> Result<(), SimError> {
        Ok(())
    }

    /// The scripted operator's next `stage` of moves from `from` (`None`: done).
    fn plan(
        &self,
        episode: &Episode,
        stage: usize,
        from: &Isometry3<f64>,
        style: &Style,
        rng: &mut Pcg64Mcg,
    ) -> Option<Vec<Segment>>;

    /// The success test, done the way the paper's people did (it may act on the world:
    /// close the gripper, lift, knock). Called by [`Episode::evaluate`] once the objects
    /// came to rest.
    fn judge(&self, episode: &mut Episode) -> Result<Outcome, SimError>;

    /// The start regions of the task's objects, `(role, region)` in the base frame, as
    /// the appendix describes them (fixed objects: a point region).
    fn regions(&self) -> Vec<(&'static str, Region)>;

    /// The object whose frame an object's rest is judged in, when it sits in something
    /// the robot holds (the block in the cube): it moves with its holder's hand, and is
    /// at rest when still relative to it. `None`: the world frame.
    fn rests_in(&self, _role: &str) -> Option<&'static str> {
        None
    }
}

/// A scripted planner: the next stage's moves from where the hand is (see [`Task::plan`]).
pub(crate) type PlanFn =
    fn(&Episode, usize, &Isometry3<f64>, &Style, &mut Pcg64Mcg) -> Option<Vec<Segment>>;

/// A task made of its module's functions: how every task module provides its [`Task`]
/// (one value, no forwarding boilerplate).
pub(crate) struct TaskFns {
    pub(crate) info: TaskInfo,
    pub(crate) build: fn(&mut World, Split, &mut Pcg64Mcg) -> Result<TaskState, SimError>,
    pub(crate) prepare: fn(&mut Episode) -> Result<(), SimError>,
    pub(crate) plan: PlanFn,
    pub(crate) judge: fn(&mut Episode) -> Result<Outcome, SimError>,
    pub(crate) regions: fn() -> Vec<(&'static str, Region)>,
    pub(crate) rests_in: fn(&str) -> Option<&'static str>,
}

impl Task for TaskFns {
    fn info(&self) -> TaskInfo {
        self.info
    }
    fn build(
        &self,
        world: &mut World,
        split: Split,
        rng: &mut Pcg64Mcg,
    ) -> Result<TaskState, SimError> {
        (self.build)(world, split, rng)
    }
    fn prepare(&self, episode: &mut Episode) -> Result<(), SimError> {
        (self.prepare)(episode)
    }
    fn plan(
        &self,
        episode: &Episode,
        stage: usize,
        from: &Isometry3<f64>,
        style: &Style,
        rng: &mut Pcg64Mcg,
    ) -> Option<Vec<Segment>> {
        (self.plan)(episode, stage, from, style, rng)
    }
    fn judge(&self, episode: &mut Episode) -> Result<Outcome, SimError> {
        (self.judge)(episode)
    }
    fn regions(&self) -> Vec<(&'static str, Region)> {
        (self.regions)()
    }
    fn rests_in(&self, role: &str) -> Option<&'static str> {
        (self.rests_in)(role)
    }
}

/// [`TaskFns::prepare`] of a task whose hands start empty.
pub(crate) fn nothing_to_prepare(_: &mut Episode) -> Result<(), SimError> {
    Ok(())
}

/// [`TaskFns::rests_in`] of a task whose objects are judged still in the world frame.
pub(crate) fn rests_in_world(_: &str) -> Option<&'static str> {
    None
}

/// The start regions of a task's objects (see [`Task::regions`]).
pub fn regions(task: TaskName) -> Vec<(&'static str, Region)> {
    task.task().regions()
}

/// What happened at one 10 Hz tick, for the judges (privileged: simulator state).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TickRecord {
    /// The right tool point after the tick (base frame).
    pub tool: Vector3<f64>,
    /// The gripper command of the tick.
    pub closed: bool,
    /// Each task object's pose after the tick, in the order of [`TaskState::objects`].
    pub objects: Vec<Isometry3<f64>>,
    /// The centre of the task's cloth after the tick, if it has one.
    pub cloth_centre: Option<Vector3<f64>>,
}

/// An object is at rest when over the last [`REST_WINDOW_TICKS`] it moved less than
/// this (m)...
pub const REST_MOVE_M: f64 = 0.002;
/// ...and turned less than this (rad). A window, not an instantaneous speed: contact
/// jitter is not motion, a fruit rolling at 1 cm/s is.
pub const REST_TURN_RAD: f64 = 0.05;
/// The window over which rest is judged (10 Hz ticks: 0.5 s).
pub const REST_WINDOW_TICKS: usize = 5;
/// The longest the judge waits for the objects to come to rest (10 Hz ticks).
pub const REST_WAIT_TICKS: u32 = 50;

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
    /// One record per commanded tick.
    pub log: Vec<TickRecord>,
}

/// Ticks an episode's objects get to come to rest, with the gripper held at its start,
/// before the first command (1 s: the gripper closes for pushing meanwhile).
pub const SETTLE_TICKS: u32 = 10;

/// Start configurations already driven in this process, by (world configuration less
/// its seed, start pose, gripper command).
static DRIVEN_STARTS: Memo<ArmVector> = Memo::new(64);

/// The right arm's joint positions once its hand has been driven from home to `start`:
/// up to 1.1 m, over to above the start, down to it (never through the scene), 8 ticks
/// each, then held for 6, in a world of `config` with nothing on the table. The hand's
/// way there touches nothing, so this is where an episode's arm gets to, whatever its
/// objects are; the arm's configuration (which way the elbow and the wrist turned) is
/// that of the controller's motion, which the scripted operators were written against.
/// Driven once per process for each configuration and start pose (a few per task):
/// the rest are placed there at once.
pub fn driven_start(
    config: &WorldConfig,
    start: &Isometry3<f64>,
    closed: bool,
) -> Result<ArmVector, SimError> {
    let config = WorldConfig {
        seed: 0,
        ..config.clone()
    };
    let key = format!("{config:?}|{start:?}|{closed}");
    DRIVEN_STARTS.get_or_try(key, || {
        let mut world = World::new(config)?;
        let here = world.robot().target(Arm::Right);
        let high = |p: &Isometry3<f64>| {
            let mut q = *p;
            q.translation.z = q.translation.z.max(1.1);
            q
        };
        let mut from = here;
        for to in [high(&here), high(start), *start] {
            for t in straight_line(&from, &to, 8) {
                world.robot_mut().set_target(Arm::Right, &t, closed)?;
                world.step();
            }
            from = to;
        }
        for _ in 0..6 {
            world.robot_mut().set_target(Arm::Right, start, closed)?;
            world.step();
        }
        // The joint-limit constraints let a joint pressed on its limit past it by a hair.
        let mut q = world.robot().joint_positions(Arm::Right);
        world.robot().kinematics(Arm::Right).clamp_to_limits(&mut q);
        Ok(q)
    })
}

/// A generator for `(task, split, seed)`: the same triple always gives the same stream.
pub fn episode_rng(task: TaskName, split: Split, seed: u64, stream: u64) -> Pcg64Mcg {
    // SplitMix64 of the mixed inputs: portable and well spread.
    let index = task.index() as u64;
    let mut z = seed
        ^ (index << 56)
        ^ (u64::from(split == Split::Test) << 55)
        ^ stream.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    Pcg64Mcg::seed_from_u64(z ^ (z >> 31))
}

/// The world and task state of initial state `seed` of `split`, as drawn, before
/// anything settles or the gripper moves to its start (cheap: for enumerating and
/// checking initial states; [`Episode::new`] starts from it).
pub fn draw_initial_state(
    task: TaskName,
    split: Split,
    seed: u64,
) -> Result<(World, TaskState), SimError> {
    let behaviour = task.task();
    let mut config = WorldConfig {
        seed,
        ..WorldConfig::default()
    };
    config.robot.left_arm_active = behaviour.info().uses_left_arm;
    let mut rng = episode_rng(task, split, seed, 0);
    let mut world = World::new(config)?;
    let state = behaviour.build(&mut world, split, &mut rng)?;
    Ok((world, state))
}

/// An episode's state beyond its world, for [`Episode::snapshot`].
#[derive(serde::Serialize, serde::Deserialize)]
struct EpisodeSnapshot {
    task: TaskName,
    split: Split,
    seed: u64,
    ticks: u32,
    log: Vec<TickRecord>,
    world: Vec<u8>,
}

impl Episode {
    /// Builds the world and the initial state `seed` of `split` for `task`.
    pub fn new(task: TaskName, split: Split, seed: u64) -> Result<Self, SimError> {
        let behaviour = task.task();
        let (world, state) = draw_initial_state(task, split, seed)?;
        let mut ep = Self {
            task,
            split,
            seed,
            world,
            state,
            ticks: 0,
            log: Vec::new(),
        };
        ep.settle()?;
        behaviour.prepare(&mut ep)?;
        let mut initial = Vec::new();
        for (role, id) in &ep.state.objects {
            let pose = ep
                .world
                .object_pose(*id)
                .ok_or_else(|| SimError::Config(format!("{task}: {role} has no body")))?;
            initial.push((*role, pose));
        }
        if let Some(cloth) = ep.state.cloth {
            let c = centroid(&ep.world.cloth_positions(cloth)?);
            initial.push(("cloth", Isometry3::translation(c.x, c.y, c.z)));
        }
        ep.state.initial = initial;
        Ok(ep)
    }

    /// Puts the arm where driving the hand from home to its start pose puts it (see
    /// [`driven_start`]) at once, and lets the objects come to rest for [`SETTLE_TICKS`]
    /// ticks with the hand held there, before the operator's first command (not counted
    /// in the episode's ticks).
    fn settle(&mut self) -> Result<(), SimError> {
        let start = self.state.start;
        let closed = self.task == TaskName::Pushing;
        let q = driven_start(self.world.config(), &start, closed)?;
        self.world.place_arm(Arm::Right, &q, &start, closed)?;
        for _ in 0..SETTLE_TICKS {
            self.world
                .robot_mut()
                .set_target(Arm::Right, &start, closed)?;
            self.world.step();
        }
        Ok(())
    }

    /// The task's description.
    pub fn info(&self) -> TaskInfo {
        self.task.info()
    }

    /// Sends one 10 Hz command and steps the world.
    pub fn command(
        &mut self,
        base_from_target: &Isometry3<f64>,
        closed: bool,
    ) -> Result<(), SimError> {
        self.command_observing(base_from_target, closed, &[], &mut |_| Ok(()))
    }

    /// [`Episode::command`], calling `between` with the world before the physics steps
    /// `at_steps` of the tick (see [`World::step_observing`]).
    pub fn command_observing(
        &mut self,
        base_from_target: &Isometry3<f64>,
        closed: bool,
        at_steps: &[u32],
        between: &mut dyn FnMut(&World) -> Result<(), SimError>,
    ) -> Result<(), SimError> {
        self.world
            .robot_mut()
            .set_target(Arm::Right, base_from_target, closed)?;
        self.world.step_observing(at_steps, between)?;
        self.ticks += 1;
        let record = TickRecord {
            tool: self.world.robot().tool_pose(Arm::Right).translation.vector,
            closed,
            objects: self.object_poses()?,
            cloth_centre: match self.state.cloth {
                Some(c) => Some(centroid(&self.world.cloth_positions(c)?)),
                None => None,
            },
        };
        self.log.push(record);
        Ok(())
    }

    fn object_poses(&self) -> Result<Vec<Isometry3<f64>>, SimError> {
        self.state
            .objects
            .iter()
            .map(|(role, id)| {
                self.world
                    .object_pose(*id)
                    .ok_or_else(|| SimError::Config(format!("{}: {role} has no body", self.task)))
            })
            .collect()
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

    /// The pose of the object with `role` at every commanded tick.
    pub fn trajectory_of(&self, role: &str) -> Result<Vec<Isometry3<f64>>, SimError> {
        let k = self
            .state
            .objects
            .iter()
            .position(|(r, _)| *r == role)
            .ok_or_else(|| SimError::Config(format!("{} has no {role}", self.task)))?;
        Ok(self.log.iter().map(|t| t.objects[k]).collect())
    }

    /// Lowest height (base frame z) the right tool point reached during the episode's
    /// commands (for failures like "did not descend far enough").
    pub fn lowest_tool_z(&self) -> f64 {
        self.log.iter().map(|t| t.tool.z).fold(
            self.world.robot().tool_pose(Arm::Right).translation.z,
            f64::min,
        )
    }

    /// Holds the last command until every loose task object and cloth particle is at
    /// rest ([`REST_MOVE_M`], [`REST_TURN_RAD`] over [`REST_WINDOW_TICKS`]), for at most
    /// [`REST_WAIT_TICKS`]. Returns the ticks waited, or the largest motion over the last
    /// window `(m, rad)` if they were still moving then.
    pub fn come_to_rest(&mut self) -> Result<Result<u32, (f64, f64)>, SimError> {
        let target = self.world.robot().target(Arm::Right);
        let closed = self.world.robot().gripper_closed(Arm::Right);
        let mut window = std::collections::VecDeque::new();
        window.push_back(self.loose_poses()?);
        let mut motion = (0.0, 0.0);
        for waited in 1..=REST_WAIT_TICKS {
            self.world
                .robot_mut()
                .set_target(Arm::Right, &target, closed)?;
            self.world.step();
            window.push_back(self.loose_poses()?);
            if window.len() > REST_WINDOW_TICKS + 1 {
                window.pop_front();
            }
            if window.len() == REST_WINDOW_TICKS + 1 {
                motion = motion_between(&window[0], &window[REST_WINDOW_TICKS]);
                if motion.0 < REST_MOVE_M && motion.1 < REST_TURN_RAD {
                    return Ok(Ok(waited));
                }
            }
        }
        Ok(Err(motion))
    }

    /// The poses of the task objects and cloth particles the robot does not hold
    /// (`None` for held ones). Held things move with the hand (a hammer pivoting in the
    /// pads, a cloth swaying) and their judges test the hold itself; loose ones must be
    /// still before the judge looks.
    fn loose_poses(&self) -> Result<Vec<Option<Isometry3<f64>>>, SimError> {
        let mut out = Vec::new();
        for (role, id) in &self.state.objects {
            if Arm::BOTH.iter().any(|arm| self.world.grasped_by(*id, *arm)) {
                out.push(None);
                continue;
            }
            let mut pose = self.require_pose(role)?;
            if let Some(holder) = self.task.task().rests_in(role) {
                pose = self.require_pose(holder)?.inverse() * pose;
            }
            out.push(Some(pose));
        }
        if let Some(cloth) = self.state.cloth {
            let pads = self
                .world
                .robot()
                .finger_colliders(self.world.physics(), Arm::Right);
            let held = !self.world.cloth_touching(cloth, &pads)?.is_empty();
            for p in self.world.cloth_positions(cloth)? {
                out.push((!held).then(|| Isometry3::translation(p.x, p.y, p.z)));
            }
        }
        Ok(out)
    }

    /// Judges the episode: waits (bounded) until the objects are at rest, then runs the
    /// task's success test. Like the paper's people, the test may act on the world
    /// (close the gripper, lift it, knock): call it once, at the end.
    pub fn evaluate(&mut self) -> Result<Outcome, SimError> {
        let rest = self.come_to_rest()?;
        let mut outcome = self.task.task().judge(self)?;
        if let Err((moved, turned)) = rest {
            outcome.success = false;
            outcome.failures.push(Failure {
                name: STILL_MOVING,
                detail: format!(
                    "after {:.1} s a loose object still moved {:.1} mm and turned {:.2} rad in {:.1} s",
                    f64::from(REST_WAIT_TICKS) * crate::CONTROL_PERIOD_S,
                    moved * 1000.0,
                    turned,
                    REST_WINDOW_TICKS as f64 * crate::CONTROL_PERIOD_S
                ),
            });
        }
        Ok(outcome)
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
        let mut end = start;
        end.translation.vector += offset;
        self.manual(&straight_line(&start, &end, ticks), closed)
    }

    /// Holds the gripper's target for `ticks` ticks.
    pub(crate) fn manual_hold(&mut self, ticks: u32, closed: bool) -> Result<(), SimError> {
        let at = self.world.robot().target(Arm::Right);
        self.manual(&vec![at; ticks as usize], closed)
    }

    /// The placement markers of this initial state.
    pub fn markers(&self) -> &[Marker] {
        self.world.markers()
    }

    /// The episode's whole state (world, ticks, log) as bytes; with the operator's own
    /// snapshot, a run resumes bit-identically from it ([`Episode::restore`]).
    pub fn snapshot(&self) -> Result<Vec<u8>, SimError> {
        let snap = EpisodeSnapshot {
            task: self.task,
            split: self.split,
            seed: self.seed,
            ticks: self.ticks,
            log: self.log.clone(),
            world: self.world.snapshot()?,
        };
        bincode::serde::encode_to_vec(&snap, bincode::config::standard())
            .map_err(|e| SimError::Snapshot(format!("episode: {e}")))
    }

    /// An episode from [`Episode::snapshot`] bytes. Its objects' roles and goals are
    /// those of its `(task, split, seed)`, rebuilt (deterministically) from the triple.
    pub fn restore(bytes: &[u8]) -> Result<Self, SimError> {
        let (snap, _): (EpisodeSnapshot, usize) =
            bincode::serde::decode_from_slice(bytes, bincode::config::standard())
                .map_err(|e| SimError::Snapshot(format!("episode: {e}")))?;
        let mut ep = Self::new(snap.task, snap.split, snap.seed)?;
        ep.world = World::restore(&snap.world)?;
        ep.ticks = snap.ticks;
        ep.log = snap.log;
        Ok(ep)
    }
}

/// The largest translation and rotation of any thing present (`Some`) in both lists.
fn motion_between(a: &[Option<Isometry3<f64>>], b: &[Option<Isometry3<f64>>]) -> (f64, f64) {
    let (mut moved, mut turned) = (0.0f64, 0.0f64);
    for (p, q) in a.iter().zip(b) {
        if let (Some(p), Some(q)) = (p, q) {
            moved = moved.max((q.translation.vector - p.translation.vector).norm());
            turned = turned.max(p.rotation.angle_to(&q.rotation));
        }
    }
    (moved, turned)
}

/// The failure every task reports when its objects did not come to rest in time.
pub const STILL_MOVING: &str = "objects still moving when judged";

/// Mean of points.
pub(crate) fn centroid(points: &[Vector3<f64>]) -> Vector3<f64> {
    let sum: Vector3<f64> = points.iter().sum();
    sum / points.len().max(1) as f64
}

/// An axis-aligned region of the table, `([x_min, x_max], [y_min, y_max])`, base frame.
pub type Region = ([f64; 2], [f64; 2]);

/// A square region of half size `r` around `p`.
pub(crate) fn point_region(p: [f64; 2], r: f64) -> Region {
    ([p[0] - r, p[0] + r], [p[1] - r, p[1] + r])
}

/// Segments of a top-down pick at `at` (tool point), from `from`: over it without
/// halting (the approach ends at the descent's speed, [`Profile::EaseIn`]: a policy that
/// saw the hand halt above the apple closed there), down at constant speed ([`crate::motion::Profile::Cruise`]: a policy trained on a
/// minimum-jerk descent copied its own slowing and closed 2-4 cm above the handle), close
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
    let descend = style.cruise_to(&above, at, false, 0.4);
    let mut approach = style.move_to(from, &above, false, 1.0, true);
    // The approach flows into the descent at the descent's speed: no halt above.
    let approach_len = (above.translation.vector - from.translation.vector).norm();
    if approach_len > 0.02 {
        let descent_per_tick = 0.10 / f64::from(descend.ticks);
        let mean_per_tick = approach_len / f64::from(approach.ticks);
        approach.profile = Profile::EaseIn((descent_per_tick / mean_per_tick).min(2.5));
    }
    let mut segs = vec![approach, descend];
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

/// Which of a test split's `n` discrete initial states (or positions) initial state
/// `seed` takes: the seeds go round them in turn, so an evaluation of `k * n`
/// consecutive seeds visits each exactly `k` times (the paper spread its test trials
/// evenly over them). Train splits draw theirs at random.
pub(crate) fn test_state_index(world: &World, n: usize) -> usize {
    (world.config().seed % n.max(1) as u64) as usize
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
