//! `vril reproduce`: the paper's three result tables in simulation. Each row of a table
//! is one run of the quickstart's pipeline (scripted demonstrations, training, the
//! choice of a snapshot on train-split states no demonstration started from, the test
//! evaluation) with one recipe for every task; only what the paper makes task-specific
//! changes from row to row: the number of demonstrations and which auxiliary heads exist
//! (and, for Table III, whether their losses are on).
//!
//! - Table I: every task with its number of demonstrations from Table I.
//! - Table II: nail on 193, 115 and 67 demonstrations. The subsets are nested: each is
//!   recorded from seed 0, and a seed's demonstration is the same file byte for byte in
//!   every recording, so the first 67 successful seeds are in the 115 and the 193.
//! - Table III: grasp-and-place on 109, 55 and 11 demonstrations (nested the same way),
//!   each with and without the auxiliary losses, the same seeds otherwise.
//!
//! Every row lives in its own directory under `--out` and resumes as the quickstart does;
//! a row whose `row.json` exists is not run again. After each row the table's files
//! (`tableN.json`, `.md`, `.png`) are written anew from the rows present, and
//! `vril reproduce report DIR...` joins rows run on different machines.

pub mod cli;
pub mod figure;
pub mod report;
pub mod slurm;

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};
use vril_sim::tasks::TaskName;

use crate::quickstart::{QuickstartConfig, QuickstartSummary};
pub use report::{Row, TableReport};

/// Table I's numbers for one task.
#[derive(Clone, Copy, Debug)]
pub struct PaperTask {
    /// The task.
    pub task: TaskName,
    /// Test success rate.
    pub rate: f64,
    /// Demonstration minutes (the mean length is the task's own
    /// `TaskInfo::table_i_length`).
    pub minutes: f64,
    /// Demonstrations.
    pub demos: u64,
}

/// Table I of the paper, in its order.
pub const TABLE_I: [PaperTask; 10] = {
    const fn t(task: TaskName, rate: f64, minutes: f64, demos: u64) -> PaperTask {
        PaperTask {
            task,
            rate,
            minutes,
            demos,
        }
    }
    [
        t(TaskName::Reaching, 0.916, 13.7, 200),
        t(TaskName::Grasping, 0.972, 11.1, 180),
        t(TaskName::Pushing, 0.989, 16.9, 175),
        t(TaskName::Plane, 0.875, 25.0, 319),
        t(TaskName::Cube, 0.857, 12.7, 206),
        t(TaskName::Nail, 0.875, 13.6, 215),
        t(TaskName::GraspAndPlace, 0.960, 12.3, 109),
        t(TaskName::GraspDropPush, 0.833, 14.5, 100),
        t(TaskName::GraspPlaceX2, 0.80, 11.6, 60),
        t(TaskName::Cloth, 0.974, 10.1, 100),
    ]
};

/// Table II (nail): demonstrations, their estimated minutes, the success rate.
pub const TABLE_II: [(u64, f64, f64); 3] = [(193, 12.2, 0.889), (115, 7.3, 0.778), (67, 4.2, 0.50)];

/// Table III (grasp-and-place): demonstrations, success with and without the
/// auxiliary losses.
pub const TABLE_III: [(u64, f64, f64); 3] = [(109, 0.96, 0.80), (55, 0.53, 0.26), (11, 0.28, 0.20)];

/// Which of the paper's tables.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Table {
    /// Table I: every task.
    #[serde(rename = "table1")]
    One,
    /// Table II: nail with fewer demonstrations.
    #[serde(rename = "table2")]
    Two,
    /// Table III: grasp-and-place with and without the auxiliary losses.
    #[serde(rename = "table3")]
    Three,
}

impl Table {
    /// `table1`, `table2` or `table3`: the name of the subcommand and of the files.
    pub fn as_str(self) -> &'static str {
        match self {
            Table::One => "table1",
            Table::Two => "table2",
            Table::Three => "table3",
        }
    }

    /// The table's title.
    pub fn title(self) -> &'static str {
        match self {
            Table::One => "Table I: test success of one recipe on each task",
            Table::Two => "Table II: nail, success against the number of demonstrations",
            Table::Three => "Table III: grasp-and-place, with and without the auxiliary losses",
        }
    }
}

