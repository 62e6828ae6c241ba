//! `vril quickstart`: the whole promise in one headless command. Scripted demonstrations
//! of `reaching`, the `small` network trained on them, the policy chosen among the run's
//! snapshots by closed-loop success on held-out *train-split* states, 50 closed-loop
//! episodes on test initial states, and the Table I row. Every stage resumes: run it
//! again after a kill.
//!
//! Why a choice among snapshots: closed-loop success of behavioural cloning moves a lot
//! from one checkpoint to the next while the validation loss keeps falling (measured on
//! reaching: 35 % at 1200 steps, 80 % at 1600, 44 % at 2000). A few rollouts per
//! snapshot from initial states of the demonstration regime that no demonstration
//! started from track it; the test states are never looked at before the final
//! evaluation.
//!
//! Why noise on the gripper-point history: the scripted hand stops at every waypoint
//! (each move is its own minimum-jerk segment), and a network that reads its next
//! velocity off its last ones copies its own slowing: without noise its rollouts stopped
//! halfway down the descent to the pre-grasp and crept, or, at other snapshots,
//! overshot into the bottle. Training uses 2 cm of noise on every coordinate of the
//! history (`--history-noise-past-only` spares the current points `p_t`: measured, the
//! same mean over three seeds).
//!
//! Why `small` starts its convolutions at He's scale: with the paper's uniform
//! [-0.01, 0.01] start, the chosen snapshots of three training seeds on the same
//! demonstrations got 42, 12 and 49 of 50 test episodes (mean 69 %): whether the feature
//! points learnt to find the bottle within the 2000 steps was a lottery of the seed
//! (the `p_T` head's validation error at step 2000: 1699 mm^2 for seed 1, 184 for seed
//! 2). With He's range for the depth and 5x5 layers the same seeds got 43, 47 and 33
//! (mean 82 %); with the first layer's Gabor filters at He's norm as well (the RGB
//! branch no longer starts at a tenth of the depth branch's scale), 44, 46 and 48 (mean
//! 92 %; the `p_T` errors at step 2000 194-217). `--conv-init uniform` gives the paper's
//! start back.
//!
//! Why only the second half's snapshots are scored: in each of the 14 quickstart runs
//! on record (seven recipes, 2000 steps), the snapshot chosen was from step 1400 on,
//! and scoring the four before step 1000 took about 1.4 of the 20 minutes.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use vril_sim::tasks::{Split, TaskName};

use crate::demo::DemoConfig;
use crate::episodes::Shard;
use crate::eval::{EvalConfig, EvalModel};
use crate::rerun_sink::RerunTarget;
use crate::train_cli::{Snapshots, TrainArgs, network_config};

/// The first train-split seed of the states snapshots are chosen on: far above any
/// demonstration's seed (`--demos` is at most 100 000), so no demonstration started
/// there.
pub const SELECTION_FIRST_SEED: u64 = 1_000_000;

