//! Behavioural cloning (section IV): the training set read from datasets, batches drawn
//! at random across its episodes, Adam on Eq. 7, validation on held-out episodes, and
//! checkpoints that survive a kill: run the same training again and it resumes where the
//! last checkpoint left it, reaching the weights an uninterrupted run reaches.

use std::path::{Path, PathBuf};

use burn::module::{Module, ModuleMapper, ModuleVisitor, Param};
use burn::optim::decay::WeightDecayConfig;
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::tensor::{Bytes, Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};
use vril_sim::observation::GRIPPER_HISTORY_LEN;
use vril_sim::tasks::TaskName;

use crate::LearnError;
use crate::dataset::Dataset;
use crate::episode::read_episode;
use crate::policy::{
    AUX_LOSS_M, AUX_OUTPUT_M, AuxHead, InputFrame, Inputs, LossWeights, MODEL_FORMAT_VERSION,
    Network, NetworkConfig, Normalizer, PolicyMeta, TrainedPolicy, load_weights, loss,
    save_weights, write_atomically,
};

/// Numbers per tick in the gripper-point history (three points, x, y, z each): `p_t`
/// is the first this many.
const POINTS_PER_TICK: usize = GRIPPER_HISTORY_LEN / vril_sim::robot::POINT_HISTORY;

/// Where [`TrainConfig::history_noise_m`] may lie (m); the command line checks its flags
/// against the same range.
pub const HISTORY_NOISE_RANGE_M: std::ops::Range<f64> = 0.0..1.0;
/// Where [`TrainConfig::ema_decay`] may lie.
pub const EMA_DECAY_RANGE: std::ops::Range<f64> = 0.0..1.0;

/// How a policy is trained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// The network.
    pub network: NetworkConfig,
    /// The loss weights of Eq. 7.
    pub loss: LossWeights,
    /// Optimiser steps in all.
    pub steps: u64,
    /// Samples per batch.
    pub batch: usize,
    /// Adam's learning rate.
    pub learning_rate: f64,
    /// L2 weight decay (the paper's 0 or 1e-4).
    pub weight_decay: f32,
    /// Adam's epsilon: PyTorch's 1e-8, which the paper used (burn's default is 1e-5).
    pub adam_epsilon: f32,
    /// Seeds the weights, the validation split and every batch.
    pub seed: u64,
    /// Share of the episodes held out for validation (at least one when there are two).
    pub validation_fraction: f64,
    /// Validate every this many steps (and at the end).
    pub validate_every: u64,
    /// Checkpoint every this many steps (and at the end).
    pub checkpoint_every: u64,
    /// The policy's weights are an exponential moving average of the trained weights
    /// with this decay per step (0: the trained weights themselves). The average starts
    /// short (`min(decay, (1 + t) / (10 + t))` at step `t`), so early snapshots are not
    /// dragged towards the initial weights.
    #[serde(default)]
    pub ema_decay: f64,
    /// Standard deviation (m) of the Gaussian noise added to every coordinate of the
    /// training batches' gripper-point history `p_{t-4:t}` (0: none). It keeps the
    /// control head from reading its next velocity off the last ones alone (the
    /// demonstrations slow to a stop at every waypoint, and a policy that copies its own
    /// slowing stops short); validation batches are never perturbed.
    #[serde(default)]
    pub history_noise_m: f64,
    /// The history noise spares the current points `p_t` (only `p_{t-4:t-1}` move).
    /// Noise on the inputs of a regression flattens its slope, so noise on `p_t` may
    /// shrink the learnt response to where the hand is. Measured on reaching over three
    /// seeds, it did not change the mean success (69 % either way), only its spread.
    #[serde(default)]
    pub history_noise_past_only: bool,
    /// The share of training samples (drawn per sample and step) whose past ticks
    /// `p_{t-4:t-1}` are replaced by the current points `p_t`, as if the hand had stood
    /// still, before the history noise (0: none). At an episode's first tick the history
    /// is the hand standing still, and there only the image says where to go; at every
    /// later tick the demonstrated motion is also in the history, which a network can
    /// copy instead of looking. Still histories at every tick make the image the only
    /// source of the motion for this share of the samples. Validation batches are never
    /// changed.
    #[serde(default)]
    pub history_dropout: f64,
    /// `L_l2` and `L_l1` weigh each dimension of `(omega, v)` by the inverse of its
    /// spread in the training samples (the standard deviation, at least
    /// [`CONTROL_SCALE_FLOOR`]), scaled so that predicting zero costs in `L_l1` what it
    /// costs unweighted (`L_l2` squares the weighted error): an error of one standard
    /// deviation costs the same on every dimension. Unweighted (the paper's, in m/s and rad/s), a dimension that moves
    /// little counts little: plane's sideways `v_x`, which decides which wheels the hand
    /// goes to, averages 1.2 cm/s against 6-7 for `v_y` and `v_z`. On plane it did not
    /// make the policy follow `v_x` better (results/experiments/plane-scaled-control-loss).
    /// The factors are set from the data when training starts
    /// ([`LossWeights::control_dims`]).
    #[serde(default)]
    pub scaled_control_loss: bool,
    /// How the learning rate changes over the run.
    #[serde(default)]
    pub schedule: Schedule,
    /// Each training sample's frame (colour and depth together) moves by a whole number
    /// of pixels of the network's input, drawn uniformly in `[-k, k]` on each axis, the
    /// border repeating into the uncovered strip (0: none; validation batches and the
    /// policy at run time never move). The random shift of DrQ (Kostrikov et al. 2020)
    /// and robomimic's crop randomiser: with a fixed camera, a network can fit the
    /// demonstrations by reading a few exact pixels, and this makes it read the parts'
    /// places relative to each other instead.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub image_shift_px: usize,
}

fn is_zero(k: &usize) -> bool {
    *k == 0
}

/// How the learning rate changes over a training run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Schedule {
    /// The learning rate throughout (the paper's).
    #[default]
    Constant,
    /// Half a cosine from the learning rate at the first step to zero at the last:
    /// the late snapshots, the ones the snapshot choice scores, settle instead of
    /// jumping with every batch.
    Cosine,
}

impl Schedule {
    /// The names [`Schedule::parse`] accepts.
    pub const NAMES: [&'static str; 2] = ["constant", "cosine"];

    /// The schedule called `name`.
    pub fn parse(name: &str) -> Result<Self, LearnError> {
        match name {
            "constant" => Ok(Self::Constant),
            "cosine" => Ok(Self::Cosine),
            other => Err(LearnError::Config(format!(
                "unknown learning-rate schedule {other:?} (one of: {})",
                Self::NAMES.join(", ")
            ))),
        }
    }

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Self::Constant => "constant",
            Self::Cosine => "cosine",
        }
    }

    /// The learning rate of step `step` (0-based) of `steps`, from `rate`.
    pub fn rate(self, rate: f64, step: u64, steps: u64) -> f64 {
        match self {
            Self::Constant => rate,
            Self::Cosine => {
                let t = step as f64 / steps.max(1) as f64;
                rate * 0.5 * (1.0 + (std::f64::consts::PI * t.min(1.0)).cos())
            }
        }
    }
}

