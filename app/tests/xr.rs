//! The headset session against a real OpenXR runtime: Monado, built from
//! `../shared/vendor/` by `scripts/xr-runtime` (cached; a warm run takes well under a
//! second), in-process, with its null compositor (no display) on lavapipe, under the
//! Vulkan validation layer. A clone without the vendored source skips these tests and
//! says why; nothing else skips.
#![allow(clippy::expect_used, clippy::unwrap_used)]

mod common;

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use serde_json::Value;

/// The runtime's manifest, built when needed; `None` (the test skips, saying why) when
/// the clone has no vendored source.
fn runtime() -> Option<PathBuf> {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/xr-runtime");
    let out = Command::new(&script)
        .output()
        .expect("running scripts/xr-runtime");
    let stderr = String::from_utf8_lossy(&out.stderr);
    if out.status.code() == Some(3) {
        eprintln!(
            "skipped: no OpenXR runtime source to test against ({})",
            stderr.trim()
        );
        return None;
    }
    assert!(out.status.success(), "scripts/xr-runtime failed: {stderr}");
    let manifest = PathBuf::from(String::from_utf8_lossy(&out.stdout).trim());
    assert!(manifest.exists(), "no manifest at {}", manifest.display());
    Some(manifest)
}

/// `vril teleop --task reaching --xr --frames N --validation` against the runtime: no
/// display, the null compositor, Monado's configuration in a scratch directory.
fn teleop(manifest: &Path, config_home: &Path, frames: &str) -> Command {
    let mut c = common::vril();
    c.args([
        "teleop",
        "--task",
        "reaching",
        "--xr",
        "--validation",
        "--frames",
        frames,
    ]);
    c.env("XR_RUNTIME_JSON", manifest)
        .env("XRT_COMPOSITOR_NULL", "1")
        .env("XDG_CONFIG_HOME", config_home)
        .env_remove("DISPLAY")
        .env_remove("P_OVERRIDE_ACTIVE_CONFIG")
        .env_remove("SIMULATED_ENABLE")
        .env_remove("QWERTY_ENABLE");
    c
}

fn read_png(path: &Path) -> (u32, u32, Vec<u8>) {
    vril_render::image::read_png_rgba(path).expect("an eye's PNG")
}

/// Share of pixels whose colour differs from the most common one (the background).
fn drawn_fraction(rgba: &[u8]) -> f64 {
    let mut counts = std::collections::HashMap::new();
    for p in rgba.chunks_exact(4) {
        *counts.entry([p[0], p[1], p[2]]).or_insert(0usize) += 1;
    }
    let n = rgba.len() / 4;
    let background = counts.values().copied().max().unwrap_or(0);
    (n - background) as f64 / n as f64
}

