//! Sans-IO scheduling of a generation's evaluations: worker events and replies in, requests out.
//!
//! The [`Scheduler`] owns the workers' states, the requests in flight (leases) and the round of
//! evaluations being made; it knows nothing of tokio or Zenoh. Its caller tells it what
//! happened ([`Event`]) and when (an injected [`Time`]), and carries out what it answers
//! ([`Command`]): the bus loop in `dispatch.rs` in a run, a seeded simulation in the tests.
//!
//! A request carries a batch of evaluations, sized from the evaluation times workers report so
//! that one request holds about [`BATCH_WORK`] of work, and split evenly over the free slots. A
//! request is settled (its worker's slot freed) when it is answered, when its reply stream ends,
//! when its lease expires, or when its worker leaves; evaluations it did not answer go back to
//! the queue unless another request still holds them. With the queue empty, an idle worker takes
//! a copy of a request that has run [`STRAGGLER_FACTOR`] times longer than expected; the first
//! valid answer wins.

use protocol::message::{EvalItem, EvalReply, EvalRequest, Score, WorkerHello};
use protocol::{Envelope, Message, MessageError};
use std::collections::{BTreeMap, VecDeque};
use std::time::Duration;
use tracing::{debug, info, warn};

/// The scheduler's clock: time since its caller's origin (process start, or simulation start).
pub type Time = Duration;

/// An evaluation whose requests keep failing stops the run after this many failures.
pub const MAX_ERRORS_PER_EVALUATION: u32 = 5;
/// A request carries at most this many evaluations.
pub const MAX_BATCH: usize = 256;
/// Once evaluation times are known, a request carries about this much work.
pub const BATCH_WORK: Duration = Duration::from_millis(10);
/// Below this typical evaluation time (or while it is unknown) a worker may hold one request
/// more than its slots: the round trip is then a real share of a request. Above it, a request
/// queued behind a long one on a busy worker would only wait there while others idle.
pub const PIPELINE_BELOW: Duration = Duration::from_millis(1);
/// A request is copied to an idle worker once it has run this many times as long as expected,
/// and at least [`STRAGGLER_FLOOR`] (a worker descheduled for a time slice is no straggler).
pub const STRAGGLER_FACTOR: u32 = 3;
pub const STRAGGLER_FLOOR: Duration = Duration::from_millis(50);

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("evaluation {index} of generation {generation} failed {tries} times; last: {reason}")]
pub struct Failing {
    pub generation: u32,
    pub index: usize,
    pub tries: u32,
    pub reason: String,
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

/// Counts of what the scheduler sent, refused or repeated, reported in `summary.toml`.
#[derive(Debug, Default, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Counters {
    /// Requests sent (each carries one or more evaluations).
    pub requests: u64,
    /// Evaluations sent, copies included.
    pub dispatched: u64,
    /// Evaluations put back in the queue because their request failed.
    pub redispatched: u64,
    /// Requests whose lease expired before their answer.
    pub timeouts: u64,
    /// Requests whose reply stream ended without their answer (the worker died).
    pub lost_replies: u64,
    /// Valid results for an evaluation already accepted (the answer to a straggler's copy).
    pub duplicate_replies: u64,
    /// Replies to a request already settled, or of an earlier generation.
    pub stale_replies: u64,
    /// Replies that are not an answer to their request (undecodable, from someone else,
    /// other evaluations, non-finite fitness, an error reply).
    pub malformed_replies: u64,
    /// Refusals of a request by the worker (unknown job, protocol version).
    pub refused_by_worker: u64,
    /// Evaluations a worker answered with a failure (an error or a panic).
    pub failed_evaluations: u64,
    /// Workers refused at their hello (another simulator build, no valid hello).
    pub refused_workers: u64,
    /// Evaluations sent as copies of ones still running elsewhere.
    pub straggler_duplicates: u64,
}

/// The lease and the typical evaluation time, both measured: until enough evaluation times are
/// known the lease is `initial`; then `factor ×` the slowest recent evaluation time per
/// evaluation the worker has to make, at least `floor`.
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

    /// One evaluation took `took` on its worker.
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

    /// The lease of a request whose worker has `evaluations` to make before it can answer.
    pub fn lease(&self, evaluations: usize) -> Duration {
        if self.recent.len() < Self::MIN_SAMPLES {
            return self.initial;
        }
        let slowest = self.recent.iter().max().copied().unwrap_or_default();
        (slowest * self.factor * evaluations.max(1) as u32).max(self.floor)
    }
}

