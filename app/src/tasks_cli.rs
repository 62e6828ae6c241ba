//! `vril tasks`: the ten tasks, what each asks, its splits and its success rule.

use std::io::Write;

use anyhow::Context;
use vril_sim::tasks::TaskName;

/// The listing, one block per task.
pub fn listing() -> String {
    let mut s = String::new();
    for t in TaskName::ALL {
        {
            let i = t.info();
            {
                let split = |n: Option<usize>| {
                    n.map_or_else(
                        || "continuous (seeded)".to_owned(),
                        |n| format!("{n} state{}", if n == 1 { "" } else { "s" }),
                    )
                };
                s += &format!(
                    "{:<16} {}\n{:<16} train: {}; test: {}; limit {} ticks; Table I length {}{}\n{:<16} success: {}\n{:<16} failures detected: {}\n",
                    t.as_str(),
                    i.description,
                    "",
                    split(i.train_states),
                    split(i.test_states),
                    i.time_limit_ticks,
                    i.table_i_length,
                    if i.uses_left_arm {
                        "; uses the left arm"
                    } else {
                        ""
                    },
                    "",
                    i.success_rule,
                    "",
                    i.typical_failures.join("; ")
                );
            }
        }
    }
    s
}

/// The listing as JSON.
pub fn json() -> serde_json::Value {
    serde_json::Value::Array(
        TaskName::ALL
            .iter()
            .map(|t| {
                serde_json::json!({
                    "name": t.as_str(),
                    "info": t.info(),
                })
            })
            .collect(),
    )
}

/// One scripted demonstration, as `vril scripted` reports it.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ScriptedRun {
    /// The task.
    pub task: String,
    /// Its split.
    pub split: String,
    /// The seed.
    pub seed: u64,
    /// Commands sent (10 Hz ticks).
    pub ticks: u32,
    /// The success test's verdict.
    pub outcome: vril_sim::tasks::Outcome,
    /// FNV-1a (64-bit) of the whole final state (the episode's snapshot bytes, world
    /// included, after the judge): equal on every machine and build that is
    /// deterministic.
    pub state_hash: String,
    /// Bytes hashed.
    pub state_bytes: usize,
}

/// FNV-1a, 64 bit: small, portable, enough to compare states.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(*b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// Runs the scripted operator on `(task, split, seed)` and hashes the final state.
pub fn scripted(
    task: TaskName,
    split: vril_sim::tasks::Split,
    seed: u64,
) -> Result<ScriptedRun, vril_sim::SimError> {
    let (ep, demo) = vril_sim::operator::demonstrate(task, split, seed)?;
    let bytes = ep.snapshot()?;
    Ok(ScriptedRun {
        task: task.as_str().to_owned(),
        split: split.as_str().to_owned(),
        seed,
        ticks: ep.ticks,
        outcome: demo.outcome,
        state_hash: format!("{:016x}", fnv1a(&bytes)),
        state_bytes: bytes.len(),
    })
}

impl ScriptedRun {
    /// One readable line.
    pub fn report(&self) -> String {
        format!(
            "{} {} seed {}: {} after {} ticks ({}); state {} ({} bytes)\n",
            self.task,
            self.split,
            self.seed,
            if self.outcome.success {
                "success"
            } else {
                "failure"
            },
            self.ticks,
            self.outcome.detail,
            self.state_hash,
            self.state_bytes
        )
    }
}

/// The ten tasks: description, splits, success rule, typical failures.
#[derive(clap::Args)]
pub struct TasksCli {
    /// Print JSON instead of the readable listing.
    #[arg(long)]
    pub json: bool,
}

impl TasksCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        let Self { json } = self;
        let mut out = std::io::stdout().lock();
        if json {
            writeln!(out, "{}", serde_json::to_string_pretty(&self::json())?)?;
        } else {
            write!(out, "{}", listing())?;
        }
        Ok(())
    }
}

/// One scripted demonstration: its verdict and a hash of the whole final state
/// (run it twice, or on two machines, to check determinism).
#[derive(clap::Args)]
pub struct ScriptedCli {
    /// The task (kebab-case name, see `vril tasks`).
    #[arg(long)]
    pub task: String,
    /// `train` or `test`.
    #[arg(long, default_value = "train")]
    pub split: String,
    /// The initial state's seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Print JSON instead of the readable line.
    #[arg(long)]
    pub json: bool,
}

impl ScriptedCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        let Self {
            task,
            split,
            seed,
            json,
        } = self;
        let task = task.parse::<vril_sim::tasks::TaskName>()?;
        let split = crate::cli::parse_split(&split)?;
        let run = scripted(task, split, seed)
            .with_context(|| format!("running the scripted {task} demonstration"))?;
        crate::cli::print_result(json, &run.report(), &run)?;
        Ok(())
    }
}
