//! Writes one episode while it runs: `NAME.mcap.partial`, zstd chunks, then finalised
//! atomically (flush, fsync, rename to `NAME.mcap`, fsync the directory), so a crash
//! leaves every earlier episode whole and the current one visibly partial.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use foxglove::Encode;
use foxglove::messages as fg;
use nalgebra::Isometry3;
use vril_sim::Control;
use vril_sim::observation::{CameraFrame, Observation};

use super::schema::{
    AuxLabels, ControlSource, ControlStep, FinalLabels, GovernorCounts, GripperHistory,
    ObjectPosition,
};
use super::{
    EpisodeHeader, EpisodeOutcome, PARTIAL_SUFFIX, TOPIC_CALIBRATION, TOPIC_CONTROL, TOPIC_DEPTH,
    TOPIC_FINAL, TOPIC_GOVERNOR, TOPIC_GRIPPER, TOPIC_LABELS, TOPIC_OBJECT, TOPIC_RGB,
    TOPIC_SOURCE, TOPIC_TARGET, TOPIC_TF, metadata_records, tick_time_ns,
};
use crate::LearnError;

/// Frame names used in episode files.
pub const BASE_FRAME: &str = "base";
/// The head camera's optical frame.
pub const CAMERA_FRAME: &str = "head_camera_optical";

/// Everything recorded at one 10 Hz tick.
pub struct TickRecord<'a> {
    /// What the policy sees at the tick, before its command.
    pub observation: &'a Observation,
    /// The control of the tick, `u_t`.
    pub control: Control,
    /// The gripper target the tick commanded (base frame, after the governor).
    pub base_from_target: Isometry3<f64>,
    /// Named frames `(parent, child, parent_from_child)`: robot links and the camera.
    pub frames: Vec<(&'static str, &'static str, Isometry3<f64>)>,
    /// The head camera's intrinsics at the policy's resolution: `(fx, fy, cx, cy)`.
    pub intrinsics: [f64; 4],
    /// The left gripper's points (plane and cube; else empty).
    pub left_gripper_points: Vec<f64>,
    /// Governor counts since the episode began.
    pub governor: vril_sim::GovernorStats,
    /// `scripted`, `person` or `policy`.
    pub source: &'static str,
}

struct Channels {
    rgb: u16,
    depth: u16,
    calibration: u16,
    tf: u16,
    target: u16,
    gripper: u16,
    control: u16,
    labels: u16,
    governor: u16,
    source: u16,
    last: u16,
    object: u16,
    /// `(rgb, depth, calibration)` of the full-resolution camera, when recorded.
    hd: Option<(u16, u16, u16)>,
}

/// An episode being written.
pub struct EpisodeWriter {
    final_path: PathBuf,
    partial_path: PathBuf,
    mcap: mcap::Writer<BufWriter<File>>,
    channels: Channels,
    sequence: u32,
    ticks: u32,
}

fn add<T: Encode>(
    mcap: &mut mcap::Writer<BufWriter<File>>,
    topic: &str,
    path: &Path,
) -> Result<u16, LearnError> {
    let schema = T::get_schema()
        .ok_or_else(|| LearnError::format(path, format!("no schema for {topic}")))?;
    let sid = mcap
        .add_schema(&schema.name, &schema.encoding, &schema.data)
        .map_err(|e| LearnError::format(path, format!("schema for {topic}: {e}")))?;
    mcap.add_channel(sid, topic, &T::get_message_encoding(), &BTreeMap::new())
        .map_err(|e| LearnError::format(path, format!("channel {topic}: {e}")))
}

fn timestamp(tick: u32) -> Option<fg::Timestamp> {
    timestamp_ns(tick_time_ns(tick))
}

fn timestamp_ns(ns: u64) -> Option<fg::Timestamp> {
    Some(fg::Timestamp::new(
        (ns / 1_000_000_000) as u32,
        (ns % 1_000_000_000) as u32,
    ))
}

