//! The desktop teleoperation window: winit, a wgpu surface, egui. The operator view
//! (the gap-filled cloud from the free camera, with the markers, the intent arrow, the
//! target ghost and the HUD) is drawn offscreen at the size of the 3-D area and shown
//! as an egui image beside the panel; the mouse over it drives the camera and the
//! gripper target. The physics runs on its own thread ([`super::session`]); this loop
//! only reads its latest scene and sends it the hand.

use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context;
use nalgebra::Vector3;
use vril_render::{
    CloudSpacing, CloudStyle, Eye, Gpu, Hud, OperatorView, Overlays, RgbdTarget, SceneRenderer,
};
use vril_sim::camera::CameraIntrinsics;
use vril_sim::{Arm, Scene};
use winit::application::ApplicationHandler;
use winit::event::WindowEvent;
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

use super::input::{FreeCamera, HandTarget};
use super::learner::BackgroundTraining;
use super::panel::{Learner, LearnerView, PanelActions};
use super::session::{Driver, HEAD_STEP_RAD, Request, Session, SessionConfig, Status};
use super::{FRAME_PARTS, FrameKind, FrameStats, TeleopReport};

/// The window's size at start (logical pixels).
pub const WINDOW_SIZE: (u32, u32) = (1280, 720);
/// Width of the side panel (points).
pub const PANEL_WIDTH: f32 = 260.0;
/// The head camera's operator frames: the Carmine's 30 Hz.
const CAMERA_PERIOD: Duration = Duration::from_micros(33_333);
/// The frame time the desktop loop keeps to (20 frames a second), lowering the cloud's
/// sample density when it cannot.
pub const FRAME_BUDGET_S: f64 = 0.045;
/// The window title (tests find the window by it).
pub const TITLE: &str = "vril teleop";

/// Runs the desktop window until it is closed or `frames` frames are drawn.
pub fn run(
    gpu: &Gpu,
    config: SessionConfig,
    options: DesktopOptions,
) -> anyhow::Result<TeleopReport> {
    let event_loop = EventLoop::new().map_err(|e| {
        anyhow::anyhow!(
            "no display to open the teleoperation window on ({e}); set DISPLAY, or run under Xvfb"
        )
    })?;
    event_loop.set_control_flow(ControlFlow::Poll);
    let mut app = App {
        gpu: gpu.clone(),
        config: Some(config),
        options,
        window: None,
        error: None,
        report: None,
    };
    event_loop
        .run_app(&mut app)
        .context("the window's event loop")?;
    if let Some(e) = app.error {
        return Err(e);
    }
    app.report
        .context("the window closed before it opened (no display?)")
}

/// How the desktop loop runs.
#[derive(Clone, Debug, Default)]
pub struct DesktopOptions {
    /// Draw this many frames, then close.
    pub frames: Option<u64>,
    /// A fixed cloud sample spacing, one of [`vril_render::CLOUD_SPACINGS`] (none:
    /// chosen from frame times).
    pub spacing: Option<f32>,
    /// Write the run's report here (atomically) five times a second, for programs that
    /// watch the session (tests wait on it instead of sleeping).
    pub status_file: Option<std::path::PathBuf>,
    /// Move the hand on a 5 cm circle by itself (the benchmark's stand-in for a person).
    pub circle_input: bool,
    /// At this frame, start the learner training on this dataset into this model
    /// directory, as the panel's button does (the benchmark's training phase).
    pub train_at_frame: Option<(u64, std::path::PathBuf, std::path::PathBuf)>,
    /// The model directory the session replays (`--policy`): the panel evaluates it.
    pub model: Option<std::path::PathBuf>,
    /// The learner's training steps to start with (the panel can change them).
    pub train_steps: Option<u64>,
    /// Test states the panel's evaluation runs, to start with.
    pub eval_episodes: Option<u64>,
    /// Frames (by number, from 0) drawn with the GPU drained after each part of the
    /// frame, for the benchmark's breakdown of where a frame's time goes; they are left
    /// out of the frame time and of the cloud spacing's choice.
    pub drain_frames: Option<std::ops::Range<u64>>,
}