/// What `vril quickstart` does.
#[derive(Clone, Debug)]
pub struct QuickstartConfig {
    /// Everything is written under this directory.
    pub out: PathBuf,
    /// The task.
    pub task: TaskName,
    /// Scripted demonstrations recorded.
    pub demos: u64,
    /// Optimiser steps.
    pub steps: u64,
    /// A snapshot of the policy every this many steps (and at the end) is a candidate.
    pub select_every: u64,
    /// Only the snapshots from this step on are scored (and the last step's always);
    /// `None`: from half the steps on.
    pub select_from: Option<u64>,
    /// Closed-loop episodes per candidate, on train-split states no demonstration used.
    pub select_episodes: u64,
    /// Test episodes evaluated.
    pub eval_episodes: u64,
    /// Rollouts of the evaluation written to the `.rrd` (with the loss curves).
    pub rrd_rollouts: u64,
    /// Episodes run at once.
    pub jobs: usize,
    /// Seeds the network, its batches and validation split.
    pub seed: u64,
    /// The policy's weights average the trained ones with this decay per step.
    pub ema_decay: f64,
    /// Noise (m) on the training batches' gripper-point histories.
    pub history_noise_m: f64,
    /// The history noise spares the current points `p_t`.
    pub history_noise_past_only: bool,
    /// The share of training samples whose past history stands still at `p_t`
    /// (`TrainConfig::history_dropout`).
    pub history_dropout: f64,
    /// Each dimension of the control loss in units of its spread
    /// (`TrainConfig::scaled_control_loss`).
    pub scaled_control_loss: bool,
    /// Each training frame moves by up to this many input pixels on each axis
    /// (`TrainConfig::image_shift_px`; 0: none).
    pub image_shift_px: usize,
    /// How the learning rate changes over the run.
    pub schedule: vril_learn::train::Schedule,
    /// How the convolutions after the first RGB layer start (`None`: `small`'s, He's).
    pub conv_init: Option<vril_learn::policy::ConvInit>,
    /// The network configuration's name (`small`, or the paper's `paper`).
    pub network: String,
    /// The compute device (`flex` on the CPU, `wgpu` in a build with that feature).
    pub device: String,
    /// The first test-split seed of the final evaluation (another value, another set of
    /// test states).
    pub test_first_seed: u64,
    /// The auxiliary losses (Eq. 7's `lambda_aux` terms) train the vision network; off,
    /// the heads exist but their weight is 0 (Table III's "without").
    pub aux_losses: bool,
    /// The control head reads whether the gripper is closed (see
    /// `NetworkConfig::gripper_input`).
    pub gripper_input: bool,
    /// The soft-argmax's temperature is learned (see
    /// `NetworkConfig::learned_temperature`).
    pub learned_temperature: bool,
    /// With it, one temperature per feature point (see
    /// `NetworkConfig::temperature_per_point`).
    pub temperature_per_point: bool,
    /// The scripted hand is disturbed off its path by this much (m) while recording, and
    /// the demonstrations record the controls that lead back (`DemoConfig::disturbance_m`;
    /// 0: undisturbed).
    pub demo_disturbance_m: f64,
    /// Which moves the disturbance acts on.
    pub demo_disturbance_scope: vril_sim::operator::DisturbanceScope,
}

/// The quickstart's noise on the gripper-point history (see
/// `TrainConfig::history_noise_m`).
pub const DEFAULT_HISTORY_NOISE_M: f64 = 0.02;

/// The quickstart's weight average (see `TrainConfig::ema_decay`): none. Measured on
/// reaching with a decay of 0.995, the averaged snapshots scored more evenly on the
/// selection states, but the one chosen succeeded on 27 of 50 test states, every failure
/// a stop short of the bottle.
pub const DEFAULT_EMA_DECAY: f64 = 0.0;

/// The quickstart's optimiser steps.
pub const DEFAULT_STEPS: u64 = 2000;

impl QuickstartConfig {
    /// The defaults: 200 demonstrations (the paper's number for reaching), 2000 steps of
    /// `small` with 2 cm of noise on the gripper-point history, 50 test episodes.
    pub fn new(out: PathBuf, jobs: usize) -> Self {
        Self {
            out,
            task: TaskName::Reaching,
            demos: 200,
            steps: DEFAULT_STEPS,
            select_every: 200,
            select_from: None,
            select_episodes: 20,
            eval_episodes: 50,
            rrd_rollouts: 3,
            jobs,
            seed: 0,
            ema_decay: DEFAULT_EMA_DECAY,
            history_noise_m: DEFAULT_HISTORY_NOISE_M,
            history_noise_past_only: false,
            history_dropout: 0.0,
            image_shift_px: 0,
            scaled_control_loss: false,
            schedule: vril_learn::train::Schedule::Constant,
            conv_init: None,
            network: "small".into(),
            device: "flex".into(),
            test_first_seed: 0,
            aux_losses: true,
            gripper_input: false,
            learned_temperature: false,
            temperature_per_point: false,
            demo_disturbance_m: 0.0,
            demo_disturbance_scope: vril_sim::operator::DisturbanceScope::Everywhere,
        }
    }
}

