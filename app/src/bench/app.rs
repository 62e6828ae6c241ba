//! `vril bench app`: the desktop teleoperation loop at 1280x720 with the physics
//! running and a hand moving on its own (a 5 cm circle, one turn in 4 s): frame time,
//! the physics' real-time factor meanwhile, and how long an input waits for the
//! controller; the same with the learner training in the background
//! (`frame_ms_training`); and a policy's headless replay speed (`replay_rtf`). Where a
//! frame's time goes comes twice: each part's wall time in the loop as it runs
//! (`frame_parts_ms`), and each part's time with the GPU drained after it, so that the
//! GPU work it submitted is counted in it (`frame_parts_drained_ms`, from
//! [`DRAINED_FRAMES`] frames drawn between the two timed phases). Needs a display (Xvfb
//! does).

use std::sync::Arc;
use std::time::{Duration, Instant};

use serde::Serialize;
use vril_render::{Gpu, GpuConfig};
use vril_sim::tasks::{Split, TaskName};

use crate::machine::Machine;
use crate::teleop::FramePartMs;
use crate::teleop::desktop::{self, DesktopOptions};
use crate::teleop::mind::{Opaque, ReplayPolicy};
use crate::teleop::session::{Driver, PolicyMaker, Request, Session, SessionConfig, Status};

/// Frames drawn with the GPU drained after each part, for the breakdown.
pub const DRAINED_FRAMES: u64 = 30;

/// Result of `vril bench app`.
#[derive(Clone, Debug, Serialize)]
pub struct AppBench {
    /// The adapter: name (backend, device type).
    pub adapter: String,
    /// Whether it is a CPU rasteriser (figures are then CPU figures).
    pub cpu_adapter: bool,
    /// Window size (pixels).
    pub window: [u32; 2],
    /// Frames drawn.
    pub frames: u64,
    /// Median frame time (ms) after the first 10.
    pub frame_ms: f64,
    /// Frames per second from the median.
    pub fps: f64,
    /// The cloud's sample spacing the loop settled at (camera pixels).
    pub cloud_spacing: f32,
    /// The format of the window's surface the loop drew into.
    pub surface_format: String,
    /// Each part's mean wall milliseconds a frame in the loop as it runs (the first 10
    /// frames left out; a part that waits for the GPU counts the wait); they add up to
    /// the mean frame time (`frame_ms` is the median).
    pub frame_parts_ms: Vec<FramePartMs>,
    /// Each part's mean milliseconds a frame with the GPU drained after it.
    pub frame_parts_drained_ms: Vec<FramePartMs>,
    /// Frames drawn drained.
    pub drained_frames: u64,
    /// Median physics real-time factor while the window ran.
    pub physics_rtf: f64,
    /// Median time from the hand's update to the controller taking it (ms).
    pub input_to_target_ms: f64,
    /// The longest such wait (physics steps of 1 ms).
    pub worst_input_to_target_steps: u64,
    /// Median frame time (ms) with the learner training the `small` network on 10
    /// scripted demonstrations in the background.
    pub frame_ms_training: f64,
    /// Median physics real-time factor meanwhile.
    pub physics_rtf_training: f64,
    /// Training steps done meanwhile.
    pub training_steps: u64,
    /// A policy replayed closed-loop as fast as it goes, headless (rendering its
    /// observations, recording in memory): simulated seconds per wall second.
    pub replay_rtf: f64,
    /// What was replayed.
    pub replay_policy: String,
    /// The host.
    pub machine: Machine,
}