/// The tables' optimiser steps: three times the quickstart's 2000, for every row. At
/// 2000 the longer tasks stopped short of what their data could teach (measured with
/// the same demonstrations, 2000 against 6000 steps: grasping 30/50 against 39/50,
/// pushing 31 against 35, nail 9 against 26; `results/experiments/steps-6000/`).
pub const TABLE_STEPS: u64 = 6000;
/// The tables' snapshot spacing: the candidates are the snapshots from half the steps on,
/// seven of them at [`TABLE_STEPS`].
pub const TABLE_SELECT_EVERY: u64 = 500;

/// The tables' disturbance of the scripted demonstrations (m, standard deviation per
/// axis; `vril reproduce --demo-disturbance`), kept to free space
/// ([`TABLE_DEMO_DISTURBANCE_SCOPE`]). Measured on every row of Table I
/// (`results/experiments/dart-0.01-free-space/`) against the rows without it: it took
/// grasp-and-place from 16 + 13 to 40 + 29 of 100 over two training seeds on one
/// machine, grasp-place-x2 from 1 of 50 to 29 + 10 of 100, grasp-drop-push from 0 to 6
/// of 50, kept reaching (50/50), grasping (44 against 43 on one machine), pushing (38
/// against 35), cloth (14 against 13), cube and plane (1 and 0, as before), and cost
/// nail (8 of 50 against 12 and 16 on the same machine).
pub const TABLE_DEMO_DISTURBANCE_M: f64 = 0.01;
/// Which moves the tables' disturbance acts on: free space only. On every move it cost
/// the precise contacts (nail 0/50, cloth 7/50, grasping 36/50;
/// `results/experiments/dart-0.01/`).
pub const TABLE_DEMO_DISTURBANCE_SCOPE: vril_sim::operator::DisturbanceScope =
    vril_sim::operator::DisturbanceScope::FreeSpace;

/// The one recipe: everything about learning that is the same for every row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Recipe {
    /// The network configuration (`small` or `paper`).
    pub network: String,
    /// The compute device.
    pub device: String,
    /// Optimiser steps.
    pub steps: u64,
    /// A snapshot every this many steps is a candidate (from half the steps on).
    pub select_every: u64,
    /// Closed-loop episodes per candidate.
    pub select_episodes: u64,
    /// Test episodes.
    pub eval_episodes: u64,
    /// Noise (m) on the training batches' gripper-point histories.
    pub history_noise_m: f64,
    /// The history noise spares the current points `p_t`.
    #[serde(default)]
    pub history_noise_past_only: bool,
    /// The share of training samples whose past history stands still at `p_t`.
    #[serde(default)]
    pub history_dropout: f64,
    /// Each dimension of the control loss in units of its spread.
    #[serde(default)]
    pub scaled_control_loss: bool,
    /// Each training frame moves by up to this many input pixels on each axis.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub image_shift_px: usize,
    /// The policy is an exponential moving average of the trained weights with this
    /// decay per step (0: the trained weights themselves).
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub ema_decay: f64,
    /// The scripted demonstrations are disturbed off their path by this much (m) and
    /// record the controls that lead back (0: undisturbed, the tables' so far).
    #[serde(default, skip_serializing_if = "is_zero_f64")]
    pub demo_disturbance_m: f64,
    /// Which moves the disturbance acts on (absent in rows written before it: every
    /// move).
    #[serde(default, skip_serializing_if = "is_everywhere")]
    pub demo_disturbance_scope: vril_sim::operator::DisturbanceScope,
    /// The control head reads whether the gripper is closed.
    #[serde(default)]
    pub gripper_input: bool,
    /// The soft-argmax's temperature is learned.
    #[serde(default)]
    pub learned_temperature: bool,
    /// With it, one temperature per feature point.
    #[serde(default)]
    pub temperature_per_point: bool,
    /// How the learning rate changes over a run.
    #[serde(default)]
    pub schedule: vril_learn::train::Schedule,
    /// Seeds the network, its batches and the validation split.
    pub train_seed: u64,
    /// The first test-split seed (`--seed`: another set of test states).
    pub test_first_seed: u64,
    /// At most this many demonstrations per row (`None`: the paper's number), for a
    /// quick check of the whole command.
    #[serde(default)]
    pub max_demos: Option<u64>,
}

