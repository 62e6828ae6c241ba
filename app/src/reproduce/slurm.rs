//! `vril reproduce ... --slurm`: a whole reproduction as Slurm jobs, with the
//! dependencies between its stages given to Slurm (`--dependency=afterok`, and
//! `--kill-on-invalid-dep=yes`: a job whose dependency failed or was cancelled is
//! cancelled too). For every row not finished yet:
//!
//! 1. `demo-KEY`, a demonstration job array (`vril demo --shard slurm`, one directory per
//!    shard under the row's `demo-shards/`), unless the row's demonstrations are
//!    recorded already;
//! 2. `choose-KEY`, after it: `vril dataset merge` of the shards into the row's `demos/`
//!    (the dataset one machine records), then the row's stages up to the choice of its
//!    policy (`vril reproduce TABLE --row KEY --until-choice`: what the shards left
//!    untried is recorded, the network trained, the snapshot chosen into `model/`);
//! 3. `eval-KEY`, an array after it: the test evaluation of `model/` in shards (`vril eval
//!    --shard slurm`, reports under `eval-shards/`);
//! 4. `row-KEY`, after the array: `vril eval merge` of the shards' reports into the
//!    row's `report.json` (the report one machine's evaluation writes), then the row
//!    itself (`vril reproduce TABLE --row KEY`), which finds every stage done and writes
//!    `row.json`;
//!
//! and one `report` job after every row's (`vril reproduce report`) that writes the
//! tables. Every job's script is written under `OUT/slurm/` and its log beside its
//! output (`ROW/slurm-demo-K.log`, `ROW/slurm-choose.log`, `ROW/slurm-eval-K.log`,
//! `ROW/slurm-row.log`, `OUT/slurm-report.log`). A second submission after a failure
//! resumes: finished rows get no job, a row whose demonstrations are recorded gets no
//! demonstration array, and every job resumes its own stage. A job that fails or is
//! cancelled leaves nothing a later stage reads as whole: episodes, snapshots and reports
//! are written aside and renamed when finished.

use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::Serialize;

use super::{Plan, ROW_FILE, Recipe, Table, row_demos, row_dir};

/// How the jobs are submitted.
#[derive(Clone, Debug)]
pub struct SlurmOptions {
    /// `--partition`, when given.
    pub partition: Option<String>,
    /// `--gres` of the jobs that run the network (each row's training and choice, and
    /// its evaluation shards), when given: `gpu:1` with `--device wgpu`.
    pub gres: Option<String>,
    /// Elements of each row's demonstration array.
    pub demo_shards: u64,
    /// Elements of each row's test-evaluation array.
    pub eval_shards: u64,
    /// The `vril` binary the jobs run (an absolute path every node can read).
    pub vril: PathBuf,
    /// The directory the jobs run in.
    pub chdir: PathBuf,
}

/// One job of the reproduction.
#[derive(Clone, Debug, Serialize)]
pub struct Job {
    /// Its name (`demo-KEY`, `row-KEY`, `report`).
    pub name: String,
    /// Its batch script.
    pub script: String,
    /// The jobs (by their index in the list) it runs after, all of them successful.
    pub after: Vec<usize>,
    /// Where its script is written.
    pub path: PathBuf,
    /// Where its log goes (`%a`: the array element).
    pub log: PathBuf,
}

/// What a submission did.
#[derive(Clone, Debug, Serialize)]
pub struct Submitted {
    /// Each job's name and Slurm job id (`None` in a dry run).
    pub jobs: Vec<(String, Option<String>)>,
    /// Rows finished before, given no job.
    pub finished_rows: Vec<String>,
}

impl Submitted {
    /// A readable account.
    pub fn report(&self) -> String {
        let mut s = String::new();
        for (name, id) in &self.jobs {
            s += &format!("{name:<36} {}\n", id.as_deref().unwrap_or("(dry run)"));
        }
        if !self.finished_rows.is_empty() {
            s += &format!(
                "finished before, no job: {}\n",
                self.finished_rows.join(", ")
            );
        }
        s
    }
}

/// A word for the shell: quoted unless it is plainly safe.
fn sh(word: &str) -> String {
    let safe = !word.is_empty()
        && word
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_./=:,+%@".contains(c));
    if safe {
        word.to_owned()
    } else {
        format!("'{}'", word.replace('\'', "'\\''"))
    }
}

fn line(words: &[String]) -> String {
    words.iter().map(|w| sh(w)).collect::<Vec<_>>().join(" ")
}

