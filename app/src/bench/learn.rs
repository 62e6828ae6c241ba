//! `vril bench learn`: the policy network's training step (Adam, batch 64) and batch-1
//! inference for both configurations on a compiled backend (`flex` on the CPU by
//! default), and the PyTorch peer (`scripts/bench/torch_policy_ref.py`) in the same
//! invocation when `torch` imports.

use anyhow::Context;
use serde::Serialize;
use vril_learn::bench::time_network;
use vril_learn::policy::{NetworkConfig, device_description};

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

/// Runs `vril bench learn` on the device named `device` (see [`vril_learn::policy::device`]).
pub fn learn(steps: usize, with_torch: bool, device: &str) -> anyhow::Result<LearnBench> {
    let backend = device_description(device)?;
    let device = vril_learn::policy::device(device)?;
    let mut configs = Vec::new();
    let mut torch_missing = None;
    for config in [NetworkConfig::paper(), NetworkConfig::small()] {
        let t = time_network(&config, steps, &device)?;
        let (parameters, train_step_s, infer_ms) = (t.parameters, t.train_step_s, t.infer_ms);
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
        backend,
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
