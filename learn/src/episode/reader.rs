//! Reads an episode file back into samples `(o_t, u_t, labels)`, in order, every shape
//! checked. A corrupt, truncated or foreign file, a missing topic or a wrong shape is an
//! error naming the file and the problem, never a panic.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use foxglove::messages as fg;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use prost::Message;
use vril_sim::Control;
use vril_sim::observation::{CameraFrame, GRIPPER_HISTORY_LEN, Observation};

use super::schema::{
    AuxLabels, ControlSource, ControlStep, FinalLabels, GripperHistory, ObjectPosition,
};
use super::{
    EpisodeHeader, EpisodeOutcome, HEADER_METADATA, OUTCOME_METADATA, TOPIC_CALIBRATION,
    TOPIC_CONTROL, TOPIC_DEPTH, TOPIC_FINAL, TOPIC_GRIPPER, TOPIC_LABELS, TOPIC_OBJECT, TOPIC_RGB,
    TOPIC_SOURCE, TOPIC_TARGET, TOPIC_TF, from_metadata_records,
};
use crate::LearnError;

/// One training sample: what the policy saw, what was done, and the labels.
#[derive(Clone, Debug, PartialEq)]
pub struct Sample {
    /// `o_t`.
    pub observation: Observation,
    /// `u_t`.
    pub control: Control,
    /// `p_t` (9).
    pub gripper_points: Vec<f64>,
    /// The left gripper's points (9; plane and cube, else empty).
    pub left_gripper_points: Vec<f64>,
    /// The object's position inferred from the gripper's history (pushing,
    /// grasp-and-place, grasp-drop-push; `None` where unknown or not recorded).
    pub object_position: Option<Vector3<f64>>,
    /// The commanded gripper target (base frame).
    pub base_from_target: Isometry3<f64>,
    /// Named frames `(parent, child, parent_from_child)`: robot links and the camera.
    pub frames: Vec<(String, String, Isometry3<f64>)>,
    /// The head camera's intrinsics `(fx, fy, cx, cy)` at the frames' size.
    pub intrinsics: [f64; 4],
    /// Who commanded the tick: `scripted`, `person` or `policy` (a take-over switches
    /// from `policy` to `person` mid-episode).
    pub source: String,
}

/// A whole episode file.
#[derive(Clone, Debug)]
pub struct EpisodeFile {
    /// Where it was read from.
    pub path: PathBuf,
    /// Its header.
    pub header: EpisodeHeader,
    /// Its outcome.
    pub outcome: EpisodeOutcome,
    /// `p_T` (9).
    pub final_gripper_points: Vec<f64>,
    /// Every tick, in order.
    pub samples: Vec<Sample>,
}

#[derive(Default)]
struct TickParts {
    rgb: Option<fg::RawImage>,
    depth: Option<fg::RawImage>,
    gripper: Option<GripperHistory>,
    control: Option<ControlStep>,
    labels: Option<AuxLabels>,
    object: Option<ObjectPosition>,
    tf: Option<fg::FrameTransforms>,
    target: Option<fg::PoseInFrame>,
    calibration: Option<fg::CameraCalibration>,
    source: Option<ControlSource>,
}

fn isometry(
    path: &Path,
    what: &str,
    t: Option<&fg::Vector3>,
    q: Option<&fg::Quaternion>,
) -> Result<Isometry3<f64>, LearnError> {
    let (Some(t), Some(q)) = (t, q) else {
        return Err(LearnError::format(
            path,
            format!("{what} lacks a translation or rotation"),
        ));
    };
    let q = Quaternion::new(q.w, q.x, q.y, q.z);
    let finite = [t.x, t.y, t.z, q.w, q.i, q.j, q.k]
        .iter()
        .all(|x| x.is_finite());
    if !finite || q.norm() < 1e-6 {
        return Err(LearnError::format(path, format!("{what} is not a pose")));
    }
    Ok(Isometry3::from_parts(
        Translation3::new(t.x, t.y, t.z),
        UnitQuaternion::new_normalize(q),
    ))
}