/// What the quickstart did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct QuickstartSummary {
    /// The task.
    pub task: String,
    /// Demonstrations trained on.
    pub demos: usize,
    /// Their minutes.
    pub demo_minutes: f64,
    /// Their mean length (10 Hz ticks).
    pub demo_mean_length_ticks: f64,
    /// Optimiser steps.
    pub steps: u64,
    /// Optimiser steps a second in the training run that finished them (0 when an
    /// earlier run had finished them all).
    pub train_steps_per_s: f64,
    /// Every snapshot and its closed-loop score on the selection states.
    pub candidates: Vec<Candidate>,
    /// The step of the snapshot chosen (and evaluated).
    pub chosen_step: u64,
    /// The evaluation.
    pub eval: crate::eval::EvalSummary,
    /// Wall minutes per stage (demonstrations, training, choice, evaluation) of this run.
    pub stage_minutes: [f64; 4],
    /// Wall minutes in all.
    pub minutes: f64,
    /// The dataset.
    pub dataset: String,
    /// The chosen policy's model directory.
    pub model: String,
    /// The training run's directory (checkpoints, the last step's policy, the snapshots).
    pub training: String,
    /// The JSON report.
    pub report: String,
    /// The Rerun recording (loss curves and the first rollouts).
    pub rrd: String,
    /// Where it ran.
    pub machine: crate::machine::Machine,
}

/// One snapshot of the training run and how it did on the selection states.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Candidate {
    /// Its training step.
    pub step: u64,
    /// Successful episodes on the selection states.
    pub successes: u64,
    /// Episodes run, from train-split seed [`SELECTION_FIRST_SEED`] on.
    pub episodes: u64,
    /// The first seed of those episodes.
    pub first_seed: u64,
    /// Eq. 7 on the validation episodes at that step.
    pub validation_loss: Option<f64>,
    /// Its model directory.
    pub model: String,
}

/// The candidate to keep: the most successes, then the lower validation loss, then the
/// later step.
pub fn choose(candidates: &[Candidate]) -> Option<&Candidate> {
    candidates.iter().max_by(|a, b| {
        let loss = |c: &Candidate| c.validation_loss.unwrap_or(f64::INFINITY);
        a.successes
            .cmp(&b.successes)
            .then(loss(b).total_cmp(&loss(a)))
            .then(a.step.cmp(&b.step))
    })
}

impl QuickstartSummary {
    /// The Table I row and where things are.
    pub fn report(&self) -> String {
        let e = &self.eval;
        let chosen = self.candidates.iter().find(|c| c.step == self.chosen_step);
        let scores = self
            .candidates
            .iter()
            .map(|c| format!("{}: {}/{}", c.step, c.successes, c.episodes))
            .collect::<Vec<_>>()
            .join(", ");
        format!(
            "{:<12} {:>6} {:>8} {:>9} {:>18}\n{:<12} {:>6} {:>8.1} {:>8.1}% {:>8.1}% - {:>5.1}%\n\
             {} of {} test episodes succeeded with the policy of step {} of {} (chosen by {} on train-split states no demonstration started from; snapshots {})\n\
             {:.1} min in all (demonstrations {:.1}, training {:.1}, choice {:.1}, evaluation {:.1}) on {}\n\
             dataset  {}\nmodel    {}\ntraining {}\nreport   {}\nrerun    {} (open with `rerun {}`)\n",
            "task",
            "demos",
            "minutes",
            "success",
            "95% Wilson",
            self.task,
            self.demos,
            self.demo_minutes,
            100.0 * e.success_rate,
            100.0 * e.wilson_95[0],
            100.0 * e.wilson_95[1],
            e.successes,
            e.episodes,
            self.chosen_step,
            self.steps,
            chosen.map_or("-".to_owned(), |c| format!(
                "{}/{}",
                c.successes, c.episodes
            )),
            scores,
            self.minutes,
            self.stage_minutes[0],
            self.stage_minutes[1],
            self.stage_minutes[2],
            self.stage_minutes[3],
            self.machine.line(),
            self.dataset,
            self.model,
            self.training,
            self.report,
            self.rrd,
            self.rrd,
        )
    }
}

