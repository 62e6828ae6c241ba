//! The teleoperation panel: the session's status, the record, reset, replay and
//! take-over buttons, the learner (train on the dataset, the loss curves, evaluate the
//! model on test states) and the dataset's episodes. The desktop shows it beside the
//! view ([`super::desktop`]); the headset as a quad in the scene that the controller's
//! ray clicks ([`super::headset`]). Both draw it with [`contents`] from one
//! [`Learner`]'s state, so what a person can do is the same in both.

use std::path::PathBuf;

use vril_render::{Gpu, wgpu};

use super::learner::{
    BackgroundEvaluation, BackgroundTraining, EvaluationProgress, TrainingProgress,
};
use super::session::{Driver, Request, Session, Status};

/// What the panel asked for this frame.
#[derive(Debug, Default)]
pub struct PanelActions {
    /// Take over from the policy or the playback.
    pub take_over: bool,
    /// Start training on the dataset.
    pub train: bool,
    /// Stop the training run.
    pub stop_training: bool,
    /// The training steps were changed to this.
    pub train_steps: Option<u64>,
    /// Start evaluating the model.
    pub evaluate: bool,
    /// Stop the evaluation.
    pub stop_evaluation: bool,
    /// The test states were changed to this many.
    pub eval_episodes: Option<u64>,
    /// Requests to the session (record, reset, replay, open, exclude, delete).
    pub requests: Vec<Request>,
    /// Where the record/stop button is (points), for programs that point at it.
    pub record_button: Option<egui::Rect>,
}

/// The learner's state: the dataset it trains on, the run in progress or the last
/// one's curves, the model the session replays and its evaluation.
pub struct Learner {
    /// The dataset episodes are recorded into (none: practice only).
    pub dataset: Option<PathBuf>,
    /// The training run in progress.
    pub training: Option<BackgroundTraining>,
    /// The last finished training run's curves (the panel keeps showing them).
    pub last_training: Option<TrainingProgress>,
    /// Steps of the next training run.
    pub train_steps: u64,
    /// The last message (a finished run, an error).
    pub note: String,
    /// The model the session replays (given, or trained in the panel).
    pub model: Option<PathBuf>,
    /// The evaluation in progress.
    pub evaluation: Option<BackgroundEvaluation>,
    /// Test states of the next evaluation.
    pub eval_episodes: u64,
    /// The last finished (or stopped) evaluation's table.
    pub last_eval: Option<(crate::eval::EvalSummary, bool)>,
}

/// What the learner section shows.
pub struct LearnerView {
    dataset: bool,
    progress: Option<TrainingProgress>,
    last_training: Option<TrainingProgress>,
    steps: u64,
    note: String,
    model: Option<String>,
    evaluation: Option<EvaluationProgress>,
    eval_episodes: u64,
    last_eval: Option<(crate::eval::EvalSummary, bool)>,
}

impl LearnerView {
    /// A training run is in progress.
    pub fn training(&self) -> bool {
        self.progress.is_some()
    }

    /// An evaluation is in progress.
    pub fn evaluating(&self) -> bool {
        self.evaluation.is_some()
    }

    /// There is a dataset to train on.
    pub fn has_dataset(&self) -> bool {
        self.dataset
    }

    /// There is a model to evaluate.
    pub fn has_model(&self) -> bool {
        self.model.is_some()
    }
}

impl Learner {
    /// Nothing trained yet; `model` is the one the session replays, if any.
    pub fn new(
        dataset: Option<PathBuf>,
        model: Option<PathBuf>,
        train_steps: u64,
        eval_episodes: u64,
    ) -> Self {
        Self {
            dataset,
            training: None,
            last_training: None,
            train_steps,
            note: String::new(),
            model,
            evaluation: None,
            eval_episodes,
            last_eval: None,
        }
    }

    /// What the panel shows now.
    pub fn view(&self) -> LearnerView {
        LearnerView {
            dataset: self.dataset.is_some(),
            progress: self.training.as_ref().map(BackgroundTraining::progress),
            last_training: self.last_training.clone(),
            steps: self.train_steps,
            note: self.note.clone(),
            model: self.model.as_ref().map(|m| m.display().to_string()),
            evaluation: self.evaluation.as_ref().map(BackgroundEvaluation::progress),
            eval_episodes: self.eval_episodes,
            last_eval: self.last_eval.clone(),
        }
    }

    /// A training run in progress (not yet finished).
    pub fn training_now(&self) -> bool {
        self.training.as_ref().is_some_and(|t| !t.finished())
    }

