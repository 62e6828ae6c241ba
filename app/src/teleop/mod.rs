//! `vril teleop`: a person demonstrates a task. The physics runs on its own thread
//! ([`session`]), the person's input becomes the gripper target ([`input`]), and the
//! desktop window ([`desktop`]) or a headset ([`crate::xr`]) shows the operator view.
//! Every demonstration is recorded as `vril demo` records them, operator `person`.

pub mod desktop;
pub mod headset;
pub mod headset_panel;
pub mod input;
pub mod learner;
pub mod mind;
pub mod panel;
pub mod session;

use std::time::Duration;

use nalgebra::Isometry3;
use vril_sim::{Arm, Scene};

use session::Status;

/// The parts of one desktop frame, in the order they run.
pub const FRAME_PARTS: [&str; 8] = [
    "session",
    "head camera",
    "panel ui",
    "acquire",
    "operator view",
    "panel paint",
    "present",
    "other",
];

/// What a frame's time is counted as.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FrameKind {
    /// The loop as it runs: the CPU and the GPU overlap.
    Pipelined,
    /// The loop with the GPU drained after each part ([`FRAME_PARTS`]), so each part's
    /// time includes the GPU work it submitted: the breakdown, not the frame rate.
    Drained,
    /// The loop with the learner training in the background.
    Training,
}

/// Seconds spent in each of [`FRAME_PARTS`] over the frames counted.
#[derive(Clone, Debug, Default)]
pub struct FrameParts {
    frames: u64,
    total_s: [f64; FRAME_PARTS.len()],
}

impl FrameParts {
    fn add(&mut self, parts: &[f64; FRAME_PARTS.len()]) {
        self.frames += 1;
        for (t, p) in self.total_s.iter_mut().zip(parts) {
            *t += p;
        }
    }

    /// Each part's mean milliseconds a frame, in the order of [`FRAME_PARTS`] (empty
    /// when no frame was counted).
    pub fn mean_ms(&self) -> Vec<FramePartMs> {
        if self.frames == 0 {
            return Vec::new();
        }
        FRAME_PARTS
            .iter()
            .zip(self.total_s)
            .map(|(part, t)| FramePartMs {
                part: (*part).to_owned(),
                ms: t / self.frames as f64 * 1e3,
            })
            .collect()
    }
}

/// One part's mean time a frame.
#[derive(Clone, Debug, serde::Serialize)]
pub struct FramePartMs {
    /// Its name (one of [`FRAME_PARTS`]).
    pub part: String,
    /// Mean milliseconds a frame.
    pub ms: f64,
}

/// Frame timing of a window or headset loop.
#[derive(Clone, Debug, Default)]
pub struct FrameStats {
    /// Frames drawn.
    pub frames: u64,
    /// The cloud's sample spacing at the end (camera pixels).
    pub spacing: f32,
    /// The format of the texture the loop draws into (a window's surface: `Bgra8Unorm`,
    /// where the shaders encode to sRGB, or an sRGB one).
    pub target_format: String,
    frame_s: Vec<f64>,
    rtf: Vec<f64>,
    input_s: Vec<f64>,
    frame_s_training: Vec<f64>,
    rtf_training: Vec<f64>,
    /// Training steps the learner did while the window ran.
    pub training_steps: u64,
    /// The pipelined frames' parts, after the first 10 of them.
    parts: FrameParts,
    /// The drained frames' parts.
    parts_drained: FrameParts,
    drained_frames: u64,
}

impl FrameStats {
    /// Counts a frame of `kind` that took `took`, `parts` of it in each of
    /// [`FRAME_PARTS`], with the physics at `rtf` real time.
    pub fn record(
        &mut self,
        kind: FrameKind,
        took: Duration,
        parts: &[f64; FRAME_PARTS.len()],
        rtf: f64,
    ) {
        self.frames += 1;
        let (frames, rtfs) = match kind {
            FrameKind::Pipelined => {
                if self.frame_s.len() >= 10 {
                    self.parts.add(parts);
                }
                (&mut self.frame_s, &mut self.rtf)
            }
            FrameKind::Drained => {
                self.drained_frames += 1;
                self.parts_drained.add(parts);
                return;
            }
            FrameKind::Training => (&mut self.frame_s_training, &mut self.rtf_training),
        };
        frames.push(took.as_secs_f64());
        if rtf > 0.0 {
            rtfs.push(rtf);
        }
    }

    /// Counts an input event that reached the session `took` after it arrived.
    pub fn input_seen(&mut self, took: Duration) {
        self.input_s.push(took.as_secs_f64());
    }
}