/// The evaluation id of individual `index` of `generation`: a reply names what it answers.
pub fn eval_id(generation: u32, index: usize) -> u64 {
    (u64::from(generation) << 32) | index as u64
}

/// One request on the bus, named by the scheduler.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct QueryId(pub u64);

/// Why a worker has no valid hello.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum HelloFailure {
    #[error("it never answered its hello")]
    NoAnswer,
    #[error("its hello is not valid: {0}")]
    Invalid(String),
}

/// What happened, as the bus (or a simulation) saw it.
#[derive(Debug, Clone)]
pub enum Event {
    /// A worker appeared and answered its hello, or failed to.
    Hello {
        worker: String,
        hello: Result<WorkerHello, HelloFailure>,
    },
    /// A worker's liveliness ended (it stopped, died, or hung past the bus's lease).
    Left { worker: String },
    /// One reply to a request: its frame, or an error reply with its text.
    Reply {
        query: QueryId,
        reply: Result<Vec<u8>, String>,
    },
    /// A request's reply stream ended.
    Ended { query: QueryId },
    /// Time passed (a lease may have expired, a request may have become a straggler).
    Tick,
}

/// What the scheduler wants done.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// Send `request` to `worker` as request `query`; its answer is due within `lease`.
    Send {
        query: QueryId,
        worker: String,
        request: EvalRequest,
        lease: Duration,
    },
    /// Stop reading request `query`'s replies: it is settled.
    Cancel { query: QueryId },
    /// The evaluation of task `index` of the round: accepted, once.
    Record { index: usize, score: Score },
    /// An evaluation keeps failing; the run cannot go on.
    GiveUp(Failing),
}

#[derive(Debug)]
struct WorkerState {
    slots: usize,
    /// Requests in flight.
    requests: usize,
    /// After a time-out the worker gets one request at a time until it answers again.
    suspect: bool,
}

impl WorkerState {
    /// Requests it may hold: with `pipelined`, one more than its slots hides the round trip.
    fn capacity(&self, pipelined: bool) -> usize {
        match (self.suspect, pipelined) {
            (true, _) => 1,
            (false, true) => self.slots + 1,
            (false, false) => self.slots,
        }
    }

    /// Slots it has free, for sharing a batch out.
    fn free_slots(&self) -> usize {
        let slots = if self.suspect { 1 } else { self.slots };
        slots.saturating_sub(self.requests)
    }
}

/// One evaluation of a request.
#[derive(Debug)]
struct Item {
    /// The task's position in its round.
    index: usize,
    eval_id: u64,
    answered: bool,
    failure: Option<String>,
}

/// A request in flight.
#[derive(Debug)]
struct Lease {
    worker: String,
    generation: u32,
    items: Vec<Item>,
    started: Time,
    deadline: Time,
    /// How long its answer should take (its evaluations and those ahead of it on the worker).
    expected: Duration,
    /// The worker refused it; the reason.
    refused: Option<String>,
}

/// One generation's evaluations.
struct Round {
    generation: u32,
    tasks: Vec<Task>,
    results: Vec<Option<Score>>,
    remaining: usize,
    queue: VecDeque<usize>,
    /// Live requests holding each task.
    holders: Vec<u32>,
    /// Failed requests per task (refusals and worker failures, not time-outs or deaths).
    errors: Vec<u32>,
    /// A task failed too often: nothing more is sent.
    given_up: bool,
}

/// How a request was settled.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Settled {
    Answered,
    Ended,
    Expired,
    WorkerLeft,
}

/// The sans-IO dispatch of evaluations; one per run.
pub struct Scheduler {
    run_id: String,
    job_digest: String,
    simulator: String,
    workers: BTreeMap<String, WorkerState>,
    leases: BTreeMap<QueryId, Lease>,
    /// Answered requests whose reply stream is still open, to judge what else comes on it.
    streaming: BTreeMap<QueryId, Lease>,
    next_query: u64,
    round: Option<Round>,
    pub clock: LeaseClock,
    pub counters: Counters,
}

impl Scheduler {
    pub fn new(run_id: String, job_digest: String, simulator: String, initial: Duration) -> Self {
        Self {
            run_id,
            job_digest,
            simulator,
            workers: BTreeMap::new(),
            leases: BTreeMap::new(),
            streaming: BTreeMap::new(),
            next_query: 0,
            round: None,
            clock: LeaseClock::new(initial),
            counters: Counters::default(),
        }
    }

