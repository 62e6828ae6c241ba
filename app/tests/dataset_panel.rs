//! The panel's dataset list: excluding and deleting episodes through the session keeps
//! the manifest consistent (a fresh open repairs nothing), keeps excluded files, and a
//! name that is not an episode is an error naming it.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use vril::teleop::session::{Request, Session, SessionConfig};
use vril_learn::dataset::{Dataset, EXCLUDED_DIR};
use vril_render::{Gpu, GpuConfig};
use vril_sim::tasks::{Split, TaskName};

#[test]
fn excluding_and_deleting_episodes_keeps_the_dataset_consistent() {
    let dir = common::temp_dir("panel", "dataset");
    let data = dir.join("data");
    let o = common::vril()
        .args(["demo", "--task", "reaching", "--episodes", "3", "--json"])
        .arg("--out")
        .arg(&data)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let gpu = Gpu::new(&GpuConfig::for_tests()).unwrap();
    let session = Session::start(
        &gpu,
        SessionConfig {
            task: TaskName::Reaching,
            split: Split::Train,
            first_seed: 0,
            out: Some(data.clone()),
            noise: false,
            realtime: false,
            input: vril::teleop::session::Input::Mouse,
            rerun: None,
            policy: None,
        },
    )
    .unwrap();
    let s = common::wait_for_status(&session, "the dataset's episodes", |s| {
        s.episodes.len() == 3
    });
    let (first, second, third) = (
        s.episodes[0].file.clone(),
        s.episodes[1].file.clone(),
        s.episodes[2].file.clone(),
    );
    session.request(Request::Exclude(first.clone()));
    session.request(Request::Delete(second.clone()));
    session.request(Request::Delete("../dataset.json".into()));
    let s = common::wait_for_status(&session, "one episode left and the bad name refused", |s| {
        s.episodes.len() == 1 && s.error.is_some()
    });
    assert_eq!(s.episodes[0].file, third);
    let error = s.error.unwrap();
    assert!(
        error.contains("../dataset.json") && error.contains("not an episode"),
        "{error}"
    );
    session.stop().unwrap();

    let (reopened, report) = Dataset::open(&data, "reaching").unwrap();
    assert!(report.is_clean(), "nothing to repair: {report:?}");
    let files: Vec<&str> = reopened
        .manifest()
        .episodes
        .iter()
        .map(|e| e.file.as_str())
        .collect();
    assert_eq!(files, [third.as_str()]);
    assert!(
        data.join(EXCLUDED_DIR).join(&first).exists(),
        "the excluded file is kept"
    );
    assert!(!data.join(&second).exists(), "the deleted file is gone");
    assert!(data.join("dataset.json").exists());
    let _ = std::fs::remove_dir_all(&dir);
}