impl Recipe {
    /// The quickstart's recipe with `network` on `device`.
    pub fn new(network: &str, device: &str) -> Self {
        let q = QuickstartConfig::new(PathBuf::new(), 1);
        Self {
            network: network.to_owned(),
            device: device.to_owned(),
            steps: q.steps,
            select_every: q.select_every,
            select_episodes: q.select_episodes,
            eval_episodes: q.eval_episodes,
            history_noise_m: q.history_noise_m,
            history_noise_past_only: q.history_noise_past_only,
            history_dropout: q.history_dropout,
            scaled_control_loss: q.scaled_control_loss,
            image_shift_px: q.image_shift_px,
            ema_decay: q.ema_decay,
            demo_disturbance_m: q.demo_disturbance_m,
            demo_disturbance_scope: q.demo_disturbance_scope,
            gripper_input: q.gripper_input,
            learned_temperature: q.learned_temperature,
            temperature_per_point: q.temperature_per_point,
            schedule: q.schedule,
            train_seed: q.seed,
            test_first_seed: 0,
            max_demos: None,
        }
    }
}

impl Recipe {
    /// The `vril reproduce` flags that give this recipe (the history noise has no flag:
    /// it is the quickstart's), for the jobs of a Slurm reproduction.
    pub fn cli_args(&self) -> Vec<String> {
        let mut a: Vec<String> = [
            ("--config", self.network.clone()),
            ("--device", self.device.clone()),
            ("--steps", self.steps.to_string()),
            ("--select-every", self.select_every.to_string()),
            ("--select-episodes", self.select_episodes.to_string()),
            ("--episodes", self.eval_episodes.to_string()),
            ("--seed", (self.test_first_seed / 100_000).to_string()),
            ("--lr-schedule", self.schedule.name().to_owned()),
            ("--train-seed", self.train_seed.to_string()),
        ]
        .into_iter()
        .flat_map(|(k, v)| [k.to_owned(), v])
        .collect();
        if let Some(m) = self.max_demos {
            a.extend(["--max-demos".to_owned(), m.to_string()]);
        }
        if self.history_noise_past_only {
            a.push("--history-noise-past-only".to_owned());
        }
        if self.gripper_input {
            a.push("--gripper-input".to_owned());
        }
        if self.scaled_control_loss {
            a.push("--scaled-control-loss".to_owned());
        }
        if self.history_dropout > 0.0 {
            a.extend([
                "--history-dropout".to_owned(),
                self.history_dropout.to_string(),
            ]);
        }
        if self.image_shift_px > 0 {
            a.extend(["--image-shift".to_owned(), self.image_shift_px.to_string()]);
        }
        if self.ema_decay > 0.0 {
            a.extend(["--ema-decay".to_owned(), self.ema_decay.to_string()]);
        }
        // Always named: the flags' defaults are the tables' disturbance, and a recipe
        // without one must say so.
        a.extend([
            "--demo-disturbance".to_owned(),
            self.demo_disturbance_m.to_string(),
            "--demo-disturbance-scope".to_owned(),
            self.demo_disturbance_scope.name().to_owned(),
        ]);
        if self.learned_temperature {
            a.push("--learned-temperature".to_owned());
            if self.temperature_per_point {
                a.push("per-point".to_owned());
            }
        }
        a
    }

