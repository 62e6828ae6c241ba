//! The network's named configurations and the task-dependent parts of its shape.

use serde::{Deserialize, Serialize};

use crate::LearnError;

/// How the first RGB convolution starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FirstLayerInit {
    /// Uniform in [-0.01, 0.01], as every other layer.
    Uniform,
    /// The paper took the first RGB layer from an ImageNet GoogLeNet, whose 7x7 stride-2
    /// filters are oriented edges and colour-opponent blobs; those weights cannot be
    /// downloaded here, so this is a fixed bank of exactly such filters: Gabor edges on
    /// luminance at several orientations, frequencies and phases, plus red-green and
    /// blue-yellow centre-surround blobs (see [`super::network::gabor_bank`]).
    Gabor,
}

/// The scale the convolutions start at: the depth layer and the two 5x5 layers drawn,
/// and the first RGB layer's Gabor bank scaled ([`FirstLayerInit::Gabor`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ConvInit {
    /// Uniform in [-0.01, 0.01], the paper's, with the Gabor filters at an L2 norm of 0.1.
    #[default]
    Uniform,
    /// He et al. 2015, for ReLU layers: uniform in `[-b, b]` with `b = sqrt(6 / fan_in)`,
    /// and the Gabor filters at He's norm `sqrt(2)` (the norm of a filter whose weights
    /// have He's variance `2 / fan_in`). Each layer keeps the scale of its input where the
    /// paper's range shrinks it about tenfold, so the maps reach the spatial soft-argmax
    /// far less flat and the untrained feature points already follow the image (a square
    /// moved across the frame moves them over 300 times as far as with the uniform
    /// start); and the RGB branch starts at the depth branch's scale instead of a tenth
    /// of it (measured on reaching, training seed 2: the `p_T` head's validation error
    /// at step 800 fell from 2926 to 379 mm^2).
    He,
}

impl ConvInit {
    /// The L2 norm of each filter of the first layer's Gabor bank.
    pub fn gabor_norm(self) -> f32 {
        match self {
            ConvInit::Uniform => 0.1,
            ConvInit::He => std::f32::consts::SQRT_2,
        }
    }
}

/// One architecture for every task; two named sizes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetworkConfig {
    /// `paper` or `small`.
    pub name: String,
    /// Each input frame is averaged over `downsample x downsample` pixel blocks before
    /// the network sees it (1: the full 160x120).
    pub downsample: usize,
    /// Filters of the first RGB convolution (7x7, stride 2).
    pub rgb_filters: usize,
    /// Filters of the first depth convolution (7x7, stride 2).
    pub depth_filters: usize,
    /// Filters of the two 5x5 convolutions (the last gives the feature points).
    pub conv_filters: usize,
    /// Hidden width of each auxiliary head's first layer.
    pub aux_hidden: usize,
    /// Hidden layers of the control head (`[100]` or `[50, 50]`).
    pub control_hidden: Vec<usize>,
    /// Feed the auxiliary predictions `s_t` into the control head (Eq. 3).
    pub feed_aux: bool,
    /// How the first RGB layer starts.
    pub first_layer: FirstLayerInit,
    /// The scale the convolutions start at (absent in models saved before it: uniform).
    #[serde(default)]
    pub conv_init: ConvInit,
    /// The control head also reads whether the gripper is closed (the robot's own
    /// command, part of the [`vril_sim::observation::Observation`]): one more input
    /// beside `p_{t-4:t}`, 1 when closed, 0 when open. The paper's `o_t` has no such
    /// input (absent in models saved before it: off; written only when on, so the
    /// configurations without it read as they did).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub gripper_input: bool,
    /// The spatial soft-argmax has a learned temperature, as in Levine et al. 2016
    /// ([20], which section IV's network follows): its softmax reads the last feature
    /// map times `exp(gamma)`, one learned `gamma` shared by all channels, starting at 0 (the
    /// fixed softmax's). A sharper softmax lets a feature point follow a part a few pixels
    /// across instead of the map's mean. Absent in models saved before it: off; written
    /// only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub learned_temperature: bool,
    /// With [`Self::learned_temperature`]: one `gamma` per channel (feature point)
    /// instead of one for all, so a point that follows a small part can sharpen while
    /// one that follows a large one stays soft. Absent in models saved before it: off;
    /// written only when on.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub temperature_per_point: bool,
}

