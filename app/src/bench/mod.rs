//! `vril bench ...`: benchmarks that print a readable report and JSON, with the machine.
//! This module holds `vril bench sim` and `vril bench tasks`; the others are its
//! submodules, one per command.

pub mod app;
pub mod learn;
pub mod record;
pub mod render;

use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use vril_sim::rapier3d::prelude::ColliderHandle;
use vril_sim::{Arm, StepProfile, World, WorldConfig};

use crate::machine::Machine;

/// One measured scene.
#[derive(Clone, Debug, Serialize)]
pub struct SimScene {
    /// Scene name.
    pub name: String,
    /// Loose objects besides robot and table.
    pub objects: usize,
    /// Whether the left arm is simulated (false: parked as fixed colliders, as tasks that
    /// use only the right arm have it).
    pub left_arm_active: bool,
    /// Simulated seconds run.
    pub simulated_s: f64,
    /// Wall seconds for them (physics steps only, not the measurements below).
    pub wall_s: f64,
    /// Real-time factor: simulated / wall time.
    pub rtf: f64,
    /// Wall milliseconds per simulated second.
    pub wall_ms_per_simulated_s: f64,
    /// Microseconds per 1 kHz step in the controller (sense + torques).
    pub controller_us_per_step: f64,
    /// Microseconds per 1 kHz step in rapier.
    pub physics_us_per_step: f64,
    /// RMS distance between the right gripper's tool point and its target at the end of
    /// each 10 Hz tick, after the first second (mm).
    pub tracking_rms_mm: f64,
    /// Largest such distance (mm).
    pub tracking_max_mm: f64,
    /// Ticks at whose end a robot collider touched a loose object.
    pub ticks_in_contact: u64,
    /// Ticks measured.
    pub ticks: u64,
    /// Most loose objects touching the robot at the end of one tick.
    pub max_objects_in_contact: usize,
    /// Loose objects the robot touched at least once.
    pub objects_touched: usize,
    /// Loose objects that ended more than 1 cm from where they started.
    pub objects_moved: usize,
    /// Threads that used CPU time while the scene ran (measured, `/proc/self/task`).
    pub threads: usize,
    /// CPU seconds of all threads per wall second of the run (1.0 = one core busy).
    pub cpu_per_wall: f64,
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
    /// Real-time factor of rapier alone on a bare 7-link chain with one box (the floor).
    pub rtf_bare_chain: f64,
    /// How many bare chains one step of the robot (one object, both arms) costs.
    pub robot_cost_in_bare_chains: f64,
    /// The floor's detail.
    pub bare_chain: vril_sim::floor::BareChain,
    /// Per-scene detail.
    pub scenes: Vec<SimScene>,
    /// Physics rate.
    pub physics_hz: u32,
    /// Threads that used CPU time while the scenes ran, measured (the most of any scene;
    /// rapier is built without its `parallel` feature, so the physics runs on the
    /// calling thread).
    pub threads: usize,
    /// Whether `threads` was measured (false where `/proc/self/task` is unreadable: then
    /// it is the one calling thread).
    pub threads_measured: bool,
    /// The host.
    pub machine: Machine,
}

