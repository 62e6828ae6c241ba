//! The network's parts against hand-computed values: soft-argmax, the losses of Eqs. 4
//! to 8, the direction loss's gradient against finite differences, and the model file
//! round trip.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use burn::tensor::{Device, Tensor, TensorData};
use vril_learn::policy::loss;
use vril_learn::policy::network::{gabor_bank, spatial_soft_argmax, spatial_soft_argmax_sharpened};
use vril_learn::policy::{AuxHead, ConvInit, LossWeights, Network, NetworkConfig};

fn t2(v: &[f32], n: usize, k: usize, device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(v.to_vec(), [n, k]), device)
}

fn value(t: Tensor<1>) -> f64 {
    f64::from(t.into_scalar::<f32>())
}

fn floats<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().as_slice::<f32>().unwrap().to_vec()
}

#[test]
fn soft_argmax_of_a_sharp_peak_is_its_pixel() {
    let device = Device::flex();
    let (h, w) = (9, 13);
    // Channel 0 peaks at (x 10, y 2), channel 1 at (x 0, y 8); a large logit makes the
    // softmax one-hot.
    let mut v = vec![0f32; 2 * h * w];
    v[2 * w + 10] = 60.0;
    v[h * w + 8 * w] = 60.0;
    let f = floats(spatial_soft_argmax(Tensor::from_data(
        TensorData::new(v, [1, 2, h, w]),
        &device,
    )));
    let x = |px: f32| -1.0 + 2.0 * px / (w - 1) as f32;
    let y = |py: f32| -1.0 + 2.0 * py / (h - 1) as f32;
    let want = [x(10.0), x(0.0), y(2.0), y(8.0)];
    for (a, b) in f.iter().zip(want) {
        assert!((a - b).abs() < 1e-5, "{f:?} vs {want:?}");
    }
    // A flat map averages to the centre.
    let flat = floats(spatial_soft_argmax(Tensor::zeros([1, 1, h, w], &device)));
    assert!(flat.iter().all(|a| a.abs() < 1e-6), "{flat:?}");
}

#[test]
fn losses_match_hand_computed_values() {
    let device = Device::flex();
    let a = t2(
        &[
            1.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0,
        ],
        2,
        7,
        &device,
    );
    let b = t2(
        &[
            0.0, 2.0, 2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, -3.0, 0.0, 0.0, 0.0, 0.0,
        ],
        2,
        7,
        &device,
    );
    let (av, bv) = (a.clone().narrow(1, 0, 6), b.clone().narrow(1, 0, 6));
    // Sample 1: d = (1, 0, -2, 0, 0, 0): |d|^2 = 5, |d|_1 = 3. Sample 2: d = (0,0,6,...):
    // 36 and 6. Means: 20.5 and 4.5.
    assert!((value(loss::l2(av.clone(), bv.clone())) - 20.5).abs() < 1e-5);
    assert!((value(loss::l1(av.clone(), bv.clone())) - 4.5).abs() < 1e-5);
    // Sample 1: cos = 4 / (sqrt 5 * sqrt 8); sample 2: opposite, pi (clamped just inside).
    let c1 = (4.0f64 / (5f64.sqrt() * 8f64.sqrt())).acos();
    let want = (c1 + std::f64::consts::PI) / 2.0;
    let got = value(loss::direction(av.clone(), bv.clone()));
    assert!((got - want).abs() < 2e-3, "{got} vs {want}");
    // Identical vectors: 0 (clamped just inside); zero vectors: pi / 2, finite.
    let same = value(loss::direction(av.clone(), av.clone()));
    assert!(same.abs() < 2e-3, "{same}");
    let zero = value(loss::direction(Tensor::zeros([2, 6], &device), bv));
    assert!((zero - std::f64::consts::FRAC_PI_2).abs() < 1e-5, "{zero}");
    // Cross-entropy: logit 0.5 labelled 1: log(1 + e^-0.5); logit 0 labelled 0: log 2.
    let g = value(loss::gripper_cross_entropy(
        a.clone().narrow(1, 6, 1),
        b.clone().narrow(1, 6, 1),
    ));
    let want = ((1.0 + (-0.5f64).exp()).ln() + 2f64.ln()) / 2.0;
    assert!((g - want).abs() < 1e-5, "{g} vs {want}");
    // A large logit stays finite.
    let big = value(loss::gripper_cross_entropy(
        t2(&[200.0], 1, 1, &device),
        t2(&[0.0], 1, 1, &device),
    ));
    assert!((big - 200.0).abs() < 1e-3, "{big}");
    // Masked l2: only the labelled sample counts.
    let m = value(loss::masked_l2(
        t2(&[1.0, 1.0, 9.0, 9.0], 2, 2, &device),
        t2(&[0.0, 3.0, 0.0, 0.0], 2, 2, &device),
        t2(&[1.0, 0.0], 2, 1, &device),
    ));
    assert!((m - 5.0).abs() < 1e-5, "{m}");
    // Eq. 7: the weighted sum.
    let w = LossWeights::default();
    let terms = loss::total(&w, a, b, vec![]);
    let sum = 0.01 * value(terms.l2.clone())
        + value(terms.l1.clone())
        + 0.005 * value(terms.direction.clone())
        + 0.01 * value(terms.gripper.clone());
    assert!((value(terms.total) - sum).abs() < 1e-4);
}