/// A job script's first lines. `network`: the job runs the network, so it asks for
/// `opts.gres`.
fn header(
    name: &str,
    log: &Path,
    array: Option<u64>,
    network: bool,
    opts: &SlurmOptions,
) -> String {
    let mut s = format!(
        "#!/bin/bash\n#SBATCH --job-name=vril-{name}\n#SBATCH --chdir={}\n#SBATCH --output={}\n",
        sh(&opts.chdir.display().to_string()),
        sh(&log.display().to_string())
    );
    if let Some(n) = array {
        s += &format!("#SBATCH --array=0-{}\n", n.saturating_sub(1));
    }
    if let Some(p) = &opts.partition {
        s += &format!("#SBATCH --partition={}\n", sh(p));
    }
    if let (true, Some(g)) = (network, &opts.gres) {
        s += &format!("#SBATCH --gres={}\n", sh(g));
    }
    s + "set -euo pipefail\n"
}

/// Whether the row's demonstrations are all recorded: its dataset holds `demos`
/// successes.
fn demos_recorded(row: &Path, demos: u64) -> bool {
    vril_learn::dataset::Manifest::read(&row.join("demos"))
        .map(|m| m.episodes.iter().filter(|e| e.success).count() as u64 >= demos)
        .unwrap_or(false)
}

/// The jobs of a reproduction of `plans` of `table` under `out` (absolute) with `recipe`,
/// and the rows finished before (no job). `jobs` is passed on as `--jobs` when given.
pub fn jobs(
    table: Table,
    plans: &[Plan],
    out: &Path,
    recipe: &Recipe,
    jobs_per_row: Option<usize>,
    opts: &SlurmOptions,
) -> (Vec<Job>, Vec<String>) {
    let vril = opts.vril.display().to_string();
    let scripts = out.join("slurm");
    let mut list: Vec<Job> = Vec::new();
    let mut finished = Vec::new();
    let mut rows = Vec::new();
    for plan in plans {
        let row = row_dir(out, plan, recipe);
        let name = super::run_name(plan, recipe);
        if row.join(ROW_FILE).exists() {
            finished.push(name);
            continue;
        }
        // One stage's job: its name, script path and log follow the stage and the row.
        let job = |stage: &str, log: PathBuf, array: Option<u64>, body: String, after| Job {
            name: format!("{stage}-{name}"),
            script: header(
                &format!("{stage}-{name}"),
                &log,
                array,
                matches!(stage, "choose" | "eval"),
                opts,
            ) + &body,
            after,
            path: scripts.join(format!("{name}-{stage}.sh")),
            log,
        };
        let demos = row_demos(plan, recipe);
        let shards = opts.demo_shards.max(1);
        let shard_dirs: Vec<String> = (0..shards)
            .map(|k| {
                row.join("demo-shards")
                    .join(format!("shard-{k}"))
                    .display()
                    .to_string()
            })
            .collect();
        let mut after = Vec::new();
        if !demos_recorded(&row, demos) {
            let mut words: Vec<String> = [
                vril.as_str(),
                "demo",
                "--task",
                plan.task.as_str(),
                "--split",
                "train",
                "--seed",
                "0",
                "--episodes",
            ]
            .map(str::to_owned)
            .to_vec();
            words.push(demos.to_string());
            // The recipe's demonstrations: disturbed as the row's own run would record them.
            words.extend([
                "--disturbance".to_owned(),
                recipe.demo_disturbance_m.to_string(),
                "--disturbance-scope".to_owned(),
                recipe.demo_disturbance_scope.name().to_owned(),
            ]);
            words.extend(["--jobs", "1", "--shard", "slurm", "--out"].map(str::to_owned));
            let out_dir = row.join("demo-shards").display().to_string();
            let body = format!(
                "exec {} {}/shard-\"$SLURM_ARRAY_TASK_ID\"\n",
                line(&words),
                sh(&out_dir)
            );
            list.push(job(
                "demo",
                row.join("slurm-demo-%a.log"),
                Some(shards),
                body,
                vec![],
            ));
            after.push(list.len() - 1);
        }
        // The training and the choice of the policy, after the demonstrations.
        let mut script = String::new();
        if !after.is_empty() {
            let mut merge = vec![
                vril.clone(),
                "dataset".into(),
                "merge".into(),
                "--out".into(),
                row.join("demos").display().to_string(),
            ];
            merge.extend(shard_dirs);
            script += &format!("{}\n", line(&merge));
        }
        let reproduce = |extra: &[&str]| {
            let mut words = vec![
                vril.clone(),
                "reproduce".into(),
                table.as_str().into(),
                "--row".into(),
                plan.key.clone(),
                "--out".into(),
                out.display().to_string(),
            ];
            words.extend(extra.iter().map(|w| (*w).to_owned()));
            words.extend(recipe.cli_args());
            if let Some(j) = jobs_per_row {
                words.extend(["--jobs".to_owned(), j.to_string()]);
            }
            words
        };
        script += &format!("exec {}\n", line(&reproduce(&["--until-choice"])));
        list.push(job(
            "choose",
            row.join("slurm-choose.log"),
            None,
            script,
            after,
        ));
        let choose = list.len() - 1;
        // The test evaluation of the chosen policy, as an array of shards.
        let evals = opts.eval_shards.max(1);
        let reports = row.join("eval-shards");
        let model = row.join("model").display().to_string();
        let mut words = vec![
            vril.clone(),
            "eval".into(),
            "--model".into(),
            model,
            "--task".into(),
            plan.task.as_str().into(),
            "--split".into(),
            "test".into(),
            "--seed".into(),
            recipe.test_first_seed.to_string(),
            "--episodes".into(),
            recipe.eval_episodes.to_string(),
            "--device".into(),
            recipe.device.clone(),
            "--shard".into(),
            "slurm".into(),
        ];
        if let Some(j) = jobs_per_row {
            words.extend(["--jobs".to_owned(), j.to_string()]);
        }
        words.extend(["--resume".to_owned(), "--report".to_owned()]);
        let body = format!(
            "mkdir -p {dir}\nexec {} {dir}/r-\"$SLURM_ARRAY_TASK_ID\".json\n",
            line(&words),
            dir = sh(&reports.display().to_string())
        );
        list.push(job(
            "eval",
            row.join("slurm-eval-%a.log"),
            Some(evals),
            body,
            vec![choose],
        ));
        let eval = list.len() - 1;
        // The row: the shards' reports merged into the quickstart's, then its row.json.
        let mut merge = vec![
            vril.clone(),
            "eval".into(),
            "merge".into(),
            "--report".into(),
        ];
        merge.push(row.join("report.json").display().to_string());
        merge.extend((0..evals).map(|k| reports.join(format!("r-{k}.json")).display().to_string()));
        let script = format!("{}\nexec {}\n", line(&merge), line(&reproduce(&[])));
        list.push(job(
            "row",
            row.join("slurm-row.log"),
            None,
            script,
            vec![eval],
        ));
        rows.push(list.len() - 1);
    }
    let log = out.join("slurm-report.log");
    let script = header("report", &log, None, false, opts)
        + &format!(
            "exec {}\n",
            line(&[
                vril,
                "reproduce".into(),
                "report".into(),
                out.display().to_string()
            ])
        );
    list.push(Job {
        name: "report".into(),
        script,
        after: rows,
        path: scripts.join("report.sh"),
        log,
    });
    (list, finished)
}