    /// Where the learner is, for the session's report.
    pub fn status(&self) -> super::LearnerStatus {
        super::LearnerStatus {
            training: self.training.as_ref().map(BackgroundTraining::steps),
            model: self.model.as_ref().map(|m| m.display().to_string()),
            note: self.note.clone(),
            evaluating: self.evaluation.as_ref().map(BackgroundEvaluation::judged),
            evaluation: self.last_eval.as_ref().map(|(s, _)| s.clone()),
            evaluation_complete: self.last_eval.as_ref().is_some_and(|(_, c)| *c),
        }
    }

    /// Starts, stops and finishes background training and evaluation as the panel
    /// asked; a finished model becomes the session's replayed policy.
    pub fn apply(&mut self, a: &PanelActions, session: &Session, task: &str) {
        self.evaluate(a, task);
        self.train_steps = a.train_steps.unwrap_or(self.train_steps);
        if a.train
            && self
                .training
                .as_ref()
                .is_none_or(BackgroundTraining::finished)
            && let Some(data) = &self.dataset
        {
            // Beside the dataset: DATASET.model.
            let model = data.with_extension("model");
            match BackgroundTraining::start(data.clone(), model, self.train_steps) {
                Ok(t) => {
                    self.training = Some(t);
                    self.note = "training...".into();
                }
                Err(e) => self.note = format!("training: {e:#}"),
            }
        }
        if a.stop_training
            && let Some(t) = &self.training
        {
            t.stop();
        }
        // The curves are copied only once the run has ended.
        let done = self
            .training
            .as_ref()
            .filter(|t| t.finished())
            .and_then(|t| {
                let p = t.progress();
                p.finished.clone().map(|f| (f, t.model.clone(), p))
            });
        if let Some((result, model, progress)) = done {
            self.training = None;
            self.last_training = Some(progress);
            self.note = match result {
                Ok(summary) => match super::policy_maker(&model) {
                    Ok(maker) => {
                        session.set_policy(maker);
                        self.model = Some(model.clone());
                        format!(
                            "trained {} steps (validation loss {}): Replay policy replays it",
                            summary.steps,
                            summary
                                .validation_loss
                                .map_or("-".into(), |v| format!("{v:.3}"))
                        )
                    }
                    Err(e) => format!("the model: {e:#}"),
                },
                Err(e) => format!("training failed: {e}"),
            };
        }
    }

    /// Starts, stops and finishes the evaluation of the replayed model on test states.
    fn evaluate(&mut self, a: &PanelActions, task: &str) {
        self.eval_episodes = a.eval_episodes.unwrap_or(self.eval_episodes);
        if a.evaluate
            && self.evaluation.is_none()
            && let Some(model) = &self.model
        {
            let started = task
                .parse::<vril_sim::tasks::TaskName>()
                .map_err(anyhow::Error::from)
                .and_then(|task| {
                    BackgroundEvaluation::start(model.clone(), task, self.eval_episodes)
                });
            match started {
                Ok(e) => {
                    self.evaluation = Some(e);
                    self.last_eval = None;
                }
                Err(e) => self.note = format!("evaluation: {e:#}"),
            }
        }
        if a.stop_evaluation
            && let Some(e) = &self.evaluation
        {
            e.stop();
        }
        let done = self.evaluation.as_ref().and_then(|e| e.progress().finished);
        if let Some(result) = done {
            self.evaluation = None;
            match result {
                Ok(report) => self.last_eval = Some((report.summary, report.complete)),
                Err(e) => self.note = format!("evaluation failed: {e}"),
            }
        }
    }
}

/// The success table of an evaluation, as `vril eval` prints it (wrapped lines: the
/// panel is narrow).
fn eval_table(ui: &mut egui::Ui, s: &crate::eval::EvalSummary, planned: u64, complete: bool) {
    ui.label(if complete {
        format!("{} test episodes", s.episodes)
    } else {
        format!("{} of {planned} test episodes", s.episodes)
    });
    ui.strong(format!(
        "success {}/{} = {:.1}%, 95% Wilson {:.1}-{:.1}%",
        s.successes,
        s.episodes,
        100.0 * s.success_rate,
        100.0 * s.wilson_95[0],
        100.0 * s.wilson_95[1]
    ));
    ui.label(format!("mean length {:.1} ticks", s.mean_length_ticks));
    for (mode, count) in &s.failure_modes {
        ui.label(format!("failure: {mode}: {count}"));
    }
    if s.unexplained_failures > 0 {
        ui.label(format!(
            "failure without a named mode: {}",
            s.unexplained_failures
        ));
    }
}