/// The median of `v` (the upper one of an even count; 0 when empty).
pub(crate) fn median(v: &[f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[s.len() / 2]
}

/// What a teleoperation run did, printed at the end (JSON with `--json`).
#[derive(Clone, Debug, serde::Serialize)]
pub struct TeleopReport {
    /// The task.
    pub task: String,
    /// Frames drawn.
    pub frames: u64,
    /// Median frame time (ms), the first 10 frames left out (start-up).
    pub frame_ms: f64,
    /// The cloud's sample spacing at the end, in camera pixels (1: every camera pixel;
    /// s: the head camera rendered at 1/s of its resolution each way).
    pub cloud_spacing: f32,
    /// The format of the texture the loop drew into (the window's surface).
    pub target_format: String,
    /// Median physics real-time factor while the window ran.
    pub physics_rtf: f64,
    /// Median frame time (ms) while the learner trained in the background (after its
    /// first 10 such frames).
    pub frame_ms_training: Option<f64>,
    /// Median physics real-time factor meanwhile.
    pub physics_rtf_training: Option<f64>,
    /// Training steps done while the window ran.
    pub training_steps: u64,
    /// Where a frame's time goes: each part's mean milliseconds over the pipelined
    /// frames (wall time in it, waits for the GPU included; GPU work it submits may
    /// finish in a later part).
    pub frame_parts_ms: Vec<FramePartMs>,
    /// The same over the frames drawn with the GPU drained after each part, so a part's
    /// time includes the GPU work it submitted (empty when none was drawn so).
    pub frame_parts_drained_ms: Vec<FramePartMs>,
    /// Frames drawn drained (not in `frame_ms`).
    pub drained_frames: u64,
    /// Median time from an input event's arrival to the session receiving the hand (ms).
    pub event_to_session_ms: f64,
    /// Median time from the session receiving the hand to the controller taking it as
    /// its target (ms): the wait for the next 10 Hz control tick.
    pub session_to_target_ms: f64,
    /// The largest wait of an input for the controller (physics steps, 1 ms each).
    pub worst_input_to_target_steps: u64,
    /// Episodes kept in the dataset.
    pub episodes_kept: u32,
    /// The session's final status.
    pub status: Status,
    /// The hand's last target (world), `[x, y, z]`.
    pub hand_target: Option<[f64; 3]>,
    /// The gripper's measured tool point at the end, `[x, y, z]`.
    pub tool: Option<[f64; 3]>,
    /// The controller's last target at the end, `[x, y, z]`.
    pub robot_target: Option<[f64; 3]>,
    /// The gripper's measured opening at the end (m).
    pub gripper_gap_m: Option<f64>,
    /// Why the headset was not used, when `--xr` fell back to the desktop.
    pub xr_fallback: Option<String>,
    /// The learner panel's state (the desktop window's).
    pub learner: Option<LearnerStatus>,
}

/// Where the learner panel is.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct LearnerStatus {
    /// A training run in progress: `[step, steps]`.
    pub training: Option<[u64; 2]>,
    /// The model the session replays and the panel evaluates.
    pub model: Option<String>,
    /// The learner's last message (a finished training run, an error).
    pub note: String,
    /// An evaluation in progress: `[episodes judged, planned]`.
    pub evaluating: Option<[u64; 2]>,
    /// The last evaluation's table.
    pub evaluation: Option<crate::eval::EvalSummary>,
    /// Whether it ran all its planned episodes.
    pub evaluation_complete: bool,
}

fn xyz(p: &Isometry3<f64>) -> [f64; 3] {
    let t = p.translation.vector;
    [t.x, t.y, t.z]
}

impl TeleopReport {
    /// The report of a finished run.
    pub fn new(
        task: String,
        stats: FrameStats,
        status: Status,
        hand: Option<Isometry3<f64>>,
        scene: Option<&Scene>,
    ) -> Self {
        let right = scene.and_then(|s| s.grippers.iter().find(|g| g.arm == Arm::Right));
        let settled: Vec<f64> = stats.frame_s.iter().skip(10).copied().collect();
        Self {
            task,
            frames: stats.frames,
            frame_ms: median(if settled.is_empty() {
                &stats.frame_s
            } else {
                &settled
            }) * 1e3,
            cloud_spacing: stats.spacing,
            target_format: stats.target_format.clone(),
            physics_rtf: median(&stats.rtf),
            frame_ms_training: (stats.frame_s_training.len() > 10)
                .then(|| median(&stats.frame_s_training[10..]) * 1e3),
            physics_rtf_training: (!stats.rtf_training.is_empty())
                .then(|| median(&stats.rtf_training)),
            training_steps: stats.training_steps,
            frame_parts_ms: stats.parts.mean_ms(),
            frame_parts_drained_ms: stats.parts_drained.mean_ms(),
            drained_frames: stats.drained_frames,
            event_to_session_ms: median(&stats.input_s) * 1e3,
            session_to_target_ms: status.median_latency_ms,
            worst_input_to_target_steps: status.worst_latency_steps,
            episodes_kept: status.kept,
            status,
            hand_target: hand.as_ref().map(xyz),
            tool: right.map(|g| xyz(&g.world_from_tool)),
            robot_target: right.map(|g| xyz(&g.world_from_target)),
            gripper_gap_m: right.map(|g| g.gap_m),
            xr_fallback: None,
            learner: None,
        }
    }

