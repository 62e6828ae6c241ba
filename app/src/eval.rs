//! `vril eval`: closed-loop evaluation the way Table I measures success. Each episode
//! starts from a seeded initial state of the split; every 100 ms the policy receives the
//! rendered observation (nothing else), its control is integrated into the next target
//! through the governor a person's input passes, and the task's judge decides. Reports
//! carry every episode's verdict, so shards run anywhere merge into the table one run
//! gives.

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

use crate::demo::{DemoConfig, Driver, EpisodeRun, in_parallel, run_episode};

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

/// Every `count`-th episode starting at `index` (`K/N` on the command line).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// `K`.
    pub index: u64,
    /// `N`.
    pub count: u64,
}

impl Shard {
    /// This job's shard of a Slurm job array (`sbatch --array=0-3` gives shards 0/4 to
    /// 3/4): `SLURM_ARRAY_TASK_ID` less `SLURM_ARRAY_TASK_MIN` (0 when unset) of
    /// `SLURM_ARRAY_TASK_COUNT`, read through `var` (`std::env::var` on the command line).
    pub fn from_slurm(var: impl Fn(&str) -> Option<String>) -> Result<Self, String> {
        let number = |name: &str| -> Result<Option<u64>, String> {
            var(name)
                .map(|v| {
                    v.trim()
                        .parse::<u64>()
                        .map_err(|_| format!("--shard slurm: {name} is {v:?}, not a number"))
                })
                .transpose()
        };
        let (Some(id), Some(count)) = (
            number("SLURM_ARRAY_TASK_ID")?,
            number("SLURM_ARRAY_TASK_COUNT")?,
        ) else {
            return Err(
                "--shard slurm: SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT are not set \
                 (run it as an element of a job array: sbatch --array=0-N)"
                    .into(),
            );
        };
        let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let index = id.checked_sub(min).filter(|&k| k < count).ok_or_else(|| {
            format!(
                "--shard slurm: task {id} of an array from {min} with {count} tasks (use a \
                 contiguous array, --array=0-{})",
                count.saturating_sub(1)
            )
        })?;
        Ok(Self { index, count })
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.trim() == "slurm" {
            return Self::from_slurm(|name| std::env::var(name).ok());
        }
        let bad = || format!("--shard {s:?}: use K/N with 0 <= K < N, e.g. 0/4, or slurm");
        let (k, n) = s.split_once('/').ok_or_else(bad)?;
        let (index, count): (u64, u64) = (
            k.trim().parse().map_err(|_| bad())?,
            n.trim().parse().map_err(|_| bad())?,
        );
        if count == 0 || index >= count {
            return Err(bad());
        }
        Ok(Self { index, count })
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

/// The seeds of `shard` of `episodes` starting at `first_seed`.
pub fn shard_seeds(first_seed: u64, episodes: u64, shard: Shard) -> Vec<u64> {
    (0..episodes)
        .filter(|i| i % shard.count == shard.index)
        .map(|i| first_seed + i)
        .collect()
}

fn run_one(
    gpu: &Gpu,
    config: &EvalConfig,
    trained: Option<&TrainedPolicy>,
    demo: &DemoConfig,
    seed: u64,
    dir: Option<&Path>,
) -> anyhow::Result<EpisodeRun> {
    let streamed;
    let demo = if seed - config.first_seed < config.rerun_first {
        demo
    } else {
        streamed = DemoConfig {
            rerun: None,
            ..demo.clone()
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
                demo,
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
            run_episode(gpu, demo, seed, dir, Driver::Scripted(Box::new(op)))
        }
    }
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
            serde_json::json!({
                "task": p.meta.task,
                "network": p.meta.network,
                "steps": p.meta.steps,
                "validation_loss": p.meta.validation_loss,
            })
        }
        _ => serde_json::Value::Null,
    };
    let gpu = Gpu::new(&GpuConfig::default())
        .context("a GPU (or Mesa's lavapipe) for the head camera")?;
    let demo = DemoConfig {
        task: config.task,
        split: config.split,
        first_seed: config.first_seed,
        episodes: config.episodes,
        out: config.record.clone().unwrap_or_default(),
        jobs: 1,
        noise: config.noise,
        keep_failures: false,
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
    let seeds = shard_seeds(config.first_seed, config.episodes, config.shard);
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
            run_one(&gpu, config, trained.as_ref(), &demo, seed, work.as_deref())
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
        complete: results.len() as u64 == first.planned_episodes,
        results,
        summary,
        model_info: first.model_info.clone(),
        machine: crate::machine::Machine::detect(),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test
    use super::Shard;

    fn slurm(vars: &[(&str, &str)]) -> Result<Shard, String> {
        Shard::from_slurm(|name| {
            vars.iter()
                .find(|(k, _)| *k == name)
                .map(|(_, v)| (*v).to_owned())
        })
    }

    #[test]
    fn a_slurm_array_element_is_its_shard_and_a_bad_array_is_named() {
        let s = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ])
        .unwrap();
        assert_eq!((s.index, s.count), (2, 4));
        let s = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "5"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ])
        .unwrap();
        assert_eq!(
            (s.index, s.count),
            (2, 3),
            "an array from 5: task 7 is the third"
        );
        let e = slurm(&[]).unwrap_err();
        assert!(
            e.contains("SLURM_ARRAY_TASK_ID") && e.contains("sbatch --array"),
            "{e}"
        );
        let e = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "x"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ])
        .unwrap_err();
        assert!(e.contains("\"x\""), "{e}");
        let e = slurm(&[
            ("SLURM_ARRAY_TASK_ID", "9"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
        ])
        .unwrap_err();
        assert!(e.contains("contiguous"), "{e}");
        assert_eq!(
            "1/3".parse::<Shard>().unwrap(),
            Shard { index: 1, count: 3 }
        );
    }
}
