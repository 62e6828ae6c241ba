//! `vril reproduce`'s command line: the tables, the report and the flags every table
//! takes.

use anyhow::Context;

/// The tables and the report.
#[derive(clap::Subcommand)]
#[allow(missing_docs)] // the variants' fields: their flags are documented where they are declared
pub enum ReproduceCommand {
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
    /// Join the rows under one or more `--out` directories (or tables this command
    /// wrote) into the tables' files.
    Report {
        /// `vril reproduce --out` directories, or `tableN.json` files this command wrote.
        #[arg(required = true)]
        dirs: Vec<std::path::PathBuf>,
        /// Rows measured again (a directory or a tableN.json, repeatable): each replaces
        /// the row of the same key found in the inputs above.
        #[arg(long = "replace")]
        replace: Vec<std::path::PathBuf>,
        /// Write table1/2/3 .json, .md and .png here (default: the first directory).
        #[arg(long)]
        out: Option<std::path::PathBuf>,
        /// Print JSON instead of the readable tables.
        #[arg(long)]
        json: bool,
    },
}

/// The flags every table takes: where, the recipe, and how it runs.
#[derive(clap::Args)]
pub struct ReproduceArgs {
    /// Every row's work and the tables' files go under this directory.
    #[arg(long, default_value = "vril-reproduce")]
    pub out: std::path::PathBuf,
    /// The network configuration: small, small-full (small on the full 160x120 frame) or paper.
    #[arg(long, default_value = "small")]
    pub config: String,
    /// Compute device: flex (CPU), or wgpu in a build with `--features wgpu`.
    #[arg(long, default_value = "flex")]
    pub device: String,
    /// Episodes run at once (default: the number of cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Another set of test states: the evaluation's seeds start at SEED x 100000.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Seeds each row's network, its batches, the history noise and the validation
    /// split (the demonstrations and the test states keep theirs): another training
    /// run of the same recipe on the same data.
    #[arg(long, default_value_t = 0)]
    pub train_seed: u64,
    /// Training steps (the recipe's; change it for every row or for none).
    #[arg(long, default_value_t = super::TABLE_STEPS)]
    pub steps: u64,
    /// A snapshot every this many steps is a candidate (those from half the steps on).
    #[arg(long, default_value_t = super::TABLE_SELECT_EVERY)]
    pub select_every: u64,
    /// Closed-loop episodes per candidate, on train-split states no demonstration used.
    #[arg(long, default_value_t = 20)]
    pub select_episodes: u64,
    /// Test episodes per row (at least 50 for a reported table).
    #[arg(long, default_value_t = 50)]
    pub episodes: u64,
    /// At most this many demonstrations per row (a quick check; the table is the
    /// paper's numbers).
    #[arg(long)]
    pub max_demos: Option<u64>,
    /// The history noise spares the current gripper points `p_t`.
    #[arg(long)]
    pub history_noise_past_only: bool,
    /// The share of training samples whose past gripper points stand still at the
    /// current ones, as at an episode's first tick (0 to 1).
    #[arg(long, default_value_t = 0.0)]
    pub history_dropout: f64,
    /// The control loss weighs each dimension of (omega, v) by the inverse of its
    /// spread in the demonstrations (the paper's: m/s and rad/s as they are).
    #[arg(long)]
    pub scaled_control_loss: bool,
    /// Each training sample's frame moves by up to this many pixels of the network's
    /// input on each axis, the border repeating (0: none, the paper's).
    #[arg(long, default_value_t = 0, value_name = "PIXELS")]
    pub image_shift: usize,
    /// How the learning rate changes over each run: constant (the paper's) or cosine.
    #[arg(long, default_value = "constant")]
    pub lr_schedule: String,
    /// The control head also reads whether the gripper is closed.
    #[arg(long)]
    pub gripper_input: bool,
    /// The spatial soft-argmax's temperature is learned: one for all feature points
    /// (`one`, Levine et al. 2016; the flag alone) or one per point (`per-point`).
    #[arg(long, num_args = 0..=1, default_missing_value = "one", value_name = "ONE|PER-POINT")]
    pub learned_temperature: Option<String>,
    /// Only this row, by its key in the table's JSON (repeat the flag): its `row.json`
    /// only, not the table's files (`vril reproduce report` joins the rows). What a
    /// `--slurm` row job runs.
    #[arg(long = "row")]
    pub rows: Vec<String>,
    /// Submit the reproduction to Slurm instead of running it here: per unfinished row
    /// a demonstration job array and the row's job after it, and a report job after
    /// every row (`--dependency=afterok`); prints the job ids. Submitting again after a
    /// failure resumes. Scripts go under OUT/slurm/, logs beside each job's output.
    #[arg(long)]
    pub slurm: bool,
    /// The partition of every job (with --slurm; default: the cluster's).
    #[arg(long, requires = "slurm")]
    pub partition: Option<String>,
    /// Generic resources for the jobs that run the network, each row's training and
    /// its evaluation shards (with --slurm): e.g. `gpu:1`, with `--device wgpu`. The
    /// demonstration, row and report jobs ask for none.
    #[arg(long, requires = "slurm")]
    pub gres: Option<String>,
    /// Elements of each row's demonstration job array (with --slurm).
    #[arg(long, default_value_t = 4, requires = "slurm")]
    pub demo_shards: u64,
    /// Elements of each row's test-evaluation job array (with --slurm).
    #[arg(long, default_value_t = 4, requires = "slurm")]
    pub eval_shards: u64,
    /// Run each row's stages up to the choice of its policy only (demonstrations,
    /// training, the choice): what a --slurm row's training job runs before its test
    /// evaluation runs as an array.
    #[arg(long, conflicts_with = "slurm")]
    pub until_choice: bool,
    /// Print the job scripts and how they would be submitted; write and submit nothing
    /// (with --slurm).
    #[arg(long, requires = "slurm")]
    pub dry_run: bool,
    /// Print JSON instead of the readable table.
    #[arg(long)]
    pub json: bool,
}

