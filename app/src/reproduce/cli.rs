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
    /// Each row's policy is an exponential moving average of its trained weights with
    /// this decay per step (0: the trained weights themselves, the paper's).
    #[arg(long, default_value_t = 0.0)]
    pub ema_decay: f64,
    /// Each row's scripted demonstrations are disturbed off their path by this much
    /// (m, standard deviation per axis, drifting over about 0.5 s) and record the
    /// controls that lead back (DART, Laskey et al. 2017; 0: undisturbed, the tables'
    /// recipe before it).
    #[arg(long, default_value_t = super::TABLE_DEMO_DISTURBANCE_M, value_name = "METRES")]
    pub demo_disturbance: f64,
    /// Which moves the disturbance acts on: free-space (the tables': it dies out on a
    /// grasp's last centimetres, a slide or an insertion, and on holds) or everywhere.
    #[arg(
        long,
        default_value = super::TABLE_DEMO_DISTURBANCE_SCOPE.name(),
        value_name = "FREE-SPACE|EVERYWHERE"
    )]
    pub demo_disturbance_scope: String,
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

impl ReproduceArgs {
    /// The recipe these flags give, each flag checked against its range (naming it).
    pub fn recipe(&self) -> anyhow::Result<super::Recipe> {
        if !(0..=10_000).contains(&self.seed) {
            anyhow::bail!("--seed must be between 0 and 10000, got {}", self.seed);
        }
        if !(1..=10_000_000).contains(&self.steps)
            || self.select_every == 0
            || !(1..=100_000).contains(&self.select_episodes)
            || !(1..=100_000).contains(&self.episodes)
            || self.max_demos == Some(0)
        {
            anyhow::bail!(
                "--steps, --select-every, --select-episodes, --episodes and --max-demos must be at least 1"
            );
        }
        let network = vril_learn::policy::NetworkConfig::named(&self.config)?;
        let mut recipe = super::Recipe::new(&self.config, &self.device);
        recipe.test_first_seed = self.seed * 100_000;
        recipe.steps = self.steps;
        recipe.train_seed = self.train_seed;
        recipe.select_every = self.select_every;
        recipe.select_episodes = self.select_episodes;
        recipe.eval_episodes = self.episodes;
        recipe.max_demos = self.max_demos;
        recipe.history_noise_past_only = self.history_noise_past_only;
        recipe.history_dropout = crate::cli::history_dropout(self.history_dropout)?;
        recipe.scaled_control_loss = self.scaled_control_loss;
        recipe.image_shift_px = crate::cli::image_shift(self.image_shift, &network)?;
        crate::cli::check_average_and_noise(self.ema_decay, recipe.history_noise_m)?;
        recipe.ema_decay = self.ema_decay;
        if !(0.0..=vril_sim::operator::MAX_DISTURBANCE_M).contains(&self.demo_disturbance) {
            anyhow::bail!(
                "--demo-disturbance must be between 0 and {} m, got {}",
                vril_sim::operator::MAX_DISTURBANCE_M,
                self.demo_disturbance
            );
        }
        recipe.demo_disturbance_m = self.demo_disturbance;
        recipe.demo_disturbance_scope =
            vril_sim::operator::DisturbanceScope::parse(&self.demo_disturbance_scope)?;
        recipe.schedule = vril_learn::train::Schedule::parse(&self.lr_schedule)?;
        recipe.gripper_input = self.gripper_input;
        (recipe.learned_temperature, recipe.temperature_per_point) =
            crate::cli::learned_temperature(self.learned_temperature.as_deref())?;
        Ok(recipe)
    }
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
                let recipe = common.recipe()?;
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

#[cfg(test)]
mod tests {
    use clap::Parser;

    #[derive(clap::Parser)]
    struct Cli {
        #[command(subcommand)]
        what: super::ReproduceCommand,
    }