/// Writes every job's script and submits it with `sbatch`, each after the jobs it
/// depends on; with `dry_run`, writes and submits nothing.
pub fn submit(
    list: &[Job],
    finished_rows: Vec<String>,
    dry_run: bool,
) -> anyhow::Result<Submitted> {
    let mut ids: Vec<Option<String>> = Vec::new();
    for job in list {
        if dry_run {
            ids.push(None);
            continue;
        }
        // Slurm opens the log before the job starts: its directory must exist.
        for dir in [job.path.parent(), job.log.parent()].into_iter().flatten() {
            std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        }
        vril_learn::policy::write_atomically(&job.path, job.script.as_bytes())
            .with_context(|| format!("writing {}", job.path.display()))?;
        let mut cmd = std::process::Command::new("sbatch");
        // A job whose dependency failed or was cancelled is cancelled too, not left
        // pending for ever: the report job never runs on a part of the table.
        cmd.args(["--parsable", "--kill-on-invalid-dep=yes"]);
        let deps: Vec<String> = job
            .after
            .iter()
            .filter_map(|&i| ids.get(i).cloned().flatten())
            .collect();
        if !deps.is_empty() {
            cmd.arg(format!("--dependency=afterok:{}", deps.join(":")));
        }
        cmd.arg(&job.path);
        let out = cmd.output().context(
            "running sbatch (is Slurm's client installed and SLURM_CONF or /etc/slurm set up?)",
        )?;
        if !out.status.success() {
            anyhow::bail!(
                "sbatch refused {} ({}): {}",
                job.name,
                job.path.display(),
                String::from_utf8_lossy(&out.stderr).trim()
            );
        }
        let text = String::from_utf8_lossy(&out.stdout);
        let id = text.trim().split(';').next().unwrap_or_default().to_owned();
        if id.is_empty() {
            anyhow::bail!("sbatch gave no job id for {}", job.name);
        }
        ids.push(Some(id));
    }
    Ok(Submitted {
        jobs: list.iter().map(|j| j.name.clone()).zip(ids).collect(),
        finished_rows,
    })
}

