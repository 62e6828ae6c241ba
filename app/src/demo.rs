//! `vril demo`: the scripted operator demonstrates a task, the renderer draws what the
//! head camera sees (with the structured-light noise model on), and every episode is
//! written as an MCAP file into a dataset. Only successes are kept (failures are counted
//! and, with `keep_failures`, kept in `failures/`). Resumable: run the same command again
//! after a crash and it completes the dataset. `jobs` runs episodes in parallel and
//! gives the files `jobs = 1` gives, byte for byte.

use crate::rerun;
use std::path::{Path, PathBuf};

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};
use vril_learn::dataset::{Dataset, OpenReport};
use vril_learn::episode::EpisodeOutcome;
use vril_render::{Gpu, GpuConfig};
use vril_sim::operator::{DisturbanceScope, ScriptedOperator};
use vril_sim::tasks::{Split, TaskName};

use crate::episodes::{Driver, EpisodeSetup, Shard, in_parallel, run_episode};

/// What `vril demo` does.
#[derive(Clone, Serialize)]
pub struct DemoConfig {
    /// The task.
    pub task: TaskName,
    /// The split initial states come from.
    pub split: Split,
    /// The first seed tried.
    pub first_seed: u64,
    /// Successful demonstrations wanted in the dataset.
    pub episodes: u64,
    /// Dataset directory.
    pub out: PathBuf,
    /// Episodes run at once.
    pub jobs: usize,
    /// This run's share of the seeds (every N-th from the K-th): a shard records
    /// `ceil(episodes / N)` successes of its own seeds into a directory of its own, and
    /// [`merge`] assembles the dataset one run gives.
    pub shard: Shard,
    /// Depth through the structured-light noise model.
    pub noise: bool,
    /// Keep failed demonstrations in `failures/`.
    pub keep_failures: bool,
    /// Also record the Carmine's full 640x480 frames at 30 Hz (`/camera_hd/...`).
    pub hd_camera: bool,
    /// The scripted hand is disturbed off its path by this much (m, standard deviation
    /// per axis; 0: not at all), and each tick records the control it meant, which
    /// leads back ([`ScriptedOperator::disturbed`]).
    pub disturbance_m: f64,
    /// Which moves the disturbance acts on.
    pub disturbance_scope: DisturbanceScope,
    /// Stream every tick to Rerun while recording.
    #[serde(skip)]
    pub rerun: Option<rerun::RecordingStream>,
}

impl DemoConfig {
    /// What its episodes share.
    pub fn setup(&self) -> EpisodeSetup {
        EpisodeSetup {
            task: self.task,
            split: self.split,
            noise: self.noise,
            hd_camera: self.hd_camera,
            rerun: self.rerun.clone(),
        }
    }

    /// What a shard of it is asked for.
    fn plan(&self) -> ShardPlan {
        ShardPlan {
            task: self.task.as_str().to_owned(),
            split: self.split.as_str().to_owned(),
            first_seed: self.first_seed,
            episodes: self.episodes,
            noise: self.noise,
            hd_camera: self.hd_camera,
            disturbance_m: self.disturbance_m,
            disturbance_scope: self.disturbance_scope,
            shard: self.shard,
        }
    }
}

/// What `vril demo` did.
#[derive(Clone, Debug, Serialize)]
pub struct DemoSummary {
    /// The task.
    pub task: String,
    /// Episodes in the dataset now.
    pub episodes: usize,
    /// Episodes recorded by this run.
    pub recorded: u64,
    /// Failed demonstrations this run (not in the dataset).
    pub failures: u64,
    /// Total demonstration minutes in the dataset.
    pub total_minutes: f64,
    /// Mean episode length in the dataset (10 Hz ticks).
    pub mean_length_ticks: f64,
    /// Table I's mean length for the task.
    pub table_i_length: u32,
    /// What opening the dataset found.
    pub opened: OpenReport,
    /// The dataset directory.
    pub dir: String,
}

