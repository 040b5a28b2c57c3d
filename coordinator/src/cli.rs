//! The coordinator's command line, turned into a [`RunConfig`].

use crate::checkpoint::Checkpoint;
use crate::run::{Evaluators, RunConfig};
use crate::verify::{VerifyConfig, VerifyError};
use clap::{Args, Parser, Subcommand};
use protocol::Job;
use std::path::PathBuf;
use std::time::Duration;
use worker::bus::BusArgs;
use worker::cli::WorkerArgs;

#[derive(Debug, Parser)]
#[command(
    about = "GGE cluster coordinator: evolves trigger networks, evaluating them on workers over Zenoh"
)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Replay a run's best individual and write the episode as CSV (time and the scene's sensors).
    Replay(ReplayArgs),
    /// Run the jobs of a comparison file over its seeds and tabulate their final fitness.
    Compare(CompareArgs),
    /// Measure dispatch: a short and a long job in process and through local workers, side by side.
    Bench(BenchArgs),
    /// Simulate one coordinator feeding 1 to thousands of slots: the real scheduler in virtual
    /// time, evaluation times from real evaluations of the job (deploy/SCALING.md).
    Scale(crate::scale::ScaleArgs),
    /// Write the report of an existing run or comparison directory again (report.html).
    Report(crate::rewrite_report::ReportArgs),
    /// Write a job's robot scene as a MuJoCo model (MJCF), with the job's physics step.
    ExportMjcf(crate::export_mjcf::ExportMjcfArgs),
    /// Run a Zenoh router for a lab (zenohd's configuration keys; no separate zenohd needed).
    Router(crate::router::RouterArgs),
    /// Plan a biped's gait from its description: key postures by inverse kinematics, a seeded
    /// search for plans that survive perturbation, and a job with their ranges (docs/gait-plan.md).
    GaitPlan(GaitPlanArgs),
    /// Serve evaluations as a worker (how the coordinator starts its local workers).
    #[command(hide = true)]
    Worker(WorkerArgs),
}

/// `coordinator replay`: a run's best individual, replayed.
#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    #[arg(long)]
    pub job: PathBuf,
    /// A run's `best.toml`; without it, a job whose network has no genes is replayed as it is
    /// (e.g. a robot holding its start pose), and `--out` is needed.
    #[arg(long, required_unless_present = "out")]
    pub best: Option<PathBuf>,
    /// Where to write the CSV (default: `replay.csv` beside `best.toml`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Control steps to replay (default: the phase's episode length, as evaluated).
    #[arg(long, conflicts_with = "seconds")]
    pub steps: Option<u32>,
    /// Seconds of simulated time to replay, e.g. longer than the champion was trained for.
    #[arg(long)]
    pub seconds: Option<f64>,
    /// Replay on this many held-out randomised trials of the job's `[trials]` (seeds
    /// evolution never used) instead: one row per trial into `--out` (default `trials.csv`
    /// beside `best.toml`), and a line that sums them up.
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub trials: Option<u32>,
    #[command(flatten)]
    pub pictures: crate::render::PictureArgs,
}

/// `coordinator gait-plan`: a biped job's ranges from a robot description.
#[derive(Debug, Clone, clap::Args)]
pub struct GaitPlanArgs {
    /// The robot description: our TOML, or a URDF (by its `.urdf` name).
    #[arg(long, default_value = "scenarios/robots/biped.toml")]
    pub robot: PathBuf,
    /// The job whose network the plan fills in: its direct leg actions with evolved targets,
    /// grouped by subnetwork and trigger into the six key postures.
    #[arg(long, default_value = "scenarios/biped.toml")]
    pub template: PathBuf,
    /// The feet, `LEFT,RIGHT` body names (default: the template's `[scene.gait] feet`).
    #[arg(long)]
    pub feet: Option<String>,
    /// Where to write the planned job (its robot is named relative to it).
    #[arg(long, required_unless_present = "list")]
    pub out: Option<PathBuf>,
    /// The planned job's name (default: `--out`'s file stem).
    #[arg(long)]
    pub name: Option<String>,
    /// Set one of the plan's numbers before the search, `NAME=VALUE` (repeatable; `--list` names them).
    #[arg(long = "set", value_name = "NAME=VALUE")]
    pub set: Vec<String>,
    /// Print the plan's numbers with what they are, and exit.
    #[arg(long)]
    pub list: bool,
    /// Simulated episodes the search may spend (0: write the given plan, unsearched).
    #[arg(long, default_value_t = 0)]
    pub budget: u32,
    /// Perturbed episodes per plan that walks as planned.
    #[arg(long, default_value_t = 4)]
    pub trials: u32,
    /// Each planned angle is perturbed by up to this many rad in a trial.
    #[arg(long, default_value_t = 0.01)]
    pub perturb: f64,
    /// A searched number is drawn as itself times 1 + spread·U(−1, 1).
    #[arg(long, default_value_t = 0.1)]
    pub spread: f64,
    /// The search's seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Footsteps a 20-s episode must take without falling to count as walking.
    #[arg(long, default_value_t = 4.0)]
    pub min_steps: f64,
    /// Half-width of each planned target's init interval (rad).
    #[arg(long, default_value_t = 0.01)]
    pub init_width: f64,
    /// Half-width of each planned target's feasible interval (rad), cut to the joint's stops:
    /// scenarios/biped.toml's 0.1 is 0.09 beyond the init interval.
    #[arg(long, default_value_t = 0.1)]
    pub feasible_width: f64,
    /// Threads for the simulations (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Also simulate the planned genome and the template's (each gene at its init middle) in
    /// every phase, and print the per-gene differences from the template.
    #[arg(long)]
    pub compare: bool,
}