impl TrainConfig {
    /// The paper's training settings for `network`.
    pub fn new(network: NetworkConfig) -> Self {
        Self {
            network,
            loss: LossWeights::default(),
            steps: 2000,
            batch: 64,
            learning_rate: 1e-3,
            weight_decay: 0.0,
            adam_epsilon: 1e-8,
            seed: 0,
            validation_fraction: 0.1,
            validate_every: 250,
            checkpoint_every: 250,
            ema_decay: 0.0,
            history_noise_m: 0.0,
            history_noise_past_only: false,
            history_dropout: 0.0,
            image_shift_px: 0,
            scaled_control_loss: false,
            schedule: Schedule::Constant,
        }
    }

    fn validate(&self) -> Result<(), LearnError> {
        self.network.validate()?;
        let bad = |m: &str| Err(LearnError::Config(format!("training config: {m}")));
        if self.batch == 0 {
            return bad("batch must be at least 1");
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return bad("the learning rate must be positive");
        }
        if !(0.0..1.0).contains(&self.validation_fraction) {
            return bad("the validation fraction must be in [0, 1)");
        }
        if !HISTORY_NOISE_RANGE_M.contains(&self.history_noise_m) {
            return bad("the history noise must be in [0, 1) m");
        }
        if !(0.0..=1.0).contains(&self.history_dropout) {
            return bad("the history dropout must be a share in [0, 1]");
        }
        if !EMA_DECAY_RANGE.contains(&self.ema_decay) {
            return bad("the weight average's decay must be in [0, 1)");
        }
        if self.image_shift_px > self.network.max_image_shift_px() {
            let (w, h) = self.network.input_size();
            return bad(&format!(
                "the image shift may be at most a quarter of the {w}x{h} input frame's \
                 shorter side ({} pixels), got {}",
                self.network.max_image_shift_px(),
                self.image_shift_px
            ));
        }
        if self.validate_every == 0 || self.checkpoint_every == 0 {
            return bad("validate and checkpoint intervals must be at least 1 step");
        }
        Ok(())
    }
}

/// The least spread (m/s or rad/s) [`TrainConfig::scaled_control_loss`] divides by: a
/// dimension the demonstrations hardly use is not blown up.
pub const CONTROL_SCALE_FLOOR: f64 = 0.01;

/// One training example: the network's view of `o_t`, `u_t` and the labels.
#[derive(Clone, Debug)]
struct Example {
    frame: InputFrame,
    /// `p_{t-4:t}` (m).
    points: [f32; GRIPPER_HISTORY_LEN],
    /// The gripper was closed when `o_t` was taken.
    closed: bool,
    /// `(omega, v, g)`.
    control: [f32; 7],
    /// Per head, its label (m), when the sample has one.
    labels: Vec<Option<Vec<f32>>>,
}

/// Where an episode's examples are.
#[derive(Clone, Debug, Serialize)]
pub struct EpisodeSource {
    /// The file.
    pub file: String,
    /// Its samples.
    pub samples: usize,
    /// Held out for validation.
    pub validation: bool,
}

/// The examples of one task, split by episode.
pub struct TrainingData {
    /// The task.
    pub task: TaskName,
    /// The heads its network has.
    pub heads: Vec<AuxHead>,
    /// The episodes read.
    pub sources: Vec<EpisodeSource>,
    /// Fixed from the training episodes.
    pub normalizer: Normalizer,
    examples: Vec<Example>,
    train: Vec<usize>,
    validation: Vec<usize>,
    downsample: usize,
    gripper_input: bool,
}

fn mean_std(values: impl Iterator<Item = f32>) -> (f32, f32) {
    let (mut n, mut s, mut s2) = (0f64, 0f64, 0f64);
    for v in values {
        n += 1.0;
        s += f64::from(v);
        s2 += f64::from(v) * f64::from(v);
    }
    if n == 0.0 {
        return (0.0, 1.0);
    }
    let m = s / n;
    let var = (s2 / n - m * m).max(0.0);
    (m as f32, (var.sqrt() as f32).max(1e-3))
}

impl TrainingData {
    /// Reads every successful episode of the datasets in `dirs` (one task), for
    /// `network`; `validation_fraction` of the episodes, drawn with `seed`, are held out.
    pub fn load(
        dirs: &[PathBuf],
        network: &NetworkConfig,
        validation_fraction: f64,
        seed: u64,
    ) -> Result<Self, LearnError> {
        if dirs.is_empty() {
            return Err(LearnError::Config("no dataset given".into()));
        }
        let mut task: Option<TaskName> = None;
        let mut files = Vec::new();
        for dir in dirs {
            let manifest = crate::dataset::Manifest::read(dir)?;
            let t: TaskName = manifest.task.parse().map_err(|e: vril_sim::SimError| {
                LearnError::format(&dir.join(crate::dataset::MANIFEST), e.to_string())
            })?;
            if let Some(prev) = task
                && prev != t
            {
                return Err(LearnError::Config(format!(
                    "{} is a {} dataset, the others are {}: one policy learns one task",
                    dir.display(),
                    t.as_str(),
                    prev.as_str()
                )));
            }
            task = Some(t);
            let (dataset, _) = Dataset::open(dir, &manifest.task)?;
            for e in &dataset.manifest().episodes {
                if e.success {
                    files.push(dir.join(&e.file));
                }
            }
        }
        let task = task.ok_or_else(|| LearnError::Config("no dataset given".into()))?;
        if files.is_empty() {
            return Err(LearnError::Config(format!(
                "the datasets hold no successful {} episode to learn from",
                task.as_str()
            )));
        }
        files.sort();
        let heads = AuxHead::for_task(task);
        let mut examples = Vec::new();
        let mut ranges = Vec::new();
        let mut sources = Vec::new();
        for path in &files {
            let ep = read_episode(path)?;
            let start = examples.len();
            for s in &ep.samples {
                let mut points = [0f32; GRIPPER_HISTORY_LEN];
                for (p, &h) in points.iter_mut().zip(s.observation.gripper_history()) {
                    *p = h as f32;
                }
                let c = s.control.to_array();
                let labels = heads
                    .iter()
                    .map(|h| match h {
                        AuxHead::GripperPoints => {
                            Some(s.gripper_points.iter().map(|&v| v as f32).collect())
                        }
                        AuxHead::FinalGripperPoints => {
                            Some(ep.final_gripper_points.iter().map(|&v| v as f32).collect())
                        }
                        AuxHead::LeftGripperPoints => (s.left_gripper_points.len() == 9)
                            .then(|| s.left_gripper_points.iter().map(|&v| v as f32).collect()),
                        AuxHead::ObjectPosition => s
                            .object_position
                            .map(|p| vec![p.x as f32, p.y as f32, p.z as f32]),
                    })
                    .collect();
                examples.push(Example {
                    frame: InputFrame::from_observation(&s.observation, network.downsample),
                    points,
                    closed: s.observation.gripper_closed(),
                    control: c.map(|x| x as f32),
                    labels,
                });
            }
            ranges.push(start..examples.len());
            sources.push(EpisodeSource {
                file: path.display().to_string(),
                samples: examples.len() - start,
                validation: false,
            });
        }
        // Validation episodes: a seeded draw.
        let n = files.len();
        let mut order: Vec<usize> = (0..n).collect();
        let mut rng = Pcg64Mcg::seed_from_u64(seed ^ 0x5A11_D0E5);
        for i in (1..n).rev() {
            order.swap(i, rng.random_range(0..=i));
        }
        let held = if n >= 2 && validation_fraction > 0.0 {
            ((n as f64 * validation_fraction).round() as usize).clamp(1, n - 1)
        } else {
            0
        };
        let (mut train, mut validation) = (Vec::new(), Vec::new());
        for (k, &e) in order.iter().enumerate() {
            let is_val = k < held;
            sources[e].validation = is_val;
            let target = if is_val { &mut validation } else { &mut train };
            target.extend(ranges[e].clone());
        }
        train.sort_unstable();
        validation.sort_unstable();
        let normalizer = Self::fit(&examples, &train, &heads);
        Ok(Self {
            task,
            heads,
            sources,
            normalizer,
            examples,
            train,
            validation,
            downsample: network.downsample,
            gripper_input: network.gripper_input,
        })
    }

