//! The vril application as a library: the command line's subcommands (demonstrations,
//! training, evaluation, the quickstart, benchmarks; the interactive teleoperation app as
//! later issues land), the machine description printed with every benchmark. `main.rs`
//! only parses arguments and calls into here: each command's flags (`DemoCli`,
//! `EvalCli`, ...) and what it does with them live beside the command's own module.

pub mod bench;
pub mod cli;
pub mod demo;
pub mod episodes;
pub mod eval;
pub mod export_cli;
pub mod machine;
pub mod quickstart;
pub mod recorder;
pub mod reproduce;
pub mod rerun;
pub mod rerun_sink;
pub mod tasks_cli;
pub mod teleop;
pub mod train_cli;
pub mod xr;
