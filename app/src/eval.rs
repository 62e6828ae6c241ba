//! `vril eval`: closed-loop evaluation the way Table I measures success. Each episode
//! starts from a seeded initial state of the split; every 100 ms the policy receives the
//! rendered observation (nothing else), its control is integrated into the next target
//! through the governor a person's input passes, and the task's judge decides. Reports
//! carry every episode's verdict, so shards run anywhere merge into the table one run
//! gives.

use crate::rerun;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use vril_learn::policy::TrainedPolicy;
use vril_render::{Gpu, GpuConfig};
use vril_sim::operator::ScriptedOperator;
use vril_sim::tasks::{Split, TaskName};
pub use vril_sim::verdicts::{EpisodeResult, EvalSummary, summarise, wilson_95};

use crate::episodes::{Driver, EpisodeRun, EpisodeSetup, Shard, in_parallel, run_episode};

/// What is evaluated.
#[derive(Clone, Debug, PartialEq)]
pub enum EvalModel {
    /// The scripted demonstrator (privileged): the ceiling row.
    Scripted,
    /// A trained model directory.
    Trained(PathBuf),
}

impl EvalModel {
    /// `scripted` or a model directory.
    pub fn parse(s: &str) -> Self {
        if s == "scripted" {
            Self::Scripted
        } else {
            Self::Trained(PathBuf::from(s))
        }
    }

    fn name(&self) -> String {
        match self {
            Self::Scripted => "scripted".into(),
            Self::Trained(p) => p.display().to_string(),
        }
    }
}

/// What `vril eval` does.
pub struct EvalConfig {
    /// The model.
    pub model: EvalModel,
    /// The task (a trained model must be of it).
    pub task: TaskName,
    /// The split of the initial states.
    pub split: Split,
    /// The first seed.
    pub first_seed: u64,
    /// Episodes of the whole evaluation (all shards).
    pub episodes: u64,
    /// This run's share.
    pub shard: Shard,
    /// The structured-light depth noise model on (as in recording).
    pub noise: bool,
    /// Write each rollout as an episode file (operator kind `policy`) into this dataset.
    pub record: Option<PathBuf>,
    /// Stream rollouts to Rerun.
    pub rerun: Option<rerun::RecordingStream>,
    /// Only the first this many episodes of the evaluation go to Rerun.
    pub rerun_first: u64,
    /// The compute device for a trained model.
    pub device: String,
    /// Episodes run at once.
    pub jobs: usize,
}

fn noise_on() -> bool {
    true
}

/// A report: what was evaluated and every verdict.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// `scripted` or the model directory.
    pub model: String,
    /// The task.
    pub task: String,
    /// The split.
    pub split: String,
    /// The first seed of the whole evaluation.
    pub first_seed: u64,
    /// Episodes of the whole evaluation.
    pub planned_episodes: u64,
    /// The shards this report holds (one, or all merged).
    pub shards: Vec<Shard>,
    /// The structured-light depth noise model was on (reports written before this
    /// field existed were all made with it on).
    #[serde(default = "noise_on")]
    pub noise: bool,
    /// Every episode, by seed.
    pub results: Vec<EpisodeResult>,
    /// The table row.
    pub summary: EvalSummary,
    /// All planned episodes are here.
    pub complete: bool,
    /// The model's steps and config, when trained.
    pub model_info: serde_json::Value,
    /// Where it ran.
    pub machine: crate::machine::Machine,
}

impl EvalReport {
    /// The Table I row and the failure modes.
    pub fn report(&self) -> String {
        let s = &self.summary;
        let mut out = format!(
            "{:<16} {:>8} {:>9} {:>18} {:>12}\n",
            "task", "episodes", "success", "95% Wilson", "mean length"
        );
        out += &format!(
            "{:<16} {:>8} {:>8.1}% {:>8.1}% - {:>5.1}% {:>9.1} tk\n",
            self.task,
            s.episodes,
            100.0 * s.success_rate,
            100.0 * s.wilson_95[0],
            100.0 * s.wilson_95[1],
            s.mean_length_ticks
        );
        for (mode, count) in &s.failure_modes {
            out += &format!("  failure: {mode}: {count}\n");
        }
        if s.unexplained_failures > 0 {
            out += &format!(
                "  failure without a named mode: {}\n",
                s.unexplained_failures
            );
        }
        out += &format!(
            "model {} on {} {} seeds from {}{}\n",
            self.model,
            self.planned_episodes,
            self.split,
            self.first_seed,
            if self.complete {
                String::new()
            } else {
                format!(
                    " (shards {}: {} of {} episodes)",
                    self.shards
                        .iter()
                        .map(|s| format!("{}/{}", s.index, s.count))
                        .collect::<Vec<_>>()
                        .join(","),
                    s.episodes,
                    self.planned_episodes
                )
            }
        );
        out
    }
}

