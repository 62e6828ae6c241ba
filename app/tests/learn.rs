//! Learning as a user runs it: `vril demo`, `vril train`, `vril eval`. Training lowers the
//! validation loss far below the untrained network's and the trained policy succeeds
//! closed-loop where an untrained one cannot; a training killed with `kill -9` resumes
//! to the very weights an uninterrupted run reaches; the same seed gives the same bytes;
//! shard reports merge into the single run's table; recorded controls integrate back
//! into the recorded targets.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::path::{Path, PathBuf};

use common::{failure, succeed, verified_rrd_contents, vril};

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("learn", name)
}

fn json_of(args: &[&str]) -> serde_json::Value {
    let o = vril().args(args).output().unwrap();
    assert!(
        o.status.success(),
        "vril {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("stdout is JSON")
}

fn demos(out: &Path, episodes: u64) {
    json_of(&[
        "demo",
        "--task",
        "reaching",
        "--episodes",
        &episodes.to_string(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
}

/// `vril train --data DATA --out OUT`, for more arguments.
fn train_command(data: &Path, out: &Path) -> std::process::Command {
    let mut command = vril();
    command.args([
        "train",
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    command
}

fn train(data: &Path, out: &Path, steps: u64, every: u64) -> serde_json::Value {
    train_with(data, out, steps, every, &[])
}

fn train_with(
    data: &Path,
    out: &Path,
    steps: u64,
    every: u64,
    extra: &[&str],
) -> serde_json::Value {
    let mut args = vec![
        "train",
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ];
    let (steps, every) = (steps.to_string(), every.to_string());
    args.extend_from_slice(&["--steps", &steps, "--every", &every, "--json"]);
    args.extend_from_slice(extra);
    json_of(&args)
}

fn eval(model: &str, episodes: u64, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["eval", "--model", model, "--task", "reaching", "--episodes"];
    let n = episodes.to_string();
    args.push(&n);
    args.extend_from_slice(extra);
    args.push("--json");
    json_of(&args)
}

#[test]
fn training_lowers_the_loss_and_the_policy_beats_an_untrained_one_closed_loop() {
    let dir = temp_dir("bc");
    let data = dir.join("demos");
    demos(&data, 100);
    let model = dir.join("model");
    // The quickstart's recipe: 2 cm of noise on the gripper-point history (without it the
    // policy copies its own slowing and knocks the bottle over).
    let summary = train_with(&data, &model, 800, 400, &["--history-noise", "0.02"]);
    let before = summary["initial_validation_loss"].as_f64().unwrap();
    let after = summary["validation_loss"].as_f64().unwrap();
    assert!(
        after < 0.25 * before,
        "validation loss {before} -> {after}: not well below the untrained network's"
    );
    // The untrained network: one step of training, same seed.
    let untrained = dir.join("untrained");
    train(&data, &untrained, 1, 1);
    let episodes = 8;
    let trained = eval(model.to_str().unwrap(), episodes, &[]);
    let floor = eval(untrained.to_str().unwrap(), episodes, &[]);
    let (k, k0) = (
        trained["successes"].as_u64().unwrap(),
        floor["successes"].as_u64().unwrap(),
    );
    println!(
        "validation loss {before:.3} -> {after:.3}; test successes: trained {k}/{episodes}, untrained {k0}/{episodes}"
    );
    assert_eq!(k0, 0, "an untrained network reached the bottle: {floor}");
    // Untrained networks never reach the bottle (they barely move); two successes on
    // unseen states need a policy that localises it from pixels.
    assert!(
        k >= 2,
        "the trained policy succeeded on {k} of {episodes} test states: {trained}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_killed_training_resumes_to_the_weights_of_an_uninterrupted_run() {
    let dir = temp_dir("resume");
    let data = dir.join("demos");
    demos(&data, 3);
    let steps = 24;
    let weights = |m: &Path| std::fs::read(m.join("weights.bpk")).unwrap();
    // With the trained weights as the policy, and with their moving average (whose
    // state the checkpoint must carry too) and noisy gripper histories (drawn per step).
    let mut policies = Vec::new();
    let regularised = ["--ema-decay", "0.9", "--history-noise", "0.01"];
    for (name, extra) in [("plain", &[][..]), ("regularised", &regularised[..])] {
        // Uninterrupted, twice: the same seed gives the same bytes.
        let a = dir.join(format!("{name}-a"));
        let b = dir.join(format!("{name}-b"));
        train_with(&data, &a, steps, 4, extra);
        train_with(&data, &b, steps, 4, extra);
        assert_eq!(
            weights(&a),
            weights(&b),
            "{name}: same seed, different weights"
        );
        // Killed once a checkpoint is committed, then the same command again.
        let c = dir.join(format!("{name}-c"));
        let mut child = train_command(&data, &c)
            .args(["--steps", &steps.to_string(), "--every", "4", "--json"])
            .args(extra)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        while !c.join("checkpoint.json").exists() {
            if child.try_wait().unwrap().is_some() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
        let _ = child.kill();
        child.wait().unwrap();
        let resumed = train_with(&data, &c, steps, 4, extra);
        assert_eq!(resumed["steps"].as_u64().unwrap(), steps);
        assert_eq!(
            weights(&a),
            weights(&c),
            "{name}: the resumed run's weights differ"
        );
        policies.push(weights(&a));
    }
    assert_ne!(
        policies[0], policies[1],
        "the regularised run's policy is the plain one"
    );
    let c = dir.join("plain-c");
    // A checkpoint of another run is refused, naming the directory.
    let err =
        failure(train_command(&data, &c).args(["--steps", "30", "--every", "4", "--seed", "9"]));
    assert!(
        err.contains("another training run") && err.contains("/c"),
        "{err}"
    );
    // A checkpoint written by a vril that did not have a field which is off here (as
    // `history_dropout` is) resumes: the field reads as its default. Its CRC is made
    // wrong, so only the stored configuration can let it resume. Four more steps.
    let state_path = c.join("checkpoint.json");
    let mut state: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&state_path).unwrap()).unwrap();
    assert!(
        state["config"]
            .as_object_mut()
            .unwrap()
            .remove("history_dropout")
            .is_some()
    );
    state["fingerprint"] = serde_json::Value::String("00000000-not-this-run".into());
    std::fs::write(&state_path, serde_json::to_vec(&state).unwrap()).unwrap();
    let resumed = train_with(&data, &c, steps + 4, 4, &[]);
    assert_eq!(resumed["steps"].as_u64().unwrap(), steps + 4);
    assert_eq!(resumed["resumed_from"].as_u64().unwrap(), steps);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn shard_reports_merge_into_the_single_runs_table() {
    let dir = temp_dir("shards");
    std::fs::create_dir_all(&dir).unwrap();
    let whole = eval("scripted", 5, &[]);
    // Any number of jobs gives the same verdicts.
    assert_eq!(eval("scripted", 5, &["--jobs", "1"]), whole);
    assert_eq!(eval("scripted", 5, &["--jobs", "3"]), whole);
    let mut reports = Vec::new();
    for k in 0..2 {
        let path = dir.join(format!("r{k}.json"));
        eval(
            "scripted",
            5,
            &[
                "--shard",
                &format!("{k}/2"),
                "--report",
                path.to_str().unwrap(),
            ],
        );
        reports.push(path);
    }
    let mut args = vec!["eval", "merge"];
    args.extend(reports.iter().map(|p| p.to_str().unwrap()));
    args.push("--json");
    let merged = json_of(&args);
    assert_eq!(merged, whole, "merged shards differ from one run");
    // `--shard slurm` in a job array's second element is shard 1/2.
    let slurm = dir.join("slurm.json");
    succeed(
        vril()
            .args(["eval", "--model", "scripted", "--task", "reaching"])
            .args(["--episodes", "5", "--shard", "slurm", "--report"])
            .arg(&slurm)
            .env("SLURM_ARRAY_TASK_ID", "1")
            .env("SLURM_ARRAY_TASK_COUNT", "2"),
    );
    let (slurm, second) = (common::read_json(&slurm), common::read_json(&reports[1]));
    assert_eq!(slurm["results"], second["results"]);
    assert_eq!(slurm["shards"], second["shards"]);
    // Resubmitted with --resume, a shard whose report is written is not run again (the
    // file is the same one); a report of another shard at that path is run and replaced.
    let resume = |shard: &str, report: &Path| {
        let out = succeed(
            vril()
                .args(["eval", "--model", "scripted", "--task", "reaching"])
                .args(["--episodes", "5", "--shard", shard, "--resume", "--report"])
                .arg(report),
        );
        String::from_utf8_lossy(&out.stderr).contains("not run again")
    };
    let inode = |p: &Path| std::os::unix::fs::MetadataExt::ino(&std::fs::metadata(p).unwrap());
    let before = inode(&reports[1]);
    assert!(resume("1/2", &reports[1]), "a finished shard ran again");
    assert_eq!(
        inode(&reports[1]),
        before,
        "a finished shard's report was rewritten"
    );
    let stale = dir.join("stale.json");
    std::fs::copy(&reports[0], &stale).unwrap();
    assert!(
        !resume("1/2", &stale),
        "another shard's report was taken for this one's"
    );
    assert_eq!(common::read_json(&stale)["results"], second["results"]);
    // The scripted ceiling on reaching: every test state.
    assert_eq!(whole["successes"].as_u64(), Some(5), "{whole}");
    let w = whole["wilson_95"].as_array().unwrap();
    assert!((w[0].as_f64().unwrap() - 0.5655).abs() < 1e-3, "{whole}");
    // Reports of different evaluations do not merge.
    let other = dir.join("other.json");
    eval("scripted", 4, &["--report", other.to_str().unwrap()]);
    let err = failure(vril().args(["eval", "merge"]).arg(&reports[0]).arg(&other));
    assert!(err.contains("not of one evaluation"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn recorded_controls_integrate_back_into_the_recorded_targets() {
    let dir = temp_dir("integrate");
    demos(&dir, 1);
    let file = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "mcap"))
        .unwrap();
    let ep = vril_learn::episode::read_episode(&file).unwrap();
    assert!(ep.samples.len() > 10);
    let mut worst = (0f64, 0f64);
    for w in ep.samples.windows(2) {
        let (target, _) = vril_sim::integrate_control(&w[0].base_from_target, &w[1].control);
        let want = &w[1].base_from_target;
        worst.0 = worst
            .0
            .max((target.translation.vector - want.translation.vector).norm());
        worst.1 = worst.1.max(target.rotation.angle_to(&want.rotation));
    }
    assert!(
        worst.0 < 1e-6 && worst.1 < 1e-6,
        "integrated targets off by {:.2e} m, {:.2e} rad",
        worst.0,
        worst.1
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_models_and_data_are_errors_that_name_them() {
    let dir = temp_dir("bad");
    std::fs::create_dir_all(&dir).unwrap();
    let missing = dir.join("nothing-here");
    let err = failure(
        vril()
            .args(["train", "--data"])
            .arg(&missing)
            .args(["--out"])
            .arg(dir.join("m")),
    );
    assert!(
        err.contains("nothing-here") && !err.contains("panicked"),
        "{err}"
    );
    // A start the network does not know.
    let err = failure(
        vril()
            .args(["train", "--data"])
            .arg(&missing)
            .args(["--conv-init", "xavier", "--out"])
            .arg(dir.join("m")),
    );
    assert!(
        err.contains("--conv-init") && err.contains("xavier") && !err.contains("panicked"),
        "{err}"
    );
    // A model directory with a corrupt description.
    let model = dir.join("model");
    std::fs::create_dir_all(&model).unwrap();
    std::fs::write(model.join("policy.json"), b"{ not json").unwrap();
    let err = failure(vril().args(["eval", "--model"]).arg(&model).args([
        "--task",
        "reaching",
        "--episodes",
        "1",
    ]));
    assert!(
        err.contains("policy.json") && !err.contains("panicked"),
        "{err}"
    );
    let err = failure(vril().args([
        "eval", "--model", "scripted", "--task", "reaching", "--shard", "2/2",
    ]));
    assert!(err.contains("--shard"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn quickstart_prints_the_table_row_and_leaves_a_model_a_report_and_a_valid_rrd() {
    // The main job sized down (3 demonstrations, 4 steps with a snapshot every 2, one
    // selection episode each, 2 test episodes): every stage runs and says where its
    // results are; its success figure is measured by the full run.
    let dir = temp_dir("quickstart");
    let args = [
        "--demos",
        "3",
        "--steps",
        "4",
        "--select-every",
        "2",
        "--select-episodes",
        "1",
        "--episodes",
        "2",
    ];
    let o = vril()
        .args(["quickstart", "--out"])
        .arg(&dir)
        .args(args)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("95% Wilson") && text.contains("reaching"),
        "{text}"
    );
    for f in [
        "model/weights.bpk",
        "model/policy.json",
        "training/snapshots/step-000002/policy.json",
        "training/snapshots/step-000004/weights.bpk",
        "report.json",
        "quickstart.rrd",
    ] {
        assert!(dir.join(f).exists(), "quickstart left no {f}: {text}");
    }
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["results"].as_array().unwrap().len(), 2);
    // The snapshot of step 2 is the policy exactly at step 2; the kept model is the
    // chosen snapshot, byte for byte, and the report evaluated it.
    let meta = |p: &str| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(dir.join(p).join("policy.json")).unwrap()).unwrap()
    };
    assert_eq!(meta("training/snapshots/step-000002")["steps"], 2);
    let chosen = meta("model")["steps"].as_u64().unwrap();
    assert!(
        chosen == 2 || chosen == 4,
        "kept the policy of step {chosen}"
    );
    assert_eq!(
        std::fs::read(dir.join("model/weights.bpk")).unwrap(),
        std::fs::read(dir.join(format!("training/snapshots/step-{chosen:06}/weights.bpk")))
            .unwrap()
    );
    assert_eq!(report["model_info"]["steps"], chosen);
    let rrd = dir.join("quickstart.rrd");
    let printed = verified_rrd_contents(&rrd);
    for needle in [
        "training/train/total",
        "training/validation/total",
        "head_camera_optical/rgb",
    ] {
        assert!(printed.contains(needle), "the recording lacks {needle}");
    }
    // Run again: every stage resumes (the snapshots' scores are read back) and the table
    // is the same.
    let again = vril()
        .args(["quickstart", "--out"])
        .arg(&dir)
        .args(args)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        again.status.success(),
        "{}",
        String::from_utf8_lossy(&again.stderr)
    );
    let j: serde_json::Value = serde_json::from_slice(&again.stdout).unwrap();
    assert_eq!(j["eval"], report["summary"]);
    assert_eq!(j["chosen_step"], chosen);
    let candidates = j["candidates"].as_array().unwrap();
    assert_eq!(candidates.len(), 2, "{j}");
    assert_eq!(candidates[0]["step"], 2);
    assert_eq!(candidates[1]["step"], 4);
    std::fs::remove_dir_all(&dir).unwrap();
}