fn decode<M: Message + Default>(path: &Path, topic: &str, data: &[u8]) -> Result<M, LearnError> {
    M::decode(data).map_err(|e| LearnError::format(path, format!("a {topic} message: {e}")))
}

fn three(path: &Path, what: &str, v: &[f64]) -> Result<Vector3<f64>, LearnError> {
    match v {
        [x, y, z] if v.iter().all(|a| a.is_finite()) => Ok(Vector3::new(*x, *y, *z)),
        _ => Err(LearnError::format(
            path,
            format!("{what} has {} numbers, not 3 finite ones", v.len()),
        )),
    }
}

/// Little-endian f32s from bytes (a length that is a multiple of 4).
fn f32s_from_le_bytes(bytes: &[u8]) -> Vec<f32> {
    if cfg!(target_endian = "little") {
        // One copy into aligned storage: the bytes are already the floats.
        let n = bytes.len() / 4;
        let mut out = vec![0f32; n];
        bytemuck::cast_slice_mut::<f32, u8>(&mut out).copy_from_slice(&bytes[..n * 4]);
        out
    } else {
        bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect()
    }
}

/// Reads the episode at `path`.
pub fn read_episode(path: &Path) -> Result<EpisodeFile, LearnError> {
    let bytes = std::fs::read(path).map_err(|e| LearnError::io(path, e))?;
    parse_episode(path, &bytes)
}

/// The largest chunk vril reads (decompressed). vril writes 1 MiB chunks; a corrupt
/// chunk header can claim exabytes.
const MAX_CHUNK_BYTES: u64 = 64 << 20;

