//! The visuomotor network of section IV (Fig. 3): RGB and depth convolutions, two 5x5
//! convolutions, a spatial soft-argmax to feature points `f_t` (Eq. 1), auxiliary heads
//! `s_t` (Eq. 2) and the control head on `[p_{t-4:t}, f_t, s_t]` (Eq. 3).
//!
//! Every weight is drawn from vril's own seeded generator (uniform in [-0.01, 0.01], or
//! for the convolutions after the first RGB layer He's range when the config says
//! [`ConvInit::He`]), so the same seed gives the same network on every backend and
//! machine.

use burn::module::{Module, Param, ParamId};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::{Device, Tensor, TensorData};
use rand::Rng;
use rand_pcg::Pcg64Mcg;

use super::config::{AuxHead, ConvInit, FirstLayerInit, NetworkConfig};
use super::conv_op::conv_relu;

/// The half-width of the uniform initialisation.
pub const INIT_RANGE: f32 = 0.01;

/// Where fresh parameters come from: vril's seeded generator, and ids counted from 1 so
/// that a model file's bytes depend on the seed alone.
struct Init<'a> {
    rng: Pcg64Mcg,
    next_id: u64,
    device: &'a Device,
}

impl Init<'_> {
    fn uniform(&mut self, n: usize) -> Vec<f32> {
        self.uniform_within(n, INIT_RANGE)
    }

    fn uniform_within(&mut self, n: usize, bound: f32) -> Vec<f32> {
        (0..n)
            .map(|_| self.rng.random_range(-bound..=bound))
            .collect()
    }

    fn param<const D: usize>(&mut self, values: Vec<f32>, shape: [usize; D]) -> Param<Tensor<D>> {
        self.next_id += 1;
        let t = Tensor::from_data(TensorData::new(values, shape), self.device);
        Param::initialized(ParamId::from(self.next_id), t).set_require_grad(true)
    }
}

/// A convolution without padding.
#[derive(Module, Debug)]
pub struct Conv {
    /// `[out, in, k, k]`.
    pub weight: Param<Tensor<4>>,
    /// `[out]`.
    pub bias: Param<Tensor<1>>,
    #[module(skip)]
    stride: usize,
}

impl Conv {
    fn from_values(
        init: &mut Init<'_>,
        weight: Vec<f32>,
        bias: Vec<f32>,
        shape: [usize; 4],
        stride: usize,
    ) -> Self {
        Self {
            weight: init.param(weight, shape),
            bias: init.param(bias, [shape[0]]),
            stride,
        }
    }

    /// Weights uniform as `start` says, biases uniform in [-0.01, 0.01].
    fn uniform(
        init: &mut Init<'_>,
        start: ConvInit,
        out: usize,
        input: usize,
        k: usize,
        stride: usize,
    ) -> Self {
        let bound = match start {
            ConvInit::Uniform => INIT_RANGE,
            ConvInit::He => (6.0 / (input * k * k) as f32).sqrt(),
        };
        let w = init.uniform_within(out * input * k * k, bound);
        let b = init.uniform(out);
        Self::from_values(init, w, b, [out, input, k, k], stride)
    }

    /// `relu(w * x + b)`: every convolution of the network is followed by a ReLU, and
    /// the two run as one operation ([`conv_relu`]).
    fn forward_relu(&self, x: Tensor<4>) -> Tensor<4> {
        conv_relu(x, self.weight.val(), self.bias.val(), self.stride)
    }
}

/// A fully connected layer `y = x W + b`.
#[derive(Module, Debug)]
pub struct Dense {
    /// `[in, out]`.
    pub weight: Param<Tensor<2>>,
    /// `[out]`.
    pub bias: Param<Tensor<1>>,
}

impl Dense {
    fn uniform(init: &mut Init<'_>, input: usize, out: usize) -> Self {
        let w = init.uniform(input * out);
        let b = init.uniform(out);
        Self {
            weight: init.param(w, [input, out]),
            bias: init.param(b, [out]),
        }
    }

    fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        x.matmul(self.weight.val()) + self.bias.val().unsqueeze_dim(0)
    }
}

/// Fully connected layers with ReLUs between them (none after the last).
#[derive(Module, Debug)]
pub struct Mlp {
    layers: Vec<Dense>,
}

impl Mlp {
    fn uniform(init: &mut Init<'_>, sizes: &[usize]) -> Self {
        Self {
            layers: sizes
                .windows(2)
                .map(|w| Dense::uniform(init, w[0], w[1]))
                .collect(),
        }
    }

    fn forward(&self, mut x: Tensor<2>) -> Tensor<2> {
        let n = self.layers.len();
        for (i, layer) in self.layers.iter().enumerate() {
            x = layer.forward(x);
            if i + 1 < n {
                x = relu(x);
            }
        }
        x
    }
}

/// A batch of network inputs, already normalised (see [`super::Normalizer`]).
#[derive(Clone, Debug)]
pub struct Inputs {
    /// `[n, 3, h, w]`.
    pub rgb: Tensor<4>,
    /// `[n, 1, h, w]`.
    pub depth: Tensor<4>,
    /// `[n, 45]`: `p_{t-4:t}`, newest first; `[n, 46]` with the gripper's state (1
    /// closed, 0 open) last when the network reads it
    /// ([`super::NetworkConfig::gripper_input`]).
    pub points: Tensor<2>,
}

/// What the network computes for a batch.
#[derive(Clone, Debug)]
pub struct Outputs {
    /// `[n, 7]`: `omega` (3), `v` (3), the gripper logit.
    pub control: Tensor<2>,
    /// One `[n, len]` tensor per auxiliary head, in decimetres, centred on the training
    /// set's mean (see [`super::Normalizer`]).
    pub aux: Vec<Tensor<2>>,
    /// `[n, 2 K]`: the feature points, `(x_1..x_K, y_1..y_K)` in [-1, 1] of the feature
    /// map (x to the right, y down).
    pub features: Tensor<2>,
}

/// Spatial soft-argmax (Levine et al. 2016): per channel, the expected image position
/// under a softmax over its pixels. `[n, c, h, w]` to `[n, 2c]`: all x then all y, each in
/// [-1, 1] from the first pixel's centre to the last's.
pub fn spatial_soft_argmax(x: Tensor<4>) -> Tensor<2> {
    spatial_soft_argmax_sharpened(x, None)
}

/// [`spatial_soft_argmax`] of `x * exp(log_gain)` (`log_gain` `[1]` or one per channel
/// `[c]`: the learned inverse temperature's log), or of `x` itself without one.
pub fn spatial_soft_argmax_sharpened(x: Tensor<4>, log_gain: Option<Tensor<1>>) -> Tensor<2> {
    let x = match log_gain {
        Some(g) => {
            let [k] = g.dims();
            x * g.exp().reshape([1, k, 1, 1])
        }
        None => x,
    };
    let [n, c, h, w] = x.dims();
    let device = x.device();
    let p = softmax(x.reshape([n, c, h * w]), 2).reshape([n, c, h, w]);
    let coords = |k: usize| -> Vec<f32> {
        (0..k)
            .map(|i| {
                if k == 1 {
                    0.0
                } else {
                    -1.0 + 2.0 * i as f32 / (k - 1) as f32
                }
            })
            .collect()
    };
    let xs = Tensor::<1>::from_data(TensorData::new(coords(w), [w]), &device);
    let ys = Tensor::<1>::from_data(TensorData::new(coords(h), [h]), &device);
    // Marginals: over rows gives the x distribution, over columns the y one.
    let px: Tensor<3> = p.clone().sum_dim(2).reshape([n, c, w]);
    let py: Tensor<3> = p.sum_dim(3).reshape([n, c, h]);
    let ex: Tensor<2> = (px * xs.reshape([1, 1, w])).sum_dim(2).reshape([n, c]);
    let ey: Tensor<2> = (py * ys.reshape([1, 1, h])).sum_dim(2).reshape([n, c]);
    Tensor::cat(vec![ex, ey], 1)
}