impl DemoSummary {
    /// A Table-I-style report.
    pub fn report(&self) -> String {
        let mut s = String::new();
        if !self.opened.is_clean() {
            let o = &self.opened;
            s += &format!(
                "dataset repaired on open: partial files moved to partial/: {:?}; finished files added: {:?}; missing entries dropped: {:?}; unfinished work discarded: {:?}; unreadable files ignored: {:?}\n",
                o.moved_partials, o.added, o.dropped, o.discarded, o.unreadable
            );
        }
        s += &format!(
            "{:<16} {:>8} {:>8} {:>12} {:>10}\n",
            "task", "demos", "minutes", "mean length", "Table I"
        );
        s += &format!(
            "{:<16} {:>8} {:>8.2} {:>9.1} tk {:>7} tk\n",
            self.task,
            self.episodes,
            self.total_minutes,
            self.mean_length_ticks,
            self.table_i_length
        );
        s += &format!(
            "this run: {} recorded, {} failed demonstrations not kept; dataset {}\n",
            self.recorded, self.failures, self.dir
        );
        s
    }
}

/// Records one scripted demonstration of `seed` into `dir/NAME.mcap`. Returns its path
/// and whether it succeeded.
pub fn record_one(
    gpu: &Gpu,
    config: &DemoConfig,
    seed: u64,
    dir: &Path,
) -> anyhow::Result<(PathBuf, EpisodeOutcome)> {
    let op = ScriptedOperator::disturbed(
        config.task,
        config.split,
        seed,
        config.disturbance_m,
        config.disturbance_scope,
    )?;
    let run = run_episode(
        gpu,
        &config.setup(),
        seed,
        Some(dir),
        Driver::Scripted(Box::new(op)),
    )?;
    let path = run.path.context("the episode was not written")?;
    Ok((path, run.outcome))
}

/// The file a shard's directory keeps its [`ShardPlan`] in.
pub const SHARD_FILE: &str = "shard.json";

/// What one shard of a sharded `vril demo` was asked for, kept in its directory
/// ([`SHARD_FILE`]) so that [`merge`] knows which seeds each shard tried.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShardPlan {
    /// The task.
    pub task: String,
    /// The split.
    pub split: String,
    /// The first seed of the whole run.
    pub first_seed: u64,
    /// Successful demonstrations the whole run wants.
    pub episodes: u64,
    /// Depth through the structured-light noise model.
    pub noise: bool,
    /// The full-resolution camera recorded too.
    pub hd_camera: bool,
    /// The scripted hand's disturbance (m; absent in plans written before it: none).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub disturbance_m: f64,
    /// Which moves it acts on (absent in plans written before it: every move).
    #[serde(default, skip_serializing_if = "is_everywhere")]
    pub disturbance_scope: DisturbanceScope,
    /// This shard.
    pub shard: Shard,
}

impl ShardPlan {
    /// The same run, whatever the shard.
    fn same_run(&self, other: &Self) -> bool {
        Self {
            shard: other.shard,
            ..self.clone()
        } == *other
    }

