//! Dispatch of one generation's evaluations to the workers on the bus: discovery through
//! liveliness, leases with measured time-outs, re-dispatch, and first-valid-reply-wins.

use protocol::message::{EvalReply, EvalRequest, Evaluation, WorkerHello};
use protocol::{keys, Envelope, Message};
use std::collections::{HashMap, VecDeque};
use std::time::{Duration, Instant};
use tokio::sync::mpsc;
use tokio_util::sync::CancellationToken;
use tracing::{debug, info, instrument, warn};
use zenoh::handlers::FifoChannelHandler;
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::Subscriber;
use zenoh::sample::{Sample, SampleKind};
use zenoh::Session;

/// A worker whose evaluations keep failing for the same individual stops the run after this many tries.
const MAX_ERRORS_PER_EVALUATION: u32 = 5;
/// How often a generation with no live worker says so.
const NO_WORKER_NOTICE: Duration = Duration::from_secs(10);

#[derive(Debug, thiserror::Error)]
pub enum DispatchError {
    #[error("zenoh: {0}")]
    Zenoh(#[from] zenoh::Error),
    #[error("the run was cancelled")]
    Cancelled,
    #[error("evaluation {index} of generation {generation} failed {tries} times; last: {reason}")]
    Failing {
        generation: u32,
        index: usize,
        tries: u32,
        reason: String,
    },
}

/// One evaluation to make: the individual's index in its generation, genome and evaluation seed.
#[derive(Debug, Clone)]
pub struct Task {
    pub index: usize,
    pub genome: Vec<f64>,
    pub seed: u64,
}

/// Counts of everything the dispatcher refused or repeated, reported at the end of a run.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub struct Counters {
    pub dispatched: u64,
    pub redispatched: u64,
    pub timeouts: u64,
    pub lost_replies: u64,
    pub duplicate_replies: u64,
    pub stale_replies: u64,
    pub malformed_replies: u64,
    pub refused_by_worker: u64,
    pub failed_evaluations: u64,
    pub refused_workers: u64,
}

/// The evaluation time-out: measured, not fixed. Until enough evaluations have been timed it is
/// `initial`; then `factor ×` the slowest recent evaluation, at least `floor`.
#[derive(Debug, Clone)]
pub struct LeaseClock {
    initial: Duration,
    floor: Duration,
    factor: u32,
    recent: VecDeque<Duration>,
}

impl LeaseClock {
    const WINDOW: usize = 64;
    const MIN_SAMPLES: usize = 4;

    pub fn new(initial: Duration) -> Self {
        Self {
            initial,
            floor: Duration::from_secs(2),
            factor: 5,
            recent: VecDeque::new(),
        }
    }

    pub fn observe(&mut self, took: Duration) {
        if self.recent.len() == Self::WINDOW {
            self.recent.pop_front();
        }
        self.recent.push_back(took);
    }

    pub fn lease(&self) -> Duration {
        if self.recent.len() < Self::MIN_SAMPLES {
            return self.initial;
        }
        let slowest = self.recent.iter().max().copied().unwrap_or_default();
        (slowest * self.factor).max(self.floor)
    }
}

#[derive(Debug)]
struct WorkerState {
    slots: usize,
    in_flight: usize,
    /// After a time-out the worker gets one evaluation at a time until it answers again.
    suspect: bool,
}

impl WorkerState {
    fn capacity(&self) -> usize {
        if self.suspect {
            1
        } else {
            // One queued behind each running evaluation hides the round trip.
            self.slots + 1
        }
    }
}

#[derive(Debug)]
struct Lease {
    generation: u32,
    index: usize,
    worker: String,
    started: Instant,
}

enum Event {
    Hello {
        worker: String,
        hello: Result<WorkerHello, String>,
    },
    Done {
        attempt: u64,
        result: Result<EvalReply, Failure>,
    },
}

enum Failure {
    /// No reply in time (hung or dead worker).
    TimedOut,
    /// The reply stream ended with no reply (the worker died).
    NoReply,
    /// A reply that is not an evaluation reply.
    Malformed(String),
    /// The worker refused the request, with its reason.
    Refused(String),
}

/// Sends evaluations to the workers it discovers; one per run.
pub struct Dispatcher {
    session: Session,
    run_id: String,
    job_digest: String,
    simulator: String,
    workers: HashMap<String, WorkerState>,
    liveliness: Subscriber<FifoChannelHandler<Sample>>,
    events_tx: mpsc::UnboundedSender<Event>,
    events_rx: mpsc::UnboundedReceiver<Event>,
    next_attempt: u64,
    /// Evaluations sent and not yet answered, by attempt; kept across generations so that a
    /// late reply still frees its worker's slot.
    leases: HashMap<u64, Lease>,
    pub clock: LeaseClock,
    pub counters: Counters,
    _token: LivelinessToken,
}