impl NetworkConfig {
    /// Exactly the paper's network (section IV, Fig. 3): full 160x120 input, 64 RGB and
    /// 16 depth filters, two 5x5 convolutions of 32, 32 feature points, heads of 100.
    pub fn paper() -> Self {
        Self {
            name: "paper".into(),
            downsample: 1,
            rgb_filters: 64,
            depth_filters: 16,
            conv_filters: 32,
            aux_hidden: 100,
            control_hidden: vec![100],
            feed_aux: true,
            first_layer: FirstLayerInit::Gabor,
            conv_init: ConvInit::Uniform,
            gripper_input: false,
            learned_temperature: false,
            temperature_per_point: false,
        }
    }

    /// The same architecture, smaller, for CPU tests and the quickstart. Every difference
    /// from `paper`: the frames are averaged 2x2 to 80x60 before the network (the
    /// convolutions see the same kind of image at half the resolution); 16 RGB and 8
    /// depth filters instead of 64 and 16; 16 instead of 32 filters in the 5x5 layers,
    /// so 16 feature points (32 numbers) instead of 32 (64); auxiliary heads of 50
    /// instead of 100; the convolutions start at He's scale ([`ConvInit::He`]): the depth
    /// and the two 5x5 layers in He's range instead of [-0.01, 0.01], the first layer's
    /// Gabor filters at He's norm `sqrt(2)` instead of 0.1. The control head (one hidden
    /// layer of 100), the auxiliary feedback, the losses, the fully connected layers'
    /// start and the first layer's filters (up to their scale) are the paper's.
    ///
    /// Why He's range: with the uniform start, whether and when the feature points
    /// learnt to find the bottle depended on the seed. On the quickstart's reaching
    /// demonstrations, the validation error of the `p_T` head after 2000 steps was 184
    /// mm^2 for one seed and 1699 for another (summed over its 9 numbers; predicting the
    /// mean gives about 20 000); with He's range for the depth and 5x5 layers three
    /// seeds ended between 271 and 513, and with the Gabor filters at He's norm too
    /// between 194 and 217 (see the quickstart's docs for their success).
    pub fn small() -> Self {
        Self {
            name: "small".into(),
            downsample: 2,
            rgb_filters: 16,
            depth_filters: 8,
            conv_filters: 16,
            aux_hidden: 50,
            control_hidden: vec![100],
            feed_aux: true,
            first_layer: FirstLayerInit::Gabor,
            conv_init: ConvInit::He,
            gripper_input: false,
            learned_temperature: false,
            temperature_per_point: false,
        }
    }

    /// `small` on the paper's full 160x120 frame instead of the 2x2-averaged 80x60 one,
    /// everything else the same: for parts a few pixels across (plane's wheels are about
    /// 3x8 pixels of the full frame), at about four times `small`'s convolution cost.
    pub fn small_full() -> Self {
        Self {
            name: "small-full".into(),
            downsample: 1,
            ..Self::small()
        }
    }

    /// A configuration by name.
    pub fn named(name: &str) -> Result<Self, LearnError> {
        match name {
            "paper" => Ok(Self::paper()),
            "small" => Ok(Self::small()),
            "small-full" => Ok(Self::small_full()),
            other => Err(LearnError::Config(format!(
                "unknown network config {other:?} (choose paper, small or small-full)"
            ))),
        }
    }

    /// Numbers in a row of [`super::Inputs::points`]: the gripper-point history, and the
    /// gripper's state when [`Self::gripper_input`] is on.
    pub fn points_input_len(&self) -> usize {
        vril_sim::observation::GRIPPER_HISTORY_LEN + usize::from(self.gripper_input)
    }

    /// The input frame's size `(width, height)` after downsampling.
    pub fn input_size(&self) -> (usize, usize) {
        (
            vril_sim::observation::POLICY_FRAME_WIDTH as usize / self.downsample,
            vril_sim::observation::POLICY_FRAME_HEIGHT as usize / self.downsample,
        )
    }

    /// The most pixels a training frame may move on each axis
    /// ([`crate::train::TrainConfig::image_shift_px`]): a quarter of the input frame's
    /// shorter side.
    pub fn max_image_shift_px(&self) -> usize {
        let (w, h) = self.input_size();
        w.min(h) / 4
    }

    /// Checks that the layers fit the frame.
    pub fn validate(&self) -> Result<(), LearnError> {
        let bad = |m: &str| {
            Err(LearnError::Config(format!(
                "network config {}: {m}",
                self.name
            )))
        };
        if self.downsample == 0
            || !(vril_sim::observation::POLICY_FRAME_WIDTH as usize).is_multiple_of(self.downsample)
            || !(vril_sim::observation::POLICY_FRAME_HEIGHT as usize)
                .is_multiple_of(self.downsample)
        {
            return bad("downsample must divide 160 and 120");
        }
        let (w, h) = self.input_size();
        if w < 16 || h < 16 {
            return bad("the downsampled frame is too small for the convolutions");
        }
        if [
            self.rgb_filters,
            self.depth_filters,
            self.conv_filters,
            self.aux_hidden,
        ]
        .contains(&0)
            || self.control_hidden.is_empty()
            || self.control_hidden.contains(&0)
        {
            return bad("every layer needs at least one unit");
        }
        Ok(())
    }

