//! The visuomotor policy (section IV): its configurations, network, losses, the
//! normalisation fixed from the training set, the model files, and the trained policy
//! that implements [`vril_sim::policy::Policy`] from an [`Observation`] alone.

pub mod config;
pub mod conv;
pub mod conv_op;
pub mod loss;
pub mod network;

use std::path::{Path, PathBuf};

use burn::module::Module;
use burn::tensor::{Device, Tensor, TensorData};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use vril_sim::observation::Observation;
use vril_sim::{Control, SimError};

use crate::LearnError;
pub use config::{AuxHead, ConvInit, FirstLayerInit, LossWeights, NetworkConfig};
pub use network::{Inputs, Network, Outputs};

/// Version of the model directory's `policy.json`.
pub const MODEL_FORMAT_VERSION: u32 = 1;
/// The weights' file in a model directory (burnpack).
pub const WEIGHTS_FILE: &str = "weights.bpk";
/// The model's description in a model directory.
pub const META_FILE: &str = "policy.json";

/// Auxiliary heads predict positions in decimetres (centred on the training mean); the
/// l2 of Eq. 8 is taken in millimetres, where the paper's weight 1e-4 balances the
/// control loss (in metres it would be a million times weaker and the heads would not
/// shape the features).
pub const AUX_OUTPUT_M: f32 = 0.1;
/// The unit of the auxiliary loss.
pub const AUX_LOSS_M: f32 = 0.001;

/// The compute devices this vril was built with, by the names [`device`] takes.
pub fn device_names() -> &'static [&'static str] {
    if cfg!(feature = "wgpu") {
        &["flex", "wgpu"]
    } else {
        &["flex"]
    }
}

/// The compute device by name: `flex` (the default: burn's CPU backend with SIMD and
/// rayon, AVX-512 where the CPU has it, and vril's own convolutions), or `wgpu` in a
/// build with the `wgpu` feature (burn's CubeCL backend on wgpu: Vulkan on Linux, the
/// adapter wgpu's default selection picks, `CUBECL_WGPU_DEFAULT_DEVICE` to choose
/// another; Mesa's lavapipe where there is no GPU).
///
/// The wgpu runtime starts on the first call, which fails with the reason when no
/// adapter answers; later calls return the same device.
pub fn device(name: &str) -> Result<Device, LearnError> {
    match name {
        "flex" | "cpu" => Ok(Device::flex()),
        #[cfg(feature = "wgpu")]
        "wgpu" | "gpu" => wgpu_device(),
        other => Err(LearnError::Config(format!(
            "unknown or not compiled device {other:?}: this vril was built with {}{}",
            device_names().join(", "),
            if cfg!(feature = "wgpu") {
                ""
            } else {
                " (`wgpu` needs `cargo build --features wgpu`)"
            }
        ))),
    }
}

/// The wgpu device and its adapter's description, started once per process.
#[cfg(feature = "wgpu")]
fn wgpu_runtime() -> Result<&'static (Device, String), LearnError> {
    static WGPU: std::sync::OnceLock<Result<(Device, String), String>> = std::sync::OnceLock::new();
    WGPU.get_or_init(|| {
        let (device, setup) = Device::wgpu_options()
            .init_with_setup()
            .map_err(|e| format!("device wgpu: no usable wgpu adapter: {e}"))?;
        let info = setup.adapter.get_info();
        Ok((
            device,
            format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type),
        ))
    })
    .as_ref()
    .map_err(|e| LearnError::Config(e.clone()))
}

#[cfg(feature = "wgpu")]
fn wgpu_device() -> Result<Device, LearnError> {
    wgpu_runtime().map(|(device, _)| device.clone())
}

/// What runs a device of [`device`]'s names: the backend and, for `wgpu`, the adapter.
pub fn device_description(name: &str) -> Result<String, LearnError> {
    match name {
        "flex" | "cpu" => Ok(crate::bench::flex_description()),
        #[cfg(feature = "wgpu")]
        "wgpu" | "gpu" => wgpu_runtime().map(|(_, adapter)| {
            format!("burn 0.22.1 wgpu (CubeCL; convolutions: burn's conv2d) on {adapter}")
        }),
        other => device(other).map(|_| other.to_owned()),
    }
}

