//! Helpers the CLI tests share: the `vril` binary, scratch directories, and the Python
//! tools `scripts/test` installs (the `mcap` reader, Rerun's `rerun` executable).
#![allow(dead_code, clippy::expect_used)] // each test binary uses some of these

use std::path::{Path, PathBuf};
use std::process::Command;

/// The `vril` binary under test.
pub fn vril() -> Command {
    Command::new(env!("CARGO_BIN_EXE_vril"))
}

/// An empty scratch directory path `vril-GROUP-NAME-PID` under the system's temp dir.
pub fn temp_dir(group: &str, name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vril-{group}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The Python with the `mcap` package and rerun-sdk (`VRIL_PYTHON`, else the venv
/// `scripts/test` makes).
pub fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("VRIL_PYTHON") {
        return PathBuf::from(p);
    }
    let home = std::env::var_os("HOME").expect("HOME");
    let p = Path::new(&home).join(".cache/vril-venv/bin/python");
    assert!(
        p.exists(),
        "no Python with the mcap package: run scripts/test (it makes {})",
        p.display()
    );
    p
}

/// Rerun's command-line tool beside that Python.
pub fn rerun_cli() -> PathBuf {
    let python = python();
    let bin = python.parent().expect("a venv bin directory").join("rerun");
    assert!(
        bin.exists(),
        "no rerun executable beside {}: run scripts/test (it installs rerun-sdk)",
        python.display()
    );
    bin
}

/// What `rerun rrd print` shows of `rrd`, after `rerun rrd verify` accepted it.
pub fn verified_rrd_contents(rrd: &Path) -> String {
    let v = Command::new(rerun_cli())
        .args(["rrd", "verify"])
        .arg(rrd)
        .output()
        .expect("running rerun rrd verify");
    assert!(
        v.status.success(),
        "rerun rrd verify: {}{}",
        String::from_utf8_lossy(&v.stdout),
        String::from_utf8_lossy(&v.stderr)
    );
    let p = Command::new(rerun_cli())
        .args(["rrd", "print"])
        .arg(rrd)
        .output()
        .expect("running rerun rrd print");
    String::from_utf8_lossy(&p.stdout).into_owned()
}

/// Runs `cmd`, which must succeed (the test fails with its standard error); its output.
pub fn succeed(cmd: &mut Command) -> std::process::Output {
    let out = cmd.output().expect("running vril");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Runs `cmd`, which must fail; its standard error.
pub fn failure(cmd: &mut Command) -> String {
    let o = cmd.output().expect("running vril");
    assert!(!o.status.success(), "{cmd:?} succeeded");
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Polls `session`'s status until `ok` holds (at most two minutes; a stopped session
/// fails at once), naming `what` it waited for.
pub fn wait_for_status(
    session: &vril::teleop::session::Session,
    what: &str,
    ok: impl Fn(&vril::teleop::session::Status) -> bool,
) -> vril::teleop::session::Status {
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
    loop {
        let s = session.status();
        if ok(&s) {
            return s;
        }
        assert!(
            s.error.is_none() || session.running(),
            "the session stopped: {s:?}"
        );
        assert!(
            std::time::Instant::now() < deadline,
            "waited for {what}: {s:#?}"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// The JSON file at `path` (a report a command wrote), failing the test if unreadable.
pub fn read_json(path: &Path) -> serde_json::Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

/// Records `episodes` scripted demonstrations of `task` into the dataset `out` (`vril
/// demo`), failing the test with its error otherwise.
pub fn record_demos(task: &str, episodes: u32, out: &Path) {
    let o = vril()
        .args(["demo", "--task", task, "--json", "--episodes"])
        .arg(episodes.to_string())
        .arg("--out")
        .arg(out)
        .output()
        .expect("running vril demo");
    assert!(
        o.status.success(),
        "vril demo: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

/// `vril eval --json` of the model directory `model` on the first `episodes` test states
/// of `task`: the summary it prints.
pub fn eval_summary(model: &Path, task: &str, episodes: u32) -> serde_json::Value {
    let o = vril()
        .args(["eval", "--task", task, "--json", "--episodes"])
        .arg(episodes.to_string())
        .arg("--model")
        .arg(model)
        .output()
        .expect("running vril eval");
    assert!(
        o.status.success(),
        "vril eval: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).expect("vril eval's JSON summary")
}
