//! Past one machine, against a real Slurm: a one-node cluster (munge, slurmctld, slurmd;
//! `scripts/slurm-test-cluster`, configured in a private directory) runs `vril eval
//! --shard slurm` as a job array, and `vril eval merge` of the array's reports is the
//! report one machine gives.

#![allow(clippy::expect_used, clippy::unwrap_used)] // a test fails loudly

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

/// The cluster this test started; stopped (by pid file) when dropped.
struct Cluster {
    dir: PathBuf,
    conf: String,
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/slurm-test-cluster")
}

impl Cluster {
    fn start(dir: &Path) -> Self {
        let out = Command::new(script())
            .arg("start")
            .arg(dir)
            .output()
            .expect("running scripts/slurm-test-cluster");
        assert!(
            out.status.success(),
            "the test cluster did not start (scripts/test installs Slurm and munge; the \
             daemons need root): {}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
        Self {
            dir: dir.to_owned(),
            conf: String::from_utf8_lossy(&out.stdout).trim().to_owned(),
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new(script()).arg("stop").arg(&self.dir).status();
    }
}

#[test]
fn a_sharded_evaluation_run_as_a_slurm_job_array_merges_into_one_machines_report() {
    let dir = common::temp_dir("slurm", "eval");
    std::fs::create_dir_all(&dir).unwrap();
    let cluster = Cluster::start(&dir.join("cluster"));
    let vril = env!("CARGO_BIN_EXE_vril");
    let single = dir.join("single.json");
    let eval = [
        "eval",
        "--model",
        "scripted",
        "--task",
        "reaching",
        "--episodes",
        "6",
    ];
    let out = common::vril()
        .args(eval)
        .args(["--jobs", "1", "--report"])
        .arg(&single)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // One sbatch line: three array elements, each its own shard.
    let reports = dir.join("shards");
    std::fs::create_dir_all(&reports).unwrap();
    let wrap = format!(
        "{vril} {} --jobs 1 --shard slurm --report {}/r-$SLURM_ARRAY_TASK_ID.json",
        eval.join(" "),
        reports.display()
    );
    let out = Command::new("sbatch")
        .args(["--parsable", "--wait", "--array=0-2"])
        .arg(format!("--output={}/eval-%a.log", reports.display()))
        .args(["--wrap", &wrap])
        .env("SLURM_CONF", &cluster.conf)
        .output()
        .expect("running sbatch");
    let logs: String = (0..3)
        .map(|k| std::fs::read_to_string(reports.join(format!("eval-{k}.log"))).unwrap_or_default())
        .collect();
    assert!(
        out.status.success(),
        "the job array failed: {}{}\n{logs}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let merged = dir.join("merged.json");
    let mut merge = common::vril();
    merge.args(["eval", "merge", "--report"]).arg(&merged);
    for k in 0..3 {
        let r = reports.join(format!("r-{k}.json"));
        assert_eq!(
            common::read_json(&r)["shards"][0]["index"],
            k,
            "{}",
            r.display()
        );
        merge.arg(r);
    }
    let out = merge.output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (one, many) = (common::read_json(&single), common::read_json(&merged));
    assert_eq!(
        many["results"], one["results"],
        "the same verdicts, seed for seed"
    );
    assert_eq!(many["summary"], one["summary"]);
    assert_eq!(many["complete"], true);
    drop(cluster);
    let _ = std::fs::remove_dir_all(&dir);
}