/// The selection score of the snapshot at `step`, read back when an earlier run of the
/// same settings left it.
fn score_snapshot(
    config: &QuickstartConfig,
    snapshots: &Snapshots,
    step: u64,
    progress: bool,
) -> anyhow::Result<Candidate> {
    let dir = snapshots.at(step);
    let saved = dir.join("selection.json");
    if let Ok(bytes) = std::fs::read(&saved)
        && let Ok(c) = serde_json::from_slice::<Candidate>(&bytes)
        && c.step == step
        && c.episodes == config.select_episodes
        && c.first_seed == SELECTION_FIRST_SEED
    {
        return Ok(c);
    }
    let policy = vril_learn::policy::PolicyMeta::read(&dir)
        .with_context(|| format!("reading the snapshot {}", dir.display()))?;
    if progress {
        eprintln!(
            "choosing: the snapshot of step {step} on {} train-split states",
            config.select_episodes
        );
    }
    let eval = EvalConfig {
        model: EvalModel::Trained(dir.clone()),
        task: config.task,
        split: Split::Train,
        first_seed: SELECTION_FIRST_SEED,
        episodes: config.select_episodes,
        shard: Shard::ALL,
        noise: true,
        record: None,
        rerun: None,
        rerun_first: 0,
        device: config.device.clone(),
        jobs: config.jobs,
    };
    let report = crate::eval::eval(&eval, progress)
        .with_context(|| format!("scoring the snapshot {}", dir.display()))?;
    let c = Candidate {
        step,
        successes: report.summary.successes,
        episodes: report.summary.episodes,
        first_seed: SELECTION_FIRST_SEED,
        validation_loss: policy.validation_loss,
        model: dir.display().to_string(),
    };
    vril_learn::policy::write_atomically(&saved, &serde_json::to_vec_pretty(&c)?)?;
    Ok(c)
}

/// Copies the model directory `from` to `to` (each file written atomically).
fn copy_model(from: &std::path::Path, to: &std::path::Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("creating {}", to.display()))?;
    for name in [
        vril_learn::policy::WEIGHTS_FILE,
        vril_learn::policy::META_FILE,
    ] {
        let bytes = std::fs::read(from.join(name))
            .with_context(|| format!("reading {}", from.join(name).display()))?;
        vril_learn::policy::write_atomically(&to.join(name), &bytes)?;
    }
    Ok(())
}
/// Runs `vril quickstart`.
pub fn quickstart(config: &QuickstartConfig, progress: bool) -> anyhow::Result<QuickstartSummary> {
    stages(config, progress, false)?.context("the quickstart stopped before its evaluation")
}

/// Runs the quickstart's stages up to the choice of the policy (demonstrations, training,
/// the choice among the snapshots), leaving it in `OUT/model/`: what a Slurm row's
/// training job does before the test evaluation runs as an array of shards. Their
/// merged report, written to `OUT/report.json`, is what the quickstart's last stage then
/// reads instead of evaluating again.
pub fn choose_policy(config: &QuickstartConfig, progress: bool) -> anyhow::Result<()> {
    stages(config, progress, true).map(|_| ())
}

/// The test evaluation's plan for the policy in `model`, as `vril eval` takes it.
pub fn test_evaluation(config: &QuickstartConfig, model: PathBuf) -> EvalConfig {
    EvalConfig {
        model: EvalModel::Trained(model),
        task: config.task,
        split: Split::Test,
        first_seed: config.test_first_seed,
        episodes: config.eval_episodes,
        shard: Shard::ALL,
        noise: true,
        record: None,
        rerun: None,
        rerun_first: config.rrd_rollouts,
        device: config.device.clone(),
        jobs: config.jobs,
    }
}

