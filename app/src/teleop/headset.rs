//! `vril teleop --xr`: the operator in a headset. Each eye is the operator view (the
//! gap-filled cloud of the head camera with the overlays) drawn from the eye's pose and
//! field of view; the right controller's grip pose moves the gripper target, the trigger
//! closes the gripper, the clutch holds the target still while the hand moves, and the
//! record and reset buttons do what Enter and R do on the desktop. The physics runs on
//! its own thread ([`super::session`]) and never waits on the runtime's frame loop.
//!
//! The unified frame: the reference space (the room) is placed in the world once, at
//! the first located frame, so that the eyes are just behind the robot's head, 40 cm
//! below it, facing forward ([`WORLD_EYE_FROM_HEAD`]). From then on the view and
//! the hand share that one frame: moving the controller 10 cm to the left moves the
//! target 10 cm to the left as seen in the headset.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use vril_render::projection::openxr_from_optical;
use vril_render::{
    CloudStyle, Eye, OperatorView, OverlayArrow, OverlayPoint, Overlays, RgbdTarget, SceneRenderer,
    ViewCamera,
};
use vril_sim::Arm;

use super::headset_panel::{HEADSET_CONTROLS, HeadsetPanel};
use super::input::HandTarget;
use super::panel::{Learner, PanelActions};
use super::session::{Request, Session, SessionConfig, Status};
use crate::xr::session::world_from_openxr_axes;
use crate::xr::{ControllerState, XrHeadset, XrOptions};

/// The head camera's operator frames: the Carmine's 30 Hz.
const CAMERA_PERIOD: Duration = Duration::from_micros(33_333);
/// The trigger closes the gripper past this value.
pub const TRIGGER_CLOSES_AT: f32 = 0.5;
/// Where the headset's eyes are placed at the start, from the robot's head camera (m).
pub const WORLD_EYE_FROM_HEAD: Vector3<f64> = Vector3::new(-0.15, 0.0, -0.4);
/// The longest wait for the runtime to make the session READY, or to end it.
const STATE_TIMEOUT: Duration = Duration::from_secs(30);

/// How the headset loop runs.
#[derive(Clone, Debug, Default)]
pub struct HeadsetOptions {
    /// End the session after this many frames submitted.
    pub frames: Option<u64>,
    /// Write both eyes' last images here as `xr-left.png` and `xr-right.png`.
    pub capture: Option<PathBuf>,
    /// The Vulkan validation layer on, its errors counted in the report.
    pub validation: bool,
    /// Write the run's state here (atomically) five times a second, for programs that
    /// watch the session (tests wait on it instead of sleeping).
    pub status_file: Option<PathBuf>,
    /// The model directory the session replays (`--policy`): the panel evaluates it.
    pub model: Option<PathBuf>,
    /// The learner's training steps to start with (the panel can change them).
    pub train_steps: Option<u64>,
    /// Test states the panel's evaluation runs, to start with.
    pub eval_episodes: Option<u64>,
}

/// The colour of the controller's ray and its pointer on the panel (linear RGBA).
const RAY_COLOUR: [f32; 4] = [0.95, 0.95, 1.0, 0.9];

/// What a headset run did (`--json` prints it as one object).
#[derive(Clone, Debug, serde::Serialize)]
pub struct XrReport {
    /// The task.
    pub task: String,
    /// The runtime's name and version.
    pub runtime: String,
    /// The system (headset) name.
    pub system: String,
    /// The view configuration.
    pub view_configuration: String,
    /// Each eye's recommended image size `[width, height]`.
    pub recommended_sizes: Vec<[u32; 2]>,
    /// The reference space (`stage` or `local`).
    pub reference_space: String,
    /// Every session state reached, in order.
    pub session_states: Vec<String>,
    /// Frames ended with a projection layer.
    pub frames_submitted: u64,
    /// Median time between submitted frames (ms), the first 10 left out.
    pub frame_ms: f64,
    /// Median physics real-time factor meanwhile.
    pub physics_rtf: f64,
    /// Each eye's last pose in the world `[x, y, z, qx, qy, qz, qw]` (OpenXR view frame).
    pub last_eye_poses: Vec<[f64; 7]>,
    /// The interaction profile bound to each hand.
    pub profiles: Profiles,
    /// The right grip's last pose in the reference space, when tracked.
    pub last_grip_pose: Option<[f64; 7]>,
    /// The right grip's last pose in the world.
    pub last_grip_world: Option<[f64; 7]>,
    /// The gripper target vril last sent (world).
    pub last_gripper_target: Option<[f64; 7]>,
    /// The trigger's last value.
    pub last_trigger: f32,
    /// The gripper's measured tool point at the end (world).
    pub tool: Option<[f64; 3]>,
    /// The gripper's measured opening at the end (m).
    pub gripper_gap_m: Option<f64>,
    /// Validation-layer errors (counted only with the layer on).
    pub validation_errors: u64,
    /// The first few of their messages.
    pub validation_messages: Vec<String>,
    /// The images written (`--capture`).
    pub captured: Vec<PathBuf>,
    /// Episodes kept in the dataset.
    pub episodes_kept: u32,
    /// Clicks on the panel (trigger presses released with the ray on it).
    pub panel_clicks: u64,
    /// The session's final status.
    pub status: Status,
}