    /// How its demonstrations were recorded, in words ("demonstrations undisturbed",
    /// "demonstrations disturbed by 1.0 cm in free space").
    pub fn demonstrations(&self) -> String {
        if self.demo_disturbance_m > 0.0 {
            format!(
                "demonstrations disturbed by {:.1} cm {}",
                100.0 * self.demo_disturbance_m,
                match self.demo_disturbance_scope {
                    vril_sim::operator::DisturbanceScope::FreeSpace => "in free space",
                    vril_sim::operator::DisturbanceScope::Everywhere => "on every move",
                }
            )
        } else {
            "demonstrations undisturbed".to_owned()
        }
    }

    /// The recipe with what may differ between the rows of one table (the device they
    /// ran on) taken out.
    pub fn learning(&self) -> Self {
        Self {
            device: String::new(),
            ..self.clone()
        }
    }
}

fn is_zero(k: &usize) -> bool {
    *k == 0
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if takes a reference
fn is_zero_f64(x: &f64) -> bool {
    *x == 0.0
}

#[allow(clippy::trivially_copy_pass_by_ref)] // serde's skip_serializing_if takes a reference
fn is_everywhere(s: &vril_sim::operator::DisturbanceScope) -> bool {
    *s == vril_sim::operator::DisturbanceScope::Everywhere
}

/// One row to run: which task, how many demonstrations, auxiliary losses on or off.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The table.
    pub table: Table,
    /// The row's key: the task's name (Table I), `nail-193`, `grasp-and-place-55-without`.
    pub key: String,
    /// The task.
    pub task: TaskName,
    /// Demonstrations.
    pub demos: u64,
    /// The auxiliary losses on.
    pub aux_losses: bool,
    /// The paper's success rate for this row.
    pub paper_rate: f64,
    /// The paper's demonstration minutes, where it gives them.
    pub paper_minutes: Option<f64>,
    /// The paper's mean demonstration length, where it gives it.
    pub paper_length_ticks: Option<u32>,
}

/// The rows of `table`, limited to `tasks` for Table I (all when empty).
pub fn plans(table: Table, tasks: &[TaskName]) -> Vec<Plan> {
    match table {
        Table::One => TABLE_I
            .iter()
            .filter(|p| tasks.is_empty() || tasks.contains(&p.task))
            .map(|p| Plan {
                table,
                key: p.task.as_str().to_owned(),
                task: p.task,
                demos: p.demos,
                aux_losses: true,
                paper_rate: p.rate,
                paper_minutes: Some(p.minutes),
                paper_length_ticks: Some(p.task.info().table_i_length),
            })
            .collect(),
        Table::Two => TABLE_II
            .iter()
            .map(|&(demos, minutes, rate)| Plan {
                table,
                key: format!("nail-{demos}"),
                task: TaskName::Nail,
                demos,
                aux_losses: true,
                paper_rate: rate,
                paper_minutes: Some(minutes),
                paper_length_ticks: None,
            })
            .collect(),
        Table::Three => TABLE_III
            .iter()
            .flat_map(|&(demos, with, without)| {
                [(true, with), (false, without)].map(|(aux, rate)| Plan {
                    table,
                    key: format!(
                        "grasp-and-place-{demos}-{}",
                        if aux { "with" } else { "without" }
                    ),
                    task: TaskName::GraspAndPlace,
                    demos,
                    aux_losses: aux,
                    paper_rate: rate,
                    paper_minutes: None,
                    paper_length_ticks: None,
                })
            })
            .collect(),
    }
}

/// The name of a row's run: its key, with `-seedS` for a training seed S other than 0
/// (another training run of the same row, which `vril reproduce report` pools with it).
pub fn run_name(plan: &Plan, recipe: &Recipe) -> String {
    if recipe.train_seed == 0 {
        plan.key.clone()
    } else {
        format!("{}-seed{}", plan.key, recipe.train_seed)
    }
}

/// Where a row and its work live: `out/<table>/<run name>/` ([`run_name`]).
pub fn row_dir(out: &Path, plan: &Plan, recipe: &Recipe) -> PathBuf {
    out.join(plan.table.as_str()).join(run_name(plan, recipe))
}

