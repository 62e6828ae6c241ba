//! `vril train`: behavioural cloning of a dataset's demonstrations into a model directory,
//! with a progress bar (loss, ETA), every loss term streamed to Rerun when asked, and
//! resumption from the last checkpoint when the same command runs again.

use crate::rerun;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use vril_learn::policy::{ConvInit, FirstLayerInit, NetworkConfig, TrainedPolicy};
use vril_learn::train::{LossReport, TrainConfig, TrainEvent, Trainer, TrainingData};

/// What `vril train` does.
#[derive(Clone, Debug)]
pub struct TrainArgs {
    /// Dataset directories (one task).
    pub data: Vec<PathBuf>,
    /// The model directory.
    pub out: PathBuf,
    /// The training configuration.
    pub config: TrainConfig,
    /// `flex` (the CPU default).
    pub device: String,
    /// Stream the losses to Rerun.
    pub rerun: Option<rerun::RecordingStream>,
    /// Stop after this many seconds of training (checkpointed; the same command resumes).
    pub time_limit_s: Option<f64>,
    /// Write the policy as it stands every so many steps (and at the end) as a model
    /// directory of its own, for choosing among them afterwards.
    pub snapshots: Option<Snapshots>,
}

/// Where and how often a training run leaves snapshots of its policy.
#[derive(Clone, Debug)]
pub struct Snapshots {
    /// Every this many steps (and at the last step).
    pub every: u64,
    /// Under this directory, one `step-NNNNNN/` model directory each.
    pub dir: PathBuf,
}

impl Snapshots {
    /// The model directory of the snapshot at `step`.
    pub fn at(&self, step: u64) -> PathBuf {
        self.dir.join(format!("step-{step:06}"))
    }

    /// The snapshots a run to `steps` leaves, by step.
    pub fn steps(&self, steps: u64) -> Vec<u64> {
        let every = self.every.max(1);
        let mut v: Vec<u64> = (1..)
            .map(|k| k * every)
            .take_while(|&s| s < steps)
            .collect();
        v.push(steps);
        v
    }
}

/// What a training run did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct TrainSummary {
    /// The task.
    pub task: String,
    /// The model directory.
    pub model: String,
    /// The network configuration's name.
    pub config: String,
    /// Steps done in all.
    pub steps: u64,
    /// The step this run resumed from (0 when it started fresh).
    pub resumed_from: u64,
    /// Training and validation episodes.
    pub episodes: (usize, usize),
    /// Training and validation samples.
    pub samples: (usize, usize),
    /// The untrained network's validation loss (Eq. 7), on a fresh start.
    pub initial_validation_loss: Option<f64>,
    /// The final validation loss.
    pub validation_loss: Option<f64>,
    /// Wall seconds of this run (reading the data included).
    pub seconds: f64,
    /// Optimiser steps a second in this run.
    pub steps_per_s: f64,
    /// Where it trained: the weights depend on the CPU's vector level (`simd`).
    pub machine: crate::machine::Machine,
}

impl TrainSummary {
    /// A readable report.
    pub fn report(&self) -> String {
        let f = |v: Option<f64>| v.map_or("-".to_owned(), |v| format!("{v:.4}"));
        format!(
            "trained {} ({} config) for {} steps{} on {} episodes ({} samples), validated on {} episodes ({} samples)\nvalidation loss {} -> {} in {:.1} min ({:.2} steps/s); model {}\nmachine: {}\n",
            self.task,
            self.config,
            self.steps,
            if self.resumed_from > 0 {
                format!(" (resumed at step {})", self.resumed_from)
            } else {
                String::new()
            },
            self.episodes.0,
            self.samples.0,
            self.episodes.1,
            self.samples.1,
            f(self.initial_validation_loss),
            f(self.validation_loss),
            self.seconds / 60.0,
            self.steps_per_s,
            self.model,
            self.machine.line()
        )
    }
}

/// A network configuration by name, with the first layer's start and the other
/// convolutions' overridden if asked.
pub fn network_config(
    name: &str,
    first_layer: Option<&str>,
    conv_init: Option<&str>,
) -> anyhow::Result<NetworkConfig> {
    let mut n = NetworkConfig::named(name)?;
    match first_layer {
        None => {}
        Some("gabor") => n.first_layer = FirstLayerInit::Gabor,
        Some("uniform") => n.first_layer = FirstLayerInit::Uniform,
        Some(other) => anyhow::bail!("--first-layer {other:?}: use gabor or uniform"),
    }
    match conv_init {
        None => {}
        Some("he") => n.conv_init = ConvInit::He,
        Some("uniform") => n.conv_init = ConvInit::Uniform,
        Some(other) => anyhow::bail!("--conv-init {other:?}: use he or uniform"),
    }
    Ok(n)
}

