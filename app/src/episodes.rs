//! Running episodes, whoever drives them: one control tick with any driver's command
//! ([`advance`]: the governor, the physics, the recorded tick), which the teleoperation
//! session's real-time tick runs too; one seeded episode rendered through the head
//! camera, driven by the scripted operator or a policy, judged, and recorded into an
//! episode file or not ([`run_episode`]); several seeds at once on named threads
//! ([`in_parallel`]); one shard of a run's seeds ([`Shard`]), for batch schedulers.
//! `vril demo` and `vril eval` (and through them the quickstart, `vril reproduce` and the
//! learner panel) run their episodes here, so sharding a stage is this module and the
//! stage's own few lines.

use crate::rerun;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use vril_learn::episode::EpisodeOutcome;
use vril_render::{Gpu, PolicyCamera, SensorNoise};
use vril_sim::observation::{Camera as _, Observation};
use vril_sim::operator::{Command, PrivilegedOperator, ScriptedOperator};
use vril_sim::policy::Policy;
use vril_sim::tasks::{Episode, Split, TaskName};
use vril_sim::{Arm, integrate_control};

use crate::recorder::{self, HD_HEIGHT, HD_WIDTH, Operator, Recording};

/// What every episode of a run shares: the task, the split its initial states come
/// from, and what is rendered and streamed.
#[derive(Clone)]
pub struct EpisodeSetup {
    /// The task.
    pub task: TaskName,
    /// The split initial states come from.
    pub split: Split,
    /// Depth through the structured-light noise model.
    pub noise: bool,
    /// Also record the Carmine's full 640x480 frames at 30 Hz (`/camera_hd/...`).
    pub hd_camera: bool,
    /// Stream every tick to Rerun.
    pub rerun: Option<rerun::RecordingStream>,
}

/// Every `count`-th episode starting at `index` (`K/N` on the command line).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// `K`.
    pub index: u64,
    /// `N`.
    pub count: u64,
}

impl Shard {
    /// The whole run: shard 0 of 1.
    pub const ALL: Self = Self { index: 0, count: 1 };

    /// Whether the `i`-th seed of a run (counted from its first seed) is this shard's.
    pub fn owns(self, i: u64) -> bool {
        i % self.count == self.index
    }

    /// The seeds of this shard of `episodes` starting at `first_seed`.
    pub fn seeds(self, first_seed: u64, episodes: u64) -> Vec<u64> {
        (0..episodes)
            .filter(|&i| self.owns(i))
            .map(|i| first_seed + i)
            .collect()
    }

