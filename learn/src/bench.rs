//! Timing of the policy network on the compiled backend, shared by `vril bench learn` and
//! the `bench_network` example (which builds this crate alone, so its backend features
//! can be switched: `cargo run -p vril-learn --example bench_network --no-default-features`
//! times `flex` without the AVX-512 kernels).

use std::time::Instant;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vril_sim::tasks::TaskName;

use crate::LearnError;
use crate::policy::{AuxHead, Inputs, LossWeights, Network, NetworkConfig, loss};

/// The `flex` backend, the features it was compiled with, and whether this CPU runs the
/// AVX-512 kernels (`x86-v4` only adds them; the gemm picks AVX2 at run time where the
/// CPU lacks AVX-512).
pub fn flex_description() -> String {
    let features = if cfg!(feature = "avx512") {
        "simd, rayon, x86-v4"
    } else {
        "simd, rayon"
    };
    #[cfg(target_arch = "x86_64")]
    let cpu = if std::is_x86_feature_detected!("avx512f") {
        "AVX-512"
    } else if std::is_x86_feature_detected!("fma") {
        "AVX2+FMA"
    } else {
        "SSE"
    };
    #[cfg(not(target_arch = "x86_64"))]
    let cpu = std::env::consts::ARCH;
    format!(
        "burn 0.22.1 flex ({features}); convolutions: vril's im2col + gemm 0.19 ({cpu} kernels on this CPU)"
    )
}

/// One configuration's figures.
#[derive(Clone, Debug, serde::Serialize)]
pub struct NetworkTiming {
    /// `paper` or `small`.
    pub config: String,
    /// Parameters.
    pub parameters: usize,
    /// Median seconds of one Adam step at batch 64.
    pub train_step_s: f64,
    /// Median milliseconds of one batch-1 forward pass.
    pub infer_ms: f64,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn random(rng: &mut Pcg64Mcg, n: usize) -> Vec<f32> {
    (0..n).map(|_| rng.random_range(0.0..1.0)).collect()
}

fn inputs(rng: &mut Pcg64Mcg, config: &NetworkConfig, n: usize, device: &Device) -> Inputs {
    let (w, h) = config.input_size();
    Inputs {
        rgb: Tensor::from_data(
            TensorData::new(random(rng, n * 3 * w * h), [n, 3, h, w]),
            device,
        ),
        depth: Tensor::from_data(
            TensorData::new(random(rng, n * w * h), [n, 1, h, w]),
            device,
        ),
        points: Tensor::from_data(TensorData::new(random(rng, n * 45), [n, 45]), device),
    }
}

/// Times one configuration on `device`: `steps` Adam steps at batch 64 (after one
/// warm-up) and 30 batch-1 inferences (after 3), each waited for on the device.
pub fn time_network(
    config: &NetworkConfig,
    steps: usize,
    device: &Device,
) -> Result<NetworkTiming, LearnError> {
    // The peer's heads: p_t, p_T and an object position (9 + 9 + 3).
    let heads = AuxHead::for_task(TaskName::Pushing);
    let train_device = device.clone().autodiff();
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let mut network = Network::new(config, &heads, 0, &train_device);
    let parameters = network.num_params();
    let mut optim = AdamConfig::new().with_epsilon(1e-8).init();
    let weights = LossWeights::default();
    let b = 64;
    let batch_inputs = inputs(&mut rng, config, b, &train_device);
    let control = Tensor::<2>::from_data(
        TensorData::new(random(&mut rng, b * 7), [b, 7]),
        &train_device,
    );
    let labels: Vec<(Tensor<2>, Tensor<2>)> = heads
        .iter()
        .map(|h| {
            let n = h.len();
            (
                Tensor::from_data(
                    TensorData::new(random(&mut rng, b * n), [b, n]),
                    &train_device,
                ),
                Tensor::ones([b, 1], &train_device),
            )
        })
        .collect();
    let mut times = Vec::new();
    for i in 0..=steps {
        let t = Instant::now();
        let out = network.forward(batch_inputs.clone());
        let aux = out
            .aux
            .into_iter()
            .zip(&labels)
            .map(|(p, (l, m))| (p, l.clone(), m.clone()))
            .collect();
        let terms = loss::total(&weights, out.control, control.clone(), aux);
        let grads = GradientsParams::from_grads(terms.total.backward(), &network);
        network = optim.step(1e-3, network, grads);
        // Wait for the step's result before stopping the clock.
        let _ = network.clone().valid();
        train_device
            .sync()
            .map_err(|e| LearnError::Config(format!("the device failed a training step: {e:?}")))?;
        let elapsed = t.elapsed().as_secs_f64();
        if i > 0 {
            times.push(elapsed);
        }
    }
    let train_step = median(times);
    let model = network.valid();
    let one = inputs(&mut rng, config, 1, device);
    let mut inf = Vec::new();
    for i in 0..33 {
        let t = Instant::now();
        let out = model.forward(one.clone());
        let _ = out.control.into_data();
        if i >= 3 {
            inf.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    Ok(NetworkTiming {
        config: config.name.clone(),
        parameters,
        train_step_s: train_step,
        infer_ms: median(inf),
    })
}
