//! Past one machine, against a real Slurm: a one-node cluster (munge, slurmctld, slurmd;
//! `scripts/slurm-test-cluster`, configured in a private directory) runs `vril eval
//! --shard slurm` and `vril demo --shard slurm` as job arrays: `vril eval merge` of the
//! array's reports is the report one machine gives, and `vril dataset merge` of the
//! array's directories the dataset one machine records, byte for byte; and `vril
//! reproduce --slurm` submits a small reproduction whose table, datasets, models and
//! verdicts are one machine's, and which, with an evaluation shard cancelled mid-run,
//! writes no report until it is submitted again, when only the unfinished shard runs.
//! The jobs that run the network ask for the node's one (book-kept) GPU. One test
//! starts one cluster (two at once would share Slurm's ports).

#![allow(clippy::expect_used, clippy::unwrap_used)] // a test fails loudly

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::succeed;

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

/// Runs `command` (with `$SLURM_ARRAY_TASK_ID` in it) as an array of `n` elements, each
/// logging to `logs/NAME-K.log`, and waits for it; panics with the logs on failure.
fn run_array(cluster: &Cluster, n: u32, name: &str, logs: &Path, command: &str) {
    std::fs::create_dir_all(logs).unwrap();
    let out = Command::new("sbatch")
        .args(["--parsable", "--wait"])
        .arg(format!("--array=0-{}", n - 1))
        .arg(format!("--output={}/{name}-%a.log", logs.display()))
        .args(["--wrap", command])
        .env("SLURM_CONF", &cluster.conf)
        .output()
        .expect("running sbatch");
    let logs: String = (0..n)
        .map(|k| std::fs::read_to_string(logs.join(format!("{name}-{k}.log"))).unwrap_or_default())
        .collect();
    assert!(
        out.status.success(),
        "the {name} job array failed: {}{}\n{logs}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn sharded_evaluations_and_demonstrations_run_as_slurm_job_arrays_equal_one_machines() {
    let dir = common::temp_dir("slurm", "arrays");
    std::fs::create_dir_all(&dir).unwrap();
    let cluster = Cluster::start(&dir.join("cluster"));
    an_evaluation_array_merges_into_one_machines_report(&cluster, &dir.join("eval"));
    a_demonstration_array_merges_into_one_machines_dataset(&cluster, &dir.join("demo"));
    a_reproduction_submitted_to_slurm_equals_one_machines_and_survives_a_cancelled_shard(
        &cluster,
        &dir.join("rep"),
    );
    drop(cluster);
    let _ = std::fs::remove_dir_all(&dir);
}

fn an_evaluation_array_merges_into_one_machines_report(cluster: &Cluster, dir: &Path) {
    std::fs::create_dir_all(dir).unwrap();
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
    succeed(
        common::vril()
            .args(eval)
            .args(["--jobs", "1", "--report"])
            .arg(&single),
    );
    // One sbatch line: three array elements, each its own shard.
    let reports = dir.join("shards");
    std::fs::create_dir_all(&reports).unwrap();
    let wrap = format!(
        "{vril} {} --jobs 1 --shard slurm --report {}/r-$SLURM_ARRAY_TASK_ID.json",
        eval.join(" "),
        reports.display()
    );
    run_array(cluster, 3, "eval", &reports, &wrap);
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
}

/// Waits until the cluster has no job left (queued or running).
fn wait_for_queue(cluster: &Cluster) {
    for _ in 0..1200 {
        let out = Command::new("squeue")
            .args(["--noheader", "--format=%i %T"])
            .env("SLURM_CONF", &cluster.conf)
            .output()
            .expect("running squeue");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        if String::from_utf8_lossy(&out.stdout).trim().is_empty() {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(500));
    }
    panic!("the cluster's jobs did not finish within 10 minutes");
}

/// The small reproduction both ways: two tasks, two demonstrations, two training steps,
/// six test episodes.
const SMALL_REPRODUCTION: [&str; 16] = [
    "reproduce",
    "table1",
    "--task",
    "reaching",
    "--task",
    "grasping",
    "--max-demos",
    "2",
    "--steps",
    "2",
    "--select-every",
    "2",
    "--select-episodes",
    "1",
    "--episodes",
    "6",
];

/// What a row must have the same on one machine and on the cluster (its bookkeeping,
/// the machine, the command and the minutes, differs).
fn row_result(row: &serde_json::Value) -> serde_json::Value {
    let keys = [
        "successes",
        "episodes",
        "success_rate",
        "failure_modes",
        "unexplained_failures",
        "test_mean_length_ticks",
        "chosen_step",
        "candidates",
        "demos",
        "demo_minutes",
        "demo_mean_length_ticks",
    ];
    keys.iter()
        .map(|k| ((*k).to_owned(), row[*k].clone()))
        .collect::<serde_json::Map<_, _>>()
        .into()
}

fn a_reproduction_submitted_to_slurm_equals_one_machines_and_survives_a_cancelled_shard(
    cluster: &Cluster,
    dir: &Path,
) {
    // One machine.
    let one = dir.join("one");
    let started = std::time::Instant::now();
    succeed(
        common::vril()
            .args(SMALL_REPRODUCTION)
            .arg("--out")
            .arg(&one),
    );
    let one_machine_s = started.elapsed().as_secs_f64();
    // The cluster: one command submits it all.
    let on_slurm = dir.join("slurm");
    let submit = || {
        let out = succeed(
            common::vril()
                .args(SMALL_REPRODUCTION)
                .args([
                    "--slurm",
                    "--demo-shards",
                    "2",
                    "--eval-shards",
                    "2",
                    "--gres",
                    "gpu:1",
                    "--json",
                    "--out",
                ])
                .arg(&on_slurm)
                .env("SLURM_CONF", &cluster.conf),
        );
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let names = |s: &serde_json::Value| -> Vec<String> {
        s["jobs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|j| j[0].as_str().unwrap().to_owned())
            .collect()
    };
    let started = std::time::Instant::now();
    let first = submit();
    assert_eq!(
        names(&first),
        [
            "demo-reaching",
            "choose-reaching",
            "eval-reaching",
            "row-reaching",
            "demo-grasping",
            "choose-grasping",
            "eval-grasping",
            "row-grasping",
            "report"
        ],
        "{first}"
    );
    wait_for_queue(cluster);
    let cluster_s = started.elapsed().as_secs_f64();
    eprintln!(
        "the small reproduction: {one_machine_s:.1} s on one machine, {cluster_s:.1} s on the \
         one-node test cluster"
    );
    let row_dir = |base: &Path, task: &str| base.join("table1").join(task);
    let logs = |task: &str| -> String {
        [
            "slurm-demo-0.log",
            "slurm-choose.log",
            "slurm-eval-0.log",
            "slurm-row.log",
        ]
        .iter()
        .map(|l| std::fs::read_to_string(row_dir(&on_slurm, task).join(l)).unwrap_or_default())
        .collect()
    };
    let table = on_slurm.join("table1.json");
    assert!(
        table.exists(),
        "no table after the jobs; logs:\n{}",
        logs("reaching")
    );
    let (a, b) = (
        common::read_json(&one.join("table1.json")),
        common::read_json(&table),
    );
    for task in ["reaching", "grasping"] {
        assert_eq!(
            row_result(&b[task]),
            row_result(&a[task]),
            "{task}: the same row"
        );
        // The same datasets byte for byte (the merged shards), the same model, the same
        // verdicts.
        let (x, y) = (row_dir(&one, task), row_dir(&on_slurm, task));
        assert!(
            files(&x.join("demos")) == files(&y.join("demos")),
            "{task}: the datasets differ"
        );
        // The same weights; the description names where the datasets were.
        assert!(
            std::fs::read(x.join("model/weights.bpk")).unwrap()
                == std::fs::read(y.join("model/weights.bpk")).unwrap(),
            "{task}: the models' weights differ"
        );
        let (mx, my) = (
            common::read_json(&x.join("model/policy.json")),
            common::read_json(&y.join("model/policy.json")),
        );
        for key in ["steps", "validation_loss", "normalizer"] {
            assert_eq!(my[key], mx[key], "{task}: the models' {key} differ");
        }
        let (rx, ry) = (
            common::read_json(&x.join("report.json")),
            common::read_json(&y.join("report.json")),
        );
        assert_eq!(ry["results"], rx["results"], "{task}: the verdicts differ");
        assert!(y.join("demo-shards/shard-1/shard.json").exists());
    }
    // A fault: the reaching row evaluated again, its second evaluation shard cancelled
    // mid-run. The shards ask for the node's one GPU (`--gres gpu:1`), so they run one
    // after the other: once the first shard's report is written and the second runs,
    // the array is cancelled.
    let reaching = row_dir(&on_slurm, "reaching");
    let shard_report = |k: u32| reaching.join(format!("eval-shards/r-{k}.json"));
    for stale in [
        reaching.join("row.json"),
        reaching.join("report.json"),
        shard_report(0),
        shard_report(1),
        table.clone(),
    ] {
        std::fs::remove_file(&stale).unwrap();
    }
    let again = submit();
    assert_eq!(again["finished_rows"][0], "grasping", "{again}");
    let eval_job = again["jobs"]
        .as_array()
        .unwrap()
        .iter()
        .find(|j| j[0] == "eval-reaching")
        .and_then(|j| j[1].as_str())
        .unwrap()
        .to_owned();
    let mut waited = 0;
    loop {
        let out = Command::new("squeue")
            .args(["--noheader", "--format=%K %T", "--name=vril-eval-reaching"])
            .env("SLURM_CONF", &cluster.conf)
            .output()
            .unwrap();
        let queue = String::from_utf8_lossy(&out.stdout).into_owned();
        if queue.lines().any(|l| l.trim() == "1 RUNNING") {
            assert!(
                shard_report(0).exists(),
                "the second shard ran beside the first, not after it: {queue}"
            );
            break;
        }
        assert!(
            waited < 1200,
            "the second evaluation shard did not start in 10 minutes: {queue}"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
        waited += 1;
    }
    let status = Command::new("scancel")
        .arg(&eval_job)
        .env("SLURM_CONF", &cluster.conf)
        .status()
        .unwrap();
    assert!(status.success());
    wait_for_queue(cluster);
    assert!(
        !shard_report(1).exists(),
        "the second shard finished before the cancel: nothing was cancelled"
    );
    assert!(
        !reaching.join("row.json").exists(),
        "the row ran after a cancelled shard"
    );
    assert!(
        !table.exists(),
        "the report job ran after a cancelled shard"
    );
    // Submitted again, it completes with the undisturbed run's report, and the shard that
    // finished before the cancel is not run again (its report stays the same file).
    let inode = |p: &Path| std::os::unix::fs::MetadataExt::ino(&std::fs::metadata(p).unwrap());
    let first_shard = inode(&shard_report(0));
    submit();
    wait_for_queue(cluster);
    assert_eq!(
        inode(&shard_report(0)),
        first_shard,
        "the finished shard was evaluated again"
    );
    let b = common::read_json(&table);
    assert_eq!(row_result(&b["reaching"]), row_result(&a["reaching"]));
    let ry = common::read_json(&reaching.join("report.json"));
    let rx = common::read_json(&row_dir(&one, "reaching").join("report.json"));
    assert_eq!(ry["results"], rx["results"]);
}

/// The files of a dataset directory (no subdirectories), by name.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.is_file())
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

fn a_demonstration_array_merges_into_one_machines_dataset(cluster: &Cluster, dir: &Path) {
    let vril = env!("CARGO_BIN_EXE_vril");
    let demo = [
        "demo",
        "--task",
        "reaching",
        "--episodes",
        "6",
        "--jobs",
        "1",
    ];
    let single = dir.join("single");
    succeed(common::vril().args(demo).arg("--out").arg(&single));
    let shards = dir.join("shards");
    let wrap = format!(
        "{vril} {} --shard slurm --out {}/shard-$SLURM_ARRAY_TASK_ID",
        demo.join(" "),
        shards.display()
    );
    // Cancelled once a shard has a demonstration (scancel: SIGTERM, then SIGKILL), the
    // array leaves finished episodes only; submitted again, it completes.
    std::fs::create_dir_all(&shards).unwrap();
    let out = Command::new("sbatch")
        .args(["--parsable", "--array=0-1"])
        .arg(format!("--output={}/cancelled-%a.log", shards.display()))
        .args(["--wrap", &wrap])
        .env("SLURM_CONF", &cluster.conf)
        .output()
        .expect("running sbatch");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let job = String::from_utf8_lossy(&out.stdout).trim().to_owned();
    let recorded = |k: u32| {
        std::fs::read(shards.join(format!("shard-{k}/dataset.json")))
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|m| m["episodes"].as_array().map(Vec::len))
            .unwrap_or(0)
    };
    let mut waited = 0;
    while recorded(0) == 0 {
        assert!(waited < 1200, "shard 0 recorded nothing in 10 minutes");
        std::thread::sleep(std::time::Duration::from_millis(500));
        waited += 1;
    }
    let status = Command::new("scancel")
        .arg(&job)
        .env("SLURM_CONF", &cluster.conf)
        .status()
        .expect("running scancel");
    assert!(status.success());
    wait_for_queue(cluster);
    assert!(
        recorded(0) < 3,
        "shard 0 finished before it was cancelled: the test would not test a cancel"
    );
    run_array(cluster, 2, "demo", &shards, &wrap);
    let merged = dir.join("merged");
    let out = succeed(
        common::vril()
            .args(["dataset", "merge", "--json", "--out"])
            .arg(&merged)
            .arg(shards.join("shard-0"))
            .arg(shards.join("shard-1")),
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    if !summary["complete_with"].is_null() {
        // The shards left the run's last seeds untried: one run records the rest.
        succeed(common::vril().args(demo).arg("--out").arg(&merged));
    }
    let (one, many) = (files(&single), files(&merged));
    assert_eq!(
        many.iter().map(|(n, _)| n).collect::<Vec<_>>(),
        one.iter().map(|(n, _)| n).collect::<Vec<_>>(),
        "the same episode files and manifest"
    );
    for ((name, a), (_, b)) in one.iter().zip(&many) {
        assert!(
            a == b,
            "{name} differs between one machine and the merged shards"
        );
    }
    // A shard directory is not a second run's: recording another shard into it is refused.
    let out = common::vril()
        .args(demo)
        .args(["--shard", "1/2", "--out"])
        .arg(shards.join("shard-0"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("shard 0/2") && err.contains("of its own"),
        "{err}"
    );
}