    /// This job's shard of a Slurm job array (`sbatch --array=0-3` gives shards 0/4 to
    /// 3/4): `SLURM_ARRAY_TASK_ID` less `SLURM_ARRAY_TASK_MIN` (0 when unset) of
    /// `SLURM_ARRAY_TASK_COUNT`, read through `var` (`std::env::var` on the command line).
    pub fn from_slurm(var: impl Fn(&str) -> Option<String>) -> Result<Self, String> {
        let number = |name: &str| -> Result<Option<u64>, String> {
            var(name)
                .map(|v| {
                    v.trim()
                        .parse::<u64>()
                        .map_err(|_| format!("--shard slurm: {name} is {v:?}, not a number"))
                })
                .transpose()
        };
        let (Some(id), Some(count)) = (
            number("SLURM_ARRAY_TASK_ID")?,
            number("SLURM_ARRAY_TASK_COUNT")?,
        ) else {
            return Err(
                "--shard slurm: SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT are not set \
                 (run it as an element of a job array: sbatch --array=0-N)"
                    .into(),
            );
        };
        let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let index = id.checked_sub(min).filter(|&k| k < count).ok_or_else(|| {
            format!(
                "--shard slurm: task {id} of an array from {min} with {count} tasks (use a \
                 contiguous array, --array=0-{})",
                count.saturating_sub(1)
            )
        })?;
        Ok(Self { index, count })
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.trim() == "slurm" {
            return Self::from_slurm(|name| std::env::var(name).ok());
        }
        let bad = || format!("--shard {s:?}: use K/N with 0 <= K < N, e.g. 0/4, or slurm");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (u64, u64) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// Its frames within a 100 ms tick, as 1 ms physics steps: 30 Hz.
const HD_STEPS: [u32; 3] = [0, 33, 67];

/// The file name of an episode.
pub fn episode_name(task: TaskName, split: Split, seed: u64) -> String {
    format!("{}-{}-{seed:06}", task.as_str(), split.as_str())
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
    config: &EpisodeSetup,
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
            if op.disturbance_m() > 0.0 {
                let mut about = serde_json::json!({
                    "style": format!("{:?}", op.style()),
                    "disturbance_m": op.disturbance_m(),
                });
                // Named where it is not every move, so the files of the first disturbed
                // demonstrations (every move) read the same.
                if op.disturbance_scope() != vril_sim::operator::DisturbanceScope::Everywhere {
                    about["disturbance_scope"] = op.disturbance_scope().name().into();
                }
                about
            } else {
                serde_json::json!({ "style": format!("{:?}", op.style()) })
            },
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
        let mut intended = None;
        let command = match &mut driver {
            Driver::Scripted(op) => match op.next(&ep) {
                Some(c) => {
                    intended = op.intended();
                    c
                }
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
        let input = TickInput {
            command,
            intended,
            observation: Some(&observation),
            operator,
        };
        let record = TickRecording {
            recording: &mut recording,
            hd_camera: hd_camera.as_mut(),
        };
        let done = advance(
            &mut ep,
            &input,
            Some(record),
            &[],
            &mut |_| Ok(()),
            OnRefused::Fail,
        )?;
        let control = done
            .control
            .context("a recorded tick gives the recorded control")?;
        let moved = vril_sim::verdicts::is_active(&control, was_closed, input.command.closed);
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

/// A driver's command for one tick and what is recorded with it.
pub struct TickInput<'a> {
    /// The gripper's target and state, before the governor.
    pub command: Command,
    /// Where the driver meant the target to go when the command was disturbed on
    /// purpose (a disturbed scripted demonstration,
    /// [`vril_sim::operator::ScriptedOperator::disturbed`]): the recorded control leads
    /// there from the target before the tick, not to the commanded target.
    pub intended: Option<nalgebra::Isometry3<f64>>,
    /// What the head camera saw at the tick's start: recorded with the command (needed
    /// when the tick is recorded).
    pub observation: Option<&'a Observation>,
    /// Who gave the command, for the recording.
    pub operator: Operator,
}

/// Where a recorded tick goes: the episode's recording and, when the full-resolution
/// stream is on, its camera (frames at 30 Hz within the tick).
pub struct TickRecording<'a> {
    /// The episode's recording.
    pub recording: &'a mut Recording,
    /// The 640x480 camera of `/camera_hd/...`.
    pub hd_camera: Option<&'a mut PolicyCamera>,
}

/// What a tick does with a target the governor refuses (not finite, an arm parked).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OnRefused {
    /// The tick fails: a policy or a script that gives such a target is broken.
    Fail,
    /// The tick runs with the last accepted target, and the refusal is returned: a
    /// device's bad sample (a NaN pose from a tracker) must not end a person's session.
    HoldLast,
}

/// What a tick did.
pub struct TickDone {
    /// The control recorded (when the tick was recorded): `u_t` from the target before
    /// the tick to the governed one.
    pub control: Option<vril_sim::Control>,
    /// Why the driver's target was refused, when it was and the tick held the last one.
    pub refused: Option<String>,
}

/// One 100 ms control tick of an episode, whoever drives it: the command through the
/// governor, the physics stepped (`on_step` called before each step in `at`, the HD
/// camera's frames taken at theirs) and, when `record` is given, the tick written with
/// its observation, HD frames first. Every episode runs its ticks here: `run_episode`'s
/// scripted and policy drivers, and the teleoperation session's person, policy and
/// playback.
pub fn advance(
    ep: &mut Episode,
    input: &TickInput<'_>,
    mut record: Option<TickRecording<'_>>,
    at: &[u32],
    on_step: &mut dyn FnMut(&vril_sim::World) -> Result<(), vril_sim::SimError>,
    on_refused: OnRefused,
) -> anyhow::Result<TickDone> {
    let before = ep.world.robot().target(Arm::Right);
    let tick = ep.ticks;
    let observation = match (&record, input.observation) {
        (Some(_), None) => anyhow::bail!("a recorded tick needs the head camera's observation"),
        (_, o) => o,
    };
    let mut hd_camera = record.as_mut().and_then(|r| r.hd_camera.as_deref_mut());
    let mut steps: Vec<u32> = at.to_vec();
    if hd_camera.is_some() {
        steps.extend(HD_STEPS);
    }
    steps.sort_unstable();
    steps.dedup();
    let mut hd_frames = Vec::new();
    let mut run = |ep: &mut Episode, target: &nalgebra::Isometry3<f64>| {
        hd_frames.clear();
        let mut next = steps.iter();
        ep.command_observing(target, input.command.closed, &steps, &mut |world| {
            let step = next.next().copied().unwrap_or_default();
            if let Some(cam) = hd_camera.as_mut()
                && HD_STEPS.contains(&step)
            {
                hd_frames.push(cam.capture(&world.scene())?);
            }
            if at.contains(&step) {
                on_step(world)?;
            }
            Ok(())
        })
    };
    let refused = match run(ep, &input.command.target) {
        Ok(()) => None,
        Err(e @ vril_sim::SimError::InvalidTarget { .. }) if on_refused == OnRefused::HoldLast => {
            // Refused before any physics step: the tick runs with the last target.
            run(ep, &before)?;
            Some(e.to_string())
        }
        Err(e) => return Err(e.into()),
    };
    let control = match (record, observation) {
        (Some(r), Some(o)) => {
            let k = ep
                .world
                .head_camera()
                .intrinsics
                .scaled(HD_WIDTH, HD_HEIGHT);
            for (frame, step) in hd_frames.iter().zip(HD_STEPS) {
                let ns = vril_learn::episode::tick_time_ns(tick) + u64::from(step) * 1_000_000;
                r.recording
                    .write_hd_frame(ns, frame, [k.fx, k.fy, k.cx, k.cy])?;
            }
            Some(r.recording.tick(
                ep,
                o,
                &before,
                input.intended.as_ref(),
                input.command.closed,
                input.operator,
            )?)
        }
        _ => None,
    };
    Ok(TickDone { control, refused })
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

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test
    use super::{OnRefused, Shard, TickInput, advance};
    use crate::recorder::Operator;
    use vril_sim::Arm;
    use vril_sim::operator::Command;
    use vril_sim::tasks::{Episode, Split, TaskName};

    #[test]
    fn a_refused_target_holds_the_last_one_for_a_person_and_fails_a_policy() {
        let mut ep = Episode::new(TaskName::Reaching, Split::Train, 3).unwrap();
        let before = ep.world.robot().target(Arm::Right);
        let mut bad = before;
        bad.translation.vector.x = f64::NAN;
        let input = TickInput {
            command: Command {
                target: bad,
                closed: false,
            },
            intended: None,
            observation: None,
            operator: Operator::Person,
        };
        let mut steps = 0;
        let done = advance(
            &mut ep,
            &input,
            None,
            &[0, 50],
            &mut |_| {
                steps += 1;
                Ok(())
            },
            OnRefused::HoldLast,
        )
        .unwrap();
        let why = done.refused.unwrap();
        assert!(why.contains("finite") || why.contains("NaN"), "{why}");
        assert_eq!(ep.ticks, 1, "the tick ran");
        assert_eq!(steps, 2, "the tick's observers were called");
        assert_eq!(ep.world.robot().target(Arm::Right), before);
        let err = advance(&mut ep, &input, None, &[], &mut |_| Ok(()), OnRefused::Fail);
        assert!(err.is_err(), "a policy's refused target ends its episode");
        assert_eq!(ep.ticks, 1, "nothing stepped");
    }

    fn slurm(vars: &[(&str, &str)]) -> Result<Shard, String> {
        Shard::from_slurm(|name| {
            vars.iter()
                .find(|(k, _)| *k == name)
                .map(|(_, v)| (*v).to_owned())
        })
    }

    #[test]
    fn a_slurm_array_element_is_its_shard_and_a_bad_array_is_named() {
        let s = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ])
        .unwrap();
        assert_eq!((s.index, s.count), (2, 4));
        let s = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ])
        .unwrap();
        assert_eq!(
            (s.index, s.count),
            (2, 3),
            "an array from 5: task 7 is the third"
        );
        let e = slurm(&[]).unwrap_err();
        assert!(
            e.contains("SLURM_ARRAY_TASK_ID") && e.contains("sbatch --array"),
            "{e}"
        );
        let e = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "x"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ])
        .unwrap_err();
        assert!(e.contains("\"x\""), "{e}");
        let e = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "9"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ])
        .unwrap_err();
        assert!(e.contains("contiguous"), "{e}");
        assert_eq!(
            "1/3".parse::<Shard>().unwrap(),
            Shard { index: 1, count: 3 }
        );
        assert_eq!(Shard { index: 1, count: 3 }.seeds(10, 7), vec![11, 14]);
    }
}