/// Fixed from the training set and stored with the model, so training and replay feed
/// the network the same numbers.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// Mean of the gripper points' x, y, z (m).
    pub point_mean: [f32; 3],
    /// Their standard deviation (m).
    pub point_std: [f32; 3],
    /// Mean of the valid (non-zero) depths (m).
    pub depth_mean: f32,
    /// Their standard deviation (m).
    pub depth_std: f32,
    /// Per auxiliary head, the mean of its label (m), per component.
    pub aux_mean: Vec<Vec<f32>>,
}

impl Normalizer {
    /// A normalised gripper-point history.
    pub fn points(&self, history: &[f64]) -> Vec<f32> {
        history
            .iter()
            .enumerate()
            .map(|(i, &p)| (p as f32 - self.point_mean[i % 3]) / self.point_std[i % 3])
            .collect()
    }
}

/// A frame as the network's input: averaged over `downsample` blocks, colour as bytes,
/// depth in metres (0 where nothing was measured; a block's depth averages its valid
/// pixels).
#[derive(Clone, Debug, PartialEq)]
pub struct InputFrame {
    /// Width after downsampling.
    pub width: usize,
    /// Height after downsampling.
    pub height: usize,
    /// Planar colour: all R, then G, then B (`3 * width * height`).
    pub rgb: Vec<u8>,
    /// Depth (m).
    pub depth: Vec<f32>,
}

impl InputFrame {
    /// The network's view of an observation's frame.
    pub fn from_observation(observation: &Observation, downsample: usize) -> Self {
        let frame = observation.frame();
        let (w0, h0) = (frame.width() as usize, frame.height() as usize);
        let (w, h) = (w0 / downsample, h0 / downsample);
        let (rgb0, depth0) = (frame.rgb(), frame.depth_m());
        let mut rgb = vec![0u8; 3 * w * h];
        let mut depth = vec![0f32; w * h];
        for y in 0..h {
            for x in 0..w {
                let mut sum = [0u32; 3];
                let (mut dsum, mut dn) = (0f32, 0u32);
                for dy in 0..downsample {
                    for dx in 0..downsample {
                        let i = (y * downsample + dy) * w0 + x * downsample + dx;
                        for (c, s) in sum.iter_mut().enumerate() {
                            *s += u32::from(rgb0[3 * i + c]);
                        }
                        if depth0[i] > 0.0 {
                            dsum += depth0[i];
                            dn += 1;
                        }
                    }
                }
                let n = (downsample * downsample) as u32;
                for (c, s) in sum.iter().enumerate() {
                    rgb[c * w * h + y * w + x] = ((s + n / 2) / n) as u8;
                }
                depth[y * w + x] = if dn > 0 { dsum / dn as f32 } else { 0.0 };
            }
        }
        Self {
            width: w,
            height: h,
            rgb,
            depth,
        }
    }

    /// Appends the normalised colour (`x / 255 - 0.5`) to `rgb` and depth to `depth`.
    pub fn push_normalised(&self, n: &Normalizer, rgb: &mut Vec<f32>, depth: &mut Vec<f32>) {
        rgb.extend(self.rgb.iter().map(|&c| f32::from(c) / 255.0 - 0.5));
        depth.extend(self.depth.iter().map(|&d| normalised_depth(n, d)));
    }

    /// [`Self::push_normalised`] of the frame moved by `(dx, dy)` pixels (right and
    /// down): the pixel at `(x, y)` is the frame's at `(x - dx, y - dy)`, clamped to the
    /// frame, so the border rows and columns repeat into the uncovered strip (the
    /// replicate-padded random shift of DrQ and robomimic's crop randomiser). Colour and
    /// depth move together.
    pub fn push_normalised_shifted(
        &self,
        n: &Normalizer,
        (dx, dy): (isize, isize),
        rgb: &mut Vec<f32>,
        depth: &mut Vec<f32>,
    ) {
        if (dx, dy) == (0, 0) {
            return self.push_normalised(n, rgb, depth);
        }
        let (w, h) = (self.width, self.height);
        let source = |x: usize, y: usize| {
            let sx = (x as isize - dx).clamp(0, w as isize - 1) as usize;
            let sy = (y as isize - dy).clamp(0, h as isize - 1) as usize;
            sy * w + sx
        };
        for c in 0..3 {
            let plane = &self.rgb[c * w * h..(c + 1) * w * h];
            for y in 0..h {
                rgb.extend((0..w).map(|x| f32::from(plane[source(x, y)]) / 255.0 - 0.5));
            }
        }
        for y in 0..h {
            depth.extend((0..w).map(|x| normalised_depth(n, self.depth[source(x, y)])));
        }
    }
}