impl Dispatcher {
    pub async fn new(
        session: Session,
        run_id: String,
        job_digest: String,
        simulator: String,
        initial_lease: Duration,
    ) -> Result<Self, DispatchError> {
        let liveliness = session
            .liveliness()
            .declare_subscriber(keys::WORKERS)
            .history(true)
            .await?;
        let token = session
            .liveliness()
            .declare_token(format!("gge/coordinator/{run_id}"))
            .await?;
        let (events_tx, events_rx) = mpsc::unbounded_channel();
        Ok(Self {
            session,
            run_id,
            job_digest,
            simulator,
            workers: HashMap::new(),
            liveliness,
            events_tx,
            events_rx,
            next_attempt: 0,
            leases: HashMap::new(),
            clock: LeaseClock::new(initial_lease),
            counters: Counters::default(),
            _token: token,
        })
    }

    /// Workers alive and accepted.
    pub fn worker_count(&self) -> usize {
        self.workers.len()
    }

    /// Waits until at least `n` workers are alive and accepted.
    pub async fn wait_for_workers(
        &mut self,
        n: usize,
        shutdown: &CancellationToken,
    ) -> Result<(), DispatchError> {
        let mut last_notice = Instant::now();
        while self.workers.len() < n {
            tokio::select! {
                _ = shutdown.cancelled() => return Err(DispatchError::Cancelled),
                s = self.liveliness.recv_async() => { if let Ok(s) = s { self.on_liveliness(s); } }
                e = self.events_rx.recv() => { if let Some(Event::Hello { worker, hello }) = e { self.on_hello(worker, hello) } }
                _ = tokio::time::sleep(Duration::from_secs(1)) => {
                    if last_notice.elapsed() >= NO_WORKER_NOTICE {
                        warn!(alive = self.workers.len(), wanted = n, "waiting for workers");
                        last_notice = Instant::now();
                    }
                }
            }
        }
        Ok(())
    }

