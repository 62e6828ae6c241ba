//! `--rerun web`: vril serves Rerun's web viewer and its gRPC stream on loopback, and a
//! real browser (Debian's Chromium, headless, WebGL on SwiftShader) shows the recording:
//! the test looks at the screenshot's pixels for the head camera's image and the cloud.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// Kills the child when the test ends, however it ends.
struct Killed(std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn the_web_viewer_shows_a_recorded_episode_in_a_headless_browser() {
    let dir = common::temp_dir("web", "viewer");
    let data = dir.join("data");
    let o = common::vril()
        .args([
            "demo",
            "--task",
            "reaching",
            "--episodes",
            "1",
            "--jobs",
            "1",
            "--json",
        ])
        .arg("--out")
        .arg(&data)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let mut view = Killed(
        common::vril()
            .arg("view")
            .arg(&data)
            .args(["--rerun", "web"])
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap(),
    );
    let stderr = view.0.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let deadline = Instant::now() + Duration::from_secs(120);
    let (mut url, mut lingering, mut seen) = (None, false, Vec::new());
    while !(url.is_some() && lingering) {
        let left = deadline.saturating_duration_since(Instant::now());
        let line = rx
            .recv_timeout(left)
            .unwrap_or_else(|_| panic!("no viewer URL; vril view said: {seen:#?}"));
        if let Some(u) = line.strip_prefix("Rerun web viewer: ") {
            url = Some(u.to_owned());
        }
        lingering |= line.contains("keeps serving");
        seen.push(line);
    }
    let url = url.unwrap();
    assert!(url.starts_with("http://127.0.0.1:"), "loopback only: {url}");
    assert!(
        url.contains("?url=rerun%2Bhttp%3A%2F%2F127%2E0%2E0%2E1%3A"),
        "{url}"
    );

    let shot = dir.join("web_viewer.png");
    // The head camera's image shows the table top's tan; the 3-D cloud, coloured by
    // depth, the far table edge's red. Both, or the recording is not there.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/browser_screenshot.py");
    let o = Command::new(common::python())
        .arg(&script)
        .arg(&url)
        .arg(&shot)
        .args(["--want", "190,162,130:5000", "--want", "200,45,12:2000"])
        .args(["--tolerance", "30", "--timeout", "180"])
        .output()
        .expect("running scripts/browser_screenshot.py");
    let report = String::from_utf8_lossy(&o.stdout).into_owned();
    println!("{report}");
    assert!(
        o.status.success(),
        "the web viewer ({url}) did not show the recording: {report} {} (screenshot {})",
        String::from_utf8_lossy(&o.stderr),
        shot.display()
    );
    let snapshot = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots/web_viewer.png");
    if std::env::var_os("VRIL_UPDATE_SNAPSHOTS").is_some() {
        std::fs::copy(&shot, &snapshot).unwrap();
    }
    let _ = std::fs::remove_dir_all(&dir);
}