/// The loss curves of a training run (egui_plot, log scale): every term of Eq. 7 per
/// step, and the validation loss.
fn loss_plot(ui: &mut egui::Ui, p: &TrainingProgress, height: f32) {
    use egui_plot::{Legend, Line, Plot, PlotPoints, Points};
    let log = |curve: &[[f64; 2]]| -> Vec<[f64; 2]> {
        curve
            .iter()
            .filter(|q| q[1] > 0.0 && q[1].is_finite())
            .map(|q| [q[0], q[1].log10()])
            .collect()
    };
    Plot::new("learner losses")
        .height(height)
        .legend(
            Legend::default()
                .text_style(egui::TextStyle::Small)
                .background_alpha(0.5)
                .follow_insertion_order(true),
        )
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .y_axis_formatter(|mark, _| {
            let v = 10f64.powf(mark.value);
            if (0.01..100.0).contains(&v) {
                format!("{v:.2}")
            } else {
                format!("{v:.0e}")
            }
        })
        .show(ui, |plot| {
            plot.line(Line::new("total", PlotPoints::from(log(&p.train))).width(2.0));
            for (name, curve) in &p.terms {
                plot.line(Line::new(name.clone(), PlotPoints::from(log(curve))).width(1.0));
            }
            plot.points(
                Points::new("validation", PlotPoints::from(log(&p.validation)))
                    .radius(3.0)
                    .color(egui::Color32::WHITE),
            );
        });
}

/// How a front end's input works: the panel's last lines, and whether its buttons name
/// the keys that do the same (a desktop's do; a headset has no keyboard).
pub struct Controls {
    /// One line each.
    pub lines: &'static [&'static str],
    /// The buttons' labels name their keys.
    pub keys: bool,
}

/// The panel's contents: status, buttons, learner, dataset, then the front end's
/// control lines.
pub fn contents(
    ui: &mut egui::Ui,
    task: &str,
    status: &Status,
    closed: bool,
    learner: &LearnerView,
    controls: &Controls,
) -> PanelActions {
    let mut a = PanelActions::default();
    let label = |text: &str, key: &str| {
        if controls.keys {
            format!("{text} ({key})")
        } else {
            text.to_owned()
        }
    };
    ui.heading("vril teleop");
    ui.label(format!("task: {task}"));
    ui.label(format!("initial state: train seed {}", status.seed));
    ui.label(format!(
        "tick {} / {}",
        status.tick, status.time_limit_ticks
    ));
    ui.label(if status.judging {
        "judging...".to_owned()
    } else if status.recording {
        "RECORDING".to_owned()
    } else {
        "not recording".to_owned()
    });
    match status.success_now {
        Some(true) => ui.colored_label(egui::Color32::GREEN, "success test passes"),
        Some(false) => ui.label("success test: not yet"),
        None => ui.label(" "),
    };
    ui.label(format!(
        "gripper: {}",
        if closed { "closed" } else { "open" }
    ));
    ui.label(format!("governor interventions: {}", status.interventions));
    ui.label(format!(
        "physics: {:.2}x real time",
        status.real_time_factor
    ));
    ui.label(format!("episodes kept: {}", status.kept));
    if let Some(last) = &status.last {
        ui.label(format!(
            "last: {} ({} ticks): {}",
            if last.success { "success" } else { "failure" },
            last.ticks,
            last.detail
        ));
    }
    if let Some(e) = &status.error {
        ui.colored_label(egui::Color32::LIGHT_RED, e);
    }
    ui.separator();
    ui.horizontal(|ui| {
        let (text, request) = if status.recording {
            (label("Stop", "Enter"), Request::StopRecording)
        } else {
            (label("Record", "Enter"), Request::StartRecording)
        };
        let record = ui.button(text);
        a.record_button = Some(record.rect);
        if record.clicked() {
            a.requests.push(request);
        }
        if ui.button(label("Reset", "R")).clicked() {
            a.requests.push(Request::Reset);
        }
    });
    ui.horizontal(|ui| {
        if status.driver.automatic() {
            if ui.button(label("Take over", "T")).clicked() {
                a.take_over = true;
            }
        } else if ui.button(label("Replay policy", "P")).clicked() {
            a.requests.push(Request::Replay);
        }
    });
    ui.label(match (status.driver, status.took_over_at) {
        (Driver::Policy, _) => "the policy drives".to_owned(),
        (Driver::Playback, _) => match &status.playing {
            Some(p) => format!("playing {} (tick {} / {})", p.file, p.tick, p.ticks),
            None => "playing back".to_owned(),
        },
        (Driver::Person, Some(t)) => format!("you took over at tick {t}"),
        (Driver::Person, None) => "you drive".to_owned(),
    });
    ui.separator();
    ui.strong("learner");
    if learner.dataset {
        let mut steps = learner.steps;
        ui.horizontal(|ui| {
            ui.label("steps");
            ui.add(egui::DragValue::new(&mut steps).range(10..=100_000));
            match &learner.progress {
                Some(_) => {
                    if ui.button(label("Stop training", "L")).clicked() {
                        a.stop_training = true;
                    }
                }
                None => {
                    if ui.button(label("Train", "L")).clicked() {
                        a.train = true;
                    }
                }
            }
        });
        if steps != learner.steps {
            a.train_steps = Some(steps);
        }
        if let Some(p) = &learner.progress {
            ui.add(
                egui::ProgressBar::new(p.step as f32 / p.steps.max(1) as f32)
                    .text(format!("step {} / {}", p.step, p.steps)),
            );
        }
        if let Some(p) = learner.progress.as_ref().or(learner.last_training.as_ref()) {
            loss_plot(ui, p, 170.0);
            if let Some(v) = p.validation.last() {
                ui.label(format!("validation loss {:.3}", v[1]));
            }
        }
        if !learner.note.is_empty() {
            ui.label(&learner.note);
        }
        if learner.model.is_some() {
            let mut episodes = learner.eval_episodes;
            ui.horizontal(|ui| {
                ui.label("test states");
                ui.add(egui::DragValue::new(&mut episodes).range(1..=1000));
                if learner.evaluation.is_some() {
                    if ui.button(label("Stop", "V")).clicked() {
                        a.stop_evaluation = true;
                    }
                } else if ui.button(label("Evaluate", "V")).clicked() {
                    a.evaluate = true;
                }
            });
            if episodes != learner.eval_episodes {
                a.eval_episodes = Some(episodes);
            }
            if let Some(p) = &learner.evaluation {
                ui.add(
                    egui::ProgressBar::new(p.results.len() as f32 / p.episodes.max(1) as f32)
                        .text(format!("episode {} / {}", p.results.len(), p.episodes)),
                );
                eval_table(ui, &p.summary(), p.episodes, false);
            } else if let Some((s, complete)) = &learner.last_eval {
                eval_table(ui, s, s.episodes, *complete);
            }
        }
        egui::CollapsingHeader::new(format!("dataset: {} episodes", status.episodes.len())).show(
            ui,
            |ui| {
                egui::ScrollArea::vertical()
                    .max_height(140.0)
                    .show(ui, |ui| {
                        for e in status.episodes.iter().rev() {
                            ui.horizontal(|ui| {
                                ui.label(format!(
                                    "{} {} {} {} tk {}",
                                    e.split,
                                    e.seed,
                                    e.operator,
                                    e.length_ticks,
                                    if e.success { "ok" } else { "failed" }
                                ));
                                if ui.small_button("open").clicked() {
                                    a.requests.push(Request::Open(e.file.clone()));
                                }
                                if ui.small_button("exclude").clicked() {
                                    a.requests.push(Request::Exclude(e.file.clone()));
                                }
                                if ui.small_button("delete").clicked() {
                                    a.requests.push(Request::Delete(e.file.clone()));
                                }
                            });
                        }
                    });
            },
        );
    } else {
        ui.label("start with --out DATASET to record and train");
    }
    ui.separator();
    for line in controls.lines {
        ui.label(*line);
    }
    a
}

