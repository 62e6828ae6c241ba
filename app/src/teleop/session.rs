//! The teleoperation session: the robot's physics on its own thread, at 1 kHz in
//! simulated time locked to wall time, taking the person's latest hand target at every
//! 10 Hz control tick (through the same governor as every other driver), publishing a
//! scene snapshot every 10 ms for whatever draws it, and recording episodes as `vril
//! demo` does (operator `person`). The window (or headset) never waits for the physics
//! and the physics never waits for the window: they meet only in [`Shared`], whose locks
//! are held for a copy.

use crate::rerun;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, Sender, TryRecvError, channel};
use std::sync::{Arc, Mutex, MutexGuard};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context;
use nalgebra::Isometry3;
use vril_learn::dataset::Dataset;
use vril_render::{Gpu, PolicyCamera};
use vril_sim::operator::Command;
use vril_sim::tasks::{Episode, Split, TaskName};
use vril_sim::{Arm, Scene, integrate_control};

use crate::episodes::{OnRefused, TickInput, TickRecording, advance, episode_name};
use crate::recorder::{self, Operator, Recording};

use super::mind::{self, MindView, ReplayPolicy};

/// Physics steps between two published scenes (10 ms: 100 Hz, above any display's
/// need for a robot that moves at most 1 m/s).
pub const PUBLISH_EVERY_STEPS: u32 = 10;
/// The steps of a tick before which a scene is published (every `PUBLISH_EVERY_STEPS`).
const PUBLISH_AT_STEPS: [u32; 10] = [0, 10, 20, 30, 40, 50, 60, 70, 80, 90];
/// Inputs the latency median is taken over (the latest ones): the status is published
/// every tick, and a session-long list would be sorted ever more slowly.
const LATENCY_WINDOW: usize = 1000;
/// Physics steps per control tick.
pub const STEPS_PER_TICK: u64 = 100;
/// How far the physics may fall behind the wall clock before it stops trying to catch
/// up (then the real-time factor reported drops below 1).
const MAX_LAG: Duration = Duration::from_millis(100);
/// Head pan and tilt per key press (rad).
pub const HEAD_STEP_RAD: f64 = 0.05;

/// What the session does.
#[derive(Clone)]
pub struct SessionConfig {
    /// The task.
    pub task: TaskName,
    /// Initial states come from this split.
    pub split: Split,
    /// The first seed; each reset takes the next one not yet in the dataset.
    pub first_seed: u64,
    /// The dataset episodes are recorded into (none: practice only).
    pub out: Option<PathBuf>,
    /// The structured-light noise model on the recorded depth.
    pub noise: bool,
    /// Lock simulated time to wall time (off: as fast as possible, for tests).
    pub realtime: bool,
    /// What the person drives the gripper with (written into every recorded episode).
    pub input: Input,
    /// Stream every recorded tick to Rerun.
    pub rerun: Option<rerun::RecordingStream>,
    /// Makes a fresh copy of the policy [`Request::Replay`] runs (none: no replays).
    pub policy: Option<PolicyMaker>,
}

/// What the person drives the gripper with.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Input {
    /// The desktop window's mouse and keyboard.
    Mouse,
    /// An OpenXR headset's controllers.
    Xr,
}

impl Input {
    /// The name in an episode's header (`config.driver.input`).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Mouse => "mouse",
            Self::Xr => "xr",
        }
    }
}

/// Makes a policy for one replay (each replay starts from a fresh copy).
pub type PolicyMaker = Arc<dyn Fn() -> anyhow::Result<Box<dyn ReplayPolicy>> + Send + Sync>;

/// Who commands the gripper now.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Driver {
    /// The person's hand.
    #[default]
    Person,
    /// The policy, from observations alone.
    Policy,
    /// A recorded episode of the dataset, replayed from its initial state through the
    /// governor (its controls integrated tick by tick, as a policy's are).
    Playback,
}

impl Driver {
    /// Whether something other than the person drives (the person can take over).
    pub fn automatic(self) -> bool {
        self != Driver::Person
    }
}