fn stages(
    config: &QuickstartConfig,
    progress: bool,
    stop_after_choice: bool,
) -> anyhow::Result<Option<QuickstartSummary>> {
    let started = Instant::now();
    std::fs::create_dir_all(&config.out)
        .with_context(|| format!("creating {}", config.out.display()))?;
    let dataset = config.out.join("demos");
    let training = config.out.join("training");
    let model = config.out.join("model");
    let report_path = config.out.join("report.json");
    let rrd = config.out.join("quickstart.rrd");
    if progress {
        eprintln!(
            "vril quickstart: {} scripted {} demonstrations, {} steps of the {} network (a snapshot every {}, those from step {} on scored on {} train-split states), {} test episodes, under {}",
            config.demos,
            config.task.as_str(),
            config.steps,
            config.network,
            config.select_every,
            config.select_from.unwrap_or(config.steps / 2),
            config.select_episodes,
            config.eval_episodes,
            config.out.display()
        );
    }
    let rec = crate::rerun_sink::open_training(&RerunTarget::Save(rrd.clone()), "vril quickstart")?;

    // 1. Demonstrations.
    let t = Instant::now();
    let demo = DemoConfig {
        task: config.task,
        split: Split::Train,
        first_seed: 0,
        episodes: config.demos,
        out: dataset.clone(),
        jobs: config.jobs,
        shard: crate::episodes::Shard::ALL,
        noise: true,
        keep_failures: false,
        hd_camera: false,
        disturbance_m: config.demo_disturbance_m,
        disturbance_scope: config.demo_disturbance_scope,
        rerun: None,
    };
    let demos = crate::demo::demo(&demo, progress).context("recording the demonstrations")?;
    let demo_minutes = t.elapsed().as_secs_f64() / 60.0;

    // 2. Training.
    let t = Instant::now();
    let mut network = network_config(&config.network, None, None)?;
    if let Some(start) = config.conv_init {
        network.conv_init = start;
    }
    network.gripper_input = config.gripper_input;
    network.learned_temperature = config.learned_temperature;
    network.temperature_per_point = config.temperature_per_point;
    let mut train = vril_learn::train::TrainConfig::new(network);
    train.steps = config.steps;
    train.seed = config.seed;
    train.ema_decay = config.ema_decay;
    train.history_noise_m = config.history_noise_m;
    train.history_noise_past_only = config.history_noise_past_only;
    train.history_dropout = config.history_dropout;
    train.scaled_control_loss = config.scaled_control_loss;
    train.image_shift_px = config.image_shift_px;
    train.schedule = config.schedule;
    if !config.aux_losses {
        train.loss.aux = 0.0;
    }
    train.validate_every = 200;
    train.checkpoint_every = 200;
    let snapshots = Snapshots {
        every: config.select_every,
        dir: training.join("snapshots"),
    };
    let args = TrainArgs {
        data: vec![dataset.clone()],
        out: training.clone(),
        config: train,
        device: config.device.clone(),
        rerun: Some(rec.clone()),
        time_limit_s: None,
        snapshots: Some(snapshots.clone()),
    };
    let (trained, _) = crate::train_cli::train(&args, progress).context("training the policy")?;
    let train_minutes = t.elapsed().as_secs_f64() / 60.0;

    // 3. The choice among the snapshots, on train-split states no demonstration used.
    let t = Instant::now();
    anyhow::ensure!(
        config.demos <= SELECTION_FIRST_SEED,
        "--demos {} would reach the seeds the snapshots are chosen on ({SELECTION_FIRST_SEED} on)",
        config.demos
    );
    // The last step's policy is always a candidate (the training directory holds it);
    // snapshots a run with other settings did not leave are passed over.
    let last = snapshots.at(trained.steps);
    if !last.join(vril_learn::policy::META_FILE).exists() {
        copy_model(&training, &last).context("keeping the last step's policy")?;
    }
    let mut candidates = Vec::new();
    let from = config.select_from.unwrap_or(config.steps / 2);
    for step in snapshots
        .steps(trained.steps)
        .into_iter()
        .filter(|&s| s >= from || s == trained.steps)
    {
        if snapshots
            .at(step)
            .join(vril_learn::policy::META_FILE)
            .exists()
        {
            candidates.push(score_snapshot(config, &snapshots, step, progress)?);
        } else if progress {
            eprintln!("choosing: no snapshot of step {step} (an earlier run's settings)");
        }
    }
    let chosen = choose(&candidates)
        .cloned()
        .context("the training run left no snapshot")?;
    copy_model(std::path::Path::new(&chosen.model), &model).context("keeping the chosen policy")?;
    let choice_minutes = t.elapsed().as_secs_f64() / 60.0;
    if stop_after_choice {
        rec.flush_blocking()?;
        return Ok(None);
    }

    // 4. Evaluation (read back when a whole one of this policy is there already).
    let t = Instant::now();
    let eval = EvalConfig {
        rerun: Some(rec.clone()),
        ..test_evaluation(config, model.clone())
    };
    let report = match crate::eval::finished(&report_path, &eval) {
        Some(report) => {
            if progress {
                eprintln!("evaluation: done before ({})", report_path.display());
            }
            report
        }
        None => {
            let report = crate::eval::eval(&eval, progress).context("evaluating the policy")?;
            let json = serde_json::to_vec_pretty(&report)?;
            vril_learn::policy::write_atomically(&report_path, &json)?;
            report
        }
    };
    rec.flush_blocking()?;
    let eval_minutes = t.elapsed().as_secs_f64() / 60.0;
    Ok(Some(QuickstartSummary {
        task: config.task.as_str().to_owned(),
        demos: demos.episodes,
        demo_minutes: demos.total_minutes,
        demo_mean_length_ticks: demos.mean_length_ticks,
        train_steps_per_s: trained.steps_per_s,
        steps: trained.steps,
        chosen_step: chosen.step,
        candidates,
        eval: report.summary,
        stage_minutes: [demo_minutes, train_minutes, choice_minutes, eval_minutes],
        minutes: started.elapsed().as_secs_f64() / 60.0,
        dataset: dataset.display().to_string(),
        model: model.display().to_string(),
        training: training.display().to_string(),
        report: report_path.display().to_string(),
        rrd: rrd.display().to_string(),
        machine: crate::machine::Machine::detect(),
    }))
}

