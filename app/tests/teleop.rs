//! `vril teleop` as a person uses it: a real window on a real X server (Xvfb), real
//! input events through the server (xdotool's XTEST), lavapipe rendering. The test waits
//! on the app's status file, never on fixed sleeps, and every wait has a generous
//! deadline that fails with the last status it saw.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// An X server of our own, for one test.
struct Xvfb {
    child: Child,
    display: String,
}

impl Xvfb {
    fn start(tag: u32) -> Self {
        let n = 100 + (std::process::id() % 300) * 3 + tag;
        let display = format!(":{n}");
        let socket = PathBuf::from(format!("/tmp/.X11-unix/X{n}"));
        let _ = std::fs::remove_file(&socket);
        let child = Command::new("Xvfb")
            .args([
                display.as_str(),
                "-screen",
                "0",
                "1600x900x24",
                "-nolisten",
                "tcp",
            ])
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("starting Xvfb (scripts/test installs Debian's xvfb)");
        let deadline = Instant::now() + Duration::from_secs(20);
        while !socket.exists() {
            assert!(Instant::now() < deadline, "Xvfb {display} did not start");
            std::thread::sleep(Duration::from_millis(50));
        }
        Self { child, display }
    }

    fn xdotool(&self, args: &[&str]) -> String {
        let o = Command::new("xdotool")
            .args(args)
            .env("DISPLAY", &self.display)
            .output()
            .expect("running xdotool (scripts/test installs it)");
        assert!(
            o.status.success(),
            "xdotool {args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        String::from_utf8_lossy(&o.stdout).into_owned()
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn read_status(path: &Path) -> Option<Value> {
    let bytes = std::fs::read(path).ok()?;
    serde_json::from_slice(&bytes).ok()
}

/// Polls the status file until `ok` holds, for at most `seconds`.
fn wait_for(path: &Path, what: &str, seconds: u64, ok: impl Fn(&Value) -> bool) -> Value {
    let deadline = Instant::now() + Duration::from_secs(seconds);
    loop {
        let s = read_status(path);
        if let Some(s) = &s
            && ok(s)
        {
            return s.clone();
        }
        assert!(
            Instant::now() < deadline,
            "waited {seconds} s for {what}; last status: {s:#?}"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn xyz(v: &Value) -> [f64; 3] {
    let a = v.as_array().expect("[x, y, z]");
    [0, 1, 2].map(|i| a[i].as_f64().expect("a number"))
}

fn distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Mean absolute difference (0-255) of two screenshots averaged down to 80x45.
fn image_difference(a: &Path, b: &Path) -> f64 {
    let script = "import sys\nfrom PIL import Image, ImageChops, ImageStat\n\
        a = Image.open(sys.argv[1]).convert('RGB').resize((80, 45), Image.BOX)\n\
        b = Image.open(sys.argv[2]).convert('RGB').resize((80, 45), Image.BOX)\n\
        print(sum(ImageStat.Stat(ImageChops.difference(a, b)).mean) / 3)\n";
    let o = Command::new(common::python())
        .args(["-c", script])
        .arg(a)
        .arg(b)
        .output()
        .expect("running Python (PIL)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .trim()
        .parse()
        .expect("a number")
}

#[test]
fn a_person_drags_the_target_closes_the_gripper_and_records_an_episode_through_the_window() {
    let x = Xvfb::start(0);
    let dir = common::temp_dir("teleop", "window");
    std::fs::create_dir_all(&dir).unwrap();
    let status = dir.join("status.json");
    let data = dir.join("data");
    let app = start_teleop(&x, &data, &status, &[]);
    let (wx, wy, ww, wh) = focused_window(&x);
    assert_eq!((ww, wh), (1280, 720), "the window's size");
    // The pointer over the 3-D view (left of the 260-point panel).
    let (cx, cy) = (wx + (ww - 260) / 2, wy + wh / 2);
    x.xdotool(&["mousemove", &cx.to_string(), &cy.to_string()]);

    // Enter: a fresh seeded state, recording.
    x.xdotool(&["key", "Return"]);
    let s = wait_for(&status, "recording", 60, |s| {
        s["status"]["recording"] == true
    });
    let before = xyz(&s["hand_target"]);

    // Drag the target 80 pixels right, in steps the window sees as a drag.
    x.xdotool(&["mousedown", "1"]);
    for _ in 0..8 {
        x.xdotool(&["mousemove_relative", "--", "10", "0", "sleep", "0.05"]);
    }
    x.xdotool(&["mouseup", "1"]);
    let s = wait_for(&status, "the target to move", 30, |s| {
        distance(xyz(&s["hand_target"]), before) > 0.05
    });
    let after = xyz(&s["hand_target"]);
    // The free camera looks along +x from behind the robot: right on screen is -y.
    let moved = [
        after[0] - before[0],
        after[1] - before[1],
        after[2] - before[2],
    ];
    assert!(
        moved[1] < -0.05
            && moved[0].abs() < 0.5 * moved[1].abs()
            && moved[2].abs() < 0.5 * moved[1].abs(),
        "a drag to the right moves the target to the robot's right: {moved:?}"
    );

    // Space closes the gripper; the robot follows the target within 1 cm.
    x.xdotool(&["key", "space"]);
    let s = wait_for(&status, "the gripper to follow and close", 60, |s| {
        let (hand, tool, target) = (
            xyz(&s["hand_target"]),
            xyz(&s["tool"]),
            xyz(&s["robot_target"]),
        );
        distance(hand, target) < 1e-3
            && distance(tool, target) < 0.01
            && s["gripper_gap_m"].as_f64().is_some_and(|g| g < 0.01)
    });
    assert!(
        s["worst_input_to_target_steps"].as_u64() <= Some(100),
        "an input reaches the controller within one control tick (100 physics steps): {s:#}"
    );

    // Enter again: judged and kept (a failure: nothing was grasped).
    x.xdotool(&["key", "Return"]);
    let s = wait_for(&status, "the episode to be judged", 120, |s| {
        s["status"]["last"].is_object() && s["status"]["recording"] == false
    });
    let last = &s["status"]["last"];
    let episode = PathBuf::from(last["path"].as_str().expect("the episode's path"));

    // The window after the reset, against its snapshot.
    wait_for(&status, "the next episode's view", 60, |s| {
        s["status"]["tick"].as_u64() >= Some(20)
    });
    let shot = dir.join("teleop_desktop.png");
    let diff = screenshot_against(&x, (wx, wy, ww, wh), &shot, "teleop_desktop.png");
    assert!(
        diff < 6.0,
        "the window ({}) differs from its snapshot by {diff:.2} of 255",
        shot.display()
    );

    // Escape closes the window cleanly, with the report on stdout.
    x.xdotool(&["key", "Escape"]);
    let out = app.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "vril teleop: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: Value = serde_json::from_slice(&out.stdout).expect("the JSON report");
    assert_eq!(report["xr_fallback"], Value::Null);

    // The episode reads back as a person's demonstration.
    let file = vril_learn::episode::read_episode(&episode).unwrap();
    assert_eq!(file.header.operator, "person");
    assert_eq!(file.header.task, "reaching");
    assert!(
        !file.outcome.success,
        "nothing was grasped: {:?}",
        file.outcome
    );
    assert_eq!(file.samples.len() as u64, last["ticks"].as_u64().unwrap());
    assert!(file.samples.len() >= 5, "{} ticks", file.samples.len());
    assert!(
        file.samples.last().unwrap().observation.gripper_closed(),
        "the trigger closed the gripper in the recording"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `vril teleop --task reaching --stride 2 --json` (and `extra`) on the X server `x`,
/// recording into `data` and reporting into `status`, once it has drawn a few frames.
fn start_teleop(x: &Xvfb, data: &Path, status: &Path, extra: &[&str]) -> Child {
    let app = common::vril()
        .args(["teleop", "--task", "reaching", "--stride", "2", "--json"])
        .args(extra)
        .arg("--out")
        .arg(data)
        .arg("--status-file")
        .arg(status)
        .env("DISPLAY", &x.display)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("starting vril teleop");
    wait_for(status, "the first frames", 120, |s| {
        s["frames"].as_u64() > Some(5)
    });
    app
}

/// The window's screen rectangle `(x, y, width, height)`, focused (no window manager
/// gives it focus: the test does, as a person's click would).
fn focused_window(x: &Xvfb) -> (i64, i64, i64, i64) {
    let window = x.xdotool(&["search", "--name", "^vril teleop$"]);
    let window = window.lines().next().expect("the window").to_owned();
    let geometry = x.xdotool(&["getwindowgeometry", "--shell", &window]);
    let field = |k: &str| -> i64 {
        geometry
            .lines()
            .find_map(|l| l.strip_prefix(&format!("{k}=")))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{k} in {geometry}"))
    };
    x.xdotool(&["windowfocus", "--sync", &window]);
    (field("X"), field("Y"), field("WIDTH"), field("HEIGHT"))
}

/// A screenshot of the window into `shot`, compared with the snapshot `name` (written
/// when missing or when `VRIL_UPDATE_SNAPSHOTS` is set): the mean difference (0-255).
fn screenshot_against(x: &Xvfb, rect: (i64, i64, i64, i64), shot: &Path, name: &str) -> f64 {
    let (wx, wy, ww, wh) = rect;
    let grab = format!(
        "from PIL import ImageGrab\nImageGrab.grab(bbox=({wx}, {wy}, {}, {}), xdisplay='{}').save('{}')\n",
        wx + ww,
        wy + wh,
        x.display,
        shot.display()
    );
    let o = Command::new(common::python())
        .args(["-c", &grab])
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "screenshot: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let snapshot = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/snapshots")
        .join(name);
    if std::env::var_os("VRIL_UPDATE_SNAPSHOTS").is_some() || !snapshot.exists() {
        std::fs::create_dir_all(snapshot.parent().unwrap()).unwrap();
        std::fs::copy(shot, &snapshot).unwrap();
    }
    let diff = image_difference(shot, &snapshot);
    println!("{name}: the screenshot differs from the snapshot by {diff:.2} of 255");
    diff
}

#[test]
fn the_panel_trains_evaluates_replays_and_hands_over_through_the_window() {
    // Six scripted demonstrations to learn from.
    let dir = common::temp_dir("teleop", "panel");
    std::fs::create_dir_all(&dir).unwrap();
    let data = dir.join("data");
    common::record_demos("reaching", 6, &data);

    let x = Xvfb::start(2);
    let status = dir.join("status.json");
    let app = start_teleop(
        &x,
        &data,
        &status,
        &["--train-steps", "20", "--eval-episodes", "2"],
    );
    let rect = focused_window(&x);
    let (cx, cy) = (rect.0 + (rect.2 - 260) / 2, rect.1 + rect.3 / 2);
    x.xdotool(&["mousemove", &cx.to_string(), &cy.to_string()]);

    // L: the learner trains on the dataset in the background, and its model becomes the
    // one P replays.
    x.xdotool(&["key", "l"]);
    wait_for(&status, "the training to start", 60, |s| {
        s["learner"]["training"].is_array() || s["learner"]["model"].is_string()
    });
    let s = wait_for(&status, "the training to finish", 300, |s| {
        s["learner"]["training"].is_null() && s["learner"]["model"].is_string()
    });
    let note = s["learner"]["note"].as_str().unwrap();
    assert!(note.starts_with("trained 20 steps"), "{note}");
    let model = PathBuf::from(s["learner"]["model"].as_str().unwrap());
    assert_eq!(model, data.with_extension("model"));

    // V: the evaluation table of `vril eval`, on test states, from the panel.
    x.xdotool(&["key", "v"]);
    let s = wait_for(&status, "the evaluation to finish", 300, |s| {
        s["learner"]["evaluation"].is_object() && s["learner"]["evaluating"].is_null()
    });
    assert_eq!(s["learner"]["evaluation_complete"], true);
    let panel = s["learner"]["evaluation"].clone();
    assert_eq!(panel["episodes"], 2);
    let cli = common::eval_summary(&model, "reaching", 2);
    assert_eq!(panel, cli, "the panel's table is `vril eval`'s");

    // The panel with its loss curves and the table, against its snapshot (the README's).
    let shot = dir.join("teleop_panel.png");
    let diff = screenshot_against(&x, rect, &shot, "teleop_panel.png");
    assert!(
        diff < 6.0,
        "the panel ({}) differs from its snapshot by {diff:.2} of 255",
        shot.display()
    );

    // P replays the model just trained; T takes over from it.
    x.xdotool(&["key", "p"]);
    wait_for(&status, "the replay", 60, |s| {
        s["status"]["driver"] == "policy" && s["status"]["tick"].as_u64() >= Some(3)
    });
    x.xdotool(&["key", "t"]);
    let s = wait_for(&status, "the take-over", 60, |s| {
        s["status"]["driver"] == "person"
    });
    assert!(s["status"]["took_over_at"].as_u64().is_some(), "{s:#}");

    // Escape: the replay's recording is judged and kept, the window closes cleanly.
    x.xdotool(&["key", "Escape"]);
    let out = app.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "vril teleop: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn xr_without_a_runtime_says_what_is_missing_and_opens_the_desktop_window() {
    let x = Xvfb::start(1);
    let o = common::vril()
        .args([
            "teleop", "--task", "reaching", "--xr", "--frames", "5", "--json",
        ])
        .env("DISPLAY", &x.display)
        .env_remove("XR_RUNTIME_JSON")
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "vril teleop --xr: {stderr}");
    let report: Value = serde_json::from_slice(&o.stdout).expect("the JSON report");
    let why = report["xr_fallback"].as_str().expect("a fallback reason");
    assert!(
        why.contains("runtime") && why.contains("install") && why.contains("Monado"),
        "names the missing runtime and how to get one: {why}"
    );
    assert!(stderr.contains("starting the desktop window"), "{stderr}");
    assert_eq!(report["frames"], 5, "the desktop window ran instead");
}

#[test]
fn without_a_display_teleop_says_so_instead_of_panicking() {
    let stderr = common::failure(
        common::vril()
            .args(["teleop", "--task", "reaching", "--frames", "3"])
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY"),
    );
    assert!(stderr.contains("display"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}