/// Where a playback is.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct Playing {
    /// The episode's file name in the dataset.
    pub file: String,
    /// Its ticks played.
    pub tick: usize,
    /// Its ticks.
    pub ticks: usize,
}

/// A recorded episode being played back.
struct Playback {
    file: String,
    controls: Vec<vril_sim::Control>,
    next: usize,
}

/// A request from the person to the session.
#[derive(Clone, Debug, PartialEq)]
pub enum Request {
    /// A new seeded initial state (a recording in progress is finished and judged).
    Reset,
    /// Reset and start recording an episode.
    StartRecording,
    /// Stop recording: judge the episode and keep it (successes join the dataset,
    /// failures go to `failures/`).
    StopRecording,
    /// Reset and replay the policy closed-loop, recording (operator `policy`).
    Replay,
    /// The person takes over from the policy at once: the hand re-anchors at the
    /// gripper's current target, so the target does not jump, and the ticks from here on
    /// are recorded as the person's.
    TakeOver,
    /// Take the dataset's episode (its file name) out into `excluded/`.
    Exclude(String),
    /// Delete the dataset's episode (its file name).
    Delete(String),
    /// Open the dataset's episode (its file name) in the view: its initial state, then
    /// its recorded controls replayed tick by tick (not recorded again; the person can
    /// take over).
    Open(String),
    /// Turn the head by these angles (rad).
    TurnHead {
        /// Pan (about the torso's vertical).
        pan: f64,
        /// Tilt (down positive).
        tilt: f64,
    },
}

/// The person's hand as the session last received it.
#[derive(Clone, Debug)]
pub struct HandInput {
    /// The episode (see [`Status::episode`]) it was meant for: input for an earlier
    /// one is ignored, so a reset never drags the new start towards an old target.
    pub episode: u64,
    /// Gripper target (base frame).
    pub base_from_target: Isometry3<f64>,
    /// Trigger: closed.
    pub closed: bool,
    /// Increases with every input.
    pub seq: u64,
    /// When it arrived.
    pub arrived: Instant,
    /// The physics step count when it arrived.
    pub arrived_step: u64,
}

/// When an input reached the controller.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Applied {
    /// The input's sequence number.
    pub seq: u64,
    /// Physics steps from its arrival to the target the controller uses.
    pub latency_steps: u64,
    /// Wall time from its arrival to the target the controller uses (s).
    pub latency_s: f64,
}

/// A finished episode.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Finished {
    /// Its file (in the dataset, or in `failures/`), when the session records to disk.
    pub path: Option<PathBuf>,
    /// The judge's verdict.
    pub success: bool,
    /// Why, in words.
    pub detail: String,
    /// Ticks recorded.
    pub ticks: u32,
}

/// What the session shows.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Status {
    /// Counts resets: the episode the robot is in now.
    pub episode: u64,
    /// The current initial state's seed.
    pub seed: u64,
    /// Control ticks since the reset.
    pub tick: u32,
    /// The task's time limit (ticks).
    pub time_limit_ticks: u32,
    /// An episode is being recorded.
    pub recording: bool,
    /// Who commands the gripper.
    pub driver: Driver,
    /// The dataset episode being played back, when one is.
    pub playing: Option<Playing>,
    /// The tick at which the person took over from the policy in this episode.
    pub took_over_at: Option<u32>,
    /// The judge is running on a finished episode.
    pub judging: bool,
    /// The task's success test on a copy of the world right now (while recording).
    pub success_now: Option<bool>,
    /// Episodes kept this session (successes in the dataset).
    pub kept: u32,
    /// The dataset's episodes now (empty without one).
    pub episodes: Vec<vril_learn::dataset::EpisodeEntry>,
    /// The last finished episode.
    pub last: Option<Finished>,
    /// Governor interventions on the right arm since the reset.
    pub interventions: u64,
    /// Physics steps run.
    pub steps: u64,
    /// Simulated seconds per wall second over the last second.
    pub real_time_factor: f64,
    /// The last input that reached the controller.
    pub applied: Option<Applied>,
    /// The largest input-to-target latency seen (physics steps).
    pub worst_latency_steps: u64,
    /// Median wall time from an input's arrival to the controller taking it (ms), over
    /// the latest 1000 inputs.
    pub median_latency_ms: f64,
    /// Inputs that reached the controller.
    pub inputs_applied: u64,
    /// The session stopped on an error.
    pub error: Option<String>,
}

