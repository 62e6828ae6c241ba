//! Operators drive an episode through the 10 Hz target interface, like a person with a
//! hand controller. The scripted operator has privileged access to the simulator state:
//! it plans waypoints from object poses and moves between them with minimum-jerk
//! profiles at varying speed, with correlated noise on the path, small pauses and
//! occasional re-grasps, so demonstrations from one initial state differ (paper Fig. 5).

use std::collections::VecDeque;

use nalgebra::{Isometry3, Translation3, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use crate::SimError;
use crate::kinematics::Arm;
use crate::tasks::{Episode, Outcome, Split, TaskName, episode_rng};

/// One 10 Hz command.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command {
    /// Gripper target, base frame.
    pub target: Isometry3<f64>,
    /// Gripper closed.
    pub closed: bool,
}

/// Anything that drives an episode.
pub trait Operator {
    /// The next command, or `None` when the operator considers the task done.
    fn next(&mut self, episode: &Episode) -> Option<Command>;
}

/// An operator that holds the gripper where it is, open (every task must fail).
pub struct HoldStill;

impl Operator for HoldStill {
    fn next(&mut self, episode: &Episode) -> Option<Command> {
        if episode.ticks >= 30 {
            return None;
        }
        let r = episode.world.robot();
        Some(Command {
            target: r.target(Arm::Right),
            closed: r.gripper_closed(Arm::Right),
        })
    }
}

/// A straight move (minimum jerk) to a pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Where it ends.
    pub to: Isometry3<f64>,
    /// Gripper during the move.
    pub closed: bool,
    /// Duration in ticks (at least 1).
    pub ticks: u32,
    /// Whether path noise applies (free-space moves; not the last centimetres of a grasp).
    pub noisy: bool,
}

/// Personal style of one demonstration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Style {
    /// Speed factor (1 = nominal).
    pub speed: f64,
    /// Standard deviation of the path noise (m).
    pub noise_m: f64,
    /// Probability of a short pause after a move.
    pub pause_probability: f64,
    /// Probability of a re-grasp where a task allows one.
    pub regrasp_probability: f64,
}

/// Nominal free-space speed (m/s) and turn rate (rad/s) of the scripted hand.
pub const NOMINAL_SPEED: f64 = 0.35;
const NOMINAL_TURN: f64 = 1.5;

impl Style {
    /// A random style.
    pub fn sample(rng: &mut Pcg64Mcg) -> Self {
        Self {
            speed: rng.random_range(0.85..1.2),
            noise_m: rng.random_range(0.002..0.006),
            pause_probability: rng.random_range(0.0..0.25),
            regrasp_probability: rng.random_range(0.0..0.15),
        }
    }

    /// A move from `from` to `to`, timed by distance and this style's speed.
    pub fn move_to(
        &self,
        from: &Isometry3<f64>,
        to: &Isometry3<f64>,
        closed: bool,
        speed_scale: f64,
        noisy: bool,
    ) -> Segment {
        let d = (to.translation.vector - from.translation.vector).norm();
        let a = from.rotation.angle_to(&to.rotation);
        let seconds = (d / (NOMINAL_SPEED * speed_scale)).max(a / NOMINAL_TURN) / self.speed;
        let ticks = ((seconds / 0.1).ceil() as u32).max(2);
        Segment {
            to: *to,
            closed,
            ticks,
            noisy,
        }
    }

    /// Stay at `at` for `ticks` ticks.
    pub fn hold(at: &Isometry3<f64>, closed: bool, ticks: u32) -> Segment {
        Segment {
            to: *at,
            closed,
            ticks: ticks.max(1),
            noisy: false,
        }
    }
}

