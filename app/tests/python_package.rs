//! vril from Python: the `vril` package (`python/`, installed into the test environment
//! by `scripts/test`) passes its own tests there: every task registered with Gymnasium
//! and accepted by its environment checker, the first observation of a seeded reset the
//! very frame `vril demo` records for that seed, a demonstration's controls replayed
//! through the environment judged a success (terminated, reward 1), doing nothing judged
//! a failure by the task's own name, bad input raised as Python errors.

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
