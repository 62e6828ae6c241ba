//! What machine a benchmark ran on, printed with every figure.

use serde::{Deserialize, Serialize};

/// Description of the host.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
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

/// CPU time (clock ticks) of each thread of this process, by thread id, from
/// `/proc/self/task/*/stat`; `None` where that is not readable (not Linux).
pub fn thread_cpu_ticks() -> Option<Vec<(u64, u64)>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir("/proc/self/task").ok()? {
        let Ok(entry) = entry else { continue };
        let Some(tid) = entry
            .file_name()
            .to_str()
            .and_then(|s| s.parse::<u64>().ok())
        else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(entry.path().join("stat")) else {
            continue;
        };
        // Fields after the command name (which may hold spaces, inside parentheses):
        // state is field 3, utime 14, stime 15.
        let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
            continue;
        };
        let fields: Vec<&str> = rest.split_whitespace().collect();
        let ticks = |i: usize| fields.get(i).and_then(|f| f.parse::<u64>().ok());
        if let (Some(user), Some(system)) = (ticks(11), ticks(12)) {
            out.push((tid, user + system));
        }
    }
    Some(out)
}

/// Busy threads between two [`thread_cpu_ticks`] samples: threads whose CPU time grew
/// (threads started in between count if they used any), and the CPU seconds they used
/// together (at the usual 100 ticks per second).
pub fn busy_threads(before: &[(u64, u64)], after: &[(u64, u64)]) -> (usize, f64) {
    let mut busy = 0;
    let mut ticks = 0;
    for &(tid, t1) in after {
        let t0 = before
            .iter()
            .find(|(id, _)| *id == tid)
            .map_or(0, |&(_, t)| t);
        if t1 > t0 {
            busy += 1;
            ticks += t1 - t0;
        }
    }
    (busy, ticks as f64 / 100.0)
}