/// The head camera's target at its full resolution divided by `spacing`.
fn head_target(gpu: &Gpu, full: &CameraIntrinsics, spacing: f32) -> anyhow::Result<RgbdTarget> {
    let k = vril_render::cloud_intrinsics(full, spacing);
    RgbdTarget::new(gpu, k)
        .with_context(|| format!("the head camera target at {}x{}", k.width, k.height))
}

/// Times the parts of one frame ([`FRAME_PARTS`]), draining the GPU at the end of each
/// when asked.
struct PartClock {
    last: Instant,
    drain: bool,
    s: [f64; FRAME_PARTS.len()],
}

impl PartClock {
    fn new(drain: bool) -> Self {
        Self {
            last: Instant::now(),
            drain,
            s: [0.0; FRAME_PARTS.len()],
        }
    }

    /// Ends part `i` (an index into [`FRAME_PARTS`]) now.
    fn end(&mut self, gpu: &Gpu, i: usize) -> anyhow::Result<()> {
        if self.drain {
            gpu.wait()?;
        }
        let now = Instant::now();
        self.s[i] += (now - self.last).as_secs_f64();
        self.last = now;
        Ok(())
    }
}

struct App {
    gpu: Gpu,
    config: Option<SessionConfig>,
    options: DesktopOptions,
    window: Option<Desktop>,
    error: Option<anyhow::Error>,
    report: Option<TeleopReport>,
}

impl App {
    fn fail(&mut self, el: &ActiveEventLoop, e: anyhow::Error) {
        self.error = Some(e);
        self.close(el);
    }

    fn close(&mut self, el: &ActiveEventLoop) {
        if let Some(d) = self.window.take() {
            match d.finish() {
                Ok(r) => self.report = Some(r),
                Err(e) => {
                    if self.error.is_none() {
                        self.error = Some(e);
                    }
                }
            }
        }
        el.exit();
    }
}

impl ApplicationHandler for App {
    fn resumed(&mut self, el: &ActiveEventLoop) {
        let Some(config) = self.config.take() else {
            return;
        };
        match Desktop::open(el, &self.gpu, config, self.options.clone()) {
            Ok(d) => self.window = Some(d),
            Err(e) => self.fail(el, e),
        }
    }

    fn window_event(&mut self, el: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(d) = self.window.as_mut() else {
            return;
        };
        let arrived = Instant::now();
        let response = d.egui_state.on_window_event(&d.window, &event);
        if response.repaint {
            d.last_event = Some(arrived);
        }
        match event {
            WindowEvent::CloseRequested => self.close(el),
            WindowEvent::Resized(size) => d.resize(size.width, size.height),
            WindowEvent::RedrawRequested => {
                match d.frame() {
                    Ok(true) => {}
                    Ok(false) => self.close(el),
                    Err(e) => self.fail(el, e),
                }
                if let Some(d) = self.window.as_ref()
                    && self.options.frames.is_some_and(|n| d.stats.frames >= n)
                {
                    self.close(el);
                }
            }
            _ => {}
        }
    }

    fn about_to_wait(&mut self, _el: &ActiveEventLoop) {
        if let Some(d) = &self.window {
            d.window.request_redraw();
        }
    }
}

