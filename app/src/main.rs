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
        /// Stream to Rerun while recording: spawn, save:OUT.rrd, connect:HOST:PORT or web (serves
        /// the web viewer on loopback and prints its URL).
        #[arg(long)]
        rerun: Option<vril::rerun_sink::RerunTarget>,
        /// Print JSON instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
    /// Demonstrate a task yourself: a window (or a headset with --xr) shows the head
    /// camera's cloud from a free camera; the mouse drives the right gripper; Enter
    /// records an episode into the dataset, Enter again stops and judges it.
    Teleop {
        /// The task (kebab-case name, see `vril tasks`).
        #[arg(long)]
        task: String,
        /// Dataset directory episodes are recorded into (none: practice only).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// The first initial-state seed of the train split.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Record noise-free depth (the structured-light model is on by default).
        #[arg(long)]
        no_noise: bool,
        /// Use an OpenXR headset (without one: says what is missing, opens the window).
        /// The right controller's grip moves the gripper target, its trigger closes the
        /// gripper, squeeze is the clutch (the target holds while the hand moves), the
        /// menu (Touch and Index: A) records and stops, the left menu (Index: B) resets.
        /// On a simple controller (select and menu only): right select closes the
        /// gripper, left select is the clutch, right menu records, left menu resets.
        #[arg(long)]
        xr: bool,
        /// With --xr: write both eyes' last images as xr-left.png and xr-right.png here.
        #[arg(long)]
        capture: Option<std::path::PathBuf>,
        /// With --xr: run under the Vulkan validation layer and count its errors.
        #[arg(long)]
        validation: bool,
        /// Draw this many frames, then stop (a recording in progress is kept).
        #[arg(long)]
        frames: Option<u64>,
        /// Draw the cloud from every N-th camera pixel (1 to 4; default: chosen from
        /// the frame rate, 1 on a GPU).
        #[arg(long)]
        stride: Option<u32>,
        /// Stream recorded ticks to Rerun: spawn, save:OUT.rrd, connect:HOST:PORT or web (serves
        /// the web viewer on loopback and prints its URL).
        #[arg(long)]
        rerun: Option<vril::rerun_sink::RerunTarget>,
        /// A trained model to replay (P in the window) and take over from (T or any drag).
        #[arg(long)]
        policy: Option<std::path::PathBuf>,
        /// Write the run's report to this file five times a second (for programs that
        /// watch the session).
        #[arg(long)]
        status_file: Option<std::path::PathBuf>,
        /// The learner's training steps (L or the panel's button trains the small
        /// network on the `--out` dataset; the panel can change them).
        #[arg(long, default_value_t = 400)]
        train_steps: u64,
        /// Test states the panel's evaluation (V) runs the model on.
        #[arg(long, default_value_t = 20)]
        eval_episodes: u64,
        /// Print the run's report as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Show episodes (a file, or every episode of a dataset directory) in Rerun.
    View {
        /// An episode file or a dataset directory.
        path: std::path::PathBuf,
        /// spawn (a native viewer), save:OUT.rrd, connect:HOST:PORT or web (the web viewer,
        /// served on loopback).
        #[arg(long, default_value = "spawn")]
        rerun: vril::rerun_sink::RerunTarget,
    },
    /// Train a visuomotor policy on datasets of one task (behavioural cloning); run it
    /// again with the same arguments after a kill and it resumes from its checkpoint.
    Train {
        /// Dataset directories.
        #[arg(long, num_args = 1.., required = true)]
        data: Vec<std::path::PathBuf>,
        /// The model directory written.
        #[arg(long)]
        out: std::path::PathBuf,
        /// The network: paper or small.
        #[arg(long, default_value = "small")]
        config: String,
        /// Optimiser steps in all.
        #[arg(long, default_value_t = 2000)]
        steps: u64,
        /// Samples per batch.
        #[arg(long, default_value_t = 64)]
        batch: usize,
        /// L2 weight decay (the paper: 0 or 0.0001).
        #[arg(long, default_value_t = 0.0)]
        weight_decay: f32,
        /// Seeds the weights, the validation split and the batches.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The policy is an exponential moving average of the trained weights with this
        /// decay per step (0: the trained weights themselves).
        #[arg(long, default_value_t = 0.0)]
        ema_decay: f64,
        /// Standard deviation (m) of noise on the training batches' gripper-point
        /// history (0: none).
        #[arg(long, default_value_t = 0.0)]
        history_noise: f64,
        /// The history noise spares the current points `p_t` (only `p_{t-4:t-1}`).
        #[arg(long)]
        history_noise_past_only: bool,
        /// How the learning rate changes over the run: constant (the paper's) or cosine
        /// (half a cosine down to zero at the last step).
        #[arg(long, default_value = "constant")]
        lr_schedule: String,
        /// The first RGB layer's start: gabor (the default, a stand-in for ImageNet
        /// filters) or uniform.
        #[arg(long)]
        first_layer: Option<String>,
        /// The convolutions' starting scale: he (the depth and 5x5 layers in He's range,
        /// the Gabor filters at He's norm) or uniform (the paper's [-0.01, 0.01], the
        /// Gabor filters at norm 0.1). Default: the config's (small: he, paper: uniform).
        #[arg(long)]
        conv_init: Option<String>,
        /// Validate and checkpoint every this many steps.
        #[arg(long, default_value_t = 250)]
        every: u64,
        /// Compute device: flex (CPU), or wgpu in a build with `--features wgpu`.
        #[arg(long, default_value = "flex")]
        device: String,
        /// Stream every loss term to Rerun: spawn, save:OUT.rrd, connect:HOST:PORT or web (serves
        /// the web viewer on loopback and prints its URL).
        #[arg(long)]
        rerun: Option<vril::rerun_sink::RerunTarget>,
        /// Print JSON instead of the readable summary.
        #[arg(long)]
        json: bool,
    },
    /// Closed-loop evaluation of a model (or the scripted operator) on seeded initial
    /// states: success with a 95% Wilson interval, failure modes, mean length.
    #[command(args_conflicts_with_subcommands = true)]
    Eval {
        #[command(subcommand)]
        merge: Option<EvalCommand>,
        /// A model directory, or `scripted` for the ceiling row.
        #[arg(long)]
        model: Option<String>,
        /// The task (kebab-case name, see `vril tasks`).
        #[arg(long)]
        task: Option<String>,
        /// Episodes of the whole evaluation.
        #[arg(long, default_value_t = 50)]
        episodes: u64,
        /// `test` or `train`.
        #[arg(long, default_value = "test")]
        split: String,
        /// The first initial-state seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Run every N-th episode starting at K (K/N), for batch schedulers; join the
        /// reports with `vril eval merge`. `slurm`: this job-array element's shard
        /// (SLURM_ARRAY_TASK_ID of SLURM_ARRAY_TASK_COUNT), so one `sbatch --array=0-N` line
        /// runs it.
        #[arg(long, default_value = "0/1")]
        shard: vril::eval::Shard,
        /// Write the JSON report here.
        #[arg(long)]
        report: Option<std::path::PathBuf>,
        /// Record each rollout as an episode (operator kind `policy`) into this dataset.
        #[arg(long)]
        record: Option<std::path::PathBuf>,
        /// Stream the rollouts to Rerun: spawn, save:OUT.rrd, connect:HOST:PORT or web (serves
        /// the web viewer on loopback and prints its URL).
        #[arg(long)]
        rerun: Option<vril::rerun_sink::RerunTarget>,
        /// Render noise-free depth (the structured-light model is on by default).
        #[arg(long)]
        no_noise: bool,
        /// Episodes run at once (default: the number of cores); the verdicts are the same.
        #[arg(long)]
        jobs: Option<usize>,
        /// Compute device: flex (CPU), or wgpu in a build with `--features wgpu`.
        #[arg(long, default_value = "flex")]
        device: String,
        /// Print JSON instead of the readable table.
        #[arg(long)]
        json: bool,
    },
    /// The whole loop on an embedded default: scripted reaching demonstrations, the
    /// small network trained on them, 50 test episodes, the Table I row. Resumes.
    Quickstart {
        /// Everything is written under this directory.
        #[arg(long, default_value = "vril-quickstart")]
        out: std::path::PathBuf,
        /// Scripted demonstrations.
        #[arg(long, default_value_t = 200)]
        demos: u64,
        /// Training steps.
        #[arg(long, default_value_t = vril::quickstart::DEFAULT_STEPS)]
        steps: u64,
        /// A snapshot of the policy every this many steps (and at the end) is a
        /// candidate; the one that does best on held-out train-split states is kept.
        #[arg(long, default_value_t = 200)]
        select_every: u64,
        /// Only the snapshots from this step on are candidates (and the last step's
        /// always). Default: half of --steps.
        #[arg(long)]
        select_from: Option<u64>,
        /// Closed-loop episodes per candidate (train-split states no demonstration
        /// started from).
        #[arg(long, default_value_t = 20)]
        select_episodes: u64,
        /// Test episodes.
        #[arg(long, default_value_t = 50)]
        episodes: u64,
        /// The policy is an exponential moving average of the trained weights with this
        /// decay per step (0: the trained weights themselves).
        #[arg(long, default_value_t = vril::quickstart::DEFAULT_EMA_DECAY)]
        ema_decay: f64,
        /// Standard deviation (m) of noise on the training batches' gripper-point
        /// history (0: none).
        #[arg(long, default_value_t = vril::quickstart::DEFAULT_HISTORY_NOISE_M)]
        history_noise: f64,
        /// The history noise spares the current points `p_t` (only `p_{t-4:t-1}`).
        #[arg(long)]
        history_noise_past_only: bool,
        /// How the learning rate changes over the run: constant (the paper's) or cosine
        /// (half a cosine down to zero at the last step).
        #[arg(long, default_value = "constant")]
        lr_schedule: String,
        /// The convolutions' starting scale: he (the default: the depth and 5x5 layers
        /// in He's range, the Gabor filters at He's norm) or uniform (the paper's
        /// [-0.01, 0.01], the Gabor filters at norm 0.1).
        #[arg(long)]
        conv_init: Option<String>,
        /// Seeds the network's initial weights, its batches, the history noise and the
        /// validation split (the demonstrations are always seeds 0 on).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Episodes run at once (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
        /// Print JSON instead of the readable summary.
        #[arg(long)]
        json: bool,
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
    /// The paper's result tables in simulation, one recipe for every task: each row is
    /// the quickstart's pipeline (scripted demonstrations, training, snapshot choice,
    /// test evaluation). Every stage resumes; finished rows are not run again.
    Reproduce {
        #[command(subcommand)]
        what: ReproduceCommand,
    },
    /// A dataset in another ecosystem's format.
    Export {
        #[command(subcommand)]
        what: ExportCommand,
    },
}

#[derive(Subcommand)]
enum ExportCommand {
    /// As a LeRobot dataset (LeRobotDataset v3.0, written by LeRobot's own writer through
    /// the `vril` Python package): the head camera's RGB and depth, the gripper-point
    /// history and gripper state as `observation.state`, the control as `action`, 10 Hz.
    /// Needs a Python with `lerobot` (0.4.4) and `vril` (`pip install ./python`)
    Lerobot {
        /// The vril dataset directory.
        dataset: std::path::PathBuf,
        /// The LeRobot dataset's root (a new directory).
        out: std::path::PathBuf,
        /// Its repo id (default: vril/TASK).
        #[arg(long)]
        repo_id: Option<String>,
        /// Export failed episodes too.
        #[arg(long)]
        with_failures: bool,
        /// The Python with `lerobot` and `vril` (default: VRIL_LEROBOT_PYTHON, else python3).
        #[arg(long)]
        python: Option<std::path::PathBuf>,
    },
}

#[derive(Subcommand)]
enum ReproduceCommand {
    /// Table I: each task with the paper's number of demonstrations.
    Table1 {
        /// Only these tasks (repeat the flag; default: all ten).
        #[arg(long = "task")]
        tasks: Vec<String>,
        #[command(flatten)]
        common: ReproduceArgs,
    },
    /// Table II: nail on 193, 115 and 67 demonstrations (nested), the same test states.
    Table2 {
        #[command(flatten)]
        common: ReproduceArgs,
    },
    /// Table III: grasp-and-place on 109, 55 and 11 demonstrations, with and without
    /// the auxiliary losses.
    Table3 {
        #[command(flatten)]
        common: ReproduceArgs,
    },
    /// Join the rows under one or more `--out` directories into the tables' files.
    Report {
        /// `vril reproduce --out` directories.
        #[arg(required = true)]
        dirs: Vec<std::path::PathBuf>,
        /// Write table1/2/3 .json, .md and .png here (default: the first directory).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Print JSON instead of the readable tables.
        #[arg(long)]
        json: bool,
    },
}

#[derive(clap::Args)]
struct ReproduceArgs {
    /// Every row's work and the tables' files go under this directory.
    #[arg(long, default_value = "vril-reproduce")]
    out: std::path::PathBuf,
    /// The network configuration: small or paper.
    #[arg(long, default_value = "small")]
    config: String,
    /// Compute device: flex (CPU), or wgpu in a build with `--features wgpu`.
    #[arg(long, default_value = "flex")]
    device: String,
    /// Episodes run at once (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Another set of test states: the evaluation's seeds start at SEED x 100000.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Training steps (the recipe's; change it for every row or for none).
    #[arg(long, default_value_t = vril::quickstart::DEFAULT_STEPS)]
    steps: u64,
    /// A snapshot every this many steps is a candidate (those from half the steps on).
    #[arg(long, default_value_t = 200)]
    select_every: u64,
    /// Closed-loop episodes per candidate, on train-split states no demonstration used.
    #[arg(long, default_value_t = 20)]
    select_episodes: u64,
    /// Test episodes per row (at least 50 for a reported table).
    #[arg(long, default_value_t = 50)]
    episodes: u64,
    /// At most this many demonstrations per row (a quick check; the table is the
    /// paper's numbers).
    #[arg(long)]
    max_demos: Option<u64>,
    /// The history noise spares the current gripper points `p_t`.
    #[arg(long)]
    history_noise_past_only: bool,
    /// How the learning rate changes over each run: constant (the paper's) or cosine.
    #[arg(long, default_value = "constant")]
    lr_schedule: String,
    /// The control head also reads whether the gripper is closed.
    #[arg(long)]
    gripper_input: bool,
    /// Print JSON instead of the readable table.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum EvalCommand {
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
        /// Threads of the all-cores figures (default: the number of cores).
        #[arg(long)]
        jobs: Option<usize>,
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
    /// The policy network: Adam step at batch 64 and batch-1 inference for the paper and
    /// small configurations, against the PyTorch peer when `torch` imports
    /// (VRIL_TORCH_PYTHON picks the interpreter).
    Learn {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Timed training steps per configuration (median reported).
        #[arg(long, default_value_t = 5)]
        steps: usize,
        /// Skip the PyTorch peer.
        #[arg(long)]
        no_torch: bool,
        /// Compute device measured: flex (CPU), or wgpu in a build with `--features wgpu`.
        #[arg(long, default_value = "flex")]
        device: String,
    },
    /// The desktop teleoperation loop at 1280x720 with physics running and a moving
    /// hand: frame time, physics real-time factor, input-to-target latency (needs a
    /// display; Xvfb does).
    App {
        /// Print JSON instead of the readable report.
        #[arg(long)]
        json: bool,
        /// Frames drawn.
        #[arg(long, default_value_t = 200)]
        frames: u64,
        /// The task shown.
        #[arg(long, default_value = "reaching")]
        task: String,
        /// A trained model to time the replay with (default: a policy that stands still).
        #[arg(long)]
        policy: Option<std::path::PathBuf>,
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

/// `--ema-decay` and `--history-noise` against the ranges `TrainConfig` accepts, naming
/// the flag (training would refuse them too, but by the field's name).
fn check_average_and_noise(ema_decay: f64, history_noise: f64) -> anyhow::Result<()> {
    use vril_learn::train::{EMA_DECAY_RANGE, HISTORY_NOISE_RANGE_M};
    if !EMA_DECAY_RANGE.contains(&ema_decay) {
        anyhow::bail!("--ema-decay must be in [0, 1), got {ema_decay}");
    }
    if !HISTORY_NOISE_RANGE_M.contains(&history_noise) {
        anyhow::bail!("--history-noise must be in [0, 1) m, got {history_noise}");
    }
    Ok(())
}

fn default_jobs(jobs: Option<usize>) -> anyhow::Result<usize> {
    let jobs = jobs.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
    if !(1..=256).contains(&jobs) {
        anyhow::bail!("--jobs must be between 1 and 256, got {jobs}");
    }
    Ok(jobs)
}

fn write_report(
    path: Option<&std::path::Path>,
    report: &vril::eval::EvalReport,
) -> anyhow::Result<()> {
    if let Some(p) = path {
        let json = serde_json::to_vec_pretty(report)?;
        vril_learn::policy::write_atomically(p, &json)
            .with_context(|| format!("writing the report {}", p.display()))?;
    }
    Ok(())
}

/// Without `XDG_RUNTIME_DIR` (a container, an ssh session as root) Mesa's Vulkan
/// window-system code prints `error: XDG_RUNTIME_DIR is invalid or not set in the
/// environment.` each time a GPU is opened, though nothing is wrong. vril gives it what
/// it looks for: a private runtime directory, `vril-runtime-UID` under the temporary
/// directory (mode 0700), set before anything starts by running vril itself again with
/// it (`exec`: the same process, no child). Where that directory cannot be made
/// (another user's, a read-only temporary directory), vril runs on as it is: the
/// message is noise, not a fault.
#[cfg(unix)]
fn ensure_runtime_dir() {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    use std::os::unix::process::CommandExt;
    if std::env::var_os("XDG_RUNTIME_DIR").is_some_and(|d| std::path::Path::new(&d).is_dir()) {
        return;
    }
    let Ok(uid) = std::fs::metadata("/proc/self").map(|m| m.uid()) else {
        return;
    };
    let dir = std::env::temp_dir().join(format!("vril-runtime-{uid}"));
    let private = std::fs::create_dir_all(&dir).is_ok()
        && std::fs::metadata(&dir).is_ok_and(|m| m.uid() == uid)
        && std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o700)).is_ok();
    let Ok(exe) = std::env::current_exe() else {
        return;
    };
    if private {
        // `exec` returns only when it failed; then vril runs on here.
        let _ = std::process::Command::new(&exe)
            .args(std::env::args_os().skip(1))
            .env("XDG_RUNTIME_DIR", &dir)
            .exec();
    }
}

fn main() -> anyhow::Result<()> {
    #[cfg(unix)]
    ensure_runtime_dir();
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
            let jobs = default_jobs(jobs)?;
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
            vril::rerun_sink::linger(rerun.as_ref());
        }
        Command::Teleop {
            task,
            out,
            seed,
            no_noise,
            xr,
            frames,
            stride,
            policy,
            status_file,
            train_steps,
            eval_episodes,
            capture,
            validation,
            rerun,
            json,
        } => {
            if !(1..=10_000_000).contains(&train_steps) || !(1..=100_000).contains(&eval_episodes) {
                anyhow::bail!(
                    "--train-steps must be between 1 and 10000000 and --eval-episodes between 1 and 100000"
                );
            }
            if stride.is_some_and(|s| !(1..=vril_render::MAX_STRIDE).contains(&s)) {
                anyhow::bail!("--stride must be between 1 and {}", vril_render::MAX_STRIDE);
            }
            let rerun_target = rerun;
            let rerun = rerun_target
                .as_ref()
                .map(|r| vril::rerun_sink::open(r, "vril teleop"))
                .transpose()?;
            let options = vril::teleop::TeleopOptions {
                session: vril::teleop::session::SessionConfig {
                    task: task.parse()?,
                    split: vril_sim::tasks::Split::Train,
                    first_seed: seed,
                    out,
                    noise: !no_noise,
                    realtime: true,
                    input: vril::teleop::session::Input::Mouse,
                    rerun: rerun.clone(),
                    policy: policy
                        .as_deref()
                        .map(vril::teleop::policy_maker)
                        .transpose()?,
                },
                xr,
                desktop: vril::teleop::desktop::DesktopOptions {
                    frames,
                    stride,
                    status_file: status_file.clone(),
                    circle_input: false,
                    train_at_frame: None,
                    model: policy.clone(),
                    train_steps: Some(train_steps),
                    eval_episodes: Some(eval_episodes),
                },
                headset: vril::teleop::headset::HeadsetOptions {
                    frames,
                    capture,
                    validation,
                    status_file,
                },
            };
            let ran = vril::teleop::run(options)?;
            if let Some(rec) = &rerun {
                rec.flush_blocking()?;
            }
            match ran {
                vril::teleop::Ran::Desktop(r) => print_result(json, &r.summary(), &r)?,
                vril::teleop::Ran::Headset(r) => print_result(json, &r.summary(), &r)?,
            }
            vril::rerun_sink::linger(rerun_target.as_ref());
        }
        Command::Train {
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
            lr_schedule,
            first_layer,
            conv_init,
            every,
            device,
            rerun,
            json,
        } => {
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
            check_average_and_noise(ema_decay, history_noise)?;
            let mut train_config =
                vril_learn::train::TrainConfig::new(vril::train_cli::network_config(
                    &config,
                    first_layer.as_deref(),
                    conv_init.as_deref(),
                )?);
            train_config.steps = steps;
            train_config.batch = batch;
            train_config.weight_decay = weight_decay;
            train_config.seed = seed;
            train_config.ema_decay = ema_decay;
            train_config.history_noise_m = history_noise;
            train_config.history_noise_past_only = history_noise_past_only;
            train_config.schedule = vril_learn::train::Schedule::parse(&lr_schedule)?;
            train_config.validate_every = every;
            train_config.checkpoint_every = every;
            let args = vril::train_cli::TrainArgs {
                data,
                out,
                config: train_config,
                device,
                rerun: rerun
                    .as_ref()
                    .map(|r| vril::rerun_sink::open_training(r, "vril train"))
                    .transpose()?,
                time_limit_s: None,
                snapshots: None,
            };
            let (summary, _) = vril::train_cli::train(&args, !json)?;
            if let Some(rec) = &args.rerun {
                rec.flush_blocking()?;
            }
            print_result(json, &summary.report(), &summary)?;
            vril::rerun_sink::linger(rerun.as_ref());
        }
        Command::Eval {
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
                    serde_json::from_str::<vril::eval::EvalReport>(&text)
                        .with_context(|| format!("{} is not a vril eval report", p.display()))?,
                );
            }
            let merged = vril::eval::merge(&parsed)?;
            write_report(report.as_deref(), &merged)?;
            print_result(json, &merged.report(), &merged.summary)?;
        }
        Command::Eval {
            merge: None,
            model,
            task,
            episodes,
            split,
            seed,
            shard,
            report,
            record,
            rerun,
            no_noise,
            jobs,
            device,
            json,
        } => {
            let (Some(model), Some(task)) = (model, task) else {
                anyhow::bail!("vril eval needs --model (a model directory or scripted) and --task");
            };
            if !(1..=1_000_000).contains(&episodes) {
                anyhow::bail!("--episodes must be between 1 and 1000000, got {episodes}");
            }
            let config = vril::eval::EvalConfig {
                model: vril::eval::EvalModel::parse(&model),
                task: task.parse()?,
                split: parse_split(&split)?,
                first_seed: seed,
                episodes,
                shard,
                noise: !no_noise,
                record,
                rerun: rerun
                    .as_ref()
                    .map(|r| vril::rerun_sink::open(r, "vril eval"))
                    .transpose()?,
                rerun_first: u64::MAX,
                device,
                jobs: default_jobs(jobs)?,
            };
            let result = vril::eval::eval(&config, !json)?;
            if let Some(rec) = &config.rerun {
                rec.flush_blocking()?;
            }
            write_report(report.as_deref(), &result)?;
            print_result(json, &result.report(), &result.summary)?;
            vril::rerun_sink::linger(rerun.as_ref());
        }
        Command::Quickstart {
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
            lr_schedule,
            conv_init,
            seed,
            jobs,
            json,
        } => {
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
            check_average_and_noise(ema_decay, history_noise)?;
            let mut config = vril::quickstart::QuickstartConfig::new(out, default_jobs(jobs)?);
            config.ema_decay = ema_decay;
            config.history_noise_m = history_noise;
            config.history_noise_past_only = history_noise_past_only;
            config.schedule = vril_learn::train::Schedule::parse(&lr_schedule)?;
            if let Some(start) = conv_init {
                config.conv_init =
                    Some(vril::train_cli::network_config("small", None, Some(&start))?.conv_init);
            }
            config.seed = seed;
            config.demos = demos;
            config.steps = steps;
            config.select_every = select_every;
            config.select_from = select_from;
            config.select_episodes = select_episodes;
            config.eval_episodes = episodes;
            let summary = vril::quickstart::quickstart(&config, !json)?;
            print_result(json, &summary.report(), &summary)?;
        }
        Command::Reproduce { what } => {
            let command = std::env::args().collect::<Vec<_>>().join(" ");
            let (table, tasks, common) = match what {
                ReproduceCommand::Table1 { tasks, common } => {
                    let tasks = tasks
                        .iter()
                        .map(|t| t.parse::<vril_sim::tasks::TaskName>())
                        .collect::<Result<Vec<_>, _>>()?;
                    (vril::reproduce::Table::One, tasks, common)
                }
                ReproduceCommand::Table2 { common } => {
                    (vril::reproduce::Table::Two, vec![], common)
                }
                ReproduceCommand::Table3 { common } => {
                    (vril::reproduce::Table::Three, vec![], common)
                }
                ReproduceCommand::Report { dirs, out, json } => {
                    let out = out.unwrap_or_else(|| dirs[0].clone());
                    let tables = vril::reproduce::report::join(&dirs, &out)?;
                    let text: String = tables.iter().map(|t| t.text() + "\n").collect();
                    let value: serde_json::Map<String, serde_json::Value> = tables
                        .iter()
                        .map(|t| (t.table.as_str().to_owned(), t.json()))
                        .collect();
                    print_result(json, &text, &value)?;
                    return Ok(());
                }
            };
            if !(0..=10_000).contains(&common.seed) {
                anyhow::bail!("--seed must be between 0 and 10000, got {}", common.seed);
            }
            if !(1..=10_000_000).contains(&common.steps)
                || common.select_every == 0
                || !(1..=100_000).contains(&common.select_episodes)
                || !(1..=100_000).contains(&common.episodes)
                || common.max_demos == Some(0)
            {
                anyhow::bail!(
                    "--steps, --select-every, --select-episodes, --episodes and --max-demos must be at least 1"
                );
            }
            vril_learn::policy::NetworkConfig::named(&common.config)?;
            let mut recipe = vril::reproduce::Recipe::new(&common.config, &common.device);
            recipe.test_first_seed = common.seed * 100_000;
            recipe.steps = common.steps;
            recipe.select_every = common.select_every;
            recipe.select_episodes = common.select_episodes;
            recipe.eval_episodes = common.episodes;
            recipe.max_demos = common.max_demos;
            recipe.history_noise_past_only = common.history_noise_past_only;
            recipe.schedule = vril_learn::train::Schedule::parse(&common.lr_schedule)?;
            recipe.gripper_input = common.gripper_input;
            let t = vril::reproduce::reproduce(
                table,
                &tasks,
                &common.out,
                &recipe,
                default_jobs(common.jobs)?,
                &command,
                !common.json,
            )?;
            print_result(common.json, &t.text(), &t.json())?;
        }
        Command::Export {
            what:
                ExportCommand::Lerobot {
                    dataset,
                    out,
                    repo_id,
                    with_failures,
                    python,
                },
        } => {
            let python = python.unwrap_or_else(vril::export_cli::default_python);
            vril::export_cli::lerobot(&dataset, &out, repo_id.as_deref(), with_failures, &python)?;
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
            vril::rerun_sink::linger(Some(&rerun));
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
                    jobs,
                },
        } => {
            if !(1..=10_000).contains(&episodes) {
                anyhow::bail!("--episodes must be between 1 and 10000, got {episodes}");
            }
            let only = task
                .map(|t| t.parse::<vril_sim::tasks::TaskName>())
                .transpose()?;
            let result = vril::bench::tasks(episodes, only, default_jobs(jobs)?, !json)
                .context("running the tasks benchmark")?;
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
            let result = vril::bench::record::record(task.parse()?, episodes)
                .context("running the record benchmark")?;
            print_result(json, &result.report(), &result)?;
        }
        Command::Bench {
            area:
                BenchArea::Learn {
                    json,
                    steps,
                    no_torch,
                    device,
                },
        } => {
            if !(1..=1000).contains(&steps) {
                anyhow::bail!("--steps must be between 1 and 1000, got {steps}");
            }
            let result = vril::bench::learn::learn(steps, !no_torch, &device)
                .context("running the learn benchmark")?;
            print_result(json, &result.report(), &result)?;
        }
        Command::Bench {
            area:
                BenchArea::App {
                    json,
                    frames,
                    task,
                    policy,
                },
        } => {
            if !(20..=100_000).contains(&frames) {
                anyhow::bail!("--frames must be between 20 and 100000, got {frames}");
            }
            let result = vril::bench::app::app(frames, task.parse()?, policy.as_deref())
                .context("running the desktop loop benchmark")?;
            print_result(json, &result.report(), &result)?;
        }
        Command::Bench {
            area: BenchArea::Render { json, frames },
        } => {
            if !(1..=10_000).contains(&frames) {
                anyhow::bail!("--frames must be between 1 and 10000, got {frames}");
            }
            let result =
                vril::bench::render::render(frames).context("running the render benchmark")?;
            print_result(json, &result.report(), &result)?;
        }
    }
    Ok(())
}
