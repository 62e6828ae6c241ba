//! Verdicts over many episodes, the way Table I reports success: each episode's verdict
//! ([`EpisodeResult`]), and their summary ([`summarise`]: k/n, the 95 % Wilson interval,
//! failure modes counted by the task's own names, mean length). One implementation for
//! every evaluator: `vril eval`, its shards' merge and the Python package's
//! `vril.evaluate`.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

/// Faster than this (m/s) the target still moves, or turns faster than
/// [`ACTIVE_TURN_RAD_S`]: the driver is still acting (an episode's length for a policy,
/// which runs to the time limit, is its last active tick).
pub const ACTIVE_SPEED_M_S: f64 = 0.01;
/// See [`ACTIVE_SPEED_M_S`].
pub const ACTIVE_TURN_RAD_S: f64 = 0.05;

/// Whether a tick whose applied control was `u`, with the gripper `was_closed` before and
/// `closed` after, counts as the driver acting.
pub fn is_active(u: &crate::control::Control, was_closed: bool, closed: bool) -> bool {
    u.v.norm() > ACTIVE_SPEED_M_S || u.omega.norm() > ACTIVE_TURN_RAD_S || closed != was_closed
}

/// One episode's verdict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// The initial state's seed.
    pub seed: u64,
    /// The judge's verdict.
    pub success: bool,
    /// Typical failures detected.
    pub failures: Vec<String>,
    /// What the judge measured.
    pub detail: String,
    /// Ticks until the policy last moved the gripper or changed its state.
    pub length_ticks: u32,
    /// The episode file, when recorded.
    pub file: Option<String>,
}

/// Success over a set of episodes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalSummary {
    /// Episodes judged.
    pub episodes: u64,
    /// Successes.
    pub successes: u64,
    /// `successes / episodes`.
    pub success_rate: f64,
    /// The 95 % Wilson score interval of the rate.
    pub wilson_95: [f64; 2],
    /// Failure modes counted.
    pub failure_modes: BTreeMap<String, u64>,
    /// Failed episodes whose judge named no typical failure.
    pub unexplained_failures: u64,
    /// Mean episode length (10 Hz ticks).
    pub mean_length_ticks: f64,
}

/// The 95 % Wilson score interval of `k` successes in `n` trials.
pub fn wilson_95(k: u64, n: u64) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z / denom * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    [(centre - half).max(0.0), (centre + half).min(1.0)]
}

/// The summary of `results`.
pub fn summarise(results: &[EpisodeResult]) -> EvalSummary {
    let n = results.len() as u64;
    let k = results.iter().filter(|r| r.success).count() as u64;
    let mut failure_modes = BTreeMap::new();
    let mut unexplained = 0;
    for r in results.iter().filter(|r| !r.success) {
        if r.failures.is_empty() {
            unexplained += 1;
        }
        for f in &r.failures {
            *failure_modes.entry(f.clone()).or_insert(0) += 1;
        }
    }
    EvalSummary {
        episodes: n,
        successes: k,
        success_rate: if n == 0 { 0.0 } else { k as f64 / n as f64 },
        wilson_95: wilson_95(k, n),
        failure_modes,
        unexplained_failures: unexplained,
        mean_length_ticks: if n == 0 {
            0.0
        } else {
            results
                .iter()
                .map(|r| f64::from(r.length_ticks))
                .sum::<f64>()
                / n as f64
        },
    }
}