/// The open window and everything it draws with.
struct Desktop {
    window: Arc<Window>,
    gpu: Gpu,
    surface: vril_render::wgpu::Surface<'static>,
    surface_config: vril_render::wgpu::SurfaceConfiguration,
    egui_ctx: egui::Context,
    egui_state: egui_winit::State,
    egui_renderer: egui_wgpu::Renderer,
    scene_renderer: SceneRenderer,
    /// The head camera's operator frames, rendered at its full resolution divided by
    /// the cloud's sample spacing and drawn whole (at the view's stride 1): a grid of
    /// samples that far apart, for a quarter of the render at 2.
    head: RgbdTarget,
    /// The head camera at its full resolution.
    head_intrinsics: CameraIntrinsics,
    /// The cloud's sample spacing now: what the head camera's resolution is divided by.
    cloud_spacing: f32,
    /// The head camera must be rendered again (its resolution changed).
    head_stale: bool,
    view: OperatorView,
    /// Chooses the cloud's sample spacing from frame times (none: fixed by the caller).
    spacing: Option<CloudSpacing>,
    session: Session,
    task: String,
    camera: FreeCamera,
    hand: Option<HandTarget>,
    hand_episode: u64,
    scene: Option<Arc<Scene>>,
    scene_number: u64,
    camera_rendered: Option<Instant>,
    status: Status,
    stats: FrameStats,
    last_event: Option<Instant>,
    started: Instant,
    options: DesktopOptions,
    show_mind: bool,
    /// Training on the dataset episodes are recorded into, and evaluating the model.
    learner: Learner,
    status_written: Option<Instant>,
    circle_centre: Option<(u64, Vector3<f64>)>,
}

impl Desktop {
    fn open(
        el: &ActiveEventLoop,
        gpu: &Gpu,
        config: SessionConfig,
        options: DesktopOptions,
    ) -> anyhow::Result<Self> {
        let spacing = options.spacing;
        let task = config.task.as_str().to_owned();
        let dataset = config.out.clone();
        let attributes = Window::default_attributes()
            .with_title(TITLE)
            .with_inner_size(winit::dpi::LogicalSize::new(WINDOW_SIZE.0, WINDOW_SIZE.1));
        let window = Arc::new(
            el.create_window(attributes)
                .context("opening the teleoperation window")?,
        );
        let surface = gpu
            .instance
            .create_surface(Arc::clone(&window))
            .context("a wgpu surface for the window")?;
        let caps = surface.get_capabilities(&gpu.adapter);
        // On a CPU adapter a UNORM surface where there is one: the operator view and
        // egui then encode their colours to sRGB in their shaders (the cloud per vertex,
        // egui in its gamma mode), where an sRGB surface encodes every fragment of the
        // window (4-7 ms a frame on lavapipe). Opaque colours come out the same;
        // translucent overlays blend in sRGB space there. A GPU encodes for free, so it
        // keeps an sRGB surface and blends in linear space.
        let cpu = gpu.info.device_type == vril_render::wgpu::DeviceType::Cpu;
        let unorm = caps
            .formats
            .iter()
            .copied()
            .find(|f| vril_render::encodes_in_shader(*f));
        let srgb = caps.formats.iter().copied().find(|f| f.is_srgb());
        let format = if cpu { unorm.or(srgb) } else { srgb.or(unorm) }
            .or_else(|| caps.formats.first().copied())
            .with_context(|| {
                format!(
                    "the adapter {} cannot present to this window",
                    gpu.adapter_line()
                )
            })?;
        let size = window.inner_size();
        let surface_config = vril_render::wgpu::SurfaceConfiguration {
            usage: vril_render::wgpu::TextureUsages::RENDER_ATTACHMENT,
            format,
            width: size.width.max(1),
            height: size.height.max(1),
            present_mode: vril_render::wgpu::PresentMode::AutoNoVsync,
            desired_maximum_frame_latency: 2,
            alpha_mode: caps
                .alpha_modes
                .first()
                .copied()
                .unwrap_or(vril_render::wgpu::CompositeAlphaMode::Auto),
            view_formats: vec![],
            color_space: vril_render::wgpu::SurfaceColorSpace::default(),
        };
        surface.configure(&gpu.device, &surface_config);
        let egui_ctx = egui::Context::default();
        let egui_state = egui_winit::State::new(
            egui_ctx.clone(),
            egui::ViewportId::ROOT,
            &window,
            Some(window.scale_factor() as f32),
            None,
            Some(gpu.device.limits().max_texture_dimension_2d as usize),
        );
        let egui_renderer =
            egui_wgpu::Renderer::new(&gpu.device, format, egui_wgpu::RendererOptions::default());
        let session = Session::start(gpu, config)?;
        let (scene, scene_number) = session.scene();
        let scene = scene.context("the session published no scene")?;
        let head_camera = scene.head_camera;
        let cloud_spacing = options.spacing.unwrap_or(1.0);
        let head = head_target(gpu, &head_camera.intrinsics, cloud_spacing)?;
        // Start behind and above the head, looking at the table in front of the robot.
        let eye = head_camera.world_from_camera.translation.vector + Vector3::new(-0.25, 0.0, 0.15);
        let camera = FreeCamera::looking(eye, Vector3::new(0.62, -0.05, 0.7));
        Ok(Self {
            window,
            gpu: gpu.clone(),
            surface,
            surface_config,
            egui_ctx,
            egui_state,
            egui_renderer,
            scene_renderer: SceneRenderer::new(gpu),
            head,
            head_intrinsics: head_camera.intrinsics,
            cloud_spacing,
            head_stale: false,
            view: {
                // Opaque: the panel has no fill, so this colour is under it too, and a
                // compositor must not see through it.
                let mut v = OperatorView::new(gpu);
                v.background.a = 1.0;
                v
            },
            spacing: match spacing {
                Some(_) => None,
                None => Some(CloudSpacing::new(FRAME_BUDGET_S)),
            },
            status: session.status(),
            session,
            task,
            camera,
            hand: None,
            hand_episode: 0,
            scene: Some(scene),
            scene_number: scene_number.wrapping_sub(1),
            camera_rendered: None,
            stats: FrameStats::default(),
            last_event: None,
            started: Instant::now(),
            show_mind: true,
            learner: Learner::new(
                dataset,
                options.model.clone(),
                options.train_steps.unwrap_or(400),
                options.eval_episodes.unwrap_or(20),
            ),
            options,
            status_written: None,
            circle_centre: None,
        })
    }

