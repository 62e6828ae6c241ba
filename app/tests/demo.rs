//! `vril demo` as a user runs it: the dataset it writes opens in another reader (the
//! Python `mcap` package with its protobuf decoder), the same command gives the same
//! bytes with any number of jobs, and `kill -9` in the middle of an episode loses
//! nothing finished: the next run reports the partial and completes the dataset.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::{python, verified_rrd_contents, vril};

fn temp_dir(name: &str) -> PathBuf {
    common::temp_dir("demo", name)
}

/// `vril demo` of `task` into `out` with `extra` flags; its JSON summary.
fn demo_of(task: &str, out: &Path, episodes: u64, jobs: u64, extra: &[&str]) -> serde_json::Value {
    let o = vril()
        .args(["demo", "--task", task, "--episodes"])
        .arg(episodes.to_string())
        .arg("--out")
        .arg(out)
        .args(["--jobs", &jobs.to_string(), "--json"])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("stdout is JSON")
}

fn demo(out: &Path, episodes: u64, jobs: u64) -> serde_json::Value {
    demo_of("reaching", out, episodes, jobs, &[])
}

/// What the Python `mcap` reader finds in an episode (`tests/py/read_episode.py`).
fn read_in_python(file: &Path) -> serde_json::Value {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/py/read_episode.py");
    let o = Command::new(python())
        .arg(&script)
        .arg(file)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// Numbers equal to the last digit JSON carries: Python prints the shortest round-trip
/// form, serde_json's default parser may land one ulp away.
fn assert_same_floats(json: &serde_json::Value, ours: &[f64]) {
    let theirs: Vec<f64> = json
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert_eq!(theirs.len(), ours.len());
    for (x, y) in theirs.iter().zip(ours) {
        assert!((x - y).abs() <= 1e-15 * y.abs().max(1.0), "{x} != {y}");
    }
}

/// The finished episodes in `dir` (none while it does not exist yet).
fn mcaps(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<PathBuf> = entries
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    v.sort();
    v
}

#[test]
fn a_recorded_dataset_opens_in_python_mcap_with_what_vril_wrote() {
    let out = temp_dir("interop");
    let summary = demo(&out, 2, 1);
    assert_eq!(summary["episodes"], 2);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("dataset.json")).unwrap()).unwrap();
    assert_eq!(manifest["task"], "reaching");
    assert_eq!(manifest["episodes"].as_array().unwrap().len(), 2);

    let files = mcaps(&out);
    assert_eq!(files.len(), 2);
    let ours = vril_learn::episode::read_episode(&files[0]).unwrap();
    let theirs = read_in_python(&files[0]);

    let n = ours.samples.len() as u64;
    assert!(n > 10);
    for topic in [
        "/camera/rgb",
        "/camera/depth",
        "/camera/calibration",
        "/tf",
        "/target",
        "/vril/gripper_points",
        "/vril/control",
        "/vril/labels",
        "/vril/governor",
        "/vril/control_source",
    ] {
        assert_eq!(theirs["counts"][topic], n, "{topic}");
    }
    assert_eq!(theirs["counts"]["/vril/final"], 1);
    assert_eq!(theirs["schemas"]["/camera/rgb"], "foxglove.RawImage");
    assert_eq!(theirs["schemas"]["/tf"], "foxglove.FrameTransforms");
    assert_eq!(theirs["schemas"]["/target"], "foxglove.PoseInFrame");
    assert_eq!(
        theirs["schemas"]["/camera/calibration"],
        "foxglove.CameraCalibration"
    );
    assert_eq!(theirs["first"]["depth"]["encoding"], "32FC1");
    assert_eq!(theirs["first"]["depth"]["bytes"], 160 * 120 * 4);
    // The header says how to reproduce the episode.
    let header = &theirs["metadata"]["vril.episode"];
    assert_eq!(header["task"], "\"reaching\"");
    assert!(
        header["noise"]
            .as_str()
            .unwrap()
            .contains("structured-light")
    );
    assert!(header["config"].as_str().unwrap().contains("physics_hz"));
    // One decoded message of each vril schema equals what vril wrote.
    let first = &theirs["first"];
    let s0 = &ours.samples[0];
    assert_same_floats(
        &first["/vril/gripper_points"]["history"],
        s0.observation.gripper_history(),
    );
    assert_eq!(
        first["/vril/gripper_points"]["closed"],
        s0.observation.gripper_closed()
    );
    assert_same_floats(&first["/vril/control"]["v"], s0.control.v.as_slice());
    assert_same_floats(
        &first["/vril/control"]["omega"],
        s0.control.omega.as_slice(),
    );
    assert_same_floats(
        &serde_json::json!([first["/vril/control"]["g"]]),
        &[s0.control.g],
    );
    assert_same_floats(&first["/vril/labels"]["gripper_points"], &s0.gripper_points);
    assert_eq!(first["/vril/control_source"]["source"], "scripted");
    assert_eq!(first["/vril/governor"]["rejected_non_finite"], "0");
    assert_same_floats(
        &first["/vril/final"]["gripper_points"],
        &ours.final_gripper_points,
    );
    assert_eq!(first["/vril/final"]["tick"].as_u64().unwrap(), n);
}