fn run_one(
    gpu: &Gpu,
    config: &EvalConfig,
    trained: Option<&TrainedPolicy>,
    setup: &EpisodeSetup,
    seed: u64,
    dir: Option<&Path>,
) -> anyhow::Result<EpisodeRun> {
    let streamed;
    let setup = if seed - config.first_seed < config.rerun_first {
        setup
    } else {
        streamed = EpisodeSetup {
            rerun: None,
            ..setup.clone()
        };
        &streamed
    };
    match (&config.model, trained) {
        (EvalModel::Trained(model), Some(trained)) => {
            // Each episode's own copy: a policy may remember earlier observations.
            let mut policy = trained.clone();
            let about = serde_json::json!({
                "model": model.display().to_string(),
                "network": policy.meta.network,
                "steps": policy.meta.steps,
            });
            run_episode(
                gpu,
                setup,
                seed,
                dir,
                Driver::Policy {
                    policy: &mut policy,
                    about,
                },
            )
        }
        _ => {
            let op = ScriptedOperator::new(config.task, config.split, seed);
            run_episode(gpu, setup, seed, dir, Driver::Scripted(Box::new(op)))
        }
    }
}

/// What a report keeps of the trained model it judged: the task, network, steps and
/// validation loss, which tell one training's policy from another's.
fn model_info(meta: &vril_learn::policy::PolicyMeta) -> serde_json::Value {
    serde_json::json!({
        "task": meta.task,
        "network": meta.network,
        "steps": meta.steps,
        "validation_loss": meta.validation_loss,
    })
}

/// The report at `path` when it already holds every verdict `config` asks for: the same
/// model (for a trained one, the policy now in its directory: its task, network, steps
/// and validation loss), task, split, seeds, noise and shard. A whole evaluation is an
/// unsharded run's report or the merge of every shard's; a shard's is that shard's.
/// `None` when the file is missing, unreadable or of another evaluation: then it is run.
pub fn finished(path: &std::path::Path, config: &EvalConfig) -> Option<EvalReport> {
    let report: EvalReport = serde_json::from_slice(&std::fs::read(path).ok()?).ok()?;
    let info = match &config.model {
        EvalModel::Scripted => serde_json::Value::Null,
        EvalModel::Trained(m) => model_info(&vril_learn::policy::PolicyMeta::read(m).ok()?),
    };
    let seeds: Vec<u64> = report.results.iter().map(|r| r.seed).collect();
    let same = report.model == config.model.name()
        && report.task == config.task.as_str()
        && report.split == config.split.as_str()
        && report.first_seed == config.first_seed
        && report.planned_episodes == config.episodes
        && report.noise == config.noise
        && report.model_info == info
        && seeds == config.shard.seeds(config.first_seed, config.episodes);
    same.then_some(report)
}

/// Runs `vril eval`.
pub fn eval(config: &EvalConfig, progress: bool) -> anyhow::Result<EvalReport> {
    eval_with(config, progress, &mut |_| {}, &|| false)
}