    fn resize(&mut self, width: u32, height: u32) {
        if width > 0 && height > 0 {
            self.surface_config.width = width;
            self.surface_config.height = height;
            self.surface
                .configure(&self.gpu.device, &self.surface_config);
        }
    }

    /// Draws one frame. `Ok(false)`: the person asked to quit.
    fn frame(&mut self) -> anyhow::Result<bool> {
        let frame_start = Instant::now();
        let drained = self
            .options
            .drain_frames
            .as_ref()
            .is_some_and(|r| r.contains(&self.stats.frames));
        let mut clock = PartClock::new(drained);
        self.status = self.session.status();
        if let Some(e) = &self.status.error
            && !self.session.running()
        {
            anyhow::bail!("the physics thread stopped: {e}");
        }
        let (scene, number) = self.session.scene();
        if let Some(s) = scene {
            self.scene = Some(s);
        }
        let Some(scene) = self.scene.clone() else {
            return Ok(true);
        };
        let right = scene.grippers.iter().find(|g| g.arm == Arm::Right).cloned();
        // A new episode (reset): the hand re-anchors at the gripper.
        if (self.hand.is_none() || self.hand_episode != self.status.episode)
            && let Some(g) = &right
        {
            self.hand = Some(HandTarget::at(g.world_from_tool, g.closed));
            self.hand_episode = self.status.episode;
        }
        // While the policy (or a playback) drives, the hand follows its target, so
        // taking over starts exactly there: the gripper does not jump.
        if self.status.driver.automatic()
            && let (Some(g), Some(h)) = (&right, self.hand.as_mut())
        {
            *h = HandTarget::at(g.world_from_target, g.closed);
        }
        clock.end(&self.gpu, 0)?;
        // The head camera at the Carmine's rate, from the newest scene.
        let camera_due = self
            .camera_rendered
            .is_none_or(|t| t.elapsed() >= CAMERA_PERIOD);
        // A new target (the spacing changed) is rendered at once: it holds no frame yet.
        if self.head_stale || (number != self.scene_number && camera_due) {
            self.scene_renderer.upload(&scene);
            self.scene_renderer
                .render(&mut self.head, &scene.head_camera.world_from_camera);
            self.scene_number = number;
            self.head_stale = false;
            self.camera_rendered = Some(Instant::now());
        }
        clock.end(&self.gpu, 1)?;

        let raw = self.egui_state.take_egui_input(&self.window);
        let pixels_per_point = raw
            .viewports
            .get(&egui::ViewportId::ROOT)
            .and_then(|v| v.native_pixels_per_point)
            .unwrap_or(1.0);
        let mut actions = UiActions::default();
        let status = self.status.clone();
        let task = self.task.clone();
        let hand_closed = self.hand.as_ref().is_some_and(|h| h.closed);
        let learner = self.learner.view();
        let output = self.egui_ctx.run_ui(raw, |ui| {
            actions = draw_ui(ui, &task, &status, hand_closed, &learner);
        });
        self.learner
            .apply(&actions.panel, &self.session, &self.task);
        self.egui_state
            .handle_platform_output(&self.window, output.platform_output);
        let quit = actions.quit;
        let view_px = (
            (actions.view_size.x * pixels_per_point).round().max(1.0) as u32,
            (actions.view_size.y * pixels_per_point).round().max(1.0) as u32,
        );
        self.apply(&actions, view_px, pixels_per_point);
        if self.options.circle_input {
            self.circle();
        }

        let mut overlays = Overlays::from_scene(
            &scene,
            Some(hud(
                &self.task,
                &self.status,
                self.started.elapsed().as_secs_f64(),
            )),
        );
        if self.show_mind
            && self.status.driver == Driver::Policy
            && let Some(m) = self.session.mind()
        {
            let (points, arrows) = super::mind::overlays(&m);
            overlays.points = points;
            overlays.arrows = arrows;
        }
        // The ghost and the arrow show where the hand sends the gripper now.
        if let Some(h) = &self.hand {
            for g in overlays.grippers.iter_mut().filter(|g| g.arm == Arm::Right) {
                g.world_from_target = h.world_from_target;
                g.closed = h.closed;
            }
        }
        clock.end(&self.gpu, 2)?;
        let frame = match self.surface.get_current_texture() {
            vril_render::wgpu::CurrentSurfaceTexture::Success(f)
            | vril_render::wgpu::CurrentSurfaceTexture::Suboptimal(f) => f,
            _ => {
                // Lost, outdated, occluded or timed out: reconfigure and skip the frame.
                self.resize(self.surface_config.width, self.surface_config.height);
                return Ok(!quit);
            }
        };
        clock.end(&self.gpu, 3)?;
        let target_view = frame.texture.create_view(&Default::default());
        // The 3-D view fills the window; the panel covers its right part, and the
        // frustum is widened under the panel so the visible part is the free camera's.
        let (width, height) = (self.surface_config.width, self.surface_config.height);
        let camera = self
            .camera
            .view_camera_beside(view_px.0.min(width), width, height);
        self.view.render(
            &self.head,
            &overlays,
            CloudStyle::Surface,
            &[Eye {
                camera,
                target: &target_view,
                format: self.surface_config.format,
                width,
                height,
                // The panel covers the rest; egui draws it over whatever is there.
                scissor: Some([0, 0, view_px.0.min(width), height]),
            }],
        )?;
        clock.end(&self.gpu, 4)?;

        super::panel::paint(
            &mut self.egui_renderer,
            &self.gpu,
            &self.egui_ctx,
            output.shapes,
            &output.textures_delta,
            pixels_per_point,
            [self.surface_config.width, self.surface_config.height],
            &target_view,
            None,
        );
        clock.end(&self.gpu, 5)?;
        self.window.pre_present_notify();
        self.gpu.queue.present(frame);
        clock.end(&self.gpu, 6)?;
        if self.options.status_file.is_some()
            && self
                .status_written
                .is_none_or(|t| t.elapsed() >= Duration::from_millis(200))
        {
            self.write_status()?;
            self.status_written = Some(Instant::now());
        }
        if let Some((at, data, model)) = &self.options.train_at_frame
            && self.stats.frames == *at
            && self.learner.training.is_none()
        {
            self.learner.training = Some(BackgroundTraining::start(
                data.clone(),
                model.clone(),
                1_000_000,
            )?);
        }
        if let Some(t) = &self.learner.training {
            self.stats.training_steps = t.steps()[0];
        }
        clock.end(&self.gpu, 7)?;
        let took = frame_start.elapsed();
        let kind = if drained {
            FrameKind::Drained
        } else if self.learner.training_now() {
            FrameKind::Training
        } else {
            FrameKind::Pipelined
        };
        self.stats
            .record(kind, took, &clock.s, self.status.real_time_factor);
        if let Some(s) = self.spacing.as_mut()
            && !drained
        {
            let spacing = s.observe(took.as_secs_f64());
            if spacing != self.cloud_spacing {
                self.head = head_target(&self.gpu, &self.head_intrinsics, spacing)?;
                self.cloud_spacing = spacing;
                self.head_stale = true;
            }
        }
        self.stats.spacing = self.cloud_spacing;
        if self.stats.target_format.is_empty() {
            self.stats.target_format = format!("{:?}", self.surface_config.format);
        }
        Ok(!quit)
    }

