//! The worker's Zenoh loop: liveliness token, hello, evaluation requests, and the job cache.

use crate::answer;
use protocol::message::{EvalItem, EvalReply, EvalRequest, EvalResult, JobBundle, WorkerHello};
use protocol::{keys, Envelope, Job, Message};
use std::collections::HashMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::{OnceCell, Semaphore};
use tokio_util::sync::CancellationToken;
use tracing::{debug, info, instrument, warn};
use zenoh::query::Query;
use zenoh::Session;

/// How long a worker waits for a coordinator to hand it a job's text.
const JOB_FETCH_TIMEOUT: Duration = Duration::from_secs(10);

#[derive(Debug, Clone)]
pub struct WorkerConfig {
    pub bus: zenoh::Config,
    pub id: String,
    /// Evaluations run at once (one per core is the usual choice).
    pub slots: usize,
    /// Stop when this process is gone.
    pub parent_pid: Option<u32>,
    /// A lying worker, for testing verification: `(fitness, after)` replaces every fitness
    /// after the first `after` evaluations by `fitness`.
    pub lie: Option<(f64, u64)>,
}

#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("zenoh: {0}")]
    Zenoh(#[from] zenoh::Error),
}

/// A default worker id: host name and process id.
pub fn default_worker_id() -> String {
    let host = std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "host".into());
    format!("{host}-{}", std::process::id())
}

type JobCache = Mutex<HashMap<String, Arc<OnceCell<Arc<Job>>>>>;

struct Worker {
    session: Session,
    id: String,
    jobs: JobCache,
    slots: Arc<Semaphore>,
    rejected: AtomicU64,
    evaluated: AtomicU64,
    lie: Option<(f64, u64)>,
}

/// Serves evaluations until `shutdown` is cancelled.
#[instrument(skip_all, fields(worker = %config.id, slots = config.slots))]
pub async fn run(config: WorkerConfig, shutdown: CancellationToken) -> Result<(), ServeError> {
    if let Some(pid) = config.parent_pid {
        tokio::spawn(cancel_when_gone(pid, shutdown.clone()));
    }
    let reachability = crate::bus::Reachability::of(&config.bus);
    let session = zenoh::open(config.bus).await?;
    reachability.spawn(session.clone(), shutdown.clone());
    let hello = session
        .declare_queryable(keys::worker_hello(&config.id))
        .await?;
    let evals = session
        .declare_queryable(keys::worker_eval(&config.id))
        .await?;
    // Announced last: a coordinator that sees the token finds the queryables in place.
    let _token = session
        .liveliness()
        .declare_token(keys::worker(&config.id))
        .await?;
    let worker = Arc::new(Worker {
        session: session.clone(),
        id: config.id.clone(),
        jobs: Mutex::new(HashMap::new()),
        slots: Arc::new(Semaphore::new(config.slots.max(1))),
        rejected: AtomicU64::new(0),
        evaluated: AtomicU64::new(0),
        lie: config.lie,
    });
    if let Some((fitness, after)) = config.lie {
        warn!(fitness, after, "this worker lies: after {after} evaluations every fitness it reports is {fitness} (--lie, for tests)");
    }
    info!(simulator = crate::SIMULATOR, "worker ready");
    let hello_msg = Message::Hello(WorkerHello {
        worker_id: config.id.clone(),
        slots: config.slots.max(1) as u32,
        simulator: crate::SIMULATOR.to_string(),
    });
    let hello_frame = Envelope::encode(&hello_msg).expect("a hello always encodes");
    loop {
        tokio::select! {
            _ = shutdown.cancelled() => break,
            q = hello.recv_async() => {
                let Ok(q) = q else { break };
                check_coordinator(&q);
                if let Err(e) = q.reply(q.key_expr().clone(), hello_frame.clone()).await {
                    warn!(error = %e, "could not answer a hello");
                }
            }
            q = evals.recv_async() => {
                let Ok(q) = q else { break };
                tokio::spawn(worker.clone().serve(q));
            }
        }
    }
    info!(
        evaluated = worker.evaluated.load(Ordering::Relaxed),
        rejected = worker.rejected.load(Ordering::Relaxed),
        "worker stopping"
    );
    session.close().await?;
    Ok(())
}

impl Worker {
    /// Answers one request: each chunk on a slot of its own, its results replied as they are
    /// done; or one refusal.
    async fn serve(self: Arc<Self>, q: Query) {
        let (job, request) = match self.accept(&q).await {
            Ok(accepted) => accepted,
            Err(reason) => {
                self.rejected.fetch_add(1, Ordering::Relaxed);
                warn!(%reason, "request refused");
                return send(&q, &Message::Refused(reason)).await;
            }
        };
        let reply_every = request.reply_every as usize;
        let chunks = request.chunked().expect("accepted requests are cut right");
        let mut running = tokio::task::JoinSet::new();
        for chunk in chunks {
            let (worker, q, job, chunk) = (self.clone(), q.clone(), job.clone(), chunk.to_vec());
            running.spawn(async move { worker.run_chunk(&q, job, chunk, reply_every).await });
        }
        // The query's stream ends when the last of its clones is dropped.
        while running.join_next().await.is_some() {}
    }

    /// The request in `q` and its job, or why it is refused.
    async fn accept(&self, q: &Query) -> Result<(Arc<Job>, EvalRequest), String> {
        let bytes = q
            .payload()
            .map(|p| p.to_bytes().into_owned())
            .unwrap_or_default();
        let req = match Envelope::decode(&bytes).map_err(|e| e.to_string())? {
            Message::Evaluate(req) => req,
            other => {
                return Err(format!(
                    "expected an evaluation request, got {}",
                    protocol::message::kind(&other)
                ))
            }
        };
        req.chunked()?;
        let job = self.job(&req.run_id, &req.job_digest).await?;
        Ok((job, req))
    }