#[test]
fn direction_loss_gradient_matches_finite_differences() {
    let device = Device::flex().autodiff();
    let plain = Device::flex();
    let demo = [0.3f32, -0.2, 0.5, 0.1, 0.05, -0.4];
    let x0 = [0.1f32, 0.4, -0.3, 0.2, -0.1, 0.25];
    let f = |x: &[f32]| -> f64 {
        value(loss::direction(
            t2(x, 1, 6, &plain),
            t2(&demo, 1, 6, &plain),
        ))
    };
    let x = t2(&x0, 1, 6, &device).require_grad();
    let l = loss::direction(x.clone(), t2(&demo, 1, 6, &device));
    let grads = l.backward();
    let g = floats(x.grad(&grads).unwrap());
    for i in 0..6 {
        let h = 1e-3f32;
        let (mut p, mut m) = (x0, x0);
        p[i] += h;
        m[i] -= h;
        let fd = (f(&p) - f(&m)) / (2.0 * f64::from(h));
        assert!(
            (f64::from(g[i]) - fd).abs() < 2e-3 * (1.0 + fd.abs()),
            "component {i}: autodiff {} vs finite difference {fd}",
            g[i]
        );
    }
    // At the zero vector and at exact alignment the gradient is finite.
    for x in [[0f32; 6], demo] {
        let x = t2(&x, 1, 6, &device).require_grad();
        let l = loss::direction(x.clone(), t2(&demo, 1, 6, &device));
        let g = floats(x.grad(&l.backward()).unwrap());
        assert!(g.iter().all(|v| v.is_finite()), "{g:?}");
    }
}

#[test]
fn gabor_bank_filters_are_zero_mean_and_of_fixed_norm() {
    for target in [ConvInit::Uniform.gabor_norm(), ConvInit::He.gabor_norm()] {
        let bank = gabor_bank(64, target);
        assert_eq!(bank.len(), 64 * 3 * 49);
        for f in bank.chunks(3 * 49) {
            let mean = f.iter().sum::<f32>() / f.len() as f32;
            let norm = f.iter().map(|a| a * a).sum::<f32>().sqrt();
            // The same relative tolerances as at 0.1 (1e-6 on the mean, 1e-5 on the norm).
            assert!(mean.abs() < 1e-5 * target && (norm - target).abs() < 1e-4 * target);
        }
    }
    // All 64 differ.
    let bank = gabor_bank(64, 0.1);
    for (i, a) in bank.chunks(147).enumerate() {
        for b in bank.chunks(147).skip(i + 1) {
            assert!(a.iter().zip(b).any(|(x, y)| (x - y).abs() > 1e-4));
        }
    }
}

/// One observation's inputs for `config`: a fixed pattern of colours, depths and points.
fn patterned_inputs(config: &NetworkConfig, device: &Device) -> vril_learn::policy::Inputs {
    let (w, h) = config.input_size();
    vril_learn::policy::Inputs {
        rgb: Tensor::from_data(
            TensorData::new(
                (0..3 * w * h)
                    .map(|i| ((i % 17) as f32) / 17.0 - 0.5)
                    .collect(),
                [1, 3, h, w],
            ),
            device,
        ),
        depth: Tensor::from_data(
            TensorData::new(
                (0..w * h).map(|i| ((i % 7) as f32) / 7.0).collect(),
                [1, 1, h, w],
            ),
            device,
        ),
        points: Tensor::from_data(TensorData::new(vec![0.1f32; 45], [1, 45]), device),
    }
}

