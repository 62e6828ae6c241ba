//! `vril demo`: the scripted operator demonstrates a task, the renderer draws what the
//! head camera sees (with the structured-light noise model on), and every episode is
//! written as an MCAP file into a dataset. Only successes are kept (failures are counted
//! and, with `keep_failures`, kept in `failures/`). Resumable: run the same command again
//! after a crash and it completes the dataset. `jobs` runs episodes in parallel and
//! gives the files `jobs = 1` gives, byte for byte.

use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use vril_learn::dataset::{Dataset, OpenReport};
use vril_learn::episode::EpisodeOutcome;
use vril_learn::labels::ObjectHandling;
use vril_render::{Gpu, GpuConfig, PolicyCamera, SensorNoise};
use vril_sim::observation::Camera as _;
use vril_sim::operator::{Command, PrivilegedOperator, ScriptedOperator};
use vril_sim::policy::Policy;
use vril_sim::tasks::{Episode, Split, TaskName};
use vril_sim::{Arm, integrate_control};

use crate::recorder::{self, HD_HEIGHT, HD_WIDTH, Operator, Recording};

/// What `vril demo` does.
#[derive(Clone, serde::Serialize)]
pub struct DemoConfig {
    /// The task.
    pub task: TaskName,
    /// The split initial states come from.
    pub split: Split,
    /// The first seed tried.
    pub first_seed: u64,
    /// Successful demonstrations wanted in the dataset.
    pub episodes: u64,
    /// Dataset directory.
    pub out: PathBuf,
    /// Episodes run at once.
    pub jobs: usize,
    /// Depth through the structured-light noise model.
    pub noise: bool,
    /// Keep failed demonstrations in `failures/`.
    pub keep_failures: bool,
    /// Also record the Carmine's full 640x480 frames at 30 Hz (`/camera_hd/...`).
    pub hd_camera: bool,
    /// Stream every tick to Rerun while recording.
    #[serde(skip)]
    pub rerun: Option<rerun::RecordingStream>,
}

/// What `vril demo` did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct DemoSummary {
    /// The task.
    pub task: String,
    /// Episodes in the dataset now.
    pub episodes: usize,
    /// Episodes recorded by this run.
    pub recorded: u64,
    /// Failed demonstrations this run (not in the dataset).
    pub failures: u64,
    /// Total demonstration minutes in the dataset.
    pub total_minutes: f64,
    /// Mean episode length in the dataset (10 Hz ticks).
    pub mean_length_ticks: f64,
    /// Table I's mean length for the task.
    pub table_i_length: u32,
    /// What opening the dataset found.
    pub opened: OpenReport,
    /// The dataset directory.
    pub dir: String,
}

impl DemoSummary {
    /// A Table-I-style report.
    pub fn report(&self) -> String {
        let mut s = String::new();
        if !self.opened.is_clean() {
            let o = &self.opened;
            s += &format!(
                "dataset repaired on open: partial files moved to partial/: {:?}; finished files added: {:?}; missing entries dropped: {:?}; unfinished work discarded: {:?}; unreadable files ignored: {:?}\n",
                o.moved_partials, o.added, o.dropped, o.discarded, o.unreadable
            );
        }
        s += &format!(
            "{:<16} {:>8} {:>8} {:>12} {:>10}\n",
            "task", "demos", "minutes", "mean length", "Table I"
        );
        s += &format!(
            "{:<16} {:>8} {:>8.2} {:>9.1} tk {:>7} tk\n",
            self.task,
            self.episodes,
            self.total_minutes,
            self.mean_length_ticks,
            self.table_i_length
        );
        s += &format!(
            "this run: {} recorded, {} failed demonstrations not kept; dataset {}\n",
            self.recorded, self.failures, self.dir
        );
        s
    }
}

/// How the task's object moves, for the inferred-position label (appendix B: pushing,
/// grasp-and-place and grasp-drop-push).
pub fn object_handling(task: TaskName) -> Option<ObjectHandling> {
    match task {
        // Fingertips' front 2 cm ahead of the tool point; a pushed 6.4 x 3.2 cm brick
        // turns its long axis along the push, so its centre is 3.2 cm beyond; the tool
        // point 2.8 cm above the table, the brick's centre 1.2 cm.
        TaskName::Pushing => Some(ObjectHandling::Pushed {
            contact_ahead_m: 0.052,
            below_tool_m: 0.016,
        }),
        TaskName::GraspAndPlace | TaskName::GraspDropPush => Some(ObjectHandling::Carried),
        _ => None,
    }
}

