//! A reproduced table: its rows as they were measured, and the table as text, JSON,
//! Markdown and a PNG figure, with the paper's numbers beside vril's.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};

use super::{ROW_FILE, Recipe, Table};
use crate::machine::Machine;

/// One measured row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// The table it belongs to.
    pub table: Table,
    /// The row's key: the task's kebab-case name in Table I.
    pub key: String,
    /// The task.
    pub task: String,
    /// The auxiliary losses were on.
    pub aux_losses: bool,
    /// Test episodes that succeeded.
    pub successes: u64,
    /// Test episodes.
    pub episodes: u64,
    /// `successes / episodes`.
    pub success_rate: f64,
    /// The 95 % Wilson interval of the rate.
    pub wilson_95: [f64; 2],
    /// The paper's rate.
    pub paper_rate: f64,
    /// Demonstrations trained on.
    pub demos: u64,
    /// Their simulated minutes.
    pub demo_minutes: f64,
    /// Their mean length (10 Hz ticks).
    pub demo_mean_length_ticks: f64,
    /// The paper's number of demonstrations.
    pub paper_demos: u64,
    /// The paper's demonstration minutes.
    pub paper_minutes: Option<f64>,
    /// The paper's mean length (10 Hz ticks).
    pub paper_length_ticks: Option<u32>,
    /// The training step of the policy evaluated.
    pub chosen_step: u64,
    /// Every candidate snapshot as `[step, successes, episodes]` on the selection states.
    pub candidates: Vec<[u64; 3]>,
    /// Wall minutes of the last run's stages: demonstrations, training, choice,
    /// evaluation (a stage an earlier run finished counts as the time to read it back).
    pub stage_minutes: [f64; 4],
    /// Optimiser steps a second while training.
    pub train_steps_per_s: f64,
    /// The test failures, by the task's own names (appendix A).
    pub failure_modes: BTreeMap<String, u64>,
    /// Failed test episodes whose judge named no typical failure.
    pub unexplained_failures: u64,
    /// The test episodes' mean length (10 Hz ticks).
    pub test_mean_length_ticks: f64,
    /// The recipe.
    pub recipe: Recipe,
    /// Where it ran.
    pub machine: Machine,
    /// The commit it ran from.
    pub commit: String,
    /// The command line that ran it.
    pub command: String,
    /// The row's directory (dataset, training, chosen model, test report).
    pub dir: String,
    /// When this row pools several training runs (`--train-seed`), each run's own row,
    /// by training seed; the pooled row's counts (successes, episodes, the rate, its
    /// interval, failures, mean length) are their sums, and its other fields the first
    /// run's. Empty for a row of one run.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub replicates: Vec<Row>,
}

impl Row {
    /// The row's figure label.
    pub fn label(&self) -> String {
        match self.table {
            Table::One => self.key.clone(),
            Table::Two => format!("nail, {} demos", self.demos),
            Table::Three => format!(
                "{} demos, {}",
                self.demos,
                if self.aux_losses {
                    "with aux"
                } else {
                    "without"
                }
            ),
        }
    }

    /// The training runs this row holds: itself, or the runs it pools.
    pub fn runs(&self) -> &[Row] {
        if self.replicates.is_empty() {
            std::slice::from_ref(self)
        } else {
            &self.replicates
        }
    }

    /// Its test successes of its episodes, with each run's when it pools several:
    /// `53/150 (16+13+24)`.
    fn k_of_n(&self) -> String {
        let mut s = format!("{}/{}", self.successes, self.episodes);
        if !self.replicates.is_empty() {
            let k: Vec<String> = self
                .runs()
                .iter()
                .map(|r| r.successes.to_string())
                .collect();
            s += &format!(" ({})", k.join("+"));
        }
        s
    }

    /// The chosen step of each run.
    fn chosen_steps(&self) -> String {
        let steps: Vec<String> = self
            .runs()
            .iter()
            .map(|r| r.chosen_step.to_string())
            .collect();
        steps.join(", ")
    }

    /// The mean training minutes of its runs.
    fn training_minutes(&self) -> f64 {
        let runs = self.runs();
        runs.iter().map(|r| r.stage_minutes[1]).sum::<f64>() / runs.len() as f64
    }

    fn failures(&self) -> String {
        let mut parts: Vec<String> = self
            .failure_modes
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        if self.unexplained_failures > 0 {
            parts.push(format!("other {}", self.unexplained_failures));
        }
        if parts.is_empty() {
            "-".into()
        } else {
            parts.join(", ")
        }
    }
}