    fn fit(examples: &[Example], train: &[usize], heads: &[AuxHead]) -> Normalizer {
        let mut point_mean = [0f32; 3];
        let mut point_std = [1f32; 3];
        for axis in 0..3 {
            let (m, s) = mean_std(
                train
                    .iter()
                    .flat_map(|&i| examples[i].points.iter().skip(axis).step_by(3).copied()),
            );
            point_mean[axis] = m;
            point_std[axis] = s;
        }
        let (depth_mean, depth_std) = mean_std(
            train
                .iter()
                .flat_map(|&i| examples[i].frame.depth.iter().copied().filter(|&d| d > 0.0)),
        );
        let aux_mean = heads
            .iter()
            .enumerate()
            .map(|(h, head)| {
                (0..head.len())
                    .map(|k| {
                        mean_std(
                            train
                                .iter()
                                .filter_map(|&i| examples[i].labels[h].as_ref().map(|l| l[k])),
                        )
                        .0
                    })
                    .collect()
            })
            .collect();
        Normalizer {
            point_mean,
            point_std,
            depth_mean,
            depth_std,
            aux_mean,
        }
    }

    /// [`TrainConfig::scaled_control_loss`]'s factors for the training examples: per
    /// dimension of `(omega, v)` `c / max(sd, floor)`, with `c` such that the weighted
    /// mean absolute value summed over the dimensions equals the unweighted one (all 1
    /// when every demonstrated control is zero).
    pub fn control_scale(&self) -> [f32; 6] {
        let mut inverse = [1f64; 6];
        let mut mean_abs = [0f64; 6];
        let n = self.train.len().max(1) as f64;
        for d in 0..6 {
            let (_, sd) = mean_std(self.train.iter().map(|&i| self.examples[i].control[d]));
            inverse[d] = 1.0 / f64::from(sd).max(CONTROL_SCALE_FLOOR);
            mean_abs[d] = self
                .train
                .iter()
                .map(|&i| f64::from(self.examples[i].control[d].abs()))
                .sum::<f64>()
                / n;
        }
        let plain: f64 = mean_abs.iter().sum();
        let weighted: f64 = mean_abs.iter().zip(&inverse).map(|(m, w)| m * w).sum();
        if plain <= 0.0 || weighted <= 0.0 {
            return [1.0; 6];
        }
        inverse.map(|w| (w * plain / weighted) as f32)
    }

    /// Indices of the validation examples.
    pub fn validation_indices(&self) -> &[usize] {
        &self.validation
    }

    /// Indices of the training examples.
    pub fn train_indices(&self) -> &[usize] {
        &self.train
    }

    /// Training examples.
    pub fn train_len(&self) -> usize {
        self.train.len()
    }

    /// Validation examples.
    pub fn validation_len(&self) -> usize {
        self.validation.len()
    }

    /// The network's inputs, the demonstrated controls and `(label_mm, mask)` per head for
    /// the examples `indices`.
    pub fn batch(&self, indices: &[usize], device: &Device) -> Batch {
        self.batch_perturbed(indices, device, None)
    }

    /// [`Self::batch`] with the gripper-point histories perturbed as `perturb` says.
    pub fn batch_perturbed(
        &self,
        indices: &[usize],
        device: &Device,
        mut perturb: Option<Perturbation<'_>>,
    ) -> Batch {
        let n = indices.len();
        let first = &self.examples[indices[0]].frame;
        let (w, h) = (first.width, first.height);
        let (mut rgb, mut depth) = (
            Vec::with_capacity(n * 3 * w * h),
            Vec::with_capacity(n * w * h),
        );
        let mut points = Vec::with_capacity(n * GRIPPER_HISTORY_LEN);
        let mut control = Vec::with_capacity(n * 7);
        let mut labels: Vec<(Vec<f32>, Vec<f32>)> =
            vec![(Vec::new(), Vec::new()); self.heads.len()];
        for &i in indices {
            let e = &self.examples[i];
            let shift = perturb.as_mut().map_or((0, 0), Perturbation::image_shift);
            e.frame
                .push_normalised_shifted(&self.normalizer, shift, &mut rgb, &mut depth);
            let mut history = e.points.map(f64::from);
            if let Some(p) = perturb.as_mut() {
                p.apply(&mut history);
            }
            points.extend(self.normalizer.points(&history));
            if self.gripper_input {
                points.push(f32::from(u8::from(e.closed)));
            }
            let mut c = e.control;
            c[6] = if c[6] >= 0.5 { 1.0 } else { 0.0 };
            control.extend(c);
            for (h, head) in self.heads.iter().enumerate() {
                let mean = &self.normalizer.aux_mean[h];
                match &e.labels[h] {
                    Some(l) => {
                        labels[h]
                            .0
                            .extend(l.iter().zip(mean).map(|(v, m)| (v - m) / AUX_LOSS_M));
                        labels[h].1.push(1.0);
                    }
                    None => {
                        labels[h].0.extend(std::iter::repeat_n(0.0, head.len()));
                        labels[h].1.push(0.0);
                    }
                }
            }
        }
        let t2 = |v: Vec<f32>, k: usize| Tensor::<2>::from_data(TensorData::new(v, [n, k]), device);
        Batch {
            inputs: Inputs {
                rgb: Tensor::from_data(TensorData::new(rgb, [n, 3, h, w]), device),
                depth: Tensor::from_data(TensorData::new(depth, [n, 1, h, w]), device),
                points: t2(
                    points,
                    GRIPPER_HISTORY_LEN + usize::from(self.gripper_input),
                ),
            },
            control: t2(control, 7),
            labels: labels
                .into_iter()
                .zip(&self.heads)
                .map(|((l, m), head)| (t2(l, head.len()), t2(m, 1)))
                .collect(),
        }
    }

    /// A fingerprint of what is trained on: the files, their sample counts and split, and
    /// the input downsampling.
    fn fingerprint(&self) -> String {
        let mut h = crc32fast::Hasher::new();
        for s in &self.sources {
            h.update(s.file.as_bytes());
            h.update(&(s.samples as u64).to_le_bytes());
            h.update(&[u8::from(s.validation)]);
        }
        format!("{:08x}-{}", h.finalize(), self.downsample)
    }
}

/// How a training batch's gripper-point histories are perturbed, drawn from `rng`.
pub struct Perturbation<'a> {
    /// The draws.
    pub rng: &'a mut Pcg64Mcg,
    /// Gaussian noise (m, standard deviation) on every coordinate
    /// ([`TrainConfig::history_noise_m`]).
    pub noise_m: f64,
    /// The noise spares `p_t` ([`TrainConfig::history_noise_past_only`]).
    pub noise_past_only: bool,
    /// The share of samples whose past ticks become `p_t` ([`TrainConfig::history_dropout`]).
    pub dropout: f64,
    /// The frames move by up to this many pixels on each axis ([`TrainConfig::image_shift_px`]).
    pub image_shift_px: usize,
}

