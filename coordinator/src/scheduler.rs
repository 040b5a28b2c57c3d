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
//!
//! With verification on (`verify.rs`), a result from a worker that is not trusted waits for a
//! second opinion from another worker before it is recorded (on probation, or when sampled); a
//! worker whose result differs from the accepted one is quarantined, and if any of its results
//! were taken on trust, the run is told to roll back to the generation of the oldest.

use crate::verify::{Verdict, Verifier, VerifyConfig};
use protocol::message::{EvalItem, EvalReply, EvalRequest, Score, WorkerHello};
use protocol::{Envelope, Message, MessageError};
use std::collections::{BTreeMap, BTreeSet, VecDeque};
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
    /// Evaluations sent again to check an untrusted worker's result (verification).
    pub repeated: u64,
    /// Untrusted workers' results that another worker's matched bit for bit: a repeat's, or
    /// that of a copy sent to take over from a straggler.
    pub confirmed: u64,
    /// Results that differed from the accepted one: a lie, or a broken worker.
    pub mismatches: u64,
    /// Workers quarantined for a mismatch; their later replies are not read.
    pub quarantined_workers: u64,
    /// Results of quarantined workers thrown away: waiting for a second opinion, or taken on
    /// trust (those roll the run back).
    pub discarded_results: u64,
    /// Times the run went back to an earlier generation's state to drop results taken on trust.
    pub rollbacks: u64,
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
    /// Results a quarantined worker gave, taken on trust, shaped generation `generation` and
    /// maybe later ones: restart from that generation's state. The round is dropped.
    RollBack { generation: u32 },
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
    /// The round it belongs to ([`Round::serial`]).
    round: u64,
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
    /// Distinguishes a generation evaluated again after a roll-back from its first attempt.
    serial: u64,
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
    /// Per task, results waiting for a second opinion (verification), by worker.
    opinions: Vec<Vec<(String, Score)>>,
    /// A repeat waits for a worker other than the one that answered; said once per round.
    told_waiting: bool,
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
    rounds: u64,
    round: Option<Round>,
    verifier: Verifier,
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
            rounds: 0,
            round: None,
            verifier: Verifier::new(VerifyConfig::off(), []),
            clock: LeaseClock::new(initial),
            counters: Counters::default(),
        }
    }

    /// Checks untrusted workers' results with `verifier` (off by default).
    pub fn with_verifier(mut self, verifier: Verifier) -> Self {
        self.verifier = verifier;
        self
    }

    /// The oldest generation whose state a roll-back may need (see [`Verifier::oldest_unconfirmed`]).
    pub fn oldest_unconfirmed(&self) -> Option<u32> {
        self.verifier.oldest_unconfirmed()
    }

    /// Whether `worker` was quarantined for a result that differed from the accepted one.
    pub fn is_quarantined(&self, worker: &str) -> bool {
        self.verifier.is_quarantined(worker)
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
        self.rounds += 1;
        self.round = Some(Round {
            serial: self.rounds,
            generation,
            tasks,
            results: vec![None; n],
            remaining: n,
            queue: (0..n).collect(),
            holders: vec![0; n],
            errors: vec![0; n],
            given_up: false,
            opinions: vec![Vec::new(); n],
            told_waiting: false,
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
            Ok(_) if self.verifier.is_quarantined(&worker) => {
                self.counters.refused_workers += 1;
                warn!(worker = %worker, "refusing worker: it is quarantined (a result of it differed from the accepted one)");
            }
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
        self.verifier.forget(worker);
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
                let current = self.round.as_ref().map(|r| r.serial);
                match judge(lease, &reply) {
                    Err(reason) => self.malformed(query, reason),
                    Ok(()) if current == Some(lease.round) => self.on_answer(query, reply, out),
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
        let mut liars = BTreeSet::new();
        for (item, result) in lease.items.iter_mut().zip(reply.results) {
            item.answered = true;
            match result.outcome {
                Ok(score) => {
                    self.clock.observe(Duration::from_micros(result.micros));
                    let mut opinion = Opinion {
                        round: &mut *round,
                        verifier: &mut self.verifier,
                        counters: &mut self.counters,
                        out: &mut *out,
                    };
                    liars.extend(opinion.take(item.index, &lease.worker, score));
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
        let back = liars.iter().filter_map(|l| self.quarantine(l, out)).min();
        if let Some(generation) = back {
            self.counters.rollbacks += 1;
            self.verifier.roll_back(generation);
            warn!(generation, "results taken on trust from a quarantined worker shaped generation {generation} on: rolling back to it");
            self.round = None;
            out.push(Command::RollBack { generation });
        }
    }

    /// Quarantines `worker` for a result that differed: drops it and its requests, throws
    /// away its results waiting for a second opinion; the oldest generation holding one of its
    /// results taken on trust (the run must roll back to it), if any.
    fn quarantine(&mut self, worker: &str, out: &mut Vec<Command>) -> Option<u32> {
        if self.verifier.is_quarantined(worker) {
            return None;
        }
        let (oldest, taken) = self.verifier.quarantine(worker);
        self.counters.quarantined_workers += 1;
        self.counters.discarded_results += u64::from(taken);
        warn!(worker, taken_on_trust = taken, "worker quarantined: its requests are cancelled, its later replies not read, its hello refused");
        self.on_left(worker, out);
        if let Some(round) = self.round.as_mut() {
            for opinions in &mut round.opinions {
                let before = opinions.len();
                opinions.retain(|(w, _)| w != worker);
                self.counters.discarded_results += (before - opinions.len()) as u64;
            }
        }
        oldest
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
        let Some(round) = self.round.as_mut().filter(|r| r.serial == lease.round) else {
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
                match item.answered && item.failure.is_none() {
                    true => self.counters.repeated += 1,
                    false => self.counters.redispatched += 1,
                }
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
        // Workers with room that may take none of the queued tasks (they gave the first opinion).
        let mut skip = BTreeSet::new();
        loop {
            let round = self.round.as_mut().expect("a round in progress");
            let waiting = queued(round);
            let (worker, indices) = if waiting > 0 {
                let Some(worker) = self.pick_worker(&skip) else {
                    return self.tell_waiting(&skip);
                };
                let n = waiting.div_ceil(free.max(1)).min(by_time).max(1);
                let batch = self.next_batch(n, &worker);
                if batch.is_empty() {
                    skip.insert(worker);
                    continue;
                }
                free = free.saturating_sub(1);
                (worker, batch)
            } else {
                let Some(worker) = self.idle_worker() else {
                    return;
                };
                let Some(indices) = self.straggler(now, &worker) else {
                    return;
                };
                self.counters.straggler_duplicates += indices.len() as u64;
                (worker, indices)
            };
            self.send(now, worker, indices, out);
        }
    }

    /// Says once per round that queued repeats wait for a worker other than the one whose
    /// result they check.
    fn tell_waiting(&mut self, skip: &BTreeSet<String>) {
        let round = self.round.as_mut().expect("a round in progress");
        if skip.len() == self.workers.len() && !skip.is_empty() && !round.told_waiting {
            round.told_waiting = true;
            let waiting = queued(round);
            warn!(waiting, workers = ?skip, "results wait for another worker to repeat them (verification is on for workers that are not this coordinator's own; start another, or --verify 0)");
        }
    }

    /// Takes up to `n` eligible tasks for `worker` from the front of the queue; a result
    /// waiting for a second opinion stays queued for another worker: a trusted one while one
    /// is here (so two colluding workers cannot confirm each other's lies).
    fn next_batch(&mut self, n: usize, worker: &str) -> Vec<usize> {
        let trusted_here = self.workers.keys().any(|w| self.verifier.is_trusted(w));
        let may_repeat = self.verifier.is_trusted(worker) || !trusted_here;
        let round = self.round.as_mut().expect("a round in progress");
        let mut batch = Vec::with_capacity(n);
        let mut theirs = Vec::new();
        while batch.len() < n {
            let Some(i) = round.queue.pop_front() else {
                break;
            };
            if round.results[i].is_some() || round.holders[i] > 0 || batch.contains(&i) {
                continue;
            }
            let waiting = !round.opinions[i].is_empty();
            match has_opinion(round, i, worker) || (waiting && !may_repeat) {
                true => theirs.push(i),
                false => batch.push(i),
            }
        }
        for i in theirs.into_iter().rev() {
            round.queue.push_front(i);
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

    /// The worker not in `skip` with the most free capacity (ties to the first id).
    fn pick_worker(&self, skip: &BTreeSet<String>) -> Option<String> {
        let pipelined = self.clock.typical().is_none_or(|t| t < PIPELINE_BELOW);
        self.workers
            .iter()
            .filter(|(id, w)| w.requests < w.capacity(pipelined) && !skip.contains(*id))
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
    fn straggler(&self, now: Time, worker: &str) -> Option<Vec<usize>> {
        let round = self.round.as_ref()?;
        self.leases
            .values()
            .filter(|l| now >= l.started + (l.expected * STRAGGLER_FACTOR).max(STRAGGLER_FLOOR))
            .map(|l| {
                let mut open = open_items(round, l);
                open.retain(|&i| !has_opinion(round, i, worker));
                (l.started, open)
            })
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
                round: round.serial,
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

/// Whether `worker` gave one of the opinions on task `i` that wait for a second.
fn has_opinion(round: &Round, i: usize, worker: &str) -> bool {
    round.opinions[i].iter().any(|(w, _)| w == worker)
}

/// One worker's valid score for a task of the current round, and what it changes.
struct Opinion<'a> {
    round: &'a mut Round,
    verifier: &'a mut Verifier,
    counters: &'a mut Counters,
    out: &'a mut Vec<Command>,
}

impl Opinion<'_> {
    /// Task `i`'s score from `worker`: recorded, held for a second opinion (the task goes back
    /// to the queue when its request is settled), or deciding the opinions before it. Returns
    /// the workers shown to have lied.
    fn take(&mut self, i: usize, worker: &str, score: Score) -> Vec<String> {
        let round = &mut *self.round;
        if round.results[i].is_some() || has_opinion(round, i, worker) {
            self.counters.duplicate_replies += 1;
            return Vec::new();
        }
        round.opinions[i].push((worker.to_string(), score));
        let opinions = &round.opinions[i];
        match self.verifier.verdict(opinions, round.generation) {
            Verdict::Repeat => Vec::new(),
            Verdict::Disputed => {
                round.given_up = true;
                self.out.push(Command::GiveUp(Failing {
                    generation: round.generation,
                    index: round.tasks[i].index,
                    tries: opinions.len() as u32,
                    reason: format!(
                        "{} workers gave results of which no two agree (is every worker the same physics build?)",
                        opinions.len()
                    ),
                }));
                Vec::new()
            }
            Verdict::Accept { score, liars, .. } => {
                if opinions.len() > 1 {
                    self.counters.confirmed += 1;
                }
                self.counters.mismatches += liars.len() as u64;
                for (w, theirs) in opinions.iter().filter(|(w, _)| liars.contains(w)) {
                    warn!(worker = %w, generation = round.generation, index = round.tasks[i].index, theirs = theirs.fitness, accepted = score.fitness, "a result differs from the accepted one");
                }
                round.opinions[i].clear();
                round.results[i] = Some(score);
                round.remaining -= 1;
                self.out.push(Command::Record {
                    index: round.tasks[i].index,
                    score,
                });
                liars
            }
        }
    }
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
    if lease.round != round.serial {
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

    #[test]
    fn a_lease_is_never_below_its_floor_and_forgets_times_older_than_its_window() {
        let mut c = LeaseClock::new(Duration::from_secs(30));
        for _ in 0..LeaseClock::MIN_SAMPLES {
            c.observe(Duration::from_millis(10));
        }
        // 5 × 10 ms is 50 ms: the floor holds it at 2 s.
        assert_eq!(c.lease(1), Duration::from_secs(2));
        assert_eq!(c.lease(10), Duration::from_secs(2));
        c.observe(Duration::from_secs(1));
        assert_eq!(c.lease(1), Duration::from_secs(5));
        // The slow time stays for WINDOW observations, then drops out of the window.
        for _ in 0..LeaseClock::WINDOW - 1 {
            c.observe(Duration::from_millis(10));
        }
        assert_eq!(c.lease(1), Duration::from_secs(5));
        c.observe(Duration::from_millis(10));
        assert_eq!(c.lease(1), Duration::from_secs(2));
        assert_eq!(c.typical(), Some(Duration::from_millis(10)));
    }

    /// A scheduler of run "r", job digest "d" and simulator "sim"; leases of 5 s until
    /// evaluation times are known.
    fn scheduler() -> Scheduler {
        Scheduler::new("r".into(), "d".into(), "sim".into(), Duration::from_secs(5))
    }

    fn hello(worker: &str) -> Event {
        hello_with_slots(worker, 1)
    }

    fn hello_with_slots(worker: &str, slots: u32) -> Event {
        Event::Hello {
            worker: worker.into(),
            hello: Ok(WorkerHello {
                worker_id: worker.into(),
                slots,
                simulator: "sim".into(),
            }),
        }
    }

    /// Tells the lease clock that evaluations take `took`, often enough for it to know.
    fn evaluations_take(s: &mut Scheduler, took: Duration) {
        for _ in 0..8 {
            s.clock.observe(took);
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
        let mut s = scheduler();
        let t = Duration::ZERO;
        s.handle(t, hello("a"));
        s.handle(t, hello("b"));
        evaluations_take(&mut s, Duration::from_micros(50));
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
    fn each_request_goes_to_the_worker_with_the_smallest_share_of_its_capacity_in_use() {
        let mut s = scheduler();
        s.handle(Duration::ZERO, hello_with_slots("a", 1));
        s.handle(Duration::ZERO, hello_with_slots("b", 3));
        // Times unknown: one evaluation per request, capacities 2 and 4 (one more than the
        // slots). Shares in use before each send: a 0/2 = b 0/4 (ties to a), then 1/2 > 0/4,
        // 1/2 > 1/4, 1/2 = 2/4 (a), 2/2 full, ...
        let to: Vec<String> = sends(&s.start_round(Duration::ZERO, 0, tasks(6)))
            .into_iter()
            .map(|(_, w, _)| w)
            .collect();
        assert_eq!(to, ["a", "b", "b", "a", "b", "b"]);
    }

    #[test]
    fn a_request_carries_about_ten_milliseconds_of_work() {
        let mut s = scheduler();
        s.handle(Duration::ZERO, hello("a"));
        evaluations_take(&mut s, Duration::from_millis(1));
        // 1-ms evaluations: 10 per request, and (not below 1 ms) no second request queued.
        let sent = sends(&s.start_round(Duration::ZERO, 0, tasks(30)));
        let sizes: Vec<usize> = sent.iter().map(|(_, _, ids)| ids.len()).collect();
        assert_eq!(sizes, vec![10]);
    }

    #[test]
    fn a_batch_is_split_over_the_free_slots_of_one_worker() {
        let mut s = scheduler();
        let t = Duration::ZERO;
        s.handle(t, hello_with_slots("a", 4));
        evaluations_take(&mut s, Duration::from_micros(50));
        let sizes: Vec<usize> = sends(&s.start_round(t, 0, tasks(40)))
            .iter()
            .map(|(_, _, ids)| ids.len())
            .collect();
        assert_eq!(sizes, vec![10; 4]);
    }

    #[test]
    fn a_workers_failure_is_a_failed_evaluation_sent_again_not_a_malformed_reply() {
        let mut s = scheduler();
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
    fn a_worker_refusing_every_request_stops_the_run_after_five_refusals() {
        let mut s = scheduler();
        let t = Duration::ZERO;
        s.handle(t, hello("a"));
        let mut out = s.start_round(t, 4, tasks(1));
        let refusal = Envelope::encode(&Message::Refused("unknown job".into())).unwrap();
        for tries in 1..=MAX_ERRORS_PER_EVALUATION {
            let (query, _, _) = sends(&out).remove(0);
            let reply = Ok(refusal.clone());
            assert!(s.handle(t, Event::Reply { query, reply }).is_empty());
            out = s.handle(t, Event::Ended { query });
            assert_eq!(s.counters.refused_by_worker, u64::from(tries));
        }
        let failing = Failing {
            generation: 4,
            index: 0,
            tries: MAX_ERRORS_PER_EVALUATION,
            reason: "refused: unknown job".into(),
        };
        assert_eq!(out, vec![Command::GiveUp(failing)]);
        assert_eq!(s.counters.lost_replies, 0, "a refusal is no lost reply");
    }

    #[test]
    fn replies_after_the_answer_are_counted_by_what_they_are() {
        let mut s = scheduler();
        let t = Duration::ZERO;
        s.handle(t, hello("a"));
        let (query, worker, ids) = sends(&s.start_round(t, 0, tasks(1))).remove(0);
        let valid = answer(&worker, &ids, score);
        s.handle(
            t,
            Event::Reply {
                query,
                reply: Ok(valid.clone()),
            },
        );
        let refusal = Envelope::encode(&Message::Refused("late".into())).unwrap();
        for reply in [
            Ok(valid.clone()),
            Ok(refusal),
            Ok(vec![0xff]),
            Err("e".into()),
        ] {
            s.handle(t, Event::Reply { query, reply });
        }
        let c = &s.counters;
        assert_eq!(
            (c.stale_replies, c.refused_by_worker, c.malformed_replies),
            (1, 1, 2)
        );
        // Once the stream ended, or on a request never sent: stale.
        s.handle(t, Event::Ended { query });
        s.handle(
            t,
            Event::Reply {
                query,
                reply: Ok(valid.clone()),
            },
        );
        let reply = Ok(valid);
        s.handle(
            t,
            Event::Reply {
                query: QueryId(99),
                reply,
            },
        );
        assert_eq!(s.counters.stale_replies, 3);
    }

    #[test]
    fn an_expired_lease_is_a_time_out_on_the_schedulers_own_clock() {
        let mut s = scheduler();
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

    fn verifying(trusted: &[&str], fraction: f64, probation: u32) -> Scheduler {
        let config = VerifyConfig {
            fraction,
            probation,
        };
        let trusted = trusted.iter().map(|t| t.to_string());
        scheduler().with_verifier(Verifier::new(config, trusted))
    }

    /// Answers every request in `out` (and those the answers bring) with `score_of(worker,
    /// id)`; the commands the answers gave, and the workers each evaluation went to. Fails
    /// past [`MAX_ANSWERED`] requests: a scheduler that never stops sending.
    fn answer_all(
        s: &mut Scheduler,
        out: Vec<Command>,
        score_of: impl Fn(&str, u64) -> f64,
    ) -> (Vec<Command>, BTreeMap<u64, Vec<String>>) {
        let (mut pending, mut given, mut went) = (sends(&out), Vec::new(), BTreeMap::new());
        let mut answered = 0;
        while let Some((query, worker, ids)) = pending.pop() {
            answered += 1;
            assert!(
                answered <= MAX_ANSWERED,
                "{answered} requests and still sending"
            );
            for id in &ids {
                went.entry(*id)
                    .or_insert_with(Vec::new)
                    .push(worker.clone());
            }
            let reply = Ok(answer(&worker, &ids, |id| {
                Ok(Score {
                    fitness: score_of(&worker, id),
                    ..score(id).unwrap()
                })
            }));
            let mut out = s.handle(Duration::ZERO, Event::Reply { query, reply });
            out.extend(s.handle(Duration::ZERO, Event::Ended { query }));
            pending.extend(sends(&out));
            given.extend(out);
        }
        (given, went)
    }

    /// Far more requests than any test's round needs (the largest has 50 tasks).
    const MAX_ANSWERED: usize = 1000;

    fn records(commands: &[Command]) -> BTreeMap<usize, f64> {
        commands
            .iter()
            .filter_map(|c| match c {
                Command::Record { index, score } => Some((*index, score.fitness)),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn with_a_worker_idle_the_scheduler_wakes_when_a_request_becomes_a_straggler() {
        let mut s = scheduler();
        s.handle(Duration::ZERO, hello("a"));
        evaluations_take(&mut s, Duration::from_micros(50));
        // 50 µs expected: a straggler after the 50-ms floor; its lease is the 2-s floor.
        let out = s.start_round(Duration::ZERO, 0, tasks(1));
        assert_eq!(sends(&out).len(), 1);
        assert_eq!(s.next_wakeup(), Some(Duration::from_secs(2)), "no one idle");
        assert!(s.handle(Duration::ZERO, hello("b")).is_empty());
        assert_eq!(s.next_wakeup(), Some(STRAGGLER_FLOOR));
        let out = s.handle(STRAGGLER_FLOOR, Event::Tick);
        let copies = sends(&out);
        assert_eq!((copies.len(), copies[0].1.as_str()), (1, "b"), "{out:?}");
        assert_eq!(s.counters.straggler_duplicates, 1);
    }

    /// Evaluations of about 947 µs (ten per request, a worker may hold one request more than
    /// its slots) of which the slowest took 60 ms: a lease of 300 ms per evaluation.
    fn short_evaluations_one_slow(s: &mut Scheduler) {
        for _ in 0..63 {
            s.clock.observe(Duration::from_micros(10));
        }
        s.clock.observe(Duration::from_millis(60));
        assert_eq!(s.clock.typical(), Some(Duration::from_nanos(947_343)));
    }

    fn leases(commands: &[Command]) -> Vec<Duration> {
        commands
            .iter()
            .filter_map(|c| match c {
                Command::Send { lease, .. } => Some(*lease),
                _ => None,
            })
            .collect()
    }

    #[test]
    fn a_lease_covers_the_evaluations_ahead_on_the_workers_slots() {
        let mut s = scheduler();
        s.handle(Duration::ZERO, hello_with_slots("a", 2));
        short_evaluations_one_slow(&mut s);
        let out = s.start_round(Duration::ZERO, 0, tasks(20));
        // 10 evaluations each; the second waits behind 10 on two slots, 5 per slot.
        let ms = Duration::from_millis;
        assert_eq!(leases(&out), vec![ms(3000), ms(4500)], "{out:?}");
    }

    #[test]
    fn a_request_is_a_straggler_after_three_times_its_work_and_the_work_ahead_of_it() {
        let mut s = scheduler();
        s.handle(Duration::ZERO, hello("a"));
        short_evaluations_one_slow(&mut s);
        let out = s.start_round(Duration::ZERO, 0, tasks(20));
        assert_eq!(sends(&out).len(), 2, "ten each, the second queued on a");
        for w in ["b", "c"] {
            assert!(s.handle(Duration::ZERO, hello(w)).is_empty());
        }
        // The first expects 9.5 ms (so the 50-ms floor), the second 20 × 947 µs after 10
        // ahead of it: a straggler at 3 × 18.9 ms.
        let copies = sends(&s.handle(STRAGGLER_FLOOR, Event::Tick));
        assert_eq!(copies.len(), 1, "{copies:?}");
        let second = Duration::from_nanos(3 * 20 * 947_343);
        assert_eq!(s.next_wakeup(), Some(second));
        let copies = sends(&s.handle(second, Event::Tick));
        assert_eq!((copies.len(), copies[0].1.as_str()), (1, "c"), "{copies:?}");
    }

    #[test]
    fn a_result_on_probation_is_recorded_once_a_trusted_worker_repeats_it() {
        let mut s = verifying(&["local"], 0.05, 10);
        s.handle(Duration::ZERO, hello("remote"));
        let out = s.start_round(Duration::ZERO, 0, tasks(4));
        assert!(sends(&out).iter().all(|(_, w, _)| w == "remote"));
        let (given, went) = answer_all(&mut s, out, |_, id| id as f64);
        assert!(records(&given).is_empty(), "nothing recorded unconfirmed");
        assert!(!s.round_done());
        // A second untrusted worker may check while no trusted one is here.
        let out = s.handle(Duration::ZERO, hello("other"));
        let (given, went2) = answer_all(&mut s, out, |_, id| id as f64);
        assert_eq!(records(&given).len(), 4);
        assert!(s.round_done());
        for (id, w) in went2 {
            assert_eq!(
                (w, &went[&id]),
                (vec!["other".to_string()], &vec!["remote".to_string()])
            );
        }
        assert_eq!((s.counters.repeated, s.counters.confirmed), (4, 4));
        assert_eq!(s.counters.mismatches, 0);
    }

    #[test]
    fn a_liar_is_quarantined_its_lies_never_recorded_and_its_hello_refused() {
        let mut s = verifying(&["local"], 0.05, 10);
        s.handle(Duration::ZERO, hello("liar"));
        s.handle(Duration::ZERO, hello("local"));
        s.handle(Duration::ZERO, hello("colluder"));
        assert_eq!(s.worker_count(), 3);
        let out = s.start_round(Duration::ZERO, 0, tasks(6));
        let lie = |w: &str, id: u64| if w == "local" { id as f64 } else { 1e12 };
        let (given, went) = answer_all(&mut s, out, lie);
        assert!(s.round_done());
        let want: BTreeMap<usize, f64> = (0..6).map(|i| (i, i as f64)).collect();
        assert_eq!(records(&given), want, "every result is the trusted one");
        assert!(went.values().all(|w| w.len() <= 2));
        assert_eq!(s.counters.quarantined_workers, 2, "{:?}", s.counters);
        assert_eq!(s.counters.mismatches, 2, "each caught by its first lie");
        assert!(s.is_quarantined("liar") && s.is_quarantined("colluder"));
        assert!(!s.is_quarantined("local"));
        assert_eq!(s.counters.rollbacks, 0, "nothing was taken on trust");
        assert!(!given.iter().any(|c| matches!(c, Command::RollBack { .. })));
        s.handle(Duration::ZERO, hello("liar"));
        assert_eq!(s.worker_count(), 1);
        assert_eq!(s.counters.refused_workers, 1);
    }

    #[test]
    fn a_quarantine_throws_away_the_workers_opinions_waiting_for_a_second() {
        let mut s = verifying(&["local"], 0.05, 10);
        for w in ["liar", "other"] {
            s.handle(Duration::ZERO, hello(w));
        }
        s.start_round(Duration::ZERO, 0, tasks(3));
        let opinion = |w: &str| (w.to_string(), score(0).unwrap());
        let round = s.round.as_mut().unwrap();
        round.opinions[1] = vec![opinion("liar"), opinion("other")];
        round.opinions[2] = vec![opinion("other")];
        assert_eq!(
            s.quarantine("liar", &mut Vec::new()),
            None,
            "nothing on trust"
        );
        let round = s.round.as_ref().unwrap();
        let left: Vec<usize> = round.opinions.iter().map(Vec::len).collect();
        assert_eq!(left, vec![0, 1, 1]);
        assert_eq!(round.opinions[1][0].0, "other");
        assert_eq!(s.counters.discarded_results, 1);
        assert_eq!((s.counters.quarantined_workers, s.worker_count()), (1, 1));
    }

    #[test]
    fn a_verified_worker_caught_lying_by_a_sample_rolls_back_to_its_first_result_taken_on_trust() {
        let mut s = verifying(&["local"], 0.5, 2);
        s.handle(Duration::ZERO, hello("local"));
        s.handle(Duration::ZERO, hello("remote"));
        let honest = |_: &str, id: u64| id as f64;
        // Generation 0: probation, both results checked; "local" is busy only with repeats.
        let out = s.start_round(Duration::ZERO, 0, tasks(2));
        answer_all(&mut s, out, honest);
        assert!(s.round_done());
        // Generation 1: verified, about half its results taken on trust.
        let mut taken = 0;
        for generation in 1..=3 {
            let out = s.start_round(Duration::ZERO, generation, tasks(8));
            let (given, _) = answer_all(&mut s, out, honest);
            assert!(s.round_done());
            taken += records(&given).len() as u64 - s.counters.confirmed;
            if s.oldest_unconfirmed().is_some() {
                break;
            }
        }
        let oldest = s.oldest_unconfirmed().expect("a result taken on trust");
        assert!(taken > 0);
        // It now lies: the first sampled lie quarantines it and rolls back.
        let out = s.start_round(Duration::ZERO, 9, tasks(20));
        let (given, _) = answer_all(
            &mut s,
            out,
            |w, id| if w == "local" { id as f64 } else { -1.0 },
        );
        assert!(
            given.contains(&Command::RollBack { generation: oldest }),
            "{given:?}"
        );
        let after = given
            .iter()
            .skip_while(|c| !matches!(c, Command::RollBack { .. }));
        assert!(!after
            .skip(1)
            .any(|c| matches!(c, Command::Record { .. } | Command::Send { .. })));
        assert_eq!(
            (s.counters.quarantined_workers, s.counters.rollbacks),
            (1, 1)
        );
        // Its results taken on trust are thrown away with it.
        assert!(s.counters.discarded_results >= taken, "{:?}", s.counters);
        assert!(s.round_done(), "the round is dropped for the roll-back");
        assert_eq!(s.oldest_unconfirmed(), None);
    }

    #[test]
    fn eval_ids_name_generation_and_index() {
        assert_eq!(eval_id(0, 3), 3);
        assert_eq!(eval_id(2, 1), (2 << 32) | 1);
    }
}
