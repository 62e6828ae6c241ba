//! `vril quickstart`: the whole promise in one headless command. Scripted demonstrations
//! of `reaching`, the `small` network trained on them, 50 closed-loop episodes on test
//! initial states, and the Table I row. Every stage resumes: run it again after a kill.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use vril_sim::tasks::{Split, TaskName};

use crate::demo::DemoConfig;
use crate::eval::{EvalConfig, EvalModel, EvalReport, Shard};
use crate::rerun_sink::RerunTarget;
use crate::train_cli::{TrainArgs, network_config};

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
    /// Test episodes evaluated.
    pub eval_episodes: u64,
    /// Rollouts of the evaluation written to the `.rrd` (with the loss curves).
    pub rrd_rollouts: u64,
    /// Episodes run at once.
    pub jobs: usize,
    /// Seeds the network, its batches and validation split.
    pub seed: u64,
}

impl QuickstartConfig {
    /// The defaults: 200 demonstrations (the paper's number for reaching), 1600 steps of
    /// `small`, 50 test episodes.
    pub fn new(out: PathBuf, jobs: usize) -> Self {
        Self {
            out,
            task: TaskName::Reaching,
            demos: 200,
            steps: 1600,
            eval_episodes: 50,
            rrd_rollouts: 3,
            jobs,
            seed: 0,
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
    /// Optimiser steps.
    pub steps: u64,
    /// The evaluation.
    pub eval: crate::eval::EvalSummary,
    /// Wall minutes per stage (demonstrations, training, evaluation) of this run.
    pub stage_minutes: [f64; 3],
    /// Wall minutes in all.
    pub minutes: f64,
    /// The dataset.
    pub dataset: String,
    /// The model directory.
    pub model: String,
    /// The JSON report.
    pub report: String,
    /// The Rerun recording (loss curves and the first rollouts).
    pub rrd: String,
    /// Where it ran.
    pub machine: crate::machine::Machine,
}

impl QuickstartSummary {
    /// The Table I row and where things are.
    pub fn report(&self) -> String {
        let e = &self.eval;
        format!(
            "{:<12} {:>6} {:>8} {:>9} {:>18}\n{:<12} {:>6} {:>8.1} {:>8.1}% {:>8.1}% - {:>5.1}%\n\
             {} of {} test episodes succeeded; {} training steps; {:.1} min in all (demonstrations {:.1}, training {:.1}, evaluation {:.1}) on {}\n\
             dataset {}\nmodel   {}\nreport  {}\nrerun   {} (open with `rerun {}`)\n",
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
            self.steps,
            self.minutes,
            self.stage_minutes[0],
            self.stage_minutes[1],
            self.stage_minutes[2],
            self.machine.line(),
            self.dataset,
            self.model,
            self.report,
            self.rrd,
            self.rrd,
        )
    }
}

/// Runs `vril quickstart`.
pub fn quickstart(config: &QuickstartConfig, progress: bool) -> anyhow::Result<QuickstartSummary> {
    let started = Instant::now();
    std::fs::create_dir_all(&config.out)
        .with_context(|| format!("creating {}", config.out.display()))?;
    let dataset = config.out.join("demos");
    let model = config.out.join("model");
    let report_path = config.out.join("report.json");
    let rrd = config.out.join("quickstart.rrd");
    if progress {
        eprintln!(
            "vril quickstart: {} scripted {} demonstrations, {} steps of the small network, {} test episodes, under {}",
            config.demos,
            config.task.as_str(),
            config.steps,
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
        noise: true,
        keep_failures: false,
        hd_camera: false,
        rerun: None,
    };
    let demos = crate::demo::demo(&demo, progress).context("recording the demonstrations")?;
    let demo_minutes = t.elapsed().as_secs_f64() / 60.0;

    // 2. Training.
    let t = Instant::now();
    let mut train = vril_learn::train::TrainConfig::new(network_config("small", None)?);
    train.steps = config.steps;
    train.seed = config.seed;
    train.validate_every = 200;
    train.checkpoint_every = 200;
    let args = TrainArgs {
        data: vec![dataset.clone()],
        out: model.clone(),
        config: train,
        device: "flex".into(),
        rerun: Some(rec.clone()),
        time_limit_s: None,
    };
    let (trained, _) = crate::train_cli::train(&args, progress).context("training the policy")?;
    let train_minutes = t.elapsed().as_secs_f64() / 60.0;

    // 3. Evaluation.
    let t = Instant::now();
    let eval = EvalConfig {
        model: EvalModel::Trained(model.clone()),
        task: config.task,
        split: Split::Test,
        first_seed: 0,
        episodes: config.eval_episodes,
        shard: Shard { index: 0, count: 1 },
        noise: true,
        record: None,
        rerun: Some(rec.clone()),
        rerun_first: config.rrd_rollouts,
        device: "flex".into(),
        jobs: config.jobs,
    };
    let report: EvalReport = crate::eval::eval(&eval, progress).context("evaluating the policy")?;
    let json = serde_json::to_vec_pretty(&report)?;
    vril_learn::policy::write_atomically(&report_path, &json)?;
    rec.flush_blocking()?;
    let eval_minutes = t.elapsed().as_secs_f64() / 60.0;
    Ok(QuickstartSummary {
        task: config.task.as_str().to_owned(),
        demos: demos.episodes,
        demo_minutes: demos.total_minutes,
        steps: trained.steps,
        eval: report.summary,
        stage_minutes: [demo_minutes, train_minutes, eval_minutes],
        minutes: started.elapsed().as_secs_f64() / 60.0,
        dataset: dataset.display().to_string(),
        model: model.display().to_string(),
        report: report_path.display().to_string(),
        rrd: rrd.display().to_string(),
        machine: crate::machine::Machine::detect(),
    })
}
