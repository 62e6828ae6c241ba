//! `vril bench record`: how fast demonstrations are written (render + encode + write)
//! and read back (decode into checked observations, one core), and how big they are.

use std::time::Instant;

use serde::Serialize;
use vril_render::{Gpu, GpuConfig};
use vril_sim::tasks::{Split, TaskName};

use crate::demo::{DemoConfig, record_one};
use crate::machine::Machine;

/// Result of `vril bench record`.
#[derive(Clone, Debug, Serialize)]
pub struct RecordBench {
    /// Task recorded.
    pub task: String,
    /// Episodes recorded.
    pub episodes: u64,
    /// Samples (10 Hz ticks) recorded.
    pub samples: u64,
    /// Samples written per second: rendering, encoding and writing, the physics and
    /// the scripted operator's time (measured separately) taken out.
    pub write_samples_per_s: f64,
    /// Samples recorded per second end to end (physics included).
    pub record_samples_per_s: f64,
    /// Samples read per second on one core: files decoded into checked observations,
    /// controls and labels.
    pub read_samples_per_s: f64,
    /// Bytes of episode files per minute of demonstration.
    pub bytes_per_demo_minute: f64,
    /// The graphics adapter that rendered.
    pub adapter: String,
    /// The machine.
    pub machine: Machine,
}

/// Records `episodes` scripted demonstrations of `task` into a temporary directory,
/// reads them back, and times both.
pub fn record(task: TaskName, episodes: u64) -> anyhow::Result<RecordBench> {
    let dir = std::env::temp_dir().join(format!("vril-bench-record-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let config = DemoConfig {
        task,
        split: Split::Train,
        first_seed: 0,
        episodes,
        out: dir.clone(),
        jobs: 1,
        shard: crate::episodes::Shard::ALL,
        noise: true,
        keep_failures: true,
        hd_camera: false,
        disturbance_m: 0.0,
        disturbance_scope: vril_sim::operator::DisturbanceScope::Everywhere,
        rerun: None,
    };
    let gpu = Gpu::new(&GpuConfig::default())?;
    let t0 = Instant::now();
    let mut paths = Vec::new();
    for seed in 0..episodes {
        paths.push(record_one(&gpu, &config, seed, &dir)?.0);
    }
    let record_s = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    for seed in 0..episodes {
        vril_sim::operator::demonstrate(task, Split::Train, seed)?;
    }
    let physics_s = t1.elapsed().as_secs_f64();
    let bytes: u64 = paths
        .iter()
        .map(|p| std::fs::metadata(p).map(|m| m.len()))
        .sum::<Result<u64, _>>()?;
    let t2 = Instant::now();
    let mut samples = 0u64;
    for p in &paths {
        samples += vril_learn::episode::read_episode(p)?.samples.len() as u64;
    }
    let read_s = t2.elapsed().as_secs_f64();
    let _ = std::fs::remove_dir_all(&dir);
    let minutes = samples as f64 * 0.1 / 60.0;
    Ok(RecordBench {
        task: task.as_str().to_owned(),
        episodes,
        samples,
        write_samples_per_s: samples as f64 / (record_s - physics_s).max(1e-9),
        record_samples_per_s: samples as f64 / record_s,
        read_samples_per_s: samples as f64 / read_s,
        bytes_per_demo_minute: bytes as f64 / minutes.max(1e-9),
        adapter: gpu.adapter_line(),
        machine: Machine::detect(),
    })
}

impl RecordBench {
    /// The human-readable report.
    pub fn report(&self) -> String {
        format!(
            "vril bench record — {} x {} ({} samples), 160x120 RGB-D + labels, zstd MCAP\nmachine: {}\nadapter: {}\nwrite {:.0} samples/s (render + encode + write; {:.0} samples/s with physics)\nread  {:.0} samples/s (one core, decoded and checked)\nsize  {:.1} MB per demonstration minute\n",
            self.episodes,
            self.task,
            self.samples,
            self.machine.line(),
            self.adapter,
            self.write_samples_per_s,
            self.record_samples_per_s,
            self.read_samples_per_s,
            self.bytes_per_demo_minute / 1e6
        )
    }
}
