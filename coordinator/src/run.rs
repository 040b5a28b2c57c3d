//! One evolution run end to end: serve the job, start or find workers, evaluate each generation,
//! advance the GA, write the run directory.

use crate::checkpoint::Checkpoint;
use crate::dispatch::{DispatchError, Dispatcher, RoundEnd};
use crate::ga::{Archipelago, Evolution, GaError, GenerationStats, TrialPlan};
use crate::local::LocalWorkers;
use crate::output::{generation_line, Best, OutputError, RunDir};
use crate::rollback::{RollBackError, Snapshots};
use crate::scheduler::{Counters, Task, WorkerId};
use crate::verify::{Verifier, VerifyConfig};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use protocol::message::{EvalFailure, EvalItem, JobBundle, Score};
use protocol::{keys, Envelope, Job, Message, MessageError};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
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
        /// How the results of workers that are not `local` (or `trusted`) are checked.
        verify: VerifyConfig,
        /// Ids of workers this process started before the run (a comparison's), trusted as
        /// `local` ones are.
        trusted: Vec<String>,
        /// The lab's credentials (`--credentials`), handed to the local workers.
        credentials: Option<PathBuf>,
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
    /// Print a line per generation.
    pub lines: bool,
    /// Continue from this state (`--resume`) instead of starting afresh.
    pub resume: Option<Box<Checkpoint>>,
    /// How often a checkpoint is written while a generation runs on the bus.
    pub checkpoint_every: Duration,
    /// How often report.html is rewritten between generations while the run goes.
    pub report_every: Duration,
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
    #[error("in-process evaluation {index} (individual × trials + trial): {failure}")]
    Evaluation { index: usize, failure: EvalFailure },
    #[error("an in-process evaluation thread panicked outside an evaluation")]
    Thread,
    #[error("job {job} cannot be served to workers: {error}")]
    Bundle { job: String, error: MessageError },
    #[error("replaying the champion: {0}")]
    Replay(#[from] crate::replay::ReplayError),
    #[error(transparent)]
    RollBack(#[from] RollBackError),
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
    /// `walked D m in T s (V m/s), S steps of L m, clearance C m, fell: yes|no`.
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
    fn count(&mut self, e: &Score) {
        self.exploded += u64::from(e.exploded);
        self.not_finite += u64::from(e.not_finite);
    }
}

/// Records the score of task `task` into the state (the trial [`tasks_of`] numbered so), the
/// flags into both the generation's `flags` and the run's totals: a checkpoint written in the
/// middle of a generation then holds the flags of every fitness it holds.
fn record(
    state: &mut Checkpoint,
    flags: &mut Flags,
    task: usize,
    score: &Score,
) -> Result<(), GaError> {
    let k = state.evolution.trial_count() as usize;
    let (index, trial) = (task / k, (task % k) as u32);
    state.evolution.record(index, trial, score.fitness)?;
    flags.count(score);
    state.exploded += u64::from(score.exploded);
    state.not_finite += u64::from(score.not_finite);
    Ok(())
}

/// A checkpoint is also written while a generation runs, at most this often (the default of
/// `--checkpoint-every`).
pub const CHECKPOINT_EVERY: Duration = Duration::from_secs(2);
/// The default of `--report-every`: a lab watching a many-hour run sees it every 2 minutes, at
/// the cost of one replay of the champion (under a second for the biped).
pub const REPORT_EVERY: Duration = Duration::from_secs(120);

/// Between generations a checkpoint is written at most this often (and after the first and
/// the last): for short generations, writing it is most of their cost.
const CHECKPOINT_BETWEEN: Duration = Duration::from_millis(100);

/// How a generation's evaluation ended: evaluated, or to be evaluated again from the state of
/// an earlier one (a quarantined worker's results taken on trust shaped it).
enum Generation {
    Evaluated(Evaluated),
    RollBack { generation: u32 },
}

/// A generation evaluated: what its line reports.
struct Evaluated {
    flags: Flags,
    rate: f64,
    workers: usize,
}

/// The bus side of a run: its session, dispatcher and local workers.
struct Bus {
    session: zenoh::Session,
    dispatcher: Dispatcher,
    local: LocalWorkers,
}

/// Runs the job to its end (or until `shutdown`).
#[instrument(skip_all, fields(job = %config.job.name(), run = %config.run_id, seed = config.seed))]
pub async fn run(config: RunConfig, shutdown: CancellationToken) -> Result<Summary, RunError> {
    let (mut state, mut dir) = open_run(&config)?;
    let mut bus = match &config.evaluators {
        Evaluators::InProcess { .. } => None,
        Evaluators::Bus { .. } => Some(start_bus(&config, &shutdown).await?),
    };
    let started = Instant::now();
    let evaluations_before = state.evolution.evaluations();
    let mut saved = None;
    let mut snapshots = Snapshots::default();
    let (mut reported, mut replayed) = (Instant::now(), None);
    let last = loop {
        if let Some(b) = bus.as_ref().filter(|_| verifying(&config)) {
            snapshots.keep(&state, b.dispatcher.oldest_unconfirmed());
        }
        let done = match run_generation(&config, &mut state, &dir, bus.as_mut(), &shutdown).await? {
            Generation::Evaluated(done) => done,
            Generation::RollBack { generation } => {
                snapshots.roll_back(generation, &config.job, &mut state, &mut dir)?;
                continue;
            }
        };
        let stats = close_generation(&config, &mut state, &mut dir, done, &mut saved)?;
        if state.evolution.finished() || shutdown.is_cancelled() {
            break stats;
        }
        if reported.elapsed() >= config.report_every {
            report_so_far(&config, &state, &dir, &mut replayed);
            reported = Instant::now();
        }
    };
    // The last generation's state, whatever the throttle skipped.
    state.save(&dir.path)?;
    let counters = bus.as_ref().map(|b| b.dispatcher.counters().clone());
    let evaluated = last.evaluations - evaluations_before;
    let mut summary = summarise(&config, &state, &dir, &last, started, evaluated)?;
    summary.dispatch = counters.unwrap_or_default();
    dir.write_summary(&summary)?;
    dir.write_plot(&format!("{} (seed {})", config.job.name(), config.seed))?;
    if state.evolution.champion().is_some() {
        if let Err(e) = crate::report::write_run_report(&config.job, &dir.path) {
            tracing::warn!("report.html not written: {e}");
        }
    }
    if let Some(bus) = bus {
        drop(bus.dispatcher);
        drop(bus.local);
        bus.session.close().await?;
    }
    Ok(summary)
}

/// Whether the run checks untrusted workers' results (and so may roll back).
fn verifying(config: &RunConfig) -> bool {
    matches!(&config.evaluators, Evaluators::Bus { verify, .. } if verify.on())
}

/// The run's state and directory: from its checkpoint with `--resume`, else afresh.
fn open_run(config: &RunConfig) -> Result<(Checkpoint, RunDir), RunError> {
    let job = &config.job;
    if let Some(checkpoint) = &config.resume {
        let dir = RunDir::resume(&config.run_dir, checkpoint.rows)?;
        info!(
            generation = checkpoint.evolution.generation(),
            rows = checkpoint.rows,
            "resuming"
        );
        return Ok(((**checkpoint).clone(), dir));
    }
    let evolution = Archipelago::new(job.islands().cloned(), config.seed, |seed| {
        let island = Evolution::try_with_phases(
            job.ga().clone(),
            job.layout().genes().to_vec(),
            job.gene_phases(),
            seed,
        )?;
        Ok(match job.trials() {
            Some(trials) => island.with_trials(TrialPlan::from(trials)),
            None => island,
        })
    })?;
    let state = Checkpoint::new(
        config.run_id.clone(),
        config.seed,
        job.name().to_string(),
        job.source().to_string(),
        job.includes().clone(),
        evolution,
    );
    Ok((state, RunDir::create(&config.run_dir)?))
}

/// Opens the session, serves the job, starts the local workers and waits for enough workers.
async fn start_bus(config: &RunConfig, shutdown: &CancellationToken) -> Result<Bus, RunError> {
    let Evaluators::Bus {
        bus,
        local,
        exe,
        endpoint,
        min_workers,
        initial_lease,
        verify,
        trusted,
        credentials,
    } = &config.evaluators
    else {
        unreachable!("called for a bus run")
    };
    let job = &config.job;
    let session = open_session(bus, shutdown).await?;
    let locators: Vec<String> = session
        .info()
        .locators()
        .await
        .iter()
        .map(|l| l.to_string())
        .collect();
    if config.lines {
        for l in &locators {
            println!("listening on {l}");
        }
    }
    serve_job(&session, &config.run_id, job, shutdown.clone()).await?;
    let endpoint = crate::local::bound_endpoint(endpoint, &locators);
    let workers =
        LocalWorkers::spawn(exe, *local, &endpoint, credentials.as_deref()).map_err(|source| {
            RunError::Spawn {
                exe: exe.clone(),
                source,
            }
        })?;
    let mut dispatcher = Dispatcher::new(
        session.clone(),
        config.run_id.clone(),
        job.digest().to_string(),
        worker::SIMULATOR.to_string(),
        *initial_lease,
        Verifier::new(
            verify.clone(),
            workers
                .ids
                .iter()
                .chain(trusted)
                .cloned()
                .map(WorkerId::from),
        ),
    )
    .await?;
    info!(wanted = *min_workers, "waiting for workers");
    dispatcher.wait_for_workers(*min_workers, shutdown).await?;
    Ok(Bus {
        session,
        dispatcher,
        local: workers,
    })
}

/// How often a client whose router is not up yet tries again, and says so.
const REOPEN: Duration = Duration::from_secs(1);
const REOPEN_NOTICE: Duration = Duration::from_secs(5);

/// Opens the session. A client whose router is not up (yet) tries again every [`REOPEN`] until
/// `shutdown`, saying so; a peer's failure (a port in use) is an error at once.
async fn open_session(
    bus: &zenoh::Config,
    shutdown: &CancellationToken,
) -> Result<zenoh::Session, RunError> {
    let client = bus.get_json("mode").is_ok_and(|m| m.contains("client"));
    let mut said = None::<Instant>;
    loop {
        match zenoh::open(bus.clone()).await {
            Ok(session) => return Ok(session),
            Err(e) if client && !shutdown.is_cancelled() => {
                if said.is_none_or(|t| t.elapsed() >= REOPEN_NOTICE) {
                    warn!(error = %e, "no router reachable yet; trying again every {} s", REOPEN.as_secs());
                    said = Some(Instant::now());
                }
            }
            Err(e) => return Err(e.into()),
        }
        tokio::select! {
            _ = shutdown.cancelled() => return Err(DispatchError::Cancelled.into()),
            _ = tokio::time::sleep(REOPEN) => {}
        }
    }
}

/// The evaluations the current generation still needs (elites carried over, and evaluations
/// finished before a resume, keep their fitness): one per trial of an individual, trial t of
/// individual i numbered i·K + t (K trials per individual), each with its own seed.
fn tasks_of(evolution: &Archipelago) -> Vec<Task> {
    let phase = evolution.phase() as u32;
    let k = evolution.trial_count() as usize;
    evolution
        .missing()
        .into_iter()
        .map(|(index, trial)| Task {
            index: index * k + trial as usize,
            genome: evolution.genome(index).to_vec(),
            seed: evolution.eval_seed(index, trial),
            phase,
        })
        .collect()
}

/// Evaluates the current generation.
async fn run_generation(
    config: &RunConfig,
    state: &mut Checkpoint,
    dir: &RunDir,
    bus: Option<&mut Bus>,
    shutdown: &CancellationToken,
) -> Result<Generation, RunError> {
    let job = &config.job;
    let generation = state.evolution.generation();
    let phase = state.evolution.phase();
    if let Some(p) = job.phases().get(phase).filter(|p| p.start == generation) {
        let formula = job.formula_of(phase).text();
        info!(phase = %p.name, generation, subnetworks = ?p.subnetworks, formula, "phase starts");
    }
    let tasks = tasks_of(&state.evolution);
    let count = tasks.len();
    let bar = progress_bar(config.progress, generation, count);
    let started = Instant::now();
    let (flags, workers) = match (bus, &config.evaluators) {
        (Some(bus), _) => {
            let every = config.checkpoint_every;
            let (flags, end) = evaluate_on_bus(
                &mut bus.dispatcher,
                state,
                &dir.path,
                tasks,
                &bar,
                every,
                shutdown,
            )
            .await?;
            if let RoundEnd::RollBack { generation } = end {
                bar.finish_and_clear();
                return Ok(Generation::RollBack { generation });
            }
            (flags, bus.dispatcher.worker_count())
        }
        (None, Evaluators::InProcess { threads }) => {
            let mut flags = Flags::default();
            for (task, score) in tasks
                .iter()
                .zip(evaluate_in_process(job, &tasks, *threads, &bar)?)
            {
                record(state, &mut flags, task.index, &score)?;
            }
            (flags, *threads)
        }
        (None, Evaluators::Bus { .. }) => unreachable!("a bus run has a dispatcher"),
    };
    bar.finish_and_clear();
    let rate = count as f64 / started.elapsed().as_secs_f64().max(1e-9);
    Ok(Generation::Evaluated(Evaluated {
        flags,
        rate,
        workers,
    }))
}

/// Evaluates `tasks` on the workers, recording each fitness as it lands and checkpointing
/// now and then. After a roll-back the state is the caller's to replace.
async fn evaluate_on_bus(
    dispatcher: &mut Dispatcher,
    state: &mut Checkpoint,
    dir: &Path,
    tasks: Vec<Task>,
    bar: &ProgressBar,
    every: Duration,
    shutdown: &CancellationToken,
) -> Result<(Flags, RoundEnd), RunError> {
    let mut flags = Flags::default();
    let mut saved = Instant::now();
    let mut failure = None;
    let started = Instant::now();
    let generation = state.evolution.generation();
    let end = dispatcher
        .evaluate(generation, tasks, shutdown, |index, score, workers| {
            if let Err(err) = record(state, &mut flags, index, score) {
                failure.get_or_insert(err);
            }
            if saved.elapsed() >= every {
                if let Err(err) = state.save(dir) {
                    warn!(error = %err, "checkpoint not written");
                }
                saved = Instant::now();
            }
            bar.inc(1);
            let rate = bar.position() as f64 / started.elapsed().as_secs_f64().max(1e-9);
            bar.set_message(format!("workers {workers}  {rate:.0} evals/s"));
        })
        .await?;
    match failure {
        Some(err) => Err(err.into()),
        None => Ok((flags, end)),
    }
}

/// Takes the complete generation into the champion and the run directory, breeds the next,
/// and prints the generation's line.
fn close_generation(
    config: &RunConfig,
    state: &mut Checkpoint,
    dir: &mut RunDir,
    done: Evaluated,
    saved: &mut Option<Instant>,
) -> Result<GenerationStats, RunError> {
    let job = &config.job;
    let Evaluated {
        flags,
        rate,
        workers,
    } = done;
    let phase_name = job
        .phases()
        .get(state.evolution.phase())
        .map(|p| p.name.clone());
    let before = state.evolution.champion().map(|c| (c.phase, c.generation));
    let stats = state.evolution.advance()?;
    let improved = state.evolution.champion().map(|c| (c.phase, c.generation)) != before;
    dir.record(&stats)?;
    state.rows = stats.generation + 1;
    if saved.is_none_or(|t| t.elapsed() >= CHECKPOINT_BETWEEN) {
        state.save(&dir.path)?;
        *saved = Some(Instant::now());
    }
    // Written when it changes: writing files is most of a short generation's cost.
    if let Some(c) = state.evolution.champion().filter(|_| improved) {
        dir.write_best(&Best::new(job, &c))?;
    }
    let mut line = generation_line(&stats, rate, workers, flags.exploded, flags.not_finite);
    if let Some(name) = phase_name {
        line.push_str(&format!("  phase {name}"));
    }
    if config.lines {
        println!("{line}");
    }
    Ok(stats)
}

/// report.html of the run so far (the plot, the champion's replay and the page), for a lab to
/// watch a long run; the champion is replayed only when it is not the one `replayed` last. A
/// failure is only a warning.
fn report_so_far(
    config: &RunConfig,
    state: &Checkpoint,
    dir: &RunDir,
    replayed: &mut Option<(u32, u32, usize, u64)>,
) {
    let Some(c) = state.evolution.champion() else {
        return;
    };
    // A roll-back may put another individual at the same place: its fitness tells them apart.
    let which = Some((c.phase, c.generation, c.index, c.fitness.to_bits()));
    let written = dir
        .write_plot(&format!("{} (seed {})", config.job.name(), config.seed))
        .map_err(|e| e.to_string())
        .and_then(|()| {
            if *replayed == which {
                return Ok(());
            }
            let best = Best::new(&config.job, &c);
            replay_champion(&config.job, &best, &dir.path).map_err(|e| e.to_string())?;
            *replayed = which;
            Ok(())
        })
        .and_then(|_| {
            crate::report::write_run_report(&config.job, &dir.path).map_err(|e| e.to_string())
        });
    if let Err(e) = written {
        tracing::warn!("report.html not rewritten: {e}");
    }
}

/// The run's summary (without the dispatch counters); replays the champion on the way.
fn summarise(
    config: &RunConfig,
    state: &Checkpoint,
    dir: &RunDir,
    last: &GenerationStats,
    started: Instant,
    evaluated: u64,
) -> Result<Summary, RunError> {
    let job = &config.job;
    let wall = started.elapsed().as_secs_f64();
    let walk = match state.evolution.champion() {
        Some(c) => replay_champion(job, &Best::new(job, &c), &dir.path)?,
        None => None,
    };
    Ok(Summary {
        job: job.name().to_string(),
        run_id: config.run_id.clone(),
        seed: config.seed,
        generations: last.generation + 1,
        evaluations: last.evaluations,
        best_fitness: state.evolution.champion().map_or(f64::NAN, |c| c.fitness),
        phase: job
            .phases()
            .get(job.phase_at(last.generation))
            .map(|p| p.name.clone()),
        exploded: state.exploded,
        not_finite: state.not_finite,
        wall_seconds: wall,
        evaluations_per_second: evaluated as f64 / wall.max(1e-9),
        dispatch: Counters::default(),
        walk,
    })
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
    let key = keys::job(run_id, job.digest());
    let frame = Envelope::encode(&Message::Job(JobBundle {
        digest: job.digest().to_string(),
        source: job.source().to_string(),
        includes: job.includes().clone(),
    }))
    .map_err(|error| RunError::Bundle {
        job: job.name().to_string(),
        error,
    })?;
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

/// Evaluates tasks on `threads` threads of this process, without the bus, each thread taking
/// the next task when it is free. A failing (or panicking) evaluation is an error, as a
/// worker's is on the bus.
fn evaluate_in_process(
    job: &Job,
    tasks: &[Task],
    threads: usize,
    bar: &ProgressBar,
) -> Result<Vec<Score>, RunError> {
    let next = AtomicUsize::new(0);
    let evaluate = || -> Result<Vec<(usize, Score)>, RunError> {
        let mut done = Vec::new();
        loop {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(t) = tasks.get(i) else {
                return Ok(done);
            };
            let item = EvalItem {
                eval_id: t.index as u64,
                genome: t.genome.clone(),
                seed: t.seed,
                phase: t.phase,
            };
            let score =
                worker::answer(job, &item)
                    .outcome
                    .map_err(|failure| RunError::Evaluation {
                        index: t.index,
                        failure,
                    })?;
            bar.inc(1);
            done.push((i, score));
        }
    };
    let mut scores = vec![None; tasks.len()];
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads.max(1)).map(|_| s.spawn(evaluate)).collect();
        for h in handles {
            for (i, score) in h.join().map_err(|_| RunError::Thread)?? {
                scores[i] = Some(score);
            }
        }
        Ok::<_, RunError>(())
    })?;
    Ok(scores.into_iter().flatten().collect())
}
