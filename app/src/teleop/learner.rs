//! The learner's work off the UI thread: training a dataset's demonstrations into a model
//! while the window and the physics go on, with every loss for the panel's curves, and
//! stoppable at any moment (the checkpoint it leaves resumes); and the closed-loop
//! evaluation of a model on test states, episode by episode (`vril eval`'s table). The
//! panel replays the finished model (`Session::set_policy`).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

use vril_learn::train::{TrainConfig, TrainEvent};

use crate::train_cli::{TrainArgs, TrainSummary, network_config, train_with};

/// Where a background training run is.
#[derive(Clone, Debug, Default)]
pub struct TrainingProgress {
    /// Steps done.
    pub step: u64,
    /// Steps wanted.
    pub steps: u64,
    /// `(step, total training loss)` of every step.
    pub train: Vec<[f64; 2]>,
    /// Every term of Eq. 7 (l2, l1, direction, gripper, each auxiliary head), by name:
    /// `(step, loss)` of every step.
    pub terms: Vec<(String, Vec<[f64; 2]>)>,
    /// `(step, total validation loss)` of every validation.
    pub validation: Vec<[f64; 2]>,
    /// How it ended, once it has: the summary, or why it failed.
    pub finished: Option<Result<TrainSummary, String>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Work on a thread of its own that reports into a shared `P` and ends early when asked;
/// dropping it asks and waits.
struct Worker<P> {
    progress: Arc<Mutex<P>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl<P: Clone + Send + 'static> Worker<P> {
    /// Runs `work(progress, stopped)` on a thread named `name`.
    fn start(
        name: &str,
        initial: P,
        work: impl FnOnce(&Mutex<P>, &dyn Fn() -> bool) + Send + 'static,
    ) -> anyhow::Result<Self> {
        let progress = Arc::new(Mutex::new(initial));
        let stop = Arc::new(AtomicBool::new(false));
        let (p, s) = (Arc::clone(&progress), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name(name.into())
            .spawn(move || work(&p, &|| s.load(Ordering::Acquire)))?;
        Ok(Self {
            progress,
            stop,
            thread: Some(thread),
        })
    }

    fn progress(&self) -> P {
        lock(&self.progress).clone()
    }

    /// `f` of the progress, without copying it (the window asks every frame).
    fn with<R>(&self, f: impl FnOnce(&P) -> R) -> R {
        f(&lock(&self.progress))
    }

    fn stop(&self) {
        self.stop.store(true, Ordering::Release);
    }
}

impl<P> Drop for Worker<P> {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// A training run on its own thread.
pub struct BackgroundTraining {
    worker: Worker<TrainingProgress>,
    /// The model directory it writes.
    pub model: PathBuf,
}

impl BackgroundTraining {
    /// Starts training the `small` network for `steps` steps on the dataset `data` into
    /// `model` (resuming a checkpoint there of the same run), with the quickstart's noise
    /// on the gripper-point history.
    pub fn start(data: PathBuf, model: PathBuf, steps: u64) -> anyhow::Result<Self> {
        let mut config = TrainConfig::new(network_config("small", None, None)?);
        config.steps = steps;
        config.history_noise_m = crate::quickstart::DEFAULT_HISTORY_NOISE_M;
        config.validate_every = (steps / 10).max(1);
        config.checkpoint_every = config.validate_every;
        let args = TrainArgs {
            data: vec![data],
            out: model.clone(),
            config,
            device: "flex".to_owned(),
            rerun: None,
            time_limit_s: None,
            snapshots: None,
        };
        let initial = TrainingProgress {
            steps,
            ..TrainingProgress::default()
        };
        let worker = Worker::start("training", initial, move |p, stopped| {
            let mut on_event = |e: &TrainEvent| {
                let mut g = lock(p);
                match e {
                    TrainEvent::Step { step, loss } => {
                        g.step = *step;
                        g.train.push([*step as f64, loss.total]);
                        let x = *step as f64;
                        let named = [
                            ("l2", loss.l2),
                            ("l1", loss.l1),
                            ("direction", loss.direction),
                            ("gripper", loss.gripper),
                        ];
                        let aux = loss.aux.iter().map(|(n, v)| (n.as_str(), *v));
                        for (name, v) in named.into_iter().chain(aux) {
                            match g.terms.iter_mut().find(|(n, _)| n == name) {
                                Some((_, curve)) => curve.push([x, v]),
                                None => g.terms.push((name.to_owned(), vec![[x, v]])),
                            }
                        }
                    }
                    TrainEvent::Validation { step, loss } => {
                        g.validation.push([*step as f64, loss.total]);
                    }
                    TrainEvent::Checkpoint { .. } => {}
                }
            };
            let result = train_with(&args, false, &mut on_event, stopped);
            lock(p).finished = Some(
                result
                    .map(|(summary, _)| summary)
                    .map_err(|e| format!("{e:#}")),
            );
        })?;
        Ok(Self { worker, model })
    }