/// A depth (m) as the network reads it: standardised, 0 where nothing was measured.
fn normalised_depth(n: &Normalizer, d: f32) -> f32 {
    if d > 0.0 {
        (d - n.depth_mean) / n.depth_std
    } else {
        0.0
    }
}

/// Everything about a trained model but its weights: `policy.json` beside them.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct PolicyMeta {
    /// [`MODEL_FORMAT_VERSION`].
    pub format_version: u32,
    /// The task it was trained for.
    pub task: String,
    /// The architecture.
    pub network: NetworkConfig,
    /// Its auxiliary heads, in order.
    pub heads: Vec<AuxHead>,
    /// Input and label normalisation.
    pub normalizer: Normalizer,
    /// How it was trained (the full configuration and what it was trained on).
    pub training: serde_json::Value,
    /// Optimiser steps taken.
    pub steps: u64,
    /// The last validation loss (Eq. 7), if there was a validation set.
    pub validation_loss: Option<f64>,
    /// The vril that wrote it.
    pub vril_version: String,
}

impl PolicyMeta {
    /// The description in the model directory `dir`, checked (format, architecture).
    pub fn read(dir: &Path) -> Result<Self, LearnError> {
        let meta_path = dir.join(META_FILE);
        let text =
            std::fs::read_to_string(&meta_path).map_err(|e| LearnError::io(&meta_path, e))?;
        let meta: PolicyMeta = serde_json::from_str(&text).map_err(|e| {
            LearnError::format(&meta_path, format!("not a vril policy description: {e}"))
        })?;
        if meta.format_version != MODEL_FORMAT_VERSION {
            return Err(LearnError::format(
                &meta_path,
                format!(
                    "model format {} (this vril reads {MODEL_FORMAT_VERSION})",
                    meta.format_version
                ),
            ));
        }
        meta.network.validate()?;
        Ok(meta)
    }
}

/// Writes `bytes` to `path` atomically: a temporary file beside it, synced, renamed.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), LearnError> {
    use std::io::Write;
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp).map_err(|e| LearnError::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| LearnError::io(&tmp, e))?;
    f.sync_all().map_err(|e| LearnError::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| LearnError::io(path, e))
}

/// Saves a network's weights to `path` atomically (burnpack).
pub fn save_weights(network: &Network, path: &Path) -> Result<(), LearnError> {
    let bytes = network
        .clone()
        .into_record()
        .into_bytes()
        .map_err(|e| LearnError::format(path, format!("encoding the weights: {e}")))?;
    write_atomically(path, &bytes)
}

/// Loads weights from `path` into `network` (which fixes the shapes).
pub fn load_weights(network: Network, path: &Path) -> Result<Network, LearnError> {
    network
        .try_load_file(path)
        .map_err(|e| LearnError::format(path, format!("loading the weights: {e}")))
}

/// A trained policy: the network in inference mode and what it needs to read an
/// observation and give a control.
#[derive(Clone)]
pub struct TrainedPolicy {
    /// The model's description.
    pub meta: PolicyMeta,
    network: Network,
    device: Device,
}

/// Everything the network says about one observation, in robot units.
#[derive(Clone, Debug)]
pub struct Prediction {
    /// The control.
    pub control: Control,
    /// The gripper logit (closed when >= 0).
    pub gripper_logit: f32,
    /// Per head, its prediction in metres (base frame), as `(head, values)`.
    pub aux: Vec<(AuxHead, Vec<f64>)>,
    /// The feature points `(x, y)` in [-1, 1] of the feature map.
    pub feature_points: Vec<[f32; 2]>,
}

