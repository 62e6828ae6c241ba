//! What the command line's subcommands share: printing a result, the flags' common
//! checks, writing a report.

use std::io::Write;

use anyhow::Context;

/// Prints a command's result: pretty JSON with `--json`, else the readable report
/// followed by one line of JSON. Written with error handling: a closed pipe is an
/// error, not a panic.
pub fn print_result(
    json: bool,
    report: &str,
    result: &impl serde::Serialize,
) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    if json {
        writeln!(out, "{}", serde_json::to_string_pretty(result)?)?;
    } else {
        write!(out, "{report}")?;
        writeln!(out, "{}", serde_json::to_string(result)?)?;
    }
    Ok(())
}

/// `--split`: `train` or `test`.
pub fn parse_split(split: &str) -> anyhow::Result<vril_sim::tasks::Split> {
    match split {
        "train" => Ok(vril_sim::tasks::Split::Train),
        "test" => Ok(vril_sim::tasks::Split::Test),
        other => anyhow::bail!("--split must be train or test, got {other:?}"),
    }
}

/// `--history-dropout`, a share.
pub fn history_dropout(share: f64) -> anyhow::Result<f64> {
    if !(0.0..=1.0).contains(&share) {
        anyhow::bail!("--history-dropout must be a share in [0, 1], got {share}");
    }
    Ok(share)
}

/// `--image-shift`, in pixels of `network`'s input frame: at most a quarter of its
/// shorter side.
pub fn image_shift(
    px: usize,
    network: &vril_learn::policy::NetworkConfig,
) -> anyhow::Result<usize> {
    if px > network.max_image_shift_px() {
        let (w, h) = network.input_size();
        anyhow::bail!(
            "--image-shift {px}: the {} network's input is {w}x{h}, so the shift may be at \
             most {} pixels (a quarter of its shorter side)",
            network.name,
            network.max_image_shift_px()
        );
    }
    Ok(px)
}

/// `--learned-temperature [one|per-point]` as `(learned, per point)`.
pub fn learned_temperature(flag: Option<&str>) -> anyhow::Result<(bool, bool)> {
    match flag {
        None => Ok((false, false)),
        Some("one") => Ok((true, false)),
        Some("per-point") => Ok((true, true)),
        Some(other) => {
            anyhow::bail!("--learned-temperature {other:?}: use one (the flag alone) or per-point")
        }
    }
}

/// `--ema-decay` and `--history-noise` against the ranges `TrainConfig` accepts, naming
/// the flag (training would refuse them too, but by the field's name).
pub fn check_average_and_noise(ema_decay: f64, history_noise: f64) -> anyhow::Result<()> {
    use vril_learn::train::{EMA_DECAY_RANGE, HISTORY_NOISE_RANGE_M};
    if !EMA_DECAY_RANGE.contains(&ema_decay) {
        anyhow::bail!("--ema-decay must be in [0, 1), got {ema_decay}");
    }
    if !HISTORY_NOISE_RANGE_M.contains(&history_noise) {
        anyhow::bail!("--history-noise must be in [0, 1) m, got {history_noise}");
    }
    Ok(())
}

/// `--jobs`: the number given, else the number of cores; 1 to 256.
pub fn default_jobs(jobs: Option<usize>) -> anyhow::Result<usize> {
    let jobs = jobs.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    if !(1..=256).contains(&jobs) {
        anyhow::bail!("--jobs must be between 1 and 256, got {jobs}");
    }
    Ok(jobs)
}

/// Writes an evaluation report as JSON to `path`, when given (atomically).
pub fn write_report(
    path: Option<&std::path::Path>,
    report: &crate::eval::EvalReport,
) -> anyhow::Result<()> {
    if let Some(p) = path {
        let json = serde_json::to_vec_pretty(report)?;
        vril_learn::policy::write_atomically(p, &json)
            .with_context(|| format!("writing the report {}", p.display()))?;
    }
    Ok(())
}