/// What the session and its viewers share.
#[derive(Default)]
pub struct Shared {
    hand: Mutex<Option<HandInput>>,
    scene: Mutex<Option<Arc<Scene>>>,
    mind: Mutex<Option<Arc<MindView>>>,
    new_policy: Mutex<Option<PolicyMaker>>,
    status: Mutex<Status>,
    steps: AtomicU64,
    scenes: AtomicU64,
    quit: AtomicBool,
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic on the other side poisons the lock; the data is still whole (every
    // write is a single assignment), so keep using it.
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The running session, seen from the window.
pub struct Session {
    shared: Arc<Shared>,
    requests: Sender<Request>,
    thread: Option<JoinHandle<anyhow::Result<()>>>,
    seq: u64,
}

impl Session {
    /// Starts the physics thread on the first initial state. Returns once the first
    /// scene is published.
    pub fn start(gpu: &Gpu, config: SessionConfig) -> anyhow::Result<Self> {
        let shared = Arc::new(Shared::default());
        let (tx, rx) = channel();
        let (ready_tx, ready_rx) = channel();
        let gpu = gpu.clone();
        let inner = Arc::clone(&shared);
        let thread = std::thread::Builder::new()
            .name("physics".into())
            .spawn(move || {
                let result = Physics::new(&gpu, config, inner.clone()).and_then(|mut p| {
                    let _ = ready_tx.send(Ok(()));
                    p.run(&rx)
                });
                if let Err(e) = &result {
                    lock(&inner.status).error = Some(format!("{e:#}"));
                    let _ = ready_tx.send(Err(anyhow::anyhow!("{e:#}")));
                }
                result
            })
            .context("starting the physics thread")?;
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e.context("starting the teleoperation session")),
            Err(_) => anyhow::bail!("the physics thread ended before its first scene"),
        }
        Ok(Self {
            shared,
            requests: tx,
            thread: Some(thread),
            seq: 0,
        })
    }

    /// Sends the hand's target; the controller takes it at the next control tick.
    pub fn set_hand(&mut self, episode: u64, world_from_target: &Isometry3<f64>, closed: bool) {
        self.seq += 1;
        // World = base frame.
        *lock(&self.shared.hand) = Some(HandInput {
            episode,
            base_from_target: *world_from_target,
            closed,
            seq: self.seq,
            arrived: Instant::now(),
            arrived_step: self.shared.steps.load(Ordering::Acquire),
        });
    }

    /// Sends a request.
    pub fn request(&self, r: Request) {
        // The receiver lives as long as the physics thread; after it ended, requests
        // have nobody to act on them and the status says why.
        let _ = self.requests.send(r);
    }

    /// The latest scene and its number (it increases with every scene published).
    pub fn scene(&self) -> (Option<Arc<Scene>>, u64) {
        let s = lock(&self.shared.scene).clone();
        (s, self.shared.scenes.load(Ordering::Acquire))
    }

    /// Replays from now on use `maker` (a model the learner just trained, say).
    pub fn set_policy(&self, maker: PolicyMaker) {
        *lock(&self.shared.new_policy) = Some(maker);
    }

    /// What the replayed policy last thought, in the world (none while the person
    /// drives, or for a policy that does not say).
    pub fn mind(&self) -> Option<Arc<MindView>> {
        lock(&self.shared.mind).clone()
    }

    /// The status now.
    pub fn status(&self) -> Status {
        lock(&self.shared.status).clone()
    }

    /// Whether the physics thread is still running.
    pub fn running(&self) -> bool {
        self.thread.as_ref().is_some_and(|t| !t.is_finished())
    }

