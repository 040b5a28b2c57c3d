//! Sans-IO scheduling of a generation's evaluations: worker events and replies in, orders out.
//!
//! The [`Scheduler`] owns the workers' states, the requests in flight (leases) and the round of
//! evaluations being made; it knows nothing of tokio or Zenoh. Its caller tells it what
//! happened ([`Event`]) and when (an injected [`Time`]), and carries out what it answers
//! ([`Order`]): the bus loop in `dispatch.rs` in a run, a seeded simulation in the tests.
//!
//! A request holds one slot of a worker and carries a batch of evaluations that the slot runs
//! in order: a share of the queue split evenly over the free slots, at least about
//! [`BATCH_WORK`] of work (evaluation times are measured), and, for long evaluations, a
//! 1/[`GUIDED_SHARE`] share of what each slot would take (guided self-scheduling: large while
//! much is queued, one evaluation at a generation's end). Its results come back as they are
//! done, about [`REPLY_WORK`] of them per reply, each reply giving its tasks back at once. The
//! bus loop sends the requests one worker gets at once in one query. A request is settled (its
//! worker's slot freed) when all its evaluations are answered, when its reply stream ends, when
//! its lease expires, or when its worker leaves; evaluations it did not answer go back to the
//! queue unless another request still holds them. With the queue empty, an idle worker takes
//! a copy of a request that has run [`STRAGGLER_FACTOR`] times longer than expected; the first
//! valid answer wins.
//!
//! With verification on (`verify.rs`), a result from a worker that is not trusted waits for a
//! second opinion from another worker before it is recorded (on probation, or when sampled); a
//! worker whose result differs from the accepted one is quarantined, and if any of its results
//! were taken on trust, the run is told to roll back to the generation of the oldest.
//!
//! Each file owns one policy: `workers.rs` the worker table and slot choice, `assign.rs` which
//! tasks go out in which request, `lease.rs` leases, time-outs and stragglers, `replies.rs` what
//! a reply is, `opinions.rs` second opinions and quarantine, `round.rs` a round's tasks,
//! `counters.rs` what is counted.

mod assign;
mod counters;
mod lease;
mod opinions;
mod replies;
mod round;
mod workers;

pub use counters::Counters;
pub use lease::{LeaseClock, STRAGGLER_FACTOR, STRAGGLER_FLOOR};
pub use round::MAX_ERRORS_PER_EVALUATION;
pub use workers::{WorkerId, PIPELINE_BELOW};

use crate::verify::{Verifier, VerifyConfig};
use lease::{Lease, Settled};
use protocol::message::{EvalRequest, Score, WorkerHello};
use round::Round;
use std::collections::BTreeMap;
use std::time::Duration;
use workers::Workers;

/// The scheduler's clock: time since its caller's origin (process start, or simulation start).
pub type Time = Duration;

/// A request carries at most this many evaluations.
pub const MAX_BATCH: usize = 256;
/// Once evaluation times are known, a request carries at least about this much work (while
/// as much is queued), and a reply about this much.
pub const BATCH_WORK: Duration = Duration::from_millis(10);
/// Once evaluation times are known, a reply carries about this much of a slot's work (or the
/// rest of its request): fewer replies cost the coordinator less, and a worker that dies loses
/// at most this much of each slot's work.
pub const REPLY_WORK: Duration = Duration::from_secs(1);
/// A request takes at most 1/(this × all slots) of the queue, once that is more than
/// [`BATCH_WORK`] (guided self-scheduling).
pub const GUIDED_SHARE: usize = 2;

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
        worker: WorkerId,
        hello: Result<WorkerHello, HelloFailure>,
    },
    /// A worker's liveliness ended (it stopped, died, or hung past the bus's lease).
    Left { worker: WorkerId },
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

/// What the scheduler orders its caller (the bus loop) to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Order {
    /// Send `request` to `worker` as request `query`; its answer is due within `lease`.
    Send {
        query: QueryId,
        worker: WorkerId,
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

/// The sans-IO dispatch of evaluations; one per run.
pub struct Scheduler {
    run_id: String,
    job_digest: String,
    simulator: String,
    workers: Workers,
    leases: BTreeMap<QueryId, Lease>,
    /// Answered requests whose reply stream is still open, to judge what else comes on it.
    streaming: BTreeMap<QueryId, Lease>,
    next_query: u64,
    rounds: u64,
    round: Option<Round>,
    verifier: Verifier,
    clock: LeaseClock,
    counters: Counters,
}

impl Scheduler {
    pub fn new(run_id: String, job_digest: String, simulator: String, initial: Duration) -> Self {
        Self {
            run_id,
            job_digest,
            simulator,
            workers: Workers::default(),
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

    /// What was sent, refused and repeated so far.
    pub fn counters(&self) -> &Counters {
        &self.counters
    }

    /// The measured lease and typical evaluation time.
    pub fn clock(&self) -> &LeaseClock {
        &self.clock
    }

    /// The oldest generation whose state a roll-back may need (see [`Verifier::oldest_unconfirmed`]).
    pub fn oldest_unconfirmed(&self) -> Option<u32> {
        self.verifier.oldest_unconfirmed()
    }

    /// Whether `worker` was quarantined for a result that differed from the accepted one.
    pub fn is_quarantined(&self, worker: &WorkerId) -> bool {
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

    /// Starts evaluating one generation's tasks; [`Order::Record`] and [`Failing`] name a
    /// task by its [`Task::index`].
    pub fn start_round(&mut self, now: Time, generation: u32, tasks: Vec<Task>) -> Vec<Order> {
        self.rounds += 1;
        self.round = Some(Round::new(self.rounds, generation, tasks));
        let mut out = Vec::new();
        self.assign(now, &mut out);
        out
    }

    /// The scheduler's answer to `event` at `now`.
    pub fn handle(&mut self, now: Time, event: Event) -> Vec<Order> {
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
    /// becoming a straggler that an idle worker may copy while nothing is queued.
    pub fn next_wakeup(&self) -> Option<Time> {
        let expiry = self.leases.values().map(|l| l.deadline).min();
        [expiry, self.straggler_wakeup()]
            .into_iter()
            .flatten()
            .min()
    }
}

#[cfg(test)]
mod tests;