    /// Runs one chunk on one slot, in order, replying after every `reply_every` results.
    async fn run_chunk(&self, q: &Query, job: Arc<Job>, chunk: Vec<EvalItem>, reply_every: usize) {
        let Ok(_permit) = self.slots.clone().acquire_owned().await else {
            return;
        };
        for part in chunk.chunks(reply_every) {
            let (job, part) = (job.clone(), part.to_vec());
            let results =
                tokio::task::spawn_blocking(move || part.iter().map(|i| answer(&job, i)).collect());
            let mut results: Vec<EvalResult> = match results.await {
                Ok(results) => results,
                Err(e) => return warn!(error = %e, "evaluation task failed"),
            };
            self.lie_about(&mut results);
            let reply = EvalReply {
                worker_id: self.id.clone(),
                results,
            };
            send(q, &Message::Reply(reply)).await;
        }
    }

    /// Counts `results` and, for a lying worker, replaces their fitness once it is due.
    fn lie_about(&self, results: &mut [EvalResult]) {
        let before = self
            .evaluated
            .fetch_add(results.len() as u64, Ordering::Relaxed);
        if let Some((lie, after)) = self.lie {
            let scores = results.iter_mut().filter_map(|r| r.outcome.as_mut().ok());
            for (k, score) in scores.enumerate() {
                if before + k as u64 >= after {
                    score.fitness = lie;
                }
            }
        }
    }

    /// The job with this digest, fetched once from its run's coordinator and cached.
    async fn job(&self, run_id: &str, digest: &str) -> Result<Arc<Job>, String> {
        let cell = self
            .jobs
            .lock()
            .expect("job cache lock")
            .entry(digest.to_string())
            .or_default()
            .clone();
        let job = cell
            .get_or_try_init(|| self.fetch_job(run_id, digest))
            .await;
        if job.is_err() {
            // Let a later request try again rather than caching the failure.
            self.jobs.lock().expect("job cache lock").remove(digest);
        }
        job.cloned()
    }

    #[instrument(skip(self))]
    async fn fetch_job(&self, run_id: &str, digest: &str) -> Result<Arc<Job>, String> {
        let replies = self
            .session
            .get(keys::job(run_id, digest))
            .timeout(JOB_FETCH_TIMEOUT)
            .await
            .map_err(|e| format!("job {digest} of run {run_id}: {e}"))?;
        let mut last = format!("no coordinator of run {run_id} served job {digest}");
        while let Ok(reply) = replies.recv_async().await {
            let sample = match reply.into_result() {
                Ok(sample) => sample,
                Err(e) => {
                    last = format!(
                        "job {digest}: {}",
                        String::from_utf8_lossy(&e.payload().to_bytes())
                    );
                    continue;
                }
            };
            match Envelope::decode(&sample.payload().to_bytes()) {
                Ok(Message::Job(JobBundle {
                    digest: d,
                    source,
                    includes,
                })) if d == digest => {
                    let actual = Job::digest_of(&source, &includes);
                    if actual != digest {
                        last = format!("job text has digest {actual}, asked for {digest}");
                        continue;
                    }
                    let job = Job::parse_with(&source, &format!("job {digest}"), includes)
                        .map_err(|e| e.to_string())?;
                    info!(job = %job.name(), "job fetched");
                    return Ok(Arc::new(job));
                }
                Ok(other) => {
                    last = format!(
                        "job {digest}: expected the job, got {}",
                        protocol::message::kind(&other)
                    )
                }
                Err(e) => last = format!("job {digest}: {e}"),
            }
        }
        Err(last)
    }
}

/// Cancels `shutdown` once process `pid` has ended.
async fn cancel_when_gone(pid: u32, shutdown: CancellationToken) {
    let proc_dir = std::path::PathBuf::from(format!("/proc/{pid}"));
    while proc_dir.exists() {
        tokio::select! {
            _ = shutdown.cancelled() => return,
            _ = tokio::time::sleep(Duration::from_millis(500)) => {}
        }
    }
    info!(parent = pid, "parent process gone; stopping");
    shutdown.cancel();
}

/// Says so when the coordinator asking for our hello speaks another protocol version or runs
/// another physics build: it will refuse this worker, and the reason belongs in this log too.
fn check_coordinator(q: &Query) {
    let Some(payload) = q.payload() else { return };
    match Envelope::decode(&payload.to_bytes()) {
        Ok(Message::Hello(theirs)) if theirs.simulator != crate::SIMULATOR => warn!(
            coordinator = %theirs.worker_id,
            theirs = %theirs.simulator,
            ours = crate::SIMULATOR,
            "a coordinator runs another simulator build and will not use this worker"
        ),
        Ok(_) => {}
        Err(e) => {
            warn!(error = %e, "a coordinator that this worker cannot understand asked for its hello")
        }
    }
}

/// Replies `message` to `q`.
async fn send(q: &Query, message: &Message) {
    match Envelope::encode(message) {
        Ok(frame) => {
            if let Err(e) = q.reply(q.key_expr().clone(), frame).await {
                debug!(error = %e, "reply not sent (the coordinator may have gone)");
            }
        }
        Err(e) => warn!(error = %e, "reply does not encode"),
    }
}
