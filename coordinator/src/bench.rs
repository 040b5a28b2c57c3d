//! `coordinator bench`: one short and one long job, in process and through local workers, side
//! by side: evaluations per second, the coordinator's CPU per evaluation, the bus's overhead.

use crate::cli::BenchArgs;
use crate::run::{Evaluators, RunConfig, RunError, Summary};
use crate::scheduler::Counters;
use protocol::{Job, JobError};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Duration;
use tokio_util::sync::CancellationToken;
use tracing::info;
use worker::bus::{BusArgs, BusConfigError};

#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    #[error(transparent)]
    Job(#[from] JobError),
    #[error(transparent)]
    Bus(#[from] BusConfigError),
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("job {job} on {evaluators}: {error}")]
    Run {
        job: String,
        evaluators: String,
        error: RunError,
    },
}

/// One measured run.
#[derive(Debug, Clone)]
pub struct Measured {
    pub job: String,
    /// `in-process ×T` or `N workers`.
    pub evaluators: String,
    pub workers: usize,
    pub evaluations: u64,
    pub wall: Duration,
    /// CPU time of this process (the coordinator; local workers are other processes).
    pub cpu: Duration,
    pub dispatch: Counters,
}

impl Measured {
    fn per_second(&self) -> f64 {
        self.evaluations as f64 / self.wall.as_secs_f64().max(1e-9)
    }

    fn cpu_per_eval(&self) -> Duration {
        self.cpu / self.evaluations.max(1) as u32
    }
}

/// CPU time this process has used, user and system.
fn process_cpu() -> Duration {
    // SAFETY: getrusage only writes the struct it is given.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut usage) };
    let tv = |t: libc::timeval| Duration::new(t.tv_sec as u64, t.tv_usec as u32 * 1000);
    tv(usage.ru_utime) + tv(usage.ru_stime)
}

fn load(path: &Path, generations: Option<u32>) -> Result<Job, BenchError> {
    let job = Job::load(path)?;
    Ok(match generations {
        Some(g) => job.with_generations(g)?,
        None => job,
    })
}

/// Runs `job` once on `evaluators` (local workers when `workers > 0`) and measures it.
async fn measure(
    job: &Job,
    workers: usize,
    threads: usize,
    out: &Path,
    shutdown: &CancellationToken,
) -> Result<Measured, BenchError> {
    let label = match workers {
        0 => format!("in-process ×{threads}"),
        n => format!("{n} workers"),
    };
    let evaluators = match workers {
        0 => Evaluators::InProcess { threads },
        n => {
            // The session binds a port the OS picks; local workers are told which.
            let endpoint = "tcp/127.0.0.1:0".to_string();
            let bus = BusArgs {
                listen: vec![endpoint.clone()],
                mode: "peer".into(),
                ..BusArgs::default()
            };
            Evaluators::Bus {
                bus: Box::new(bus.to_config()?),
                local: n,
                exe: std::env::current_exe()?,
                endpoint,
                min_workers: n,
                trusted: Vec::new(),
                credentials: None,
                initial_lease: Duration::from_secs(30),
                // Only its own local workers: nothing is repeated.
                verify: crate::verify::VerifyConfig::default(),
            }
        }
    };
    let name = job.name().to_string();
    let config = RunConfig {
        job: job.clone(),
        seed: job.seed(),
        run_id: format!("bench-{}-{workers}-{}", name, std::process::id()),
        run_dir: out.join(format!("{name}-{}", label.replace([' ', '×'], ""))),
        evaluators,
        progress: false,
        lines: false,
        resume: None,
        checkpoint_every: crate::run::CHECKPOINT_EVERY,
        // A measurement: the report only at the end.
        report_every: Duration::MAX,
    };
    info!(job = %name, evaluators = %label, "measuring");
    let cpu = process_cpu();
    let summary: Summary = crate::run(config, shutdown.clone())
        .await
        .map_err(|error| BenchError::Run {
            job: name.clone(),
            evaluators: label.clone(),
            error,
        })?;
    Ok(Measured {
        job: name,
        evaluators: label,
        workers,
        evaluations: summary.evaluations,
        wall: Duration::from_secs_f64(summary.wall_seconds),
        cpu: process_cpu().saturating_sub(cpu),
        dispatch: summary.dispatch,
    })
}

/// Measures both jobs on every set of evaluators and returns the table.
pub async fn bench(args: BenchArgs, shutdown: CancellationToken) -> Result<String, BenchError> {
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join("bench"));
    let mut rows = Vec::new();
    for (path, generations) in [
        (&args.short, Some(args.short_generations)),
        (&args.long, args.long_generations),
    ] {
        let job = load(path, generations)?;
        rows.push(measure(&job, 0, args.threads, &out, &shutdown).await?);
        for &n in &args.workers {
            rows.push(measure(&job, n, args.threads, &out, &shutdown).await?);
        }
    }
    Ok(table(&rows))
}

fn micros(d: Duration) -> String {
    format!("{:.1} µs", d.as_secs_f64() * 1e6)
}

/// The side-by-side table: each bus run against the in-process run of its job above it.
pub fn table(rows: &[Measured]) -> String {
    let mut t = String::from(
        "| job | evaluators | evaluations | wall s | evals/s | × in-process | coordinator CPU/eval | evaluation time | bus overhead | requests | straggler copies |\n\
         |---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let mut base: Option<&Measured> = None;
    for r in rows {
        if r.workers == 0 {
            base = Some(r);
        }
        let Some(b) = base else { continue };
        // In process, the CPU per evaluation is the evaluation itself (and the GA).
        let eval_time = b.cpu_per_eval();
        let (overhead, requests, copies) = if r.workers == 0 {
            ("–".to_string(), "–".to_string(), "–".to_string())
        } else {
            let d = &r.dispatch;
            let pct = 100.0 * r.cpu_per_eval().as_secs_f64() / eval_time.as_secs_f64().max(1e-12);
            let copies = 100.0 * d.straggler_duplicates as f64 / d.dispatched.max(1) as f64;
            (
                format!("{pct:.1} %"),
                d.requests.to_string(),
                format!("{} ({copies:.1} %)", d.straggler_duplicates),
            )
        };
        let _ = writeln!(
            t,
            "| {} | {} | {} | {:.2} | {:.0} | {:.2} | {} | {} | {overhead} | {requests} | {copies} |",
            r.job,
            r.evaluators,
            r.evaluations,
            r.wall.as_secs_f64(),
            r.per_second(),
            r.per_second() / b.per_second(),
            micros(r.cpu_per_eval()),
            micros(eval_time),
        );
    }
    t.push_str(
        "\nevaluation time: the in-process run's CPU per evaluation; bus overhead: the \
         coordinator's CPU per evaluation on the bus as a share of it; straggler copies: of \
         the evaluations dispatched.\n",
    );
    t
}