/// The interaction profile bound to each hand (none until the runtime binds one).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Profiles {
    /// Left hand.
    pub left: Option<String>,
    /// Right hand.
    pub right: Option<String>,
}

fn pose7(p: &Isometry3<f64>) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    [t.x, t.y, t.z, q.i, q.j, q.k, q.w]
}

/// Where the reference space sits in the world: the mid-eye point `space_from_mid` goes
/// to `world_eye`, its heading (yaw about the room's up axis) to the world's +x.
pub fn world_from_space(
    space_from_mid: &Isometry3<f64>,
    world_eye: Vector3<f64>,
) -> Isometry3<f64> {
    let forward = space_from_mid.rotation * -Vector3::z();
    let flat = Vector3::new(forward.x, 0.0, forward.z);
    let yaw = if flat.norm() < 1e-6 {
        UnitQuaternion::identity()
    } else {
        // The heading that turns `flat` onto -z, about the room's up (y) axis.
        let angle = f64::atan2(flat.x, -flat.z);
        UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle)
    };
    Translation3::from(world_eye)
        * Isometry3::from_parts(Translation3::identity(), world_from_openxr_axes() * yaw)
        * Translation3::from(-space_from_mid.translation.vector)
}

/// The hand: the grip pose moves the target rigidly from where it was when the hand
/// engaged (the start of an episode, or the clutch's release), so nothing jumps.
#[derive(Clone, Debug)]
pub struct GripMapping {
    /// The commanded target and gripper.
    pub hand: HandTarget,
    /// `grip_from_target` at the engagement, when engaged.
    offset: Option<Isometry3<f64>>,
}

impl GripMapping {
    /// A hand at the gripper's pose.
    pub fn at(world_from_tool: Isometry3<f64>, closed: bool) -> Self {
        Self {
            hand: HandTarget::at(world_from_tool, closed),
            offset: None,
        }
    }

    /// One frame of the controller: `world_from_grip` when tracked, the trigger, the
    /// clutch, and the gripper's measured pose (where the clutch anchors).
    pub fn update(
        &mut self,
        world_from_grip: Option<&Isometry3<f64>>,
        trigger: f32,
        clutch: bool,
        world_from_tool: &Isometry3<f64>,
    ) {
        self.hand.closed = trigger > TRIGGER_CLOSES_AT;
        self.hand.set_clutch(clutch, world_from_tool);
        if clutch {
            self.offset = None;
            return;
        }
        let Some(grip) = world_from_grip else {
            // Tracking lost: the target stays, and re-engages when tracking is back.
            self.offset = None;
            return;
        };
        let offset = *self
            .offset
            .get_or_insert_with(|| grip.inverse() * self.hand.world_from_target);
        self.hand.follow(&(grip * offset));
    }
}

/// Runs the headset session until the runtime ends it or `options.frames` are
/// submitted.
pub fn run(config: SessionConfig, options: HeadsetOptions) -> anyhow::Result<XrReport> {
    let headset = XrHeadset::open(&XrOptions {
        validation: options.validation,
    })?;
    run_on(headset, config, options)
}

