//! The policy side of the boundary that keeps every success rate honest: a [`Policy`]
//! receives an [`Observation`] and nothing else, and returns the 10 Hz control
//! `u_t = (omega, v, g)`; [`run_policy`] renders the observation from the world,
//! integrates the control into the next gripper target (through the same safety
//! governor a person's input passes) and lets the task's success test judge.
//!
//! A policy cannot read the simulator by construction: the trait's one method is given
//! an `&Observation`, which holds pixels and the robot's own gripper readings only.

use crate::SimError;
use crate::control::{Control, integrate_control};
use crate::kinematics::Arm;
use crate::observation::{Camera, Observation};
use crate::operator::Command;
use crate::tasks::{Episode, Outcome};

/// Anything that maps what the robot sees to what it does: a learned network, a person
/// replaying through the app, a test's fixed rule.
pub trait Policy {
    /// The control for this tick, from this tick's observation alone (and whatever the
    /// policy remembers of earlier ones).
    fn act(&mut self, observation: &Observation) -> Result<Control, SimError>;
}

/// A policy that never moves and keeps the gripper as it is (a floor every trained
/// policy must beat).
pub struct StandStill;

impl Policy for StandStill {
    fn act(&mut self, observation: &Observation) -> Result<Control, SimError> {
        Ok(Control {
            omega: nalgebra::Vector3::zeros(),
            v: nalgebra::Vector3::zeros(),
            g: if observation.gripper_closed() {
                1.0
            } else {
                0.0
            },
        })
    }
}

impl Episode {
    /// The observation of this tick: the head camera's frame of the world as it is now,
    /// the right gripper's point history and its open/closed state.
    pub fn observe(&self, camera: &mut dyn Camera) -> Result<Observation, SimError> {
        let frame = camera.capture(&self.world.scene())?;
        let robot = self.world.robot();
        Observation::new(
            self.ticks,
            frame,
            &robot.gripper_point_history(Arm::Right),
            robot.gripper_closed(Arm::Right),
        )
    }
}

/// A policy's closed-loop run.
#[derive(Clone, Debug)]
pub struct Rollout {
    /// The control of every tick.
    pub controls: Vec<Control>,
    /// The command each control was integrated into.
    pub commands: Vec<Command>,
    /// The success test's verdict.
    pub outcome: Outcome,
}

/// Runs `policy` on `episode` until the time limit: every 100 ms it observes through
/// `camera`, acts, and the control moves the gripper target; then the task judges.
/// A control that is not finite is an error naming the tick.
pub fn run_policy(
    episode: &mut Episode,
    policy: &mut dyn Policy,
    camera: &mut dyn Camera,
) -> Result<Rollout, SimError> {
    let mut controls = Vec::new();
    let mut commands = Vec::new();
    while !episode.timed_out() {
        let observation = episode.observe(camera)?;
        let u = policy.act(&observation)?;
        if !u.to_array().iter().all(|x| x.is_finite()) {
            return Err(SimError::Policy {
                tick: episode.ticks,
                msg: format!("control {:?} is not finite", u.to_array()),
            });
        }
        // From the target the governor let through: a clamped command does not wind up.
        let (target, closed) = integrate_control(&episode.world.robot().target(Arm::Right), &u);
        episode.command(&target, closed)?;
        controls.push(u);
        commands.push(Command { target, closed });
    }
    let outcome = episode.evaluate()?;
    Ok(Rollout {
        controls,
        commands,
        outcome,
    })
}