    /// Evaluates every task of one generation, whatever workers come and go; returns the
    /// evaluations in task order. `on_done` is called once per task as its first valid reply lands.
    #[instrument(skip_all, fields(generation, tasks = tasks.len()))]
    pub async fn evaluate(
        &mut self,
        generation: u32,
        tasks: &[Task],
        shutdown: &CancellationToken,
        mut on_done: impl FnMut(&Evaluation, usize),
    ) -> Result<Vec<Evaluation>, DispatchError> {
        let mut results: Vec<Option<Evaluation>> = vec![None; tasks.len()];
        let mut remaining = tasks.len();
        let mut queue: VecDeque<usize> = (0..tasks.len()).collect();
        let mut errors: Vec<u32> = vec![0; tasks.len()];
        let mut last_notice = Instant::now();
        while remaining > 0 {
            self.assign(generation, tasks, &mut queue, &results);
            tokio::select! {
                _ = shutdown.cancelled() => return Err(DispatchError::Cancelled),
                s = self.liveliness.recv_async() => {
                    let Ok(s) = s else { continue };
                    if let Some(gone) = self.on_liveliness(s) {
                        // Its gets end on their own; re-queue at once rather than wait for them.
                        let lost: Vec<u64> = self.leases.iter().filter(|(_, l)| l.worker == gone).map(|(a, _)| *a).collect();
                        for attempt in lost {
                            let lease = self.leases.remove(&attempt).expect("lease exists");
                            if lease.generation == generation && results[lease.index].is_none() {
                                queue.push_front(lease.index);
                                self.counters.redispatched += 1;
                            }
                        }
                    }
                }
                e = self.events_rx.recv() => match e.expect("the dispatcher holds a sender") {
                    Event::Hello { worker, hello } => self.on_hello(worker, hello),
                    Event::Done { attempt, result } => {
                        let Some(lease) = self.leases.remove(&attempt) else {
                            self.counters.stale_replies += 1;
                            continue;
                        };
                        if let Some(w) = self.workers.get_mut(&lease.worker) {
                            w.in_flight = w.in_flight.saturating_sub(1);
                        }
                        if lease.generation != generation {
                            self.counters.stale_replies += 1;
                            continue;
                        }
                        let expected = eval_id(generation, lease.index);
                        let failure = match result {
                            Ok(reply) if reply.eval_id != expected => {
                                Failure::Malformed(format!("reply for evaluation {} to a request for {expected}", reply.eval_id))
                            }
                            Ok(EvalReply { outcome: Ok(evaluation), .. }) if evaluation.fitness.is_finite() => {
                                if let Some(w) = self.workers.get_mut(&lease.worker) {
                                    w.suspect = false;
                                }
                                if results[lease.index].is_some() {
                                    self.counters.duplicate_replies += 1;
                                } else {
                                    self.clock.observe(lease.started.elapsed());
                                    on_done(&evaluation, self.workers.len());
                                    results[lease.index] = Some(evaluation);
                                    remaining -= 1;
                                }
                                continue;
                            }
                            Ok(EvalReply { outcome: Ok(evaluation), .. }) => {
                                Failure::Malformed(format!("fitness {} is not a finite number", evaluation.fitness))
                            }
                            Ok(EvalReply { outcome: Err(reason), .. }) => {
                                self.counters.failed_evaluations += 1;
                                Failure::Refused(reason)
                            }
                            Err(f) => f,
                        };
                        if results[lease.index].is_some() {
                            continue;
                        }
                        match &failure {
                            Failure::TimedOut => {
                                self.counters.timeouts += 1;
                                if let Some(w) = self.workers.get_mut(&lease.worker) {
                                    w.suspect = true;
                                }
                                warn!(worker = %lease.worker, index = lease.index, lease_ms = self.clock.lease().as_millis() as u64, "evaluation timed out; sending it again");
                            }
                            Failure::NoReply => {
                                self.counters.lost_replies += 1;
                                debug!(worker = %lease.worker, index = lease.index, "no reply; sending it again");
                            }
                            Failure::Malformed(reason) | Failure::Refused(reason) => {
                                if matches!(failure, Failure::Malformed(_)) {
                                    self.counters.malformed_replies += 1;
                                } else {
                                    self.counters.refused_by_worker += 1;
                                }
                                warn!(worker = %lease.worker, index = lease.index, %reason, "evaluation failed; sending it again");
                                errors[lease.index] += 1;
                                if errors[lease.index] >= MAX_ERRORS_PER_EVALUATION {
                                    return Err(DispatchError::Failing {
                                        generation,
                                        index: lease.index,
                                        tries: errors[lease.index],
                                        reason: reason.clone(),
                                    });
                                }
                            }
                        }
                        queue.push_front(lease.index);
                        self.counters.redispatched += 1;
                    }
                },
                _ = tokio::time::sleep(Duration::from_secs(1)) => {
                    if self.workers.is_empty() && last_notice.elapsed() >= NO_WORKER_NOTICE {
                        warn!(generation, pending = remaining, "no worker alive; waiting for one (nothing is lost)");
                        last_notice = Instant::now();
                    }
                }
            }
        }
        Ok(results
            .into_iter()
            .map(|r| r.expect("every task has a result"))
            .collect())
    }

    /// Leases queued tasks to workers with free capacity, least loaded first.
    fn assign(
        &mut self,
        generation: u32,
        tasks: &[Task],
        queue: &mut VecDeque<usize>,
        results: &[Option<Evaluation>],
    ) {
        loop {
            let Some(&index) = queue.front() else { return };
            if results[index].is_some() {
                queue.pop_front();
                continue;
            }
            let Some((id, w)) = self
                .workers
                .iter_mut()
                .filter(|(_, w)| w.in_flight < w.capacity())
                .min_by(|(a_id, a), (b_id, b)| {
                    (a.in_flight * b.capacity())
                        .cmp(&(b.in_flight * a.capacity()))
                        .then(a_id.cmp(b_id))
                })
            else {
                return;
            };
            queue.pop_front();
            w.in_flight += 1;
            let worker = id.clone();
            let attempt = self.next_attempt;
            self.next_attempt += 1;
            self.counters.dispatched += 1;
            let task = &tasks[index];
            let request = Message::Evaluate(EvalRequest {
                run_id: self.run_id.clone(),
                job_digest: self.job_digest.clone(),
                eval_id: eval_id(generation, index),
                genome: task.genome.clone(),
                seed: task.seed,
            });
            let frame = Envelope::encode(&request).expect("an evaluation request encodes");
            self.leases.insert(
                attempt,
                Lease {
                    generation,
                    index,
                    worker: worker.clone(),
                    started: Instant::now(),
                },
            );
            let session = self.session.clone();
            let tx = self.events_tx.clone();
            let lease = self.clock.lease();
            tokio::spawn(async move {
                let result = request_evaluation(&session, &worker, frame, lease).await;
                let _ = tx.send(Event::Done { attempt, result });
            });
        }
    }