/// [`run`] on a headset already open.
pub fn run_on(
    mut headset: XrHeadset,
    config: SessionConfig,
    options: HeadsetOptions,
) -> anyhow::Result<XrReport> {
    // `headset` is dropped last: everything that holds its GPU goes before it.
    let report = drive(&mut headset, config, &options);
    // The runtime's session ends cleanly (STOPPING, EXITING) before it is destroyed.
    let started = Instant::now();
    if headset.running() {
        headset.request_exit()?;
    }
    while headset.running() && started.elapsed() < STATE_TIMEOUT {
        if !headset.poll_events()? {
            break;
        }
        if headset.running() {
            // The runtime keeps its frame loop while stopping: end frames empty.
            headset.frame(|_, _, _| Ok(()))?;
        } else {
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    let mut report = report?;
    report.session_states = headset.states.clone();
    let (errors, messages) = XrHeadset::validation_errors();
    report.validation_errors = errors;
    report.validation_messages = messages;
    Ok(report)
}

fn drive(
    headset: &mut XrHeadset,
    config: SessionConfig,
    options: &HeadsetOptions,
) -> anyhow::Result<XrReport> {
    let gpu = headset.gpu().clone();
    let task = config.task.as_str().to_owned();
    let mut learner = Learner::new(
        config.out.clone(),
        options.model.clone(),
        options.train_steps.unwrap_or(400),
        options.eval_episodes.unwrap_or(20),
    );
    // The physics thread renders the recorded observations on a device of its own: the
    // runtime submits to the headset device's queue from this thread (acquire, release,
    // end frame), and a Vulkan queue may not be used by two threads at once (the
    // validation layer's threading check caught the physics thread's submissions racing
    // the runtime's while recording).
    let physics_gpu = vril_render::Gpu::new(&vril_render::GpuConfig::default())
        .context("a GPU (or Mesa's lavapipe) for the recorded head camera")?;
    let session = Session::start(&physics_gpu, config)?;
    let (scene, _) = session.scene();
    let mut scene = scene.context("the session published no scene")?;
    let head_camera = scene.head_camera;
    let mut head =
        RgbdTarget::new(&gpu, head_camera.intrinsics).context("the head camera target")?;
    let mut scene_renderer = SceneRenderer::new(&gpu);
    let mut view = OperatorView::new(&gpu);
    view.stride = 1;
    // Where the headset's eyes start in the world: just behind the robot's head and
    // lower, as a seated person's over the table (a headset cannot be pitched for the
    // person, so the table must be below the eyes, not far below).
    let world_eye = head_camera.world_from_camera.translation.vector + WORLD_EYE_FROM_HEAD;
    let mut panel = HeadsetPanel::new(&gpu, &mut view, super::headset_panel::placement(world_eye));
    let mut record_button: Option<egui::Rect> = None;
    let mut placement: Option<Isometry3<f64>> = None;
    let mut mapping: Option<(u64, GripMapping)> = None;
    let mut scene_number = u64::MAX;
    let mut camera_rendered: Option<Instant> = None;
    let mut last_frame: Option<Instant> = None;
    let mut frame_s = Vec::new();
    let mut rtf = Vec::new();
    let mut last_eyes = Vec::new();
    let mut last_controllers = ControllerState::default();
    let mut captured = Vec::new();
    let waiting = Instant::now();
    let mut status_written: Option<Instant> = None;
    let mut session = session;
    loop {
        if !headset.poll_events()? {
            break;
        }
        if options
            .frames
            .is_some_and(|n| headset.frames_submitted >= n)
        {
            break;
        }
        if !headset.running() {
            if waiting.elapsed() > STATE_TIMEOUT && headset.frames_submitted == 0 {
                anyhow::bail!(
                    "the OpenXR session did not become READY within {} s (states: {})",
                    STATE_TIMEOUT.as_secs(),
                    headset.states.join(", ")
                );
            }
            std::thread::sleep(Duration::from_millis(5));
            continue;
        }
        let status = session.status();
        if let Some(e) = &status.error
            && !session.running()
        {
            anyhow::bail!("the physics thread stopped: {e}");
        }
        let (latest, number) = session.scene();
        if let Some(s) = latest {
            scene = s;
        }
        if number != scene_number && camera_rendered.is_none_or(|t| t.elapsed() >= CAMERA_PERIOD) {
            scene_renderer.upload(&scene);
            scene_renderer.render(&mut head, &scene.head_camera.world_from_camera);
            scene_number = number;
            camera_rendered = Some(Instant::now());
        }
        let frame_index = headset.frames_submitted;
        let last = options.frames.is_some_and(|n| frame_index + 1 == n);
        let right = scene.grippers.iter().find(|g| g.arm == Arm::Right).cloned();
        let outcome = headset.frame(|gpu, controllers, eyes| {
            // The room is placed in the world at the first located frame.
            let mid = {
                let a = eyes[0].space_from_eye;
                let b = eyes[eyes.len() - 1].space_from_eye;
                Isometry3::from_parts(
                    Translation3::from((a.translation.vector + b.translation.vector) / 2.0),
                    a.rotation.slerp(&b.rotation, 0.5),
                )
            };
            let world_from_space =
                *placement.get_or_insert_with(|| world_from_space(&mid, world_eye));
            last_controllers = controllers.clone();
            let grip = controllers.grip.map(|p| world_from_space * p);
            // The panel first: while the ray is on it, the trigger is its button.
            let pointing = panel.pointing(grip.as_ref());
            let closed = mapping.as_ref().is_some_and(|(_, m)| m.hand.closed);
            let mut actions = PanelActions::default();
            let panels_trigger = panel.frame(
                gpu,
                pointing.as_ref(),
                controllers.trigger > TRIGGER_CLOSES_AT,
                // Runs only when the panel is drawn (the learner's curves are copied
                // for the drawing, not every frame).
                |ui| {
                    actions = super::panel::contents(
                        ui,
                        &task,
                        &status,
                        closed,
                        &learner.view(),
                        &HEADSET_CONTROLS,
                    );
                },
            )?;
            record_button = actions.record_button.or(record_button);
            learner.apply(&actions, &session, &task);
            if actions.take_over && status.driver.automatic() {
                session.request(Request::TakeOver);
            }
            for r in actions.requests {
                session.request(r);
            }
            if let Some(g) = &right {
                // A new episode (reset) re-anchors the hand at the gripper.
                if mapping.as_ref().is_none_or(|(e, _)| *e != status.episode) {
                    mapping = Some((status.episode, GripMapping::at(g.world_from_tool, g.closed)));
                }
                if let Some((episode, m)) = mapping.as_mut() {
                    if status.driver.automatic() {
                        *m = GripMapping::at(g.world_from_target, g.closed);
                    } else {
                        // The gripper keeps its state while the trigger is the panel's.
                        let trigger = if panels_trigger {
                            if m.hand.closed { 1.0 } else { 0.0 }
                        } else {
                            controllers.trigger
                        };
                        m.update(
                            grip.as_ref(),
                            trigger,
                            controllers.clutch,
                            &g.world_from_tool,
                        );
                        session.set_hand(*episode, &m.hand.world_from_target, m.hand.closed);
                    }
                }
            }
            if controllers.record_pressed {
                session.request(if status.recording {
                    Request::StopRecording
                } else {
                    Request::StartRecording
                });
            }
            if controllers.reset_pressed {
                session.request(Request::Reset);
            }
            let mut overlays = Overlays::from_scene(
                &scene,
                Some(super::desktop::hud(
                    &task,
                    &status,
                    waiting.elapsed().as_secs_f64(),
                )),
            );
            if let Some((_, m)) = &mapping {
                for g in overlays.grippers.iter_mut().filter(|g| g.arm == Arm::Right) {
                    g.world_from_target = m.hand.world_from_target;
                    g.closed = m.hand.closed;
                }
            }
            overlays.panels.push(panel.quad);
            if let Some(p) = &pointing {
                overlays.arrows.push(OverlayArrow {
                    from: p.from,
                    to: p.world,
                    colour: RAY_COLOUR,
                });
                overlays.points.push(OverlayPoint {
                    world: p.world,
                    radius_m: 0.004,
                    colour: RAY_COLOUR,
                });
            }
            let targets: Vec<Eye<'_>> = eyes
                .iter()
                .map(|e| Eye {
                    camera: ViewCamera {
                        world_from_view: world_from_space
                            * e.space_from_eye
                            * openxr_from_optical(),
                        frustum: e.frustum,
                    },
                    target: e.view,
                    format: e.format,
                    width: e.width,
                    height: e.height,
                    scissor: None,
                })
                .collect();
            view.render(&head, &overlays, CloudStyle::Surface, &targets)?;
            last_eyes = eyes
                .iter()
                .map(|e| pose7(&(world_from_space * e.space_from_eye)))
                .collect();
            if last && let Some(dir) = &options.capture {
                std::fs::create_dir_all(dir)
                    .with_context(|| format!("creating {}", dir.display()))?;
                for (e, name) in eyes.iter().zip(["xr-left.png", "xr-right.png"]) {
                    let rgba = XrHeadset::read_eye(gpu, e)?;
                    let path = dir.join(name);
                    vril_render::image::write_png_rgba(&path, e.width, e.height, &rgba)?;
                    captured.push(path);
                }
            }
            Ok(())
        })?;
        if let Some(path) = &options.status_file
            && status_written.is_none_or(|t| t.elapsed() >= Duration::from_millis(200))
        {
            let right = scene.grippers.iter().find(|g| g.arm == Arm::Right);
            let live = serde_json::json!({
                "frames_submitted": headset.frames_submitted,
                "session_state": headset.state(),
                "grip_pose": last_controllers.grip.as_ref().map(pose7),
                "trigger": last_controllers.trigger,
                "clutch": last_controllers.clutch,
                "gripper_target": mapping.as_ref().map(|(_, m)| pose7(&m.hand.world_from_target)),
                "tool": right.map(|g| pose7(&g.world_from_tool)),
                "gripper_gap_m": right.map(|g| g.gap_m),
                "status": session.status(),
                "panel": {
                    "room_from_panel": placement.map(|w| pose7(&(w.inverse() * panel.quad.world_from_panel))),
                    "world_from_panel": pose7(&panel.quad.world_from_panel),
                    "size_m": panel.quad.size_m,
                    "size_points": super::headset_panel::PANEL_POINTS,
                    "pointer": panel.pointer().map(|p| [p.x, p.y]),
                    "record_button": record_button.map(|r| [r.min.x, r.min.y, r.max.x, r.max.y]),
                    "clicks": panel.clicks,
                    "draws": panel.draws,
                },
                "learner": learner.status(),
                "validation_errors": XrHeadset::validation_errors().0,
                "validation_messages": XrHeadset::validation_errors().1,
            });
            vril_learn::policy::write_atomically(path, &serde_json::to_vec_pretty(&live)?)
                .with_context(|| format!("writing the status file {}", path.display()))?;
            status_written = Some(Instant::now());
        }
        if outcome.rendered {
            let now = Instant::now();
            if let Some(t) = last_frame {
                frame_s.push((now - t).as_secs_f64());
            }
            last_frame = Some(now);
            if status.real_time_factor > 0.0 {
                rtf.push(status.real_time_factor);
            }
        }
    }
    let world_from_space = placement.unwrap_or_else(Isometry3::identity);
    let hand = mapping.as_ref().map(|(_, m)| m.hand.world_from_target);
    drop(view);
    drop(scene_renderer);
    drop(head);
    let final_status = session.stop()?;
    let settled: Vec<f64> = frame_s.iter().skip(10).copied().collect();
    let right = scene.grippers.iter().find(|g| g.arm == Arm::Right);
    Ok(XrReport {
        task,
        runtime: headset.runtime.clone(),
        system: headset.system_name.clone(),
        view_configuration: headset.view_configuration.clone(),
        recommended_sizes: headset.recommended.clone(),
        reference_space: headset.space_kind.clone(),
        session_states: Vec::new(),
        frames_submitted: headset.frames_submitted,
        frame_ms: super::median(if settled.is_empty() {
            &frame_s
        } else {
            &settled
        }) * 1e3,
        physics_rtf: super::median(&rtf),
        last_eye_poses: last_eyes,
        profiles: Profiles {
            left: headset.profiles[0].clone(),
            right: headset.profiles[1].clone(),
        },
        last_grip_pose: last_controllers.grip.as_ref().map(pose7),
        last_grip_world: last_controllers
            .grip
            .map(|g| pose7(&(world_from_space * g))),
        last_gripper_target: hand.as_ref().map(pose7),
        last_trigger: last_controllers.trigger,
        tool: right.map(|g| {
            let t = g.world_from_tool.translation.vector;
            [t.x, t.y, t.z]
        }),
        gripper_gap_m: right.map(|g| g.gap_m),
        validation_errors: 0,
        validation_messages: Vec::new(),
        captured,
        episodes_kept: final_status.kept,
        panel_clicks: panel.clicks,
        status: final_status,
    })
}

impl XrReport {
    /// A readable summary.
    pub fn summary(&self) -> String {
        let mut s = format!(
            "{} in {} ({}, {} eyes of {}): {} frames submitted, {:.1} ms a frame (median), physics {:.2}x real time\nsession states: {}\n",
            self.task,
            self.runtime,
            self.system,
            self.recommended_sizes.len(),
            self.recommended_sizes
                .first()
                .map_or("?".into(), |[w, h]| format!("{w}x{h}")),
            self.frames_submitted,
            self.frame_ms,
            self.physics_rtf,
            self.session_states.join(" -> "),
        );
        s += &format!(
            "profiles: left {}, right {}\n",
            self.profiles.left.as_deref().unwrap_or("none"),
            self.profiles.right.as_deref().unwrap_or("none")
        );
        if let Some(t) = &self.last_gripper_target {
            s += &format!(
                "gripper target ({:.3}, {:.3}, {:.3}) m, trigger {:.2}\n",
                t[0], t[1], t[2], self.last_trigger
            );
        }
        s += &format!(
            "{} episodes kept; {} validation errors\n",
            self.episodes_kept, self.validation_errors
        );
        for p in &self.captured {
            s += &format!("wrote {}\n", p.display());
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_room_is_placed_so_the_eye_is_where_asked_facing_forward() {
        // An eye 1.6 m up, looking along the room's +x (a quarter turn from -z).
        let eye = Isometry3::from_parts(
            Translation3::new(0.3, 1.6, -0.2),
            UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -std::f64::consts::FRAC_PI_2),
        );
        let world_eye = Vector3::new(-0.1, 0.0, 1.5);
        let w = world_from_space(&eye, world_eye);
        let placed = w * eye;
        assert!((placed.translation.vector - world_eye).norm() < 1e-9);
        // The eye's forward (-z of the OpenXR view) is the world's +x; its up is +z.
        let forward = placed.rotation * -Vector3::z();
        let up = placed.rotation * Vector3::y();
        assert!(
            (forward - Vector3::x()).norm() < 1e-9,
            "forward {forward:?}"
        );
        assert!((up - Vector3::z()).norm() < 1e-9, "up {up:?}");
    }

    #[test]
    fn the_grip_moves_the_target_rigidly_and_the_clutch_holds_it() {
        let tool = Isometry3::translation(0.6, -0.2, 0.8);
        let mut m = GripMapping::at(tool, false);
        let grip0 = Isometry3::translation(0.1, 0.0, 1.0);
        m.update(Some(&grip0), 0.0, false, &tool);
        assert_eq!(m.hand.world_from_target, tool, "engaging moves nothing");
        let grip1 = Isometry3::translation(0.1, 0.05, 1.02);
        m.update(Some(&grip1), 0.9, false, &tool);
        let moved = m.hand.world_from_target.translation.vector - tool.translation.vector;
        assert!((moved - Vector3::new(0.0, 0.05, 0.02)).norm() < 1e-12);
        assert!(m.hand.closed, "the trigger closes");
        // Clutch: the target goes to the gripper's measured pose and stays.
        let measured = Isometry3::translation(0.61, -0.15, 0.81);
        m.update(
            Some(&Isometry3::translation(0.5, 0.5, 0.5)),
            0.9,
            true,
            &measured,
        );
        assert_eq!(m.hand.world_from_target, measured);
        // Released: the hand moves on from there, without a jump.
        let grip2 = Isometry3::translation(0.5, 0.5, 0.5);
        m.update(Some(&grip2), 0.0, false, &measured);
        let jump =
            (m.hand.world_from_target.translation.vector - measured.translation.vector).norm();
        assert!(jump < 1e-12, "jumped {jump} m on release");
        m.update(
            Some(&Isometry3::translation(0.5, 0.52, 0.5)),
            0.0,
            false,
            &measured,
        );
        let moved = m.hand.world_from_target.translation.vector - measured.translation.vector;
        assert!(
            (moved - Vector3::new(0.0, 0.02, 0.0)).norm() < 1e-12,
            "moved {moved:?}"
        );
        assert!(!m.hand.closed);
    }
}
