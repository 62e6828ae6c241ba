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
    /// The CPU's vendor, family and model numbers (`AuthenticAMD 26/2`): the model name
    /// alone ("AMD EPYC") names several generations. Absent in reports written before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpu_id: Option<String>,
    /// The vector instructions the CPU offers to kernels that choose theirs at run time
    /// (burn-flex's gemm and pulp do): its x86-64 level and the features behind it, e.g.
    /// `x86-64-v4 (avx512f avx512bw avx512dq avx512vl avx2 fma)`. Training sums in another
    /// order on another level, so its weights, and a run's success, differ between levels
    /// (results/experiments/cpu-determinism). Absent in reports written before it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub simd: Option<String>,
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
        let field = |name: &str| {
            cpuinfo
                .lines()
                .find(|l| l.split(':').next().is_some_and(|k| k.trim() == name))
                .and_then(|l| l.split(':').nth(1))
                .map(|v| v.trim().to_owned())
        };
        let cpu_id = match (field("vendor_id"), field("cpu family"), field("model")) {
            (Some(vendor), Some(family), Some(model)) => Some(format!("{vendor} {family}/{model}")),
            _ => None,
        };
        Self {
            cpu,
            cores: std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get),
            memory_gib,
            os: format!("{} {}", std::env::consts::OS, kernel.trim()),
            gpu: None,
            cpu_id,
            simd: simd_level(),
        }
    }

    /// One line for people.
    pub fn line(&self) -> String {
        let id: Vec<&str> = [self.cpu_id.as_deref(), self.simd.as_deref()]
            .into_iter()
            .flatten()
            .collect();
        let id = if id.is_empty() {
            String::new()
        } else {
            format!(" [{}]", id.join(", "))
        };
        format!(
            "{}{id} ({} cores, {} GiB, {})",
            self.cpu, self.cores, self.memory_gib, self.os
        )
    }
}

/// The x86-64 level this CPU reaches and the features that decide it, as detected at run
/// time (the way the matrix kernels detect them); `None` off x86-64.
pub fn simd_level() -> Option<String> {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::is_x86_feature_detected as has;
        let features: Vec<&str> = [
            ("avx512f", has!("avx512f")),
            ("avx512bw", has!("avx512bw")),
            ("avx512dq", has!("avx512dq")),
            ("avx512vl", has!("avx512vl")),
            ("avx2", has!("avx2")),
            ("fma", has!("fma")),
            ("sse4.2", has!("sse4.2")),
        ]
        .into_iter()
        .filter_map(|(name, on)| on.then_some(name))
        .collect();
        let all = |names: &[&str]| names.iter().all(|n| features.contains(n));
        let level = if all(&["avx512f", "avx512bw", "avx512dq", "avx512vl", "avx2", "fma"]) {
            "x86-64-v4"
        } else if all(&["avx2", "fma"]) {
            "x86-64-v3"
        } else if all(&["sse4.2"]) {
            "x86-64-v2"
        } else {
            "x86-64"
        };
        Some(format!("{level} ({})", features.join(" ")))
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        None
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_machine_written_before_the_cpu_fields_reads_and_writes_back_unchanged() {
        let old =
            r#"{"cpu":"AMD EPYC","cores":2,"memory_gib":23.5,"os":"linux 6.18.44","gpu":null}"#;
        let m: Machine = serde_json::from_str(old).expect("an old report's machine");
        assert_eq!((m.cpu_id.as_deref(), m.simd.as_deref()), (None, None));
        assert_eq!(serde_json::to_string(&m).expect("serialises"), old);
        assert_eq!(m.line(), "AMD EPYC (2 cores, 23.5 GiB, linux 6.18.44)");
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn this_machine_names_its_vector_level() {
        let m = Machine::detect();
        let simd = m.simd.clone().expect("an x86-64 CPU has a level");
        assert!(simd.starts_with("x86-64"), "{simd}");
        let avx2 = std::arch::is_x86_feature_detected!("avx2");
        assert_eq!(simd.contains("avx2"), avx2, "{simd}");
        assert!(m.line().contains(&simd), "{}", m.line());
    }
}