    /// Stops the physics thread; a recording in progress is judged and kept first.
    pub fn stop(mut self) -> anyhow::Result<Status> {
        self.finish()?;
        Ok(self.status())
    }

    fn finish(&mut self) -> anyhow::Result<()> {
        self.shared.quit.store(true, Ordering::Release);
        match self.thread.take() {
            Some(t) => t
                .join()
                .unwrap_or_else(|_| Err(anyhow::anyhow!("the physics thread panicked"))),
            None => Ok(()),
        }
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        // Never lose a recording: the thread finishes it before it ends.
        let _ = self.finish();
    }
}

/// The physics thread's state.
struct Physics {
    config: SessionConfig,
    shared: Arc<Shared>,
    camera_gpu: Gpu,
    episode: Episode,
    dataset: Option<Dataset>,
    seed: u64,
    episode_count: u64,
    recording: Option<(Recording, PolicyCamera)>,
    driver: Driver,
    policy: Option<Box<dyn ReplayPolicy>>,
    playback: Option<Playback>,
    took_over_at: Option<u32>,
    kept: u32,
    last: Option<Finished>,
    clock: Clock,
    applied: Option<Applied>,
    worst_latency_steps: u64,
    latencies_s: Vec<f64>,
    inputs_applied: u64,
    judge: LiveJudge,
}

impl Physics {
    fn new(gpu: &Gpu, config: SessionConfig, shared: Arc<Shared>) -> anyhow::Result<Self> {
        let dataset = match &config.out {
            Some(dir) => Some(
                Dataset::open(dir, config.task.as_str())
                    .with_context(|| format!("opening the dataset {}", dir.display()))?
                    .0,
            ),
            None => None,
        };
        let seed = next_free_seed(dataset.as_ref(), config.split, config.first_seed);
        let episode = Episode::new(config.task, config.split, seed)?;
        let mut p = Self {
            config,
            shared,
            camera_gpu: gpu.clone(),
            episode,
            dataset,
            seed,
            episode_count: 0,
            recording: None,
            driver: Driver::Person,
            policy: None,
            playback: None,
            took_over_at: None,
            kept: 0,
            last: None,
            clock: Clock::new(),
            applied: None,
            worst_latency_steps: 0,
            latencies_s: Vec::new(),
            inputs_applied: 0,
            judge: LiveJudge::start(),
        };
        p.publish_scene();
        p.publish_status(false);
        Ok(p)
    }

    fn run(&mut self, requests: &Receiver<Request>) -> anyhow::Result<()> {
        loop {
            if self.shared.quit.load(Ordering::Acquire) {
                self.stop_recording()?;
                return Ok(());
            }
            if let Some(maker) = lock(&self.shared.new_policy).take() {
                self.config.policy = Some(maker);
            }
            loop {
                match requests.try_recv() {
                    Ok(r) => self.handle(r)?,
                    Err(TryRecvError::Empty) => break,
                    Err(TryRecvError::Disconnected) => {
                        self.stop_recording()?;
                        return Ok(());
                    }
                }
            }
            self.tick()?;
        }
    }

