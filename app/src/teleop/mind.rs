//! The policy's mind, made visible: what a policy computed for its last control (its
//! spatial soft-argmax feature points, its predictions of the gripper's points now and at
//! the end, of the object's position, and the velocity it commands), turned into world
//! points the operator view and Rerun draw beside the truth. Only the policy's own
//! outputs and its observation go in; the true gripper points come from the observation's
//! `p_t`, which the policy sees too.

use crate::rerun;
use nalgebra::{Isometry3, Point3, Vector3};
use vril_learn::policy::{AuxHead, TrainedPolicy};
use vril_render::projection::unproject;
use vril_render::{OverlayArrow, OverlayPoint};
use vril_sim::observation::Observation;
use vril_sim::policy::Policy;
use vril_sim::{CameraIntrinsics, Control};

/// What a policy computed for its last control, in its observation's terms.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Thoughts {
    /// Feature points as positions in the 160x120 observation frame (continuous pixels:
    /// pixel `(i, j)` spans `[i, i + 1) x [j, j + 1)`).
    pub feature_pixels: Vec<[f64; 2]>,
    /// Predicted `p_t`: three points (base frame).
    pub gripper_now: Vec<Vector3<f64>>,
    /// Predicted `p_T`: three points (base frame).
    pub gripper_final: Vec<Vector3<f64>>,
    /// Predicted object position (base frame).
    pub object: Option<Vector3<f64>>,
}

/// A policy the teleoperation session can replay: its control, and optionally what it
/// thought.
pub trait ReplayPolicy: Send {
    /// The control for this observation.
    fn act(&mut self, observation: &Observation) -> anyhow::Result<Control>;
    /// What it computed for the last control (none: it does not say).
    fn thoughts(&self) -> Option<Thoughts> {
        None
    }
}

/// Any [`Policy`] as a replay policy that does not show its mind.
pub struct Opaque<P>(pub P);

impl<P: Policy + Send> ReplayPolicy for Opaque<P> {
    fn act(&mut self, observation: &Observation) -> anyhow::Result<Control> {
        Ok(self.0.act(observation)?)
    }
}

/// A trained network, which shows its mind.
pub struct Network {
    model: TrainedPolicy,
    last: Option<Thoughts>,
}

impl Network {
    /// Wraps `model`.
    pub fn new(model: TrainedPolicy) -> Self {
        Self { model, last: None }
    }
}

fn points(v: &[f64]) -> Vec<Vector3<f64>> {
    v.chunks_exact(3)
        .map(|p| Vector3::new(p[0], p[1], p[2]))
        .collect()
}

impl ReplayPolicy for Network {
    fn act(&mut self, observation: &Observation) -> anyhow::Result<Control> {
        let p = self.model.predict(observation)?;
        let config = &self.model.meta.network;
        let mut t = Thoughts {
            feature_pixels: p
                .feature_points
                .iter()
                .map(|[x, y]| {
                    let (u, v) = config.feature_point_pixel(*x, *y);
                    [u, v]
                })
                .collect(),
            ..Thoughts::default()
        };
        for (head, values) in &p.aux {
            match head {
                AuxHead::GripperPoints => t.gripper_now = points(values),
                AuxHead::FinalGripperPoints => t.gripper_final = points(values),
                AuxHead::ObjectPosition => t.object = points(values).first().copied(),
                AuxHead::LeftGripperPoints => {}
            }
        }
        self.last = Some(t);
        Ok(p.control)
    }

    fn thoughts(&self) -> Option<Thoughts> {
        self.last.clone()
    }
}

/// The mind in the world: what the overlays draw.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct MindView {
    /// The tick it was computed at.
    pub tick: u32,
    /// Feature points on the surfaces the camera saw (those on a pixel with a depth
    /// return; world).
    pub feature_points: Vec<[f64; 3]>,
    /// Predicted `p_t` (world).
    pub gripper_now: Vec<[f64; 3]>,
    /// The true `p_t` from the observation (world).
    pub gripper_now_true: Vec<[f64; 3]>,
    /// Predicted `p_T` (world).
    pub gripper_final: Vec<[f64; 3]>,
    /// Predicted object position (world).
    pub object: Option<[f64; 3]>,
    /// The commanded linear velocity, from the tool point: `(tail, velocity m/s)`.
    pub velocity: Option<([f64; 3], [f64; 3])>,
}

