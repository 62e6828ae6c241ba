//! The `vril` binary as a user runs it.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use std::process::Command;

fn vril(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_vril"))
        .args(args)
        .output()
        .expect("vril runs")
}

#[test]
fn bench_sim_prints_json_with_the_real_time_factors_and_the_machine() {
    let out = vril(&["bench", "sim", "--json", "--seconds", "0.3"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    for key in ["rtf_one_object", "rtf_hundred_objects"] {
        let rtf = v[key].as_f64().unwrap_or(0.0);
        assert!(rtf > 0.0 && rtf.is_finite(), "{key} = {rtf}");
    }
    assert!(v["machine"]["cores"].as_u64().unwrap_or(0) >= 1);
    assert_eq!(v["scenes"][1]["objects"], 100);
}

#[test]
fn a_wrong_flag_is_a_clear_error() {
    let out = vril(&["bench", "sim", "--seconds=-3"]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--seconds"), "{err}");
    let out = vril(&["bench", "sim", "--frobnicate"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--frobnicate"));
}

#[test]
fn tasks_lists_all_ten_with_their_success_rules() {
    let out = vril(&["tasks", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let tasks = v.as_array().unwrap();
    assert_eq!(tasks.len(), 10);
    let reaching = tasks.iter().find(|t| t["name"] == "reaching").unwrap();
    assert!(
        reaching["info"]["success_rule"]
            .as_str()
            .unwrap()
            .contains("bottle")
    );
    let text = String::from_utf8_lossy(&vril(&["tasks"]).stdout).to_string();
    for name in ["reaching", "grasp-drop-push", "cloth"] {
        assert!(text.contains(name), "{name} missing from the listing");
    }
}

#[test]
fn bench_tasks_reports_episodes_per_second_and_rejects_unknown_tasks() {
    let out = vril(&[
        "bench",
        "tasks",
        "--json",
        "--episodes",
        "2",
        "--jobs",
        "2",
        "--task",
        "grasping",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let eps = v["tasks"]["grasping"]["episodes_per_second"]
        .as_f64()
        .unwrap();
    assert!(eps > 0.0);
    assert_eq!(
        v["tasks"]["grasping"]["all_jobs_identical"], true,
        "episodes spread over threads give the one-thread verdicts: {v:#}"
    );
    let out = vril(&["bench", "tasks", "--task", "juggling"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown task \"juggling\""));
}

#[test]
fn two_processes_running_the_same_demonstration_end_in_the_same_whole_state() {
    let run = |seed: &str| {
        let out = vril(&[
            "scripted", "--task", "pushing", "--split", "test", "--seed", seed, "--json",
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
        assert!(v["state_bytes"].as_u64().unwrap() > 10_000);
        (
            v["state_hash"].as_str().unwrap().to_owned(),
            v["ticks"].as_u64().unwrap(),
        )
    };
    let (a, b) = (run("7"), run("7"));
    assert_eq!(a, b, "two processes disagree");
    let c = run("8");
    assert_ne!(a.0, c.0, "another seed gives another state");
}

#[test]
fn an_unknown_task_or_split_is_a_clear_error() {
    let out = vril(&["scripted", "--task", "juggling"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("juggling"));
    let out = vril(&["scripted", "--task", "pushing", "--split", "val"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--split"));
}

#[test]
fn without_a_runtime_directory_nothing_prints_a_false_error() {
    // A container or an ssh session as root has no XDG_RUNTIME_DIR; Mesa's Vulkan code
    // then printed `error: XDG_RUNTIME_DIR is invalid or not set` each time a GPU was
    // opened. An evaluation opens one (the head camera) and must print no "error".
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_vril"))
        .args([
            "eval",
            "--model",
            "scripted",
            "--task",
            "reaching",
            "--episodes",
            "1",
            "--json",
        ])
        .env_remove("XDG_RUNTIME_DIR")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let all = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(!all.to_lowercase().contains("error"), "{all}");
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["episodes"], 1, "{summary}");
}