/// The dry run's text: each script, and the `sbatch` line that submits it after its
/// dependencies (`$ID_OF_name` standing for their ids).
pub fn dry_run_text(list: &[Job]) -> String {
    let mut s = String::new();
    for job in list {
        let deps: Vec<String> = job
            .after
            .iter()
            .filter_map(|&i| list.get(i))
            .map(|d| format!("$ID_OF_{}", d.name.replace('-', "_")))
            .collect();
        s += &format!("# {} ({})\n", job.name, job.path.display());
        s += &job.script;
        s += &format!(
            "# submitted as: ID_OF_{}=$(sbatch --parsable --kill-on-invalid-dep=yes{} {})\n\n",
            job.name.replace('-', "_"),
            if deps.is_empty() {
                String::new()
            } else {
                format!(" --dependency=afterok:{}", deps.join(":"))
            },
            job.path.display()
        );
    }
    s
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // tests: a failed unwrap is a failed test
    use super::*;

    #[test]
    fn each_row_runs_after_its_demonstrations_and_the_report_after_every_row() {
        let out = std::env::temp_dir().join(format!("vril-slurm-plan-{}", std::process::id()));
        let plans = super::super::plans(
            Table::One,
            &[
                vril_sim::tasks::TaskName::Reaching,
                vril_sim::tasks::TaskName::Cloth,
            ],
        );
        let mut recipe = Recipe::new("small", "flex");
        recipe.demo_disturbance_m = 0.01;
        recipe.demo_disturbance_scope = vril_sim::operator::DisturbanceScope::FreeSpace;
        let opts = SlurmOptions {
            partition: Some("debug".into()),
            gres: Some("gpu:1".into()),
            demo_shards: 4,
            eval_shards: 2,
            vril: "/opt/vril/bin/vril".into(),
            chdir: "/work/x y".into(),
        };
        let (list, finished) = jobs(Table::One, &plans, &out, &recipe, None, &opts);
        assert!(finished.is_empty());
        let names: Vec<&str> = list.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "demo-reaching",
                "choose-reaching",
                "eval-reaching",
                "row-reaching",
                "demo-cloth",
                "choose-cloth",
                "eval-cloth",
                "row-cloth",
                "report"
            ]
        );
        let after: Vec<&[usize]> = list.iter().map(|j| j.after.as_slice()).collect();
        assert_eq!(
            after,
            [&[][..], &[0], &[1], &[2], &[], &[4], &[5], &[6], &[3, 7]]
        );
        let demo = &list[0].script;
        assert!(demo.contains("#SBATCH --array=0-3"), "{demo}");
        assert!(demo.contains("--episodes 200"), "{demo}");
        assert!(demo.contains("--shard slurm"), "{demo}");
        // The demonstrations the row's recipe records: disturbed, in free space.
        assert!(
            demo.contains("--disturbance 0.01 --disturbance-scope free-space"),
            "{demo}"
        );
        assert!(demo.contains("#SBATCH --partition=debug"), "{demo}");
        assert!(demo.contains("#SBATCH --chdir='/work/x y'"), "{demo}");
        assert!(demo.contains("slurm-demo-%a.log"), "{demo}");
        assert!(!demo.contains("--gres"), "{demo}");
        assert!(list[1].script.contains("#SBATCH --gres=gpu:1"));
        assert!(list[2].script.contains("#SBATCH --gres=gpu:1"));
        assert!(!list[3].script.contains("--gres") && !list[8].script.contains("--gres"));
        assert!(
            list[2].script.contains("--resume --report"),
            "{}",
            list[2].script
        );
        let choose = &list[1].script;
        assert!(choose.contains("dataset merge --out"), "{choose}");
        assert!(choose.contains("shard-3"), "{choose}");
        assert!(
            choose.contains("reproduce table1 --row reaching") && choose.contains("--until-choice"),
            "{choose}"
        );
        assert!(choose.contains("--steps 2000") && choose.contains("--lr-schedule constant"));
        let eval = &list[2].script;
        assert!(eval.contains("#SBATCH --array=0-1"), "{eval}");
        assert!(
            eval.contains("eval --model")
                && eval
                    .contains("reaching/model --task reaching --split test --seed 0 --episodes 50"),
            "{eval}"
        );
        let row = &list[3].script;
        assert!(
            row.contains("eval merge --report") && row.contains("r-1.json"),
            "{row}"
        );
        assert!(!row.contains("--until-choice"), "{row}");
        let text = dry_run_text(&list);
        assert!(
            text.contains("--dependency=afterok:$ID_OF_row_reaching:$ID_OF_row_cloth"),
            "{text}"
        );
    }
}