    /// Successes this shard records: an even share of the run's.
    pub fn wanted(&self) -> u64 {
        self.episodes.div_ceil(self.shard.count)
    }
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if takes a reference
fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if takes a reference
fn is_everywhere(s: &DisturbanceScope) -> bool {
    *s == DisturbanceScope::Everywhere
}

/// Records that `config.out` is `config`'s shard, or checks that it already is.
fn claim_shard_dir(config: &DemoConfig, dataset: &Dataset) -> anyhow::Result<()> {
    let path = config.out.join(SHARD_FILE);
    let plan = config.plan();
    match std::fs::read_to_string(&path) {
        Ok(text) => {
            let found: ShardPlan = serde_json::from_str(&text)
                .with_context(|| format!("{} is not a shard plan of vril demo", path.display()))?;
            if found != plan {
                anyhow::bail!(
                    "{} holds shard {} of a run of {} {} demonstrations of {} from seed {}, \
                     not shard {} of this one: give each shard a directory of its own",
                    config.out.display(),
                    found.shard,
                    found.episodes,
                    found.split,
                    found.task,
                    found.first_seed,
                    plan.shard
                );
            }
            Ok(())
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            if !dataset.manifest().episodes.is_empty() {
                anyhow::bail!(
                    "{} holds demonstrations of an unsharded run: give shard {} a directory \
                     of its own",
                    config.out.display(),
                    plan.shard
                );
            }
            let text = serde_json::to_string_pretty(&plan)?;
            let tmp = config.out.join(format!("{SHARD_FILE}.tmp"));
            std::fs::write(&tmp, text).with_context(|| format!("writing {}", tmp.display()))?;
            std::fs::rename(&tmp, &path).with_context(|| format!("writing {}", path.display()))
        }
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

/// Runs `vril demo`: the successful demonstrations of the first seeds (from
/// `first_seed`, in order) until the dataset has `episodes` of them; a shard K/N the
/// first `ceil(episodes / N)` of its own seeds (every N-th from the K-th), in a
/// directory of its own.
pub fn demo(config: &DemoConfig, progress: bool) -> anyhow::Result<DemoSummary> {
    let task = config.task.as_str();
    let (mut dataset, opened) = Dataset::open(&config.out, task)
        .with_context(|| format!("opening the dataset {}", config.out.display()))?;
    let sharded = config.shard != Shard::ALL;
    if sharded {
        claim_shard_dir(config, &dataset)?;
    }
    let wanted = config.plan().wanted();
    let gpu = Gpu::new(&GpuConfig::default())
        .context("a GPU (or Mesa's lavapipe) for the head camera")?;
    let failures_dir = config.out.join("failures");
    let work_dir = dataset.work_dir();
    let have = |d: &Dataset| d.manifest().episodes.iter().filter(|e| e.success).count() as u64;
    let bar = if progress {
        ProgressBar::new(wanted)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template("{msg:>16} [{bar:30}] {pos}/{len} demonstrations ({eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    bar.set_message(if sharded {
        format!("{task} {}", config.shard)
    } else {
        task.to_owned()
    });
    bar.set_position(have(&dataset).min(wanted));
    let (mut recorded, mut failures) = (0u64, 0u64);
    // The i-th seed of the run is first_seed + i; this shard's are every count-th.
    let mut i = config.shard.index;
    let jobs = config.jobs.max(1);
    while have(&dataset) < wanted {
        // The next `jobs` seeds of this shard not yet in the dataset, run at once,
        // committed in order.
        let mut batch = Vec::new();
        while batch.len() < jobs {
            let seed = config.first_seed + i;
            if !dataset.contains(config.split.as_str(), seed) {
                batch.push(seed);
            }
            i += config.shard.count;
            if i > 100 * config.episodes.max(1) + 1000 {
                anyhow::bail!(
                    "{task}: the seeds from {} to {seed} tried without {wanted} successful \
                     demonstrations",
                    config.first_seed
                );
            }
        }
        let results = in_parallel(&batch, "demo", |&sd| {
            record_one(&gpu, config, sd, &work_dir)
        });
        for (sd, result) in batch.iter().zip(results) {
            let (path, outcome) = result.with_context(|| format!("{task} seed {sd}"))?;
            let name = path
                .file_name()
                .map(|n| n.to_owned())
                .context("an episode file without a name")?;
            if outcome.success && have(&dataset) < wanted {
                dataset.add(&path)?;
                recorded += 1;
                bar.inc(1);
            } else if !outcome.success && config.keep_failures {
                std::fs::create_dir_all(&failures_dir)?;
                std::fs::rename(&path, failures_dir.join(&name))?;
                failures += 1;
            } else {
                failures += u64::from(!outcome.success);
                std::fs::remove_file(&path)
                    .with_context(|| format!("removing {}", path.display()))?;
            }
        }
    }
    bar.finish_and_clear();
    let _ = std::fs::remove_dir(&work_dir);
    let m = dataset.manifest();
    Ok(DemoSummary {
        task: task.to_owned(),
        episodes: m.episodes.len(),
        recorded,
        failures,
        total_minutes: m.total_minutes,
        mean_length_ticks: m.mean_length_ticks,
        table_i_length: config.task.info().table_i_length,
        opened,
        dir: config.out.display().to_string(),
    })
}

/// Which of the shards' successful seeds one run would have kept, and the seeds every
/// shard tried: a shard tries its seeds in order and stops on its last success, so it
/// has tried every seed of its own up to its last success, and none after. `shards`
/// gives each shard's successful seeds (any order; a shard not given tried none).
/// Returns the first `episodes` successes among the seeds before the first one some
/// shard has not tried (in seed order, as one run records them), and that seed.
pub fn chosen_seeds(
    first_seed: u64,
    episodes: u64,
    count: u64,
    shards: &[(Shard, Vec<u64>)],
) -> (Vec<u64>, u64) {
    // For each shard, the run index of its last success.
    let mut reach: Vec<Option<u64>> = vec![None; count as usize];
    for (shard, seeds) in shards {
        if let Some(r) = reach.get_mut(shard.index as usize) {
            for &s in seeds {
                let i = s.saturating_sub(first_seed);
                *r = Some(r.map_or(i, |x| x.max(i)));
            }
        }
    }
    let tried = |i: u64| reach[(i % count) as usize].is_some_and(|r| i <= r);
    let mut covered = 0u64;
    while tried(covered) {
        covered += 1;
    }
    let mut kept: Vec<u64> = shards
        .iter()
        .flat_map(|(_, seeds)| seeds.iter().copied())
        .filter(|&s| s >= first_seed && s - first_seed < covered)
        .collect();
    kept.sort_unstable();
    kept.dedup();
    kept.truncate(episodes as usize);
    (kept, first_seed + covered)
}

/// What `vril dataset merge` did.
#[derive(Clone, Debug, Serialize)]
pub struct MergeSummary {
    /// The task.
    pub task: String,
    /// Successful demonstrations the run wants.
    pub wanted: u64,
    /// Episodes in the merged dataset now.
    pub episodes: usize,
    /// Episodes this merge copied in.
    pub copied: usize,
    /// Every shard tried every seed before this one.
    pub tried_before_seed: u64,
    /// The command that records what the shards did not (`None`: complete).
    pub complete_with: Option<String>,
    /// The merged dataset.
    pub dir: String,
}

impl MergeSummary {
    /// A readable account.
    pub fn report(&self) -> String {
        let mut s = format!(
            "{}: {} of {} demonstrations in {} ({} copied from the shards; every shard tried \
             every seed before {})\n",
            self.task, self.episodes, self.wanted, self.dir, self.copied, self.tried_before_seed
        );
        if let Some(cmd) = &self.complete_with {
            s += &format!(
                "the shards stopped short of the run's seeds: `{cmd}` records the rest in seed \
                 order, as one run would\n"
            );
        }
        s
    }
}

/// Assembles the dataset one `vril demo` run gives from the directories of its shards
/// (`vril demo --shard K/N`): every shard's plan must be of one run and every shard
/// there; the files are copied (the shards are left as they are) into `out`, one at a
/// time through its work directory, so a merge killed half-way is completed by running
/// it again. When the shards' seeds leave the run's last demonstrations untried, the
/// summary names the `vril demo` command that records them.
pub fn merge(out: &Path, shard_dirs: &[PathBuf]) -> anyhow::Result<MergeSummary> {
    let mut plans: Vec<(ShardPlan, Dataset)> = Vec::new();
    for dir in shard_dirs {
        let path = dir.join(SHARD_FILE);
        let text = std::fs::read_to_string(&path).with_context(|| {
            format!(
                "{} is not a shard of vril demo --shard (no readable {SHARD_FILE})",
                dir.display()
            )
        })?;
        let plan: ShardPlan = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a shard plan of vril demo", path.display()))?;
        let (dataset, _) = Dataset::open(dir, &plan.task)
            .with_context(|| format!("opening the shard {}", dir.display()))?;
        plans.push((plan, dataset));
    }
    let first = plans
        .first()
        .map(|(p, _)| p.clone())
        .context("no shard to merge")?;
    for ((plan, _), dir) in plans.iter().zip(shard_dirs) {
        if !first.same_run(plan) {
            anyhow::bail!(
                "{} is shard {} of another run ({} {} of {} from seed {}, noise {}, hd camera \
                 {}) than {} ({} {} of {} from seed {}, noise {}, hd camera {})",
                dir.display(),
                plan.shard,
                plan.episodes,
                plan.split,
                plan.task,
                plan.first_seed,
                plan.noise,
                plan.hd_camera,
                shard_dirs[0].display(),
                first.episodes,
                first.split,
                first.task,
                first.first_seed,
                first.noise,
                first.hd_camera
            );
        }
    }
    let count = first.shard.count;
    let mut missing = Vec::new();
    for k in 0..count {
        match plans.iter().filter(|(p, _)| p.shard.index == k).count() {
            0 => missing.push(format!("{k}/{count}")),
            1 => {}
            _ => anyhow::bail!("shard {k}/{count} is given twice"),
        }
    }
    if !missing.is_empty() {
        anyhow::bail!(
            "shards {} of the run are not given (each shard's directory is needed)",
            missing.join(", ")
        );
    }
    let successes = |d: &Dataset| -> Vec<u64> {
        d.manifest()
            .episodes
            .iter()
            .filter(|e| e.success && e.split == first.split)
            .map(|e| e.seed)
            .collect()
    };
    let shards: Vec<(Shard, Vec<u64>)> =
        plans.iter().map(|(p, d)| (p.shard, successes(d))).collect();
    let (seeds, tried_before) = chosen_seeds(first.first_seed, first.episodes, count, &shards);
    let (mut merged, _) = Dataset::open(out, &first.task)
        .with_context(|| format!("opening the dataset {}", out.display()))?;
    let work = merged.work_dir();
    let mut copied = 0;
    for seed in seeds {
        if merged.contains(&first.split, seed) {
            continue;
        }
        let (file, from) = plans
            .iter()
            .find_map(|(_, d)| {
                d.manifest()
                    .episodes
                    .iter()
                    .find(|e| e.seed == seed && e.split == first.split)
                    .map(|e| (e.file.clone(), d.dir().join(&e.file)))
            })
            .context("a chosen seed without its shard's file")?;
        std::fs::create_dir_all(&work).with_context(|| format!("creating {}", work.display()))?;
        let staged = work.join(&file);
        std::fs::copy(&from, &staged)
            .with_context(|| format!("copying {} to {}", from.display(), staged.display()))?;
        merged.add(&staged)?;
        copied += 1;
    }
    let _ = std::fs::remove_dir(&work);
    let have = merged.manifest().episodes.len();
    let complete_with = (have < first.episodes as usize).then(|| {
        format!(
            "vril demo --task {} --split {} --seed {} --episodes {} --out {}{}{}",
            first.task,
            first.split,
            first.first_seed,
            first.episodes,
            out.display(),
            if first.noise { "" } else { " --no-noise" },
            if first.hd_camera { " --hd-camera" } else { "" }
        )
    });
    Ok(MergeSummary {
        task: first.task.clone(),
        wanted: first.episodes,
        episodes: have,
        copied,
        tried_before_seed: tried_before,
        complete_with,
        dir: out.display().to_string(),
    })
}

/// Record scripted demonstrations into a dataset (MCAP episodes + dataset.json); run
/// it again after a crash to complete the dataset.
#[derive(clap::Args)]
pub struct DemoCli {
    /// The task (kebab-case name, see `vril tasks`).
    #[arg(long)]
    pub task: String,
    /// Successful demonstrations wanted in the dataset.
    #[arg(long)]
    pub episodes: u64,
    /// Dataset directory.
    #[arg(long)]
    pub out: std::path::PathBuf,
    /// `train` or `test`.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// The first initial-state seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Episodes run at once (default: the number of cores); the files are the same.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Record every N-th seed starting at the K-th (K/N) into a directory of its own,
    /// for batch schedulers: each shard records ceil(EPISODES / N) successes, and
    /// `vril dataset merge` assembles the dataset one run gives. `slurm`: this
    /// job-array element's shard (SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT).
    #[arg(long, default_value = "0/1")]
    pub shard: crate::episodes::Shard,
    /// Record noise-free depth (the structured-light model is on by default).
    #[arg(long)]
    pub no_noise: bool,
    /// Keep failed demonstrations in OUT/failures/.
    #[arg(long)]
    pub keep_failures: bool,
    /// Also record the full 640x480 head camera at 30 Hz (the paper's Carmine rate).
    #[arg(long)]
    pub hd_camera: bool,
    /// Disturb the scripted hand off its path by this much (m, standard deviation per
    /// axis, drifting over about 0.5 s) and record the control it meant, which leads
    /// back: demonstrations of recovering from a policy's kind of error (DART).
    #[arg(long, default_value_t = 0.0)]
    pub disturbance: f64,
    /// Which moves the disturbance acts on: everywhere, or free-space (not on a grasp's
    /// last centimetres, a slide or an insertion, where it dies out).
    #[arg(long, default_value = "everywhere")]
    pub disturbance_scope: String,
    /// Stream to Rerun while recording: spawn, save:OUT.rrd, connect:HOST:PORT or web (serves
    /// the web viewer on loopback and prints its URL).
    #[arg(long)]
    pub rerun: Option<crate::rerun_sink::RerunTarget>,
    /// Print JSON instead of the readable summary.
    #[arg(long)]
    pub json: bool,
}

impl DemoCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        let Self {
            task,
            episodes,
            out,
            split,
            seed,
            jobs,
            shard,
            no_noise,
            keep_failures,
            hd_camera,
            disturbance,
            disturbance_scope,
            rerun,
            json,
        } = self;
        if !(1..=100_000).contains(&episodes) {
            anyhow::bail!("--episodes must be between 1 and 100000, got {episodes}");
        }
        let jobs = crate::cli::default_jobs(jobs)?;
        let config = DemoConfig {
            task: task.parse()?,
            split: crate::cli::parse_split(&split)?,
            first_seed: seed,
            episodes,
            out,
            jobs,
            shard,
            noise: !no_noise,
            keep_failures,
            hd_camera,
            disturbance_m: disturbance,
            disturbance_scope: DisturbanceScope::parse(&disturbance_scope)?,
            rerun: rerun
                .as_ref()
                .map(|r| crate::rerun_sink::open(r, "vril demo"))
                .transpose()?,
        };
        let summary = demo(&config, !json)?;
        if let Some(rec) = &config.rerun {
            rec.flush_blocking()?;
        }
        crate::cli::print_result(json, &summary.report(), &summary)?;
        crate::rerun_sink::linger(rerun.as_ref());
        Ok(())
    }
}

/// What is done to datasets.
#[derive(clap::Subcommand)]
pub enum DatasetCommand {
    /// Assemble the dataset one `vril demo` run gives from the directories its shards
    /// (`vril demo --shard K/N`) recorded into; the shards are left as they are.
    Merge {
        /// The merged dataset's directory.
        #[arg(long)]
        out: std::path::PathBuf,
        /// The shards' directories, every shard of the run.
        #[arg(required = true)]
        shards: Vec<std::path::PathBuf>,
        /// Print JSON instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
}

/// Work on datasets.
#[derive(clap::Args)]
pub struct DatasetCli {
    /// What is done.
    #[command(subcommand)]
    pub what: DatasetCommand,
}

impl DatasetCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            Self {
                what: DatasetCommand::Merge { out, shards, json },
            } => {
                let summary = merge(&out, &shards)?;
                crate::cli::print_result(json, &summary.report(), &summary)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shard(index: u64, count: u64) -> Shard {
        Shard { index, count }
    }

    #[test]
    fn merged_shards_keep_the_first_successes_in_seed_order_as_one_run() {
        // Seeds from 10, 5 wanted, 2 shards of 3 each; seed 11 failed (shard 1 went on to
        // 15), seed 14 was never needed by shard 0 (it stopped at 14: 10, 12, 14).
        let shards = [(shard(0, 2), vec![10, 12, 14]), (shard(1, 2), vec![13, 15])];
        // Shard 1 tried 11, 13, 15; shard 0 10, 12, 14: 10..=15 tried, 16 not.
        let (kept, before) = chosen_seeds(10, 5, 2, &shards);
        assert_eq!(kept, vec![10, 12, 13, 14, 15]);
        assert_eq!(before, 16);
    }

    #[test]
    fn a_shard_that_stopped_early_leaves_the_rest_to_one_run() {
        // Shard 0 succeeded on 0 and 2 and stopped; shard 1 failed 1 and took 3 and 5.
        // Seed 4 (shard 0's) was never tried, so only 0, 2 and 3 are certainly one run's
        // first four: the run itself goes on from 4 (and 5 is not taken).
        let shards = [(shard(0, 2), vec![0, 2]), (shard(1, 2), vec![3, 5])];
        let (kept, before) = chosen_seeds(0, 4, 2, &shards);
        assert_eq!(kept, vec![0, 2, 3]);
        assert_eq!(before, 4);
    }

    #[test]
    fn a_shard_with_no_success_yet_covers_nothing() {
        let shards = [(shard(0, 3), vec![0, 3]), (shard(1, 3), vec![1, 4])];
        let (kept, before) = chosen_seeds(0, 4, 3, &shards);
        assert_eq!(kept, vec![0, 1]);
        assert_eq!(before, 2);
    }
}