impl Perturbation<'_> {
    /// One sample's frame shift `(dx, dy)`, each uniform in `[-k, k]`: no draw when
    /// the shift is off, so a run without it draws the history noise it drew before.
    fn image_shift(&mut self) -> (isize, isize) {
        if self.image_shift_px == 0 {
            return (0, 0);
        }
        let k = self.image_shift_px as i64;
        let dx = self.rng.random_range(-k..=k);
        let dy = self.rng.random_range(-k..=k);
        (dx as isize, dy as isize)
    }

    /// Perturbs one history `p_{t-4:t}` (newest first): no draw is made for a part that
    /// is off, so a run without dropout draws the noise it drew before the dropout existed.
    fn apply(&mut self, history: &mut [f64; GRIPPER_HISTORY_LEN]) {
        if self.dropout > 0.0 && self.rng.random::<f64>() < self.dropout {
            let (now, past) = history.split_at_mut(POINTS_PER_TICK);
            for tick in past.chunks_exact_mut(POINTS_PER_TICK) {
                tick.copy_from_slice(now);
            }
        }
        if self.noise_m > 0.0 {
            let skip = if self.noise_past_only {
                POINTS_PER_TICK
            } else {
                0
            };
            for p in history.iter_mut().skip(skip) {
                *p += self.noise_m * standard_normal(self.rng);
            }
        }
    }
}

/// A batch on the device.
pub struct Batch {
    /// The network's inputs.
    pub inputs: Inputs,
    /// `[n, 7]` demonstrated controls (gripper as 0/1).
    pub control: Tensor<2>,
    /// Per head `(label_mm [n, len], mask [n, 1])`.
    pub labels: Vec<(Tensor<2>, Tensor<2>)>,
}

/// Eq. 7's terms as numbers.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LossReport {
    /// The weighted total.
    pub total: f64,
    /// `L_l2`.
    pub l2: f64,
    /// `L_l1`.
    pub l1: f64,
    /// `L_c`.
    pub direction: f64,
    /// `L_g`.
    pub gripper: f64,
    /// `L_aux` per head `(name, mm^2)`.
    pub aux: Vec<(String, f64)>,
}

fn scalar(t: Tensor<1>) -> f64 {
    f64::from(t.into_scalar::<f32>())
}

/// Eq. 7 on a batch through `network`, with the terms.
pub fn batch_loss(
    network: &Network,
    heads: &[AuxHead],
    weights: &LossWeights,
    batch: Batch,
) -> (Tensor<1>, LossReport) {
    let out = network.forward(batch.inputs);
    let scale = AUX_OUTPUT_M / AUX_LOSS_M;
    let aux = out
        .aux
        .into_iter()
        .zip(batch.labels)
        .map(|(p, (l, m))| (p.mul_scalar(scale), l, m))
        .collect();
    let terms = loss::total(weights, out.control, batch.control, aux);
    let report = LossReport {
        total: scalar(terms.total.clone()),
        l2: scalar(terms.l2),
        l1: scalar(terms.l1),
        direction: scalar(terms.direction),
        gripper: scalar(terms.gripper),
        aux: heads
            .iter()
            .zip(terms.aux)
            .map(|(h, t)| (h.as_str().to_owned(), scalar(t)))
            .collect(),
    };
    (terms.total, report)
}

/// What the training loop tells its observer.
#[derive(Clone, Debug)]
pub enum TrainEvent {
    /// An optimiser step was taken.
    Step {
        /// Steps done.
        step: u64,
        /// The batch's loss terms.
        loss: LossReport,
    },
    /// The validation set was evaluated.
    Validation {
        /// Steps done.
        step: u64,
        /// The mean loss terms over the validation set.
        loss: LossReport,
    },
    /// A checkpoint was written.
    Checkpoint {
        /// Steps done.
        step: u64,
    },
}

/// The checkpoint's commit record: written last, atomically.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct CheckpointState {
    step: u64,
    dir: String,
    /// CRC of the configuration's JSON (steps left out) and the data's fingerprint: all
    /// that checkpoints written before `config` was kept here carry.
    fingerprint: String,
    validation_loss: Option<f64>,
    /// The configuration trained (steps left out), as JSON. A resume reads it as a
    /// `TrainConfig` and compares that field by field, so a vril that adds a field whose
    /// default changes nothing still resumes the checkpoints of the vril before it; a
    /// field this vril does not know (a newer vril's) makes it another run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    config: Option<serde_json::Value>,
    /// The data's fingerprint ([`TrainingData::fingerprint`]), with `config`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    data: Option<String>,
}

/// The fields `TrainConfig` gained since 8d851a9, when checkpoints carried only a CRC of
/// its JSON: newest first, each with the field after it as serde_json writes them when
/// it is off (its comma and the next field's), and what is left when it is taken out. A
/// checkpoint of a vril that did not have them hashed the text without them.
const FIELDS_ADDED_SINCE_CRC: [(&str, &str); 2] = [
    (",\"scaled_control_loss\":false,", ","),
    (",\"history_dropout\":0.0,", ","),
];

/// The configuration texts a checkpoint that carries only a CRC may have hashed: the
/// text as this vril writes it, then without each newer field in turn, as long as those
/// fields are off (a field that is on was not there to be left out).
fn legacy_config_texts(config_json: &str) -> Vec<String> {
    let mut texts = vec![config_json.to_string()];
    let mut text = config_json.to_string();
    for (field, rest) in FIELDS_ADDED_SINCE_CRC {
        if !text.contains(field) {
            break;
        }
        text = text.replacen(field, rest, 1);
        texts.push(text.clone());
    }
    texts
}

/// Whether every key of `stored`, at every depth of its objects, is also in `full`.
fn keys_within(stored: &serde_json::Value, full: &serde_json::Value) -> bool {
    match (stored, full) {
        (serde_json::Value::Object(s), serde_json::Value::Object(f)) => s
            .iter()
            .all(|(k, v)| f.get(k).is_some_and(|w| keys_within(v, w))),
        _ => true,
    }
}

/// Whether a checkpoint was written by a run of `config` (steps left out; `config_json`
/// its JSON) on the data of fingerprint `data`.
fn same_run(state: &CheckpointState, config: &TrainConfig, config_json: &str, data: &str) -> bool {
    match (&state.config, &state.data) {
        (Some(stored), Some(d)) => {
            d == data
                && serde_json::from_value::<TrainConfig>(stored.clone()).is_ok_and(|read| {
                    read == *config
                        && serde_json::to_value(&read).is_ok_and(|full| keys_within(stored, &full))
                })
        }
        _ => legacy_config_texts(config_json).iter().any(|text| {
            state.fingerprint == format!("{:08x}-{data}", crc32fast::hash(text.as_bytes()))
        }),
    }
}

const CHECKPOINT_STATE: &str = "checkpoint.json";
const OPTIMIZER_FILE: &str = "optimizer.bin";
const AVERAGE_FILE: &str = "average.bpk";

/// Collects a network's float parameters, flattened, in visiting order.
struct Collect(Vec<Tensor<1>>);