fn run_scene(
    name: &str,
    objects: usize,
    left_arm_active: bool,
    seconds: f64,
    progress: bool,
) -> Result<(SimScene, bool), vril_sim::SimError> {
    let mut config = WorldConfig {
        seed: 1,
        ..WorldConfig::default()
    };
    config.robot.left_arm_active = left_arm_active;
    let mut world = World::new(config)?;
    if world.robot().arm_active(Arm::Left) != left_arm_active {
        return Err(vril_sim::SimError::Config(format!(
            "{name}: left arm active = {}, asked for {left_arm_active}",
            world.robot().arm_active(Arm::Left)
        )));
    }
    let top = world.table_height();
    let loose = if objects == 1 {
        vec![vril_sim::floor::add_cube(&mut world)]
    } else {
        vril_sim::floor::place_boxes(&mut world, objects)
    };
    let robot_colliders: Vec<ColliderHandle> = world
        .robot()
        .link_bodies()
        .iter()
        .filter_map(|&b| world.physics().bodies.get(b))
        .flat_map(|b| b.colliders().iter().copied())
        .collect();
    let start_poses: Vec<_> = loose.iter().map(|&o| world.object_pose(o)).collect();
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
    let (mut sq, mut worst, mut measured) = (0.0, 0.0f64, 0u64);
    let (mut ticks_in_contact, mut max_in_contact) = (0u64, 0usize);
    let mut touched = vec![false; loose.len()];
    let mut wall_s = 0.0;
    let cpu_before = crate::machine::thread_cpu_ticks();
    let run_start = Instant::now();
    for k in 0..ticks {
        let target = vril_sim::floor::sweep_target(k, top);
        world.robot_mut().set_target(Arm::Right, &target, true)?;
        let start = Instant::now();
        for _ in 0..world.robot().steps_per_tick() {
            world.step_physics_profiled(&mut profile);
        }
        wall_s += start.elapsed().as_secs_f64();
        // Measured outside the timed steps: the error to the accepted target (the
        // governor's), and which loose objects the robot touches.
        if k >= 10 {
            let accepted = world.robot().target(Arm::Right).translation.vector;
            let d = (world.robot().tool_pose(Arm::Right).translation.vector - accepted).norm();
            sq += d * d;
            worst = worst.max(d);
            measured += 1;
        }
        let mut in_contact = 0;
        for (i, &o) in loose.iter().enumerate() {
            if world.touching(o, &robot_colliders) {
                touched[i] = true;
                in_contact += 1;
            }
        }
        ticks_in_contact += u64::from(in_contact > 0);
        max_in_contact = max_in_contact.max(in_contact);
        bar.inc(1);
    }
    let run_wall_s = run_start.elapsed().as_secs_f64();
    let cpu_after = crate::machine::thread_cpu_ticks();
    bar.finish_and_clear();
    let (threads, cpu_s, threads_measured) = match (cpu_before, cpu_after) {
        (Some(b), Some(a)) => {
            let (n, cpu) = crate::machine::busy_threads(&b, &a);
            (n.max(1), cpu, true)
        }
        _ => (1, run_wall_s, false),
    };
    let objects_moved = loose
        .iter()
        .zip(&start_poses)
        .filter(|(o, p0)| match (world.object_pose(**o), **p0) {
            (Some(p1), Some(p0)) => (p1.translation.vector - p0.translation.vector).norm() > 0.01,
            _ => false,
        })
        .count();
    let simulated_s = world.time_s();
    let steps = profile.steps.max(1) as f64;
    let scene = SimScene {
        name: name.to_owned(),
        objects,
        left_arm_active,
        simulated_s,
        wall_s,
        rtf: simulated_s / wall_s,
        wall_ms_per_simulated_s: wall_s * 1000.0 / simulated_s,
        controller_us_per_step: profile.controller_s * 1e6 / steps,
        physics_us_per_step: profile.physics_s * 1e6 / steps,
        tracking_rms_mm: (sq / measured.max(1) as f64).sqrt() * 1000.0,
        tracking_max_mm: worst * 1000.0,
        ticks_in_contact,
        ticks,
        max_objects_in_contact: max_in_contact,
        objects_touched: touched.iter().filter(|t| **t).count(),
        objects_moved,
        threads,
        cpu_per_wall: cpu_s / run_wall_s,
    };
    Ok((scene, threads_measured))
}

/// Measures the real-time factor of physics + controller at 1 kHz, with the tracking
/// error and the contacts of a sweep through the objects, against rapier's floor on a
/// bare chain in the same run.
pub fn sim(seconds: f64, progress: bool) -> Result<SimBench, vril_sim::SimError> {
    let floor = vril_sim::floor::bare_chain(seconds);
    let (one, m1) = run_scene("robot + table + 1 object", 1, true, seconds, progress)?;
    let (hundred, m2) = run_scene("robot + table + 100 objects", 100, true, seconds, progress)?;
    let (parked, m3) = run_scene("1 object, left arm parked", 1, false, seconds, progress)?;
    let threads = one.threads.max(hundred.threads).max(parked.threads);
    Ok(SimBench {
        rtf_one_object: one.rtf,
        rtf_hundred_objects: hundred.rtf,
        rtf_one_object_left_arm_parked: parked.rtf,
        rtf_bare_chain: floor.rtf,
        robot_cost_in_bare_chains: floor.rtf / one.rtf,
        bare_chain: floor,
        scenes: vec![one, hundred, parked],
        physics_hz: WorldConfig::default().physics_hz,
        threads,
        threads_measured: m1 && m2 && m3,
        machine: Machine::detect(),
    })
}

