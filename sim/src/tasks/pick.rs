//! Grasp-based tasks: (b) grasping, (g) grasp-and-place, (h) grasp-drop-push,
//! (i) grasp-place-x2. All grasp top-down with the right gripper.

use nalgebra::{Isometry3, Vector3};
use rand_pcg::Pcg64Mcg;

use super::{Episode, Outcome, Split, TaskInfo, TaskState};
use crate::SimError;
use crate::operator::{Segment, Style};
use crate::world::World;

pub(super) const GRASPING_INFO: TaskInfo = TaskInfo {
    description: "",
    success_rule: "",
    typical_failures: &[],
    train_states: None,
    test_states: None,
    time_limit_ticks: 100,
    table_i_length: 37,
    uses_left_arm: false,
};
pub(super) const GRASP_AND_PLACE_INFO: TaskInfo = GRASPING_INFO;
pub(super) const GRASP_PLACE_X2_INFO: TaskInfo = GRASPING_INFO;
pub(super) const GRASP_DROP_PUSH_INFO: TaskInfo = GRASPING_INFO;

fn todo_task() -> SimError {
    SimError::Config("not built yet".into())
}

pub(super) fn build_grasping(
    _w: &mut World,
    _s: Split,
    _r: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
    Err(todo_task())
}
pub(super) fn build_grasp_and_place(
    _w: &mut World,
    _s: Split,
    _r: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
    Err(todo_task())
}
pub(super) fn build_grasp_place_x2(
    _w: &mut World,
    _s: Split,
    _r: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
    Err(todo_task())
}
pub(super) fn build_grasp_drop_push(
    _w: &mut World,
    _s: Split,
    _r: &mut Pcg64Mcg,
) -> Result<TaskState, SimError> {
    Err(todo_task())
}
pub(super) fn plan_grasping(
    _e: &Episode,
    _k: usize,
    _f: &Isometry3<f64>,
    _s: &Style,
    _r: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    None
}
pub(super) fn plan_grasp_and_place(
    _e: &Episode,
    _k: usize,
    _f: &Isometry3<f64>,
    _s: &Style,
    _r: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    None
}
pub(super) fn plan_grasp_place_x2(
    _e: &Episode,
    _k: usize,
    _f: &Isometry3<f64>,
    _s: &Style,
    _r: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    None
}
pub(super) fn plan_grasp_drop_push(
    _e: &Episode,
    _k: usize,
    _f: &Isometry3<f64>,
    _s: &Style,
    _r: &mut Pcg64Mcg,
) -> Option<Vec<Segment>> {
    None
}
pub(super) fn evaluate_grasping(_e: &mut Episode) -> Result<Outcome, SimError> {
    Err(todo_task())
}
pub(super) fn evaluate_grasp_and_place(_e: &mut Episode) -> Result<Outcome, SimError> {
    Err(todo_task())
}
pub(super) fn evaluate_grasp_place_x2(_e: &mut Episode) -> Result<Outcome, SimError> {
    Err(todo_task())
}
pub(super) fn evaluate_grasp_drop_push(_e: &mut Episode) -> Result<Outcome, SimError> {
    Err(todo_task())
}
#[allow(dead_code)]
fn _unused(_: Vector3<f64>) {}
