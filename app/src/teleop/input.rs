//! A person's input, as geometry: the free camera the operator looks through (orbit,
//! pan, zoom, fly; independent of the robot's head) and the gripper target a mouse
//! drags in 3-D (in the plane facing the camera, the wheel in depth, a modifier turns
//! it), with the trigger and the clutch. Pure functions of the input, so tests drive them
//! without a window; the window and the headset only translate their events into these
//! calls. Everything is in the world frame, which is the robot's base frame.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use vril_render::{Frustum, ViewCamera, projection::world_from_optical_look_at};

/// Vertical field of view of the desktop view (rad).
pub const DESKTOP_FOV_Y: f64 = 60.0 * std::f64::consts::PI / 180.0;

/// Radians the free camera turns per pixel dragged.
const ORBIT_RAD_PER_PX: f64 = 0.005;
/// Fraction of the distance the wheel zooms per notch.
const ZOOM_PER_NOTCH: f64 = 0.1;
/// Closest and farthest orbit distance (m).
const DISTANCE_RANGE: (f64, f64) = (0.15, 5.0);
/// Radians the target turns per pixel dragged with the rotate modifier.
const ROTATE_RAD_PER_PX: f64 = 0.01;
/// Metres the target moves in depth per wheel notch.
const DEPTH_PER_NOTCH_M: f64 = 0.02;

/// The operator's free camera: it orbits a focus point, pans, zooms, or flies.
#[derive(Clone, Debug, PartialEq)]
pub struct FreeCamera {
    /// The point it looks at and orbits (world).
    pub focus: Vector3<f64>,
    /// Heading of the eye around the focus (rad, about world Z).
    pub yaw: f64,
    /// Elevation of the eye above the focus (rad).
    pub pitch: f64,
    /// Distance from the eye to the focus (m).
    pub distance: f64,
}

impl FreeCamera {
    /// Looking from `eye` at `focus`.
    pub fn looking(eye: Vector3<f64>, focus: Vector3<f64>) -> Self {
        let d = eye - focus;
        let distance = d.norm().clamp(DISTANCE_RANGE.0, DISTANCE_RANGE.1);
        Self {
            focus,
            yaw: d.y.atan2(d.x),
            pitch: (d.z / d.norm().max(1e-9)).clamp(-1.0, 1.0).asin(),
            distance,
        }
    }

    /// The eye's position (world).
    pub fn eye(&self) -> Vector3<f64> {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.focus + self.distance * Vector3::new(cp * cy, cp * sy, sp)
    }

    /// The optical frame of the view (z forward, y down, world Z up on screen).
    pub fn world_from_view(&self) -> Isometry3<f64> {
        world_from_optical_look_at(Point3::from(self.eye()), Point3::from(self.focus))
    }

    /// The camera of a `width` x `height` view.
    pub fn view_camera(&self, width: u32, height: u32) -> ViewCamera {
        ViewCamera {
            world_from_view: self.world_from_view(),
            frustum: Frustum::symmetric(
                DESKTOP_FOV_Y,
                f64::from(width.max(1)) / f64::from(height.max(1)),
            ),
        }
    }

    /// The camera of a window `width` x `height` whose left `visible` pixels show the
    /// view (a panel covers the rest): the visible part is exactly
    /// [`FreeCamera::view_camera`] of `visible` x `height`, the frustum widened to the
    /// right under the panel.
    pub fn view_camera_beside(&self, visible: u32, width: u32, height: u32) -> ViewCamera {
        let mut c = self.view_camera(visible, height);
        let per_px = (c.frustum.tan_right - c.frustum.tan_left) / f64::from(visible.max(1));
        c.frustum.tan_right += per_px * f64::from(width.saturating_sub(visible));
        c
    }

    /// Turns around the focus by a drag of `(dx, dy)` pixels.
    pub fn orbit(&mut self, dx: f64, dy: f64) {
        self.yaw -= dx * ORBIT_RAD_PER_PX;
        self.pitch = (self.pitch + dy * ORBIT_RAD_PER_PX).clamp(-1.45, 1.45);
    }

    /// Moves eye and focus together in the view plane by a drag of `(dx, dy)` pixels of
    /// a view `height` pixels high: the point under the cursor at the focus stays under it.
    pub fn pan(&mut self, dx: f64, dy: f64, height: u32) {
        let m = metres_per_pixel(self.distance, height);
        let r = self.world_from_view().rotation;
        self.focus -= r * Vector3::new(dx * m, dy * m, 0.0);
    }

    /// Zooms towards the focus by `notches` of the wheel (positive: closer).
    pub fn zoom(&mut self, notches: f64) {
        self.distance = (self.distance * (1.0 - ZOOM_PER_NOTCH).powf(notches))
            .clamp(DISTANCE_RANGE.0, DISTANCE_RANGE.1);
    }

    /// Flies: moves eye and focus by `forward`, `right` and `up` metres of the view.
    pub fn fly(&mut self, forward: f64, right: f64, up: f64) {
        let r = self.world_from_view().rotation;
        // Optical: x right, y down, z forward.
        self.focus += r * Vector3::new(right, -up, forward);
    }
}

/// Metres per pixel at `depth_m` in a view `height` pixels high with the desktop's
/// field of view.
pub fn metres_per_pixel(depth_m: f64, height: u32) -> f64 {
    2.0 * depth_m * (DESKTOP_FOV_Y / 2.0).tan() / f64::from(height.max(1))
}

/// The gripper target a person commands: where the ghost is, whether the trigger
/// closes the gripper, and the clutch.
#[derive(Clone, Debug, PartialEq)]
pub struct HandTarget {
    /// The commanded tool pose (world = base frame).
    pub world_from_target: Isometry3<f64>,
    /// The trigger: gripper closed.
    pub closed: bool,
    /// While the clutch is held the hand moves nothing.
    pub clutched: bool,
}