    /// What a Slurm job runs is the recipe as flags (`Recipe::cli_args`): read back, they
    /// must give the recipe they came from, or the jobs train another recipe.
    #[test]
    fn a_recipe_passed_on_as_flags_reads_back_as_the_same_recipe() {
        let mut r = crate::reproduce::Recipe::new("small", "flex");
        r.steps = 1234;
        r.select_every = 100;
        r.select_episodes = 7;
        r.eval_episodes = 60;
        r.test_first_seed = 300_000;
        r.train_seed = 2;
        r.max_demos = Some(9);
        r.history_noise_past_only = true;
        r.history_dropout = 0.25;
        r.scaled_control_loss = true;
        r.image_shift_px = 2;
        r.ema_decay = 0.999;
        r.demo_disturbance_m = 0.01;
        r.demo_disturbance_scope = vril_sim::operator::DisturbanceScope::FreeSpace;
        r.schedule = vril_learn::train::Schedule::Cosine;
        r.gripper_input = true;
        r.learned_temperature = true;
        r.temperature_per_point = true;
        // Every field, so that a new one cannot be left out of this test (or of the flags)
        // without the compiler saying so; the history noise is the quickstart's, no flag.
        let crate::reproduce::Recipe {
            network: _,
            device: _,
            steps: _,
            select_every: _,
            select_episodes: _,
            eval_episodes: _,
            history_noise_m: _,
            history_noise_past_only: _,
            history_dropout: _,
            scaled_control_loss: _,
            image_shift_px: _,
            ema_decay: _,
            demo_disturbance_m: _,
            demo_disturbance_scope: _,
            gripper_input: _,
            learned_temperature: _,
            temperature_per_point: _,
            schedule: _,
            train_seed: _,
            test_first_seed: _,
            max_demos: _,
        } = &r;
        let args = ["vril", "table3"]
            .into_iter()
            .map(String::from)
            .chain(r.cli_args());
        let parsed = Cli::try_parse_from(args).expect("the recipe's flags parse");
        let super::ReproduceCommand::Table3 { common } = parsed.what else {
            panic!("parsed as another command");
        };
        assert_eq!(common.recipe().expect("a valid recipe"), r);
        let parsed = Cli::try_parse_from(["vril", "table3", "--ema-decay", "1.5"]).expect("parses");
        let super::ReproduceCommand::Table3 { common } = parsed.what else {
            panic!("parsed as another command");
        };
        let err = common.recipe().expect_err("a decay out of range");
        assert_eq!(err.to_string(), "--ema-decay must be in [0, 1), got 1.5");
    }

    fn table1_recipe(flags: &[&str]) -> crate::reproduce::Recipe {
        let args = ["vril", "table1"].iter().chain(flags);
        let parsed = Cli::try_parse_from(args).expect("the flags parse");
        let super::ReproduceCommand::Table1 { common, .. } = parsed.what else {
            panic!("parsed as another command");
        };
        common.recipe().expect("a valid recipe")
    }

    /// The tables' demonstrations are disturbed in free space unless a flag says
    /// otherwise, and an undisturbed recipe handed on as flags stays undisturbed.
    #[test]
    fn the_tables_disturb_their_demonstrations_in_free_space_unless_told_not_to() {
        let r = table1_recipe(&[]);
        assert_eq!(
            r.demo_disturbance_m,
            crate::reproduce::TABLE_DEMO_DISTURBANCE_M
        );
        assert_eq!(r.demo_disturbance_m, 0.01);
        assert_eq!(
            r.demo_disturbance_scope,
            vril_sim::operator::DisturbanceScope::FreeSpace
        );
        let mut undisturbed = r.clone();
        undisturbed.demo_disturbance_m = 0.0;
        undisturbed.demo_disturbance_scope = vril_sim::operator::DisturbanceScope::Everywhere;
        let flags = undisturbed.cli_args();
        let flags: Vec<&str> = flags.iter().map(String::as_str).collect();
        assert_eq!(table1_recipe(&flags), undisturbed);
        assert_eq!(
            table1_recipe(&["--demo-disturbance", "0"]).demo_disturbance_m,
            0.0
        );
    }
}