/// A deterministic bank of 7x7 colour filters of the kind ImageNet networks learn in
/// their first layer (the stand-in for GoogLeNet's conv1): three quarters are Gabor edges
/// on luminance (8 orientations, 4 wavelengths of 3 to 7 pixels, even and odd phase, in
/// that order), the rest colour-opponent centre-surround blobs (red-green and
/// blue-yellow, both signs, four sizes). Each filter has zero mean and the L2 norm
/// `norm` (see [`ConvInit::gabor_norm`]). Layout `[n, 3, 7, 7]`.
pub fn gabor_bank(n: usize, norm: f32) -> Vec<f32> {
    const K: usize = 7;
    let c = (K as f32 - 1.0) / 2.0;
    let edges = (n * 3).div_ceil(4);
    let mut out = Vec::with_capacity(n * 3 * K * K);
    for i in 0..n {
        let mut f = vec![0f32; 3 * K * K];
        if i < edges {
            let theta = (i % 8) as f32 * std::f32::consts::PI / 8.0;
            let wavelength = [3.0, 4.0, 5.5, 7.0][(i / 8) % 4];
            let phase = if (i / 32).is_multiple_of(2) {
                0.0
            } else {
                std::f32::consts::FRAC_PI_2
            };
            let sigma = 0.45 * wavelength;
            for y in 0..K {
                for x in 0..K {
                    let (dx, dy) = (x as f32 - c, y as f32 - c);
                    let u = dx * theta.cos() + dy * theta.sin();
                    let v = -dx * theta.sin() + dy * theta.cos();
                    let g = (-(u * u + v * v) / (2.0 * sigma * sigma)).exp()
                        * (2.0 * std::f32::consts::PI * u / wavelength + phase).cos();
                    // Luminance: the same on all three channels.
                    for ch in 0..3 {
                        f[ch * K * K + y * K + x] = g;
                    }
                }
            }
        } else {
            let j = i - edges;
            // Red-green or blue-yellow, centre on or off, narrow or wide.
            let colour: [f32; 3] = if j.is_multiple_of(2) {
                [1.0, -1.0, 0.0]
            } else {
                [-0.5, -0.5, 1.0]
            };
            let sign = if (j / 2).is_multiple_of(2) { 1.0 } else { -1.0 };
            let sigma = [1.0, 1.6, 2.2, 3.0][(j / 4) % 4];
            for y in 0..K {
                for x in 0..K {
                    let (dx, dy) = (x as f32 - c, y as f32 - c);
                    let g = sign * (-(dx * dx + dy * dy) / (2.0 * sigma * sigma)).exp();
                    for ch in 0..3 {
                        f[ch * K * K + y * K + x] = g * colour[ch];
                    }
                }
            }
        }
        let mean = f.iter().sum::<f32>() / f.len() as f32;
        f.iter_mut().for_each(|a| *a -= mean);
        let scale = norm / f.iter().map(|a| a * a).sum::<f32>().sqrt().max(1e-12);
        f.iter_mut().for_each(|a| *a *= scale);
        out.extend(f);
    }
    out
}

/// The policy network.
#[derive(Module, Debug)]
pub struct Network {
    rgb: Conv,
    depth: Conv,
    conv2: Conv,
    conv3: Conv,
    aux: Vec<Mlp>,
    control: Mlp,
    /// `[1]` or `[c]`: the log of the soft-argmax's learned inverse temperature
    /// ([`NetworkConfig::learned_temperature`], [`NetworkConfig::temperature_per_point`]).
    temperature: Option<Param<Tensor<1>>>,
    #[module(skip)]
    feed_aux: bool,
}