impl ModuleVisitor for Collect {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let t = param.val();
        let n = t.shape().num_elements();
        self.0.push(t.reshape([n]));
    }
}

/// Moves each parameter of the average towards the trained one (same visiting order:
/// the same `Network` type).
struct Blend {
    trained: std::vec::IntoIter<Tensor<1>>,
    decay: f64,
}

impl ModuleMapper for Blend {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        // The same `Network` type visits its parameters in the same order, so there is
        // always one; without one the average keeps its value.
        let Some(trained) = self.trained.next() else {
            return param;
        };
        let decay = self.decay;
        param.map(|avg| {
            let shape = avg.shape();
            avg.mul_scalar(decay)
                .add(trained.reshape(shape).mul_scalar(1.0 - decay))
        })
    }
}

/// A training run writing into a model directory.
pub struct Trainer {
    config: TrainConfig,
    data: TrainingData,
    out: PathBuf,
    device: Device,
    network: Network,
    /// The weight average (`config.ema_decay > 0`), on the inference device.
    average: Option<Network>,
    optimizer: ModuleOptimizer,
    step: u64,
    validation_loss: Option<f64>,
    fingerprint: String,
    /// The configuration as the checkpoints record it (steps left out).
    config_trained: serde_json::Value,
    /// The data's fingerprint, as the checkpoints record it.
    data_fingerprint: String,
}

fn optimizer(config: &TrainConfig) -> ModuleOptimizer {
    let decay = (config.weight_decay > 0.0).then(|| WeightDecayConfig::new(config.weight_decay));
    AdamConfig::new()
        .with_epsilon(config.adam_epsilon)
        .with_weight_decay(decay)
        .init()
}

/// A standard normal draw (Box-Muller; one of the pair).
fn standard_normal(rng: &mut Pcg64Mcg) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// The generator of step `step`'s perturbations: its own stream from `(seed, step)`,
/// apart from the batch's.
fn noise_rng(seed: u64, step: u64) -> Pcg64Mcg {
    Pcg64Mcg::seed_from_u64(
        seed.wrapping_mul(0xA076_1D64_78BD_642F) ^ step.wrapping_mul(0xE703_7ED1_A0B4_28DB) ^ 1,
    )
}

/// The batch of step `step`: its own generator from `(seed, step)`, so a resumed run
/// draws exactly the batches an uninterrupted one does.
fn batch_indices(seed: u64, step: u64, train: &[usize], n: usize) -> Vec<usize> {
    let mut rng = Pcg64Mcg::seed_from_u64(
        seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ step.wrapping_mul(0xD1B5_4A32_D192_ED03),
    );
    (0..n)
        .map(|_| train[rng.random_range(0..train.len())])
        .collect()
}

impl Trainer {
    /// A run of `config` on `data` into `out`; resumes from `out`'s checkpoint when it is
    /// one of the same configuration and data. Returns the trainer and the step resumed
    /// from (0 for a fresh start).
    pub fn new(
        mut config: TrainConfig,
        data: TrainingData,
        out: &Path,
        device: Device,
    ) -> Result<(Self, u64), LearnError> {
        config.validate()?;
        if config.scaled_control_loss {
            config.loss.control_dims = Some(data.control_scale());
        }
        if data.train.is_empty() {
            return Err(LearnError::Config("no training examples".into()));
        }
        std::fs::create_dir_all(out).map_err(|e| LearnError::io(out, e))?;
        let mut for_print = config.clone();
        for_print.steps = 0;
        let config_json = serde_json::to_string(&for_print)
            .map_err(|e| LearnError::Config(format!("encoding the config: {e}")))?;
        let data_fingerprint = data.fingerprint();
        let fingerprint = format!(
            "{:08x}-{data_fingerprint}",
            crc32fast::hash(config_json.as_bytes()),
        );
        let train_device = device.clone().autodiff();
        let mut network = Network::new(&config.network, &data.heads, config.seed, &train_device);
        let mut optim = optimizer(&config);
        let mut average = (config.ema_decay > 0.0).then(|| network.valid());
        let mut step = 0;
        let mut validation_loss = None;
        let state_path = out.join(CHECKPOINT_STATE);
        if state_path.exists() {
            let text =
                std::fs::read_to_string(&state_path).map_err(|e| LearnError::io(&state_path, e))?;
            let state: CheckpointState = serde_json::from_str(&text).map_err(|e| {
                LearnError::format(&state_path, format!("not a vril checkpoint: {e}"))
            })?;
            if !same_run(&state, &for_print, &config_json, &data_fingerprint) {
                return Err(LearnError::Config(format!(
                    "{} holds a checkpoint of another training run (different configuration or data); choose another --out or remove it",
                    out.display()
                )));
            }
            let dir = out.join(&state.dir);
            network = load_weights(network, &dir.join(crate::policy::WEIGHTS_FILE))?;
            let opt_path = dir.join(OPTIMIZER_FILE);
            let bytes = std::fs::read(&opt_path).map_err(|e| LearnError::io(&opt_path, e))?;
            optim = optim
                .from_bytes(Bytes::from_bytes_vec(bytes))
                .map_err(|e| LearnError::format(&opt_path, format!("optimizer state: {e}")))?;
            if let Some(avg) = average.take() {
                average = Some(load_weights(avg, &dir.join(AVERAGE_FILE))?);
            }
            step = state.step;
            validation_loss = state.validation_loss;
        }
        Ok((
            Self {
                config,
                data,
                out: out.to_path_buf(),
                device,
                network,
                average,
                optimizer: optim,
                step,
                validation_loss,
                fingerprint,
                data_fingerprint,
                config_trained: serde_json::from_str(&config_json)
                    .map_err(|e| LearnError::Config(format!("encoding the config: {e}")))?,
            },
            step,
        ))
    }

    /// Steps done.
    pub fn step_count(&self) -> u64 {
        self.step
    }

    /// The configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The data.
    pub fn data(&self) -> &TrainingData {
        &self.data
    }

    /// One optimiser step on a random batch.
    pub fn step(&mut self) -> LossReport {
        let train_device = self.device.clone().autodiff();
        let idx = batch_indices(
            self.config.seed,
            self.step,
            &self.data.train,
            self.config.batch,
        );
        let mut rng = noise_rng(self.config.seed, self.step);
        let perturb = (self.config.history_noise_m > 0.0
            || self.config.history_dropout > 0.0
            || self.config.image_shift_px > 0)
            .then_some(Perturbation {
                rng: &mut rng,
                noise_m: self.config.history_noise_m,
                noise_past_only: self.config.history_noise_past_only,
                dropout: self.config.history_dropout,
                image_shift_px: self.config.image_shift_px,
            });
        let batch = self.data.batch_perturbed(&idx, &train_device, perturb);
        let (loss, report) = batch_loss(&self.network, &self.data.heads, &self.config.loss, batch);
        let grads = GradientsParams::from_grads(loss.backward(), &self.network);
        self.network = self.optimizer.step(
            self.config
                .schedule
                .rate(self.config.learning_rate, self.step, self.config.steps),
            self.network.clone(),
            grads,
        );
        if let Some(avg) = self.average.take() {
            let mut trained = Collect(Vec::new());
            self.network.valid().visit(&mut trained);
            let t = self.step as f64;
            let decay = self.config.ema_decay.min((1.0 + t) / (10.0 + t));
            self.average = Some(avg.map(&mut Blend {
                trained: trained.0.into_iter(),
                decay,
            }));
        }
        self.step += 1;
        report
    }