/// One row pooled from the runs of one key with different training seeds (sorted by
/// seed; at least one): the counts summed, the rest the first run's.
fn pool(mut runs: Vec<Row>) -> Row {
    runs.sort_by_key(|r| r.recipe.train_seed);
    if runs.len() == 1 {
        return runs.remove(0);
    }
    let mut row = runs[0].clone();
    row.successes = runs.iter().map(|r| r.successes).sum();
    row.episodes = runs.iter().map(|r| r.episodes).sum();
    row.success_rate = row.successes as f64 / row.episodes.max(1) as f64;
    row.wilson_95 = vril_sim::verdicts::wilson_95(row.successes, row.episodes);
    row.unexplained_failures = runs.iter().map(|r| r.unexplained_failures).sum();
    row.failure_modes = BTreeMap::new();
    for r in &runs {
        for (mode, n) in &r.failure_modes {
            *row.failure_modes.entry(mode.clone()).or_default() += n;
        }
    }
    row.test_mean_length_ticks = runs
        .iter()
        .map(|r| r.test_mean_length_ticks * r.episodes as f64)
        .sum::<f64>()
        / row.episodes.max(1) as f64;
    row.replicates = runs;
    row
}

/// Reads a finished row.
pub fn read_row(path: &Path) -> anyhow::Result<Row> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_slice(&bytes)
        .with_context(|| format!("{} is not a row of vril reproduce", path.display()))
}

/// A table: its rows, in the paper's order.
#[derive(Clone, Debug, PartialEq)]
pub struct TableReport {
    /// Which table.
    pub table: Table,
    /// The rows measured so far, in the paper's order.
    pub rows: Vec<Row>,
    /// The rows of the paper's table not measured yet.
    pub missing: Vec<String>,
}

/// The rows of a written table (`tableN.json`, as [`TableReport::write`] writes it):
/// a report joins reports, so rows whose run directory is gone still count.
fn read_table(path: &Path) -> anyhow::Result<Vec<Row>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let rows: BTreeMap<String, Row> = serde_json::from_slice(&bytes)
        .with_context(|| format!("{} is not a table of vril reproduce", path.display()))?;
    for (key, row) in &rows {
        anyhow::ensure!(
            *key == row.key,
            "{} holds row {} under the key {key}",
            path.display(),
            row.key
        );
    }
    Ok(rows.into_values().collect())
}

/// Whether `path` is named as `table`'s written file (`tableN.json`).
fn is_table_file(path: &Path, table: Table) -> bool {
    path.file_name()
        .is_some_and(|n| *n == *format!("{}.json", table.as_str()))
}

/// Every run of `table` found under `dirs`, by key and training seed, with where each
/// was found (a written table's pooled row gives its runs). A key found twice with one
/// training seed is an error: which one to keep is a person's choice.
fn gather(
    table: Table,
    dirs: &[PathBuf],
) -> anyhow::Result<BTreeMap<(String, u64), (PathBuf, Row)>> {
    let mut found: BTreeMap<(String, u64), (PathBuf, Row)> = BTreeMap::new();
    let mut add = |path: PathBuf, row: Row| -> anyhow::Result<()> {
        let id = (row.key.clone(), row.recipe.train_seed);
        if let Some((other, _)) = found.get(&id) {
            anyhow::bail!(
                "{}{} is in {} and in {}: remove one, or give the newer with --replace",
                row.key,
                if id.1 == 0 {
                    String::new()
                } else {
                    format!(" (training seed {})", id.1)
                },
                other.display(),
                path.display()
            );
        }
        found.insert(id, (path, row));
        Ok(())
    };
    for dir in dirs {
        if dir.is_file() {
            if is_table_file(dir, table) {
                for row in read_table(dir)? {
                    for run in row.runs() {
                        let mut run = run.clone();
                        run.replicates.clear();
                        add(dir.clone(), run)?;
                    }
                }
            }
            continue;
        }
        let table_dir = if dir.file_name().is_some_and(|n| n == table.as_str()) {
            dir.clone()
        } else {
            dir.join(table.as_str())
        };
        let Ok(entries) = std::fs::read_dir(&table_dir) else {
            continue;
        };
        for entry in entries {
            let path = entry
                .with_context(|| format!("listing {}", table_dir.display()))?
                .path()
                .join(ROW_FILE);
            if !path.exists() {
                continue;
            }
            let row = read_row(&path)?;
            add(path, row)?;
        }
    }
    Ok(found)
}