    fn handle(&mut self, r: Request) -> anyhow::Result<()> {
        match r {
            Request::Reset => {
                self.stop_recording()?;
                self.reset()?;
            }
            Request::StartRecording => {
                if self.recording.is_none() {
                    self.start_recording(Operator::Person)?;
                }
            }
            Request::Replay => {
                let Some(make) = self.config.policy.clone() else {
                    lock(&self.shared.status).error =
                        Some("no policy to replay (start with --policy MODEL)".into());
                    return Ok(());
                };
                self.stop_recording()?;
                match make() {
                    Ok(policy) => {
                        self.start_recording(Operator::Policy)?;
                        self.policy = Some(policy);
                        self.driver = Driver::Policy;
                    }
                    Err(e) => {
                        lock(&self.shared.status).error = Some(format!("the policy: {e:#}"));
                    }
                }
            }
            Request::TakeOver => self.take_over(),
            Request::Exclude(file) | Request::Delete(file) if self.dataset.is_none() => {
                lock(&self.shared.status).error = Some(format!("no dataset to remove {file} from"));
            }
            Request::Exclude(file) => {
                if let Some(d) = self.dataset.as_mut()
                    && let Err(e) = d.exclude(&file)
                {
                    lock(&self.shared.status).error = Some(format!("excluding {file}: {e}"));
                }
            }
            Request::Delete(file) => {
                if let Some(d) = self.dataset.as_mut()
                    && let Err(e) = d.delete(&file)
                {
                    lock(&self.shared.status).error = Some(format!("deleting {file}: {e}"));
                }
            }
            Request::Open(file) => self.open(&file)?,
            Request::StopRecording => self.stop_recording()?,
            Request::TurnHead { pan, tilt } => {
                let (p, t) = self.episode.world.head_angles();
                self.episode.world.robot_mut().set_head(p + pan, t + tilt)?;
            }
        }
        self.publish_status(false);
        Ok(())
    }