/// [`eval`], telling `on_result` of every episode as it is judged, and ending early (a
/// report of the episodes judged so far, not `complete`) once `stop` says so: the
/// learner panel's evaluation, off the UI thread.
pub fn eval_with(
    config: &EvalConfig,
    progress: bool,
    on_result: &mut dyn FnMut(&EpisodeResult),
    stop: &dyn Fn() -> bool,
) -> anyhow::Result<EvalReport> {
    let trained = match &config.model {
        EvalModel::Scripted => None,
        EvalModel::Trained(model) => Some(
            TrainedPolicy::open(model, vril_learn::policy::device(&config.device)?)
                .with_context(|| format!("opening the model {}", model.display()))?,
        ),
    };
    let model_info = match (&config.model, &trained) {
        (EvalModel::Trained(model), Some(p)) => {
            if p.meta.task != config.task.as_str() {
                anyhow::bail!(
                    "the model {} was trained for {}, not {}",
                    model.display(),
                    p.meta.task,
                    config.task.as_str()
                );
            }
            model_info(&p.meta)
        }
        _ => serde_json::Value::Null,
    };
    let gpu = Gpu::new(&GpuConfig::default())
        .context("a GPU (or Mesa's lavapipe) for the head camera")?;
    let setup = EpisodeSetup {
        task: config.task,
        split: config.split,
        noise: config.noise,
        hd_camera: false,
        rerun: config.rerun.clone(),
    };
    let mut dataset = match &config.record {
        Some(dir) => Some(
            vril_learn::dataset::Dataset::open(dir, config.task.as_str())
                .with_context(|| format!("opening the dataset {}", dir.display()))?
                .0,
        ),
        None => None,
    };
    let work = dataset.as_ref().map(vril_learn::dataset::Dataset::work_dir);
    let seeds = config.shard.seeds(config.first_seed, config.episodes);
    let bar = if progress {
        ProgressBar::new(seeds.len() as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{msg:>16} [{bar:30}] {pos}/{len} episodes ({eta}) {prefix}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(format!("eval {}", config.task.as_str()));
    let mut results = Vec::new();
    for chunk in seeds.chunks(config.jobs.max(1)) {
        if stop() {
            break;
        }
        let runs = in_parallel(chunk, "eval", |&seed| {
            run_one(
                &gpu,
                config,
                trained.as_ref(),
                &setup,
                seed,
                work.as_deref(),
            )
        });
        for (&seed, run) in chunk.iter().zip(runs) {
            let run = run.with_context(|| format!("{} seed {seed}", config.task.as_str()))?;
            let file = match (&mut dataset, &run.path) {
                (Some(d), Some(p)) => Some(d.add(p)?.display().to_string()),
                _ => None,
            };
            results.push(EpisodeResult {
                seed,
                success: run.outcome.success,
                failures: run.outcome.failures.clone(),
                detail: run.outcome.detail.clone(),
                length_ticks: match config.model {
                    EvalModel::Scripted => run.outcome.length_ticks,
                    EvalModel::Trained(_) => run.active_ticks,
                },
                file,
            });
            if let Some(r) = results.last() {
                on_result(r);
            }
            bar.inc(1);
            let k = results.iter().filter(|r| r.success).count();
            bar.set_prefix(format!("{k}/{} succeeded", results.len()));
        }
    }
    bar.finish_and_clear();
    if let Some(w) = &work {
        let _ = std::fs::remove_dir(w);
    }
    let summary = summarise(&results);
    Ok(EvalReport {
        model: config.model.name(),
        task: config.task.as_str().to_owned(),
        split: config.split.as_str().to_owned(),
        first_seed: config.first_seed,
        planned_episodes: config.episodes,
        shards: vec![config.shard],
        noise: config.noise,
        complete: results.len() as u64 == config.episodes,
        results,
        summary,
        model_info,
        machine: crate::machine::Machine::detect(),
    })
}

/// Joins shard reports of one evaluation into the report a single run gives.
pub fn merge(reports: &[EvalReport]) -> anyhow::Result<EvalReport> {
    let first = reports.first().context("no report to merge")?;
    let mut results: BTreeMap<u64, EpisodeResult> = BTreeMap::new();
    let mut shards = Vec::new();
    for r in reports {
        let same = r.model == first.model
            && r.task == first.task
            && r.split == first.split
            && r.first_seed == first.first_seed
            && r.planned_episodes == first.planned_episodes
            && r.noise == first.noise
            && r.model_info == first.model_info;
        if !same {
            anyhow::bail!(
                "the reports are not of one evaluation: {} {} {} from seed {} ({} episodes) vs {} {} {} from seed {} ({} episodes)",
                first.model,
                first.task,
                first.split,
                first.first_seed,
                first.planned_episodes,
                r.model,
                r.task,
                r.split,
                r.first_seed,
                r.planned_episodes
            );
        }
        for e in &r.results {
            if let Some(prev) = results.insert(e.seed, e.clone())
                && prev != *e
            {
                anyhow::bail!("seed {} has two different verdicts in the reports", e.seed);
            }
        }
        shards.extend(r.shards.iter().copied());
    }
    shards.sort_by_key(|s| (s.count, s.index));
    shards.dedup();
    let results: Vec<EpisodeResult> = results.into_values().collect();
    let summary = summarise(&results);
    Ok(EvalReport {
        model: first.model.clone(),
        task: first.task.clone(),
        split: first.split.clone(),
        first_seed: first.first_seed,
        planned_episodes: first.planned_episodes,
        shards,
        noise: first.noise,
        complete: results.len() as u64 == first.planned_episodes,
        results,
        summary,
        model_info: first.model_info.clone(),
        machine: crate::machine::Machine::detect(),
    })
}

/// `vril eval`'s subcommand.
#[derive(clap::Subcommand)]
pub enum EvalCommand {
    /// Join shard reports into the table one run gives.
    Merge {
        /// The reports (JSON files written by `vril eval --report`).
        #[arg(required = true)]
        reports: Vec<std::path::PathBuf>,
        /// Write the merged JSON report here.
        #[arg(long)]
        report: Option<std::path::PathBuf>,
        /// Print JSON instead of the readable table.
        #[arg(long)]
        json: bool,
    },
}

/// Closed-loop evaluation of a model (or the scripted operator) on seeded initial
/// states: success with a 95% Wilson interval, failure modes, mean length.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct EvalCli {
    /// `merge`, or none: an evaluation.
    #[command(subcommand)]
    pub merge: Option<EvalCommand>,
    /// A model directory, or `scripted` for the ceiling row.
    #[arg(long)]
    pub model: Option<String>,
    /// The task (kebab-case name, see `vril tasks`).
    #[arg(long)]
    pub task: Option<String>,
    /// Episodes of the whole evaluation.
    #[arg(long, default_value_t = 50)]
    pub episodes: u64,
    /// `test` or `train`.
    #[arg(long, default_value = "test")]
    pub split: String,
    /// The first initial-state seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run every N-th episode starting at K (K/N), for batch schedulers; join the
    /// reports with `vril eval merge`. `slurm`: this job-array element's shard
    /// (SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT), so one `sbatch --array=0-N` line
    /// runs it.
    #[arg(long, default_value = "0/1")]
    pub shard: crate::episodes::Shard,
    /// Write the JSON report here.
    #[arg(long)]
    pub report: Option<std::path::PathBuf>,
    /// When the --report file already holds this evaluation's verdicts (the same model
    /// and policy, task, split, seeds, noise and shard), print it instead of running the
    /// episodes again: a resubmitted batch job does only what is unfinished.
    #[arg(long, requires = "report")]
    pub resume: bool,
    /// Record each rollout as an episode (operator kind `policy`) into this dataset.
    #[arg(long)]
    pub record: Option<std::path::PathBuf>,
    /// Stream the rollouts to Rerun: spawn, save:OUT.rrd, connect:HOST:PORT or web (serves
    /// the web viewer on loopback and prints its URL).
    #[arg(long)]
    pub rerun: Option<crate::rerun_sink::RerunTarget>,
    /// Render noise-free depth (the structured-light model is on by default).
    #[arg(long)]
    pub no_noise: bool,
    /// Episodes run at once (default: the number of cores); the verdicts are the same.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Compute device: flex (CPU), or wgpu in a build with `--features wgpu`.
    #[arg(long, default_value = "flex")]
    pub device: String,
    /// Print JSON instead of the readable table.
    #[arg(long)]
    pub json: bool,
}

impl EvalCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            Self {
                merge:
                    Some(EvalCommand::Merge {
                        reports,
                        report,
                        json,
                    }),
                ..
            } => {
                let mut parsed = Vec::new();
                for p in &reports {
                    let text = std::fs::read_to_string(p)
                        .with_context(|| format!("reading the report {}", p.display()))?;
                    parsed.push(
                        serde_json::from_str::<EvalReport>(&text).with_context(|| {
                            format!("{} is not a vril eval report", p.display())
                        })?,
                    );
                }
                let merged = merge(&parsed)?;
                crate::cli::write_report(report.as_deref(), &merged)?;
                crate::cli::print_result(json, &merged.report(), &merged.summary)?;
            }
            Self {
                merge: None,
                model,
                task,
                episodes,
                split,
                seed,
                shard,
                report,
                resume,
                record,
                rerun,
                no_noise,
                jobs,
                device,
                json,
            } => {
                let (Some(model), Some(task)) = (model, task) else {
                    anyhow::bail!(
                        "vril eval needs --model (a model directory or scripted) and --task"
                    );
                };
                if !(1..=1_000_000).contains(&episodes) {
                    anyhow::bail!("--episodes must be between 1 and 1000000, got {episodes}");
                }
                let config = EvalConfig {
                    model: EvalModel::parse(&model),
                    task: task.parse()?,
                    split: crate::cli::parse_split(&split)?,
                    first_seed: seed,
                    episodes,
                    shard,
                    noise: !no_noise,
                    record,
                    rerun: rerun
                        .as_ref()
                        .map(|r| crate::rerun_sink::open(r, "vril eval"))
                        .transpose()?,
                    rerun_first: u64::MAX,
                    device,
                    jobs: crate::cli::default_jobs(jobs)?,
                };
                let done = match (&report, resume) {
                    (Some(path), true) => finished(path, &config),
                    _ => None,
                };
                if let (Some(result), Some(path)) = (&done, &report) {
                    if !json {
                        eprintln!(
                            "vril eval: {} already holds these verdicts; not run again",
                            path.display()
                        );
                    }
                    crate::cli::print_result(json, &result.report(), &result.summary)?;
                    return Ok(());
                }
                let result = eval(&config, !json)?;
                if let Some(rec) = &config.rerun {
                    rec.flush_blocking()?;
                }
                crate::cli::write_report(report.as_deref(), &result)?;
                crate::cli::print_result(json, &result.report(), &result.summary)?;
                crate::rerun_sink::linger(rerun.as_ref());
            }
        }
        Ok(())
    }
}
