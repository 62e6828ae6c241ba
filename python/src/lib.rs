//! The native part of vril's Python package (`vril._native`): one episode of one task
//! driven through the same boundary `vril eval` drives a policy through. A step takes
//! the paper's control `u_t`, integrates it into the next gripper target from the target
//! the governor last let through, steps the world one 100 ms tick and renders the next
//! observation with the episode's own seeded sensor noise; the judge is the task's own,
//! run once at the tick limit (it acts on the world, as the paper's people did). What
//! crosses into Python is the [`Observation`] and the verdict, nothing of the simulator's
//! state.
//!
//! The Gymnasium classes around it are in `vril/envs.py`.

// pyo3's macros expand to code this workspace's lints would flag; the items they make
// are documented here.
#![allow(missing_docs)]

use nalgebra::Vector3;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBytes, PyDict};
use vril_render::quality::offset_view;
use vril_render::{
    CloudStyle, Frustum, Gpu, GpuConfig, OffscreenTarget, OperatorView, Overlays, PolicyCamera,
    RgbdTarget, SceneRenderer, SensorNoise, ViewCamera,
};
use vril_sim::control::{Control, compute_control, integrate_control};
use vril_sim::kinematics::Arm;
use vril_sim::observation::{Observation, POLICY_FRAME_HEIGHT, POLICY_FRAME_WIDTH};
use vril_sim::tasks::{Episode, Outcome, Split, TaskName};
use vril_sim::verdicts::is_active;

/// Width and height of `render()`'s operator view.
const VIEW_SIZE: (u32, u32) = (640, 480);

fn task_named(name: &str) -> PyResult<TaskName> {
    name.parse::<TaskName>()
        .map_err(|e| PyValueError::new_err(e.to_string()))
}

fn split_named(name: &str) -> PyResult<Split> {
    match name {
        "train" => Ok(Split::Train),
        "test" => Ok(Split::Test),
        other => Err(PyValueError::new_err(format!(
            "unknown split {other:?} (one of: train, test)"
        ))),
    }
}

fn runtime(what: &str, e: impl std::fmt::Display) -> PyErr {
    PyRuntimeError::new_err(format!("{what}: {e}"))
}

/// The operator's view of an episode: the head camera's 640x480 RGB-D frame drawn as the
/// gap-filled surface from a free camera behind and above the head.
struct View {
    renderer: SceneRenderer,
    source: RgbdTarget,
    view: OperatorView,
    target: OffscreenTarget,
}

/// One episode of one task at a time, stepped at 10 Hz.
#[pyclass(module = "vril._native")]
pub struct Env {
    task: TaskName,
    noise: bool,
    gpu: Gpu,
    camera: Option<PolicyCamera>,
    episode: Option<Episode>,
    observation: Option<Observation>,
    outcome: Option<Outcome>,
    view: Option<View>,
    /// The last tick the driver moved the target or changed the gripper.
    active_ticks: u32,
}

impl Env {
    /// One tick under control `a` (checked finite): integrate, step, then observe, or
    /// judge at the time limit.
    fn advance(&mut self, a: [f64; 7]) -> PyResult<()> {
        if self.outcome.is_some() {
            return Err(PyRuntimeError::new_err(
                "the episode is over (the judge has run): reset() it",
            ));
        }
        let Some(ep) = self.episode.as_mut() else {
            return Err(PyRuntimeError::new_err("reset() the environment first"));
        };
        let u = Control::from_array(a);
        let before = ep.world.robot().target(Arm::Right);
        let was_closed = ep.world.robot().gripper_closed(Arm::Right);
        let (target, closed) = integrate_control(&before, &u);
        ep.command(&target, closed)
            .map_err(|e| runtime("stepping the world", e))?;
        // The control the governor let through, as a recording counts it.
        let applied = compute_control(&before, &ep.world.robot().target(Arm::Right), closed);
        if is_active(&applied, was_closed, closed) {
            self.active_ticks = ep.ticks;
        }
        if ep.timed_out() {
            let outcome = ep
                .evaluate()
                .map_err(|e| runtime("judging the episode", e))?;
            self.outcome = Some(outcome);
            Ok(())
        } else {
            self.observe()
        }
    }

    fn observe(&mut self) -> PyResult<()> {
        let (Some(ep), Some(camera)) = (self.episode.as_ref(), self.camera.as_mut()) else {
            return Err(PyRuntimeError::new_err("reset() the environment first"));
        };
        self.observation = Some(ep.observe(camera).map_err(|e| runtime("observing", e))?);
        Ok(())
    }