    /// The policy's network as it stands: the weight average when there is one, else
    /// the trained weights (inference device).
    fn policy_network(&self) -> Network {
        match &self.average {
            Some(avg) => avg.clone(),
            None => self.network.valid(),
        }
    }

    /// The mean loss over the validation episodes (None without any).
    pub fn validate(&mut self) -> Option<LossReport> {
        let report = evaluate_loss(
            &self.policy_network(),
            &self.data,
            &self.data.validation,
            &self.config.loss,
            &self.device,
        )?;
        self.validation_loss = Some(report.total);
        Some(report)
    }

    /// Writes a checkpoint: weights and optimiser state into a fresh directory, then the
    /// commit record pointing at it, then the previous directory is removed.
    pub fn checkpoint(&self) -> Result<(), LearnError> {
        let name = format!("checkpoint-{:08}", self.step);
        let dir = self.out.join(&name);
        std::fs::create_dir_all(&dir).map_err(|e| LearnError::io(&dir, e))?;
        save_weights(
            &self.network.valid(),
            &dir.join(crate::policy::WEIGHTS_FILE),
        )?;
        let opt_path = dir.join(OPTIMIZER_FILE);
        let bytes = self
            .optimizer
            .into_bytes()
            .map_err(|e| LearnError::format(&opt_path, format!("encoding: {e}")))?;
        write_atomically(&opt_path, &bytes)?;
        if let Some(avg) = &self.average {
            save_weights(avg, &dir.join(AVERAGE_FILE))?;
        }
        let state = CheckpointState {
            step: self.step,
            dir: name.clone(),
            fingerprint: self.fingerprint.clone(),
            validation_loss: self.validation_loss,
            config: Some(self.config_trained.clone()),
            data: Some(self.data_fingerprint.clone()),
        };
        let state_path = self.out.join(CHECKPOINT_STATE);
        let json = serde_json::to_vec_pretty(&state)
            .map_err(|e| LearnError::format(&state_path, e.to_string()))?;
        write_atomically(&state_path, &json)?;
        // Older checkpoint directories are no longer referenced.
        if let Ok(entries) = std::fs::read_dir(&self.out) {
            for e in entries.flatten() {
                let n = e.file_name().to_string_lossy().into_owned();
                if n.starts_with("checkpoint-") && n != name {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        Ok(())
    }

    /// Trains to `config.steps`, validating and checkpointing on schedule, and telling
    /// `observer` about every step. `stop` is polled between steps: when it returns
    /// true the run checkpoints and returns early.
    pub fn run(
        &mut self,
        observer: &mut dyn FnMut(&TrainEvent),
        stop: &dyn Fn() -> bool,
    ) -> Result<(), LearnError> {
        while self.step < self.config.steps {
            let loss = self.step();
            observer(&TrainEvent::Step {
                step: self.step,
                loss,
            });
            let last = self.step == self.config.steps;
            if (self.step.is_multiple_of(self.config.validate_every) || last)
                && let Some(loss) = self.validate()
            {
                observer(&TrainEvent::Validation {
                    step: self.step,
                    loss,
                });
            }
            let stopping = stop();
            if self.step.is_multiple_of(self.config.checkpoint_every) || last || stopping {
                self.checkpoint()?;
                observer(&TrainEvent::Checkpoint { step: self.step });
            }
            if stopping {
                break;
            }
        }
        Ok(())
    }

    /// The trained policy, written into the model directory (`policy.json`,
    /// `weights.bpk`).
    pub fn finish(&self, datasets: &[PathBuf]) -> Result<TrainedPolicy, LearnError> {
        self.save_policy(datasets, &self.out.clone())
    }

    /// The policy as it stands at this step, written as a model directory into `dir`
    /// (a snapshot: training goes on).
    pub fn save_policy(
        &self,
        datasets: &[PathBuf],
        dir: &Path,
    ) -> Result<TrainedPolicy, LearnError> {
        let meta = PolicyMeta {
            format_version: MODEL_FORMAT_VERSION,
            task: self.data.task.as_str().to_owned(),
            network: self.config.network.clone(),
            heads: self.data.heads.clone(),
            normalizer: self.data.normalizer.clone(),
            training: serde_json::json!({
                "config": self.config,
                "datasets": datasets.iter().map(|d| d.display().to_string()).collect::<Vec<_>>(),
                "episodes": self.data.sources,
                "train_samples": self.data.train_len(),
                "validation_samples": self.data.validation_len(),
                "device": format!("{:?}", self.device),
            }),
            steps: self.step,
            validation_loss: self.validation_loss,
            vril_version: env!("CARGO_PKG_VERSION").to_owned(),
        };
        let policy = TrainedPolicy::new(meta, self.policy_network(), self.device.clone());
        policy.save(dir)?;
        Ok(policy)
    }
}

/// The mean of Eq. 7's terms over `indices` of `data`, in batches of 64 (None when
/// `indices` is empty).
pub fn evaluate_loss(
    network: &Network,
    data: &TrainingData,
    indices: &[usize],
    weights: &LossWeights,
    device: &Device,
) -> Option<LossReport> {
    if indices.is_empty() {
        return None;
    }
    let mut sum = LossReport::default();
    for chunk in indices.chunks(64) {
        let w = chunk.len() as f64 / indices.len() as f64;
        let (_, r) = batch_loss(network, &data.heads, weights, data.batch(chunk, device));
        sum.total += w * r.total;
        sum.l2 += w * r.l2;
        sum.l1 += w * r.l1;
        sum.direction += w * r.direction;
        sum.gripper += w * r.gripper;
        if sum.aux.is_empty() {
            sum.aux = r.aux.iter().map(|(n, _)| (n.clone(), 0.0)).collect();
        }
        for (s, (_, v)) in sum.aux.iter_mut().zip(&r.aux) {
            s.1 += w * v;
        }
    }
    Some(sum)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test
    use super::*;

    fn state_of(
        config: Option<serde_json::Value>,
        config_text: &str,
        data: &str,
    ) -> CheckpointState {
        CheckpointState {
            step: 10,
            dir: "checkpoint-10".into(),
            fingerprint: format!("{:08x}-{data}", crc32fast::hash(config_text.as_bytes())),
            validation_loss: None,
            data: config.as_ref().map(|_| data.to_string()),
            config,
        }
    }

    #[test]
    fn a_checkpoint_resumes_across_vrils_that_add_fields_which_are_off_and_not_otherwise() {
        let config = TrainConfig::new(NetworkConfig::small());
        let text = serde_json::to_string(&config).unwrap();
        let data = "0badcafe-2";
        // Checkpoints that carry only a CRC. The texts of the vrils before a78557d (no
        // scaled control loss) and before 8d851a9 (no history dropout either), written
        // out here rather than from FIELDS_ADDED_SINCE_CRC, and of this one: one run.
        let before_scaled = text.replacen(
            ",\"scaled_control_loss\":false,\"schedule\"",
            ",\"schedule\"",
            1,
        );
        let before_both =
            before_scaled.replacen(",\"history_dropout\":0.0,\"schedule\"", ",\"schedule\"", 1);
        assert!(
            before_both.len() < before_scaled.len() && before_scaled.len() < text.len(),
            "{text}"
        );
        for old in [&before_both, &before_scaled, &text] {
            assert!(
                same_run(&state_of(None, old, data), &config, &text, data),
                "{old}"
            );
            assert!(!same_run(
                &state_of(None, old, data),
                &config,
                &text,
                "0badcafe-1"
            ));
        }
        // A run with history dropout on was never one of a vril without it, and a value
        // that starts like the off one (0.05) is not taken for it.
        for share in [0.5, 0.05] {
            let mut dropout = config.clone();
            dropout.history_dropout = share;
            let dropout_text = serde_json::to_string(&dropout).unwrap();
            assert!(!same_run(
                &state_of(None, &before_both, data),
                &dropout,
                &dropout_text,
                data
            ));
            assert_eq!(
                legacy_config_texts(&dropout_text).len(),
                2,
                "{dropout_text}"
            );
        }
        // Checkpoints that carry the configuration: a field the writing vril did not have
        // reads as its default; a field this one does not know, or a value it cannot
        // read, is another run; so is a different value or other data.
        let stored = |edit: &dyn Fn(&mut serde_json::Map<String, serde_json::Value>)| {
            let mut v = serde_json::to_value(&config).unwrap();
            edit(v.as_object_mut().unwrap());
            Some(v)
        };
        let older = stored(&|m| {
            m.remove("history_dropout");
            m.remove("scaled_control_loss");
        });
        // The CRC is of another text: only the stored configuration can say "same run".
        assert!(same_run(
            &state_of(older.clone(), "", data),
            &config,
            &text,
            data
        ));
        assert!(!same_run(
            &state_of(older, "", data),
            &config,
            &text,
            "0badcafe-1"
        ));
        let newer = stored(&|m| {
            m.insert("future_field".into(), serde_json::Value::Bool(true));
        });
        assert!(!same_run(&state_of(newer, "", data), &config, &text, data));
        let unreadable = stored(&|m| {
            m.insert(
                "schedule".into(),
                serde_json::Value::String("linear".into()),
            );
        });
        assert!(!same_run(
            &state_of(unreadable, "", data),
            &config,
            &text,
            data
        ));
        let other = stored(&|m| {
            m.insert("history_dropout".into(), serde_json::json!(0.5));
        });
        assert!(!same_run(&state_of(other, "", data), &config, &text, data));
    }

    #[test]
    fn the_cosine_schedule_starts_at_the_rate_halves_midway_and_ends_at_zero() {
        let c = Schedule::Cosine;
        assert_eq!(c.rate(1e-3, 0, 2000), 1e-3);
        assert!((c.rate(1e-3, 1000, 2000) - 0.5e-3).abs() < 1e-12);
        assert!(c.rate(1e-3, 1999, 2000) < 1e-8);
        assert_eq!(Schedule::Constant.rate(1e-3, 1999, 2000), 1e-3);
        assert_eq!(Schedule::parse("cosine").unwrap(), c);
        let e = Schedule::parse("linear").unwrap_err().to_string();
        assert!(
            e.contains("linear") && e.contains("constant, cosine"),
            "{e}"
        );
    }

    /// Two examples of a 2x2 frame whose histories are 0.1 * index (m), no heads.
    fn tiny_data() -> TrainingData {
        let example = |k: f32| Example {
            frame: InputFrame {
                width: 2,
                height: 2,
                rgb: vec![0; 12],
                depth: vec![1.0; 4],
            },
            points: std::array::from_fn(|i| k + 0.1 * i as f32),
            closed: false,
            control: [0.0; 7],
            labels: Vec::new(),
        };
        TrainingData {
            task: TaskName::Reaching,
            heads: Vec::new(),
            sources: Vec::new(),
            normalizer: Normalizer {
                point_mean: [0.0; 3],
                point_std: [1.0; 3],
                depth_mean: 0.0,
                depth_std: 1.0,
                aux_mean: Vec::new(),
            },
            examples: vec![example(0.0), example(1.0)],
            train: vec![0, 1],
            validation: Vec::new(),
            downsample: 1,
            gripper_input: false,
        }
    }

    fn points(batch: Batch) -> Vec<f32> {
        batch
            .inputs
            .points
            .into_data()
            .as_slice::<f32>()
            .unwrap()
            .to_vec()
    }

    /// 2 cm of history noise, on the past ticks only when `past_only`.
    fn noise(rng: &mut Pcg64Mcg, past_only: bool) -> Perturbation<'_> {
        Perturbation {
            rng,
            noise_m: 0.02,
            noise_past_only: past_only,
            dropout: 0.0,
            image_shift_px: 0,
        }
    }

    #[test]
    fn the_scaled_control_loss_prices_one_spread_the_same_on_every_dimension() {
        let mut data = tiny_data();
        // v_x spreads 2 cm/s, v_y 20 cm/s, the rest never move.
        data.examples[0].control = [0.0, 0.0, 0.0, 0.02, 0.2, 0.0, 0.0];
        data.examples[1].control = [0.0, 0.0, 0.0, -0.02, -0.2, 0.0, 1.0];
        let w = data.control_scale();
        assert!((w[3] / w[4] - 10.0).abs() < 1e-3, "{w:?}");
        // Predicting zero costs what it costs unweighted: 0.02 + 0.2 per sample.
        let cost = 0.02 * w[3] + 0.2 * w[4];
        assert!((cost - 0.22).abs() < 1e-5, "{w:?}");
        // The still dimensions are held at the floor's factor, not blown up.
        assert!((w[0] / w[3] - 2.0).abs() < 1e-3, "{w:?}");
        // The loss: an error of one spread on v_x costs what one on v_y costs.
        let device = Device::flex();
        let t = |v: [f32; 7]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [1, 7]), &device);
        let weights = LossWeights {
            control_dims: Some(w),
            ..LossWeights::default()
        };
        let zero = [0.0; 7];
        let l1 = |u: [f32; 7]| {
            f64::from(
                crate::policy::loss::total(&weights, t(u), t(zero), Vec::new())
                    .l1
                    .into_scalar::<f32>(),
            )
        };
        let (x, y) = (
            l1([0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.0]),
            l1([0.0, 0.0, 0.0, 0.0, 0.2, 0.0, 0.0]),
        );
        assert!((x - y).abs() < 1e-6 && x > 0.0, "{x} {y}");
    }