/// Replays `maker`'s policy for one episode of `task` as fast as it goes; simulated
/// seconds per wall second.
pub fn replay_rtf(gpu: &Gpu, task: TaskName, maker: PolicyMaker) -> anyhow::Result<f64> {
    let session = Session::start(
        gpu,
        SessionConfig {
            task,
            split: Split::Test,
            first_seed: 0,
            out: None,
            noise: true,
            realtime: false,
            input: crate::teleop::session::Input::Mouse,
            rerun: None,
            policy: Some(maker),
        },
    )?;
    session.request(Request::Replay);
    let wait = |session: &Session, ok: &dyn Fn(&Status) -> bool| -> anyhow::Result<Status> {
        loop {
            let s = session.status();
            if ok(&s) {
                return Ok(s);
            }
            if !session.running() {
                anyhow::bail!("the session stopped: {:?}", s.error);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    };
    let started = wait(&session, &|s| s.recording && s.driver == Driver::Policy)?;
    let t0 = Instant::now();
    let first = started.tick;
    let s = wait(&session, &|s| s.tick >= first + 50 || !s.recording)?;
    let rtf = f64::from(s.tick - first) * 0.1 / t0.elapsed().as_secs_f64();
    session.stop()?;
    Ok(rtf)
}

/// Runs the desktop loop for `frames` frames on `task`, then [`DRAINED_FRAMES`] with
/// the GPU drained after each part of a frame, then `frames` more with the learner training in the background on 10 scripted demonstrations, then replays
/// `policy` headless (a model directory; none: a policy that stands still, so the
/// figure is the loop's own cost).
pub fn app(
    frames: u64,
    task: TaskName,
    policy: Option<&std::path::Path>,
) -> anyhow::Result<AppBench> {
    let gpu = Gpu::new(&GpuConfig::default())?;
    // Demonstrations for the training half of the run, made here.
    let scratch = std::env::temp_dir().join(format!("vril-bench-app-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    let data = scratch.join("data");
    crate::demo::demo(
        &crate::demo::DemoConfig {
            task,
            split: Split::Train,
            first_seed: 0,
            episodes: 10,
            out: data.clone(),
            jobs: 2,
            shard: crate::episodes::Shard::ALL,
            noise: true,
            keep_failures: false,
            hd_camera: false,
            disturbance_m: 0.0,
            disturbance_scope: vril_sim::operator::DisturbanceScope::Everywhere,
            rerun: None,
        },
        false,
    )?;
    let config = SessionConfig {
        task,
        split: Split::Train,
        first_seed: 0,
        out: None,
        noise: true,
        realtime: true,
        input: crate::teleop::session::Input::Mouse,
        rerun: None,
        policy: None,
    };
    let report = desktop::run(
        &gpu,
        config,
        DesktopOptions {
            frames: Some(2 * frames + DRAINED_FRAMES),
            circle_input: true,
            drain_frames: Some(frames..frames + DRAINED_FRAMES),
            train_at_frame: Some((frames + DRAINED_FRAMES, data, scratch.join("model"))),
            ..DesktopOptions::default()
        },
    )?;
    let _ = std::fs::remove_dir_all(&scratch);
    let (maker, replay_policy): (PolicyMaker, String) = match policy {
        Some(dir) => (crate::teleop::policy_maker(dir)?, dir.display().to_string()),
        None => (
            Arc::new(
                || Ok(Box::new(Opaque(vril_sim::policy::StandStill)) as Box<dyn ReplayPolicy>),
            ),
            "stand-still (no network)".to_owned(),
        ),
    };
    let replay_rtf = replay_rtf(&gpu, task, maker)?;
    let adapter = gpu.adapter_line();
    let mut machine = Machine::detect();
    machine.gpu = Some(adapter.clone());
    Ok(AppBench {
        cpu_adapter: gpu.info.device_type == vril_render::wgpu::DeviceType::Cpu,
        adapter,
        window: [desktop::WINDOW_SIZE.0, desktop::WINDOW_SIZE.1],
        frames: report.frames,
        frame_ms: report.frame_ms,
        fps: if report.frame_ms > 0.0 {
            1e3 / report.frame_ms
        } else {
            0.0
        },
        cloud_spacing: report.cloud_spacing,
        surface_format: report.target_format.clone(),
        frame_parts_ms: report.frame_parts_ms,
        frame_parts_drained_ms: report.frame_parts_drained_ms,
        drained_frames: report.drained_frames,
        physics_rtf: report.physics_rtf,
        input_to_target_ms: report.session_to_target_ms,
        worst_input_to_target_steps: report.worst_input_to_target_steps,
        frame_ms_training: report.frame_ms_training.unwrap_or(0.0),
        physics_rtf_training: report.physics_rtf_training.unwrap_or(0.0),
        training_steps: report.training_steps,
        replay_rtf,
        replay_policy,
        machine,
    })
}

impl AppBench {
    /// The human-readable report.
    pub fn report(&self) -> String {
        let mut s = format!("vril bench app — adapter {}\n", self.adapter);
        if self.cpu_adapter {
            s += "(a CPU rasteriser: these are CPU figures, not GPU ones)\n";
        }
        s += &format!("machine: {}\n", self.machine.line());
        s += &format!(
            "desktop loop {}x{}: {:.1} ms a frame ({:.1} fps, cloud spacing {} px, surface {}), {} frames\n",
            self.window[0],
            self.window[1],
            self.frame_ms,
            self.fps,
            self.cloud_spacing,
            self.surface_format,
            self.frames
        );
        let line = |parts: &[FramePartMs]| {
            let total: f64 = parts.iter().map(|p| p.ms).sum();
            let each: Vec<String> = parts
                .iter()
                .map(|p| format!("{} {:.1}", p.part, p.ms))
                .collect();
            format!("{} (sum {total:.1} ms, means)", each.join(", "))
        };
        s += &format!(
            "  where it goes, as it runs: {}\n",
            line(&self.frame_parts_ms)
        );
        s += &format!(
            "  with the GPU drained after each part ({} frames): {}\n",
            self.drained_frames,
            line(&self.frame_parts_drained_ms)
        );
        s += &format!("physics during it: {:.2}x real time\n", self.physics_rtf);
        s += &format!(
            "input to controller target: {:.1} ms median, at most {} physics steps\n",
            self.input_to_target_ms, self.worst_input_to_target_steps
        );
        s += &format!(
            "with the learner training meanwhile: {:.1} ms a frame, physics {:.2}x real time, {} training steps\n",
            self.frame_ms_training, self.physics_rtf_training, self.training_steps
        );
        s += &format!(
            "policy replay, headless, as fast as it goes: {:.1}x real time ({})\n",
            self.replay_rtf, self.replay_policy
        );
        s
    }
}
