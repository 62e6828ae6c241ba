//! `vril`: the command line.

use std::io::Write;

use anyhow::Context;
use clap::{Parser, Subcommand};

/// vril: teach a simulated PR2-like robot manipulation skills from teleoperated
/// demonstrations.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Benchmarks; each prints a readable report, or JSON with --json.
    Bench {
        #[command(subcommand)]
        area: BenchArea,
    },
    /// Record scripted demonstrations into a dataset (MCAP episodes + dataset.json); run
    /// it again after a crash to complete the dataset.
    Demo {
        /// The task (kebab-case name, see `vril tasks`).
        #[arg(long)]
        task: String,
        /// Successful demonstrations wanted in the dataset.
        #[arg(long)]
        episodes: u64,
        /// Dataset directory.
        #[arg(long)]
        out: std::path::PathBuf,
        /// `train` or `test`.
        #[arg(long, default_value = "train")]
        split: String,
        /// The first initial-state seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Episodes run at once (default: the number of cores); the files are the same.
        #[arg(long)]
        jobs: Option<usize>,
        /// Record noise-free depth (the structured-light model is on by default).
        #[arg(long)]
        no_noise: bool,
        /// Keep failed demonstrations in OUT/failures/.
        #[arg(long)]
        keep_failures: bool,
        /// Also record the full 640x480 head camera at 30 Hz (the paper's Carmine rate).
        #[arg(long)]
        hd_camera: bool,
        /// Stream to Rerun while recording: spawn, save:OUT.rrd or connect:HOST:PORT.
        #[arg(long)]
        rerun: Option<vril::rerun_sink::RerunTarget>,
        /// Print JSON instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
    /// Show episodes (a file, or every episode of a dataset directory) in Rerun.
    View {
        /// An episode file or a dataset directory.
        path: std::path::PathBuf,
        /// spawn (a native viewer), save:OUT.rrd or connect:HOST:PORT.
        #[arg(long, default_value = "spawn")]
        rerun: vril::rerun_sink::RerunTarget,
    },
    /// One scripted demonstration: its verdict and a hash of the whole final state
    /// (run it twice, or on two machines, to check determinism).
    Scripted {
        /// The task (kebab-case name, see `vril tasks`).
        #[arg(long)]
        task: String,
        /// `train` or `test`.
        #[arg(long, default_value = "train")]
        split: String,
        /// The initial state's seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Print JSON instead of the readable line.
        #[arg(long)]
        json: bool,
    },
    /// The ten tasks: description, splits, success rule, typical failures.
    Tasks {
        /// Print JSON instead of the readable listing.
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum BenchArea {
    /// Real-time factor of physics + controller at 1 kHz, tracking error and contacts
    /// per scene, with the threads measured.
    Sim {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Simulated seconds per scene.
        #[arg(long, default_value_t = 5.0)]
        seconds: f64,
    },
    /// Scripted episodes per second per task (physics only), with train and test
    /// success (the same number of seeds of each split) and length.
    Tasks {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Episodes per task.
        #[arg(long, default_value_t = 5)]
        episodes: u64,
        /// Only this task (kebab-case name, see `vril tasks`).
        #[arg(long)]
        task: Option<String>,
    },
    /// Episode files: samples written and read per second, bytes per demonstration minute.
    Record {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Episodes recorded.
        #[arg(long, default_value_t = 5)]
        episodes: u64,
        /// The task recorded.
        #[arg(long, default_value = "reaching")]
        task: String,
    },
    /// Head camera, operator view and stereo pair timings, and the surface's hole fraction.
    Render {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Timed frames per figure (median reported).
        #[arg(long, default_value_t = 10)]
        frames: usize,
    },
}

/// Prints a benchmark's result: pretty JSON with `--json`, else the readable report
/// followed by one line of JSON. Written with error handling: a closed pipe is an
/// error, not a panic.
fn print_result(json: bool, report: &str, result: &impl serde::Serialize) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    if json {
        writeln!(out, "{}", serde_json::to_string_pretty(result)?)?;
    } else {
        write!(out, "{report}")?;
        writeln!(out, "{}", serde_json::to_string(result)?)?;
    }
    Ok(())
}

fn parse_split(split: &str) -> anyhow::Result<vril_sim::tasks::Split> {
    match split {
        "train" => Ok(vril_sim::tasks::Split::Train),
        "test" => Ok(vril_sim::tasks::Split::Test),
        other => anyhow::bail!("--split must be train or test, got {other:?}"),
    }
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Tasks { json } => {
            let mut out = std::io::stdout().lock();
            if json {
                writeln!(
                    out,
                    "{}",
                    serde_json::to_string_pretty(&vril::tasks_cli::json())?
                )?;
            } else {
                write!(out, "{}", vril::tasks_cli::listing())?;
            }
        }
        Command::Demo {
            task,
            episodes,
            out,
            split,
            seed,
            jobs,
            no_noise,
            keep_failures,
            hd_camera,
            rerun,
            json,
        } => {
            if !(1..=100_000).contains(&episodes) {
                anyhow::bail!("--episodes must be between 1 and 100000, got {episodes}");
            }
            let jobs = jobs.unwrap_or_else(|| {
                std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
            });
            if !(1..=256).contains(&jobs) {
                anyhow::bail!("--jobs must be between 1 and 256, got {jobs}");
            }
            let config = vril::demo::DemoConfig {
                task: task.parse()?,
                split: parse_split(&split)?,
                first_seed: seed,
                episodes,
                out,
                jobs,
                noise: !no_noise,
                keep_failures,
                hd_camera,
                rerun: rerun
                    .as_ref()
                    .map(|r| vril::rerun_sink::open(r, "vril demo"))
                    .transpose()?,
            };
            let summary = vril::demo::demo(&config, !json)?;
            if let Some(rec) = &config.rerun {
                rec.flush_blocking()?;
            }
            print_result(json, &summary.report(), &summary)?;
        }
        Command::View { path, rerun } => {
            let files = if path.is_dir() {
                let mut v: Vec<_> = std::fs::read_dir(&path)
                    .with_context(|| format!("reading {}", path.display()))?
                    .filter_map(Result::ok)
                    .map(|e| e.path())
                    .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
                    .collect();
                v.sort();
                v
            } else {
                vec![path.clone()]
            };
            if files.is_empty() {
                anyhow::bail!("{} holds no episode files (*.mcap)", path.display());
            }
            let rec = vril::rerun_sink::open(&rerun, "vril")?;
            for f in &files {
                let episode = vril_learn::episode::read_episode(f)?;
                vril::rerun_sink::log_episode(&rec, &episode)?;
            }
            rec.flush_blocking()?;
            println!("{} episode(s) sent to Rerun ({rerun:?})", files.len());
        }
        Command::Scripted {
            task,
            split,
            seed,
            json,
        } => {
            let task = task.parse::<vril_sim::tasks::TaskName>()?;
            let split = parse_split(&split)?;
            let run = vril::tasks_cli::scripted(task, split, seed)
                .with_context(|| format!("running the scripted {task} demonstration"))?;
            print_result(json, &run.report(), &run)?;
        }
        Command::Bench {
            area:
                BenchArea::Tasks {
                    json,
                    episodes,
                    task,
                },
        } => {
            if !(1..=10_000).contains(&episodes) {
                anyhow::bail!("--episodes must be between 1 and 10000, got {episodes}");
            }
            let only = task
                .map(|t| t.parse::<vril_sim::tasks::TaskName>())
                .transpose()?;
            let result =
                vril::bench::tasks(episodes, only, !json).context("running the tasks benchmark")?;
            print_result(json, &result.report(), &result)?;
        }
        Command::Bench {
            area: BenchArea::Sim { json, seconds },
        } => {
            if !(seconds.is_finite() && seconds > 0.0 && seconds <= 3600.0) {
                anyhow::bail!("--seconds must be between 0 and 3600, got {seconds}");
            }
            let result = vril::bench::sim(seconds, !json).context("running the sim benchmark")?;
            print_result(json, &result.report(), &result)?;
        }
        Command::Bench {
            area:
                BenchArea::Record {
                    json,
                    episodes,
                    task,
                },
        } => {
            if !(1..=1000).contains(&episodes) {
                anyhow::bail!("--episodes must be between 1 and 1000, got {episodes}");
            }
            let result = vril::bench_record::record(task.parse()?, episodes)
                .context("running the record benchmark")?;
            print_result(json, &result.report(), &result)?;
        }
        Command::Bench {
            area: BenchArea::Render { json, frames },
        } => {
            if !(1..=10_000).contains(&frames) {
                anyhow::bail!("--frames must be between 1 and 10000, got {frames}");
            }
            let result =
                vril::bench_render::render(frames).context("running the render benchmark")?;
            print_result(json, &result.report(), &result)?;
        }
    }
    Ok(())
}