    /// The report so far.
    fn report(&self) -> TeleopReport {
        let mut report = TeleopReport::new(
            self.task.clone(),
            self.stats.clone(),
            self.status.clone(),
            self.hand.as_ref().map(|h| h.world_from_target),
            self.scene.as_deref(),
        );
        report.learner = Some(self.learner.status());
        report
    }

    fn write_status(&self) -> anyhow::Result<()> {
        if let Some(path) = &self.options.status_file {
            let json = serde_json::to_vec_pretty(&self.report())?;
            vril_learn::policy::write_atomically(path, &json)
                .with_context(|| format!("writing the status file {}", path.display()))?;
        }
        Ok(())
    }

    /// The benchmark's hand: a 5 cm circle in the horizontal plane, one turn in 4 s.
    fn circle(&mut self) {
        let episode = self.status.episode;
        let t = self.started.elapsed().as_secs_f64();
        let Some(hand) = self.hand.as_mut() else {
            return;
        };
        let centre = match self.circle_centre {
            Some((e, c)) if e == episode => c,
            _ => {
                let c = hand.world_from_target.translation.vector;
                self.circle_centre = Some((episode, c));
                c
            }
        };
        let a = t * std::f64::consts::TAU / 4.0;
        hand.world_from_target.translation.vector =
            centre + 0.05 * Vector3::new(a.cos() - 1.0, a.sin(), 0.0);
        let (target, closed) = (hand.world_from_target, hand.closed);
        self.session.set_hand(episode, &target, closed);
    }