    /// A readable summary.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{}: {} frames, {:.1} ms a frame (median, cloud spacing {} px), physics {:.2}x real time, {} episodes kept\n",
            self.task,
            self.frames,
            self.frame_ms,
            self.cloud_spacing,
            self.physics_rtf,
            self.episodes_kept
        );
        if let Some(last) = &self.status.last {
            s += &format!(
                "last episode: {} in {} ticks ({}){}\n",
                if last.success { "success" } else { "failure" },
                last.ticks,
                last.detail,
                last.path
                    .as_ref()
                    .map(|p| format!(", {}", p.display()))
                    .unwrap_or_default()
            );
        }
        if let Some(why) = &self.xr_fallback {
            s += &format!("headset not used: {why}\n");
        }
        s
    }
}

/// Loads the trained model at `dir` once; each replay gets a fresh copy.
pub fn policy_maker(dir: &std::path::Path) -> anyhow::Result<session::PolicyMaker> {
    use anyhow::Context as _;
    let device = vril_learn::policy::device("flex")?;
    let model = vril_learn::policy::TrainedPolicy::open(dir, device)
        .with_context(|| format!("loading the policy {}", dir.display()))?;
    Ok(std::sync::Arc::new(move || {
        Ok(Box::new(mind::Network::new(model.clone())) as Box<dyn mind::ReplayPolicy>)
    }))
}

/// What `vril teleop` was asked.
pub struct TeleopOptions {
    /// The session.
    pub session: session::SessionConfig,
    /// Use a headset (falls back to the desktop window, saying why, when there is none).
    pub xr: bool,
    /// How the desktop window runs.
    pub desktop: desktop::DesktopOptions,
    /// How the headset runs.
    pub headset: headset::HeadsetOptions,
}

/// What a teleoperation run was and did.
pub enum Ran {
    /// The desktop window.
    Desktop(Box<TeleopReport>),
    /// The headset.
    Headset(Box<headset::XrReport>),
}

/// Runs `vril teleop`: the headset when asked and present, else the desktop window.
pub fn run(mut options: TeleopOptions) -> anyhow::Result<Ran> {
    use anyhow::Context as _;
    let mut fallback = None;
    if options.xr {
        // One OpenXR instance in the process at a time: the session's own opening is
        // the probe; only when it fails does the probe say what is missing.
        match crate::xr::XrHeadset::open(&crate::xr::XrOptions {
            validation: options.headset.validation,
        }) {
            Ok(h) => {
                options.session.input = session::Input::Xr;
                let report = headset::run_on(h, options.session, options.headset)
                    .context("the OpenXR headset session")?;
                return Ok(Ran::Headset(Box::new(report)));
            }
            Err(e) => match crate::xr::probe().missing() {
                Some(why) => {
                    eprintln!("vril teleop --xr: {why}\nstarting the desktop window instead");
                    fallback = Some(why);
                }
                // A headset is there but its session failed: that is an error.
                None => return Err(e.context("opening the OpenXR headset session")),
            },
        }
    }
    let gpu = vril_render::Gpu::new(&vril_render::GpuConfig::default())
        .context("a GPU (or Mesa's lavapipe) for the operator view")?;
    let mut report = desktop::run(&gpu, options.session, options.desktop)?;
    report.xr_fallback = fallback;
    Ok(Ran::Desktop(Box::new(report)))
}

