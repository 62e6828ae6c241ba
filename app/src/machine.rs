//! What machine a benchmark ran on, printed with every figure.

use serde::Serialize;

/// Description of the host.
#[derive(Clone, Debug, Serialize)]
pub struct Machine {
    /// CPU model name.
    pub cpu: String,
    /// Logical cores available to this process.
    pub cores: usize,
    /// Total memory in GiB.
    pub memory_gib: f64,
    /// Operating system and kernel.
    pub os: String,
    /// Whether a GPU took part (sim benchmarks: never).
    pub gpu: Option<String>,
}

impl Machine {
    /// Reads the host's description (Linux `/proc`; elsewhere fields say "unknown").
    pub fn detect() -> Self {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu = cpuinfo
            .lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split(':').nth(1))
            .map_or_else(|| "unknown".to_owned(), |s| s.trim().to_owned());
        let memory_gib = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|m| {
                m.lines()
                    .find(|l| l.starts_with("MemTotal"))
                    .and_then(|l| l.split_whitespace().nth(1))
                    .and_then(|kb| kb.parse::<f64>().ok())
            })
            .map_or(0.0, |kb| (kb / 1024.0 / 1024.0 * 10.0).round() / 10.0);
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default();
        Self {
            cpu,
            cores: std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get),
            memory_gib,
            os: format!("{} {}", std::env::consts::OS, kernel.trim()),
            gpu: None,
        }
    }

    /// One line for people.
    pub fn line(&self) -> String {
        format!(
            "{} ({} cores, {} GiB, {})",
            self.cpu, self.cores, self.memory_gib, self.os
        )
    }
}