impl Network {
    /// A freshly initialised network for `config` with `heads`, from `seed`.
    pub fn new(config: &NetworkConfig, heads: &[AuxHead], seed: u64, device: &Device) -> Self {
        let mut init = Init {
            rng: <Pcg64Mcg as rand::SeedableRng>::seed_from_u64(seed),
            next_id: 0,
            device,
        };
        let init = &mut init;
        let rgb = match config.first_layer {
            FirstLayerInit::Uniform => {
                Conv::uniform(init, ConvInit::Uniform, config.rgb_filters, 3, 7, 2)
            }
            FirstLayerInit::Gabor => {
                let bias = init.uniform(config.rgb_filters);
                let bank = gabor_bank(config.rgb_filters, config.conv_init.gabor_norm());
                Conv::from_values(init, bank, bias, [config.rgb_filters, 3, 7, 7], 2)
            }
        };
        let start = config.conv_init;
        let depth = Conv::uniform(init, start, config.depth_filters, 1, 7, 2);
        let rgbd = config.rgb_filters + config.depth_filters;
        let conv2 = Conv::uniform(init, start, config.conv_filters, rgbd, 5, 1);
        let conv3 = Conv::uniform(init, start, config.conv_filters, config.conv_filters, 5, 1);
        let f = config.feature_len();
        let aux: Vec<Mlp> = heads
            .iter()
            .map(|h| Mlp::uniform(init, &[f, config.aux_hidden, h.len()]))
            .collect();
        let s: usize = if config.feed_aux {
            heads.iter().map(|h| h.len()).sum()
        } else {
            0
        };
        let mut sizes = vec![config.points_input_len() + f + s];
        sizes.extend(&config.control_hidden);
        sizes.push(7);
        let control = Mlp::uniform(init, &sizes);
        // Drawn after every other weight, so a configuration without it starts from the
        // same weights as before it existed.
        let gammas = if config.temperature_per_point {
            config.conv_filters
        } else {
            1
        };
        let temperature = config
            .learned_temperature
            .then(|| init.param(vec![0.0; gammas], [gammas]));
        Self {
            rgb,
            depth,
            conv2,
            conv3,
            aux,
            control,
            temperature,
            feed_aux: config.feed_aux,
        }
    }

    /// The soft-argmax's learned inverse temperatures `exp(gamma)` (one, or one per
    /// feature point), or None when the configuration has none (the fixed softmax's is 1).
    pub fn softmax_gains(&self) -> Option<Vec<f32>> {
        self.temperature.as_ref().map(|t| {
            t.val()
                .exp()
                .into_data()
                .as_slice::<f32>()
                .map(<[f32]>::to_vec)
                .unwrap_or_default()
        })
    }

    /// `f_t` (Eq. 1) with the last feature map before the soft-argmax.
    pub fn features(&self, rgb: Tensor<4>, depth: Tensor<4>) -> Tensor<2> {
        let x = Tensor::cat(
            vec![self.rgb.forward_relu(rgb), self.depth.forward_relu(depth)],
            1,
        );
        let x = self.conv2.forward_relu(x);
        let x = self.conv3.forward_relu(x);
        spatial_soft_argmax_sharpened(x, self.temperature.as_ref().map(|t| t.val()))
    }

    /// Eqs. 1 to 3 for a batch.
    pub fn forward(&self, inputs: Inputs) -> Outputs {
        let features = self.features(inputs.rgb, inputs.depth);
        let aux: Vec<Tensor<2>> = self
            .aux
            .iter()
            .map(|h| h.forward(features.clone()))
            .collect();
        let mut parts = vec![inputs.points, features.clone()];
        if self.feed_aux {
            parts.extend(aux.iter().cloned());
        }
        let control = self.control.forward(Tensor::cat(parts, 1));
        Outputs {
            control,
            aux,
            features,
        }
    }
}