/// The paper's result tables in simulation, one recipe for every task: each row is
/// the quickstart's pipeline (scripted demonstrations, training, snapshot choice,
/// test evaluation). Every stage resumes; finished rows are not run again.
#[derive(clap::Args)]
pub struct ReproduceCli {
    /// Which table, or the report.
    #[command(subcommand)]
    pub what: ReproduceCommand,
}

impl ReproduceCli {
    /// Runs the command.
    pub fn run(self) -> anyhow::Result<()> {
        match self {
            Self { what } => {
                let command = std::env::args().collect::<Vec<_>>().join(" ");
                let (table, tasks, common) = match what {
                    ReproduceCommand::Table1 { tasks, common } => {
                        let tasks = tasks
                            .iter()
                            .map(|t| t.parse::<vril_sim::tasks::TaskName>())
                            .collect::<Result<Vec<_>, _>>()?;
                        (super::Table::One, tasks, common)
                    }
                    ReproduceCommand::Table2 { common } => (super::Table::Two, vec![], common),
                    ReproduceCommand::Table3 { common } => (super::Table::Three, vec![], common),
                    ReproduceCommand::Report {
                        dirs,
                        replace,
                        out,
                        json,
                    } => {
                        let out = out.unwrap_or_else(|| dirs[0].clone());
                        let tables = super::report::join(&dirs, &replace, &out)?;
                        let text: String = tables.iter().map(|t| t.text() + "\n").collect();
                        let value: serde_json::Map<String, serde_json::Value> = tables
                            .iter()
                            .map(|t| (t.table.as_str().to_owned(), t.json()))
                            .collect();
                        crate::cli::print_result(json, &text, &value)?;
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
                let network = vril_learn::policy::NetworkConfig::named(&common.config)?;
                let mut recipe = super::Recipe::new(&common.config, &common.device);
                recipe.test_first_seed = common.seed * 100_000;
                recipe.steps = common.steps;
                recipe.train_seed = common.train_seed;
                recipe.select_every = common.select_every;
                recipe.select_episodes = common.select_episodes;
                recipe.eval_episodes = common.episodes;
                recipe.max_demos = common.max_demos;
                recipe.history_noise_past_only = common.history_noise_past_only;
                recipe.history_dropout = crate::cli::history_dropout(common.history_dropout)?;
                recipe.scaled_control_loss = common.scaled_control_loss;
                recipe.image_shift_px = crate::cli::image_shift(common.image_shift, &network)?;
                recipe.schedule = vril_learn::train::Schedule::parse(&common.lr_schedule)?;
                recipe.gripper_input = common.gripper_input;
                (recipe.learned_temperature, recipe.temperature_per_point) =
                    crate::cli::learned_temperature(common.learned_temperature.as_deref())?;
                if common.slurm {
                    for (flag, n) in [
                        ("--demo-shards", common.demo_shards),
                        ("--eval-shards", common.eval_shards),
                    ] {
                        if !(1..=10_000).contains(&n) {
                            anyhow::bail!("{flag} must be between 1 and 10000, got {n}");
                        }
                    }
                    let cwd = std::env::current_dir().context("the current directory")?;
                    let out = cwd.join(&common.out);
                    let which = super::Selection {
                        tasks: tasks.clone(),
                        rows: common.rows.clone(),
                    };
                    let plans = super::chosen_plans(table, &which)?;
                    let opts = super::slurm::SlurmOptions {
                        partition: common.partition.clone(),
                        gres: common.gres.clone(),
                        demo_shards: common.demo_shards,
                        eval_shards: common.eval_shards,
                        vril: std::env::current_exe().context("the path of this vril binary")?,
                        chdir: cwd,
                    };
                    let (jobs, finished) =
                        super::slurm::jobs(table, &plans, &out, &recipe, common.jobs, &opts);
                    let submitted = super::slurm::submit(&jobs, finished, common.dry_run)?;
                    let text = if common.dry_run {
                        super::slurm::dry_run_text(&jobs) + &submitted.report()
                    } else {
                        submitted.report()
                    };
                    crate::cli::print_result(common.json, &text, &submitted)?;
                    return Ok(());
                }
                let which = super::Selection {
                    tasks,
                    rows: common.rows.clone(),
                };
                if common.until_choice {
                    super::choose_rows(
                        table,
                        &which,
                        &common.out,
                        &recipe,
                        crate::cli::default_jobs(common.jobs)?,
                        !common.json,
                    )?;
                    return Ok(());
                }
                let t = super::reproduce(
                    table,
                    &which,
                    &common.out,
                    &recipe,
                    crate::cli::default_jobs(common.jobs)?,
                    &command,
                    !common.json,
                )?;
                crate::cli::print_result(common.json, &t.text(), &t.json())?;
            }
        }
        Ok(())
    }
}
