//! `vril bench ...`: benchmarks that print a readable report and JSON, with the machine.

use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;
use vril_sim::{Arm, StepProfile, World, WorldConfig};

use crate::machine::Machine;

/// One measured scene.
#[derive(Clone, Debug, Serialize)]
pub struct SimScene {
    /// Scene name.
    pub name: String,
    /// Loose objects besides robot and table.
    pub objects: usize,
    /// Simulated seconds run.
    pub simulated_s: f64,
    /// Wall seconds for them.
    pub wall_s: f64,
    /// Real-time factor: simulated / wall time.
    pub rtf: f64,
    /// Wall milliseconds per simulated second.
    pub wall_ms_per_simulated_s: f64,
    /// Microseconds per 1 kHz step in the controller (sense + torques).
    pub controller_us_per_step: f64,
    /// Microseconds per 1 kHz step in rapier.
    pub physics_us_per_step: f64,
}

/// Result of `vril bench sim`.
#[derive(Clone, Debug, Serialize)]
pub struct SimBench {
    /// Real-time factor with one object.
    pub rtf_one_object: f64,
    /// Real-time factor with one hundred loose objects.
    pub rtf_hundred_objects: f64,
    /// Real-time factor with one object and the left arm parked (tasks that use only the
    /// right arm).
    pub rtf_one_object_left_arm_parked: f64,
    /// Per-scene detail.
    pub scenes: Vec<SimScene>,
    /// Physics rate.
    pub physics_hz: u32,
    /// Threads used by the simulation.
    pub threads: usize,
    /// The host.
    pub machine: Machine,
}

