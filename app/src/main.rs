//! `vril`: the command line: parsing and dispatch. Each command's flags and body are
//! beside its module in the library (`vril::demo::DemoCli`, ...).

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
    Bench(vril::bench::BenchCli),
    Demo(vril::demo::DemoCli),
    Teleop(vril::teleop::TeleopCli),
    View(vril::rerun_sink::ViewCli),
    Train(vril::train_cli::TrainCli),
    Eval(vril::eval::EvalCli),
    Quickstart(vril::quickstart::QuickstartCli),
    Scripted(vril::tasks_cli::ScriptedCli),
    Tasks(vril::tasks_cli::TasksCli),
    Reproduce(vril::reproduce::cli::ReproduceCli),
    Export(vril::export_cli::ExportCli),
    Dataset(vril::demo::DatasetCli),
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
    match Cli::parse().command {
        Command::Tasks(cli) => cli.run(),
        Command::Scripted(cli) => cli.run(),
        Command::Demo(cli) => cli.run(),
        Command::Dataset(cli) => cli.run(),
        Command::Teleop(cli) => cli.run(),
        Command::View(cli) => cli.run(),
        Command::Train(cli) => cli.run(),
        Command::Eval(cli) => cli.run(),
        Command::Quickstart(cli) => cli.run(),
        Command::Reproduce(cli) => cli.run(),
        Command::Export(cli) => cli.run(),
        Command::Bench(cli) => cli.run(),
    }
}