/// The whole loop on an embedded default: scripted reaching demonstrations, the
/// small network trained on them, 50 test episodes, the Table I row. Resumes.
#[derive(clap::Args)]
pub struct QuickstartCli {
    /// Everything is written under this directory.
    #[arg(long, default_value = "vril-quickstart")]
    pub out: std::path::PathBuf,
    /// Scripted demonstrations.
    #[arg(long, default_value_t = 200)]
    pub demos: u64,
    /// Training steps.
    #[arg(long, default_value_t = DEFAULT_STEPS)]
    pub steps: u64,
    /// A snapshot of the policy every this many steps (and at the end) is a
    /// candidate; the one that does best on held-out train-split states is kept.
    #[arg(long, default_value_t = 200)]
    pub select_every: u64,
    /// Only the snapshots from this step on are candidates (and the last step's
    /// always). Default: half of --steps.
    #[arg(long)]
    pub select_from: Option<u64>,
    /// Closed-loop episodes per candidate (train-split states no demonstration
    /// started from).
    #[arg(long, default_value_t = 20)]
    pub select_episodes: u64,
    /// Test episodes.
    #[arg(long, default_value_t = 50)]
    pub episodes: u64,
    /// The policy is an exponential moving average of the trained weights with this
    /// decay per step (0: the trained weights themselves).
    #[arg(long, default_value_t = DEFAULT_EMA_DECAY)]
    pub ema_decay: f64,
    /// Standard deviation (m) of noise on the training batches' gripper-point
    /// history (0: none).
    #[arg(long, default_value_t = DEFAULT_HISTORY_NOISE_M)]
    pub history_noise: f64,
    /// The history noise spares the current points `p_t` (only `p_{t-4:t-1}`).
    #[arg(long)]
    pub history_noise_past_only: bool,
    /// Each training sample's frame moves by up to this many pixels of the network's
    /// input on each axis, the border repeating (0: none, the paper's).
    #[arg(long, default_value_t = 0, value_name = "PIXELS")]
    pub image_shift: usize,
    /// How the learning rate changes over the run: constant (the paper's) or cosine
    /// (half a cosine down to zero at the last step).
    #[arg(long, default_value = "constant")]
    pub lr_schedule: String,
    /// The convolutions' starting scale: he (the default: the depth and 5x5 layers
    /// in He's range, the Gabor filters at He's norm) or uniform (the paper's
    /// [-0.01, 0.01], the Gabor filters at norm 0.1).
    #[arg(long)]
    pub conv_init: Option<String>,
    /// Seeds the network's initial weights, its batches, the history noise and the
    /// validation split (the demonstrations are always seeds 0 on).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episodes run at once (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Print JSON instead of the readable summary.
    #[arg(long)]
    pub json: bool,
}