/// The rows of `table` found under `dirs`: each a `vril reproduce --out` directory, a
/// table's directory in it, or a table written by `vril reproduce report`
/// (`tableN.json`, read for table N only). Runs of one key with different training
/// seeds pool into one row; a key found twice with one seed is an error: which one to
/// keep is a person's choice.
pub fn collect(table: Table, dirs: &[PathBuf]) -> anyhow::Result<TableReport> {
    collect_replacing(table, dirs, &[])
}

/// [`collect`], with the rows found under `newer` (rows measured again, each with
/// every training seed it has there) in place of the rows of the same key under `dirs`.
pub fn collect_replacing(
    table: Table,
    dirs: &[PathBuf],
    newer: &[PathBuf],
) -> anyhow::Result<TableReport> {
    let mut found = gather(table, dirs)?;
    let newer = gather(table, newer)?;
    found.retain(|(key, _), _| !newer.keys().any(|(k, _)| k == key));
    found.extend(newer);
    // One recipe: a table does not mix rows learnt another way (a training seed is
    // another run of the same recipe).
    let same = |r: &Row| Recipe {
        train_seed: 0,
        ..r.recipe.learning()
    };
    let mut recipes = found.values().map(|(p, r)| (p, same(r)));
    if let Some((first_path, first)) = recipes.next()
        && let Some((path, _)) = recipes.find(|(_, r)| *r != first)
    {
        anyhow::bail!(
            "{} and {} were learnt with different recipes: one table, one recipe",
            first_path.display(),
            path.display()
        );
    }
    let mut by_key: BTreeMap<String, Vec<(PathBuf, Row)>> = BTreeMap::new();
    for ((key, _), run) in found {
        by_key.entry(key).or_default().push(run);
    }
    let mut rows = Vec::new();
    let mut missing = Vec::new();
    for plan in super::plans(table, &[]) {
        match by_key.remove(&plan.key) {
            Some(runs) => rows.push(pool(runs.into_iter().map(|(_, r)| r).collect())),
            None => missing.push(plan.key),
        }
    }
    // Rows of keys the paper's table lacks (a bad edit) are refused, not dropped.
    if let Some((key, runs)) = by_key.into_iter().next() {
        anyhow::bail!(
            "{} holds a row {key} that {} has no place for",
            runs.first()
                .map_or_else(String::new, |(p, _)| p.display().to_string()),
            table.as_str()
        );
    }
    Ok(TableReport {
        table,
        rows,
        missing,
    })
}

fn pct(v: f64) -> String {
    format!("{:.1} %", 100.0 * v)
}

impl TableReport {
    /// The JSON: an object keyed by each row's key (the task's kebab-case name in
    /// Table I), each row with its `success_rate`, commit, machine and command.
    pub fn json(&self) -> serde_json::Value {
        let rows: serde_json::Map<String, serde_json::Value> = self
            .rows
            .iter()
            .map(|r| (r.key.clone(), serde_json::to_value(r).unwrap_or_default()))
            .collect();
        serde_json::Value::Object(rows)
    }

    /// The readable table.
    pub fn text(&self) -> String {
        let mut s = format!("{}\n", self.table.title());
        // A pooled row's k/n and chosen steps are longer: the columns widen to them.
        let kn_w = self
            .rows
            .iter()
            .map(|r| r.k_of_n().len())
            .fold(7, usize::max);
        let step_w = self
            .rows
            .iter()
            .map(|r| r.chosen_steps().len())
            .fold(6, usize::max);
        let _ = writeln!(
            s,
            "{:<28} {:>kn_w$} {:>8} {:>15} {:>7} {:>11} {:>13} {:>11} {:>step_w$} {:>9}  failures",
            "row",
            "k/n",
            "success",
            "95% Wilson",
            "paper",
            "demos",
            "minutes",
            "length",
            "step",
            "train min"
        );
        for r in &self.rows {
            let _ = writeln!(
                s,
                "{:<28} {:>kn_w$} {:>8} {:>15} {:>7} {:>11} {:>13} {:>11} {:>step_w$} {:>9.1}  {}",
                r.label(),
                r.k_of_n(),
                pct(r.success_rate),
                format!(
                    "{:.1}-{:.1} %",
                    100.0 * r.wilson_95[0],
                    100.0 * r.wilson_95[1]
                ),
                pct(r.paper_rate),
                format!("{} ({})", r.demos, r.paper_demos),
                format!(
                    "{:.1} ({})",
                    r.demo_minutes,
                    r.paper_minutes.map_or("-".into(), |m| format!("{m:.1}"))
                ),
                format!(
                    "{:.0} ({})",
                    r.demo_mean_length_ticks,
                    r.paper_length_ticks.map_or("-".into(), |m| m.to_string())
                ),
                r.chosen_steps(),
                r.training_minutes(),
                r.failures()
            );
        }
        if !self.missing.is_empty() {
            let _ = writeln!(s, "not measured yet: {}", self.missing.join(", "));
        }
        s
    }

