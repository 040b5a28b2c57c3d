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
use zenoh::query::{ConsolidationMode, QueryTarget};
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

/// One evaluation to make: the individual's index in its generation, genome, evaluation seed
/// and the job's phase to evaluate it in.
#[derive(Debug, Clone)]
pub struct Task {
    pub index: usize,
    pub genome: Vec<f64>,
    pub seed: u64,
    pub phase: u32,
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
    pub straggler_duplicates: u64,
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

    /// The mean of the recent evaluation times, once there are enough of them.
    pub fn typical(&self) -> Option<Duration> {
        (self.recent.len() >= Self::MIN_SAMPLES)
            .then(|| self.recent.iter().sum::<Duration>() / self.recent.len() as u32)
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

/// The state of one generation's evaluation.
struct Round {
    generation: u32,
    results: Vec<Option<Evaluation>>,
    remaining: usize,
    queue: VecDeque<usize>,
    /// Failed answers (not time-outs) per task.
    errors: Vec<u32>,
}

enum Event {
    Hello {
        worker: String,
        hello: Result<WorkerHello, String>,
    },
    Done {
        attempt: u64,
        result: Result<EvalReply, Failure>,
        /// Replies that came for this query but were not valid answers to it.
        rejected: Vec<String>,
    },
    /// Replies that came after a query's valid one, none of them valid.
    Rejected(Vec<String>),
}

enum Failure {
    /// No reply in time (hung or dead worker).
    TimedOut,
    /// The reply stream ended with no reply (the worker died).
    NoReply,
    /// Only invalid replies or a refusal came; the last reason.
    Rejected(String),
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
    /// evaluations in task order. `on_done(task, evaluation, workers)` is called once per task,
    /// when its first valid reply lands.
    #[instrument(skip_all, fields(generation, tasks = tasks.len()))]
    pub async fn evaluate(
        &mut self,
        generation: u32,
        tasks: &[Task],
        shutdown: &CancellationToken,
        mut on_done: impl FnMut(&Task, &Evaluation, usize),
    ) -> Result<Vec<Evaluation>, DispatchError> {
        let mut round = Round {
            generation,
            results: vec![None; tasks.len()],
            remaining: tasks.len(),
            queue: (0..tasks.len()).collect(),
            errors: vec![0; tasks.len()],
        };
        let mut last_notice = Instant::now();
        while round.remaining > 0 {
            self.assign(tasks, &mut round);
            tokio::select! {
                _ = shutdown.cancelled() => return Err(DispatchError::Cancelled),
                s = self.liveliness.recv_async() => {
                    let Ok(s) = s else { continue };
                    if let Some(gone) = self.on_liveliness(s) {
                        // Its queries end on their own; re-queue at once rather than wait for them.
                        let lost: Vec<u64> = self.leases.iter().filter(|(_, l)| l.worker == gone).map(|(a, _)| *a).collect();
                        for attempt in lost {
                            let lease = self.leases.remove(&attempt).expect("lease exists");
                            if lease.generation == generation && round.results[lease.index].is_none() {
                                round.queue.push_front(lease.index);
                                self.counters.redispatched += 1;
                            }
                        }
                    }
                }
                e = self.events_rx.recv() => match e.expect("the dispatcher holds a sender") {
                    Event::Hello { worker, hello } => self.on_hello(worker, hello),
                    Event::Rejected(reasons) => self.count_rejected(&reasons),
                    Event::Done { attempt, result, rejected } => {
                        if let Some((index, evaluation)) = self.on_done(&mut round, attempt, result, rejected)? {
                            on_done(&tasks[index], &evaluation, self.workers.len());
                            round.results[index] = Some(evaluation);
                            round.remaining -= 1;
                        }
                    }
                },
                _ = tokio::time::sleep(Duration::from_secs(1)) => {
                    if self.workers.is_empty() && last_notice.elapsed() >= NO_WORKER_NOTICE {
                        warn!(generation, pending = round.remaining, "no worker alive; waiting for one (nothing is lost)");
                        last_notice = Instant::now();
                    }
                }
            }
        }
        Ok(round
            .results
            .into_iter()
            .map(|r| r.expect("every task has a result"))
            .collect())
    }

    fn count_rejected(&mut self, reasons: &[String]) {
        for reason in reasons {
            self.counters.malformed_replies += 1;
            warn!(%reason, "reply rejected");
        }
    }

    /// Settles one answered (or failed) lease: returns the evaluation if it is the first valid
    /// one for its task, re-queues the task if it failed.
    fn on_done(
        &mut self,
        round: &mut Round,
        attempt: u64,
        result: Result<EvalReply, Failure>,
        rejected: Vec<String>,
    ) -> Result<Option<(usize, Evaluation)>, DispatchError> {
        self.count_rejected(&rejected);
        let Some(lease) = self.leases.remove(&attempt) else {
            self.counters.stale_replies += 1;
            return Ok(None);
        };
        if let Some(w) = self.workers.get_mut(&lease.worker) {
            w.in_flight = w.in_flight.saturating_sub(1);
        }
        if lease.generation != round.generation {
            self.counters.stale_replies += 1;
            return Ok(None);
        }
        let index = lease.index;
        let reason = match result {
            Ok(EvalReply {
                outcome: Ok(evaluation),
                ..
            }) if evaluation.fitness.is_finite() => {
                if let Some(w) = self.workers.get_mut(&lease.worker) {
                    w.suspect = false;
                }
                if round.results[index].is_some() {
                    self.counters.duplicate_replies += 1;
                    return Ok(None);
                }
                self.clock.observe(lease.started.elapsed());
                return Ok(Some((index, evaluation)));
            }
            _ if round.results[index].is_some() => return Ok(None),
            Ok(EvalReply {
                outcome: Ok(evaluation),
                ..
            }) => {
                self.counters.malformed_replies += 1;
                format!("fitness {} is not a finite number", evaluation.fitness)
            }
            Ok(EvalReply {
                outcome: Err(reason),
                ..
            }) => {
                self.counters.failed_evaluations += 1;
                reason
            }
            Err(Failure::TimedOut) => {
                self.counters.timeouts += 1;
                if let Some(w) = self.workers.get_mut(&lease.worker) {
                    w.suspect = true;
                }
                warn!(worker = %lease.worker, index, lease_ms = self.clock.lease().as_millis() as u64, "evaluation timed out; sending it again");
                String::new()
            }
            Err(Failure::NoReply) => {
                self.counters.lost_replies += 1;
                debug!(worker = %lease.worker, index, "no reply; sending it again");
                String::new()
            }
            Err(Failure::Rejected(reason)) => {
                self.counters.refused_by_worker += 1;
                reason
            }
        };
        if !reason.is_empty() {
            warn!(worker = %lease.worker, index, %reason, "evaluation failed; sending it again");
            round.errors[index] += 1;
            if round.errors[index] >= MAX_ERRORS_PER_EVALUATION {
                return Err(DispatchError::Failing {
                    generation: round.generation,
                    index,
                    tries: round.errors[index],
                    reason,
                });
            }
        }
        if !self
            .leases
            .values()
            .any(|l| l.generation == round.generation && l.index == index)
        {
            round.queue.push_front(index);
            self.counters.redispatched += 1;
        }
        Ok(None)
    }

    /// Leases queued tasks to workers with free capacity, least loaded first. With the queue
    /// empty, an idle worker takes a duplicate of the oldest straggler (first valid reply wins).
    fn assign(&mut self, tasks: &[Task], round: &mut Round) {
        loop {
            while round
                .queue
                .front()
                .is_some_and(|&i| round.results[i].is_some())
            {
                round.queue.pop_front();
            }
            let Some((worker, idle)) = self.pick_worker() else {
                return;
            };
            let index = match round.queue.pop_front() {
                Some(index) => index,
                None if idle => match self.straggler(round) {
                    Some(index) => {
                        self.counters.straggler_duplicates += 1;
                        index
                    }
                    None => return,
                },
                None => return,
            };
            self.send(worker, round.generation, index, &tasks[index]);
        }
    }

    /// The worker with the most free capacity, and whether it is idle.
    fn pick_worker(&self) -> Option<(String, bool)> {
        self.workers
            .iter()
            .filter(|(_, w)| w.in_flight < w.capacity())
            .min_by(|(a_id, a), (b_id, b)| {
                (a.in_flight * b.capacity())
                    .cmp(&(b.in_flight * a.capacity()))
                    .then(a_id.cmp(b_id))
            })
            .map(|(id, w)| (id.clone(), w.in_flight == 0 && !w.suspect))
    }

    /// The task of this round leased once, longest ago, and for longer than a typical evaluation.
    fn straggler(&self, round: &Round) -> Option<usize> {
        let typical = self.clock.typical()?;
        let mut count: HashMap<usize, (usize, Instant)> = HashMap::new();
        for l in self
            .leases
            .values()
            .filter(|l| l.generation == round.generation)
        {
            let e = count.entry(l.index).or_insert((0, l.started));
            e.0 += 1;
            e.1 = e.1.min(l.started);
        }
        count
            .into_iter()
            .filter(|(i, (n, started))| {
                *n == 1 && round.results[*i].is_none() && started.elapsed() > typical
            })
            .min_by_key(|(i, (_, started))| (*started, *i))
            .map(|(i, _)| i)
    }

    fn send(&mut self, worker: String, generation: u32, index: usize, task: &Task) {
        if let Some(w) = self.workers.get_mut(&worker) {
            w.in_flight += 1;
        }
        let attempt = self.next_attempt;
        self.next_attempt += 1;
        self.counters.dispatched += 1;
        let id = eval_id(generation, index);
        let request = Message::Evaluate(EvalRequest {
            run_id: self.run_id.clone(),
            job_digest: self.job_digest.clone(),
            eval_id: id,
            genome: task.genome.clone(),
            seed: task.seed,
            phase: task.phase,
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
            let (result, rejected) =
                request_evaluation(&session, &worker, id, frame, lease, tx.clone()).await;
            let _ = tx.send(Event::Done {
                attempt,
                result,
                rejected,
            });
        });
    }

    /// A worker appeared (hello sent) or disappeared (returns its id).
    fn on_liveliness(&mut self, sample: Sample) -> Option<String> {
        let id = keys::worker_id_of(sample.key_expr().as_str())?.to_string();
        match sample.kind() {
            SampleKind::Put => {
                let session = self.session.clone();
                let tx = self.events_tx.clone();
                // The worker hears who asks, so it can say why it is refused.
                let ours = Envelope::encode(&Message::Hello(WorkerHello {
                    worker_id: format!("coordinator of run {}", self.run_id),
                    slots: 0,
                    simulator: self.simulator.clone(),
                }))
                .expect("a hello encodes");
                tokio::spawn(async move {
                    let hello = request_hello(&session, &id, ours).await;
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

/// Sends one query and reads its replies until a valid one. Anyone on the bus can answer on a
/// worker's key, so a reply that does not decode or does not answer this query is rejected
/// (and reported in the second value), not taken. With `late`, replies still arriving after the
/// valid one are read to the end of the stream and reported there as [`Event::Rejected`].
async fn query<T>(
    session: &Session,
    key: String,
    frame: Vec<u8>,
    timeout: Duration,
    late: Option<mpsc::UnboundedSender<Event>>,
    mut accept: impl FnMut(Message) -> Result<T, String>,
) -> (Result<T, Failure>, Vec<String>) {
    let mut rejected = Vec::new();
    let replies = match session
        .get(key)
        .payload(frame)
        .consolidation(ConsolidationMode::None)
        .target(QueryTarget::All)
        .timeout(timeout)
        .await
    {
        Ok(replies) => replies,
        Err(e) => {
            return (
                Err(Failure::Rejected(format!("query failed: {e}"))),
                rejected,
            )
        }
    };
    let mut timed_out = false;
    while let Ok(reply) = replies.recv_async().await {
        match judge(reply, &mut accept) {
            Judged::Valid(value) => {
                if let Some(tx) = late {
                    tokio::spawn(async move {
                        let mut after = Vec::new();
                        while let Ok(reply) = replies.recv_async().await {
                            if let Judged::Rejected(reason) =
                                judge(reply, &mut |_| Err::<(), _>("a second reply".into()))
                            {
                                after.push(reason);
                            }
                        }
                        if !after.is_empty() {
                            let _ = tx.send(Event::Rejected(after));
                        }
                    });
                }
                return (Ok(value), rejected);
            }
            Judged::Rejected(reason) => rejected.push(reason),
            Judged::TimedOut => timed_out = true,
        }
    }
    let failure = match rejected.last() {
        Some(reason) => Failure::Rejected(reason.clone()),
        None if timed_out => Failure::TimedOut,
        None => Failure::NoReply,
    };
    (Err(failure), rejected)
}

enum Judged<T> {
    Valid(T),
    Rejected(String),
    TimedOut,
}

fn judge<T>(
    reply: zenoh::query::Reply,
    accept: &mut impl FnMut(Message) -> Result<T, String>,
) -> Judged<T> {
    match reply.into_result() {
        Ok(sample) => match Envelope::decode(&sample.payload().to_bytes()) {
            Ok(message) => match accept(message) {
                Ok(value) => Judged::Valid(value),
                Err(reason) => Judged::Rejected(reason),
            },
            Err(e) => Judged::Rejected(e.to_string()),
        },
        Err(e) => {
            let text = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
            if text.contains("Timeout") {
                Judged::TimedOut
            } else {
                Judged::Rejected(text)
            }
        }
    }
}

async fn request_evaluation(
    session: &Session,
    worker: &str,
    eval_id: u64,
    frame: Vec<u8>,
    lease: Duration,
    late: mpsc::UnboundedSender<Event>,
) -> (Result<EvalReply, Failure>, Vec<String>) {
    // Only a finite evaluation of this very request is taken: anything else (another peer's
    // answer on the same key included) is set aside, and reported if no valid reply comes.
    query(
        session,
        keys::worker_eval(worker),
        frame,
        lease,
        Some(late),
        |m| match m {
            Message::Reply(r) if r.eval_id != eval_id => Err(format!(
                "a reply for evaluation {} to a request for {eval_id}",
                r.eval_id
            )),
            Message::Reply(EvalReply { outcome: Ok(e), .. }) if !e.fitness.is_finite() => {
                Err(format!("fitness {} is not a finite number", e.fitness))
            }
            Message::Reply(EvalReply {
                outcome: Err(reason),
                worker_id,
                ..
            }) => Err(format!("worker {worker_id} could not evaluate: {reason}")),
            Message::Reply(r) => Ok(r),
            Message::Refused(reason) => Err(format!("refused: {reason}")),
            other => Err(format!(
                "{} instead of an evaluation reply",
                protocol::message::kind(&other)
            )),
        },
    )
    .await
}

/// Asks a new worker who it is. Its liveliness token may reach us before its queryables'
/// declarations do, so an empty answer is tried again a few times.
async fn request_hello(
    session: &Session,
    worker: &str,
    ours: Vec<u8>,
) -> Result<WorkerHello, String> {
    const TRIES: u32 = 5;
    for attempt in 1..=TRIES {
        let (hello, _) = query(
            session,
            keys::worker_hello(worker),
            ours.clone(),
            Duration::from_secs(5),
            None,
            |m| match m {
                Message::Hello(h) => Ok(h),
                other => Err(format!(
                    "{} instead of a hello",
                    protocol::message::kind(&other)
                )),
            },
        )
        .await;
        match hello {
            Ok(h) => return Ok(h),
            Err(Failure::NoReply) if attempt < TRIES => {
                tokio::time::sleep(Duration::from_millis(200)).await
            }
            Err(Failure::NoReply) => return Err("never answered its hello".into()),
            Err(Failure::TimedOut) => return Err("did not answer its hello in time".into()),
            Err(Failure::Rejected(reason)) => return Err(reason),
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