/// The demonstrations a row records: the paper's number, or `--max-demos` when less.
pub fn row_demos(plan: &Plan, recipe: &Recipe) -> u64 {
    recipe.max_demos.map_or(plan.demos, |m| m.min(plan.demos))
}

/// The file a finished row leaves.
pub const ROW_FILE: &str = "row.json";

/// The commit of the working directory's checkout (`-dirty` when it has changes), or
/// `unknown` outside one.
pub fn commit() -> String {
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .args(args)
            .stderr(std::process::Stdio::null())
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
    };
    match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(head) if !head.is_empty() => {
            let dirty = git(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty { format!("{head}-dirty") } else { head }
        }
        _ => "unknown".to_owned(),
    }
}

/// The quickstart's configuration that runs `plan`'s row with `recipe` under `out`.
pub fn row_config(out: &Path, plan: &Plan, recipe: &Recipe, jobs: usize) -> QuickstartConfig {
    let dir = row_dir(out, plan, recipe);
    let mut config = QuickstartConfig::new(dir, jobs);
    config.task = plan.task;
    config.demos = row_demos(plan, recipe);
    config.steps = recipe.steps;
    config.select_every = recipe.select_every;
    config.select_episodes = recipe.select_episodes;
    config.eval_episodes = recipe.eval_episodes;
    config.history_noise_m = recipe.history_noise_m;
    config.history_noise_past_only = recipe.history_noise_past_only;
    config.history_dropout = recipe.history_dropout;
    config.scaled_control_loss = recipe.scaled_control_loss;
    config.image_shift_px = recipe.image_shift_px;
    config.ema_decay = recipe.ema_decay;
    config.demo_disturbance_m = recipe.demo_disturbance_m;
    config.demo_disturbance_scope = recipe.demo_disturbance_scope;
    config.gripper_input = recipe.gripper_input;
    config.learned_temperature = recipe.learned_temperature;
    config.temperature_per_point = recipe.temperature_per_point;
    config.schedule = recipe.schedule;
    config.seed = recipe.train_seed;
    config.network = recipe.network.clone();
    config.device = recipe.device.clone();
    config.test_first_seed = recipe.test_first_seed;
    config.aux_losses = plan.aux_losses;
    config
}

/// Runs one row (resuming its stages), or reads it back when it is finished.
pub fn run_row(
    out: &Path,
    plan: &Plan,
    recipe: &Recipe,
    jobs: usize,
    command: &str,
    progress: bool,
) -> anyhow::Result<Row> {
    let dir = row_dir(out, plan, recipe);
    let saved = dir.join(ROW_FILE);
    if saved.exists() {
        let row = report::read_row(&saved)?;
        if row.recipe.learning() != recipe.learning() {
            anyhow::bail!(
                "{} was measured with another recipe ({}) than the one asked ({}): give \
                 another --out, or remove {} to measure it again",
                saved.display(),
                row.recipe.cli_args().join(" "),
                recipe.cli_args().join(" "),
                dir.display()
            );
        }
        if progress {
            eprintln!(
                "{} {}: done before ({}/{}), {}",
                plan.table.as_str(),
                plan.key,
                row.successes,
                row.episodes,
                saved.display()
            );
        }
        return Ok(row);
    }
    let config = row_config(out, plan, recipe, jobs);
    if progress {
        eprintln!(
            "{} {}: {} demonstrations of {}, auxiliary losses {}",
            plan.table.as_str(),
            plan.key,
            config.demos,
            plan.task.as_str(),
            if plan.aux_losses { "on" } else { "off" }
        );
    }
    let summary = crate::quickstart::quickstart(&config, progress)
        .with_context(|| format!("{} {}", plan.table.as_str(), plan.key))?;
    let row = row_of(plan, recipe, &summary, command, &dir);
    let json = serde_json::to_vec_pretty(&row)?;
    vril_learn::policy::write_atomically(&saved, &json)
        .with_context(|| format!("writing {}", saved.display()))?;
    Ok(row)
}