/// Every record of the file in order, chunks decompressed. vril decompresses chunks
/// itself rather than through `mcap`'s `ChunkFlattener`: that one trusts record lengths
/// inside a chunk and tried to allocate 5 EB for a corrupted one (found by the mutation
/// test). Here every length is bounded by the bytes actually there, and each chunk's CRC
/// is checked.
fn for_each_record(
    path: &Path,
    bytes: &[u8],
    mut visit: impl FnMut(mcap::records::Record<'_>) -> Result<(), LearnError>,
) -> Result<(), LearnError> {
    let corrupt =
        |e: mcap::McapError| LearnError::format(path, format!("corrupt or truncated: {e}"));
    let outer = mcap::read::LinearReader::new(bytes)
        .map_err(|e| LearnError::format(path, format!("not an MCAP file: {e}")))?;
    let mut decompressor = zstd::bulk::Decompressor::new()
        .map_err(|e| LearnError::format(path, format!("zstd: {e}")))?;
    for record in outer {
        match record.map_err(corrupt)? {
            mcap::records::Record::Chunk { header, data } => {
                if header.uncompressed_size > MAX_CHUNK_BYTES {
                    return Err(LearnError::format(
                        path,
                        format!("a chunk claims {} bytes", header.uncompressed_size),
                    ));
                }
                let size = header.uncompressed_size as usize;
                let content: Vec<u8> = match header.compression.as_str() {
                    "zstd" => decompressor
                        .decompress(&data, size)
                        .map_err(|e| LearnError::format(path, format!("a corrupt chunk: {e}")))?,
                    "" => data.to_vec(),
                    other => {
                        return Err(LearnError::format(
                            path,
                            format!("chunks compressed with {other:?} (vril writes zstd)"),
                        ));
                    }
                };
                if content.len() != size
                    || (header.uncompressed_crc != 0
                        && crc32fast::hash(&content) != header.uncompressed_crc)
                {
                    return Err(LearnError::format(path, "a corrupt chunk (size or CRC)"));
                }
                for inner in mcap::read::LinearReader::sans_magic(&content) {
                    visit(inner.map_err(corrupt)?)?;
                }
            }
            other => visit(other)?,
        }
    }
    Ok(())
}

/// Parses episode bytes (named `path` in errors).
pub fn parse_episode(path: &Path, bytes: &[u8]) -> Result<EpisodeFile, LearnError> {
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let mut header = None;
    let mut outcome = None;
    let mut last = None;
    let mut ticks: Vec<TickParts> = Vec::new();
    let mut saw_footer = false;
    for_each_record(path, bytes, |record| {
        match record {
            mcap::records::Record::Channel(c) => {
                topics.insert(c.id, c.topic);
            }
            mcap::records::Record::Metadata(m) if m.name == HEADER_METADATA => {
                header = Some(
                    from_metadata_records::<EpisodeHeader>(&m.metadata)
                        .map_err(|e| LearnError::format(path, format!("header: {e}")))?,
                );
            }
            mcap::records::Record::Metadata(m) if m.name == OUTCOME_METADATA => {
                outcome = Some(
                    from_metadata_records::<EpisodeOutcome>(&m.metadata)
                        .map_err(|e| LearnError::format(path, format!("outcome: {e}")))?,
                );
            }
            mcap::records::Record::Message { header: h, data } => {
                let Some(topic) = topics.get(&h.channel_id) else {
                    return Err(LearnError::format(
                        path,
                        format!("a message on unknown channel {}", h.channel_id),
                    ));
                };
                let tick = (h.log_time / super::tick_time_ns(1)) as usize;
                if tick > 100_000 {
                    return Err(LearnError::format(
                        path,
                        format!("tick {tick} out of range"),
                    ));
                }
                if topic == TOPIC_FINAL {
                    last = Some(decode::<FinalLabels>(path, topic, &data)?);
                    return Ok(());
                }
                if ticks.len() <= tick {
                    ticks.resize_with(tick + 1, TickParts::default);
                }
                let parts = &mut ticks[tick];
                match topic.as_str() {
                    TOPIC_RGB => parts.rgb = Some(decode(path, topic, &data)?),
                    TOPIC_DEPTH => parts.depth = Some(decode(path, topic, &data)?),
                    TOPIC_GRIPPER => parts.gripper = Some(decode(path, topic, &data)?),
                    TOPIC_CONTROL => parts.control = Some(decode(path, topic, &data)?),
                    TOPIC_LABELS => parts.labels = Some(decode(path, topic, &data)?),
                    TOPIC_OBJECT => parts.object = Some(decode(path, topic, &data)?),
                    TOPIC_TF => parts.tf = Some(decode(path, topic, &data)?),
                    TOPIC_TARGET => parts.target = Some(decode(path, topic, &data)?),
                    TOPIC_CALIBRATION => parts.calibration = Some(decode(path, topic, &data)?),
                    TOPIC_SOURCE => parts.source = Some(decode(path, topic, &data)?),
                    _ => {}
                }
            }
            mcap::records::Record::Footer(_) => saw_footer = true,
            _ => {}
        }
        Ok(())
    })?;
    if !saw_footer {
        return Err(LearnError::format(path, "truncated: no MCAP footer"));
    }
    let header = header.ok_or_else(|| {
        LearnError::format(
            path,
            format!("not a vril episode: no {HEADER_METADATA} metadata"),
        )
    })?;
    let outcome = outcome.ok_or_else(|| {
        LearnError::format(path, format!("unfinished: no {OUTCOME_METADATA} metadata"))
    })?;
    let last = last.ok_or_else(|| LearnError::format(path, format!("no {TOPIC_FINAL} message")))?;
    if last.gripper_points.len() != 9 {
        return Err(LearnError::format(path, "p_T is not 9 numbers"));
    }
    if ticks.len() != outcome.length_ticks as usize {
        return Err(LearnError::format(
            path,
            format!(
                "{} ticks recorded, the outcome says {}",
                ticks.len(),
                outcome.length_ticks
            ),
        ));
    }
    let mut samples = Vec::with_capacity(ticks.len());
    for (t, parts) in ticks.into_iter().enumerate() {
        let missing =
            |topic: &str| LearnError::format(path, format!("tick {t} has no {topic} message"));
        let rgb = parts.rgb.ok_or_else(|| missing(TOPIC_RGB))?;
        let depth = parts.depth.ok_or_else(|| missing(TOPIC_DEPTH))?;
        let gripper = parts.gripper.ok_or_else(|| missing(TOPIC_GRIPPER))?;
        let control = parts.control.ok_or_else(|| missing(TOPIC_CONTROL))?;
        let labels = parts.labels.ok_or_else(|| missing(TOPIC_LABELS))?;
        if rgb.encoding != "rgb8" || depth.encoding != "32FC1" {
            return Err(LearnError::format(
                path,
                format!(
                    "tick {t}: images are {} and {}, not rgb8 and 32FC1",
                    rgb.encoding, depth.encoding
                ),
            ));
        }
        if (rgb.width, rgb.height) != (depth.width, depth.height)
            || rgb.step != 3 * rgb.width
            || depth.step != 4 * depth.width
        {
            return Err(LearnError::format(
                path,
                format!("tick {t}: image sizes disagree"),
            ));
        }
        if depth.data.len() % 4 != 0 {
            return Err(LearnError::format(
                path,
                format!("tick {t}: depth bytes not f32s"),
            ));
        }
        let depth_m = f32s_from_le_bytes(&depth.data);
        let frame = CameraFrame::new(rgb.width, rgb.height, Vec::from(rgb.data), depth_m)
            .map_err(|e| LearnError::format(path, format!("tick {t}: {e}")))?;
        if gripper.history.len() != GRIPPER_HISTORY_LEN {
            return Err(LearnError::format(
                path,
                format!(
                    "tick {t}: gripper history of {} numbers",
                    gripper.history.len()
                ),
            ));
        }
        let observation = Observation::new(t as u32, frame, &gripper.history, gripper.closed)
            .map_err(|e| LearnError::format(path, format!("tick {t}: {e}")))?;
        let control = Control {
            omega: three(path, "omega", &control.omega)?,
            v: three(path, "v", &control.v)?,
            g: control.g,
        };
        if labels.gripper_points.len() != 9
            || !(labels.left_gripper_points.is_empty() || labels.left_gripper_points.len() == 9)
        {
            return Err(LearnError::format(path, format!("tick {t}: label shapes")));
        }
        let object_position = match parts.object {
            Some(o) if o.position.is_empty() => None,
            Some(o) => Some(three(path, "object position", &o.position)?),
            None => None,
        };
        let tf = parts.tf.ok_or_else(|| missing(TOPIC_TF))?;
        let mut frames = Vec::with_capacity(tf.transforms.len());
        for f in &tf.transforms {
            let what = format!("tick {t}: frame {}", f.child_frame_id);
            let pose = isometry(path, &what, f.translation.as_ref(), f.rotation.as_ref())?;
            frames.push((f.parent_frame_id.clone(), f.child_frame_id.clone(), pose));
        }
        let target = parts.target.ok_or_else(|| missing(TOPIC_TARGET))?;
        let what = format!("tick {t}: the target");
        let pose = target.pose.as_ref();
        let base_from_target = isometry(
            path,
            &what,
            pose.and_then(|p| p.position.as_ref()),
            pose.and_then(|p| p.orientation.as_ref()),
        )?;
        let calibration = parts
            .calibration
            .ok_or_else(|| missing(TOPIC_CALIBRATION))?;
        let k = &calibration.k;
        if k.len() != 9 || !k.iter().all(|x| x.is_finite()) {
            return Err(LearnError::format(path, format!("tick {t}: camera matrix")));
        }
        samples.push(Sample {
            observation,
            control,
            gripper_points: labels.gripper_points,
            left_gripper_points: labels.left_gripper_points,
            object_position,
            base_from_target,
            frames,
            intrinsics: [k[0], k[4], k[2], k[5]],
            source: parts.source.ok_or_else(|| missing(TOPIC_SOURCE))?.source,
        });
    }
    Ok(EpisodeFile {
        path: path.to_path_buf(),
        header,
        outcome,
        final_gripper_points: last.gripper_points,
        samples,
    })
}