impl QuickstartCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        let Self {
            out,
            demos,
            steps,
            select_every,
            select_from,
            select_episodes,
            episodes,
            ema_decay,
            history_noise,
            history_noise_past_only,
            image_shift,
            lr_schedule,
            conv_init,
            seed,
            jobs,
            json,
        } = self;
        if !(1..=100_000).contains(&demos) || !(1..=10_000_000).contains(&steps) {
            anyhow::bail!("--demos and --steps must be at least 1");
        }
        if select_every == 0 || !(1..=100_000).contains(&select_episodes) {
            anyhow::bail!(
                "--select-every must be at least 1 and --select-episodes between 1 and 100000"
            );
        }
        if !(1..=100_000).contains(&episodes) {
            anyhow::bail!("--episodes must be between 1 and 100000, got {episodes}");
        }
        crate::cli::check_average_and_noise(ema_decay, history_noise)?;
        let mut config = QuickstartConfig::new(out, crate::cli::default_jobs(jobs)?);
        config.ema_decay = ema_decay;
        config.history_noise_m = history_noise;
        config.history_noise_past_only = history_noise_past_only;
        config.schedule = vril_learn::train::Schedule::parse(&lr_schedule)?;
        config.image_shift_px = crate::cli::image_shift(
            image_shift,
            &vril_learn::policy::NetworkConfig::named(&config.network)?,
        )?;
        if let Some(start) = conv_init {
            config.conv_init =
                Some(crate::train_cli::network_config("small", None, Some(&start))?.conv_init);
        }
        config.seed = seed;
        config.demos = demos;
        config.steps = steps;
        config.select_every = select_every;
        config.select_from = select_from;
        config.select_episodes = select_episodes;
        config.eval_episodes = episodes;
        let summary = quickstart(&config, !json)?;
        crate::cli::print_result(json, &summary.report(), &summary)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candidate(step: u64, successes: u64, loss: Option<f64>) -> Candidate {
        Candidate {
            step,
            successes,
            episodes: 20,
            first_seed: SELECTION_FIRST_SEED,
            validation_loss: loss,
            model: format!("step-{step}"),
        }
    }

    #[test]
    fn the_choice_is_the_most_successes_then_the_lower_loss_then_the_later_step() {
        let c = [
            candidate(200, 9, Some(0.9)),
            candidate(400, 14, Some(0.7)),
            candidate(600, 14, Some(0.6)),
            candidate(800, 12, Some(0.5)),
        ];
        assert_eq!(choose(&c).unwrap().step, 600);
        let tie = [candidate(200, 5, None), candidate(400, 5, None)];
        assert_eq!(choose(&tie).unwrap().step, 400);
        let known_loss = [candidate(200, 5, Some(1.0)), candidate(400, 5, None)];
        assert_eq!(choose(&known_loss).unwrap().step, 200);
        assert!(choose(&[]).is_none());
    }

    #[test]
    fn snapshots_fall_on_every_multiple_and_on_the_last_step() {
        let s = Snapshots {
            every: 200,
            dir: "x".into(),
        };
        assert_eq!(
            s.steps(1600),
            vec![200, 400, 600, 800, 1000, 1200, 1400, 1600]
        );
        assert_eq!(s.steps(500), vec![200, 400, 500]);
        assert_eq!(s.steps(100), vec![100]);
        assert_eq!(s.at(400), std::path::Path::new("x/step-000400"));
    }
}
