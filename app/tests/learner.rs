//! The learner trains off the UI thread: a background run on a recorded dataset reports
//! every step's loss, validates, finishes a model the session can replay, and stops early
//! when asked (leaving a model too).
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::time::{Duration, Instant};

use vril::teleop::learner::{BackgroundEvaluation, BackgroundTraining};
use vril_sim::tasks::TaskName;

fn wait(t: &BackgroundTraining) -> vril::teleop::learner::TrainingProgress {
    let deadline = Instant::now() + Duration::from_secs(600);
    while !t.finished() {
        assert!(
            Instant::now() < deadline,
            "training never ended: {:?}",
            t.progress().step
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    t.progress()
}

#[test]
fn background_training_reports_its_losses_and_leaves_a_model_to_replay() {
    let dir = common::temp_dir("learner", "train");
    let data = dir.join("data");
    common::record_demos("reaching", 6, &data);

    let t = BackgroundTraining::start(data.clone(), dir.join("model"), 30).unwrap();
    let p = wait(&t);
    let summary = p.finished.clone().unwrap().expect("training succeeded");
    assert_eq!(summary.steps, 30);
    assert_eq!(p.step, 30);
    assert_eq!(p.train.len(), 30, "one loss per step");
    assert!(p.train.iter().all(|l| l[1].is_finite() && l[1] > 0.0));
    assert!(!p.validation.is_empty(), "validated along the way");
    let maker = vril::teleop::policy_maker(&t.model).expect("the model loads");
    assert!(maker().is_ok(), "a replay policy is made from it");

    // The panel's evaluation of it: `vril eval`'s table, episode by episode, off the UI
    // thread; the same verdicts as the command gives.
    let e = BackgroundEvaluation::start(t.model.clone(), TaskName::Reaching, 2).unwrap();
    let deadline = Instant::now() + Duration::from_secs(600);
    while !e.finished() {
        assert!(Instant::now() < deadline, "the evaluation never ended");
        std::thread::sleep(Duration::from_millis(50));
    }
    let p = e.progress();
    let report = p.finished.clone().unwrap().expect("the evaluation ran");
    assert!(report.complete);
    assert_eq!(
        p.results, report.results,
        "every episode was reported as judged"
    );
    assert_eq!(p.summary(), report.summary);
    let cli = common::eval_summary(&t.model, "reaching", 2);
    // Both through JSON text: the same numbers print the same digits, and parse back
    // the same way (`to_value` would keep the exact f64 that a parse may miss by an ulp).
    let panel: serde_json::Value =
        serde_json::from_str(&serde_json::to_string(&report.summary).unwrap()).unwrap();
    assert_eq!(cli, panel);
    // Stopped at once, it ends with the episodes judged so far, marked incomplete.
    let stopped = BackgroundEvaluation::start(t.model.clone(), TaskName::Reaching, 50).unwrap();
    stopped.stop();
    while !stopped.finished() {
        std::thread::sleep(Duration::from_millis(50));
    }
    let report = stopped
        .progress()
        .finished
        .unwrap()
        .expect("a stopped evaluation ends");
    assert!(!report.complete && report.results.len() < 50);

    // Stopped at once, a run still ends with a model (the checkpoint resumes).
    let early = BackgroundTraining::start(data, dir.join("model-early"), 100_000).unwrap();
    early.stop();
    let p = wait(&early);
    let summary = p
        .finished
        .clone()
        .unwrap()
        .expect("a stopped run ends cleanly");
    assert!(
        summary.steps < 100_000,
        "stopped early at {}",
        summary.steps
    );
    assert!(vril::teleop::policy_maker(&early.model).is_ok());
    let _ = std::fs::remove_dir_all(&dir);
}
