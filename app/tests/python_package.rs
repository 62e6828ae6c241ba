//! vril from Python: the `vril` package (`python/`, installed into the test environment
//! by `scripts/test`) passes its own tests there: every task registered with Gymnasium
//! and accepted by its environment checker, the first observation of a seeded reset the
//! very frame `vril demo` records for that seed, a demonstration's controls replayed
//! through the environment judged a success (terminated, reward 1), doing nothing judged
//! a failure by the task's own name, bad input raised as Python errors; and `vril export
//! lerobot`'s dataset opened by the real `lerobot` (0.4.4, its own environment) frame for
//! frame equal to vril's episodes, with LeRobot's ACT trained a few steps on it.

#![allow(clippy::expect_used)] // a test fails loudly

mod common;

use std::process::Command;

#[test]
fn the_python_package_passes_its_gymnasium_tests() {
    let python = common::python();
    let has_package = Command::new(&python)
        .args(["-c", "import vril, gymnasium"])
        .output()
        .expect("running the test Python");
    assert!(
        has_package.status.success(),
        "the `vril` Python package is not installed in {}: run scripts/test (it runs `pip install ./python` there): {}",
        python.display(),
        String::from_utf8_lossy(&has_package.stderr)
    );
    let scratch = common::temp_dir("python", "gymnasium");
    std::fs::create_dir_all(&scratch).expect("scratch directory");
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../python/tests/test_gymnasium.py"
    );
    let out = Command::new(&python)
        .arg(script)
        .arg(env!("CARGO_BIN_EXE_vril"))
        .arg(&scratch)
        .output()
        .expect("running python/tests/test_gymnasium.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "python/tests/test_gymnasium.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("7 passed"), "{stdout}");
    let _ = std::fs::remove_dir_all(&scratch);
}

/// The Python of LeRobot's own environment (`VRIL_LEROBOT_PYTHON`, else the one
/// `scripts/test` makes: lerobot 0.4.4 pins a torch and a rerun-sdk of its own).
fn lerobot_python() -> std::path::PathBuf {
    if let Some(p) = std::env::var_os("VRIL_LEROBOT_PYTHON") {
        return p.into();
    }
    let home = std::env::var_os("HOME").expect("HOME");
    let p = std::path::Path::new(&home).join(".cache/vril-lerobot-venv/bin/python");
    assert!(
        p.exists(),
        "no Python with lerobot: run scripts/test (it makes {})",
        p.display()
    );
    p
}

#[test]
fn vril_export_lerobot_writes_a_dataset_lerobot_opens_frame_for_frame_and_trains_act_on() {
    let scratch = common::temp_dir("python", "lerobot");
    let data = scratch.join("demos");
    common::record_demos("reaching", 2, &data);
    let data_s = data.to_str().expect("a UTF-8 path");
    let export = scratch.join("lerobot");
    let python = lerobot_python();
    let export_s = export.to_str().expect("a UTF-8 path");
    let python_s = python.to_str().expect("a UTF-8 path");
    // Bad input first: no dataset there, and a Python without lerobot, each named.
    let missing = common::vril()
        .args(["export", "lerobot", export_s, data_s, "--python", python_s])
        .output()
        .expect("running vril");
    let said = String::from_utf8_lossy(&missing.stderr);
    assert!(
        !missing.status.success() && said.contains("is not a vril dataset"),
        "{said}"
    );
    let without = common::vril()
        .args([
            "export",
            "lerobot",
            data_s,
            export_s,
            "--python",
            "/usr/bin/python3",
        ])
        .output()
        .expect("running vril");
    let said = String::from_utf8_lossy(&without.stderr);
    assert!(
        !without.status.success() && said.contains("cannot import both `vril` and `lerobot`"),
        "{said}"
    );
    assert!(
        !export.exists(),
        "a refused export left {}",
        export.display()
    );
    let out = common::vril()
        .args([
            "export",
            "lerobot",
            data_s,
            export_s,
            "--repo-id",
            "vril/test",
        ])
        .args(["--python", python_s])
        .output()
        .expect("running vril export lerobot");
    assert!(
        out.status.success(),
        "vril export lerobot: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../python/tests/test_lerobot.py"
    );
    let out = Command::new(&python)
        .arg(script)
        .arg(&data)
        .arg(&export)
        .arg(&scratch)
        .env("HF_HUB_OFFLINE", "1")
        .output()
        .expect("running python/tests/test_lerobot.py");
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "python/tests/test_lerobot.py failed:\n{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("3 passed"), "{stdout}");
    let _ = std::fs::remove_dir_all(&scratch);
}
