//! Taking over from a policy mid-replay, at the teleoperation session (the window is
//! only its input): the target does not jump at the hand-over, the robot goes on from
//! where it is, and the episode flags exactly the ticks the person controlled.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

mod common;

use std::sync::Arc;

use nalgebra::{Translation3, Vector3};
use vril::teleop::mind::{Opaque, ReplayPolicy};
use vril::teleop::session::{Driver, PolicyMaker, Request, Session, SessionConfig};
use vril_render::{Gpu, GpuConfig};
use vril_sim::observation::Observation;
use vril_sim::policy::Policy;
use vril_sim::tasks::{Split, TaskName};
use vril_sim::{Control, GovernorConfig, SimError};

/// A policy that slides the gripper forward at 5 cm/s with the gripper open.
struct Forward;

impl Policy for Forward {
    fn act(&mut self, _o: &Observation) -> Result<Control, SimError> {
        Ok(Control {
            omega: Vector3::zeros(),
            v: Vector3::new(0.05, 0.0, 0.0),
            g: 0.0,
        })
    }
}

/// The right gripper in the session's latest scene.
fn right_gripper(session: &Session) -> vril_sim::scene::GripperOverlay {
    let (scene, _) = session.scene();
    scene
        .expect("a scene")
        .grippers
        .iter()
        .find(|g| g.arm == vril_sim::Arm::Right)
        .cloned()
        .expect("the right gripper")
}

#[test]
fn taking_over_a_replay_continues_from_the_current_target_and_flags_the_persons_ticks() {
    let gpu = Gpu::new(&GpuConfig::for_tests()).unwrap();
    let dir = common::temp_dir("takeover", "replay");
    let maker: PolicyMaker = Arc::new(|| Ok(Box::new(Opaque(Forward)) as Box<dyn ReplayPolicy>));
    let mut session = Session::start(
        &gpu,
        SessionConfig {
            task: TaskName::Reaching,
            split: Split::Train,
            first_seed: 0,
            out: Some(dir.clone()),
            noise: false,
            realtime: true,
            input: vril::teleop::session::Input::Mouse,
            rerun: None,
            policy: Some(maker),
        },
    )
    .unwrap();
    session.request(Request::Replay);
    let s = common::wait_for_status(&session, "the replay's tenth tick", |s| {
        s.driver == Driver::Policy && s.recording && s.tick >= 10
    });
    assert!(s.took_over_at.is_none());
    session.request(Request::TakeOver);
    let s = common::wait_for_status(&session, "the take-over", |s| s.driver == Driver::Person);
    let took_over_at = s.took_over_at.expect("the hand-over tick");
    assert!(took_over_at >= 10, "{s:?}");
    // The person now moves the target 3 cm up, from where the policy left it.
    let right = right_gripper(&session);
    let up = Translation3::new(0.0, 0.0, 0.03) * right.world_from_target;
    session.set_hand(s.episode, &up, false);
    common::wait_for_status(&session, "ten of the person's ticks", |s| {
        s.tick >= took_over_at + 10
    });
    session.request(Request::StopRecording);
    let s = common::wait_for_status(&session, "the verdict", |s| {
        s.last.is_some() && !s.recording
    });
    let last = s.last.clone().unwrap();
    let status = session.stop().unwrap();
    assert!(status.error.is_none(), "{status:?}");

    let file = vril_learn::episode::read_episode(last.path.as_ref().unwrap()).unwrap();
    assert_eq!(file.header.operator, "policy");
    let sources: Vec<&str> = file.samples.iter().map(|s| s.source.as_str()).collect();
    let k = took_over_at as usize;
    assert!(sources.len() > k + 5, "{} ticks", sources.len());
    assert!(
        sources[..k].iter().all(|s| *s == "policy") && sources[k..].iter().all(|s| *s == "person"),
        "ticks before {k} are the policy's, the rest the person's: {sources:?}"
    );
    // The policy moved the target forward tick by tick ...
    let targets: Vec<Vector3<f64>> = file
        .samples
        .iter()
        .map(|s| s.base_from_target.translation.vector)
        .collect();
    let step = |t: usize| (targets[t] - targets[t - 1]).norm();
    assert!(
        (2..k).all(|t| (step(t) - 0.005).abs() < 1e-6),
        "the policy's 5 mm a tick: {:?}",
        (2..k).map(step).collect::<Vec<_>>()
    );
    // ... and the person's first tick holds it where it was: no jump at the hand-over.
    assert!(
        step(k) < 1e-9,
        "the target jumped {} m at the hand-over",
        step(k)
    );
    let limit = GovernorConfig::default().max_translation_per_tick_m;
    let largest = (1..targets.len()).map(step).fold(0.0, f64::max);
    assert!(
        largest <= limit + 1e-9,
        "largest step {largest} m, limit {limit} m"
    );
    // The person's 3 cm up arrived after the hand-over and was followed.
    let end = targets.last().unwrap();
    assert!(
        (end.z - (targets[k].z + 0.03)).abs() < 1e-6,
        "the person's target: {end:?} from {:?}",
        targets[k]
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn opening_a_recorded_episode_plays_it_back_from_its_initial_state_without_recording_it() {
    let gpu = Gpu::new(&GpuConfig::for_tests()).unwrap();
    let dir = common::temp_dir("takeover", "open");
    common::record_demos("reaching", 1, &dir);
    let (dataset, _) = vril_learn::dataset::Dataset::open(&dir, "reaching").unwrap();
    let name = dataset.manifest().episodes[0].file.clone();
    let recorded = vril_learn::episode::read_episode(&dir.join(&name)).unwrap();
    drop(dataset);
    let last = recorded.samples.last().unwrap();
    let (end, closed) = vril_sim::integrate_control(&last.base_from_target, &last.control);

    let session = Session::start(
        &gpu,
        SessionConfig {
            task: TaskName::Reaching,
            split: Split::Train,
            first_seed: 5,
            out: Some(dir.clone()),
            noise: false,
            realtime: false,
            input: vril::teleop::session::Input::Mouse,
            rerun: None,
            policy: None,
        },
    )
    .unwrap();
    session.request(Request::Open(name.clone()));
    let s = common::wait_for_status(&session, "the playback", |s| s.driver == Driver::Playback);
    assert_eq!(
        s.seed, recorded.header.seed,
        "the episode's own initial state"
    );
    assert_eq!(
        s.playing.as_ref().map(|p| p.file.as_str()),
        Some(name.as_str())
    );
    let s = common::wait_for_status(&session, "the playback's end", |s| {
        s.driver == Driver::Person && s.playing.is_none()
    });
    assert!(s.took_over_at.is_none(), "nobody took over: {s:?}");
    assert!(!s.recording, "a playback is not recorded again");
    let right = right_gripper(&session);
    let gap = (right.world_from_target.translation.vector - end.translation.vector).norm();
    assert!(
        gap < 1e-3,
        "the playback ends at the recording's last target: {gap} m away"
    );
    assert_eq!(right.closed, closed, "and with its gripper state");
    let status = session.stop().unwrap();
    assert!(status.error.is_none(), "{status:?}");
    assert_eq!(status.kept, 0);
    let (dataset, _) = vril_learn::dataset::Dataset::open(&dir, "reaching").unwrap();
    assert_eq!(
        dataset.manifest().episodes.len(),
        1,
        "nothing new in the dataset"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