fn arr(v: Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// The world point a feature at `pixel` of the observation lies on: the depth return of
/// that pixel, unprojected with the camera's intrinsics `k` (at the observation's size)
/// and pose. `None` where the pixel has no return or lies outside the frame.
pub fn feature_point_world(
    observation: &Observation,
    k: &CameraIntrinsics,
    world_from_camera: &Isometry3<f64>,
    pixel: [f64; 2],
) -> Option<Vector3<f64>> {
    let f = observation.frame();
    let (u, v) = (pixel[0], pixel[1]);
    if !(u >= 0.0 && v >= 0.0 && u < f64::from(f.width()) && v < f64::from(f.height())) {
        return None;
    }
    let d = f64::from(f.depth_m()[v as usize * f.width() as usize + u as usize]);
    if d.is_finite() && d > 0.0 {
        Some((world_from_camera * unproject(k, u, v, d)).coords)
    } else {
        None
    }
}

/// The mind in the world, from what the policy thought for `observation` (the robot's
/// base is the world) and the control it gave.
pub fn mind_view(
    observation: &Observation,
    k: &CameraIntrinsics,
    world_from_camera: &Isometry3<f64>,
    thoughts: &Thoughts,
    control: &Control,
) -> MindView {
    let p = observation.gripper_points();
    let truth = points(&p[..9]);
    MindView {
        tick: observation.tick(),
        feature_points: thoughts
            .feature_pixels
            .iter()
            .filter_map(|px| feature_point_world(observation, k, world_from_camera, *px))
            .map(arr)
            .collect(),
        gripper_now: thoughts.gripper_now.iter().copied().map(arr).collect(),
        gripper_now_true: truth.iter().copied().map(arr).collect(),
        gripper_final: thoughts.gripper_final.iter().copied().map(arr).collect(),
        object: thoughts.object.map(arr),
        velocity: truth.first().map(|t| (arr(*t), arr(control.v))),
    }
}

/// Colour of the feature points.
pub const FEATURE_COLOUR: [f32; 4] = [1.0, 0.1, 0.9, 1.0];
/// Colour of the predicted `p_t`.
pub const PREDICTED_NOW_COLOUR: [f32; 4] = [1.0, 0.45, 0.0, 0.95];
/// Colour of the true `p_t`.
pub const TRUE_NOW_COLOUR: [f32; 4] = [0.95, 0.95, 0.95, 0.95];
/// Colour of the predicted `p_T`.
pub const PREDICTED_FINAL_COLOUR: [f32; 4] = [0.55, 0.3, 1.0, 0.95];
/// Colour of the predicted object position.
pub const OBJECT_COLOUR: [f32; 4] = [1.0, 0.95, 0.1, 0.95];
/// Colour of the commanded velocity.
pub const VELOCITY_COLOUR: [f32; 4] = [0.1, 1.0, 0.3, 0.95];
/// Radius of a feature point's sphere (m).
pub const FEATURE_RADIUS_M: f64 = 0.006;

/// The overlays of a mind: points and the velocity arrow (its length is the distance
/// covered in one second).
pub fn overlays(mind: &MindView) -> (Vec<OverlayPoint>, Vec<OverlayArrow>) {
    let v = |a: &[f64; 3]| Vector3::new(a[0], a[1], a[2]);
    let mut pts = Vec::new();
    let mut push = |list: &[[f64; 3]], radius_m: f64, colour: [f32; 4]| {
        for p in list {
            pts.push(OverlayPoint {
                world: v(p),
                radius_m,
                colour,
            });
        }
    };
    push(&mind.feature_points, FEATURE_RADIUS_M, FEATURE_COLOUR);
    push(&mind.gripper_now_true, 0.005, TRUE_NOW_COLOUR);
    push(&mind.gripper_now, 0.007, PREDICTED_NOW_COLOUR);
    push(&mind.gripper_final, 0.007, PREDICTED_FINAL_COLOUR);
    if let Some(o) = &mind.object {
        push(std::slice::from_ref(o), 0.012, OBJECT_COLOUR);
    }
    let arrows = mind
        .velocity
        .iter()
        .map(|(from, vel)| OverlayArrow {
            from: v(from),
            to: v(from) + v(vel),
            colour: VELOCITY_COLOUR,
        })
        .collect();
    (pts, arrows)
}

/// Logs the mind to Rerun under `episodes/NAME/mind/...` at its tick.
pub fn log_to_rerun(
    rec: &rerun::RecordingStream,
    name: &str,
    mind: &MindView,
) -> anyhow::Result<()> {
    let timeline = rerun::TimelineName::try_new(name)
        .map_err(|e| anyhow::anyhow!("timeline {name:?}: {e}"))?;
    rec.set_time_sequence(timeline, i64::from(mind.tick));
    let root = format!("episodes/{name}/mind");
    let f32s = |list: &[[f64; 3]]| -> Vec<[f32; 3]> {
        list.iter()
            .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
            .collect()
    };
    let colour = |c: [f32; 4]| {
        rerun::Color::from_unmultiplied_rgba(
            (c[0] * 255.0) as u8,
            (c[1] * 255.0) as u8,
            (c[2] * 255.0) as u8,
            255,
        )
    };
    for (path, list, c) in [
        ("feature_points", &mind.feature_points, FEATURE_COLOUR),
        (
            "gripper_now_predicted",
            &mind.gripper_now,
            PREDICTED_NOW_COLOUR,
        ),
        (
            "gripper_final_predicted",
            &mind.gripper_final,
            PREDICTED_FINAL_COLOUR,
        ),
    ] {
        rec.log(
            format!("{root}/{path}"),
            &rerun::Points3D::new(f32s(list))
                .with_colors([colour(c)])
                .with_radii([0.006f32]),
        )?;
    }
    if let Some(o) = &mind.object {
        rec.log(
            format!("{root}/object_predicted"),
            &rerun::Points3D::new(f32s(std::slice::from_ref(o)))
                .with_colors([colour(OBJECT_COLOUR)])
                .with_radii([0.012f32]),
        )?;
    }
    if let Some((from, v)) = &mind.velocity {
        rec.log(
            format!("{root}/velocity"),
            &rerun::Arrows3D::from_vectors([[v[0] as f32, v[1] as f32, v[2] as f32]])
                .with_origins([[from[0] as f32, from[1] as f32, from[2] as f32]])
                .with_colors([colour(VELOCITY_COLOUR)]),
        )?;
    }
    Ok(())
}

/// The world point seen at a pixel of a camera, for tests: the inverse of what
/// [`feature_point_world`] does with a depth.
pub fn pixel_of(
    k: &CameraIntrinsics,
    world_from_camera: &Isometry3<f64>,
    world: &Vector3<f64>,
) -> Option<(f64, f64)> {
    let p = world_from_camera.inverse() * Point3::from(*world);
    vril_render::projection::project(k, &p).map(|(u, v, _)| (u, v))
}
