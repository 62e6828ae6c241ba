//! Privileged operators: the scripted demonstrator and test fixtures that read the
//! simulator to drive an episode through the 10 Hz target interface, as a person with a
//! hand controller would. The scripted operator plans waypoints from object poses and
//! moves between them with minimum-jerk profiles at varying speed, with correlated noise
//! on the path, small pauses and occasional re-grasps, so demonstrations from one initial
//! state differ (paper Fig. 5).
//!
//! A policy never implements [`PrivilegedOperator`]: it implements
//! [`crate::policy::Policy`], which receives an [`crate::observation::Observation`] only.

use std::collections::VecDeque;

use nalgebra::{Isometry3, Translation3, Vector3};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use crate::SimError;
use crate::kinematics::Arm;
use crate::motion::{Segment, Style, interpolate};
use crate::tasks::{Episode, Outcome, Split, TaskName, episode_rng};

/// One 10 Hz command.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Command {
    /// Gripper target, base frame.
    pub target: Isometry3<f64>,
    /// Gripper closed.
    pub closed: bool,
}

/// Something that drives an episode by reading the simulator itself: the scripted
/// demonstrator and test fixtures, never a policy. Its name says what it may see.
pub trait PrivilegedOperator {
    /// The next command, or `None` when the operator considers the task done.
    fn next(&mut self, episode: &Episode) -> Option<Command>;
}

/// An operator that holds the gripper where it is, as it is, for 3 s (every task must
/// fail).
pub struct HoldStill;

impl PrivilegedOperator for HoldStill {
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

fn gaussian(rng: &mut Pcg64Mcg) -> f64 {
    // Box-Muller from two uniforms (portable, no extra dependency).
    let u1: f64 = rng.random_range(f64::EPSILON..1.0);
    let u2: f64 = rng.random_range(0.0..1.0);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Ticks the scripted operator holds still when its task is done (0.5 s), with the
/// gripper as it was, before it ends the demonstration, as a person pauses before
/// stopping the recording. Without it a demonstration ends on its last motion (the
/// lift of a grasp, say), and a policy trained on them had never seen what to do once
/// the task was done: measured on grasping, it lifted the hammer, opened the gripper
/// at the top and went down to grasp again until the time limit (12 of 50 test
/// episodes ended holding the hammer).
pub const FINAL_HOLD_TICKS: u32 = 5;

/// The scripted operator of a task: privileged (it plans from object poses). Its whole
/// state, random generator included, serialises, so a demonstration can be paused and
/// resumed bit-identically ([`ScriptedOperator::snapshot`]).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct ScriptedOperator {
    task: TaskName,
    style: Style,
    rng: Pcg64Mcg,
    stage: usize,
    queue: VecDeque<Segment>,
    current: Option<(Isometry3<f64>, Segment, u32)>,
    last: Option<Isometry3<f64>>,
    /// The gripper command of the last tick.
    closed: Option<bool>,
    /// The final hold is queued: the next empty queue ends the demonstration.
    finished: bool,
    noise: Vector3<f64>,
    /// Standard deviation (m) of the disturbance added to every commanded target (0:
    /// none; see [`ScriptedOperator::disturbed`]).
    #[serde(default)]
    disturbance_m: f64,
    /// The disturbance's current offset.
    #[serde(default)]
    disturbance: Vector3<f64>,
    /// The disturbance's own random stream, so that a disturbed demonstration keeps the
    /// style, pauses and path noise of the undisturbed one of its seed.
    #[serde(default)]
    disturbance_rng: Option<Pcg64Mcg>,
    /// The target the last command meant, before the disturbance.
    #[serde(default)]
    intended: Option<Isometry3<f64>>,
    /// Which moves the disturbance acts on.
    #[serde(default)]
    disturbance_scope: DisturbanceScope,
}

/// Which moves of a demonstration its disturbance acts on
/// ([`ScriptedOperator::disturbed`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DisturbanceScope {
    /// Every move, the fine ones too.
    #[default]
    Everywhere,
    /// The free-space moves only, those with path noise ([`Segment::noisy`]): on a fine
    /// move (a grasp's last centimetres, a slide under a nail's head, an insertion) and
    /// a hold, the drift dies out, halving each tick, so the hand closes, slides and
    /// inserts where the undisturbed demonstration's did.
    FreeSpace,
}