    /// Resets and starts recording an episode driven by `operator`.
    fn start_recording(&mut self, operator: Operator) -> anyhow::Result<()> {
        self.reset()?;
        let noise = self.config.noise.then(|| {
            vril_render::SensorNoise::for_episode(self.config.task, self.config.split, self.seed)
        });
        let camera = PolicyCamera::new(&self.camera_gpu, noise).context("the head camera")?;
        let header = recorder::header(
            &self.episode,
            operator,
            noise.as_ref(),
            false,
            serde_json::json!({ "input": self.config.input.as_str() }),
        );
        let dir = self.dataset.as_ref().map(Dataset::work_dir);
        if let Some(d) = &dir {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
        let name = episode_name(self.config.task, self.config.split, self.seed);
        let rec = Recording::start(dir.as_deref(), &name, &header, self.config.rerun.clone())?;
        self.recording = Some((rec, camera));
        Ok(())
    }

    /// The person takes over: the hand starts at the current target.
    fn take_over(&mut self) {
        if !self.driver.automatic() {
            return;
        }
        let robot = self.episode.world.robot();
        *lock(&self.shared.hand) = Some(HandInput {
            episode: self.episode_count,
            base_from_target: robot.target(Arm::Right),
            closed: robot.gripper_closed(Arm::Right),
            seq: 0,
            arrived: Instant::now(),
            arrived_step: self.shared.steps.load(Ordering::Acquire),
        });
        self.driver = Driver::Person;
        self.policy = None;
        self.playback = None;
        *lock(&self.shared.mind) = None;
        self.took_over_at = Some(self.episode.ticks);
    }

    /// Opens the dataset's episode `file`: its initial state, then its controls.
    fn open(&mut self, file: &str) -> anyhow::Result<()> {
        let fail = |this: &Self, e: String| {
            lock(&this.shared.status).error = Some(e);
        };
        let Some(dataset) = self.dataset.as_ref() else {
            fail(self, format!("no dataset to open {file} from"));
            return Ok(());
        };
        let path = dataset.dir().join(file);
        let recorded = match vril_learn::episode::read_episode(&path) {
            Ok(r) => r,
            Err(e) => {
                fail(self, format!("opening {file}: {e}"));
                return Ok(());
            }
        };
        let split = match recorded.header.split.as_str() {
            "train" => Split::Train,
            "test" => Split::Test,
            other => {
                fail(self, format!("{file}: unknown split {other:?}"));
                return Ok(());
            }
        };
        if recorded.header.task != self.config.task.as_str() {
            fail(
                self,
                format!(
                    "{file} is a {} episode; this session is {}",
                    recorded.header.task,
                    self.config.task.as_str()
                ),
            );
            return Ok(());
        }
        self.stop_recording()?;
        self.seed = recorded.header.seed;
        self.restart(split)?;
        self.playback = Some(Playback {
            file: file.to_owned(),
            controls: recorded.samples.iter().map(|s| s.control).collect(),
            next: 0,
        });
        self.driver = Driver::Playback;
        Ok(())
    }

    fn reset(&mut self) -> anyhow::Result<()> {
        self.seed = next_free_seed(self.dataset.as_ref(), self.config.split, self.seed + 1);
        self.restart(self.config.split)
    }

    /// A fresh episode from `split`'s state of `self.seed`, the person driving.
    fn restart(&mut self, split: Split) -> anyhow::Result<()> {
        self.episode = Episode::new(self.config.task, split, self.seed)?;
        self.episode_count += 1;
        self.driver = Driver::Person;
        self.policy = None;
        self.playback = None;
        *lock(&self.shared.mind) = None;
        self.took_over_at = None;
        // The hand starts where the gripper is: no jump on the first tick.
        *lock(&self.shared.hand) = None;
        self.clock = Clock::new();
        self.publish_scene();
        Ok(())
    }

    fn stop_recording(&mut self) -> anyhow::Result<()> {
        let Some((rec, _camera)) = self.recording.take() else {
            return Ok(());
        };
        self.publish_status(true);
        let (path, outcome) = rec.finish(&mut self.episode)?;
        let path = match (path, self.dataset.as_mut()) {
            (Some(p), Some(dataset)) if outcome.success => {
                self.kept += 1;
                dataset.add(&p)?
            }
            (Some(p), Some(dataset)) => {
                let failures = dataset.dir().join("failures");
                std::fs::create_dir_all(&failures)?;
                let to = failures.join(p.file_name().unwrap_or_default());
                std::fs::rename(&p, &to)
                    .with_context(|| format!("moving {} to {}", p.display(), to.display()))?;
                to
            }
            (p, _) => p.unwrap_or_default(),
        };
        self.last = Some(Finished {
            path: (!path.as_os_str().is_empty()).then_some(path),
            success: outcome.success,
            detail: outcome.detail,
            ticks: outcome.length_ticks,
        });
        // The judge moved the robot: start the next episode from a fresh state.
        self.reset()?;
        self.publish_status(false);
        Ok(())
    }

    /// One control tick: take the hand, command, step 100 ms paced by the wall clock.
    fn tick(&mut self) -> anyhow::Result<()> {
        let hand = lock(&self.shared.hand)
            .clone()
            .filter(|h| h.episode == self.episode_count && self.driver == Driver::Person);
        let robot = self.episode.world.robot();
        let before = robot.target(Arm::Right);
        let (mut target, mut closed) = match &hand {
            Some(h) => (h.base_from_target, h.closed),
            None => (before, robot.gripper_closed(Arm::Right)),
        };
        if let Some(h) = &hand {
            let steps = self.shared.steps.load(Ordering::Acquire);
            let applied = Applied {
                seq: h.seq,
                latency_steps: steps.saturating_sub(h.arrived_step),
                latency_s: h.arrived.elapsed().as_secs_f64(),
            };
            if self.applied.is_none_or(|a| a.seq != h.seq) {
                self.worst_latency_steps = self.worst_latency_steps.max(applied.latency_steps);
                if self.latencies_s.len() == LATENCY_WINDOW {
                    self.latencies_s.remove(0);
                }
                self.latencies_s.push(applied.latency_s);
                self.inputs_applied += 1;
                self.applied = Some(applied);
            }
        }
        let observation = match self.recording.as_mut() {
            Some((_, camera)) => Some(self.episode.observe(camera)?),
            None => None,
        };
        let source = match self.driver {
            Driver::Person | Driver::Playback => Operator::Person,
            Driver::Policy => Operator::Policy,
        };
        if self.driver == Driver::Playback {
            let next = self.playback.as_mut().and_then(|p| {
                let u = p.controls.get(p.next).copied();
                p.next += 1;
                u
            });
            match next {
                Some(u) => (target, closed) = integrate_control(&before, &u),
                // The recording has ended: the person has the gripper where it stopped.
                None => {
                    self.take_over();
                    self.took_over_at = None;
                }
            }
        }
        let camera = self.episode.world.head_camera();
        if let (Some(policy), Some(o)) = (self.policy.as_mut(), observation.as_ref()) {
            match policy.act(o) {
                Ok(u) if u.to_array().iter().all(|x| x.is_finite()) => {
                    (target, closed) = integrate_control(&before, &u);
                    if let Some(t) = policy.thoughts() {
                        let k = camera
                            .intrinsics
                            .scaled(o.frame().width(), o.frame().height());
                        let view = mind::mind_view(o, &k, &camera.world_from_camera, &t, &u);
                        if let (Some(rec), Some((r, _))) =
                            (&self.config.rerun, self.recording.as_ref())
                        {
                            mind::log_to_rerun(rec, r.name(), &view)?;
                        }
                        *lock(&self.shared.mind) = Some(Arc::new(view));
                    }
                }
                Ok(u) => {
                    lock(&self.shared.status).error = Some(format!(
                        "the policy's control at tick {} is not finite: {:?}; the person has it",
                        self.episode.ticks,
                        u.to_array()
                    ));
                    self.take_over();
                }
                Err(e) => {
                    lock(&self.shared.status).error =
                        Some(format!("the policy failed: {e}; the person has it"));
                    self.take_over();
                }
            }
        }
        let shared = Arc::clone(&self.shared);
        let clock = &mut self.clock;
        let realtime = self.config.realtime;
        let input = TickInput {
            command: Command { target, closed },
            intended: None,
            observation: observation.as_ref(),
            operator: source,
        };
        let record = self.recording.as_mut().map(|(rec, _)| TickRecording {
            recording: rec,
            hd_camera: None,
        });
        let done = advance(
            &mut self.episode,
            &input,
            record,
            &PUBLISH_AT_STEPS,
            &mut |world| {
                if realtime {
                    clock.pace(u64::from(PUBLISH_EVERY_STEPS));
                }
                *lock(&shared.scene) = Some(Arc::new(world.scene()));
                shared.scenes.fetch_add(1, Ordering::AcqRel);
                shared
                    .steps
                    .fetch_add(u64::from(PUBLISH_EVERY_STEPS), Ordering::AcqRel);
                Ok(())
            },
            // A rejected target (NaN from a device) is named and held, never fatal.
            OnRefused::HoldLast,
        )?;
        if let Some(why) = done.refused {
            lock(&self.shared.status).error = Some(format!("target refused: {why}"));
        }
        if self.recording.is_some()
            && self.judge.idle()
            && self.clock.since_judged() > Duration::from_secs(1)
        {
            self.judge.submit(self.episode.snapshot()?);
            self.clock.judged();
        }
        if self.recording.is_some() && self.episode.timed_out() {
            self.stop_recording()?;
        }
        self.publish_status(false);
        Ok(())
    }

    fn publish_scene(&self) {
        *lock(&self.shared.scene) = Some(Arc::new(self.episode.world.scene()));
        self.shared.scenes.fetch_add(1, Ordering::AcqRel);
    }

    fn publish_status(&mut self, judging: bool) {
        let robot = self.episode.world.robot();
        let status = Status {
            episode: self.episode_count,
            seed: self.seed,
            tick: self.episode.ticks,
            time_limit_ticks: self.episode.info().time_limit_ticks,
            recording: self.recording.is_some(),
            driver: self.driver,
            playing: self.playback.as_ref().map(|p| Playing {
                file: p.file.clone(),
                tick: p.next,
                ticks: p.controls.len(),
            }),
            took_over_at: self.took_over_at,
            judging,
            success_now: if self.recording.is_some() {
                self.judge.verdict()
            } else {
                None
            },
            kept: self.kept,
            episodes: self
                .dataset
                .as_ref()
                .map(|d| d.manifest().episodes.clone())
                .unwrap_or_default(),
            last: self.last.clone(),
            interventions: robot.governor_stats(Arm::Right).interventions(),
            steps: self.shared.steps.load(Ordering::Acquire),
            real_time_factor: self.clock.real_time_factor(),
            applied: self.applied,
            worst_latency_steps: self.worst_latency_steps,
            median_latency_ms: super::median(&self.latencies_s) * 1e3,
            inputs_applied: self.inputs_applied,
            error: lock(&self.shared.status).error.clone(),
        };
        if self.recording.is_none() {
            self.judge.clear();
        }
        *lock(&self.shared.status) = status;
    }
}

/// The next seed from `from` whose episode is not in the dataset yet.
fn next_free_seed(dataset: Option<&Dataset>, split: Split, from: u64) -> u64 {
    let mut seed = from;
    while dataset.is_some_and(|d| d.contains(split.as_str(), seed)) {
        seed += 1;
    }
    seed
}

/// Simulated time locked to the wall clock.
struct Clock {
    anchor: Instant,
    steps: u64,
    window: (Instant, u64),
    rtf: f64,
    judged: Instant,
}

impl Clock {
    fn new() -> Self {
        let now = Instant::now();
        Self {
            anchor: now,
            steps: 0,
            window: (now, 0),
            rtf: 0.0,
            judged: now,
        }
    }