    fn observation_tuple<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let Some(o) = &self.observation else {
            return Err(PyRuntimeError::new_err("reset() the environment first"));
        };
        let d = PyDict::new(py);
        d.set_item("rgb", PyBytes::new(py, o.frame().rgb()))?;
        let depth: Vec<u8> = o
            .frame()
            .depth_m()
            .iter()
            .flat_map(|x| x.to_le_bytes())
            .collect();
        d.set_item("depth", PyBytes::new(py, &depth))?;
        let history: Vec<f32> = o.gripper_history().iter().map(|&x| x as f32).collect();
        d.set_item("gripper_history", history)?;
        d.set_item("gripper_closed", o.gripper_closed())?;
        Ok(d)
    }

    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        if let Some(ep) = &self.episode {
            d.set_item("tick", ep.ticks)?;
            d.set_item("active_ticks", self.active_ticks)?;
            let s = ep.world.robot().governor_stats(Arm::Right);
            let g = PyDict::new(py);
            g.set_item("accepted", s.accepted)?;
            g.set_item("rejected_non_finite", s.rejected_non_finite)?;
            g.set_item("clamped_to_workspace", s.clamped_to_workspace)?;
            g.set_item("limited_translation", s.limited_translation)?;
            g.set_item("limited_rotation", s.limited_rotation)?;
            d.set_item("governor", g)?;
        }
        if let Some(o) = &self.outcome {
            d.set_item("success", o.success)?;
            d.set_item("verdict", &o.detail)?;
            let names: Vec<&str> = o.failures.iter().map(|f| f.name).collect();
            d.set_item("failure_modes", names)?;
            let details: Vec<&str> = o.failures.iter().map(|f| f.detail.as_str()).collect();
            d.set_item("failure_details", details)?;
        }
        Ok(d)
    }
}

#[pymethods]
impl Env {
    /// An environment of `task` (kebab-case, as `vril tasks` names them); `noise` turns
    /// the structured-light depth model on (as `vril eval` does by default).
    #[new]
    #[pyo3(signature = (task, noise = true))]
    fn new(task: &str, noise: bool) -> PyResult<Self> {
        let task = task_named(task)?;
        let gpu = Gpu::new(&GpuConfig::default())
            .map_err(|e| runtime("no graphics adapter for the head camera", e))?;
        Ok(Self {
            task,
            noise,
            gpu,
            camera: None,
            episode: None,
            observation: None,
            outcome: None,
            view: None,
            active_ticks: 0,
        })
    }