impl SimBench {
    /// The human-readable report.
    pub fn report(&self) -> String {
        let mut s = format!(
            "vril bench sim — {} Hz physics + controller, {} thread{} ({})\n",
            self.physics_hz,
            self.threads,
            if self.threads == 1 { "" } else { "s" },
            if self.threads_measured {
                "measured"
            } else {
                "not measured"
            }
        );
        s += &format!("machine: {}\n", self.machine.line());
        s += &format!(
            "{:<28} {:>6.1}x real time  ({:.1} us per step{}); the robot costs {:.1} of them\n",
            "floor: rapier, bare chain",
            self.bare_chain.rtf,
            self.bare_chain.us_per_step,
            if self.bare_chain.touched_box {
                ", touching the box"
            } else {
                ""
            },
            self.robot_cost_in_bare_chains
        );
        for sc in &self.scenes {
            s += &format!(
                "{:<28} {:>6.1}x real time  {:>7.1} ms per simulated second  (controller {:.1} us + rapier {:.1} us per step)\n",
                sc.name,
                sc.rtf,
                sc.wall_ms_per_simulated_s,
                sc.controller_us_per_step,
                sc.physics_us_per_step
            );
            s += &format!(
                "{:<28} tracking RMS {:.1} mm, max {:.1} mm; in contact {}/{} ticks, {} of {} objects touched, {} moved; left arm {}\n",
                "",
                sc.tracking_rms_mm,
                sc.tracking_max_mm,
                sc.ticks_in_contact,
                sc.ticks,
                sc.objects_touched,
                sc.objects,
                sc.objects_moved,
                if sc.left_arm_active {
                    "active"
                } else {
                    "parked"
                }
            );
        }
        s
    }
}

/// One task's figures in `vril bench tasks`.
#[derive(Clone, Debug, Serialize)]
pub struct TaskFigures {
    /// Scripted episodes (train split) per wall second on one core, physics and operator
    /// only.
    pub episodes_per_second: f64,
    /// The same episodes spread over `jobs` threads (each its own interleaved share of
    /// the seeds), per wall second.
    pub episodes_per_second_all_jobs: f64,
    /// Whether those runs gave exactly the verdicts and lengths of the one-core run.
    pub all_jobs_identical: bool,
    /// Episodes run.
    pub episodes: u64,
    /// Success rate of those episodes.
    pub success_rate: f64,
    /// Success rate over as many episodes of the test split (seeds 0..episodes).
    pub test_success_rate: f64,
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
    /// Threads of the one-core figures (1).
    pub threads: usize,
    /// Threads of the all-jobs figures.
    pub jobs: usize,
    /// The host.
    pub machine: Machine,
}

/// `(success, ticks)` of the scripted train episodes of `seeds`, run on `jobs` threads,
/// each taking every `jobs`-th seed; in seed order.
fn scripted_in_parallel(
    task: vril_sim::tasks::TaskName,
    seeds: &[u64],
    jobs: usize,
) -> Result<Vec<(bool, usize)>, vril_sim::SimError> {
    let jobs = jobs.max(1);
    /// One thread's `(index, success, ticks)` of its seeds.
    type Share = Result<Vec<(usize, bool, usize)>, vril_sim::SimError>;
    let shares: Vec<Share> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..jobs)
            .map(|j| {
                s.spawn(move || {
                    let mut out = Vec::new();
                    for (i, &seed) in seeds.iter().enumerate().skip(j).step_by(jobs) {
                        let (_, demo) = vril_sim::operator::demonstrate(
                            task,
                            vril_sim::tasks::Split::Train,
                            seed,
                        )?;
                        out.push((i, demo.outcome.success, demo.commands.len()));
                    }
                    Ok(out)
                })
            })
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(vril_sim::SimError::Config(
                        "a benchmark thread panicked".into(),
                    ))
                })
            })
            .collect()
    });
    let mut all = Vec::new();
    for share in shares {
        all.extend(share?);
    }
    all.sort_by_key(|r| r.0);
    Ok(all.into_iter().map(|(_, ok, ticks)| (ok, ticks)).collect())
}