    /// Turns the UI's input into camera moves, hand moves and session requests.
    fn apply(&mut self, a: &UiActions, view_px: (u32, u32), pixels_per_point: f32) {
        let px = |v: egui::Vec2| {
            (
                f64::from(v.x * pixels_per_point),
                f64::from(v.y * pixels_per_point),
            )
        };
        let (dx, dy) = px(a.orbit);
        self.camera.orbit(dx, dy);
        let (dx, dy) = px(a.pan);
        self.camera.pan(dx, dy, view_px.1);
        self.camera.zoom(a.zoom);
        let (f, r, u) = a.fly;
        self.camera.fly(f, r, u);
        let view = self.camera.view_camera(view_px.0, view_px.1);
        let tool = self
            .scene
            .as_ref()
            .and_then(|s| s.grippers.iter().find(|g| g.arm == Arm::Right))
            .map(|g| g.world_from_tool);
        if a.toggle_mind {
            self.show_mind = !self.show_mind;
        }
        let episode = self.status.episode;
        let hand_moves = a.drag != egui::Vec2::ZERO || a.depth != 0.0 || a.trigger;
        if self.status.driver.automatic() {
            if hand_moves || a.panel.take_over {
                // Any move of the hand takes over from the policy or the playback.
                self.session.request(Request::TakeOver);
            }
            for r in &a.panel.requests {
                self.session.request(r.clone());
            }
            return;
        }
        if let Some(hand) = self.hand.as_mut() {
            let before = hand.clone();
            if let Some(tool) = tool {
                hand.set_clutch(a.clutch, &tool);
            }
            let (dx, dy) = px(a.drag);
            if a.rotate {
                hand.rotate(&view, dx, dy);
            } else {
                hand.drag(&view, view_px.1, dx, dy);
            }
            hand.push(&view, a.depth);
            if a.trigger {
                hand.closed = !hand.closed;
            }
            if *hand != before {
                let (t, c) = (hand.world_from_target, hand.closed);
                self.session.set_hand(episode, &t, c);
                if let Some(arrived) = self.last_event.take() {
                    self.stats.input_seen(arrived.elapsed());
                }
            }
        }
        for r in &a.panel.requests {
            self.session.request(r.clone());
        }
    }