    /// Counts `steps` more physics steps (1 ms each) and waits until the wall clock
    /// reaches them; when the physics has fallen more than [`MAX_LAG`] behind, it
    /// re-anchors instead of racing to catch up.
    fn pace(&mut self, steps: u64) {
        self.steps += steps;
        let due = self.anchor + Duration::from_millis(self.steps);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        } else if now - due > MAX_LAG {
            self.anchor = now - Duration::from_millis(self.steps);
        }
        let (t0, s0) = self.window;
        let elapsed = t0.elapsed();
        if elapsed >= Duration::from_secs(1) {
            self.rtf = (self.steps - s0) as f64 * 1e-3 / elapsed.as_secs_f64();
            self.window = (Instant::now(), self.steps);
        }
    }

    fn real_time_factor(&self) -> f64 {
        self.rtf
    }

    fn since_judged(&self) -> Duration {
        self.judged.elapsed()
    }

    fn judged(&mut self) {
        self.judged = Instant::now();
    }
}

/// The task's success test run on a copy of the episode, on its own thread, so the
/// person sees when the task is done without the physics pausing for the rest wait.
struct LiveJudge {
    jobs: Option<Sender<Vec<u8>>>,
    busy: Arc<AtomicBool>,
    verdict: Arc<Mutex<Option<bool>>>,
    thread: Option<JoinHandle<()>>,
}