/// Scripted episodes per second for each implemented task, on one thread and on `jobs`
/// (physics only: nothing is rendered or recorded).
pub fn tasks(
    episodes: u64,
    only: Option<vril_sim::tasks::TaskName>,
    jobs: usize,
    progress: bool,
) -> Result<TasksBench, vril_sim::SimError> {
    use vril_sim::tasks::{Split, TaskName};
    let chosen: Vec<TaskName> = TaskName::ALL
        .into_iter()
        .filter(|t| only.is_none_or(|o| o == *t))
        .collect();
    let runnable = chosen;
    let bar = if progress {
        ProgressBar::new(runnable.len() as u64 * episodes * 3)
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
        let mut one_core = Vec::new();
        for seed in 0..episodes {
            let (_, demo) = vril_sim::operator::demonstrate(*task, Split::Train, seed)?;
            ok += u64::from(demo.outcome.success);
            ticks += demo.commands.len();
            one_core.push((demo.outcome.success, demo.commands.len()));
            bar.inc(1);
        }
        let wall = start.elapsed().as_secs_f64();
        let seeds: Vec<u64> = (0..episodes).collect();
        let start = Instant::now();
        let spread = scripted_in_parallel(*task, &seeds, jobs)?;
        let wall_all = start.elapsed().as_secs_f64();
        bar.inc(episodes);
        let mut test_ok = 0u64;
        for seed in 0..episodes {
            let (_, demo) = vril_sim::operator::demonstrate(*task, Split::Test, seed)?;
            test_ok += u64::from(demo.outcome.success);
            bar.inc(1);
        }
        out.insert(
            task.as_str().to_owned(),
            TaskFigures {
                episodes_per_second: episodes as f64 / wall,
                episodes_per_second_all_jobs: episodes as f64 / wall_all,
                all_jobs_identical: spread == one_core,
                episodes,
                success_rate: ok as f64 / episodes.max(1) as f64,
                test_success_rate: test_ok as f64 / episodes.max(1) as f64,
                mean_length_ticks: ticks as f64 / episodes.max(1) as f64,
                table_i_length: task.info().table_i_length,
            },
        );
    }
    bar.finish_and_clear();
    Ok(TasksBench {
        tasks: out,
        threads: 1,
        jobs,
        machine: Machine::detect(),
    })
}

impl TasksBench {
    /// The human-readable report.
    pub fn report(&self) -> String {
        let mut s = format!(
            "vril bench tasks — scripted episodes, physics only, on {} thread and on {}\n",
            self.threads, self.jobs
        );
        s += &format!("machine: {}\n", self.machine.line());
        for (name, f) in &self.tasks {
            s += &format!(
                "{name:<16} {:>6.2} episodes/s ({:>6.2} on {} threads{})  success train {:>5.1} % test {:>5.1} % ({} each)  mean length {:>5.1} ticks (Table I {})\n",
                f.episodes_per_second,
                f.episodes_per_second_all_jobs,
                self.jobs,
                if f.all_jobs_identical {
                    ", same verdicts"
                } else {
                    ", VERDICTS DIFFER"
                },
                f.success_rate * 100.0,
                f.test_success_rate * 100.0,
                f.episodes,
                f.mean_length_ticks,
                f.table_i_length
            );
        }
        s
    }
}