/// Demonstrate a task yourself: a window (or a headset with --xr) shows the head
/// camera's cloud from a free camera; the mouse drives the right gripper; Enter
/// records an episode into the dataset, Enter again stops and judges it.
#[derive(clap::Args)]
pub struct TeleopCli {
    /// The task (kebab-case name, see `vril tasks`).
    #[arg(long)]
    pub task: String,
    /// Dataset directory episodes are recorded into (none: practice only).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// The first initial-state seed of the train split.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Record noise-free depth (the structured-light model is on by default).
    #[arg(long)]
    pub no_noise: bool,
    /// Use an OpenXR headset (without one: says what is missing, opens the window).
    /// The right controller's grip moves the gripper target, its trigger closes the
    /// gripper, squeeze is the clutch (the target holds while the hand moves), the
    /// menu (Touch and Index: A) records and stops, the left menu (Index: B) resets.
    /// On a simple controller (select and menu only): right select closes the
    /// gripper, left select is the clutch, right menu records, left menu resets.
    /// The panel (status, record, replay, the learner, the dataset) stands to the
    /// left of the table: point the right controller at it and the trigger clicks.
    #[arg(long)]
    pub xr: bool,
    /// With --xr: write both eyes' last images as xr-left.png and xr-right.png here.
    #[arg(long)]
    pub capture: Option<std::path::PathBuf>,
    /// With --xr: run under the Vulkan validation layer and count its errors.
    #[arg(long)]
    pub validation: bool,
    /// Draw this many frames, then stop (a recording in progress is kept).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Draw the cloud from samples N camera pixels apart (1, 2 or 2.5; default: chosen
    /// from the frame rate, 1 on a GPU): the window's head camera is rendered at 1/N of
    /// its resolution each way (640x480, 320x240, 256x192) and drawn whole.
    #[arg(long)]
    pub stride: Option<f32>,
    /// Stream recorded ticks to Rerun: spawn, save:OUT.rrd, connect:HOST:PORT or web (serves
    /// the web viewer on loopback and prints its URL).
    #[arg(long)]
    pub rerun: Option<crate::rerun_sink::RerunTarget>,
    /// A trained model to replay (P in the window) and take over from (T or any drag).
    #[arg(long)]
    pub policy: Option<std::path::PathBuf>,
    /// Write the run's report to this file five times a second (for programs that
    /// watch the session).
    #[arg(long)]
    pub status_file: Option<std::path::PathBuf>,
    /// The learner's training steps (L or the panel's button trains the small
    /// network on the `--out` dataset; the panel can change them).
    #[arg(long, default_value_t = 400)]
    pub train_steps: u64,
    /// Test states the panel's evaluation (V) runs the model on.
    #[arg(long, default_value_t = 20)]
    pub eval_episodes: u64,
    /// Print the run's report as JSON.
    #[arg(long)]
    pub json: bool,
}

impl TeleopCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        let Self {
            task,
            out,
            seed,
            no_noise,
            xr,
            frames,
            stride,
            policy,
            status_file,
            train_steps,
            eval_episodes,
            capture,
            validation,
            rerun,
            json,
        } = self;
        if !(1..=10_000_000).contains(&train_steps) || !(1..=100_000).contains(&eval_episodes) {
            anyhow::bail!(
                "--train-steps must be between 1 and 10000000 and --eval-episodes between 1 and 100000"
            );
        }
        if let Some(s) = stride
            && !vril_render::CLOUD_SPACINGS.contains(&s)
        {
            anyhow::bail!(
                "--stride {s}: the cloud is drawn at a spacing of {:?} camera pixels",
                vril_render::CLOUD_SPACINGS
            );
        }
        let rerun_target = rerun;
        let rerun = rerun_target
            .as_ref()
            .map(|r| crate::rerun_sink::open(r, "vril teleop"))
            .transpose()?;
        let options = TeleopOptions {
            session: session::SessionConfig {
                task: task.parse()?,
                split: vril_sim::tasks::Split::Train,
                first_seed: seed,
                out,
                noise: !no_noise,
                realtime: true,
                input: session::Input::Mouse,
                rerun: rerun.clone(),
                policy: policy.as_deref().map(policy_maker).transpose()?,
            },
            xr,
            desktop: desktop::DesktopOptions {
                frames,
                spacing: stride,
                status_file: status_file.clone(),
                circle_input: false,
                train_at_frame: None,
                model: policy.clone(),
                train_steps: Some(train_steps),
                eval_episodes: Some(eval_episodes),
                drain_frames: None,
            },
            headset: headset::HeadsetOptions {
                frames,
                capture,
                validation,
                status_file,
                model: policy.clone(),
                train_steps: Some(train_steps),
                eval_episodes: Some(eval_episodes),
            },
        };
        let ran = run(options)?;
        if let Some(rec) = &rerun {
            rec.flush_blocking()?;
        }
        match ran {
            Ran::Desktop(r) => crate::cli::print_result(json, &r.summary(), &r)?,
            Ran::Headset(r) => crate::cli::print_result(json, &r.summary(), &r)?,
        }
        crate::rerun_sink::linger(rerun_target.as_ref());
        Ok(())
    }
}
