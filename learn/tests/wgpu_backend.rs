//! burn's wgpu backend (a build with `--features wgpu`; Mesa's lavapipe where there is no
//! GPU) computes what `flex` computes: the same network from the same seed gives the same
//! outputs, and after the same Adam steps the same outputs again, so the gradients agree
//! through every layer (the convolutions are burn's `conv2d` there, vril's own on flex).
//!
//! `cargo test -p vril-learn --features wgpu --test wgpu_backend`
#![cfg(feature = "wgpu")]
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use vril_learn::policy::{AuxHead, Inputs, LossWeights, Network, NetworkConfig, loss};
use vril_sim::tasks::TaskName;

fn wave(len: usize, f: f32) -> Vec<f32> {
    (0..len).map(|i| (i as f32 * f).sin() * 0.5 + 0.5).collect()
}

fn floats(t: Tensor<2>) -> Vec<f32> {
    t.into_data().as_slice::<f32>().unwrap().to_vec()
}

/// The control and auxiliary outputs of `steps` Adam steps on one batch, each step's
/// outputs in turn, on `device`.
fn train(device: &Device, steps: usize) -> Vec<Vec<f32>> {
    let config = NetworkConfig::small();
    let heads = AuxHead::for_task(TaskName::Pushing);
    let train_device = device.clone().autodiff();
    let mut network = Network::new(&config, &heads, 7, &train_device);
    let (w, h) = config.input_size();
    let n = 4;
    let t4 = |v: Vec<f32>, c: usize| {
        Tensor::<4>::from_data(TensorData::new(v, [n, c, h, w]), &train_device)
    };
    let t2 =
        |v: Vec<f32>, k: usize| Tensor::<2>::from_data(TensorData::new(v, [n, k]), &train_device);
    let inputs = || Inputs {
        rgb: t4(wave(n * 3 * h * w, 0.013), 3),
        depth: t4(wave(n * h * w, 0.007), 1),
        points: t2(wave(n * 45, 0.3), 45),
    };
    let control = t2(wave(n * 7, 0.9), 7);
    let mut optim = AdamConfig::new().with_epsilon(1e-8).init();
    let mut seen = Vec::new();
    for _ in 0..steps {
        let out = network.forward(inputs());
        seen.push(floats(out.control.clone()));
        for a in &out.aux {
            seen.push(floats(a.clone()));
        }
        let aux = out
            .aux
            .into_iter()
            .zip(&heads)
            .map(|(p, head)| {
                let k = head.len();
                (
                    p,
                    t2(wave(n * k, 0.5), k),
                    Tensor::ones([n, 1], &train_device),
                )
            })
            .collect();
        let terms = loss::total(&LossWeights::default(), out.control, control.clone(), aux);
        let grads = GradientsParams::from_grads(terms.total.backward(), &network);
        network = optim.step(1e-3, network, grads);
    }
    let plain4 =
        |v: Vec<f32>, c: usize| Tensor::<4>::from_data(TensorData::new(v, [n, c, h, w]), device);
    let last = network.valid().forward(Inputs {
        rgb: plain4(wave(n * 3 * h * w, 0.013), 3),
        depth: plain4(wave(n * h * w, 0.007), 1),
        points: Tensor::from_data(TensorData::new(wave(n * 45, 0.3), [n, 45]), device),
    });
    seen.push(floats(last.control));
    seen
}

#[test]
fn the_wgpu_device_trains_the_network_as_flex_does() {
    let gpu = vril_learn::policy::device("wgpu").expect("a wgpu adapter (lavapipe will do)");
    let description = vril_learn::policy::device_description("wgpu").unwrap();
    let (on_flex, on_gpu) = (train(&Device::flex(), 3), train(&gpu, 3));
    assert_eq!(on_flex.len(), on_gpu.len());
    let mut worst = 0.0f32;
    for (k, (a, e)) in on_gpu.iter().zip(&on_flex).enumerate() {
        assert_eq!(a.len(), e.len(), "output {k}");
        for (x, y) in a.iter().zip(e) {
            let err = (x - y).abs() / (1e-2 + y.abs());
            worst = worst.max(err);
            assert!(
                err < 1e-3,
                "output {k} on {description}: {x}, flex {y} (relative {err})"
            );
        }
    }
    // The outputs moved with training, so the comparison saw the gradients.
    let (first, last) = (&on_flex[0], on_flex.last().unwrap());
    assert!(
        first.iter().zip(last).any(|(a, b)| (a - b).abs() > 1e-4),
        "three Adam steps changed nothing"
    );
    eprintln!("{description}: worst relative difference to flex {worst:.2e}");
}