fn run_scene(
    name: &str,
    objects: usize,
    left_arm_active: bool,
    seconds: f64,
    progress: bool,
) -> Result<SimScene, vril_sim::SimError> {
    let mut config = WorldConfig {
        seed: 1,
        ..WorldConfig::default()
    };
    config.robot.left_arm_active = left_arm_active;
    let mut world = World::new(config)?;
    if objects == 1 {
        let top = world.table_height();
        world.add_box(
            "cube",
            Vector3::repeat(0.02),
            &Isometry3::translation(0.7, 0.1, top + 0.02),
            0.1,
            0.8,
            [0.9, 0.2, 0.2, 1.0],
        );
    } else {
        world.scatter_boxes(objects);
    }
    let ticks = (seconds * 10.0).round() as u64;
    let bar = if progress {
        ProgressBar::new(ticks)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{msg:>24} [{bar:30}] {pos}/{len} ticks ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(name.to_owned());
    let mut profile = StepProfile::default();
    let start = Instant::now();
    for k in 0..ticks {
        // The operator sweeps the gripper over the table, so the controller works.
        let s = k as f64 * 0.1;
        let target = Isometry3::from_parts(
            Translation3::new(
                0.58 + 0.08 * (0.9 * s).sin(),
                -0.25 + 0.12 * (0.6 * s).sin(),
                0.9,
            ),
            UnitQuaternion::from_euler_angles(0.0, 1.4, 0.3 * (0.5 * s).sin()),
        );
        world.robot_mut().set_target(Arm::Right, &target, false)?;
        for _ in 0..world.robot().steps_per_tick() {
            world.step_physics_profiled(&mut profile);
        }
        bar.inc(1);
    }
    let wall_s = start.elapsed().as_secs_f64();
    bar.finish_and_clear();
    let simulated_s = world.time_s();
    let steps = profile.steps.max(1) as f64;
    Ok(SimScene {
        name: name.to_owned(),
        objects,
        simulated_s,
        wall_s,
        rtf: simulated_s / wall_s,
        wall_ms_per_simulated_s: wall_s * 1000.0 / simulated_s,
        controller_us_per_step: profile.controller_s * 1e6 / steps,
        physics_us_per_step: profile.physics_s * 1e6 / steps,
    })
}

/// Measures the real-time factor of physics + controller at 1 kHz on one thread.
pub fn sim(seconds: f64, progress: bool) -> Result<SimBench, vril_sim::SimError> {
    let one = run_scene("robot + table + 1 object", 1, true, seconds, progress)?;
    let hundred = run_scene("robot + table + 100 objects", 100, true, seconds, progress)?;
    let parked = run_scene("1 object, left arm parked", 1, false, seconds, progress)?;
    Ok(SimBench {
        rtf_one_object: one.rtf,
        rtf_hundred_objects: hundred.rtf,
        rtf_one_object_left_arm_parked: parked.rtf,
        scenes: vec![one, hundred, parked],
        physics_hz: WorldConfig::default().physics_hz,
        threads: 1,
        machine: Machine::detect(),
    })
}

impl SimBench {
    /// The human-readable report.
    pub fn report(&self) -> String {
        let mut s = format!(
            "vril bench sim — {} Hz physics + controller, {} thread\n",
            self.physics_hz, self.threads
        );
        s += &format!("machine: {}\n", self.machine.line());
        for sc in &self.scenes {
            s += &format!(
                "{:<28} {:>6.1}x real time  {:>7.1} ms per simulated second  (controller {:.1} us + rapier {:.1} us per step)\n",
                sc.name,
                sc.rtf,
                sc.wall_ms_per_simulated_s,
                sc.controller_us_per_step,
                sc.physics_us_per_step
            );
        }
        s
    }
}

/// One task's figures in `vril bench tasks`.
#[derive(Clone, Debug, Serialize)]
pub struct TaskFigures {
    /// Scripted episodes (train split) per wall second, physics and operator only.
    pub episodes_per_second: f64,
    /// Episodes run.
    pub episodes: u64,
    /// Success rate of those episodes.
    pub success_rate: f64,
    /// Mean demonstration length (10 Hz ticks).
    pub mean_length_ticks: f64,
    /// Table I's mean length for the task.
    pub table_i_length: u32,
}

/// Result of `vril bench tasks`.
#[derive(Clone, Debug, Serialize)]
pub struct TasksBench {
    /// Per task, by command-line name.
    pub tasks: std::collections::BTreeMap<String, TaskFigures>,
    /// Threads used.
    pub threads: usize,
    /// The host.
    pub machine: Machine,
}

/// Scripted episodes per second for each implemented task (one thread, physics only:
/// nothing is rendered or recorded).
pub fn tasks(
    episodes: u64,
    only: Option<vril_sim::tasks::TaskName>,
    progress: bool,
) -> Result<TasksBench, vril_sim::SimError> {
    use vril_sim::tasks::{Split, TaskName};
    let chosen: Vec<TaskName> = TaskName::ALL
        .into_iter()
        .filter(|t| only.is_none_or(|o| o == *t))
        .collect();
    let runnable = chosen;
    let bar = if progress {
        ProgressBar::new(runnable.len() as u64 * episodes)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{msg:>18} [{bar:30}] {pos}/{len} episodes ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    let mut out = std::collections::BTreeMap::new();
    for task in &runnable {
        bar.set_message(task.as_str());
        let start = Instant::now();
        let (mut ok, mut ticks) = (0u64, 0usize);
        for seed in 0..episodes {
            let (_, demo) = vril_sim::operator::demonstrate(*task, Split::Train, seed)?;
            ok += u64::from(demo.outcome.success);
            ticks += demo.commands.len();
            bar.inc(1);
        }
        let wall = start.elapsed().as_secs_f64();
        out.insert(
            task.as_str().to_owned(),
            TaskFigures {
                episodes_per_second: episodes as f64 / wall,
                episodes,
                success_rate: ok as f64 / episodes.max(1) as f64,
                mean_length_ticks: ticks as f64 / episodes.max(1) as f64,
                table_i_length: task.info().table_i_length,
            },
        );
    }
    bar.finish_and_clear();
    Ok(TasksBench {
        tasks: out,
        threads: 1,
        machine: Machine::detect(),
    })
}

impl TasksBench {
    /// The human-readable report.
    pub fn report(&self) -> String {
        let mut s = format!(
            "vril bench tasks — scripted episodes, physics only, {} thread\n",
            self.threads
        );
        s += &format!("machine: {}\n", self.machine.line());
        for (name, f) in &self.tasks {
            s += &format!(
                "{name:<16} {:>6.2} episodes/s  success {:>5.1} %  mean length {:>5.1} ticks (Table I {})\n",
                f.episodes_per_second,
                f.success_rate * 100.0,
                f.mean_length_ticks,
                f.table_i_length
            );
        }
        s
    }
}