impl DisturbanceScope {
    /// The names [`DisturbanceScope::parse`] accepts.
    pub const NAMES: [&'static str; 2] = ["everywhere", "free-space"];

    /// The scope called `name`.
    pub fn parse(name: &str) -> Result<Self, SimError> {
        match name {
            "everywhere" => Ok(Self::Everywhere),
            "free-space" => Ok(Self::FreeSpace),
            other => Err(SimError::Config(format!(
                "unknown disturbance scope {other:?} (one of: {})",
                Self::NAMES.join(", ")
            ))),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Everywhere => "everywhere",
            Self::FreeSpace => "free-space",
        }
    }
}

/// The most a demonstration's disturbance may be (m): [`ScriptedOperator::disturbed`]
/// checks its standard deviation against it.
pub const MAX_DISTURBANCE_M: f64 = 0.05;
/// Correlation time (s) of the disturbance: it drifts over a few ticks, as a policy's
/// error does, rather than jittering tick by tick.
const DISTURBANCE_TIME_S: f64 = 0.5;

impl ScriptedOperator {
    /// The scripted operator for `task`, its style drawn from `(task, split, seed)`.
    pub fn new(task: TaskName, split: Split, seed: u64) -> Self {
        let mut rng = episode_rng(task, split, seed, 1);
        let style = Style::sample(&mut rng);
        Self {
            task,
            style,
            rng,
            stage: 0,
            queue: VecDeque::new(),
            current: None,
            last: None,
            closed: None,
            finished: false,
            noise: Vector3::zeros(),
            disturbance_m: 0.0,
            disturbance: Vector3::zeros(),
            disturbance_rng: None,
            intended: None,
            disturbance_scope: DisturbanceScope::Everywhere,
        }
    }

    /// The scripted operator of `(task, split, seed)` whose commanded targets are moved
    /// off its path by a disturbance of `sigma_m` (an Ornstein-Uhlenbeck drift, standard
    /// deviation `sigma_m` on each axis, correlation time 0.5 s), while
    /// [`ScriptedOperator::intended`] says where it meant to go. The operator plans as
    /// before, from its own path, so each tick's intended target leads back from where
    /// the disturbance put the hand: a demonstration recorded with the intended targets
    /// as its controls shows how to recover from the errors a policy makes, which an
    /// undisturbed one never visits (DART, Laskey et al. 2017). Style, pauses and path
    /// noise are the undisturbed demonstration's: the disturbance draws from its own
    /// random stream. `scope` says which moves it acts on.
    pub fn disturbed(
        task: TaskName,
        split: Split,
        seed: u64,
        sigma_m: f64,
        scope: DisturbanceScope,
    ) -> Result<Self, SimError> {
        if !(0.0..=MAX_DISTURBANCE_M).contains(&sigma_m) {
            return Err(SimError::Config(format!(
                "a demonstration's disturbance must be between 0 and {MAX_DISTURBANCE_M} m, \
                 got {sigma_m}"
            )));
        }
        Ok(Self {
            disturbance_m: sigma_m,
            disturbance_scope: scope,
            disturbance_rng: (sigma_m > 0.0).then(|| episode_rng(task, split, seed, 2)),
            ..Self::new(task, split, seed)
        })
    }

    /// The target the last command meant when it was disturbed (`None` when it was
    /// not): the control a demonstration records for the tick.
    pub fn intended(&self) -> Option<Isometry3<f64>> {
        self.intended
    }