    /// Numbers of the spatial soft-argmax output `f_t`.
    pub fn feature_len(&self) -> usize {
        2 * self.conv_filters
    }

    /// The feature map's size `(width, height)` that the soft-argmax reads.
    pub fn feature_map_size(&self) -> (usize, usize) {
        let (w, h) = self.input_size();
        let after = |n: usize| (n - 7) / 2 + 1 - 4 - 4;
        (after(w), after(h))
    }

    /// Where a spatial soft-argmax output `(x, y)` (each in [-1, 1] from the feature
    /// map's first pixel centre to its last) lies in the 160x120 observation frame, as a
    /// continuous position (pixel `(i, j)` spans `[i, i + 1) x [j, j + 1)`): the centre of
    /// the receptive field of that feature-map position. Map pixel `j` is the 7x7/2
    /// convolution's output `j + 4` (two unpadded 5x5 layers shift it by 2 each), whose
    /// window starts at input pixel `2 (j + 4)` and is centred 3.5 pixels on; an input
    /// pixel is a `downsample`-square block of the frame.
    pub fn feature_point_pixel(&self, x: f32, y: f32) -> (f64, f64) {
        let (fw, fh) = self.feature_map_size();
        let axis = |v: f32, n: usize| {
            let j = (f64::from(v) + 1.0) / 2.0 * (n.max(1) - 1) as f64;
            (2.0 * (j + 4.0) + 3.5) * self.downsample as f64
        };
        (axis(x, fw), axis(y, fh))
    }
}

/// An auxiliary prediction of Eq. 2, with its label.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AuxHead {
    /// `p_t`: the right gripper's three points now (9).
    GripperPoints,
    /// `p_T`: the right gripper's three points at the end of the demonstration (9).
    FinalGripperPoints,
    /// The left gripper's points (9; plane and cube).
    LeftGripperPoints,
    /// The object's position inferred from the gripper's history (3; pushing,
    /// grasp-and-place, grasp-drop-push).
    ObjectPosition,
}

impl AuxHead {
    /// Numbers predicted.
    #[allow(clippy::len_without_is_empty)] // a head is never empty
    pub fn len(self) -> usize {
        match self {
            AuxHead::ObjectPosition => 3,
            _ => 9,
        }
    }

    /// A name for reports and Rerun.
    pub fn as_str(self) -> &'static str {
        match self {
            AuxHead::GripperPoints => "p_t",
            AuxHead::FinalGripperPoints => "p_T",
            AuxHead::LeftGripperPoints => "left_points",
            AuxHead::ObjectPosition => "object",
        }
    }

    /// The heads of a task (appendix B): `p_t` and `p_T` always, the left gripper's
    /// points for plane and cube, the object's position for pushing, grasp-and-place and
    /// grasp-drop-push.
    pub fn for_task(task: vril_sim::tasks::TaskName) -> Vec<AuxHead> {
        use vril_sim::tasks::TaskName as T;
        let mut heads = vec![AuxHead::GripperPoints, AuxHead::FinalGripperPoints];
        if matches!(task, T::Plane | T::Cube) {
            heads.push(AuxHead::LeftGripperPoints);
        }
        if matches!(task, T::Pushing | T::GraspAndPlace | T::GraspDropPush) {
            heads.push(AuxHead::ObjectPosition);
        }
        heads
    }
}

/// The loss weights of Eq. 7.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossWeights {
    /// `lambda_l2`.
    pub l2: f32,
    /// `lambda_l1`.
    pub l1: f32,
    /// `lambda_c` (direction).
    pub direction: f32,
    /// `lambda_aux` (each auxiliary head's l2, on millimetres).
    pub aux: f32,
    /// `lambda_g` (gripper cross-entropy).
    pub gripper: f32,
    /// Per dimension of `(omega, v)`, the factor its error is multiplied by in `L_l2`
    /// and `L_l1` (None: 1 for each, the paper's). See
    /// [`crate::train::TrainConfig::scaled_control_loss`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub control_dims: Option<[f32; 6]>,
}

impl Default for LossWeights {
    /// The paper's: (0.01, 1.0, 0.005, 0.0001) and 0.01 for the gripper.
    fn default() -> Self {
        Self {
            l2: 0.01,
            l1: 1.0,
            direction: 0.005,
            aux: 0.0001,
            gripper: 0.01,
            control_dims: None,
        }
    }
}
