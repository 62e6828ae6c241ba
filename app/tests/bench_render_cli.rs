//! `vril bench render` as a user runs it (on lavapipe in CI).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use std::process::Command;

#[test]
fn bench_render_prints_json_with_timings_hole_fractions_adapter_and_machine() {
    let out = Command::new(env!("CARGO_BIN_EXE_vril"))
        .args(["bench", "render", "--json", "--frames", "1"])
        .output()
        .expect("vril runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("stdout is JSON");
    for key in [
        "camera_160_ms",
        "camera_640_ms",
        "operator_720p_ms",
        "stereo_ms",
    ] {
        let ms = v[key].as_f64().unwrap_or(0.0);
        assert!(ms > 0.0 && ms.is_finite(), "{key} = {ms}");
    }
    let surface = v["hole_fraction"].as_f64().unwrap();
    let points = v["hole_fraction_points"].as_f64().unwrap();
    assert!(surface <= 0.01, "surface holes {surface}");
    assert!(
        points > 5.0 * surface,
        "points {points} vs surface {surface}"
    );
    assert!(!v["adapter"].as_str().unwrap().is_empty());
    assert!(v["machine"]["cores"].as_u64().unwrap_or(0) >= 1);
}

#[test]
fn bench_render_rejects_zero_frames() {
    let out = Command::new(env!("CARGO_BIN_EXE_vril"))
        .args(["bench", "render", "--frames", "0"])
        .output()
        .expect("vril runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--frames"));
}
