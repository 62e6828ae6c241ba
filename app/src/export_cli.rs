//! `vril export lerobot`: a dataset as a LeRobot dataset (LeRobotDataset v3.0). The
//! writing is LeRobot's own (`LeRobotDataset.create` / `add_frame` / `save_episode`),
//! driven by the `vril` Python package (`python/vril/lerobot.py`) in a Python that has
//! both it and `lerobot`: this command checks what it can first and names what is
//! missing, then runs it.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::Context;

/// The Python `vril export lerobot` runs when `--python` is not given:
/// `VRIL_LEROBOT_PYTHON`, else `python3`.
pub fn default_python() -> PathBuf {
    std::env::var_os("VRIL_LEROBOT_PYTHON").map_or_else(|| PathBuf::from("python3"), PathBuf::from)
}

/// Exports `dataset` into the new directory `out` with `python`.
pub fn lerobot(
    dataset: &Path,
    out: &Path,
    repo_id: Option<&str>,
    with_failures: bool,
    python: &Path,
) -> anyhow::Result<()> {
    let manifest = dataset.join(vril_learn::dataset::MANIFEST);
    if !manifest.is_file() {
        anyhow::bail!(
            "{} is not a vril dataset (no {})",
            dataset.display(),
            manifest.display()
        );
    }
    if out.exists() {
        anyhow::bail!(
            "{} exists: a LeRobot export goes into a new directory",
            out.display()
        );
    }
    let probe = Command::new(python)
        .args(["-c", "import vril, lerobot"])
        .output()
        .with_context(|| format!("running {} (--python)", python.display()))?;
    if !probe.status.success() {
        anyhow::bail!(
            "{} cannot import both `vril` and `lerobot`: install them into its environment \
             (`pip install lerobot==0.4.4 ./python`) or name another with --python or \
             VRIL_LEROBOT_PYTHON:\n{}",
            python.display(),
            String::from_utf8_lossy(&probe.stderr).trim()
        );
    }
    let mut cmd = Command::new(python);
    cmd.args(["-m", "vril", "export-lerobot"])
        .arg(dataset)
        .arg(out);
    if let Some(id) = repo_id {
        cmd.args(["--repo-id", id]);
    }
    if with_failures {
        cmd.arg("--with-failures");
    }
    // Everything LeRobot does is local: it never asks the hub about a dataset it writes.
    cmd.env("HF_HUB_OFFLINE", "1");
    let status = cmd
        .status()
        .with_context(|| format!("running {} -m vril export-lerobot", python.display()))?;
    if !status.success() {
        anyhow::bail!(
            "the LeRobot export failed ({status}); nothing was left at {}",
            out.display()
        );
    }
    Ok(())
}

/// The formats.
#[derive(clap::Subcommand)]
pub enum ExportCommand {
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

/// A dataset in another ecosystem's format.
#[derive(clap::Args)]
pub struct ExportCli {
    /// Which format.
    #[command(subcommand)]
    pub what: ExportCommand,
}

impl ExportCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            Self {
                what:
                    ExportCommand::Lerobot {
                        dataset,
                        out,
                        repo_id,
                        with_failures,
                        python,
                    },
            } => {
                let python = python.unwrap_or_else(default_python);
                lerobot(&dataset, &out, repo_id.as_deref(), with_failures, &python)?;
            }
        }
        Ok(())
    }
}