    #[test]
    fn history_dropout_makes_a_share_of_histories_stand_still_at_the_current_points() {
        let data = tiny_data();
        let device = Device::flex();
        let clean = points(data.batch(&[0, 1], &device));
        let still = |rng: &mut Pcg64Mcg, dropout: f64| {
            points(data.batch_perturbed(
                &[0, 1],
                &device,
                Some(Perturbation {
                    rng,
                    noise_m: 0.0,
                    noise_past_only: false,
                    dropout,
                    image_shift_px: 0,
                }),
            ))
        };
        // All: every tick of every row is that row's p_t.
        let all = still(&mut noise_rng(7, 3), 1.0);
        let n = GRIPPER_HISTORY_LEN;
        for (row, clean_row) in all.chunks(n).zip(clean.chunks(n)) {
            for tick in row.chunks(POINTS_PER_TICK) {
                assert_eq!(tick, &clean_row[..POINTS_PER_TICK]);
            }
        }
        // None: the clean batch.
        assert_eq!(still(&mut noise_rng(7, 3), 0.0), clean);
        // Half, over many draws: about half the rows stand still, the rest are untouched.
        let mut rng = noise_rng(1, 1);
        let (mut stood, mut rows) = (0, 0);
        for _ in 0..200 {
            for (row, clean_row) in still(&mut rng, 0.5).chunks(n).zip(clean.chunks(n)) {
                rows += 1;
                if row != clean_row {
                    stood += 1;
                    assert!(
                        row.chunks(POINTS_PER_TICK)
                            .all(|t| t == &row[..POINTS_PER_TICK])
                    );
                }
            }
        }
        assert!(
            (150..=250).contains(&stood),
            "{stood} of {rows} rows stood still"
        );
    }