    /// The task's name.
    #[getter]
    fn task(&self) -> &'static str {
        self.task.as_str()
    }

    /// The episode's time limit in 10 Hz ticks.
    #[getter]
    fn time_limit_ticks(&self) -> u32 {
        self.task.info().time_limit_ticks
    }

    /// The policy frame's (height, width).
    #[getter]
    fn frame_shape(&self) -> (u32, u32) {
        (POLICY_FRAME_HEIGHT, POLICY_FRAME_WIDTH)
    }

    /// The farthest depth the head camera returns (m); beyond it, and where the sensor
    /// has no return, depth is 0.
    #[getter]
    fn max_depth_m(&self) -> f64 {
        vril_sim::CameraIntrinsics::carmine_1_09().max_depth_m
    }

    /// The graphics adapter the head camera renders on.
    #[getter]
    fn adapter(&self) -> String {
        self.gpu.adapter_line()
    }

    /// Starts initial state `seed` of `split` (`train` or `test`): the same state, and
    /// the same sensor noise, `vril eval --split SPLIT --seed SEED` starts from. Returns
    /// the first observation and the info.
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: u64,
        split: &str,
    ) -> PyResult<(Bound<'py, PyDict>, Bound<'py, PyDict>)> {
        let split = split_named(split)?;
        let task = self.task;
        let noise = self
            .noise
            .then(|| SensorNoise::for_episode(task, split, seed));
        let episode = Episode::new(task, split, seed).map_err(|e| runtime("the episode", e))?;
        let camera =
            PolicyCamera::new(&self.gpu, noise).map_err(|e| runtime("the head camera", e))?;
        self.episode = Some(episode);
        self.camera = Some(camera);
        self.outcome = None;
        self.active_ticks = 0;
        self.observe()?;
        Ok((self.observation_tuple(py)?, self.info(py)?))
    }

    /// One 100 ms tick under the control `u_t = (omega_x, omega_y, omega_z, v_x, v_y,
    /// v_z, g)` (rad/s, m/s in the base frame; the gripper closes at g >= 0.5). Returns
    /// (observation, success, done, info): `done` at the tick limit, when the task's
    /// judge has run and `success` is its verdict.
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        action: Vec<f64>,
    ) -> PyResult<(Bound<'py, PyDict>, bool, bool, Bound<'py, PyDict>)> {
        let Ok(a) = <[f64; 7]>::try_from(action.as_slice()) else {
            return Err(PyValueError::new_err(format!(
                "an action is 7 numbers (omega x, y, z, v x, y, z, gripper), got {}",
                action.len()
            )));
        };
        if let Some(i) = a.iter().position(|x| !x.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "action[{i}] is {} (every number of an action must be finite)",
                a[i]
            )));
        }
        self.advance(a)?;
        let success = self.outcome.as_ref().is_some_and(|o| o.success);
        let done = self.outcome.is_some();
        Ok((self.observation_tuple(py)?, success, done, self.info(py)?))
    }

    /// For the overhead benchmark (`python/bench/step_overhead.py`): `ticks` steps with
    /// a zero control, entirely inside Rust (what one tick of `vril eval` costs besides
    /// the policy), with the GIL released; returns the seconds they took. The episode
    /// must have that many ticks left before its time limit.
    fn bench_ticks(&mut self, py: Python<'_>, ticks: u32) -> PyResult<f64> {
        let left = self.episode.as_ref().map_or(0, |ep| {
            self.task.info().time_limit_ticks.saturating_sub(ep.ticks)
        });
        if ticks >= left {
            return Err(PyValueError::new_err(format!(
                "{ticks} ticks do not fit in the {left} left before the time limit"
            )));
        }
        py.detach(|| {
            let t = std::time::Instant::now();
            for _ in 0..ticks {
                self.advance([0.0; 7])?;
            }
            Ok(t.elapsed().as_secs_f64())
        })
    }

    /// The operator view now, 640x480 RGB bytes (row-major, top row first): the head
    /// camera's cloud from behind and above the head, with the task's overlays.
    fn render<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let Some(ep) = self.episode.as_ref() else {
            return Err(PyRuntimeError::new_err("reset() the environment first"));
        };
        if self.view.is_none() {
            let scene = ep.world.scene();
            let k = scene.head_camera.intrinsics;
            self.view = Some(View {
                renderer: SceneRenderer::new(&self.gpu),
                source: RgbdTarget::new(&self.gpu, k).map_err(|e| runtime("the view", e))?,
                view: OperatorView::new(&self.gpu),
                target: OffscreenTarget::new(&self.gpu, VIEW_SIZE.0, VIEW_SIZE.1)
                    .map_err(|e| runtime("the view", e))?,
            });
        }
        let Some(v) = self.view.as_mut() else {
            return Err(PyRuntimeError::new_err("no view"));
        };
        let scene = ep.world.scene();
        let head = scene.head_camera;
        v.renderer.upload(&scene);
        v.renderer.render(&mut v.source, &head.world_from_camera);
        let camera = ViewCamera {
            world_from_view: offset_view(
                &head.world_from_camera,
                Vector3::new(0.0, -0.15, -0.25),
                0.0,
                -12f64.to_radians(),
            ),
            frustum: Frustum::symmetric(
                60f64.to_radians(),
                f64::from(VIEW_SIZE.0) / f64::from(VIEW_SIZE.1),
            ),
        };
        let overlays = Overlays::from_scene(&scene, None);
        v.view
            .render(
                &v.source,
                &overlays,
                CloudStyle::Surface,
                &[v.target.eye(camera)],
            )
            .map_err(|e| runtime("the operator view", e))?;
        let rgba = v
            .target
            .read_rgba()
            .map_err(|e| runtime("reading the view", e))?;
        let rgb: Vec<u8> = rgba
            .chunks_exact(4)
            .flat_map(|p| [p[0], p[1], p[2]])
            .collect();
        Ok(PyBytes::new(py, &rgb))
    }
}