    /// A worker appeared (hello sent) or disappeared (returns its id).
    fn on_liveliness(&mut self, sample: Sample) -> Option<String> {
        let id = keys::worker_id_of(sample.key_expr().as_str())?.to_string();
        match sample.kind() {
            SampleKind::Put => {
                let session = self.session.clone();
                let tx = self.events_tx.clone();
                tokio::spawn(async move {
                    let hello = request_hello(&session, &id).await;
                    let _ = tx.send(Event::Hello { worker: id, hello });
                });
                None
            }
            SampleKind::Delete => self.workers.remove(&id).map(|_| {
                info!(worker = %id, alive = self.workers.len(), "worker gone");
                id
            }),
        }
    }

    fn on_hello(&mut self, worker: String, hello: Result<WorkerHello, String>) {
        match hello {
            Ok(h) if h.simulator == self.simulator => {
                info!(worker = %worker, slots = h.slots, alive = self.workers.len() + 1, "worker joined");
                self.workers.insert(
                    worker,
                    WorkerState {
                        slots: h.slots.max(1) as usize,
                        in_flight: 0,
                        suspect: false,
                    },
                );
            }
            Ok(h) => {
                self.counters.refused_workers += 1;
                warn!(worker = %worker, theirs = %h.simulator, ours = %self.simulator, "refusing worker: it runs another simulator build, whose fitness would differ");
            }
            Err(reason) => {
                self.counters.refused_workers += 1;
                warn!(worker = %worker, %reason, "refusing worker");
            }
        }
    }
}

/// The evaluation id of individual `index` of `generation`: a reply names what it answers.
pub fn eval_id(generation: u32, index: usize) -> u64 {
    (u64::from(generation) << 32) | index as u64
}

async fn first_reply(
    session: &Session,
    key: String,
    frame: Vec<u8>,
    timeout: Duration,
) -> Result<Message, Failure> {
    let replies = session
        .get(key)
        .payload(frame)
        .timeout(timeout)
        .await
        .map_err(|e| Failure::Malformed(format!("query failed: {e}")))?;
    let mut timed_out = false;
    while let Ok(reply) = replies.recv_async().await {
        match reply.into_result() {
            Ok(sample) => {
                return Envelope::decode(&sample.payload().to_bytes())
                    .map_err(|e| Failure::Malformed(e.to_string()));
            }
            Err(e) => {
                let text = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
                if text.contains("Timeout") {
                    timed_out = true;
                } else {
                    return Err(Failure::Malformed(text));
                }
            }
        }
    }
    Err(if timed_out {
        Failure::TimedOut
    } else {
        Failure::NoReply
    })
}

async fn request_evaluation(
    session: &Session,
    worker: &str,
    frame: Vec<u8>,
    lease: Duration,
) -> Result<EvalReply, Failure> {
    match first_reply(session, keys::worker_eval(worker), frame, lease).await? {
        Message::Reply(reply) => Ok(reply),
        Message::Refused(reason) => Err(Failure::Refused(reason)),
        _ => Err(Failure::Malformed("expected an evaluation reply".into())),
    }
}

/// Asks a new worker who it is. Its liveliness token may reach us before its queryables'
/// declarations do, so an empty answer is tried again a few times.
async fn request_hello(session: &Session, worker: &str) -> Result<WorkerHello, String> {
    const TRIES: u32 = 5;
    for attempt in 1..=TRIES {
        match first_reply(
            session,
            keys::worker_hello(worker),
            Vec::new(),
            Duration::from_secs(5),
        )
        .await
        {
            Ok(Message::Hello(h)) => return Ok(h),
            Ok(_) => return Err("answered its hello with something else".into()),
            Err(Failure::NoReply) if attempt < TRIES => {
                tokio::time::sleep(Duration::from_millis(200)).await
            }
            Err(Failure::NoReply) => return Err("never answered its hello".into()),
            Err(Failure::TimedOut) => return Err("did not answer its hello in time".into()),
            Err(Failure::Malformed(r) | Failure::Refused(r)) => return Err(r),
        }
    }
    unreachable!("the last try returns")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lease_follows_measured_times() {
        let mut c = LeaseClock::new(Duration::from_secs(30));
        assert_eq!(c.lease(), Duration::from_secs(30));
        for ms in [100, 200, 300, 400] {
            c.observe(Duration::from_millis(ms));
        }
        assert_eq!(c.lease(), Duration::from_secs(2));
        c.observe(Duration::from_millis(1000));
        assert_eq!(c.lease(), Duration::from_secs(5));
    }

    #[test]
    fn eval_ids_name_generation_and_index() {
        assert_eq!(eval_id(0, 3), 3);
        assert_eq!(eval_id(2, 1), (2 << 32) | 1);
    }
}