    fn finish(self) -> anyhow::Result<TeleopReport> {
        let Self {
            session,
            stats,
            hand,
            scene,
            task,
            ..
        } = self;
        let status = session.stop()?;
        Ok(TeleopReport::new(
            task,
            stats,
            status,
            hand.map(|h| h.world_from_target),
            scene.as_deref(),
        ))
    }
}

/// What the UI asked for this frame.
#[derive(Default)]
struct UiActions {
    view_size: egui::Vec2,
    orbit: egui::Vec2,
    pan: egui::Vec2,
    zoom: f64,
    fly: (f64, f64, f64),
    drag: egui::Vec2,
    rotate: bool,
    depth: f64,
    trigger: bool,
    clutch: bool,
    toggle_mind: bool,
    /// The panel's buttons, and the keys that do what they do.
    panel: PanelActions,
    quit: bool,
}

/// How the desktop's input works (the panel's last lines).
const DESKTOP_CONTROLS: super::panel::Controls = super::panel::Controls {
    keys: true,
    lines: &[
        "left drag: move the target (Ctrl: turn it)",
        "wheel over the view: zoom (Shift: target depth)",
        "right drag: orbit   middle drag: pan",
        "W A S D Q E: fly   arrows: head",
        "Space: trigger   C (hold): clutch",
        "P: replay the policy   T or any drag: take over",
        "L: train on the dataset / stop   V: evaluate / stop",
        "M: the policy's mind on/off (feature points magenta, predicted",
        "gripper orange / truth white, final violet, object yellow, velocity green)",
        "Esc: quit",
    ],
};

/// Fly speed (m per frame a key is held).
const FLY_STEP_M: f64 = 0.01;