    /// The disturbance's standard deviation (m; 0 when undisturbed).
    pub fn disturbance_m(&self) -> f64 {
        self.disturbance_m
    }

    /// Which moves the disturbance acts on.
    pub fn disturbance_scope(&self) -> DisturbanceScope {
        self.disturbance_scope
    }

    /// This demonstration's style.
    pub fn style(&self) -> Style {
        self.style
    }

    /// The operator's whole state as bytes.
    pub fn snapshot(&self) -> Result<Vec<u8>, SimError> {
        bincode::serde::encode_to_vec(self, bincode::config::standard())
            .map_err(|e| SimError::Snapshot(format!("scripted operator: {e}")))
    }

    /// An operator from [`ScriptedOperator::snapshot`] bytes.
    pub fn restore(bytes: &[u8]) -> Result<Self, SimError> {
        bincode::serde::decode_from_slice(bytes, bincode::config::standard())
            .map(|(op, _)| op)
            .map_err(|e| SimError::Snapshot(format!("scripted operator: {e}")))
    }
}

impl PrivilegedOperator for ScriptedOperator {
    fn next(&mut self, ep: &Episode) -> Option<Command> {
        let last = *self
            .last
            .get_or_insert_with(|| ep.world.robot().target(Arm::Right));
        if self.current.is_none() {
            if self.queue.is_empty() {
                if self.finished {
                    return None;
                }
                let Some(segments) =
                    self.task
                        .task()
                        .plan(ep, self.stage, &last, &self.style, &mut self.rng)
                else {
                    self.finished = true;
                    let closed = self
                        .closed
                        .unwrap_or_else(|| ep.world.robot().gripper_closed(Arm::Right));
                    self.queue
                        .push_back(Style::hold(&last, closed, FINAL_HOLD_TICKS));
                    return self.next(ep);
                };
                self.stage += 1;
                for s in segments {
                    self.queue.push_back(s);
                    // No pause after a move that flows into the next.
                    if s.ticks > 1
                        && s.profile.ends_at_rest()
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
        let on_path = interpolate(from, &seg.to, seg.profile.progress(tau));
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
        let target = Isometry3::from_parts(
            Translation3::from(on_path.translation.vector + self.noise * bell),
            on_path.rotation,
        );
        let closed = seg.closed;
        let free_space = seg.noisy;
        self.closed = Some(closed);
        if *k >= seg.ticks {
            self.last = Some(seg.to);
            self.current = None;
        } else {
            self.last = Some(on_path);
        }
        let target = match self.disturbance_rng.as_mut() {
            Some(rng) => {
                let a: f64 = (-0.1 / DISTURBANCE_TIME_S).exp();
                let dies_out = self.disturbance_scope == DisturbanceScope::FreeSpace && !free_space;
                for i in 0..3 {
                    self.disturbance[i] = if dies_out {
                        0.5 * self.disturbance[i]
                    } else {
                        a * self.disturbance[i]
                            + self.disturbance_m * (1.0 - a * a).sqrt() * gaussian(rng)
                    };
                }
                self.intended = Some(target);
                Isometry3::from_parts(
                    Translation3::from(target.translation.vector + self.disturbance),
                    target.rotation,
                )
            }
            None => target,
        };
        Some(Command { target, closed })
    }
}

/// What a privileged operator's run produced.
#[derive(Clone, Debug)]
pub struct Demonstration {
    /// Commands sent, one per tick.
    pub commands: Vec<Command>,
    /// The success test's verdict.
    pub outcome: Outcome,
}

/// Runs `operator` on `episode` until it stops or the time limit, then judges.
pub fn run(
    episode: &mut Episode,
    operator: &mut dyn PrivilegedOperator,
) -> Result<Demonstration, SimError> {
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
    let mut op = ScriptedOperator::new(task, split, seed);
    let demo = run(&mut ep, &mut op)?;
    Ok((ep, demo))
}