    /// Workers alive and accepted.
    pub fn worker_count(&self) -> usize {
        self.workers.len()
    }

    /// Whether every task of the current round has its evaluation (true without a round).
    pub fn round_done(&self) -> bool {
        self.round.as_ref().is_none_or(|r| r.remaining == 0)
    }

    /// Starts evaluating one generation's tasks; [`Command::Record`] and [`Failing`] name a
    /// task by its [`Task::index`].
    pub fn start_round(&mut self, now: Time, generation: u32, tasks: Vec<Task>) -> Vec<Command> {
        let n = tasks.len();
        self.round = Some(Round {
            generation,
            tasks,
            results: vec![None; n],
            remaining: n,
            queue: (0..n).collect(),
            holders: vec![0; n],
            errors: vec![0; n],
            given_up: false,
        });
        let mut out = Vec::new();
        self.assign(now, &mut out);
        out
    }

    /// The scheduler's answer to `event` at `now`.
    pub fn handle(&mut self, now: Time, event: Event) -> Vec<Command> {
        let mut out = Vec::new();
        match event {
            Event::Hello { worker, hello } => self.on_hello(worker, hello),
            Event::Left { worker } => self.on_left(&worker, &mut out),
            Event::Reply { query, reply } => self.on_reply(query, reply, &mut out),
            Event::Ended { query } => {
                self.streaming.remove(&query);
                if self.leases.contains_key(&query) {
                    self.settle(query, Settled::Ended, &mut out);
                }
            }
            Event::Tick => {}
        }
        self.expire(now, &mut out);
        self.assign(now, &mut out);
        out
    }

    /// When the scheduler next needs a [`Event::Tick`]: a lease's expiry, or a request's
    /// becoming a straggler while a worker is idle and nothing is queued.
    pub fn next_wakeup(&self) -> Option<Time> {
        let expiry = self.leases.values().map(|l| l.deadline).min();
        let straggler = match &self.round {
            Some(r) if self.idle_worker().is_some() && queued(r) == 0 => self
                .leases
                .values()
                .filter(|l| !open_items(r, l).is_empty())
                .map(|l| l.started + (l.expected * STRAGGLER_FACTOR).max(STRAGGLER_FLOOR))
                .min(),
            _ => None,
        };
        [expiry, straggler].into_iter().flatten().min()
    }