#[test]
fn a_sharper_soft_argmax_finds_a_small_faint_part_the_fixed_one_averages_away() {
    // The small network's feature map (29x19) with a part 2x2 map pixels across at (x 4,
    // y 3), one ReLU unit brighter than the rest: the fixed softmax's point lies near the
    // map's centre, a gain of e^3 (the learned temperature's gamma = 3) puts it on the part.
    let device = Device::flex();
    let (h, w) = (19, 29);
    let mut v = vec![0f32; h * w];
    for (y, x) in [(3, 4), (3, 5), (4, 4), (4, 5)] {
        v[y * w + x] = 1.0;
    }
    let map = || Tensor::<4>::from_data(TensorData::new(v.clone(), [1, 1, h, w]), &device);
    let want = [
        -1.0 + 2.0 * 4.5 / (w - 1) as f32,
        -1.0 + 2.0 * 3.5 / (h - 1) as f32,
    ];
    let miss = |f: &[f32]| (f[0] - want[0]).hypot(f[1] - want[1]);
    let fixed = floats(spatial_soft_argmax(map()));
    assert_eq!(
        fixed,
        floats(spatial_soft_argmax_sharpened(
            map(),
            Some(Tensor::zeros([1], &device))
        )),
        "gamma 0 is the fixed softmax"
    );
    let sharp = floats(spatial_soft_argmax_sharpened(
        map(),
        Some(Tensor::from_data(
            TensorData::new(vec![3.0f32], [1]),
            &device,
        )),
    ));
    assert!(miss(&fixed) > 0.5, "fixed {fixed:?}, part at {want:?}");
    assert!(miss(&sharp) < 0.05, "sharpened {sharp:?}, part at {want:?}");
}

