//! The panel in the headset: [`super::panel::contents`] drawn by egui into a texture
//! that the operator view shows as a quad in the scene ([`vril_render::OverlayPanel`]),
//! with the right controller's ray as its pointer. Where the ray from the grip meets
//! the quad is the pointer; the trigger is its button while the ray is on the panel (or
//! a press that began there is held), and the gripper keeps its state meanwhile.

use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use vril_render::{Gpu, OperatorView, OverlayPanel, wgpu};

/// The panel's size in points (egui's unit).
pub const PANEL_POINTS: [f32; 2] = [280.0, 420.0];
/// Texture pixels per point.
pub const PIXELS_PER_POINT: f32 = 2.0;
/// The panel's width in the scene (m); its height keeps the points' aspect.
pub const PANEL_WIDTH_M: f64 = 0.28;
/// Where the panel's centre stands from where the eyes start (world: +x forward, +y to
/// the left, +z up): at arm's length, left of the table, a little below the eyes.
pub const PANEL_FROM_EYE: Vector3<f64> = Vector3::new(0.5, 0.24, -0.08);
/// A trigger pull is a click when released within this many seconds (egui's mouse
/// default, 0.8 s, is short for a trigger on a headset that may run at a few frames a
/// second) and within this many points of where it was pulled (a hand's tremor at the
/// end of a 50 cm ray moves the pointer further than a mouse's).
const CLICK_S: f64 = 3.0;
const CLICK_POINTS: f32 = 12.0;
/// The panel is drawn again at least this often (its status text changes), and at once
/// when the pointer moves or clicks.
const REDRAW_PERIOD: Duration = Duration::from_millis(100);
/// The panel's background where egui leaves it (opaque: the quad is a solid board).
const BACKGROUND: wgpu::Color = wgpu::Color {
    r: 0.03,
    g: 0.03,
    b: 0.035,
    a: 1.0,
};

/// How the headset's input works (the panel's last lines; no keys).
pub const HEADSET_CONTROLS: super::panel::Controls = super::panel::Controls {
    keys: false,
    lines: &[
        "right grip: moves the target   trigger: gripper",
        "squeeze (hold): clutch",
        "A / menu: record, stop   B / left menu: reset",
        "point at this panel: the trigger clicks",
    ],
};

/// Where the controller's ray meets the panel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pointing {
    /// Texture coordinates (`[0, 0]` top-left).
    pub uv: [f64; 2],
    /// The point (world).
    pub world: Vector3<f64>,
    /// The ray's origin: the grip (world).
    pub from: Vector3<f64>,
}

impl Pointing {
    /// The pointer in the panel's points.
    pub fn points(&self) -> egui::Pos2 {
        egui::pos2(
            self.uv[0] as f32 * PANEL_POINTS[0],
            self.uv[1] as f32 * PANEL_POINTS[1],
        )
    }
}

/// The panel's egui context, its texture and the quad that shows it.
pub struct HeadsetPanel {
    ctx: egui::Context,
    renderer: egui_wgpu::Renderer,
    view: wgpu::TextureView,
    /// The quad in the scene.
    pub quad: OverlayPanel,
    pointer: Option<egui::Pos2>,
    /// A press that began on the panel is held.
    pressed: bool,
    trigger_was_down: bool,
    drawn: Option<Instant>,
    started: Instant,
    /// Presses released on the panel.
    pub clicks: u64,
    /// Times the panel was drawn.
    pub draws: u64,
}

/// The panel's pose in the world for eyes that start at `world_eye`: at
/// [`PANEL_FROM_EYE`], upright, its face turned to the eyes.
pub fn placement(world_eye: Vector3<f64>) -> Isometry3<f64> {
    let centre = world_eye + PANEL_FROM_EYE;
    let rotation = UnitQuaternion::face_towards(&(world_eye - centre), &Vector3::z());
    Isometry3::from_parts(Translation3::from(centre), rotation)
}