/// Its frames within a 100 ms tick, as 1 ms physics steps: 30 Hz.
const HD_STEPS: [u32; 3] = [0, 33, 67];

/// The file name of an episode.
pub fn episode_name(task: TaskName, split: Split, seed: u64) -> String {
    format!("{}-{}-{seed:06}", task.as_str(), split.as_str())
}

/// Records one scripted demonstration of `seed` into `dir/NAME.mcap`. Returns its path
/// and whether it succeeded.
pub fn record_one(
    gpu: &Gpu,
    config: &DemoConfig,
    seed: u64,
    dir: &Path,
) -> anyhow::Result<(PathBuf, EpisodeOutcome)> {
    let op = ScriptedOperator::new(config.task, config.split, seed);
    let run = run_episode(gpu, config, seed, Some(dir), Driver::Scripted(Box::new(op)))?;
    let path = run.path.context("the episode was not written")?;
    Ok((path, run.outcome))
}

/// Who drives an episode.
pub enum Driver<'a> {
    /// The scripted demonstrator (privileged: it reads the simulator).
    Scripted(Box<ScriptedOperator>),
    /// A policy, from observations alone; `operator` names it in the file (`policy`),
    /// `about` describes it in the header's config.
    Policy {
        /// The policy.
        policy: &'a mut dyn Policy,
        /// What it is, for the episode header.
        about: serde_json::Value,
    },
}

/// One episode's run.
pub struct EpisodeRun {
    /// The episode file, when one was written.
    pub path: Option<PathBuf>,
    /// The verdict (`length_ticks`: ticks run).
    pub outcome: EpisodeOutcome,
    /// Ticks until the driver last moved the gripper or changed its state (the
    /// episode's length for a policy, which runs to the time limit).
    pub active_ticks: u32,
}

/// Runs one episode of `seed` driven by `driver`, rendering what the head camera sees,
/// and writes it into `dir/NAME.mcap` when `dir` is given.
pub fn run_episode(
    gpu: &Gpu,
    config: &DemoConfig,
    seed: u64,
    dir: Option<&Path>,
    mut driver: Driver<'_>,
) -> anyhow::Result<EpisodeRun> {
    let (task, split) = (config.task, config.split);
    let noise = config
        .noise
        .then(|| SensorNoise::for_episode(task, split, seed));
    let mut camera = PolicyCamera::new(gpu, noise).context("the head camera")?;
    let mut hd_camera = if config.hd_camera {
        Some(
            PolicyCamera::with_size(gpu, noise, HD_WIDTH, HD_HEIGHT)
                .context("the full-resolution head camera")?,
        )
    } else {
        None
    };
    let mut ep = Episode::new(task, split, seed)?;
    let (operator, about) = match &driver {
        Driver::Scripted(op) => (
            Operator::Scripted,
            serde_json::json!({ "style": format!("{:?}", op.style()) }),
        ),
        Driver::Policy { about, .. } => (Operator::Policy, about.clone()),
    };
    let header = recorder::header(&ep, operator, noise.as_ref(), config.hd_camera, about);
    let name = episode_name(task, split, seed);
    let mut recording = Recording::start(dir, &name, &header, config.rerun.clone())?;
    let mut active_ticks = 0u32;
    while !ep.timed_out() {
        let observation = ep.observe(&mut camera)?;
        let before = ep.world.robot().target(Arm::Right);
        let was_closed = ep.world.robot().gripper_closed(Arm::Right);
        let command = match &mut driver {
            Driver::Scripted(op) => match op.next(&ep) {
                Some(c) => c,
                None => break,
            },
            Driver::Policy { policy, .. } => {
                let u = policy.act(&observation)?;
                if !u.to_array().iter().all(|x| x.is_finite()) {
                    anyhow::bail!(
                        "the policy's control at tick {} is not finite: {:?}",
                        ep.ticks,
                        u.to_array()
                    );
                }
                let (target, closed) = integrate_control(&before, &u);
                Command { target, closed }
            }
        };
        let tick = ep.ticks;
        let mut hd_frames = Vec::new();
        match hd_camera.as_mut() {
            Some(cam) => {
                ep.command_observing(&command.target, command.closed, &HD_STEPS, &mut |world| {
                    hd_frames.push(cam.capture(&world.scene())?);
                    Ok(())
                })?
            }
            None => ep.command(&command.target, command.closed)?,
        }
        let hd_k = ep
            .world
            .head_camera()
            .intrinsics
            .scaled(HD_WIDTH, HD_HEIGHT);
        for (frame, step) in hd_frames.iter().zip(HD_STEPS) {
            let ns = vril_learn::episode::tick_time_ns(tick) + u64::from(step) * 1_000_000;
            recording.write_hd_frame(ns, frame, [hd_k.fx, hd_k.fy, hd_k.cx, hd_k.cy])?;
        }
        let control = recording.tick(&ep, &observation, &before, command.closed, operator)?;
        let moved = vril_sim::verdicts::is_active(&control, was_closed, command.closed);
        if moved {
            active_ticks = recording.ticks();
        }
    }
    let (path, outcome) = recording.finish(&mut ep)?;
    Ok(EpisodeRun {
        path,
        outcome,
        active_ticks,
    })
}