/// The colour and depth images of a frame, stamped `ns`.
fn images(f: &CameraFrame, ns: u64) -> (fg::RawImage, fg::RawImage) {
    let (w, h) = (f.width(), f.height());
    let rgb = fg::RawImage {
        timestamp: timestamp_ns(ns),
        frame_id: CAMERA_FRAME.to_owned(),
        width: w,
        height: h,
        encoding: "rgb8".to_owned(),
        step: 3 * w,
        data: foxglove::bytes::Bytes::copy_from_slice(f.rgb()),
    };
    // 32FC1 is little-endian floats: on such a host the floats' bytes are the data.
    let depth_bytes: Vec<u8> = if cfg!(target_endian = "little") {
        bytemuck::cast_slice::<f32, u8>(f.depth_m()).to_vec()
    } else {
        f.depth_m().iter().flat_map(|d| d.to_le_bytes()).collect()
    };
    let depth = fg::RawImage {
        timestamp: timestamp_ns(ns),
        frame_id: CAMERA_FRAME.to_owned(),
        width: w,
        height: h,
        encoding: "32FC1".to_owned(),
        step: 4 * w,
        data: foxglove::bytes::Bytes::from(depth_bytes),
    };
    (rgb, depth)
}

/// The camera's calibration message for `(fx, fy, cx, cy)` at `w` x `h`.
fn calibration(w: u32, h: u32, [fx, fy, cx, cy]: [f64; 4], ns: u64) -> fg::CameraCalibration {
    fg::CameraCalibration {
        timestamp: timestamp_ns(ns),
        frame_id: CAMERA_FRAME.to_owned(),
        width: w,
        height: h,
        distortion_model: String::new(),
        d: Vec::new(),
        k: vec![fx, 0.0, cx, 0.0, fy, cy, 0.0, 0.0, 1.0],
        r: vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: vec![fx, 0.0, cx, 0.0, 0.0, fy, cy, 0.0, 0.0, 0.0, 1.0, 0.0],
    }
}

fn pose(p: &Isometry3<f64>) -> (fg::Vector3, fg::Quaternion) {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    (
        fg::Vector3 {
            x: t.x,
            y: t.y,
            z: t.z,
        },
        fg::Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        },
    )
}

impl EpisodeWriter {
    /// Starts `dir/NAME.mcap.partial` with the episode's header as MCAP metadata.
    pub fn create(dir: &Path, name: &str, header: &EpisodeHeader) -> Result<Self, LearnError> {
        std::fs::create_dir_all(dir).map_err(|e| LearnError::io(dir, e))?;
        let final_path = dir.join(format!("{name}.mcap"));
        let partial_path = dir.join(format!("{name}.mcap{PARTIAL_SUFFIX}"));
        let file = File::create(&partial_path).map_err(|e| LearnError::io(&partial_path, e))?;
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(format!("vril {}", env!("CARGO_PKG_VERSION")))
            // One chunk a second of recording: a crash loses at most the last second.
            .chunk_size(Some(1 << 20));
        let path = partial_path.clone();
        let mut mcap = options
            .create(BufWriter::new(file))
            .map_err(|e| LearnError::format(&path, format!("starting the MCAP file: {e}")))?;
        let channels = Channels {
            rgb: add::<fg::RawImage>(&mut mcap, TOPIC_RGB, &path)?,
            depth: add::<fg::RawImage>(&mut mcap, TOPIC_DEPTH, &path)?,
            calibration: add::<fg::CameraCalibration>(&mut mcap, TOPIC_CALIBRATION, &path)?,
            tf: add::<fg::FrameTransforms>(&mut mcap, TOPIC_TF, &path)?,
            target: add::<fg::PoseInFrame>(&mut mcap, TOPIC_TARGET, &path)?,
            gripper: add::<GripperHistory>(&mut mcap, TOPIC_GRIPPER, &path)?,
            control: add::<ControlStep>(&mut mcap, TOPIC_CONTROL, &path)?,
            labels: add::<AuxLabels>(&mut mcap, TOPIC_LABELS, &path)?,
            governor: add::<GovernorCounts>(&mut mcap, TOPIC_GOVERNOR, &path)?,
            source: add::<ControlSource>(&mut mcap, TOPIC_SOURCE, &path)?,
            last: add::<FinalLabels>(&mut mcap, TOPIC_FINAL, &path)?,
            object: add::<ObjectPosition>(&mut mcap, TOPIC_OBJECT, &path)?,
            hd: match header.hd_camera {
                Some(_) => Some((
                    add::<fg::RawImage>(&mut mcap, super::TOPIC_HD_RGB, &path)?,
                    add::<fg::RawImage>(&mut mcap, super::TOPIC_HD_DEPTH, &path)?,
                    add::<fg::CameraCalibration>(&mut mcap, super::TOPIC_HD_CALIBRATION, &path)?,
                )),
                None => None,
            },
        };
        let header_record = mcap::records::Metadata {
            name: super::HEADER_METADATA.to_owned(),
            metadata: metadata_records(header)
                .map_err(|e| LearnError::format(&path, format!("header: {e}")))?,
        };
        mcap.write_metadata(&header_record)
            .map_err(|e| LearnError::format(&path, format!("header: {e}")))?;
        Ok(Self {
            final_path,
            partial_path,
            mcap,
            channels,
            sequence: 0,
            ticks: 0,
        })
    }