impl HeadsetPanel {
    /// A panel at `world_from_panel`, its texture registered with `view`.
    pub fn new(gpu: &Gpu, view: &mut OperatorView, world_from_panel: Isometry3<f64>) -> Self {
        let (w, h) = Self::size_px();
        let format = wgpu::TextureFormat::Rgba8UnormSrgb;
        let texture = vril_render::texture(
            gpu,
            "headset panel",
            w,
            h,
            format,
            wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::RENDER_ATTACHMENT,
        );
        let texture_view = texture.create_view(&Default::default());
        let quad = OverlayPanel {
            panel: view.add_panel(&texture_view),
            world_from_panel,
            size_m: [
                PANEL_WIDTH_M,
                PANEL_WIDTH_M * f64::from(PANEL_POINTS[1] / PANEL_POINTS[0]),
            ],
        };
        Self {
            ctx: context(),
            renderer: egui_wgpu::Renderer::new(
                &gpu.device,
                format,
                egui_wgpu::RendererOptions::default(),
            ),
            view: texture_view,
            quad,
            pointer: None,
            pressed: false,
            trigger_was_down: false,
            drawn: None,
            started: Instant::now(),
            clicks: 0,
            draws: 0,
        }
    }

    /// The texture's size in pixels.
    pub fn size_px() -> (u32, u32) {
        (
            (PANEL_POINTS[0] * PIXELS_PER_POINT) as u32,
            (PANEL_POINTS[1] * PIXELS_PER_POINT) as u32,
        )
    }

    /// Where the ray from the grip (along the grip's -z, OpenXR's forward) meets the
    /// panel, when it does.
    pub fn pointing(&self, world_from_grip: Option<&Isometry3<f64>>) -> Option<Pointing> {
        let grip = world_from_grip?;
        let from = grip.translation.vector;
        let direction = grip.rotation * -Vector3::z();
        let (uv, _) = self.quad.hit(&from, &direction)?;
        Some(Pointing {
            uv,
            world: self.quad.point(uv),
            from,
        })
    }

    /// The pointer in the panel's points, when the ray is on it.
    pub fn pointer(&self) -> Option<egui::Pos2> {
        self.pointer
    }

    /// One frame: the ray's `pointing` and whether the trigger is down. Returns whether
    /// the trigger is the panel's this frame (then the gripper keeps its state), and
    /// draws the panel with `ui` when the pointer moved or clicked or the last drawing
    /// is older than [`REDRAW_PERIOD`] (`ui` runs only then).
    pub fn frame(
        &mut self,
        gpu: &Gpu,
        pointing: Option<&Pointing>,
        trigger_down: bool,
        contents: impl FnMut(&mut egui::Ui),
    ) -> anyhow::Result<bool> {
        let at = pointing.map(Pointing::points);
        let mut events = Vec::new();
        if at != self.pointer {
            events.push(match at {
                Some(p) => egui::Event::PointerMoved(p),
                None => egui::Event::PointerGone,
            });
        }
        let button = |pos, pressed| egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::default(),
        };
        let mut theirs = at.is_some();
        if self.pressed {
            theirs = true;
            if !trigger_down {
                // Released: where the pointer is, or where it left the panel.
                if let Some(pos) = at.or(self.pointer) {
                    events.push(button(pos, false));
                    if at.is_some() {
                        self.clicks += 1;
                    }
                }
                self.pressed = false;
            }
        } else if trigger_down
            && !self.trigger_was_down
            && let Some(pos) = at
        {
            // A press that begins on the panel is the panel's until released.
            events.push(button(pos, true));
            self.pressed = true;
        }
        self.trigger_was_down = trigger_down;
        if at.is_some() {
            self.pointer = at;
        } else if !self.pressed {
            self.pointer = None;
        }
        if events.is_empty() && self.drawn.is_some_and(|t| t.elapsed() < REDRAW_PERIOD) {
            return Ok(theirs);
        }
        self.draw(gpu, events, contents)?;
        Ok(theirs)
    }

    fn draw(
        &mut self,
        gpu: &Gpu,
        events: Vec<egui::Event>,
        mut contents: impl FnMut(&mut egui::Ui),
    ) -> anyhow::Result<()> {
        let output = layout(
            &self.ctx,
            events,
            self.started.elapsed().as_secs_f64(),
            gpu.device.limits().max_texture_dimension_2d as usize,
            &mut contents,
        );
        let (w, h) = Self::size_px();
        super::panel::paint(
            &mut self.renderer,
            gpu,
            &self.ctx,
            output.shapes,
            &output.textures_delta,
            output.pixels_per_point,
            [w, h],
            &self.view,
            Some(BACKGROUND),
        );
        self.drawn = Some(Instant::now());
        self.draws += 1;
        Ok(())
    }
}

