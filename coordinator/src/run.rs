//! One evolution run end to end: serve the job, start or find workers, evaluate each generation,
//! advance the GA, write the run directory.

use crate::checkpoint::{Champion, Checkpoint};
use crate::dispatch::{Counters, DispatchError, Dispatcher, Task};
use crate::ga::{Evolution, GaError};
use crate::local::LocalWorkers;
use crate::output::{generation_line, Best, OutputError, RunDir};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use protocol::message::{Evaluation, JobBundle};
use protocol::{keys, Envelope, Job, Message};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use tokio_util::sync::CancellationToken;
use tracing::{info, instrument, warn};

/// Where evaluations run.
#[derive(Debug, Clone)]
pub enum Evaluators {
    /// Threads inside the coordinator, no bus (for measurements and quick checks).
    InProcess { threads: usize },
    /// Workers on Zenoh; `local` of them started here as child processes of `exe`, connecting
    /// to `endpoint`; the run starts once `min_workers` have joined.
    Bus {
        bus: Box<zenoh::Config>,
        local: usize,
        exe: PathBuf,
        endpoint: String,
        min_workers: usize,
        initial_lease: Duration,
    },
}

#[derive(Debug, Clone)]
pub struct RunConfig {
    pub job: Job,
    pub seed: u64,
    pub run_id: String,
    pub run_dir: PathBuf,
    pub evaluators: Evaluators,
    pub progress: bool,
    /// Continue from this state (`--resume`) instead of starting afresh.
    pub resume: Option<Box<Checkpoint>>,
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error(transparent)]
    Dispatch(#[from] DispatchError),
    #[error("zenoh: {0}")]
    Zenoh(#[from] zenoh::Error),
    #[error("GA: {0}")]
    Ga(#[from] GaError),
    #[error("cannot start local workers from {exe}: {source}")]
    Spawn {
        exe: PathBuf,
        source: std::io::Error,
    },
    #[error("in-process evaluation of individual {index} failed: {reason}")]
    Evaluation { index: usize, reason: String },
    #[error("replaying the champion: {0}")]
    Replay(#[from] crate::replay::ReplayError),
}

/// What a finished run reports (also written to `summary.toml`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    pub job: String,
    pub run_id: String,
    pub seed: u64,
    pub generations: u32,
    pub evaluations: u64,
    /// Fitness of the best individual of the last phase (of the run, for a job without phases).
    pub best_fitness: f64,
    /// The phase the run ended in, whose formula `best_fitness` is measured with; absent for a
    /// job without phases.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub phase: Option<String>,
    /// Evaluations whose simulation blew up.
    pub exploded: u64,
    /// Evaluations whose fitness formula was not finite (a division by zero).
    pub not_finite: u64,
    pub wall_seconds: f64,
    pub evaluations_per_second: f64,
    pub dispatch: Counters,
    /// For a walking robot, the champion's replay (`replay.csv`, `[simulation] replay_seconds`):
    /// `walked D m in T s, S steps, fell: yes|no`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub walk: Option<String>,
}

/// Evaluations of one generation that the worker flagged.
#[derive(Debug, Default)]
struct Flags {
    exploded: u64,
    not_finite: u64,
}

impl Flags {
    fn count(&mut self, e: &Evaluation) {
        self.exploded += u64::from(e.exploded);
        self.not_finite += u64::from(e.not_finite);
    }
}

/// A checkpoint is also written while a generation runs, at most this often.
const CHECKPOINT_EVERY: Duration = Duration::from_secs(2);

/// Runs the job to its end (or until `shutdown`).
#[instrument(skip_all, fields(job = %config.job.file.name, run = %config.run_id, seed = config.seed))]
pub async fn run(config: RunConfig, shutdown: CancellationToken) -> Result<Summary, RunError> {
    let job = &config.job;
    let (mut state, mut dir) = match config.resume {
        Some(checkpoint) => {
            let dir = RunDir::resume(&config.run_dir, checkpoint.rows)?;
            info!(
                generation = checkpoint.evolution.generation(),
                rows = checkpoint.rows,
                "resuming"
            );
            (*checkpoint, dir)
        }
        None => {
            let evolution = Evolution::try_with_phases(
                job.file.ga.clone(),
                job.layout.genes().to_vec(),
                job.gene_phases(),
                config.seed,
            )?;
            let origin = job.file.name.clone();
            (
                Checkpoint::new(
                    config.run_id.clone(),
                    config.seed,
                    origin,
                    job.source.clone(),
                    job.includes.clone(),
                    evolution,
                ),
                RunDir::create(&config.run_dir)?,
            )
        }
    };
    let mut bus = match &config.evaluators {
        Evaluators::InProcess { .. } => None,
        Evaluators::Bus {
            bus,
            local,
            exe,
            endpoint,
            min_workers,
            initial_lease,
        } => {
            let session = zenoh::open((**bus).clone()).await?;
            serve_job(&session, &config.run_id, job, shutdown.clone()).await?;
            let workers =
                LocalWorkers::spawn(exe, *local, endpoint).map_err(|source| RunError::Spawn {
                    exe: exe.clone(),
                    source,
                })?;
            let mut dispatcher = Dispatcher::new(
                session.clone(),
                config.run_id.clone(),
                job.digest.clone(),
                worker::SIMULATOR.to_string(),
                *initial_lease,
            )
            .await?;
            info!(wanted = *min_workers, "waiting for workers");
            dispatcher.wait_for_workers(*min_workers, &shutdown).await?;
            Some((session, dispatcher, workers))
        }
    };
    let started = Instant::now();
    let evaluations_before = state.evolution.evaluations();
    let last = loop {
        let generation = state.evolution.generation();
        let phase = state.evolution.phase();
        let phase_name = job.phases.get(phase).map(|p| p.name.as_str());
        if let Some(p) = job.phases.get(phase).filter(|p| p.start == generation) {
            let formula = job.formula_of(phase).text();
            info!(phase = %p.name, generation, subnetworks = ?p.subnetworks, formula, "phase starts");
        }
        // Elites carried over, and evaluations finished before a resume, keep their fitness.
        let tasks: Vec<Task> = state
            .evolution
            .missing()
            .into_iter()
            .map(|index| Task {
                index,
                genome: state.evolution.population()[index].clone(),
                seed: state.evolution.eval_seed(index),
                phase: phase as u32,
            })
            .collect();
        let bar = progress_bar(config.progress, generation, tasks.len());
        let gen_started = Instant::now();
        let mut flags = Flags::default();
        let workers = match (&config.evaluators, bus.as_mut()) {
            (_, Some((_, dispatcher, _))) => {
                let mut saved = Instant::now();
                let mut failure = None;
                dispatcher
                    .evaluate(generation, &tasks, &shutdown, |task, e, workers| {
                        flags.count(e);
                        if let Err(err) = state.evolution.record(task.index, e.fitness) {
                            failure.get_or_insert(err);
                        }
                        if saved.elapsed() >= CHECKPOINT_EVERY {
                            if let Err(err) = state.save(&dir.path) {
                                warn!(error = %err, "checkpoint not written");
                            }
                            saved = Instant::now();
                        }
                        bar.inc(1);
                        let rate =
                            bar.position() as f64 / gen_started.elapsed().as_secs_f64().max(1e-9);
                        bar.set_message(format!("workers {workers}  {rate:.0} evals/s"));
                    })
                    .await?;
                if let Some(err) = failure {
                    return Err(err.into());
                }
                dispatcher.worker_count()
            }
            (Evaluators::InProcess { threads }, None) => {
                for (task, e) in tasks
                    .iter()
                    .zip(evaluate_in_process(job, &tasks, *threads, &bar)?)
                {
                    flags.count(&e);
                    state.evolution.record(task.index, e.fitness)?;
                }
                *threads
            }
            (Evaluators::Bus { .. }, None) => unreachable!("a bus run has a dispatcher"),
        };
        bar.finish_and_clear();
        let rate = tasks.len() as f64 / gen_started.elapsed().as_secs_f64().max(1e-9);
        state.exploded += flags.exploded;
        state.not_finite += flags.not_finite;
        update_champion(&mut state, job.minimises());
        let stats = state.evolution.advance()?;
        dir.record(&stats)?;
        state.rows = stats.generation + 1;
        state.save(&dir.path)?;
        if let Some(c) = &state.champion {
            dir.write_best(&Best::new(job, c))?;
        }
        let mut line = generation_line(&stats, rate, workers, flags.exploded, flags.not_finite);
        if let Some(name) = phase_name {
            line.push_str(&format!("  phase {name}"));
        }
        println!("{line}");
        if state.evolution.finished() || shutdown.is_cancelled() {
            break stats;
        }
    };
    let wall = started.elapsed().as_secs_f64();
    let evaluated = last.evaluations - evaluations_before;
    let walk = match &state.champion {
        Some(c) => replay_champion(job, &Best::new(job, c), &dir.path)?,
        None => None,
    };
    let summary = Summary {
        job: job.file.name.clone(),
        run_id: config.run_id.clone(),
        seed: config.seed,
        generations: last.generation + 1,
        evaluations: last.evaluations,
        best_fitness: state.champion.as_ref().map_or(f64::NAN, |c| c.fitness),
        phase: job
            .phases
            .get(job.phase_at(last.generation))
            .map(|p| p.name.clone()),
        exploded: state.exploded,
        not_finite: state.not_finite,
        wall_seconds: wall,
        evaluations_per_second: evaluated as f64 / wall.max(1e-9),
        dispatch: bus
            .as_ref()
            .map(|(_, d, _)| d.counters.clone())
            .unwrap_or_default(),
        walk,
    };
    dir.write_summary(&summary)?;
    dir.write_plot(&format!("{} (seed {})", job.file.name, config.seed))?;
    if state.champion.is_some() {
        if let Err(e) = crate::report::write_run_report(job, &dir.path) {
            tracing::warn!("report.html not written: {e}");
        }
    }
    if let Some((session, dispatcher, workers)) = bus {
        drop(dispatcher);
        drop(workers);
        session.close().await?;
    }
    Ok(summary)
}

/// Replays the champion into `replay.csv` in the run directory, for `[simulation]
/// replay_seconds` (default its phase's episode); for a walking robot, prints and returns how
/// far it walked.
fn replay_champion(job: &Job, best: &Best, dir: &Path) -> Result<Option<String>, RunError> {
    let out = dir.join("replay.csv");
    let steps = job.replay_steps(best.phase as usize);
    let r = crate::replay::replay_best(job, best, "the champion", &out, Some(steps))?;
    let line = crate::replay::walk_line(job, &r.evaluation);
    if let Some(l) = &line {
        println!("champion, replayed for {} steps: {l}", r.evaluation.steps);
    }
    Ok(line)
}

/// Answers workers' requests for the job text under its digest until `shutdown`.
async fn serve_job(
    session: &zenoh::Session,
    run_id: &str,
    job: &Job,
    shutdown: CancellationToken,
) -> Result<(), RunError> {
    let key = keys::job(run_id, &job.digest);
    let frame = Envelope::encode(&Message::Job(JobBundle {
        digest: job.digest.clone(),
        source: job.source.clone(),
        includes: job.includes.clone(),
    }))
    .expect("a job file is far below the frame limit");
    let queryable = session.declare_queryable(&key).await?;
    tokio::spawn(async move {
        loop {
            tokio::select! {
                _ = shutdown.cancelled() => break,
                q = queryable.recv_async() => {
                    let Ok(q) = q else { break };
                    if let Err(e) = q.reply(q.key_expr().clone(), frame.clone()).await {
                        warn!(error = %e, "could not send the job to a worker");
                    }
                }
            }
        }
    });
    Ok(())
}

fn better(minimise: bool, a: f64, b: f64) -> bool {
    if minimise {
        a < b
    } else {
        a > b
    }
}

/// Takes this generation's best into the champion if it is strictly better, or if the champion
/// is of an earlier phase (another formula: its fitness is not comparable). Elites carry the
/// fitness they had, so they can never beat the champion they were compared with before.
fn update_champion(state: &mut Checkpoint, minimise: bool) {
    let evo = &state.evolution;
    let phase = evo.phase() as u32;
    let best = evo
        .fitness()
        .iter()
        .enumerate()
        .filter_map(|(i, f)| f.map(|f| (i, f)))
        .reduce(|a, b| if better(minimise, b.1, a.1) { b } else { a });
    let Some((index, fitness)) = best else { return };
    if state
        .champion
        .as_ref()
        .is_none_or(|c| c.phase != phase || better(minimise, fitness, c.fitness))
    {
        state.champion = Some(Champion {
            phase,
            generation: evo.generation(),
            index,
            seed: evo.eval_seed(index),
            fitness,
            genome: evo.population()[index].clone(),
        });
    }
}

fn progress_bar(enabled: bool, generation: u32, len: usize) -> ProgressBar {
    if !enabled {
        return ProgressBar::hidden();
    }
    let bar = ProgressBar::with_draw_target(Some(len as u64), ProgressDrawTarget::stderr());
    bar.set_style(
        ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} evals  {msg}")
            .expect("a valid template")
            .progress_chars("=> "),
    );
    bar.set_prefix(format!("gen {generation}"));
    bar
}

/// Evaluates tasks on `threads` threads of this process, without the bus.
fn evaluate_in_process(
    job: &Job,
    tasks: &[Task],
    threads: usize,
    bar: &ProgressBar,
) -> Result<Vec<Evaluation>, RunError> {
    let threads = threads.max(1);
    let chunk = tasks.len().div_ceil(threads).max(1);
    std::thread::scope(|s| {
        let handles: Vec<_> = tasks
            .chunks(chunk)
            .map(|part| {
                s.spawn(move || {
                    part.iter()
                        .map(|t| {
                            let phase = t.phase as usize;
                            let r = worker::evaluate_phase(job, &t.genome, t.seed, phase).map_err(
                                |e| RunError::Evaluation {
                                    index: t.index,
                                    reason: e.to_string(),
                                },
                            );
                            bar.inc(1);
                            r
                        })
                        .collect::<Result<Vec<_>, _>>()
                })
            })
            .collect();
        let mut out = Vec::with_capacity(tasks.len());
        for h in handles {
            out.extend(h.join().expect("an evaluation thread panicked")?);
        }
        Ok(out)
    })
}