impl HandTarget {
    /// A target at `world_from_tool` (the gripper's measured pose), trigger `closed`.
    pub fn at(world_from_tool: Isometry3<f64>, closed: bool) -> Self {
        Self {
            world_from_target: world_from_tool,
            closed,
            clutched: false,
        }
    }

    /// Drags the target by `(dx, dy)` pixels in the plane through it facing `camera`
    /// (a view `height` pixels high): the target stays under the cursor.
    pub fn drag(&mut self, camera: &ViewCamera, height: u32, dx: f64, dy: f64) {
        if self.clutched {
            return;
        }
        let view_from_world = camera.world_from_view.inverse();
        let depth = (view_from_world * Point3::from(self.world_from_target.translation.vector))
            .z
            .max(0.05);
        let m = depth * (camera.frustum.tan_up - camera.frustum.tan_down).abs()
            / f64::from(height.max(1));
        let step = camera.world_from_view.rotation * Vector3::new(dx * m, dy * m, 0.0);
        self.world_from_target.translation.vector += step;
    }

    /// Moves the target along `camera`'s viewing direction by `notches` of the wheel
    /// (positive: away from the viewer).
    pub fn push(&mut self, camera: &ViewCamera, notches: f64) {
        if self.clutched {
            return;
        }
        let forward = camera.world_from_view.rotation * Vector3::z();
        self.world_from_target.translation.vector += forward * (notches * DEPTH_PER_NOTCH_M);
    }

    /// Turns the target in place by a drag of `(dx, dy)` pixels: horizontal about world
    /// Z, vertical about the camera's right axis.
    pub fn rotate(&mut self, camera: &ViewCamera, dx: f64, dy: f64) {
        if self.clutched {
            return;
        }
        let right = camera.world_from_view.rotation * Vector3::x_axis();
        let r = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), dx * ROTATE_RAD_PER_PX)
            * UnitQuaternion::from_axis_angle(&right, dy * ROTATE_RAD_PER_PX);
        let t = self.world_from_target.translation;
        self.world_from_target = Isometry3::from_parts(t, r * self.world_from_target.rotation);
    }

    /// Holds or releases the clutch. Holding it re-anchors the target at the gripper's
    /// measured pose `world_from_tool`: the robot stops where it is and, on release,
    /// the hand's moves continue from there (no jump).
    pub fn set_clutch(&mut self, held: bool, world_from_tool: &Isometry3<f64>) {
        if held && !self.clutched {
            self.world_from_target = *world_from_tool;
        }
        self.clutched = held;
    }

    /// Sets the target from an absolute hand pose (a headset's controller), unless the
    /// clutch is held.
    pub fn follow(&mut self, world_from_hand: &Isometry3<f64>) {
        if !self.clutched {
            self.world_from_target = *world_from_hand;
        }
    }

    /// The target moved by `offset` (world), for tests and keyboard nudges.
    pub fn nudge(&mut self, offset: Vector3<f64>) {
        if !self.clutched {
            self.world_from_target = Translation3::from(offset) * self.world_from_target;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> FreeCamera {
        FreeCamera::looking(Vector3::new(-0.2, 0.0, 1.4), Vector3::new(0.6, 0.0, 0.7))
    }

    #[test]
    fn a_drag_keeps_the_target_under_the_cursor() {
        let cam = camera();
        let view = cam.view_camera(1280, 720);
        let mut hand = HandTarget::at(Isometry3::translation(0.6, -0.1, 0.8), false);
        let k = view.frustum.intrinsics(1280, 720);
        let pixel = |h: &HandTarget| {
            let p = view.world_from_view.inverse()
                * Point3::from(h.world_from_target.translation.vector);
            vril_render::projection::project(&k, &p).map(|(u, v, _)| (u, v))
        };
        let (u0, v0) = pixel(&hand).unwrap_or_default();
        hand.drag(&view, 720, 40.0, -25.0);
        let (u1, v1) = pixel(&hand).unwrap_or_default();
        assert!((u1 - u0 - 40.0).abs() < 0.5, "u moved {}", u1 - u0);
        assert!((v1 - v0 + 25.0).abs() < 0.5, "v moved {}", v1 - v0);
    }

    #[test]
    fn the_clutch_re_anchors_at_the_gripper_and_freezes_the_target() {
        let view = camera().view_camera(640, 480);
        let mut hand = HandTarget::at(Isometry3::translation(0.6, 0.0, 0.8), false);
        let tool = Isometry3::translation(0.58, 0.01, 0.79);
        hand.set_clutch(true, &tool);
        assert_eq!(hand.world_from_target, tool);
        hand.drag(&view, 480, 100.0, 0.0);
        hand.push(&view, 3.0);
        assert_eq!(hand.world_from_target, tool);
        hand.set_clutch(false, &Isometry3::identity());
        hand.drag(&view, 480, 10.0, 0.0);
        assert!(
            (hand.world_from_target.translation.vector - tool.translation.vector).norm() > 1e-3
        );
    }

    #[test]
    fn orbit_keeps_the_distance_and_zoom_changes_it() {
        let mut cam = camera();
        let d = (cam.eye() - cam.focus).norm();
        cam.orbit(120.0, -40.0);
        assert!(((cam.eye() - cam.focus).norm() - d).abs() < 1e-9);
        cam.zoom(2.0);
        assert!(cam.distance < d);
        let focus = cam.focus;
        cam.pan(10.0, 0.0, 720);
        assert!((cam.focus - focus).norm() > 1e-4);
    }
}
