//! One episode's recording, whoever drives it: the header from the episode's seeded
//! initial state, one record per 10 Hz tick (observation, `u_t`, the governed target,
//! frames, who was in control), and at the end the judge's verdict, `p_T` and the
//! inferred object positions. `vril demo`, `vril eval` and `vril teleop` all record
//! through it, so their files are the same format by construction.

use crate::rerun;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Vector3};
use vril_learn::episode::{
    CAMERA_FRAME, EpisodeHeader, EpisodeOutcome, EpisodeWriter, FORMAT_VERSION, HdCameraHeader,
    NoiseHeader, Sample, TickRecord,
};
use vril_learn::labels::{ObjectHandling, infer_object_positions};
use vril_render::SensorNoise;
use vril_sim::observation::{Observation, POLICY_FRAME_HEIGHT, POLICY_FRAME_WIDTH};
use vril_sim::tasks::{Episode, TaskName};
use vril_sim::{Arm, Control, compute_control};

/// The full-resolution camera: the Carmine's 640x480.
pub const HD_WIDTH: u32 = 640;
/// Its height.
pub const HD_HEIGHT: u32 = 480;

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

/// Who drives the episode, as the header and every tick name it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Operator {
    /// The scripted demonstrator.
    Scripted,
    /// A person at the app.
    Person,
    /// A trained policy.
    Policy,
}

impl Operator {
    /// The name in the file: `scripted`, `person` or `policy`.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Scripted => "scripted",
            Self::Person => "person",
            Self::Policy => "policy",
        }
    }
}

fn noise_header(n: &SensorNoise) -> NoiseHeader {
    NoiseHeader {
        model: "structured-light".to_owned(),
        seed: n.seed,
        parameters: serde_json::json!({
            "baseline_m": n.baseline_m,
            "disparity_step_px": n.disparity_step_px,
            "disparity_sigma_px": n.disparity_sigma_px,
            "grazing_limit_rad": n.grazing_limit_rad,
            "edge_jump_m": n.edge_jump_m,
            "edge_dropout": n.edge_dropout,
        }),
    }
}

/// The header of an episode recorded from `ep`'s current (initial) state.
pub fn header(
    ep: &Episode,
    operator: Operator,
    noise: Option<&SensorNoise>,
    hd_camera: bool,
    driver: serde_json::Value,
) -> EpisodeHeader {
    let initial_state = ep
        .state
        .initial
        .iter()
        .map(|(role, p)| {
            let t = p.translation.vector;
            let q = p.rotation.quaternion();
            ((*role).to_owned(), [t.x, t.y, t.z, q.i, q.j, q.k, q.w])
        })
        .collect();
    EpisodeHeader {
        format_version: FORMAT_VERSION,
        task: ep.task.as_str().to_owned(),
        split: ep.split.as_str().to_owned(),
        seed: ep.seed,
        operator: operator.as_str().to_owned(),
        initial_state,
        camera_width: POLICY_FRAME_WIDTH,
        camera_height: POLICY_FRAME_HEIGHT,
        noise: noise.map(noise_header),
        hd_camera: hd_camera.then_some(HdCameraHeader {
            width: HD_WIDTH,
            height: HD_HEIGHT,
            rate_hz: 30,
        }),
        vril_version: env!("CARGO_PKG_VERSION").to_owned(),
        config: serde_json::json!({
            "world": ep.world.config(),
            "driver": driver,
            "recording": { "noise": noise.is_some() },
        }),
    }
}

/// An episode being recorded (into a file when it has a writer; the labels are
/// gathered either way).
pub struct Recording {
    writer: Option<EpisodeWriter>,
    name: String,
    rerun: Option<rerun::RecordingStream>,
    tool: Vec<Vector3<f64>>,
    closed: Vec<bool>,
    ticks: u32,
}

impl Recording {
    /// Starts recording `name` into `dir` (none: nothing is written), streaming every
    /// tick to `rerun` when given.
    pub fn start(
        dir: Option<&Path>,
        name: &str,
        header: &EpisodeHeader,
        rerun: Option<rerun::RecordingStream>,
    ) -> anyhow::Result<Self> {
        let writer = match dir {
            Some(dir) => Some(EpisodeWriter::create(dir, name, header)?),
            None => None,
        };
        Ok(Self {
            writer,
            name: name.to_owned(),
            rerun,
            tool: Vec::new(),
            closed: Vec::new(),
            ticks: 0,
        })
    }