    /// Where it is now.
    pub fn progress(&self) -> TrainingProgress {
        self.worker.progress()
    }

    /// Asks it to stop at the next step (it checkpoints and finishes the model).
    pub fn stop(&self) {
        self.worker.stop();
    }

    /// Whether it has ended.
    pub fn finished(&self) -> bool {
        self.worker.with(|p| p.finished.is_some())
    }

    /// `[steps done, steps wanted]`, without copying the curves.
    pub fn steps(&self) -> [u64; 2] {
        self.worker.with(|p| [p.step, p.steps])
    }
}

/// Where a background evaluation is.
#[derive(Clone, Debug, Default)]
pub struct EvaluationProgress {
    /// Episodes planned.
    pub episodes: u64,
    /// Every episode judged so far.
    pub results: Vec<crate::eval::EpisodeResult>,
    /// How it ended, once it has: the report (the table `vril eval` prints), or why it
    /// failed.
    pub finished: Option<Result<crate::eval::EvalReport, String>>,
}

impl EvaluationProgress {
    /// The table of the episodes judged so far.
    pub fn summary(&self) -> crate::eval::EvalSummary {
        crate::eval::summarise(&self.results)
    }
}

/// A closed-loop evaluation (`vril eval`'s, on the test split) on its own thread.
pub struct BackgroundEvaluation {
    worker: Worker<EvaluationProgress>,
    /// The model evaluated.
    pub model: PathBuf,
}

impl BackgroundEvaluation {
    /// Starts evaluating the model directory `model` on `episodes` test initial states of
    /// `task` from seed 0, one episode at a time (the window and the physics keep the
    /// other core).
    pub fn start(
        model: PathBuf,
        task: vril_sim::tasks::TaskName,
        episodes: u64,
    ) -> anyhow::Result<Self> {
        let config = crate::eval::EvalConfig {
            model: crate::eval::EvalModel::Trained(model.clone()),
            task,
            split: vril_sim::tasks::Split::Test,
            first_seed: 0,
            episodes,
            shard: crate::episodes::Shard::ALL,
            noise: true,
            record: None,
            rerun: None,
            rerun_first: 0,
            device: "flex".to_owned(),
            jobs: 1,
        };
        let initial = EvaluationProgress {
            episodes,
            ..EvaluationProgress::default()
        };
        let worker = Worker::start("evaluation", initial, move |p, stopped| {
            let mut on_result = |r: &crate::eval::EpisodeResult| lock(p).results.push(r.clone());
            let result = crate::eval::eval_with(&config, false, &mut on_result, stopped);
            lock(p).finished = Some(result.map_err(|e| format!("{e:#}")));
        })?;
        Ok(Self { worker, model })
    }

    /// Where it is now.
    pub fn progress(&self) -> EvaluationProgress {
        self.worker.progress()
    }

    /// Asks it to stop after the episode in progress.
    pub fn stop(&self) {
        self.worker.stop();
    }

    /// Whether it has ended.
    pub fn finished(&self) -> bool {
        self.worker.with(|p| p.finished.is_some())
    }

    /// `[episodes judged, planned]`.
    pub fn judged(&self) -> [u64; 2] {
        self.worker.with(|p| [p.results.len() as u64, p.episodes])
    }
}
