//! The learner's work off the UI thread: training a dataset's demonstrations into a model
//! while the window and the physics go on, with every loss for the panel's curves, and
//! stoppable at any moment (the checkpoint it leaves resumes). The panel replays the
//! finished model (`Request::SetPolicy`).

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
    /// `(step, total validation loss)` of every validation.
    pub validation: Vec<[f64; 2]>,
    /// How it ended, once it has: the summary, or why it failed.
    pub finished: Option<Result<TrainSummary, String>>,
}

/// A training run on its own thread.
pub struct BackgroundTraining {
    progress: Arc<Mutex<TrainingProgress>>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
    /// The model directory it writes.
    pub model: PathBuf,
}

fn lock(m: &Mutex<TrainingProgress>) -> std::sync::MutexGuard<'_, TrainingProgress> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl BackgroundTraining {
    /// Starts training the `small` network for `steps` steps on the dataset `data` into
    /// `model` (resuming a checkpoint there of the same run).
    pub fn start(data: PathBuf, model: PathBuf, steps: u64) -> anyhow::Result<Self> {
        let mut config = TrainConfig::new(network_config("small", None)?);
        config.steps = steps;
        config.validate_every = (steps / 10).max(1);
        config.checkpoint_every = config.validate_every;
        let args = TrainArgs {
            data: vec![data],
            out: model.clone(),
            config,
            device: "flex".to_owned(),
            rerun: None,
            time_limit_s: None,
        };
        let progress = Arc::new(Mutex::new(TrainingProgress {
            steps,
            ..TrainingProgress::default()
        }));
        let stop = Arc::new(AtomicBool::new(false));
        let (p, s) = (Arc::clone(&progress), Arc::clone(&stop));
        let thread = std::thread::Builder::new()
            .name("training".into())
            .spawn(move || {
                let mut on_event = |e: &TrainEvent| {
                    let mut g = lock(&p);
                    match e {
                        TrainEvent::Step { step, loss } => {
                            g.step = *step;
                            g.train.push([*step as f64, loss.total]);
                        }
                        TrainEvent::Validation { step, loss } => {
                            g.validation.push([*step as f64, loss.total]);
                        }
                        TrainEvent::Checkpoint { .. } => {}
                    }
                };
                let stopped = || s.load(Ordering::Acquire);
                let result = train_with(&args, false, &mut on_event, &stopped);
                lock(&p).finished = Some(
                    result
                        .map(|(summary, _)| summary)
                        .map_err(|e| format!("{e:#}")),
                );
            })?;
        Ok(Self {
            progress,
            stop,
            thread: Some(thread),
            model,
        })
    }

    /// Where it is now.
    pub fn progress(&self) -> TrainingProgress {
        lock(&self.progress).clone()
    }

    /// Asks it to stop at the next step (it checkpoints and finishes the model).
    pub fn stop(&self) {
        self.stop.store(true, Ordering::Release);
    }

    /// Whether it has ended.
    pub fn finished(&self) -> bool {
        lock(&self.progress).finished.is_some()
    }
}

impl Drop for BackgroundTraining {
    fn drop(&mut self) {
        self.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}