    /// The episode's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Ticks recorded.
    pub fn ticks(&self) -> u32 {
        self.ticks
    }

    /// Writes one full-resolution frame taken `ns` into the episode.
    pub fn write_hd_frame(
        &mut self,
        ns: u64,
        frame: &vril_sim::observation::CameraFrame,
        intrinsics: [f64; 4],
    ) -> anyhow::Result<()> {
        if let Some(w) = self.writer.as_mut() {
            w.write_hd_frame(ns, frame, intrinsics)?;
        }
        Ok(())
    }

    /// Records the tick `ep` just ran: `observation` was taken before its command,
    /// `before` is the target before it, `intended` where the driver meant it to go when
    /// its command was disturbed on purpose, `closed` the gripper command, `source` who
    /// was in control. Returns the tick's control `u_t`: from `before` to the target the
    /// tick reached, or to `intended` when given.
    pub fn tick(
        &mut self,
        ep: &Episode,
        observation: &Observation,
        before: &Isometry3<f64>,
        intended: Option<&Isometry3<f64>>,
        closed: bool,
        source: Operator,
    ) -> anyhow::Result<Control> {
        let robot = ep.world.robot();
        let after = robot.target(Arm::Right);
        let k = ep
            .world
            .head_camera()
            .intrinsics
            .scaled(POLICY_FRAME_WIDTH, POLICY_FRAME_HEIGHT);
        let left = if ep.task.info().uses_left_arm {
            robot
                .gripper_points(Arm::Left)
                .iter()
                .flat_map(|p| p.iter().copied().collect::<Vec<_>>())
                .collect()
        } else {
            Vec::new()
        };
        let p = observation.gripper_points();
        self.tool.push(Vector3::new(p[0], p[1], p[2]));
        self.closed.push(observation.gripper_closed());
        let record = TickRecord {
            observation,
            control: compute_control(before, intended.unwrap_or(&after), closed),
            base_from_target: after,
            frames: vec![
                ("base", "right_tool", robot.tool_pose(Arm::Right)),
                ("base", "left_tool", robot.tool_pose(Arm::Left)),
                (
                    "base",
                    CAMERA_FRAME,
                    ep.world.head_camera().world_from_camera,
                ),
            ],
            intrinsics: [k.fx, k.fy, k.cx, k.cy],
            left_gripper_points: left,
            governor: robot.governor_stats(Arm::Right),
            source: source.as_str(),
        };
        self.ticks += 1;
        if let Some(writer) = self.writer.as_mut() {
            writer.write_tick(&record)?;
        }
        if let Some(rec) = &self.rerun {
            let sample = Sample {
                observation: observation.clone(),
                control: record.control,
                gripper_points: observation.gripper_points().to_vec(),
                left_gripper_points: record.left_gripper_points.clone(),
                object_position: None,
                base_from_target: after,
                frames: record
                    .frames
                    .iter()
                    .map(|(p, c, f)| ((*p).to_owned(), (*c).to_owned(), *f))
                    .collect(),
                intrinsics: record.intrinsics,
                source: source.as_str().to_owned(),
            };
            crate::rerun_sink::log_sample(rec, &self.name, &sample)?;
        }
        Ok(record.control)
    }

    /// Judges `ep` (the task's success test, after the rest wait) and finishes the file
    /// with the verdict, `p_T` (the gripper's points at the last commanded tick, before
    /// the judge moves it) and the inferred object positions. Returns the file (when one
    /// was written) and the verdict.
    pub fn finish(self, ep: &mut Episode) -> anyhow::Result<(Option<PathBuf>, EpisodeOutcome)> {
        let final_points: Vec<f64> = ep
            .world
            .robot()
            .gripper_points(Arm::Right)
            .iter()
            .flat_map(|p| p.iter().copied().collect::<Vec<_>>())
            .collect();
        let verdict = ep.evaluate()?;
        let outcome = EpisodeOutcome {
            success: verdict.success,
            detail: verdict.detail,
            failures: verdict.failures.iter().map(|f| f.name.to_owned()).collect(),
            length_ticks: self.ticks,
        };
        let positions =
            object_handling(ep.task).map(|h| infer_object_positions(h, &self.tool, &self.closed));
        let path = match self.writer {
            Some(w) => Some(w.finish(&outcome, &final_points, positions.as_deref())?),
            None => None,
        };
        Ok((path, outcome))
    }
}