    /// Where the finished file will be.
    pub fn final_path(&self) -> &Path {
        &self.final_path
    }

    /// Records one frame of the full-resolution camera, `ns` after the episode began
    /// (the header must have announced it).
    pub fn write_hd_frame(
        &mut self,
        ns: u64,
        frame: &CameraFrame,
        intrinsics: [f64; 4],
    ) -> Result<(), LearnError> {
        let Some((rgb_channel, depth_channel, calibration_channel)) = self.channels.hd else {
            return Err(LearnError::format(
                &self.partial_path,
                "a full-resolution frame, but the header announced no such camera",
            ));
        };
        let (rgb, depth) = images(frame, ns);
        self.write_at(rgb_channel, ns, &rgb)?;
        self.write_at(depth_channel, ns, &depth)?;
        let c = calibration(frame.width(), frame.height(), intrinsics, ns);
        self.write_at(calibration_channel, ns, &c)
    }

    fn write<T: Encode>(&mut self, channel: u16, tick: u32, message: &T) -> Result<(), LearnError> {
        self.write_at(channel, tick_time_ns(tick), message)
    }

    fn write_at<T: Encode>(
        &mut self,
        channel: u16,
        time: u64,
        message: &T,
    ) -> Result<(), LearnError> {
        let mut buf = Vec::new();
        message
            .encode(&mut buf)
            .map_err(|e| LearnError::format(&self.partial_path, format!("encoding: {e}")))?;
        self.sequence += 1;
        self.mcap
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: channel,
                    sequence: self.sequence,
                    log_time: time,
                    publish_time: time,
                },
                &buf,
            )
            .map_err(|e| LearnError::format(&self.partial_path, format!("writing: {e}")))
    }

    /// Records one tick; ticks must come in order, one each.
    pub fn write_tick(&mut self, r: &TickRecord<'_>) -> Result<(), LearnError> {
        let o = r.observation;
        let tick = o.tick();
        if tick != self.ticks {
            return Err(LearnError::format(
                &self.partial_path,
                format!("tick {tick} written after {} ticks", self.ticks),
            ));
        }
        let f = o.frame();
        let ns = tick_time_ns(tick);
        let (rgb, depth) = images(f, ns);
        self.write(self.channels.rgb, tick, &rgb)?;
        self.write(self.channels.depth, tick, &depth)?;
        let calibration = calibration(f.width(), f.height(), r.intrinsics, ns);
        self.write(self.channels.calibration, tick, &calibration)?;
        let transforms = r
            .frames
            .iter()
            .map(|(parent, child, p)| {
                let (t, q) = pose(p);
                fg::FrameTransform {
                    timestamp: timestamp(tick),
                    parent_frame_id: (*parent).to_owned(),
                    child_frame_id: (*child).to_owned(),
                    translation: Some(t),
                    rotation: Some(q),
                }
            })
            .collect();
        self.write(self.channels.tf, tick, &fg::FrameTransforms { transforms })?;
        let (t, q) = pose(&r.base_from_target);
        let target = fg::PoseInFrame {
            timestamp: timestamp(tick),
            frame_id: BASE_FRAME.to_owned(),
            pose: Some(fg::Pose {
                position: Some(t),
                orientation: Some(q),
            }),
        };
        self.write(self.channels.target, tick, &target)?;
        let gripper = GripperHistory {
            tick,
            history: o.gripper_history().to_vec(),
            closed: o.gripper_closed(),
        };
        self.write(self.channels.gripper, tick, &gripper)?;
        let control = ControlStep {
            tick,
            omega: r.control.omega.as_slice().to_vec(),
            v: r.control.v.as_slice().to_vec(),
            g: r.control.g,
        };
        self.write(self.channels.control, tick, &control)?;
        let labels = AuxLabels {
            tick,
            gripper_points: o.gripper_points().to_vec(),
            left_gripper_points: r.left_gripper_points.clone(),
        };
        self.write(self.channels.labels, tick, &labels)?;
        let g = &r.governor;
        let governor = GovernorCounts {
            tick,
            rejected_non_finite: g.rejected_non_finite,
            clamped_to_workspace: g.clamped_to_workspace,
            limited_translation: g.limited_translation,
            limited_rotation: g.limited_rotation,
        };
        self.write(self.channels.governor, tick, &governor)?;
        let source = ControlSource {
            tick,
            source: r.source.to_owned(),
        };
        self.write(self.channels.source, tick, &source)?;
        self.ticks += 1;
        Ok(())
    }

    /// Ticks written so far.
    pub fn ticks(&self) -> u32 {
        self.ticks
    }

    /// Writes the labels known at the end (`p_T`; the inferred object position of every
    /// tick, if the task has it: one per tick written, or none) and the outcome, finishes
    /// the file, syncs it and renames it into place. Returns the final path.
    pub fn finish(
        mut self,
        outcome: &EpisodeOutcome,
        final_gripper_points: &[f64],
        object_positions: Option<&[Option<nalgebra::Vector3<f64>>]>,
    ) -> Result<PathBuf, LearnError> {
        let path = self.partial_path.clone();
        if let Some(positions) = object_positions {
            if positions.len() != self.ticks as usize {
                return Err(LearnError::format(
                    &path,
                    format!(
                        "{} object positions for {} ticks",
                        positions.len(),
                        self.ticks
                    ),
                ));
            }
            for (t, p) in positions.iter().enumerate() {
                let message = ObjectPosition {
                    tick: t as u32,
                    position: p.map_or_else(Vec::new, |v| vec![v.x, v.y, v.z]),
                };
                let channel = self.channels.object;
                self.write(channel, t as u32, &message)?;
            }
        }
        let last = FinalLabels {
            tick: self.ticks,
            gripper_points: final_gripper_points.to_vec(),
        };
        let channel = self.channels.last;
        self.write(channel, self.ticks, &last)?;
        let record = mcap::records::Metadata {
            name: super::OUTCOME_METADATA.to_owned(),
            metadata: metadata_records(outcome)
                .map_err(|e| LearnError::format(&path, format!("outcome: {e}")))?,
        };
        self.mcap
            .write_metadata(&record)
            .map_err(|e| LearnError::format(&path, format!("outcome: {e}")))?;
        self.mcap
            .finish()
            .map_err(|e| LearnError::format(&path, format!("finishing: {e}")))?;
        let file = self
            .mcap
            .into_inner()
            .into_inner()
            .map_err(|e| LearnError::io(&path, e.into_error()))?;
        file.sync_all().map_err(|e| LearnError::io(&path, e))?;
        drop(file);
        std::fs::rename(&path, &self.final_path).map_err(|e| LearnError::io(&path, e))?;
        if let Some(dir) = self.final_path.parent() {
            File::open(dir)
                .and_then(|d| d.sync_all())
                .map_err(|e| LearnError::io(dir, e))?;
        }
        Ok(self.final_path)
    }
}
