//! The policy's side of the boundary, end to end: a policy driven by `run_policy`
//! receives rendered 160x120 RGB-D observations and the gripper's own readings, its
//! controls move the gripper, the task judges, and a bad control is an error.
#![allow(clippy::unwrap_used, clippy::expect_used)] // tests: a failed unwrap is a failed test

use nalgebra::Vector3;
use vril_render::{Gpu, GpuConfig, PolicyCamera};
use vril_sim::observation::Observation;
use vril_sim::policy::{Policy, StandStill, run_policy};
use vril_sim::tasks::{Episode, Split, TaskName};
use vril_sim::{Control, SimError};

/// Rises at 5 cm/s and remembers what it saw.
struct Rise {
    seen: Vec<Observation>,
}

impl Policy for Rise {
    fn act(&mut self, observation: &Observation) -> Result<Control, SimError> {
        self.seen.push(observation.clone());
        Ok(Control {
            omega: Vector3::zeros(),
            v: Vector3::new(0.0, 0.0, 0.05),
            g: 0.0,
        })
    }
}

fn camera() -> PolicyCamera {
    PolicyCamera::new(&Gpu::new(&GpuConfig::for_tests()).unwrap(), None).unwrap()
}

#[test]
fn a_policy_sees_rendered_frames_and_its_controls_move_the_gripper() {
    let mut cam = camera();
    let mut ep = Episode::new(TaskName::Reaching, Split::Test, 2).unwrap();
    let mut policy = Rise { seen: Vec::new() };
    let rollout = run_policy(&mut ep, &mut policy, &mut cam).unwrap();
    let limit = TaskName::Reaching.info().time_limit_ticks as usize;
    assert_eq!(policy.seen.len(), limit);
    assert_eq!(rollout.controls.len(), limit);
    assert!(
        !rollout.outcome.success,
        "rising past the bottle reached it"
    );

    let first = &policy.seen[0];
    assert_eq!(first.tick(), 0);
    assert_eq!((first.frame().width(), first.frame().height()), (160, 120));
    // The green bottle is in view, at a table-top distance.
    let green = first
        .frame()
        .rgb()
        .chunks(3)
        .zip(first.frame().depth_m())
        .filter(|(c, d)| {
            c[1] > c[0].saturating_add(30)
                && c[1] > c[2].saturating_add(30)
                && **d > 0.3
                && **d < 2.0
        })
        .count();
    assert!(green > 20, "{green} bottle pixels");
    // The observed gripper points rise as commanded: 5 cm/s for 2 s is 10 cm.
    let z = |o: &Observation| {
        (o.gripper_points()[2] + o.gripper_points()[5] + o.gripper_points()[8]) / 3.0
    };
    let rise = z(&policy.seen[20]) - z(first);
    assert!(
        (0.07..0.13).contains(&rise),
        "the observed gripper rose {rise:.3} m in 2 s"
    );
    // The first frame is the head camera's render of the initial state, nothing else.
    let fresh = Episode::new(TaskName::Reaching, Split::Test, 2).unwrap();
    let direct =
        vril_sim::observation::Camera::capture(&mut camera(), &fresh.world.scene()).unwrap();
    assert!(
        first.frame() == &direct,
        "the observation is not the camera's frame"
    );
}

#[test]
fn a_policy_that_stands_still_fails_and_a_non_finite_control_is_an_error() {
    let mut cam = camera();
    let mut ep = Episode::new(TaskName::Pushing, Split::Test, 1).unwrap();
    let rollout = run_policy(&mut ep, &mut StandStill, &mut cam).unwrap();
    assert!(!rollout.outcome.success);

    struct Broken;
    impl Policy for Broken {
        fn act(&mut self, o: &Observation) -> Result<Control, SimError> {
            Ok(Control {
                omega: Vector3::zeros(),
                v: Vector3::new(if o.tick() == 3 { f64::NAN } else { 0.0 }, 0.0, 0.0),
                g: 0.0,
            })
        }
    }
    let mut ep = Episode::new(TaskName::Reaching, Split::Train, 0).unwrap();
    let err = run_policy(&mut ep, &mut Broken, &mut cam)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("tick 3") && err.contains("not finite"),
        "{err}"
    );
}