#[test]
fn a_headset_session_reaches_focused_and_draws_both_eyes_clean_under_validation() {
    let Some(manifest) = runtime() else { return };
    let dir = common::temp_dir("xr", "session");
    std::fs::create_dir_all(&dir).unwrap();
    let out = teleop(&manifest, &dir, "60")
        .env("SIMULATED_ENABLE", "1")
        .env("SIMULATED_LEFT", "simple")
        .env("SIMULATED_RIGHT", "simple")
        .arg("--capture")
        .arg(&dir)
        .arg("--json")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "vril teleop --xr: {stderr}");
    let r: Value = serde_json::from_slice(&out.stdout).expect("the JSON report");
    assert!(
        r["runtime"].as_str().unwrap().starts_with("Monado"),
        "the runtime is named: {}",
        r["runtime"]
    );
    let states: Vec<&str> = r["session_states"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s.as_str().unwrap())
        .collect();
    assert!(states.contains(&"focused"), "FOCUSED reached: {states:?}");
    // Clean teardown: the session was ended through STOPPING to EXITING.
    assert_eq!(states.last(), Some(&"exiting"), "{states:?}");
    assert!(states.contains(&"stopping"), "{states:?}");
    assert!(
        r["frames_submitted"].as_u64().unwrap() >= 60,
        "{}",
        r["frames_submitted"]
    );
    assert_eq!(
        r["validation_errors"], 0,
        "validation errors: {}",
        r["validation_messages"]
    );
    assert_eq!(r["view_configuration"], "primary_stereo");
    assert_eq!(
        r["profiles"]["right"], "/interaction_profiles/khr/simple_controller",
        "the simple controller is bound"
    );
    // The eyes are an inter-pupillary distance apart.
    let eyes = r["last_eye_poses"].as_array().unwrap();
    let at = |i: usize| -> [f64; 3] {
        let e = eyes[i].as_array().unwrap();
        [0, 1, 2].map(|k| e[k].as_f64().unwrap())
    };
    let (a, b) = (at(0), at(1));
    let ipd = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    assert!((0.05..0.08).contains(&ipd), "the eyes are {ipd:.4} m apart");
    // Both images show the scene, and they differ (each from its own eye).
    let (w, h, left) = read_png(&dir.join("xr-left.png"));
    let (w2, h2, right) = read_png(&dir.join("xr-right.png"));
    let size = r["recommended_sizes"][0].as_array().unwrap();
    assert_eq!(
        [w, h],
        [
            size[0].as_u64().unwrap() as u32,
            size[1].as_u64().unwrap() as u32
        ]
    );
    assert_eq!((w, h), (w2, h2));
    for (name, img) in [("left", &left), ("right", &right)] {
        let f = drawn_fraction(img);
        assert!(
            f > 0.1,
            "the {name} eye is blank ({:.1} % drawn)",
            f * 100.0
        );
    }
    let differing = left
        .chunks_exact(4)
        .zip(right.chunks_exact(4))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > 8))
        .count();
    let share = differing as f64 / f64::from(w * h);
    assert!(
        share > 0.005,
        "the eyes' images are the same ({:.2} % differ)",
        share * 100.0
    );
    // The README's picture of one eye.
    let snapshot = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots/xr_left_eye.png");
    if std::env::var_os("VRIL_UPDATE_SNAPSHOTS").is_some() || !snapshot.exists() {
        std::fs::copy(dir.join("xr-left.png"), &snapshot).unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Monado's remote driver: a TCP socket the runtime reads whole `r_remote_data`
/// structures from (a head and two Index controllers), the runtime's own input path.
struct Remote {
    stream: TcpStream,
    data: Vec<u8>,
}

/// `sizeof(struct r_remote_data)` at commit 598080453 (x86_64): header 8, head 128,
/// two controllers of 120.
const REMOTE_DATA: usize = 376;
const HEAD: usize = 8;
const RIGHT: usize = HEAD + 128 + 120;
/// Offsets in `r_remote_controller_data` (`xrt_pose`: the quaternion x, y, z, w first).
const POSE_ORIENTATION: usize = 0;
const POSE_POSITION: usize = 16;
const TRIGGER_VALUE: usize = 72;
const ACTIVE: usize = 105;
const A_CLICK: usize = 108;

impl Remote {
    fn connect(port: u16, child: &mut Child) -> Self {
        let started = Instant::now();
        let mut stream = loop {
            if let Ok(s) = TcpStream::connect(("127.0.0.1", port)) {
                break s;
            }
            if let Ok(Some(status)) = child.try_wait() {
                panic!("vril teleop --xr ended ({status}) before the runtime listened");
            }
            assert!(
                started.elapsed() < Duration::from_secs(120),
                "the runtime never listened"
            );
            std::thread::sleep(Duration::from_millis(100));
        };
        // The hub sends its reset state, then its latest.
        let mut data = vec![0u8; REMOTE_DATA];
        stream.read_exact(&mut data).unwrap();
        stream.read_exact(&mut data).unwrap();
        Self { stream, data }
    }

    fn set_f32(&mut self, at: usize, v: f32) {
        self.data[at..at + 4].copy_from_slice(&v.to_le_bytes());
    }

    /// Turns the right controller (it keeps the orientation in later sends).
    fn aim(&mut self, q: &UnitQuaternion<f64>) {
        for (k, v) in [q.i, q.j, q.k, q.w].into_iter().enumerate() {
            self.set_f32(RIGHT + POSE_ORIENTATION + 4 * k, v as f32);
        }
    }

    fn right(&mut self, position: [f32; 3], trigger: f32, a: bool) {
        self.data[RIGHT + ACTIVE] = 1;
        for (k, v) in position.iter().enumerate() {
            self.set_f32(RIGHT + POSE_POSITION + 4 * k, *v);
        }
        self.set_f32(RIGHT + TRIGGER_VALUE, trigger);
        self.data[RIGHT + A_CLICK] = u8::from(a);
        self.stream.write_all(&self.data).unwrap();
    }
}

/// A child process killed when the test ends, failed or not (a failed wait must not
/// leave a headset session running).
struct Killed(Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn status(path: &Path) -> Option<Value> {
    serde_json::from_slice(&std::fs::read(path).ok()?).ok()
}

/// Waits until the status file satisfies `ok`, sending the controller meanwhile.
fn wait(
    path: &Path,
    child: &mut Child,
    what: &str,
    mut send: impl FnMut(),
    ok: impl Fn(&Value) -> bool,
) -> Value {
    let started = Instant::now();
    loop {
        send();
        if let Some(s) = status(path)
            && ok(&s)
        {
            return s;
        }
        if let Ok(Some(status)) = child.try_wait() {
            panic!("vril teleop --xr ended ({status}) waiting for {what}");
        }
        assert!(
            started.elapsed() < Duration::from_secs(240),
            "timed out waiting for {what}: {}",
            status(path).map(|s| s.to_string()).unwrap_or_default()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn xyz(v: &Value) -> [f64; 3] {
    [0, 1, 2].map(|k| v[k].as_f64().unwrap())
}

/// `[x, y, z, qx, qy, qz, qw]` as a pose.
fn pose(v: &Value) -> Isometry3<f64> {
    let f = |k: usize| v[k].as_f64().unwrap();
    Isometry3::from_parts(
        Translation3::new(f(0), f(1), f(2)),
        UnitQuaternion::from_quaternion(Quaternion::new(f(6), f(3), f(4), f(5))),
    )
}

#[test]
fn a_controller_through_the_runtime_moves_the_gripper_closes_it_records_an_episode_and_clicks_the_panel()
 {
    let Some(manifest) = runtime() else { return };
    let dir = common::temp_dir("xr", "input");
    let config = dir.join("config");
    std::fs::create_dir_all(config.join("monado")).unwrap();
    let port = free_port();
    std::fs::write(
        config.join("monado/config_v0.json"),
        format!(r#"{{"remote": {{"version": 0, "port": {port}, "view_count": 2}}}}"#),
    )
    .unwrap();
    let status_file = dir.join("status.json");
    let data = dir.join("dataset");
    let child = teleop(&manifest, &config, "100000")
        .env("P_OVERRIDE_ACTIVE_CONFIG", "remote")
        .arg("--out")
        .arg(&data)
        .arg("--status-file")
        .arg(&status_file)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut child = Killed(child);
    let child = &mut child.0;
    let mut remote = Remote::connect(port, child);
    let start = [0.2f32, 1.2, -0.4];
    // The runtime reports the grip where the driver put it, and the hand engages there.
    let engaged = wait(
        &status_file,
        child,
        "the grip at its first pose",
        || remote.right(start, 0.0, false),
        |s| {
            s["grip_pose"].is_array()
                && s["gripper_target"].is_array()
                && xyz(&s["grip_pose"])
                    .iter()
                    .zip(start)
                    .all(|(a, b)| (a - f64::from(b)).abs() < 1e-4)
        },
    );
    let target0 = xyz(&engaged["gripper_target"]);
    let episode = engaged["status"]["episode"].clone();
    // Move the hand 8 cm to the right and 5 cm up in the room, with the trigger pulled
    // (a practice episode: no time limit ends it).
    let moved = [start[0] + 0.08, start[1] + 0.05, start[2]];
    let s = wait(
        &status_file,
        child,
        "the gripper to follow the hand and close",
        || remote.right(moved, 1.0, false),
        |s| {
            let (Some(gap), true, true) = (
                s["gripper_gap_m"].as_f64(),
                s["gripper_target"].is_array(),
                s["tool"].is_array(),
            ) else {
                return false;
            };
            let t = xyz(&s["gripper_target"]);
            let tool = xyz(&s["tool"]);
            let err = (0..3).map(|k| (t[k] - tool[k]).powi(2)).sum::<f64>().sqrt();
            gap < 0.02 && err < 0.01 && (t[2] - target0[2] - 0.05).abs() < 1e-3
        },
    );
    assert_eq!(s["status"]["episode"], episode, "no reset in between");
    // In the world, the room's right is the robot's -y and its up is +z: the target
    // moved by exactly the hand's displacement.
    let t = xyz(&s["gripper_target"]);
    assert!(
        (t[1] - target0[1] + 0.08).abs() < 1e-3,
        "target {t:?} from {target0:?}"
    );
    assert!(
        (t[0] - target0[0]).abs() < 1e-3,
        "target {t:?} from {target0:?}"
    );
    assert!((s["trigger"].as_f64().unwrap() - 1.0).abs() < 1e-6);
    // Record (the Index controller's A), a moment of it, then stop (A again): the episode
    // is judged and kept where its verdict sends it.
    let _ = wait(
        &status_file,
        child,
        "recording",
        || remote.right(moved, 0.0, true),
        |s| s["status"]["recording"] == true,
    );
    let _ = wait(
        &status_file,
        child,
        "ticks recorded",
        || remote.right(moved, 0.0, false),
        |s| s["status"]["tick"].as_u64() >= Some(5) || s["status"]["last"].is_object(),
    );
    let done = wait(
        &status_file,
        child,
        "the episode to be judged",
        || remote.right(moved, 0.0, true),
        |s| s["status"]["last"].is_object() && s["status"]["judging"] == false,
    );
    // The panel: the ray from the grip, aimed at the record button, puts the pointer
    // there; the trigger clicks it (recording starts) and leaves the gripper open.
    let shown = wait(
        &status_file,
        child,
        "the panel's record button",
        || remote.right(moved, 0.0, false),
        |s| s["panel"]["record_button"].is_array() && s["panel"]["room_from_panel"].is_array(),
    );
    // Aimed at the button as the panel last drew it (its layout follows the status, so
    // the aim follows the latest drawing until the pointer is on the button's centre).
    let hand = Point3::new(
        f64::from(moved[0]),
        f64::from(moved[1]),
        f64::from(moved[2]),
    );
    let centre = |s: &Value| -> Option<[f64; 2]> {
        let b = &s["panel"]["record_button"];
        Some([
            (b[0].as_f64()? + b[2].as_f64()?) / 2.0,
            (b[1].as_f64()? + b[3].as_f64()?) / 2.0,
        ])
    };
    let aim = |s: &Value| -> Option<UnitQuaternion<f64>> {
        let p = &s["panel"];
        let room_from_panel = pose(&p["room_from_panel"]);
        let points = [0, 1].map(|k| p["size_points"][k].as_f64().unwrap());
        let size = [0, 1].map(|k| p["size_m"][k].as_f64().unwrap());
        let c = centre(s)?;
        let local = Point3::new(
            (c[0] / points[0] - 0.5) * size[0],
            (0.5 - c[1] / points[1]) * size[1],
            0.0,
        );
        let towards = (room_from_panel * local - hand).normalize();
        UnitQuaternion::rotation_between(&-Vector3::z(), &towards)
    };
    assert!(
        shown["panel"]["pointer"].is_null(),
        "the ray starts off the panel"
    );
    let on = wait(
        &status_file,
        child,
        "the pointer on the record button",
        || {
            if let Some(q) = status(&status_file).as_ref().and_then(aim) {
                remote.aim(&q);
            }
            remote.right(moved, 0.0, false);
        },
        |s| {
            let (Some(c), Some(x), Some(y)) = (
                centre(s),
                s["panel"]["pointer"][0].as_f64(),
                s["panel"]["pointer"][1].as_f64(),
            ) else {
                return false;
            };
            (x - c[0]).abs() < 2.0 && (y - c[1]).abs() < 2.0
        },
    );
    assert_eq!(on["status"]["recording"], false);
    let _ = wait(
        &status_file,
        child,
        "the trigger pulled on the panel",
        || remote.right(moved, 1.0, false),
        |s| s["trigger"].as_f64() == Some(1.0),
    );
    let clicked = wait(
        &status_file,
        child,
        "the click to start recording",
        || remote.right(moved, 0.0, false),
        |s| s["panel"]["clicks"].as_u64() >= Some(1) && s["status"]["recording"] == true,
    );
    let gap = clicked["gripper_gap_m"].as_f64().unwrap();
    assert!(
        gap > 0.03,
        "the trigger on the panel closed the gripper: gap {gap} m"
    );
    child.kill().unwrap();
    let _ = child.wait();
    assert_eq!(
        clicked["validation_errors"], 0,
        "validation errors while clicking: {}",
        clicked["validation_messages"]
    );
    assert_eq!(
        done["validation_errors"], 0,
        "validation errors while driving: {}",
        done["validation_messages"]
    );
    let last = &done["status"]["last"];
    let path = PathBuf::from(last["path"].as_str().expect("the episode's file"));
    assert!(path.exists(), "{}", path.display());
    // Read back: a whole episode file, operator `person`, input `xr`.
    let episode = vril_learn::episode::read_episode(&path).expect("the episode reads back");
    assert_eq!(episode.header.operator, "person");
    assert_eq!(episode.header.config["driver"]["input"], "xr");
    assert_eq!(episode.header.task, "reaching");
    assert_eq!(
        episode.samples.len() as u64,
        last["ticks"].as_u64().unwrap()
    );
    assert!(!episode.samples.is_empty());
    let _ = std::fs::remove_dir_all(&dir);
}