/// The panel's egui context: clicks as a trigger makes them.
fn context() -> egui::Context {
    let ctx = egui::Context::default();
    ctx.options_mut(|o| {
        o.input_options.max_click_duration = CLICK_S;
        o.input_options.max_click_dist = CLICK_POINTS;
    });
    ctx
}

/// One egui pass of the panel: `contents` in a scrolling column the panel's size.
fn layout(
    ctx: &egui::Context,
    events: Vec<egui::Event>,
    time_s: f64,
    max_texture_side: usize,
    contents: &mut impl FnMut(&mut egui::Ui),
) -> egui::FullOutput {
    let mut raw = egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(PANEL_POINTS[0], PANEL_POINTS[1]),
        )),
        time: Some(time_s),
        events,
        max_texture_side: Some(max_texture_side),
        ..Default::default()
    };
    raw.viewports
        .entry(egui::ViewportId::ROOT)
        .or_default()
        .native_pixels_per_point = Some(PIXELS_PER_POINT);
    ctx.run_ui(raw, |root| {
        egui::CentralPanel::default().show(root, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| contents(ui));
        });
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_panel_faces_the_eyes_and_stands_upright() {
        let eye = Vector3::new(-0.1, 0.0, 1.4);
        let pose = placement(eye);
        let normal = pose.rotation * Vector3::z();
        let to_eye = (eye - pose.translation.vector).normalize();
        assert!((normal - to_eye).norm() < 1e-9, "faces {normal:?}");
        // Upright: its x axis (the texture's rows) is level, its y axis points up.
        let right = pose.rotation * Vector3::x();
        assert!(right.z.abs() < 1e-9, "rolled: x axis {right:?}");
        let up = pose.rotation * Vector3::y();
        assert!(up.z > 0.9, "up {up:?}");
    }

    #[test]
    fn the_record_button_stays_where_it_was_when_the_pointer_comes_and_clicks_it() {
        let status = super::super::session::Status {
            last: Some(super::super::session::Finished {
                path: None,
                success: false,
                detail: "tool 59.3 cm from the bottle axis (3.1 cm above its centre), bottle \
                         tilt 0 deg, rose 0.0 cm after closing and lifting"
                    .into(),
                ticks: 100,
            }),
            ..Default::default()
        };
        let learner = super::super::panel::Learner::new(None, None, 400, 20).view();
        let ctx = context();
        let mut actions = super::super::panel::PanelActions::default();
        let mut frame = |events: Vec<egui::Event>, time: f64| {
            let mut contents = |ui: &mut egui::Ui| {
                actions = super::super::panel::contents(
                    ui,
                    "reaching",
                    &status,
                    false,
                    &learner,
                    &HEADSET_CONTROLS,
                );
            };
            let _ = layout(&ctx, events, time, 4096, &mut contents);
            actions
                .record_button
                .expect("the panel has a record button")
        };
        // The panel as it is drawn before anyone points at it.
        let mut before = frame(Vec::new(), 0.0);
        for k in 1..4 {
            before = frame(Vec::new(), f64::from(k) * 0.1);
        }
        let at = before.center();
        let moved = frame(vec![egui::Event::PointerMoved(at)], 0.5);
        assert_eq!(moved, before, "the button moved when the pointer came");
        let button = |pos, pressed| egui::Event::PointerButton {
            pos,
            button: egui::PointerButton::Primary,
            pressed,
            modifiers: egui::Modifiers::default(),
        };
        // A slow pull: held for 1.5 s, released a few points from where it began.
        frame(vec![button(at, true)], 0.6);
        let drifted = at + egui::vec2(4.0, 3.0);
        frame(
            vec![egui::Event::PointerMoved(drifted), button(drifted, false)],
            2.1,
        );
        assert!(
            actions
                .requests
                .iter()
                .any(|r| matches!(r, super::super::session::Request::StartRecording)),
            "the click did not ask to record: {:?}",
            actions.requests
        );
    }
}