#[test]
fn a_learned_temperature_starts_as_the_fixed_softmax_and_round_trips() {
    let device = Device::flex();
    let fixed = NetworkConfig::small();
    let learned = NetworkConfig {
        learned_temperature: true,
        ..NetworkConfig::small()
    };
    let heads = AuxHead::for_task(vril_sim::tasks::TaskName::Plane);
    let inputs = || patterned_inputs(&fixed, &device);
    let a = Network::new(&fixed, &heads, 3, &device);
    let b = Network::new(&learned, &heads, 3, &device);
    assert_eq!(a.softmax_gains(), None);
    assert_eq!(b.softmax_gains(), Some(vec![1.0]));
    let out = |n: &Network| floats(n.forward(inputs()).control);
    assert_eq!(
        out(&a),
        out(&b),
        "the same weights and the same softmax at the start"
    );
    let dir = std::env::temp_dir().join(format!("vril-temperature-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("w.bpk");
    vril_learn::policy::save_weights(&b, &path).unwrap();
    let loaded =
        vril_learn::policy::load_weights(Network::new(&learned, &heads, 9, &device), &path)
            .unwrap();
    assert_eq!(loaded.softmax_gains(), Some(vec![1.0]));
    assert_eq!(out(&b), out(&loaded));
    // One per feature point: 16 for the small network, the same outputs at the start.
    let per_point = NetworkConfig {
        temperature_per_point: true,
        ..learned.clone()
    };
    let c = Network::new(&per_point, &heads, 3, &device);
    assert_eq!(c.softmax_gains(), Some(vec![1.0; per_point.conv_filters]));
    assert_eq!(out(&a), out(&c));
    std::fs::remove_dir_all(&dir).unwrap();
    // A model description from before the field reads as the fixed softmax, and one
    // without a learned temperature is written as before.
    let text = serde_json::to_string(&fixed).unwrap();
    assert!(!text.contains("learned_temperature"), "{text}");
    let back: NetworkConfig = serde_json::from_str(&text).unwrap();
    assert!(!back.learned_temperature && !back.temperature_per_point);
}

#[test]
fn same_seed_same_network_and_weights_round_trip_to_identical_outputs() {
    let device = Device::flex();
    let config = NetworkConfig::small();
    let heads = AuxHead::for_task(vril_sim::tasks::TaskName::Pushing);
    let inputs = || patterned_inputs(&config, &device);
    let a = Network::new(&config, &heads, 7, &device);
    let b = Network::new(&config, &heads, 7, &device);
    let c = Network::new(&config, &heads, 8, &device);
    let out = |n: &Network| floats(n.forward(inputs()).control);
    assert_eq!(out(&a), out(&b));
    assert_ne!(out(&a), out(&c));
    let dir = std::env::temp_dir().join(format!("vril-weights-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("w.bpk");
    vril_learn::policy::save_weights(&a, &path).unwrap();
    let bytes_a = std::fs::read(&path).unwrap();
    vril_learn::policy::save_weights(&b, &path).unwrap();
    assert_eq!(
        bytes_a,
        std::fs::read(&path).unwrap(),
        "same seed, same file bytes"
    );
    let loaded =
        vril_learn::policy::load_weights(Network::new(&config, &heads, 99, &device), &path)
            .unwrap();
    assert_eq!(out(&a), out(&loaded));
    // A corrupt file is an error naming it.
    std::fs::write(&path, b"not weights").unwrap();
    let err = vril_learn::policy::load_weights(Network::new(&config, &heads, 1, &device), &path)
        .unwrap_err()
        .to_string();
    assert!(err.contains("w.bpk"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_feature_point_maps_to_the_centre_of_its_receptive_field_in_the_observation() {
    let device = Device::flex();
    for config in [NetworkConfig::small(), NetworkConfig::paper()] {
        let (fw, fh) = config.feature_map_size();
        // One-hot maps at the map's first pixel, its last, and one in between.
        for (jx, jy) in [(0, 0), (fw - 1, fh - 1), (fw / 3, fh / 2)] {
            let mut v = vec![0f32; fw * fh];
            v[jy * fw + jx] = 80.0;
            let f = floats(spatial_soft_argmax(Tensor::from_data(
                TensorData::new(v, [1, 1, fh, fw]),
                &device,
            )));
            let (u, w) = config.feature_point_pixel(f[0], f[1]);
            // Map pixel j is the 7x7/2 layer's output j + 4 (two unpadded 5x5 layers),
            // whose window covers input pixels 2(j + 4) .. 2(j + 4) + 7; an input pixel is
            // a downsample-square block of the 160x120 frame.
            let centre = |j: usize| (2.0 * (j as f64 + 4.0) + 3.5) * config.downsample as f64;
            assert!(
                (u - centre(jx)).abs() < 1e-3 && (w - centre(jy)).abs() < 1e-3,
                "{}: map ({jx}, {jy}) -> ({u}, {w}), want ({}, {})",
                config.name,
                centre(jx),
                centre(jy)
            );
            assert!((0.0..160.0).contains(&u) && (0.0..120.0).contains(&w));
        }
    }
}

/// The mean distance (in the feature map's [-1, 1] units) that the untrained network's
/// feature points move when a bright square moves across an otherwise flat frame.
fn untrained_feature_point_shift(config: &NetworkConfig) -> f32 {
    let device = Device::flex();
    let heads = AuxHead::for_task(vril_sim::tasks::TaskName::Reaching);
    let network = Network::new(config, &heads, 3, &device);
    let (w, h) = config.input_size();
    let frame = |x0: usize| {
        let rgb: Vec<f32> = (0..3 * w * h)
            .map(|i| {
                let (x, y) = (i % w, (i / w) % h);
                if (x0..x0 + 8).contains(&x) && (h / 2 - 4..h / 2 + 4).contains(&y) {
                    1.5
                } else {
                    -0.5
                }
            })
            .collect();
        let depth = vec![0f32; w * h];
        floats(network.features(
            Tensor::from_data(TensorData::new(rgb, [1, 3, h, w]), &device),
            Tensor::from_data(TensorData::new(depth, [1, 1, h, w]), &device),
        ))
    };
    let (a, b) = (frame(w / 5), frame(3 * w / 5));
    let k = config.conv_filters;
    (0..k)
        .map(|i| ((a[i] - b[i]).powi(2) + (a[k + i] - b[k + i]).powi(2)).sqrt())
        .sum::<f32>()
        / k as f32
}

#[test]
fn he_start_lets_the_untrained_feature_points_follow_the_image() {
    // The paper's uniform [-0.01, 0.01] start shrinks the output of each of the two 5x5
    // convolutions about tenfold, so the maps reach the soft-argmax a hundred times
    // flatter than the first layer's, and the feature points hardly move whatever the
    // image shows; He's range keeps the scale, so they move well over an order of
    // magnitude more.
    let he = NetworkConfig::small();
    assert_eq!(he.conv_init, ConvInit::He);
    let mut uniform = he.clone();
    uniform.conv_init = ConvInit::Uniform;
    let (moved_he, moved_uniform) = (
        untrained_feature_point_shift(&he),
        untrained_feature_point_shift(&uniform),
    );
    assert!(
        moved_uniform > 0.0 && moved_he > 30.0 * moved_uniform,
        "a square moved across the frame moves the feature points by {moved_he} with He's start, {moved_uniform} with the uniform one"
    );
    assert_eq!(NetworkConfig::paper().conv_init, ConvInit::Uniform);
}

/// The network's own convolution (`conv_relu`, im2col and gemm with a hand-written
/// backward) against burn's `relu(conv2d(..))` with burn's autodiff: the same output and
/// the same gradients for the input, the weights and the bias, at both strides the network
/// uses, through the autodiff device training runs on.
#[test]
fn conv_relu_matches_burns_convolution_and_its_gradients() {
    use burn::tensor::activation::relu;
    use burn::tensor::module::conv2d;
    use burn::tensor::ops::ConvOptions;
    use vril_learn::policy::conv_op::conv_relu;

    let device = Device::flex().autodiff();
    for (n, c, h, w, o, k, stride) in [(3, 3, 21, 26, 5, 7, 2), (4, 6, 11, 10, 4, 5, 1)] {
        let wave = |len: usize, f: f32| -> Vec<f32> {
            (0..len).map(|i| (i as f32 * f).sin() * 0.5).collect()
        };
        let x = wave(n * c * h * w, 0.37);
        let wt = wave(o * c * k * k, 0.91);
        let b = wave(o, 1.7);
        // A loss with distinct weights per output element, so every gradient is exercised.
        let (oh, ow) = ((h - k) / stride + 1, (w - k) / stride + 1);
        let coef = Tensor::<4>::from_data(
            TensorData::new(wave(n * o * oh * ow, 0.13), [n, o, oh, ow]),
            &device,
        );
        let run = |ours: bool| {
            let xt = Tensor::<4>::from_data(TensorData::new(x.clone(), [n, c, h, w]), &device)
                .require_grad();
            let wt = Tensor::<4>::from_data(TensorData::new(wt.clone(), [o, c, k, k]), &device)
                .require_grad();
            let bt =
                Tensor::<1>::from_data(TensorData::new(b.clone(), [o]), &device).require_grad();
            let y = if ours {
                conv_relu(xt.clone(), wt.clone(), bt.clone(), stride)
            } else {
                let options = ConvOptions::new([stride, stride], [0, 0], [1, 1], 1);
                relu(conv2d(xt.clone(), wt.clone(), Some(bt.clone()), options))
            };
            let grads = (y.clone() * coef.clone()).sum().backward();
            [
                floats(y),
                floats(xt.grad(&grads).unwrap()),
                floats(wt.grad(&grads).unwrap()),
                floats(bt.grad(&grads).unwrap()),
            ]
        };
        let (ours, burns) = (run(true), run(false));
        assert!(ours[0].contains(&0.0) && ours[0].iter().any(|&v| v > 0.1));
        for (name, (a, e)) in ["output", "input grad", "weight grad", "bias grad"]
            .iter()
            .zip(ours.iter().zip(&burns))
        {
            assert_eq!(a.len(), e.len(), "{name}");
            for (i, (a, e)) in a.iter().zip(e).enumerate() {
                assert!(
                    (a - e).abs() < 1e-4 * (1.0 + e.abs()),
                    "stride {stride} {name}[{i}]: ours {a}, burn's {e}"
                );
            }
        }
    }
}
