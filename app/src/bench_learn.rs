//! `vril bench learn`: the policy network's training step (Adam, batch 64) and batch-1
//! inference for both configurations on the compiled CPU backend, and the PyTorch peer
//! (`scripts/bench/torch_policy_ref.py`) in the same invocation when `torch` imports.

use std::time::Instant;

use anyhow::Context;
use burn::module::Module;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::{Device, Tensor, TensorData};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use serde::Serialize;
use vril_learn::policy::{AuxHead, Inputs, LossWeights, Network, NetworkConfig, loss};
use vril_sim::tasks::TaskName;

/// One configuration's figures.
#[derive(Clone, Debug, Serialize)]
pub struct ConfigFigures {
    /// `paper` or `small`.
    pub config: String,
    /// Parameters.
    pub parameters: usize,
    /// Median seconds of one Adam step at batch 64.
    pub train_step_s: f64,
    /// Training samples a second.
    pub train_samples_per_s: f64,
    /// Median milliseconds of one batch-1 forward pass.
    pub infer_ms: f64,
    /// The PyTorch peer's figures, when it ran.
    pub torch: Option<serde_json::Value>,
    /// vril / PyTorch for the training step.
    pub train_ratio: Option<f64>,
    /// vril / PyTorch for inference.
    pub infer_ratio: Option<f64>,
}

/// The benchmark's result.
#[derive(Clone, Debug, Serialize)]
pub struct LearnBench {
    /// The backend measured and its compiled features.
    pub backend: String,
    /// Timed training steps per configuration (after one warm-up).
    pub steps: usize,
    /// Per configuration.
    pub configs: Vec<ConfigFigures>,
    /// `paper` training step (s).
    pub train_step_paper_s: f64,
    /// `small` training step (s).
    pub train_step_small_s: f64,
    /// `paper` batch-1 inference (ms).
    pub infer_paper_ms: f64,
    /// `small` batch-1 inference (ms).
    pub infer_small_ms: f64,
    /// The PyTorch peer's `paper` training step (s), when it ran.
    pub torch_train_step_paper_s: Option<f64>,
    /// The PyTorch peer's `paper` inference (ms), when it ran.
    pub torch_infer_paper_ms: Option<f64>,
    /// Why the peer did not run, if it did not.
    pub torch_missing: Option<String>,
    /// Where it ran.
    pub machine: crate::machine::Machine,
}

impl LearnBench {
    /// A readable report.
    pub fn report(&self) -> String {
        let mut s = format!(
            "policy network on {} ({} timed steps each)\n{:<8} {:>10} {:>14} {:>12} {:>12} {:>14} {:>12}\n",
            self.backend,
            self.steps,
            "config",
            "params",
            "train b64 (s)",
            "samples/s",
            "infer (ms)",
            "train x torch",
            "infer x torch"
        );
        let r = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.2}x"));
        for c in &self.configs {
            s += &format!(
                "{:<8} {:>10} {:>14.3} {:>12.1} {:>12.2} {:>14} {:>12}\n",
                c.config,
                c.parameters,
                c.train_step_s,
                c.train_samples_per_s,
                c.infer_ms,
                r(c.train_ratio),
                r(c.infer_ratio)
            );
        }
        if let Some(why) = &self.torch_missing {
            s += &format!("PyTorch peer not run: {why}\n");
        }
        s += &format!("machine: {}\n", self.machine.line());
        s
    }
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

/// Times one configuration: `steps` Adam steps at batch 64 (after one warm-up) and 30
/// batch-1 inferences (after 3).
pub fn time_config(config: &NetworkConfig, steps: usize) -> (usize, f64, f64) {
    // The peer's heads: p_t, p_T and an object position (9 + 9 + 3).
    let heads = AuxHead::for_task(TaskName::Pushing);
    let device = Device::flex();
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
        let elapsed = t.elapsed().as_secs_f64();
        if i > 0 {
            times.push(elapsed);
        }
    }
    let train_step = median(times);
    let model = network.valid();
    let one = inputs(&mut rng, config, 1, &device);
    let mut inf = Vec::new();
    for i in 0..33 {
        let t = Instant::now();
        let out = model.forward(one.clone());
        let _ = out.control.into_data();
        if i >= 3 {
            inf.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    (parameters, train_step, median(inf))
}

fn torch_peer(config: &str) -> Result<serde_json::Value, String> {
    let python = std::env::var("VRIL_TORCH_PYTHON").unwrap_or_else(|_| "python3".into());
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scripts/bench/torch_policy_ref.py"
    );
    let threads = std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get);
    let out = std::process::Command::new(&python)
        .args([
            script,
            "--config",
            config,
            "--threads",
            &threads.to_string(),
        ])
        .output()
        .map_err(|e| format!("{python}: {e}"))?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        let last = err.lines().last().unwrap_or("failed");
        return Err(format!(
            "{python} {script}: {last} (set VRIL_TORCH_PYTHON to a Python with torch)"
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    serde_json::from_str(text.lines().last().unwrap_or(""))
        .map_err(|e| format!("the peer printed no JSON line: {e}"))
}

/// Runs `vril bench learn`.
pub fn learn(steps: usize, with_torch: bool) -> anyhow::Result<LearnBench> {
    let mut configs = Vec::new();
    let mut torch_missing = None;
    for config in [NetworkConfig::paper(), NetworkConfig::small()] {
        let (parameters, train_step_s, infer_ms) = time_config(&config, steps);
        let torch = if with_torch && torch_missing.is_none() {
            match torch_peer(&config.name) {
                Ok(v) => Some(v),
                Err(e) => {
                    torch_missing = Some(e);
                    None
                }
            }
        } else {
            None
        };
        let peer = |key: &str| {
            torch
                .as_ref()
                .and_then(|t| t.get(key))
                .and_then(serde_json::Value::as_f64)
        };
        configs.push(ConfigFigures {
            config: config.name.clone(),
            parameters,
            train_step_s,
            train_samples_per_s: 64.0 / train_step_s,
            infer_ms,
            train_ratio: peer("train_step_b64_s").map(|t| train_step_s / t),
            infer_ratio: peer("infer_b1_ms").map(|t| infer_ms / t),
            torch,
        });
    }
    if !with_torch {
        torch_missing = Some("--no-torch".into());
    }
    let by = |name: &str| {
        configs
            .iter()
            .find(|c| c.config == name)
            .context("a configuration was not timed")
    };
    let (paper, small) = (by("paper")?, by("small")?);
    let peer = |key: &str| {
        paper
            .torch
            .as_ref()
            .and_then(|t| t.get(key))
            .and_then(serde_json::Value::as_f64)
    };
    Ok(LearnBench {
        backend: "burn 0.22.1 flex (simd, rayon, x86-v4)".into(),
        steps,
        train_step_paper_s: paper.train_step_s,
        train_step_small_s: small.train_step_s,
        infer_paper_ms: paper.infer_ms,
        infer_small_ms: small.infer_ms,
        torch_train_step_paper_s: peer("train_step_b64_s"),
        torch_infer_paper_ms: peer("infer_b1_ms"),
        torch_missing,
        machine: crate::machine::Machine::detect(),
        configs,
    })
}