fn draw_ui(
    ui: &mut egui::Ui,
    task: &str,
    status: &Status,
    closed: bool,
    learner: &LearnerView,
) -> UiActions {
    let mut a = UiActions::default();
    // The panel has no fill of its own: the operator view's clear colour is under it.
    // egui's fragment shader on a software rasteriser costs about 150 ns a pixel, so the
    // fill of a 260 x 720 panel was most of the panel's time on lavapipe (`vril bench
    // app`'s drained breakdown: 37 ms a frame with the fill, 15 without, on a shared
    // machine); the clear is all but free.
    let frame = egui::Frame::side_top_panel(ui.style()).fill(egui::Color32::TRANSPARENT);
    egui::Panel::right("teleop panel")
        .resizable(false)
        .exact_size(PANEL_WIDTH)
        .frame(frame)
        .show(ui, |ui| {
            a.panel = super::panel::contents(ui, task, status, closed, learner, &DESKTOP_CONTROLS);
        });
    egui::CentralPanel::no_frame().show(ui, |ui| {
        let size = ui.available_size();
        a.view_size = size;
        // The operator view is drawn under egui; this area only takes the mouse.
        let (_rect, response) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
        let (modifiers, notches) = ui.input(|i| {
            let notches: f32 = i
                .events
                .iter()
                .map(|e| match e {
                    egui::Event::MouseWheel { unit, delta, .. } => match unit {
                        egui::MouseWheelUnit::Line => delta.y,
                        egui::MouseWheelUnit::Point => delta.y / 50.0,
                        egui::MouseWheelUnit::Page => delta.y * 10.0,
                    },
                    _ => 0.0,
                })
                .sum();
            (i.modifiers, f64::from(notches))
        });
        let delta = response.drag_delta();
        if response.dragged_by(egui::PointerButton::Primary) {
            a.drag = delta;
            a.rotate = modifiers.ctrl;
        } else if response.dragged_by(egui::PointerButton::Secondary) {
            a.orbit = delta;
        } else if response.dragged_by(egui::PointerButton::Middle) {
            a.pan = delta;
        }
        if response.hovered() && notches != 0.0 {
            if modifiers.shift {
                a.depth = -notches;
            } else {
                a.zoom = notches;
            }
        }
    });
    ui.input(|i| {
        use egui::Key;
        let held = |k: Key| if i.key_down(k) { FLY_STEP_M } else { 0.0 };
        a.fly = (
            held(Key::W) - held(Key::S),
            held(Key::D) - held(Key::A),
            held(Key::E) - held(Key::Q),
        );
        a.trigger = i.key_pressed(Key::Space);
        a.clutch = i.key_down(Key::C);
        if i.key_pressed(Key::Enter) {
            a.panel.requests.push(if status.recording {
                Request::StopRecording
            } else {
                Request::StartRecording
            });
        }
        if i.key_pressed(Key::R) {
            a.panel.requests.push(Request::Reset);
        }
        if i.key_pressed(Key::P) {
            a.panel.requests.push(Request::Replay);
        }
        a.panel.take_over |= i.key_pressed(Key::T);
        a.toggle_mind = i.key_pressed(Key::M);
        if i.key_pressed(Key::L) && learner.has_dataset() {
            if learner.training() {
                a.panel.stop_training = true;
            } else {
                a.panel.train = true;
            }
        }
        if i.key_pressed(Key::V) && learner.has_model() {
            if learner.evaluating() {
                a.panel.stop_evaluation = true;
            } else {
                a.panel.evaluate = true;
            }
        }
        let turn = |k: Key| if i.key_pressed(k) { HEAD_STEP_RAD } else { 0.0 };
        let (pan, tilt) = (
            turn(Key::ArrowLeft) - turn(Key::ArrowRight),
            turn(Key::ArrowDown) - turn(Key::ArrowUp),
        );
        if pan != 0.0 || tilt != 0.0 {
            a.panel.requests.push(Request::TurnHead { pan, tilt });
        }
        a.quit = i.key_pressed(Key::Escape);
    });
    a
}

/// The text in the view's corner.
pub fn hud(task: &str, status: &Status, elapsed_s: f64) -> Hud {
    let mut hud = Hud::status(task, status.recording, status.kept as usize, elapsed_s);
    let white = [0.95, 0.95, 0.95, 1.0];
    hud.lines.push((
        format!("TICK: {}/{}", status.tick, status.time_limit_ticks),
        white,
    ));
    hud.lines
        .push((format!("GOVERNOR: {}", status.interventions), white));
    if status.success_now == Some(true) {
        hud.lines
            .push(("SUCCESS TEST PASSES".to_owned(), [0.2, 1.0, 0.3, 1.0]));
    }
    hud
}