#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// The comparison file, e.g. `scenarios/quadruped.compare.toml`.
    pub file: PathBuf,
    /// Where the runs and the table go (default: `runs/compare-<file>`). Running the same
    /// command again skips the runs that finished and continues the one that did not.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Override every job's generation budget (for a quick look; the table says so).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub generations: Option<u32>,
    /// Local workers are started once for the whole comparison.
    #[command(flatten)]
    pub eval: EvalArgs,
}

#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// The job with short evaluations.
    #[arg(long, default_value = "scenarios/pendulum-boxes-classic.toml")]
    pub short: PathBuf,
    /// Its generation budget (the job's own 100 take a fraction of a second in process).
    #[arg(long, default_value_t = 400)]
    pub short_generations: u32,
    /// The job with long evaluations.
    #[arg(long, default_value = "scenarios/pendulum-pid.toml")]
    pub long: PathBuf,
    /// Its generation budget (default: the job's).
    #[arg(long)]
    pub long_generations: Option<u32>,
    /// Local workers of the bus runs, one run per value (repeatable: `--workers 2 --workers 32`).
    #[arg(long, default_values_t = [2])]
    pub workers: Vec<usize>,
    /// Threads of the in-process runs.
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Where the runs go (default: `runs/bench`).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Args)]
pub struct RunArgs {
    /// The job file, e.g. `scenarios/pendulum-strategy.toml`.
    #[arg(long)]
    pub job: Option<PathBuf>,
    /// Continue the run in this run directory from its last checkpoint (after a crash or a kill).
    #[arg(long, conflicts_with_all = ["job", "seed", "generations", "out", "run_id"])]
    pub resume: Option<PathBuf>,
    /// Print the trigger-network layout and its genes, then exit.
    #[arg(long)]
    pub describe: bool,
    /// Override the job's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the job's generation budget (its phases keep their shares of it).
    #[arg(long)]
    pub generations: Option<u32>,
    /// The run directory (default: `runs/<job>-<run id>`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The run id that names this run's keys on the bus (default: time and process id).
    #[arg(long)]
    pub run_id: Option<String>,
    #[command(flatten)]
    pub eval: EvalArgs,
}

/// Where evaluations run, shared by a run and a comparison.
#[derive(Debug, Clone, Args)]
pub struct EvalArgs {
    /// Worker processes to start on this machine (default: 2 without `--connect`, else 0).
    #[arg(long)]
    pub local_workers: Option<usize>,
    /// Workers that must have joined before the first generation starts.
    #[arg(long, default_value_t = 1)]
    pub min_workers: usize,
    /// Evaluate on threads of this process, without Zenoh (for measurements).
    #[arg(long)]
    pub in_process: bool,
    /// Threads for `--in-process` (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Evaluation time-out in seconds until evaluation times have been measured.
    #[arg(long, default_value_t = 30.0)]
    pub eval_timeout: f64,
    /// No progress bar.
    #[arg(long)]
    pub no_progress: bool,
    /// Seconds between checkpoints while a generation runs on the bus (0: after every result).
    #[arg(long, default_value_t = crate::run::CHECKPOINT_EVERY.as_secs_f64())]
    pub checkpoint_every: f64,
    /// Seconds between rewrites of the run directory's report.html while the run goes (0: after
    /// every generation); the last is written at the end.
    #[arg(long, default_value_t = crate::run::REPORT_EVERY.as_secs_f64())]
    pub report_every: f64,
    /// Share of a verified worker's results repeated on another worker and compared bit for
    /// bit (workers this coordinator did not start are on probation first); 0 trusts every
    /// worker.
    #[arg(long, value_name = "FRACTION", default_value_t = VerifyConfig::DEFAULT_FRACTION)]
    pub verify: f64,
    /// Results of a new worker, each repeated elsewhere, that must match before it is sampled
    /// at `--verify` only.
    #[arg(long, value_name = "N", default_value_t = VerifyConfig::DEFAULT_PROBATION)]
    pub probation: u32,
    #[command(flatten)]
    pub bus: BusArgs,
}