impl TrainedPolicy {
    /// Wraps a network with its description.
    pub fn new(meta: PolicyMeta, network: Network, device: Device) -> Self {
        Self {
            meta,
            network: network.valid(),
            device,
        }
    }

    /// Opens the model directory `dir` (`policy.json` and `weights.bpk`).
    pub fn open(dir: &Path, device: Device) -> Result<Self, LearnError> {
        let meta = PolicyMeta::read(dir)?;
        let network = Network::new(&meta.network, &meta.heads, 0, &device);
        let network = load_weights(network, &dir.join(WEIGHTS_FILE))?;
        Ok(Self::new(meta, network, device))
    }

    /// The model's directory files, written atomically.
    pub fn save(&self, dir: &Path) -> Result<PathBuf, LearnError> {
        std::fs::create_dir_all(dir).map_err(|e| LearnError::io(dir, e))?;
        save_weights(&self.network, &dir.join(WEIGHTS_FILE))?;
        let meta = serde_json::to_vec_pretty(&self.meta)
            .map_err(|e| LearnError::format(dir, format!("encoding the description: {e}")))?;
        write_atomically(&dir.join(META_FILE), &meta)?;
        Ok(dir.to_path_buf())
    }

    /// The network.
    pub fn network(&self) -> &Network {
        &self.network
    }

    /// The batch of one observation.
    pub fn inputs(&self, observation: &Observation) -> Inputs {
        let n = &self.meta.normalizer;
        let frame = InputFrame::from_observation(observation, self.meta.network.downsample);
        let (mut rgb, mut depth) = (Vec::new(), Vec::new());
        frame.push_normalised(n, &mut rgb, &mut depth);
        let (w, h) = (frame.width, frame.height);
        let mut points = n.points(observation.gripper_history());
        if self.meta.network.gripper_input {
            points.push(f32::from(u8::from(observation.gripper_closed())));
        }
        Inputs {
            rgb: Tensor::from_data(TensorData::new(rgb, [1, 3, h, w]), &self.device),
            depth: Tensor::from_data(TensorData::new(depth, [1, 1, h, w]), &self.device),
            points: Tensor::from_data(
                TensorData::new(points, [1, self.meta.network.points_input_len()]),
                &self.device,
            ),
        }
    }

    /// Runs the network on one observation.
    pub fn predict(&self, observation: &Observation) -> Result<Prediction, SimError> {
        let out = self.network.forward(self.inputs(observation));
        let floats = |t: Tensor<2>| -> Result<Vec<f32>, SimError> {
            t.into_data()
                .as_slice::<f32>()
                .map(<[f32]>::to_vec)
                .map_err(|e| SimError::Policy {
                    tick: observation.tick(),
                    msg: format!("reading the network's output: {e:?}"),
                })
        };
        let u = floats(out.control)?;
        let f = floats(out.features)?;
        let k = f.len() / 2;
        let feature_points = (0..k).map(|i| [f[i], f[k + i]]).collect();
        let mut aux = Vec::new();
        for ((head, t), mean) in self
            .meta
            .heads
            .iter()
            .zip(out.aux)
            .zip(&self.meta.normalizer.aux_mean)
        {
            let v = floats(t)?;
            aux.push((
                *head,
                v.iter()
                    .zip(mean)
                    .map(|(a, m)| f64::from(a * AUX_OUTPUT_M + m))
                    .collect(),
            ));
        }
        let g = u[6];
        Ok(Prediction {
            control: Control {
                omega: Vector3::new(f64::from(u[0]), f64::from(u[1]), f64::from(u[2])),
                v: Vector3::new(f64::from(u[3]), f64::from(u[4]), f64::from(u[5])),
                g: if g >= 0.0 { 1.0 } else { 0.0 },
            },
            gripper_logit: g,
            aux,
            feature_points,
        })
    }
}

impl vril_sim::policy::Policy for TrainedPolicy {
    fn act(&mut self, observation: &Observation) -> Result<Control, SimError> {
        Ok(self.predict(observation)?.control)
    }
}