fn log_losses(
    rec: &rerun::RecordingStream,
    root: &str,
    step: u64,
    loss: &LossReport,
) -> anyhow::Result<()> {
    rec.set_time_sequence("step", step as i64);
    let mut terms = vec![
        ("total", loss.total),
        ("l2", loss.l2),
        ("l1", loss.l1),
        ("direction", loss.direction),
        ("gripper", loss.gripper),
    ];
    for (name, v) in &loss.aux {
        terms.push((name.as_str(), *v));
    }
    for (name, v) in terms {
        rec.log(format!("{root}/{name}"), &rerun::Scalars::new([v]))?;
    }
    Ok(())
}

/// Runs `vril train`.
pub fn train(args: &TrainArgs, progress: bool) -> anyhow::Result<(TrainSummary, TrainedPolicy)> {
    train_with(args, progress, &mut |_| {}, &|| false)
}

/// [`train`], telling `on_event` of every step and validation, and stopping (with a
/// checkpoint the same arguments resume from) once `stop` says so.
pub fn train_with(
    args: &TrainArgs,
    progress: bool,
    on_event: &mut dyn FnMut(&TrainEvent),
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<(TrainSummary, TrainedPolicy)> {
    let started = Instant::now();
    let device = vril_learn::policy::device(&args.device)?;
    let spinner = if progress {
        ProgressBar::new_spinner()
    } else {
        ProgressBar::hidden()
    };
    spinner.set_message("reading the demonstrations");
    let data = TrainingData::load(
        &args.data,
        &args.config.network,
        args.config.validation_fraction,
        args.config.seed,
    )
    .context("reading the training data")?;
    spinner.finish_and_clear();
    let episodes = (
        data.sources.iter().filter(|s| !s.validation).count(),
        data.sources.iter().filter(|s| s.validation).count(),
    );
    let samples = (data.train_len(), data.validation_len());
    let task = data.task.as_str().to_owned();
    let (mut trainer, resumed_from) = Trainer::new(args.config.clone(), data, &args.out, device)
        .with_context(|| format!("starting training into {}", args.out.display()))?;
    let initial_validation_loss = if resumed_from == 0 {
        trainer.validate().map(|l| l.total)
    } else {
        None
    };
    if let (Some(rec), Some(v)) = (&args.rerun, initial_validation_loss) {
        rec.set_time_sequence("step", 0);
        rec.log("training/validation/total", &rerun::Scalars::new([v]))?;
    }
    let bar = if progress {
        ProgressBar::new(args.config.steps)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{msg:>16} [{bar:30}] {pos}/{len} steps, {per_sec}, ETA {eta} {prefix}",
        )
        .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(format!("train {task}"));
    bar.set_position(resumed_from);
    bar.reset_eta();
    let run_start = Instant::now();
    let mut smoothed: Option<f64> = None;
    let mut last_val = initial_validation_loss;
    let mut log_error: Option<anyhow::Error> = None;
    let rerun = args.rerun.clone();
    let mut observer = |e: &TrainEvent| {
        on_event(e);
        let logged = match e {
            TrainEvent::Step { step, loss } => {
                smoothed = Some(smoothed.map_or(loss.total, |s| 0.95 * s + 0.05 * loss.total));
                bar.set_position(*step);
                bar.set_prefix(format!(
                    "loss {:.4} val {}",
                    smoothed.unwrap_or(loss.total),
                    last_val.map_or("-".into(), |v| format!("{v:.4}"))
                ));
                rerun
                    .as_ref()
                    .map(|r| log_losses(r, "training/train", *step, loss))
            }
            TrainEvent::Validation { step, loss } => {
                last_val = Some(loss.total);
                rerun
                    .as_ref()
                    .map(|r| log_losses(r, "training/validation", *step, loss))
            }
            TrainEvent::Checkpoint { .. } => None,
        };
        if let Some(Err(e)) = logged
            && log_error.is_none()
        {
            log_error = Some(e);
        }
    };
    let limit = args.time_limit_s;
    let asked_to_stop =
        move || stop() || limit.is_some_and(|l| run_start.elapsed().as_secs_f64() >= l);
    let steps_before = trainer.step_count();
    let total = args.config.steps;
    // The run goes in legs that end at each snapshot's step (with a checkpoint, as a stop
    // does), so a snapshot is the policy exactly at its step.
    let snapshot_steps = args.snapshots.as_ref().map(|s| s.steps(total));
    loop {
        let at = trainer.step_count();
        let leg_end = snapshot_steps
            .as_ref()
            .and_then(|v| v.iter().copied().find(|&s| s > at))
            .unwrap_or(total);
        let step_now = std::cell::Cell::new(at);
        let mut leg_observer = |e: &TrainEvent| {
            if let TrainEvent::Step { step, .. } = e {
                step_now.set(*step);
            }
            observer(e);
        };
        let leg_stop = || asked_to_stop() || step_now.get() >= leg_end;
        trainer.run(&mut leg_observer, &leg_stop)?;
        let reached = trainer.step_count();
        if let Some(s) = &args.snapshots
            && reached == leg_end
            && reached > at
        {
            let dir = s.at(reached);
            trainer
                .save_policy(&args.data, &dir)
                .with_context(|| format!("writing the snapshot {}", dir.display()))?;
        }
        if reached >= total || reached < leg_end || asked_to_stop() {
            break;
        }
    }
    bar.finish_and_clear();
    if let Some(e) = log_error {
        return Err(e.context("streaming the losses to Rerun"));
    }
    let policy = trainer.finish(&args.data)?;
    let run_s = run_start.elapsed().as_secs_f64();
    let done = trainer.step_count() - steps_before;
    Ok((
        TrainSummary {
            task,
            model: args.out.display().to_string(),
            config: args.config.network.name.clone(),
            steps: trainer.step_count(),
            resumed_from,
            episodes,
            samples,
            initial_validation_loss,
            validation_loss: policy.meta.validation_loss,
            seconds: started.elapsed().as_secs_f64(),
            steps_per_s: if run_s > 0.0 {
                done as f64 / run_s
            } else {
                0.0
            },
            machine: crate::machine::Machine::detect(),
        },
        policy,
    ))
}

/// Train a visuomotor policy on datasets of one task (behavioural cloning); run it
/// again with the same arguments after a kill and it resumes from its checkpoint.
#[derive(clap::Args)]
pub struct TrainCli {
    /// Dataset directories.
    #[arg(long, num_args = 1.., required = true)]
    pub data: Vec<std::path::PathBuf>,
    /// The model directory written.
    #[arg(long)]
    pub out: std::path::PathBuf,
    /// The network: paper, small, or small-full (small on the full 160x120 frame).
    #[arg(long, default_value = "small")]
    pub config: String,
    /// Optimiser steps in all.
    #[arg(long, default_value_t = 2000)]
    pub steps: u64,
    /// Samples per batch.
    #[arg(long, default_value_t = 64)]
    pub batch: usize,
    /// L2 weight decay (the paper: 0 or 0.0001).
    #[arg(long, default_value_t = 0.0)]
    pub weight_decay: f32,
    /// Seeds the weights, the validation split and the batches.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// The policy is an exponential moving average of the trained weights with this
    /// decay per step (0: the trained weights themselves).
    #[arg(long, default_value_t = 0.0)]
    pub ema_decay: f64,
    /// Standard deviation (m) of noise on the training batches' gripper-point
    /// history (0: none).
    #[arg(long, default_value_t = 0.0)]
    pub history_noise: f64,
    /// The history noise spares the current points `p_t` (only `p_{t-4:t-1}`).
    #[arg(long)]
    pub history_noise_past_only: bool,
    /// The share of training samples whose past gripper points stand still at the
    /// current ones, as at an episode's first tick (0 to 1).
    #[arg(long, default_value_t = 0.0)]
    pub history_dropout: f64,
    /// The control loss weighs each dimension of (omega, v) by the inverse of its
    /// spread in the demonstrations (the paper's: m/s and rad/s as they are).
    #[arg(long)]
    pub scaled_control_loss: bool,
    /// Each training sample's frame moves by up to this many pixels of the network's
    /// input on each axis, the border repeating (0: none, the paper's).
    #[arg(long, default_value_t = 0, value_name = "PIXELS")]
    pub image_shift: usize,
    /// How the learning rate changes over the run: constant (the paper's) or cosine
    /// (half a cosine down to zero at the last step).
    #[arg(long, default_value = "constant")]
    pub lr_schedule: String,
    /// The first RGB layer's start: gabor (the default, a stand-in for ImageNet
    /// filters) or uniform.
    #[arg(long)]
    pub first_layer: Option<String>,
    /// The convolutions' starting scale: he (the depth and 5x5 layers in He's range,
    /// the Gabor filters at He's norm) or uniform (the paper's [-0.01, 0.01], the
    /// Gabor filters at norm 0.1). Default: the config's (small: he, paper: uniform).
    #[arg(long)]
    pub conv_init: Option<String>,
    /// The spatial soft-argmax's temperature is learned, starting at the fixed
    /// softmax's: one for all feature points (`one`, Levine et al. 2016; the flag alone)
    /// or one per point (`per-point`).
    #[arg(long, num_args = 0..=1, default_missing_value = "one", value_name = "ONE|PER-POINT")]
    pub learned_temperature: Option<String>,
    /// Validate and checkpoint every this many steps.
    #[arg(long, default_value_t = 250)]
    pub every: u64,
    /// Compute device: flex (CPU), or wgpu in a build with `--features wgpu`.
    #[arg(long, default_value = "flex")]
    pub device: String,
    /// Stream every loss term to Rerun: spawn, save:OUT.rrd, connect:HOST:PORT or web (serves
    /// the web viewer on loopback and prints its URL).
    #[arg(long)]
    pub rerun: Option<crate::rerun_sink::RerunTarget>,
    /// Print JSON instead of the readable summary.
    #[arg(long)]
    pub json: bool,
}

impl TrainCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        let Self {
            data,
            out,
            config,
            steps,
            batch,
            weight_decay,
            seed,
            ema_decay,
            history_noise,
            history_noise_past_only,
            history_dropout,
            scaled_control_loss,
            image_shift,
            lr_schedule,
            first_layer,
            conv_init,
            learned_temperature,
            every,
            device,
            rerun,
            json,
        } = self;
        if !(1..=10_000_000).contains(&steps) {
            anyhow::bail!("--steps must be between 1 and 10000000, got {steps}");
        }
        if !(1..=4096).contains(&batch) {
            anyhow::bail!("--batch must be between 1 and 4096, got {batch}");
        }
        if !(weight_decay.is_finite() && weight_decay >= 0.0) {
            anyhow::bail!("--weight-decay must be >= 0, got {weight_decay}");
        }
        if every == 0 {
            anyhow::bail!("--every must be at least 1");
        }
        crate::cli::check_average_and_noise(ema_decay, history_noise)?;
        let mut train_config = vril_learn::train::TrainConfig::new(network_config(
            &config,
            first_layer.as_deref(),
            conv_init.as_deref(),
        )?);
        (
            train_config.network.learned_temperature,
            train_config.network.temperature_per_point,
        ) = crate::cli::learned_temperature(learned_temperature.as_deref())?;
        train_config.steps = steps;
        train_config.batch = batch;
        train_config.weight_decay = weight_decay;
        train_config.seed = seed;
        train_config.ema_decay = ema_decay;
        train_config.history_noise_m = history_noise;
        train_config.history_noise_past_only = history_noise_past_only;
        train_config.history_dropout = crate::cli::history_dropout(history_dropout)?;
        train_config.scaled_control_loss = scaled_control_loss;
        train_config.image_shift_px = crate::cli::image_shift(image_shift, &train_config.network)?;
        train_config.schedule = vril_learn::train::Schedule::parse(&lr_schedule)?;
        train_config.validate_every = every;
        train_config.checkpoint_every = every;
        let args = TrainArgs {
            data,
            out,
            config: train_config,
            device,
            rerun: rerun
                .as_ref()
                .map(|r| crate::rerun_sink::open_training(r, "vril train"))
                .transpose()?,
            time_limit_s: None,
            snapshots: None,
        };
        let (summary, _) = train(&args, !json)?;
        if let Some(rec) = &args.rerun {
            rec.flush_blocking()?;
        }
        crate::cli::print_result(json, &summary.report(), &summary)?;
        crate::rerun_sink::linger(rerun.as_ref());
        Ok(())
    }
}