/// The benchmarks.
#[derive(clap::Subcommand)]
pub enum BenchArea {
    /// Real-time factor of physics + controller at 1 kHz, tracking error and contacts
    /// per scene, with the threads measured.
    Sim {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Simulated seconds per scene.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
    },
    /// Scripted episodes per second per task (physics only), with train and test
    /// success (the same number of seeds of each split) and length.
    Tasks {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Episodes per task.
        #[arg(long, default_value_t = 5)]
        episodes: u64,
        /// Only this task (kebab-case name, see `vril tasks`).
        #[arg(long)]
        task: Option<String>,
        /// Threads of the all-cores figures (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Episode files: samples written and read per second, bytes per demonstration minute.
    Record {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Episodes recorded.
        #[arg(long, default_value_t = 5)]
        episodes: u64,
        /// The task recorded.
        #[arg(long, default_value = "reaching")]
        task: String,
    },
    /// The policy network: Adam step at batch 64 and batch-1 inference for the paper and
    /// small configurations, against the PyTorch peer when `torch` imports
    /// (VRIL_TORCH_PYTHON picks the interpreter).
    Learn {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Timed training steps per configuration (median reported).
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Skip the PyTorch peer.
        #[arg(long)]
        no_torch: bool,
        /// Compute device measured: flex (CPU), or wgpu in a build with `--features wgpu`.
        #[arg(long, default_value = "flex")]
        device: String,
    },
    /// The desktop teleoperation loop at 1280x720 with physics running and a moving
    /// hand: frame time, physics real-time factor, input-to-target latency (needs a
    /// display; Xvfb does).
    App {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Frames drawn.
        #[arg(long, default_value_t = 200)]
        frames: u64,
        /// The task shown.
        #[arg(long, default_value = "reaching")]
        task: String,
        /// A trained model to time the replay with (default: a policy that stands still).
        #[arg(long)]
        policy: Option<std::path::PathBuf>,
    },
    /// Head camera, operator view and stereo pair timings, and the surface's hole fraction.
    Render {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Timed frames per figure (median reported).
        #[arg(long, default_value_t = 10)]
        frames: usize,
    },
}

/// Benchmarks; each prints a readable report, or JSON with --json.
#[derive(clap::Args)]
pub struct BenchCli {
    /// Which benchmark.
    #[command(subcommand)]
    pub area: BenchArea,
}

impl BenchCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            Self {
                area:
                    BenchArea::Tasks {
                        json,
                        episodes,
                        task,
                        jobs,
                    },
            } => {
                if !(1..=10_000).contains(&episodes) {
                    anyhow::bail!("--episodes must be between 1 and 10000, got {episodes}");
                }
                let only = task
                    .map(|t| t.parse::<vril_sim::tasks::TaskName>())
                    .transpose()?;
                let result = tasks(episodes, only, crate::cli::default_jobs(jobs)?, !json)
                    .context("running the tasks benchmark")?;
                crate::cli::print_result(json, &result.report(), &result)?;
            }
            Self {
                area: BenchArea::Sim { json, seconds },
            } => {
                if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
                    anyhow::bail!("--seconds must be between 0 and 3600, got {seconds}");
                }
                let result = sim(seconds, !json).context("running the sim benchmark")?;
                crate::cli::print_result(json, &result.report(), &result)?;
            }
            Self {
                area:
                    BenchArea::Record {
                        json,
                        episodes,
                        task,
                    },
            } => {
                if !(1..=1000).contains(&episodes) {
                    anyhow::bail!("--episodes must be between 1 and 1000, got {episodes}");
                }
                let result = record::record(task.parse()?, episodes)
                    .context("running the record benchmark")?;
                crate::cli::print_result(json, &result.report(), &result)?;
            }
            Self {
                area:
                    BenchArea::Learn {
                        json,
                        steps,
                        no_torch,
                        device,
                    },
            } => {
                if !(1..=1000).contains(&steps) {
                    anyhow::bail!("--steps must be between 1 and 1000, got {steps}");
                }
                let result = learn::learn(steps, !no_torch, &device)
                    .context("running the learn benchmark")?;
                crate::cli::print_result(json, &result.report(), &result)?;
            }
            Self {
                area:
                    BenchArea::App {
                        json,
                        frames,
                        task,
                        policy,
                    },
            } => {
                if !(20..=100_000).contains(&frames) {
                    anyhow::bail!("--frames must be between 20 and 100000, got {frames}");
                }
                let result = app::app(frames, task.parse()?, policy.as_deref())
                    .context("running the desktop loop benchmark")?;
                crate::cli::print_result(json, &result.report(), &result)?;
            }
            Self {
                area: BenchArea::Render { json, frames },
            } => {
                if !(1..=10_000).contains(&frames) {
                    anyhow::bail!("--frames must be between 1 and 10000, got {frames}");
                }
                let result = render::render(frames).context("running the render benchmark")?;
                crate::cli::print_result(json, &result.report(), &result)?;
            }
        }
        Ok(())
    }
}