    fn on_hello(&mut self, worker: String, hello: Result<WorkerHello, HelloFailure>) {
        match hello {
            Ok(h) if h.simulator == self.simulator => {
                let slots = h.slots.max(1) as usize;
                let state = self.workers.entry(worker.clone()).or_insert(WorkerState {
                    slots,
                    requests: 0,
                    suspect: false,
                });
                state.slots = slots;
                info!(worker = %worker, slots, alive = self.workers.len(), "worker joined");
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

    fn on_left(&mut self, worker: &str, out: &mut Vec<Command>) {
        if self.workers.remove(worker).is_none() {
            return;
        }
        info!(worker = %worker, alive = self.workers.len(), "worker gone");
        let gone: Vec<QueryId> = self
            .leases
            .iter()
            .filter(|(_, l)| l.worker == worker)
            .map(|(q, _)| *q)
            .collect();
        for query in gone {
            out.push(Command::Cancel { query });
            self.settle(query, Settled::WorkerLeft, out);
        }
    }

    fn on_reply(&mut self, query: QueryId, reply: Result<Vec<u8>, String>, out: &mut Vec<Command>) {
        let message = reply.map(|frame| Envelope::decode(&frame));
        let Some(lease) = self.leases.get_mut(&query) else {
            return self.after_answer(query, message);
        };
        let message = match message {
            Ok(Ok(message)) => message,
            Ok(Err(e)) => return self.malformed(query, e.to_string()),
            Err(text) => return self.malformed(query, format!("an error reply: {text}")),
        };
        match message {
            Message::Reply(reply) => {
                let current = self.round.as_ref().map(|r| r.generation);
                match judge(lease, &reply) {
                    Err(reason) => self.malformed(query, reason),
                    Ok(()) if current == Some(lease.generation) => {
                        self.on_answer(query, reply, out)
                    }
                    Ok(()) => {
                        // An answer for a generation already complete: only its slot matters.
                        self.counters.stale_replies += 1;
                        self.settle(query, Settled::Answered, out)
                    }
                }
            }
            Message::Refused(reason) => {
                self.counters.refused_by_worker += 1;
                warn!(worker = %lease.worker, %reason, "request refused");
                lease.refused = Some(reason);
            }
            other => {
                let reason = format!("{} instead of a reply", protocol::message::kind(&other));
                self.malformed(query, reason)
            }
        }
    }

    /// A reply on a request already answered (its stream still open), or on one unknown.
    fn after_answer(
        &mut self,
        query: QueryId,
        message: Result<Result<Message, MessageError>, String>,
    ) {
        let Some(lease) = self.streaming.get(&query) else {
            self.counters.stale_replies += 1;
            return;
        };
        match message {
            Ok(Ok(Message::Reply(r))) if judge(lease, &r).is_ok() => {
                self.counters.stale_replies += 1
            }
            Ok(Ok(Message::Refused(_))) => self.counters.refused_by_worker += 1,
            Ok(Ok(other)) => {
                let reason = format!("{} after the answer", protocol::message::kind(&other));
                self.malformed(query, reason)
            }
            Ok(Err(e)) => self.malformed(query, e.to_string()),
            Err(text) => self.malformed(query, format!("an error reply: {text}")),
        }
    }

    fn malformed(&mut self, query: QueryId, reason: String) {
        self.counters.malformed_replies += 1;
        warn!(query = query.0, %reason, "reply rejected");
    }

    /// Takes a judged answer to request `query` of the current round.
    fn on_answer(&mut self, query: QueryId, reply: EvalReply, out: &mut Vec<Command>) {
        let lease = self.leases.get_mut(&query).expect("the request is live");
        let round = self
            .round
            .as_mut()
            .expect("the answer is of the current round");
        for (item, result) in lease.items.iter_mut().zip(reply.results) {
            item.answered = true;
            match result.outcome {
                Ok(score) => {
                    self.clock.observe(Duration::from_micros(result.micros));
                    if round.results[item.index].is_some() {
                        self.counters.duplicate_replies += 1;
                        continue;
                    }
                    round.results[item.index] = Some(score);
                    round.remaining -= 1;
                    out.push(Command::Record {
                        index: round.tasks[item.index].index,
                        score,
                    });
                }
                Err(failure) => {
                    self.counters.failed_evaluations += 1;
                    warn!(worker = %lease.worker, index = item.index, %failure, "evaluation failed");
                    item.failure = Some(failure.to_string());
                }
            }
        }
        if let Some(w) = self.workers.get_mut(&lease.worker) {
            w.suspect = false;
        }
        self.settle(query, Settled::Answered, out);
    }

    /// Expires the leases due by `now`.
    fn expire(&mut self, now: Time, out: &mut Vec<Command>) {
        let due: Vec<QueryId> = self
            .leases
            .iter()
            .filter(|(_, l)| l.deadline <= now)
            .map(|(q, _)| *q)
            .collect();
        for query in due {
            let lease = &self.leases[&query];
            self.counters.timeouts += 1;
            warn!(worker = %lease.worker, query = query.0, evaluations = lease.items.len(), lease_ms = (lease.deadline - lease.started).as_millis() as u64, "request timed out; sending its evaluations again");
            if let Some(w) = self.workers.get_mut(&lease.worker) {
                w.suspect = true;
            }
            out.push(Command::Cancel { query });
            self.settle(query, Settled::Expired, out);
        }
    }

    /// Frees request `query`'s slot; its evaluations without an answer go back to the queue
    /// unless another request holds them. A failed or refused one counts towards giving up.
    fn settle(&mut self, query: QueryId, how: Settled, out: &mut Vec<Command>) {
        let lease = self.leases.remove(&query).expect("a live request");
        if let Some(w) = self.workers.get_mut(&lease.worker) {
            w.requests -= 1;
        }
        if how == Settled::Ended && lease.refused.is_none() {
            self.counters.lost_replies += 1;
            debug!(worker = %lease.worker, query = query.0, "no reply; sending its evaluations again");
        }
        self.release(&lease, out);
        if how == Settled::Answered {
            self.streaming.insert(query, lease);
        }
    }

    /// Gives a settled request's tasks back to its round: re-queued unless answered or held
    /// elsewhere, a failure counted towards giving up.
    fn release(&mut self, lease: &Lease, out: &mut Vec<Command>) {
        let Some(round) = self
            .round
            .as_mut()
            .filter(|r| r.generation == lease.generation)
        else {
            return;
        };
        for item in &lease.items {
            round.holders[item.index] -= 1;
            let reason = item.failure.clone().or_else(|| {
                (!item.answered)
                    .then(|| lease.refused.as_ref().map(|r| format!("refused: {r}")))
                    .flatten()
            });
            if let Some(reason) = reason.filter(|_| round.results[item.index].is_none()) {
                round.errors[item.index] += 1;
                let tries = round.errors[item.index];
                if tries >= MAX_ERRORS_PER_EVALUATION {
                    round.given_up = true;
                    out.push(Command::GiveUp(Failing {
                        generation: round.generation,
                        index: round.tasks[item.index].index,
                        tries,
                        reason,
                    }));
                }
            }
            if round.results[item.index].is_none() && round.holders[item.index] == 0 {
                round.queue.push_front(item.index);
                self.counters.redispatched += 1;
            }
        }
    }

    /// Leases queued tasks to workers with free capacity, least loaded first, in batches split
    /// evenly over the free slots. With the queue empty, an idle worker takes a copy of a
    /// straggler.
    fn assign(&mut self, now: Time, out: &mut Vec<Command>) {
        if self.round_done() || self.round.as_ref().is_some_and(|r| r.given_up) {
            return;
        }
        let mut free: usize = self.workers.values().map(WorkerState::free_slots).sum();
        let by_time = self.batch_by_time();
        loop {
            let round = self.round.as_mut().expect("a round in progress");
            let waiting = queued(round);
            let (worker, indices) = if waiting > 0 {
                let Some(worker) = self.pick_worker() else {
                    return;
                };
                let n = waiting.div_ceil(free.max(1)).min(by_time).max(1);
                free = free.saturating_sub(1);
                (worker, self.next_batch(n))
            } else {
                let Some(worker) = self.idle_worker() else {
                    return;
                };
                let Some(indices) = self.straggler(now) else {
                    return;
                };
                self.counters.straggler_duplicates += indices.len() as u64;
                (worker, indices)
            };
            self.send(now, worker, indices, out);
        }
    }

    /// Takes up to `n` eligible tasks from the front of the queue.
    fn next_batch(&mut self, n: usize) -> Vec<usize> {
        let round = self.round.as_mut().expect("a round in progress");
        let mut batch = Vec::with_capacity(n);
        while batch.len() < n {
            let Some(i) = round.queue.pop_front() else {
                break;
            };
            if round.results[i].is_none() && round.holders[i] == 0 && !batch.contains(&i) {
                batch.push(i);
            }
        }
        batch
    }

    /// Evaluations per request that make about [`BATCH_WORK`] (1 until times are known).
    fn batch_by_time(&self) -> usize {
        self.clock.typical().map_or(1, |t| {
            let n = BATCH_WORK.as_nanos() / t.as_nanos().max(1);
            (n as usize).clamp(1, MAX_BATCH)
        })
    }

    /// The worker with the most free capacity (ties to the first id).
    fn pick_worker(&self) -> Option<String> {
        let pipelined = self.clock.typical().is_none_or(|t| t < PIPELINE_BELOW);
        self.workers
            .iter()
            .filter(|(_, w)| w.requests < w.capacity(pipelined))
            .min_by(|(a_id, a), (b_id, b)| {
                (a.requests * b.capacity(pipelined))
                    .cmp(&(b.requests * a.capacity(pipelined)))
                    .then(a_id.cmp(b_id))
            })
            .map(|(id, _)| id.clone())
    }

    /// The first worker with nothing to do that is not suspect.
    fn idle_worker(&self) -> Option<String> {
        self.workers
            .iter()
            .find(|(_, w)| w.requests == 0 && !w.suspect)
            .map(|(id, _)| id.clone())
    }

    /// The unanswered, singly held tasks of the oldest request of this round that has run
    /// [`STRAGGLER_FACTOR`] times as long as expected.
    fn straggler(&self, now: Time) -> Option<Vec<usize>> {
        let round = self.round.as_ref()?;
        self.leases
            .values()
            .filter(|l| now >= l.started + (l.expected * STRAGGLER_FACTOR).max(STRAGGLER_FLOOR))
            .map(|l| (l.started, open_items(round, l)))
            .filter(|(_, open)| !open.is_empty())
            .min_by_key(|(started, _)| *started)
            .map(|(_, open)| open)
    }

    fn send(&mut self, now: Time, worker: String, indices: Vec<usize>, out: &mut Vec<Command>) {
        let round = self.round.as_mut().expect("a round to send from");
        let state = self.workers.get_mut(&worker).expect("a known worker");
        // Evaluations ahead of this request on the worker, per slot.
        let ahead: usize = self
            .leases
            .values()
            .filter(|l| l.worker == worker)
            .map(|l| l.items.len())
            .sum::<usize>()
            / state.slots;
        state.requests += 1;
        let typical = self.clock.typical().unwrap_or(self.clock.initial);
        let n = indices.len();
        let lease = self.clock.lease(ahead + n);
        let evals: Vec<EvalItem> = indices
            .iter()
            .map(|&i| {
                round.holders[i] += 1;
                let t = &round.tasks[i];
                EvalItem {
                    eval_id: eval_id(round.generation, t.index),
                    genome: t.genome.clone(),
                    seed: t.seed,
                    phase: t.phase,
                }
            })
            .collect();
        let query = QueryId(self.next_query);
        self.next_query += 1;
        self.counters.requests += 1;
        self.counters.dispatched += indices.len() as u64;
        self.leases.insert(
            query,
            Lease {
                worker: worker.clone(),
                generation: round.generation,
                items: indices
                    .iter()
                    .zip(&evals)
                    .map(|(&index, e)| Item {
                        index,
                        eval_id: e.eval_id,
                        answered: false,
                        failure: None,
                    })
                    .collect(),
                started: now,
                deadline: now + lease,
                expected: typical * (ahead + n) as u32,
                refused: None,
            },
        );
        let request = EvalRequest {
            run_id: self.run_id.clone(),
            job_digest: self.job_digest.clone(),
            evals,
        };
        out.push(Command::Send {
            query,
            worker,
            request,
            lease,
        });
    }
}

/// Whether `reply` answers `lease`: from its worker, its evaluations in order, finite fitness.
fn judge(lease: &Lease, reply: &EvalReply) -> Result<(), String> {
    if reply.worker_id != lease.worker {
        return Err(format!(
            "a reply from {} to a request to {}",
            reply.worker_id, lease.worker
        ));
    }
    if reply.results.len() != lease.items.len() {
        return Err(format!(
            "{} results to a request of {} evaluations",
            reply.results.len(),
            lease.items.len()
        ));
    }
    for (item, result) in lease.items.iter().zip(&reply.results) {
        if result.eval_id != item.eval_id {
            return Err(format!(
                "a result for evaluation {} where {} was asked",
                result.eval_id, item.eval_id
            ));
        }
        if let Ok(score) = &result.outcome {
            if !score.fitness.is_finite() {
                return Err(format!("fitness {} is not a finite number", score.fitness));
            }
        }
    }
    Ok(())
}

/// Eligible queued tasks: without a result and held by no request.
fn queued(round: &Round) -> usize {
    round
        .queue
        .iter()
        .filter(|&&i| round.results[i].is_none() && round.holders[i] == 0)
        .count()
}

/// A request's tasks of `round` that a copy could take: without a result, held by it alone.
fn open_items(round: &Round, lease: &Lease) -> Vec<usize> {
    if lease.generation != round.generation {
        return Vec::new();
    }
    lease
        .items
        .iter()
        .map(|i| i.index)
        .filter(|&i| round.results[i].is_none() && round.holders[i] == 1)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::message::EvalFailure;

    #[test]
    fn lease_follows_measured_times() {
        let mut c = LeaseClock::new(Duration::from_secs(30));
        assert_eq!(c.lease(1), Duration::from_secs(30));
        for ms in [100, 200, 300, 400] {
            c.observe(Duration::from_millis(ms));
        }
        assert_eq!(c.lease(1), Duration::from_secs(2));
        c.observe(Duration::from_millis(1000));
        assert_eq!(c.lease(1), Duration::from_secs(5));
        assert_eq!(c.lease(3), Duration::from_secs(15));
    }

    fn hello(worker: &str) -> Event {
        Event::Hello {
            worker: worker.into(),
            hello: Ok(WorkerHello {
                worker_id: worker.into(),
                slots: 1,
                simulator: "sim".into(),
            }),
        }
    }

    fn tasks(n: usize) -> Vec<Task> {
        (0..n)
            .map(|index| Task {
                index,
                genome: vec![index as f64],
                seed: index as u64,
                phase: 0,
            })
            .collect()
    }

    fn sends(commands: &[Command]) -> Vec<(QueryId, String, Vec<u64>)> {
        commands
            .iter()
            .filter_map(|c| match c {
                Command::Send {
                    query,
                    worker,
                    request,
                    ..
                } => Some((
                    *query,
                    worker.clone(),
                    request.evals.iter().map(|e| e.eval_id).collect(),
                )),
                _ => None,
            })
            .collect()
    }

    fn answer(
        worker: &str,
        ids: &[u64],
        outcome: impl Fn(u64) -> Result<Score, EvalFailure>,
    ) -> Vec<u8> {
        let results = ids
            .iter()
            .map(|&eval_id| protocol::message::EvalResult {
                eval_id,
                micros: 50,
                outcome: outcome(eval_id),
            })
            .collect();
        Envelope::encode(&Message::Reply(EvalReply {
            worker_id: worker.into(),
            results,
        }))
        .unwrap()
    }

    fn score(id: u64) -> Result<Score, EvalFailure> {
        Ok(Score {
            fitness: id as f64,
            exploded: false,
            not_finite: false,
            steps: 1,
        })
    }

    #[test]
    fn short_evaluations_travel_in_batches_split_evenly() {
        let mut s = Scheduler::new("r".into(), "d".into(), "sim".into(), Duration::from_secs(5));
        let t = Duration::ZERO;
        s.handle(t, hello("a"));
        s.handle(t, hello("b"));
        for _ in 0..8 {
            s.clock.observe(Duration::from_micros(50));
        }
        let out = s.start_round(t, 0, tasks(50));
        let sent = sends(&out);
        let sizes: Vec<usize> = sent.iter().map(|(_, _, ids)| ids.len()).collect();
        assert_eq!(sizes, vec![25, 25], "{sent:?}");
        assert_ne!(sent[0].1, sent[1].1);
        let mut recorded = 0;
        for (query, worker, ids) in sent {
            let reply = Ok(answer(&worker, &ids, score));
            let out = s.handle(t, Event::Reply { query, reply });
            recorded += out
                .iter()
                .filter(|c| matches!(c, Command::Record { .. }))
                .count();
        }
        assert_eq!(recorded, 50);
        assert!(s.round_done());
        assert_eq!((s.counters.requests, s.counters.dispatched), (2, 50));
    }

    #[test]
    fn a_workers_failure_is_a_failed_evaluation_sent_again_not_a_malformed_reply() {
        let mut s = Scheduler::new("r".into(), "d".into(), "sim".into(), Duration::from_secs(5));
        let t = Duration::ZERO;
        s.handle(t, hello("a"));
        let out = s.start_round(t, 3, tasks(1));
        let (query, worker, ids) = sends(&out).remove(0);
        let failed = |_| Err(EvalFailure::Panicked("boom".into()));
        let reply = Ok(answer(&worker, &ids, failed));
        let out = s.handle(t, Event::Reply { query, reply });
        assert_eq!(s.counters.failed_evaluations, 1);
        assert_eq!(s.counters.malformed_replies, 0);
        assert_eq!(s.counters.refused_by_worker, 0);
        assert_eq!(s.counters.redispatched, 1);
        assert_eq!(sends(&out).len(), 1, "sent again: {out:?}");
    }

    #[test]
    fn an_expired_lease_is_a_time_out_on_the_schedulers_own_clock() {
        let mut s = Scheduler::new("r".into(), "d".into(), "sim".into(), Duration::from_secs(5));
        s.handle(Duration::ZERO, hello("a"));
        let out = s.start_round(Duration::ZERO, 0, tasks(1));
        let (query, _, _) = sends(&out).remove(0);
        assert_eq!(s.next_wakeup(), Some(Duration::from_secs(5)));
        assert!(s.handle(Duration::from_secs(4), Event::Tick).is_empty());
        let out = s.handle(Duration::from_secs(5), Event::Tick);
        assert!(out.contains(&Command::Cancel { query }), "{out:?}");
        assert_eq!((s.counters.timeouts, s.counters.redispatched), (1, 1));
        // The worker is suspect, but it may still take the evaluation again, one at a time.
        assert_eq!(sends(&out).len(), 1);
    }

    #[test]
    fn eval_ids_name_generation_and_index() {
        assert_eq!(eval_id(0, 3), 3);
        assert_eq!(eval_id(2, 1), (2 << 32) | 1);
    }
}