    /// The Markdown table, with each row's commit, machine and command under it.
    pub fn markdown(&self) -> String {
        let mut s = format!("## {}\n\n", self.table.title());
        s += "| row | vril k/n | vril success (95 % Wilson) | paper | demos (paper) | minutes (paper) | mean length at 10 Hz (paper) | chosen step | training min | test failures |\n";
        s += "|---|---|---|---|---|---|---|---|---|---|\n";
        for r in &self.rows {
            let _ = writeln!(
                s,
                "| {} | {} | {} ({:.1}-{:.1} %) | {} | {} ({}) | {:.1} ({}) | {:.0} ({}) | {} of {} | {:.1} | {} |",
                r.label(),
                r.k_of_n(),
                pct(r.success_rate),
                100.0 * r.wilson_95[0],
                100.0 * r.wilson_95[1],
                pct(r.paper_rate),
                r.demos,
                r.paper_demos,
                r.demo_minutes,
                r.paper_minutes.map_or("-".into(), |m| format!("{m:.1}")),
                r.demo_mean_length_ticks,
                r.paper_length_ticks.map_or("-".into(), |m| m.to_string()),
                r.chosen_steps(),
                r.recipe.steps,
                r.training_minutes(),
                r.failures()
            );
        }
        if !self.missing.is_empty() {
            let _ = writeln!(s, "\nNot measured yet: {}.", self.missing.join(", "));
        }
        if self.rows.iter().any(|r| !r.replicates.is_empty()) {
            s += "\nA row with several training runs (`--train-seed`) gives their test \
                  successes summed, each run's in brackets, and each run's chosen step; its \
                  training minutes are their mean.\n";
        }
        s += "\nEach row came from:\n\n";
        for r in self.rows.iter().flat_map(Row::runs) {
            let _ = writeln!(
                s,
                "- {}{}: `{}` at commit {} on {} ({} network, {} steps, {}, device {}, test seeds from {})",
                r.key,
                if r.recipe.train_seed == 0 {
                    String::new()
                } else {
                    format!(" (training seed {})", r.recipe.train_seed)
                },
                r.command,
                r.commit,
                r.machine.line(),
                r.recipe.network,
                r.recipe.steps,
                r.recipe.demonstrations(),
                r.recipe.device,
                r.recipe.test_first_seed
            );
        }
        s
    }

    /// Writes `tableN.json`, `tableN.md` and `tableN.png` into `dir`, each atomically.
    pub fn write(&self, dir: &Path) -> anyhow::Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let name = self.table.as_str();
        let json = serde_json::to_vec_pretty(&self.json())?;
        vril_learn::policy::write_atomically(&dir.join(format!("{name}.json")), &json)?;
        vril_learn::policy::write_atomically(
            &dir.join(format!("{name}.md")),
            self.markdown().as_bytes(),
        )?;
        super::figure::write(self, &dir.join(format!("{name}.png")))?;
        Ok(())
    }
}

/// Joins the rows of every table found under `dirs`, with the rows under `newer` in
/// place of the rows of the same key (a row measured again, say with a changed
/// demonstrator), and writes each table that has a row into `out`.
pub fn join(dirs: &[PathBuf], newer: &[PathBuf], out: &Path) -> anyhow::Result<Vec<TableReport>> {
    for file in dirs.iter().chain(newer).filter(|d| d.is_file()) {
        anyhow::ensure!(
            [Table::One, Table::Two, Table::Three]
                .into_iter()
                .any(|t| is_table_file(file, t)),
            "{} is neither a vril reproduce --out directory nor a table1/2/3.json it wrote",
            file.display()
        );
    }
    let mut tables = Vec::new();
    for table in [Table::One, Table::Two, Table::Three] {
        let t = collect_replacing(table, dirs, newer)?;
        if !t.rows.is_empty() {
            t.write(out)?;
            tables.push(t);
        }
    }
    anyhow::ensure!(
        !tables.is_empty(),
        "no row of vril reproduce under {}",
        dirs.iter()
            .chain(newer)
            .map(|d| d.display().to_string())
            .collect::<Vec<_>>()
            .join(", ")
    );
    Ok(tables)
}