/// Paints one egui pass into `target` (`clear`: cleared to it first; none: drawn over
/// what is there): the textures it set are updated first and those it freed released
/// after, in one submission.
#[allow(clippy::too_many_arguments)]
pub fn paint(
    renderer: &mut egui_wgpu::Renderer,
    gpu: &Gpu,
    ctx: &egui::Context,
    shapes: Vec<egui::epaint::ClippedShape>,
    textures: &egui::TexturesDelta,
    pixels_per_point: f32,
    size_px: [u32; 2],
    target: &wgpu::TextureView,
    clear: Option<wgpu::Color>,
) {
    for (id, deltas) in &textures.set {
        for delta in deltas {
            renderer.update_texture(&gpu.device, &gpu.queue, *id, delta);
        }
    }
    let screen = egui_wgpu::ScreenDescriptor {
        size_in_pixels: size_px,
        pixels_per_point,
    };
    let jobs = ctx.tessellate(shapes, pixels_per_point);
    let mut encoder = gpu
        .device
        .create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("egui"),
        });
    let extra = renderer.update_buffers(&gpu.device, &gpu.queue, &mut encoder, &jobs, &screen);
    {
        let pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("egui"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: target,
                depth_slice: None,
                resolve_target: None,
                ops: wgpu::Operations {
                    load: clear.map_or(wgpu::LoadOp::Load, wgpu::LoadOp::Clear),
                    store: wgpu::StoreOp::Store,
                },
            })],
            depth_stencil_attachment: None,
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        let mut pass = pass.forget_lifetime();
        renderer.render(&mut pass, &jobs, &screen);
    }
    gpu.queue
        .submit(extra.into_iter().chain([encoder.finish()]));
    for id in &textures.free {
        renderer.free_texture(id);
    }
}