/// The summary `vril eval` reports of a list of episode verdicts (JSON in, JSON out:
/// the `results` and `summary` of an evaluation report).
#[pyfunction]
fn summarise(results_json: &str) -> PyResult<String> {
    let results: Vec<vril_sim::verdicts::EpisodeResult> = serde_json::from_str(results_json)
        .map_err(|e| PyValueError::new_err(format!("episode verdicts: {e}")))?;
    serde_json::to_string(&vril_sim::verdicts::summarise(&results))
        .map_err(|e| runtime("the summary", e))
}

/// An episode file as vril reads it for training (`vril-learn`'s reader: every chunk's
/// CRC checked, every length bounded): the header and verdict, and per tick the
/// observation (RGB, depth, gripper-point history, gripper state), the control `u_t` and
/// who was in control. Arrays come as little-endian bytes (`vril.read_episode` makes
/// them numpy arrays).
#[pyfunction]
fn read_episode<'py>(py: Python<'py>, path: std::path::PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let ep = py
        .detach(|| vril_learn::episode::read_episode(&path))
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    let d = PyDict::new(py);
    let h = &ep.header;
    d.set_item("path", ep.path.display().to_string())?;
    d.set_item("task", &h.task)?;
    d.set_item("split", &h.split)?;
    d.set_item("seed", h.seed)?;
    d.set_item("operator", &h.operator)?;
    d.set_item("success", ep.outcome.success)?;
    d.set_item("detail", &ep.outcome.detail)?;
    d.set_item("failures", ep.outcome.failures.clone())?;
    d.set_item("ticks", ep.samples.len())?;
    let (w, hgt) = ep
        .samples
        .first()
        .map_or((POLICY_FRAME_WIDTH, POLICY_FRAME_HEIGHT), |s| {
            (
                s.observation.frame().width(),
                s.observation.frame().height(),
            )
        });
    d.set_item("frame_shape", (hgt, w))?;
    let (mut rgb, mut depth, mut history, mut action) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut closed = Vec::new();
    let mut source = Vec::new();
    for s in &ep.samples {
        let f = s.observation.frame();
        rgb.extend_from_slice(f.rgb());
        depth.extend(f.depth_m().iter().flat_map(|x| x.to_le_bytes()));
        history.extend(
            s.observation
                .gripper_history()
                .iter()
                .flat_map(|&x| (x as f32).to_le_bytes()),
        );
        action.extend(
            s.control
                .to_array()
                .iter()
                .flat_map(|&x| (x as f32).to_le_bytes()),
        );
        closed.push(s.observation.gripper_closed());
        source.push(s.source.clone());
    }
    d.set_item("rgb", PyBytes::new(py, &rgb))?;
    d.set_item("depth", PyBytes::new(py, &depth))?;
    d.set_item("gripper_history", PyBytes::new(py, &history))?;
    d.set_item("action", PyBytes::new(py, &action))?;
    d.set_item("gripper_closed", closed)?;
    d.set_item("source", source)?;
    Ok(d)
}

/// A dataset directory's manifest (`dataset.json`, JSON text): its task and episodes,
/// read without repairing anything.
#[pyfunction]
fn read_manifest(dir: std::path::PathBuf) -> PyResult<String> {
    let manifest = vril_learn::dataset::Manifest::read(&dir)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    serde_json::to_string(&manifest).map_err(|e| runtime("the manifest", e))
}

/// The ten tasks' names, in the paper's order.
#[pyfunction]
fn tasks() -> Vec<&'static str> {
    TaskName::ALL.iter().map(|t| t.as_str()).collect()
}

/// A task's description, success rule, typical failures, split sizes and time limit.
#[pyfunction]
fn task_info<'py>(py: Python<'py>, task: &str) -> PyResult<Bound<'py, PyDict>> {
    let info = task_named(task)?.info();
    let d = PyDict::new(py);
    d.set_item("description", info.description)?;
    d.set_item("success_rule", info.success_rule)?;
    d.set_item("typical_failures", info.typical_failures.to_vec())?;
    d.set_item("train_states", info.train_states)?;
    d.set_item("test_states", info.test_states)?;
    d.set_item("time_limit_ticks", info.time_limit_ticks)?;
    Ok(d)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_function(wrap_pyfunction!(tasks, m)?)?;
    m.add_function(wrap_pyfunction!(task_info, m)?)?;
    m.add_function(wrap_pyfunction!(summarise, m)?)?;
    m.add_function(wrap_pyfunction!(read_episode, m)?)?;
    m.add_function(wrap_pyfunction!(read_manifest, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