#[derive(Debug, thiserror::Error)]
pub enum CliError {
    #[error("--job (or --resume) is required")]
    NoJob,
    #[error(transparent)]
    Checkpoint(#[from] crate::checkpoint::CheckpointError),
    #[error(transparent)]
    Job(#[from] protocol::JobError),
    #[error(transparent)]
    Bus(#[from] worker::bus::BusConfigError),
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("--eval-timeout must be a positive number of seconds, found {0}")]
    Timeout(f64),
    #[error("--checkpoint-every must be a number of seconds >= 0, found {0}")]
    CheckpointEvery(f64),
    #[error("--report-every must be a number of seconds >= 0, found {0}")]
    ReportEvery(f64),
    #[error(transparent)]
    Verify(#[from] VerifyError),
}

fn default_run_id() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    format!("{secs}-{:x}", std::process::id())
}

impl RunArgs {
    /// The job to run, and the checkpoint to continue from with `--resume`.
    pub fn load_job(&self) -> Result<(Job, Option<Box<Checkpoint>>), CliError> {
        if let Some(dir) = &self.resume {
            let checkpoint = Checkpoint::load(dir)?;
            return Ok((checkpoint.job()?, Some(Box::new(checkpoint))));
        }
        Ok((Job::load(self.job.as_ref().ok_or(CliError::NoJob)?)?, None))
    }

    pub fn into_config(
        mut self,
        job: Job,
        resume: Option<Box<Checkpoint>>,
    ) -> Result<RunConfig, CliError> {
        if !(self.eval.eval_timeout.is_finite() && self.eval.eval_timeout > 0.0) {
            return Err(CliError::Timeout(self.eval.eval_timeout));
        }
        let job = match self.generations.filter(|_| resume.is_none()) {
            Some(g) => job.with_generations(g)?,
            None => job,
        };
        let run_id = match &resume {
            Some(c) => c.run_id.clone(),
            None => self.run_id.take().unwrap_or_else(default_run_id),
        };
        let run_dir = match (self.resume.take(), self.out.take()) {
            (Some(dir), _) | (None, Some(dir)) => dir,
            (None, None) => PathBuf::from("runs").join(format!("{}-{run_id}", job.name())),
        };
        let seed = resume
            .as_ref()
            .map_or(self.seed.unwrap_or(job.seed()), |c| c.seed);
        let evaluators = if self.eval.in_process {
            let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
            Evaluators::InProcess {
                threads: self.eval.threads.unwrap_or(cores),
            }
        } else {
            let local = self
                .eval
                .local_workers
                .unwrap_or(if self.eval.bus.connect.is_empty() {
                    2
                } else {
                    0
                });
            if self.eval.bus.connect.is_empty() && self.eval.bus.listen.is_empty() {
                // The session binds a port the OS picks; local workers are told which.
                self.eval.bus.listen.push("tcp/127.0.0.1:0".into());
            }
            // Local workers connect to where the coordinator listens (on loopback), or where it connects.
            let endpoint = match self.eval.bus.listen.first() {
                Some(l) => l.replace("0.0.0.0", "127.0.0.1").replace("[::]", "[::1]"),
                None => self.eval.bus.connect[0].clone(),
            };
            let verify = VerifyConfig {
                fraction: self.eval.verify,
                probation: self.eval.probation,
            };
            verify.validate()?;
            Evaluators::Bus {
                verify,
                bus: Box::new(self.eval.bus.to_config()?),
                local,
                exe: std::env::current_exe()?,
                endpoint,
                min_workers: self.eval.min_workers.max(1),
                trusted: Vec::new(),
                credentials: self.eval.bus.credentials.clone(),
                initial_lease: Duration::from_secs_f64(self.eval.eval_timeout),
            }
        };
        Ok(RunConfig {
            seed,
            job,
            run_id,
            run_dir,
            evaluators,
            progress: !self.eval.no_progress,
            lines: true,
            resume,
            checkpoint_every: Duration::try_from_secs_f64(self.eval.checkpoint_every)
                .map_err(|_| CliError::CheckpointEvery(self.eval.checkpoint_every))?,
            report_every: Duration::try_from_secs_f64(self.eval.report_every)
                .map_err(|_| CliError::ReportEvery(self.eval.report_every))?,
        })
    }
}