    #[test]
    fn the_image_shift_moves_colour_and_depth_together_and_repeats_the_border() {
        // A 4x3 frame whose every colour byte and depth is its own.
        let (w, h) = (4usize, 3usize);
        let mut data = tiny_data();
        for (k, e) in data.examples.iter_mut().enumerate() {
            e.frame = InputFrame {
                width: w,
                height: h,
                rgb: (0..3 * w * h).map(|i| (i + 50 * k) as u8).collect(),
                depth: (0..w * h).map(|i| 1.0 + 0.01 * i as f32).collect(),
            };
        }
        let device = Device::flex();
        let floats = |t: Tensor<4>| t.into_data().as_slice::<f32>().unwrap().to_vec();
        let frames = |batch: Batch| (floats(batch.inputs.rgb), floats(batch.inputs.depth));
        let (clean_rgb, clean_depth) = frames(data.batch(&[0, 1], &device));
        // The frame of row `r` moved by (dx, dy), clamped to the frame's edge.
        let moved = |r: usize, dx: isize, dy: isize| {
            let at = |x: usize, y: usize| {
                let sx = (x as isize - dx).clamp(0, w as isize - 1) as usize;
                let sy = (y as isize - dy).clamp(0, h as isize - 1) as usize;
                sy * w + sx
            };
            let rgb: Vec<f32> = (0..3)
                .flat_map(|c| (0..h).flat_map(move |y| (0..w).map(move |x| (c, x, y))))
                .map(|(c, x, y)| clean_rgb[r * 3 * w * h + c * w * h + at(x, y)])
                .collect();
            let depth: Vec<f32> = (0..h)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .map(|(x, y)| clean_depth[r * w * h + at(x, y)])
                .collect();
            (rgb, depth)
        };
        let mut rng = noise_rng(3, 9);
        let mut seen = std::collections::BTreeSet::new();
        for _ in 0..100 {
            let (rgb, depth) = frames(data.batch_perturbed(
                &[0, 1],
                &device,
                Some(Perturbation {
                    rng: &mut rng,
                    noise_m: 0.0,
                    noise_past_only: false,
                    dropout: 0.0,
                    image_shift_px: 1,
                }),
            ));
            for r in 0..2 {
                let row = (
                    rgb[r * 3 * w * h..(r + 1) * 3 * w * h].to_vec(),
                    depth[r * w * h..(r + 1) * w * h].to_vec(),
                );
                // Each row is its frame moved by one shift within a pixel, colour and
                // depth by the same one.
                let shift = (-1..=1)
                    .flat_map(|dx| (-1..=1).map(move |dy| (dx, dy)))
                    .find(|&(dx, dy)| moved(r, dx, dy) == row);
                let Some(shift) = shift else {
                    panic!("row {r} is no shift of its frame: {row:?}");
                };
                seen.insert(shift);
            }
        }
        // Every shift in [-1, 1] on both axes happens, the still one among them.
        assert_eq!(seen.len(), 9, "{seen:?}");
        // A moved frame's uncovered column repeats the border: moved right by one, the
        // first two columns are the frame's first.
        let (rgb, _) = moved(0, 1, 0);
        assert_eq!(rgb[0], rgb[1]);
        assert_eq!(rgb[0], clean_rgb[0]);
        // Off, the batch is the clean one.
        let off = frames(data.batch_perturbed(
            &[0, 1],
            &device,
            Some(Perturbation {
                rng: &mut noise_rng(3, 9),
                noise_m: 0.0,
                noise_past_only: false,
                dropout: 0.0,
                image_shift_px: 0,
            }),
        ));
        assert_eq!(off, (clean_rgb.clone(), clean_depth.clone()));
        // A shift of a quarter of the input's shorter side or more is refused, naming it.
        let mut config = TrainConfig::new(NetworkConfig::small());
        config.image_shift_px = 16;
        let e = config.validate().unwrap_err().to_string();
        assert!(e.contains("image shift") && e.contains("80x60"), "{e}");
        config.image_shift_px = 15;
        assert!(config.validate().is_ok());
    }

    #[test]
    fn history_noise_moves_the_history_and_can_spare_the_current_points() {
        let data = tiny_data();
        let device = Device::flex();
        let clean = points(data.batch(&[0, 1], &device));
        for past_only in [false, true] {
            let mut rng = noise_rng(7, 3);
            let noisy =
                points(data.batch_perturbed(&[0, 1], &device, Some(noise(&mut rng, past_only))));
            let first = if past_only { POINTS_PER_TICK } else { 0 };
            for (row, (c, n)) in clean
                .chunks(GRIPPER_HISTORY_LEN)
                .zip(noisy.chunks(GRIPPER_HISTORY_LEN))
                .enumerate()
            {
                assert_eq!(c[..first], n[..first], "row {row}: p_t");
                let moved: Vec<f32> = c[first..]
                    .iter()
                    .zip(&n[first..])
                    .map(|(a, b)| b - a)
                    .collect();
                assert!(moved.iter().all(|d| *d != 0.0), "row {row}: {moved:?}");
                let rms = (moved.iter().map(|d| d * d).sum::<f32>() / moved.len() as f32).sqrt();
                assert!((0.01..0.04).contains(&rms), "row {row}: rms {rms} m");
            }
            // The same generator state draws the same noise: resumed runs stay
            // byte-identical.
            let mut again = noise_rng(7, 3);
            let twice =
                points(data.batch_perturbed(&[0, 1], &device, Some(noise(&mut again, past_only))));
            assert_eq!(noisy, twice);
        }
    }

    #[test]
    fn with_the_gripper_input_each_row_ends_with_the_gripper_state_and_noise_spares_it() {
        let mut data = tiny_data();
        data.gripper_input = true;
        data.examples[1].closed = true;
        let device = Device::flex();
        let width = GRIPPER_HISTORY_LEN + 1;
        let clean = points(data.batch(&[0, 1], &device));
        assert_eq!(clean.len(), 2 * width);
        let mut rng = noise_rng(7, 3);
        let noisy = points(data.batch_perturbed(&[1, 0], &device, Some(noise(&mut rng, false))));
        for (rows, order) in [(&clean, [0.0, 1.0]), (&noisy, [1.0, 0.0])] {
            let states: Vec<f32> = rows.chunks(width).map(|r| r[width - 1]).collect();
            assert_eq!(
                states, order,
                "the last number of each row is the gripper state"
            );
        }
        // Without it, rows are the history alone.
        data.gripper_input = false;
        assert_eq!(
            points(data.batch(&[0, 1], &device)).len(),
            2 * GRIPPER_HISTORY_LEN
        );
    }
}