fn row_of(plan: &Plan, recipe: &Recipe, s: &QuickstartSummary, command: &str, dir: &Path) -> Row {
    let e = &s.eval;
    Row {
        table: plan.table,
        key: plan.key.clone(),
        task: plan.task.as_str().to_owned(),
        aux_losses: plan.aux_losses,
        successes: e.successes,
        episodes: e.episodes,
        success_rate: e.success_rate,
        wilson_95: e.wilson_95,
        paper_rate: plan.paper_rate,
        demos: s.demos as u64,
        demo_minutes: s.demo_minutes,
        demo_mean_length_ticks: s.demo_mean_length_ticks,
        paper_demos: plan.demos,
        paper_minutes: plan.paper_minutes,
        paper_length_ticks: plan.paper_length_ticks,
        chosen_step: s.chosen_step,
        candidates: s
            .candidates
            .iter()
            .map(|c| [c.step, c.successes, c.episodes])
            .collect(),
        stage_minutes: s.stage_minutes,
        train_steps_per_s: s.train_steps_per_s,
        failure_modes: e.failure_modes.clone(),
        unexplained_failures: e.unexplained_failures,
        test_mean_length_ticks: e.mean_length_ticks,
        recipe: recipe.clone(),
        machine: s.machine.clone(),
        commit: commit(),
        command: command.to_owned(),
        dir: dir.display().to_string(),
        replicates: Vec::new(),
    }
}

/// Which rows of a table a run takes.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Selection {
    /// Table I's rows of these tasks (all when empty).
    pub tasks: Vec<TaskName>,
    /// Only the rows with these keys (all when empty): then only their `row.json` files
    /// are written, not the table's.
    pub rows: Vec<String>,
}

/// The rows of `table` that `which` selects; a key that is not one of the table's is an
/// error that lists them.
pub fn chosen_plans(table: Table, which: &Selection) -> anyhow::Result<Vec<Plan>> {
    let rows = &which.rows;
    let all = plans(table, &which.tasks);
    if let Some(bad) = rows.iter().find(|r| !all.iter().any(|p| &p.key == *r)) {
        anyhow::bail!(
            "{} has no row {bad:?} (its rows: {})",
            table.as_str(),
            all.iter()
                .map(|p| p.key.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(all
        .into_iter()
        .filter(|p| rows.is_empty() || rows.contains(&p.key))
        .collect())
}

/// Runs each selected row's stages up to the choice of its policy (demonstrations,
/// training, the choice among the snapshots; `--until-choice`): a Slurm row's training
/// job, after which its test evaluation runs as an array of shards.
pub fn choose_rows(
    table: Table,
    which: &Selection,
    out: &Path,
    recipe: &Recipe,
    jobs: usize,
    progress: bool,
) -> anyhow::Result<()> {
    for plan in chosen_plans(table, which)? {
        if row_dir(out, &plan, recipe).join(ROW_FILE).exists() {
            continue;
        }
        crate::quickstart::choose_policy(&row_config(out, &plan, recipe, jobs), progress)
            .with_context(|| format!("{} {}", table.as_str(), plan.key))?;
    }
    Ok(())
}

/// Runs the rows of `table` under `out` one after the other, writing the table's files
/// after each, and returns the table of every row present. With rows named
/// ([`Selection::rows`]), only those rows run and only their `row.json` files are
/// written (what a Slurm row job does: rows running at once on different nodes would
/// race for the table's files; `vril reproduce report` writes them).
pub fn reproduce(
    table: Table,
    which: &Selection,
    out: &Path,
    recipe: &Recipe,
    jobs: usize,
    command: &str,
    progress: bool,
) -> anyhow::Result<TableReport> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let write_tables = which.rows.is_empty();
    for plan in chosen_plans(table, which)? {
        run_row(out, &plan, recipe, jobs, command, progress)?;
        if write_tables {
            report::collect(table, &[out.to_path_buf()])?.write(out)?;
        }
    }
    let t = report::collect(table, &[out.to_path_buf()])?;
    if write_tables {
        t.write(out)?;
    }
    Ok(t)
}