impl LiveJudge {
    fn start() -> Self {
        let (tx, rx) = channel::<Vec<u8>>();
        let busy = Arc::new(AtomicBool::new(false));
        let verdict = Arc::new(Mutex::new(None));
        let (b, v) = (Arc::clone(&busy), Arc::clone(&verdict));
        let thread = std::thread::Builder::new()
            .name("live-judge".into())
            .spawn(move || {
                while let Ok(bytes) = rx.recv() {
                    let result = Episode::restore(&bytes).and_then(|mut ep| ep.evaluate());
                    *lock(&v) = result.ok().map(|o| o.success);
                    b.store(false, Ordering::Release);
                }
            })
            .ok();
        Self {
            jobs: thread.as_ref().map(|_| tx),
            busy,
            verdict,
            thread,
        }
    }

    fn idle(&self) -> bool {
        self.jobs.is_some() && !self.busy.load(Ordering::Acquire)
    }

    fn submit(&self, snapshot: Vec<u8>) {
        if let Some(tx) = &self.jobs {
            self.busy.store(true, Ordering::Release);
            if tx.send(snapshot).is_err() {
                self.busy.store(false, Ordering::Release);
            }
        }
    }

    fn verdict(&self) -> Option<bool> {
        *lock(&self.verdict)
    }

    fn clear(&self) {
        *lock(&self.verdict) = None;
    }
}

impl Drop for LiveJudge {
    fn drop(&mut self) {
        self.jobs = None;
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