fn gaussian(rng: &mut Pcg64Mcg) -> f64 {
    // Box-Muller from two uniforms (portable, no extra dependency).
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Task-specific planning: the next stage's segments from the episode state.
pub(crate) type Planner =
    fn(&Episode, usize, &Isometry3<f64>, &Style, &mut Pcg64Mcg) -> Option<Vec<Segment>>;

/// The scripted operator of a task.
pub struct ScriptedOperator {
    planner: Planner,
    style: Style,
    rng: Pcg64Mcg,
    stage: usize,
    queue: VecDeque<Segment>,
    current: Option<(Isometry3<f64>, Segment, u32)>,
    last: Option<Isometry3<f64>>,
    noise: Vector3<f64>,
}

impl ScriptedOperator {
    /// The scripted operator for `task`, its style drawn from `(task, split, seed)`.
    pub fn new(task: TaskName, split: Split, seed: u64) -> Result<Self, SimError> {
        let planner = crate::tasks::planner(task)
            .ok_or_else(|| SimError::Config(format!("task {task} has no scripted operator yet")))?;
        let mut rng = episode_rng(task, split, seed, 1);
        let style = Style::sample(&mut rng);
        Ok(Self {
            planner,
            style,
            rng,
            stage: 0,
            queue: VecDeque::new(),
            current: None,
            last: None,
            noise: Vector3::zeros(),
        })
    }

    /// This demonstration's style.
    pub fn style(&self) -> Style {
        self.style
    }
}

impl Operator for ScriptedOperator {
    fn next(&mut self, ep: &Episode) -> Option<Command> {
        let last = *self
            .last
            .get_or_insert_with(|| ep.world.robot().target(Arm::Right));
        if self.current.is_none() {
            if self.queue.is_empty() {
                let segments = (self.planner)(ep, self.stage, &last, &self.style, &mut self.rng)?;
                self.stage += 1;
                for s in segments {
                    self.queue.push_back(s);
                    if s.ticks > 1
                        && self
                            .rng
                            .random_bool(self.style.pause_probability.clamp(0.0, 1.0) / 3.0)
                    {
                        let pause = self.rng.random_range(1..=3);
                        self.queue.push_back(Style::hold(&s.to, s.closed, pause));
                    }
                }
            }
            let seg = self.queue.pop_front()?;
            self.current = Some((last, seg, 0));
        }
        let (from, seg, k) = self.current.as_mut()?;
        *k += 1;
        let tau = f64::from(*k) / f64::from(seg.ticks);
        let s = 10.0 * tau.powi(3) - 15.0 * tau.powi(4) + 6.0 * tau.powi(5);
        let p = from.translation.vector.lerp(&seg.to.translation.vector, s);
        let r = from.rotation.slerp(&seg.to.rotation, s);
        // Correlated (Ornstein-Uhlenbeck) noise, zero at the segment's ends.
        let a: f64 = (-0.1f64 / 0.4).exp();
        for i in 0..3 {
            self.noise[i] = a * self.noise[i]
                + self.style.noise_m * (1.0 - a * a).sqrt() * gaussian(&mut self.rng);
        }
        let bell = if seg.noisy {
            (std::f64::consts::PI * tau).sin()
        } else {
            0.0
        };
        let target = Isometry3::from_parts(Translation3::from(p + self.noise * bell), r);
        let closed = seg.closed;
        if *k >= seg.ticks {
            self.last = Some(seg.to);
            self.current = None;
        } else {
            self.last = Some(Isometry3::from_parts(Translation3::from(p), r));
        }
        Some(Command { target, closed })
    }
}

/// What a scripted demonstration produced.
#[derive(Clone, Debug)]
pub struct Demonstration {
    /// Commands sent, one per tick.
    pub commands: Vec<Command>,
    /// The success test's verdict.
    pub outcome: Outcome,
}

/// Runs `operator` on `episode` until it stops or the time limit, then evaluates.
pub fn run(episode: &mut Episode, operator: &mut dyn Operator) -> Result<Demonstration, SimError> {
    let mut commands = Vec::new();
    while !episode.timed_out() {
        let Some(c) = operator.next(episode) else {
            break;
        };
        episode.command(&c.target, c.closed)?;
        commands.push(c);
    }
    let outcome = episode.evaluate()?;
    Ok(Demonstration { commands, outcome })
}

/// One scripted demonstration of `(task, split, seed)`.
pub fn demonstrate(
    task: TaskName,
    split: Split,
    seed: u64,
) -> Result<(Episode, Demonstration), SimError> {
    let mut ep = Episode::new(task, split, seed)?;
    let mut op = ScriptedOperator::new(task, split, seed)?;
    let demo = run(&mut ep, &mut op)?;
    Ok((ep, demo))
}