/// Runs `f` on every seed at once, one named thread each; the results in seed order.
pub fn in_parallel<R: Send>(
    seeds: &[u64],
    name: &str,
    f: impl Fn(&u64) -> anyhow::Result<R> + Sync,
) -> Vec<anyhow::Result<R>> {
    std::thread::scope(|s| {
        let handles: Vec<_> = seeds
            .iter()
            .map(|sd| {
                let f = &f;
                std::thread::Builder::new()
                    .name(format!("{name}-{sd}"))
                    .spawn_scoped(s, move || f(sd))
            })
            .collect();
        handles
            .into_iter()
            .map(|h| match h {
                Ok(h) => h
                    .join()
                    .unwrap_or_else(|_| Err(anyhow::anyhow!("a {name} thread panicked"))),
                Err(e) => Err(anyhow::anyhow!("starting a {name} thread: {e}")),
            })
            .collect()
    })
}

/// Runs `vril demo`.
pub fn demo(config: &DemoConfig, progress: bool) -> anyhow::Result<DemoSummary> {
    let task = config.task.as_str();
    let (mut dataset, opened) = Dataset::open(&config.out, task)
        .with_context(|| format!("opening the dataset {}", config.out.display()))?;
    let gpu = Gpu::new(&GpuConfig::default())
        .context("a GPU (or Mesa's lavapipe) for the head camera")?;
    let failures_dir = config.out.join("failures");
    let work_dir = dataset.work_dir();
    let have = |d: &Dataset| d.manifest().episodes.iter().filter(|e| e.success).count() as u64;
    let bar = if progress {
        ProgressBar::new(config.episodes)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{msg:>16} [{bar:30}] {pos}/{len} demonstrations ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(task.to_owned());
    bar.set_position(have(&dataset).min(config.episodes));
    let (mut recorded, mut failures) = (0u64, 0u64);
    let mut seed = config.first_seed;
    let jobs = config.jobs.max(1);
    while have(&dataset) < config.episodes {
        // The next `jobs` seeds not yet in the dataset, run at once, committed in order.
        let mut batch = Vec::new();
        while batch.len() < jobs {
            if !dataset.contains(config.split.as_str(), seed) {
                batch.push(seed);
            }
            seed += 1;
            if seed > config.first_seed + 100 * config.episodes.max(1) + 1000 {
                anyhow::bail!(
                    "{task}: {} seeds tried without {} successful demonstrations",
                    seed - config.first_seed,
                    config.episodes
                );
            }
        }
        let results = in_parallel(&batch, "demo", |&sd| {
            record_one(&gpu, config, sd, &work_dir)
        });
        for (sd, result) in batch.iter().zip(results) {
            let (path, outcome) = result.with_context(|| format!("{task} seed {sd}"))?;
            let name = path
                .file_name()
                .map(|n| n.to_owned())
                .context("an episode file without a name")?;
            if outcome.success && have(&dataset) < config.episodes {
                dataset.add(&path)?;
                recorded += 1;
                bar.inc(1);
            } else if !outcome.success && config.keep_failures {
                std::fs::create_dir_all(&failures_dir)?;
                std::fs::rename(&path, failures_dir.join(&name))?;
                failures += 1;
            } else {
                failures += u64::from(!outcome.success);
                std::fs::remove_file(&path)
                    .with_context(|| format!("removing {}", path.display()))?;
            }
        }
    }
    bar.finish_and_clear();
    let _ = std::fs::remove_dir(&work_dir);
    let m = dataset.manifest();
    Ok(DemoSummary {
        task: task.to_owned(),
        episodes: m.episodes.len(),
        recorded,
        failures,
        total_minutes: m.total_minutes,
        mean_length_ticks: m.mean_length_ticks,
        table_i_length: config.task.info().table_i_length,
        opened,
        dir: config.out.display().to_string(),
    })
}