#[test]
fn the_same_command_gives_the_same_bytes_with_one_job_or_two() {
    let (a, b) = (temp_dir("jobs1"), temp_dir("jobs2"));
    demo(&a, 3, 1);
    demo(&b, 3, 2);
    let (fa, fb) = (mcaps(&a), mcaps(&b));
    assert_eq!(fa.len(), 3);
    assert_eq!(
        fa.iter()
            .map(|p| p.file_name().unwrap())
            .collect::<Vec<_>>(),
        fb.iter()
            .map(|p| p.file_name().unwrap())
            .collect::<Vec<_>>()
    );
    for (x, y) in fa.iter().zip(&fb) {
        assert!(
            std::fs::read(x).unwrap() == std::fs::read(y).unwrap(),
            "{} differs between --jobs 1 and --jobs 2",
            x.display()
        );
    }
    assert_eq!(
        std::fs::read(a.join("dataset.json")).unwrap(),
        std::fs::read(b.join("dataset.json")).unwrap()
    );
}

#[test]
fn kill_9_mid_episode_loses_nothing_finished_and_a_rerun_completes_the_dataset() {
    let out = temp_dir("crash");
    let episodes = 6;
    let mut child = vril()
        .args([
            "demo",
            "--task",
            "reaching",
            "--episodes",
            &episodes.to_string(),
            "--jobs",
            "1",
            "--json",
        ])
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Wait until at least two episodes are in and the next one is being written.
    let work = out.join(".work");
    let mut killed = false;
    for _ in 0..20_000 {
        let done = mcaps(&out).len();
        let writing = std::fs::read_dir(&work).is_ok_and(|d| {
            d.filter_map(Result::ok)
                .any(|e| e.file_name().to_string_lossy().ends_with(".partial"))
        });
        if done >= 2 && writing {
            child.kill().unwrap(); // SIGKILL
            killed = true;
            break;
        }
        if child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.wait().unwrap();
    assert!(
        killed,
        "the run finished before it could be killed mid-episode"
    );
    // Every finished episode opens.
    let finished = mcaps(&out);
    assert!(finished.len() >= 2 && finished.len() < episodes);
    for f in &finished {
        vril_learn::episode::read_episode(f).unwrap();
    }
    // The same command again: reports the partial, completes the dataset to N.
    let summary = demo(&out, episodes as u64, 1);
    assert!(
        !summary["opened"]["moved_partials"]
            .as_array()
            .unwrap()
            .is_empty(),
        "{summary}"
    );
    assert_eq!(summary["episodes"], episodes);
    assert_eq!(mcaps(&out).len(), episodes);
    // And it is the dataset an uninterrupted run makes, byte for byte.
    let clean = temp_dir("clean");
    demo(&clean, episodes as u64, 1);
    for (x, y) in mcaps(&out).iter().zip(mcaps(&clean).iter()) {
        assert!(
            std::fs::read(x).unwrap() == std::fs::read(y).unwrap(),
            "{}",
            x.display()
        );
    }
}

#[test]
fn a_dataset_saved_to_rrd_passes_rerun_rrd_verify() {
    let out = temp_dir("rrd");
    demo(&out, 2, 2);
    let rrd = out.join("view.rrd");
    let o = vril()
        .arg("view")
        .arg(&out)
        .arg("--rerun")
        .arg(format!("save:{}", rrd.display()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("2 episode(s)"));
    let size = std::fs::metadata(&rrd).unwrap().len();
    assert!(size > 100_000, "an .rrd of {size} bytes for two episodes");
    // Valid, and what it holds: the camera images, the depth and the robot's frames.
    let text = verified_rrd_contents(&rrd);
    for needle in [
        "head_camera_optical/rgb",
        "head_camera_optical/depth",
        "right_tool",
        "control/v_x",
        "ViewportBlueprint",
    ] {
        assert!(text.contains(needle), "the recording lacks {needle}");
    }
}

#[test]
fn a_wrong_rerun_flag_is_a_clear_error() {
    let o = vril()
        .args(["view", "/nonexistent", "--rerun", "telepathy"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("spawn, save:OUT.rrd, connect:HOST:PORT or web"),
        "{stderr}"
    );
}

#[test]
fn the_full_resolution_camera_is_recorded_at_30_hz_behind_a_flag() {
    let out = temp_dir("hd");
    demo_of("reaching", &out, 1, 1, &["--hd-camera"]);
    let files = mcaps(&out);
    let ours = vril_learn::episode::read_episode(&files[0]).unwrap();
    let n = ours.samples.len() as u64;
    assert_eq!(
        ours.header
            .hd_camera
            .map(|c| (c.width, c.height, c.rate_hz)),
        Some((640, 480, 30))
    );
    let theirs = read_in_python(&files[0]);
    for topic in [
        "/camera_hd/rgb",
        "/camera_hd/depth",
        "/camera_hd/calibration",
    ] {
        assert_eq!(
            theirs["counts"][topic],
            3 * n,
            "{topic}: three frames a 100 ms tick"
        );
    }
    assert_eq!(theirs["counts"]["/camera/rgb"], n);
    assert_eq!(theirs["first"]["hd_depth"]["width"], 640);
    assert_eq!(theirs["first"]["hd_depth"]["bytes"], 640 * 480 * 4);
}

#[test]
fn the_inferred_object_position_decodes_in_python_as_vril_wrote_it() {
    let out = temp_dir("object");
    demo_of("pushing", &out, 1, 1, &[]);
    let files = mcaps(&out);
    let ours = vril_learn::episode::read_episode(&files[0]).unwrap();
    let theirs = read_in_python(&files[0]);
    let n = ours.samples.len() as u64;
    assert_eq!(theirs["counts"]["/vril/object_position"], n);
    assert_eq!(
        theirs["schemas"]["/vril/object_position"],
        "objectposition.ObjectPosition"
    );
    let first = &theirs["first"]["/vril/object_position"]["position"];
    let p = ours.samples[0]
        .object_position
        .expect("pushing has the label");
    assert_same_floats(first, &[p.x, p.y, p.z]);
}

/// `vril demo --disturbance`: the recorded hand strays from the undisturbed
/// demonstration's path, and each tick's recorded control leads from where the hand's
/// target was back onto that path (the control the demonstrator meant), so a policy
/// learns the way back; the header says how much the hand was disturbed.
#[test]
fn a_disturbed_demonstration_records_the_way_back_to_the_undisturbed_path() {
    let plain_dir = temp_dir("undisturbed");
    let disturbed_dir = temp_dir("disturbed");
    demo(&plain_dir, 1, 1);
    let summary = demo_of("reaching", &disturbed_dir, 1, 1, &["--disturbance", "0.01"]);
    assert_eq!(summary["episodes"], 1);
    let read = |dir: &Path| vril_learn::episode::read_episode(&mcaps(dir)[0]).unwrap();
    let (plain, disturbed) = (read(&plain_dir), read(&disturbed_dir));
    assert_eq!(
        plain.header.config["driver"]["disturbance_m"],
        serde_json::Value::Null
    );
    assert_eq!(disturbed.header.config["driver"]["disturbance_m"], 0.01);
    let mut strayed: f64 = 0.0;
    // The reach is in free space for its first 15 ticks: nothing the disturbed hand did
    // changed the scene, so the undisturbed targets are the path it meant.
    for t in 1..15 {
        let before = disturbed.samples[t - 1].base_from_target;
        let (back, _) = vril_sim::integrate_control(&before, &disturbed.samples[t].control);
        let meant = plain.samples[t].base_from_target;
        let miss = (back.translation.vector - meant.translation.vector).norm();
        assert!(
            miss < 1e-9,
            "tick {t}: the control leads {miss} m off the path"
        );
        let at = disturbed.samples[t].base_from_target;
        strayed = strayed.max((at.translation.vector - meant.translation.vector).norm());
    }
    assert!(
        strayed > 0.005,
        "the hand never strayed from its path ({strayed} m)"
    );
}
