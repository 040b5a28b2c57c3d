//! The scheduler under thousands of seeded fault schedules, in the manner of FoundationDB's
//! simulator: simulated workers (1–64; joins, leaves, kills, hangs that recover, slow and fast
//! ones, foreign builds) answer on a simulated bus that duplicates, delays, reorders and
//! corrupts replies, in virtual time. Every schedule checks that each evaluation of a generation
//! is accepted exactly once with its undisturbed result, that every generation completes, that
//! no worker is sent more than it may hold, and that every counter matches a ledger kept from
//! what the schedule did.
//!
//! `GGE_SIM_SCHEDULES=N` runs N schedules (default [`CI_SCHEDULES`]); `GGE_SIM_SEED=S` replays
//! one. The soak: `GGE_SIM_SCHEDULES=200000 cargo test --release -p coordinator --test
//! simulation -- --nocapture`.

use coordinator::scheduler::{
    eval_id, Counters, Event, HelloFailure, Order as Command, QueryId, Scheduler, Task, Time,
    WorkerId, MAX_BATCH, MAX_ERRORS_PER_EVALUATION,
};
use protocol::message::{
    EvalFailure, EvalItem, EvalReply, EvalRequest, EvalResult, Score, WorkerHello,
};
use protocol::{Envelope, Message};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

/// Schedules a CI run simulates.
const CI_SCHEDULES: u64 = 10_000;
const SIMULATOR: &str = "sim-physics";
/// A generation that has not completed after this much virtual time has stalled.
const ROUND_LIMIT: Duration = Duration::from_secs(3600);
/// The bus drops a hung worker's liveliness after this long.
const LIVELINESS_LEASE: Duration = Duration::from_secs(10);

fn us(n: u64) -> Duration {
    Duration::from_micros(n)
}

/// The undisturbed fitness of an evaluation: a pure function of what it was asked.
fn truth(item: &EvalItem) -> Score {
    let mut h = item.seed ^ u64::from(item.phase).rotate_left(17);
    for g in &item.genome {
        h = (h ^ g.to_bits())
            .wrapping_mul(0x9e37_79b9_7f4a_7c15)
            .rotate_left(31);
    }
    Score {
        fitness: (h >> 11) as f64 / (1u64 << 53) as f64 * 100.0 - 50.0,
        exploded: h & 1 == 1,
        not_finite: false,
        steps: (h % 1000) as u32,
    }
}

/// How long `item` takes on a worker of `speed`, for a schedule of `base` seconds per evaluation.
fn cost(base: f64, item: &EvalItem, speed: f64) -> Duration {
    let jitter =
        0.5 + (item.eval_id.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 40) as f64 / (1u64 << 24) as f64;
    Duration::from_secs_f64(base * jitter * speed)
}

/// How a simulated worker behaves.
#[derive(Debug, Clone)]
struct Profile {
    slots: usize,
    /// Multiplies every evaluation's cost (slow and fast workers).
    speed: f64,
    /// Per request: refuse it.
    refuse: f64,
    /// Per evaluation: fail it.
    fail: f64,
    /// Per reply: send it twice; delay it (reordering); replace it by a corrupt one; add junk.
    duplicate: f64,
    delay: f64,
    corrupt: f64,
    junk: f64,
    /// Answers its hello as another simulator build, or with garbage.
    foreign: bool,
    garbage_hello: bool,
}

#[derive(Debug)]
struct SimWorker {
    id: String,
    profile: Profile,
    alive: bool,
    /// Hung until then (no work progresses).
    hung_until: Option<Time>,
    /// Its liveliness was lost during a hang; it says hello again when it recovers.
    left_in_hang: bool,
    waiting: Vec<(QueryId, EvalRequest)>,
    running: BTreeMap<QueryId, EvalRequest>,
}

/// What happens at a moment of virtual time.
#[derive(Debug)]
enum Happening {
    Deliver(Event),
    Arrive(usize, QueryId, EvalRequest),
    Done(usize, QueryId),
    Join(usize),
    Kill(usize),
    Hang(usize, Duration),
    Recover(usize),
}

/// What the schedule did, and what the counters must therefore say.
#[derive(Default)]
struct Ledger {
    counters: Counters,
    /// Requests live as the scheduler sees them.
    live: BTreeMap<QueryId, Live>,
    /// Answered requests whose stream is still open.
    streaming: BTreeMap<QueryId, Live>,
    joined: BTreeMap<WorkerId, usize>,
    generation: u32,
    tasks: Vec<Task>,
    accepted: Vec<Option<Score>>,
    /// Failed requests per task (refused, or answered with a failure).
    errors: Vec<u32>,
}

#[derive(Debug, Clone)]
struct Live {
    worker: WorkerId,
    generation: u32,
    ids: Vec<u64>,
    deadline: Time,
    refused: bool,
    /// Settled by an answer: `ids` are the evaluations it answered with a failure.
    failed: bool,
}

struct Sim {
    seed: u64,
    rng: ChaCha8Rng,
    now: Time,
    seq: u64,
    agenda: BTreeMap<(Time, u64), Happening>,
    workers: Vec<SimWorker>,
    scheduler: Scheduler,
    ledger: Ledger,
    base_cost: f64,
    /// Requests the scheduler cancelled: their replies are no longer read.
    cancelled: BTreeSet<QueryId>,
    /// The scheduler gave up on a task that really failed too often.
    gave_up: bool,
}

impl Sim {
    fn at(&mut self, when: Time, what: Happening) {
        self.seq += 1;
        self.agenda.insert((when.max(self.now), self.seq), what);
    }

    fn fail(&self, what: String) -> ! {
        panic!(
            "simulated schedule {} failed at {:?}: {what}\nreplay: GGE_SIM_SEED={} cargo test --release -p coordinator --test simulation -- --nocapture",
            self.seed, self.now, self.seed
        )
    }

    fn latency(&mut self) -> Duration {
        us(self.rng.random_range(30..400))
    }

    /// Delivers one event to the scheduler and checks what it answers.
    fn deliver(&mut self, event: Event) {
        if let Event::Reply { query, .. } | Event::Ended { query } = &event {
            // The bus loop stops reading a cancelled request.
            if self.cancelled.contains(query) {
                return;
            }
        }
        let expected = self.ledger.before(self.now, &event);
        let commands = self.scheduler.handle(self.now, event);
        self.check(commands, expected);
    }

    fn check(&mut self, commands: Vec<Command>, mut expected: Expected) {
        let mut records = BTreeSet::new();
        let mut cancels = BTreeSet::new();
        for c in commands {
            match c {
                Command::Record { index, score } => {
                    let pos = self.ledger.position(index);
                    if let Some(kept) = self.ledger.accepted[pos] {
                        self.fail(format!("task {index} accepted twice ({kept:?}, {score:?})"));
                    }
                    let want = truth(&self.ledger.item(pos));
                    if score != want {
                        self.fail(format!(
                            "task {index} accepted as {score:?}, undisturbed {want:?}"
                        ));
                    }
                    self.ledger.accepted[pos] = Some(score);
                    records.insert(pos);
                }
                Command::Cancel { query } => {
                    cancels.insert(query);
                    self.cancelled.insert(query);
                }
                Command::Send {
                    query,
                    worker,
                    request,
                    lease,
                } => {
                    self.ledger.settle_expected(&mut expected);
                    self.on_send(query, worker, request, lease)
                }
                Command::RollBack { generation } => {
                    self.fail(format!("a roll-back to {generation} with verification off"))
                }
                Command::GiveUp(f) => {
                    self.ledger.settle_expected(&mut expected);
                    let pos = self.ledger.position(f.index);
                    if self.ledger.errors[pos] < MAX_ERRORS_PER_EVALUATION {
                        self.fail(format!(
                            "the scheduler gave up after {} failures of task {}: {f}",
                            self.ledger.errors[pos], f.index
                        ));
                    }
                    self.gave_up = true;
                    return;
                }
            }
        }
        if records != expected.records {
            self.fail(format!(
                "recorded {records:?}, the replies answered {:?}",
                expected.records
            ));
        }
        if cancels != expected.cancels {
            self.fail(format!(
                "cancelled {cancels:?}, expected {:?}",
                expected.cancels
            ));
        }
        self.ledger.settle_expected(&mut expected);
    }

    fn on_send(&mut self, query: QueryId, worker: WorkerId, request: EvalRequest, lease: Duration) {
        let Some(&w) = self.ledger.joined.get(&worker) else {
            self.fail(format!(
                "request {query:?} sent to {worker}, which is not a joined worker"
            ));
        };
        let holding = self
            .ledger
            .live
            .values()
            .filter(|l| l.worker == worker)
            .count();
        let may = self.workers[w].profile.slots + 1;
        if holding >= may {
            self.fail(format!(
                "{worker} sent request {query:?} while holding {holding}; it may hold {may}"
            ));
        }
        if request.evals.is_empty() || request.evals.len() > MAX_BATCH {
            self.fail(format!("a request of {} evaluations", request.evals.len()));
        }
        let mut copies = 0;
        for e in &request.evals {
            let pos = self.ledger.position((e.eval_id & 0xffff_ffff) as usize);
            if e.eval_id >> 32 != u64::from(self.ledger.generation)
                || self.ledger.accepted[pos].is_some()
            {
                self.fail(format!(
                    "evaluation {} sent, not an open one of generation {}",
                    e.eval_id, self.ledger.generation
                ));
            }
            if *e != self.ledger.item(pos) {
                self.fail(format!(
                    "evaluation {} sent with other contents than its task",
                    e.eval_id
                ));
            }
            if self
                .ledger
                .live
                .values()
                .any(|l| l.ids.contains(&e.eval_id))
            {
                copies += 1;
            }
        }
        let c = &mut self.ledger.counters;
        c.requests += 1;
        c.dispatched += request.evals.len() as u64;
        c.straggler_duplicates += copies;
        self.ledger.live.insert(
            query,
            Live {
                worker,
                generation: self.ledger.generation,
                ids: request.evals.iter().map(|e| e.eval_id).collect(),
                deadline: self.now + lease,
                refused: false,
                failed: false,
            },
        );
        let arrive = self.now + self.latency();
        self.at(arrive, Happening::Arrive(w, query, request));
    }

    /// Starts what a worker can run.
    fn pump(&mut self, w: usize) {
        let worker = &self.workers[w];
        if !worker.alive || worker.hung_until.is_some() {
            return;
        }
        while self.workers[w].running.len() < self.workers[w].profile.slots
            && !self.workers[w].waiting.is_empty()
        {
            let (query, request) = self.workers[w].waiting.remove(0);
            let speed = self.workers[w].profile.speed;
            let took: Duration = request
                .evals
                .iter()
                .map(|e| cost(self.base_cost, e, speed))
                .sum();
            self.workers[w].running.insert(query, request);
            self.at(self.now + took, Happening::Done(w, query));
        }
    }

    /// A worker answers a request: its reply (maybe refused, failed, duplicated, delayed,
    /// corrupted, with junk around it), then the end of the stream.
    fn answer(&mut self, w: usize, query: QueryId) {
        let request = self.workers[w].running.remove(&query).expect("running");
        let p = self.workers[w].profile.clone();
        let id = self.workers[w].id.clone();
        let mut frames: Vec<Result<Vec<u8>, String>> = Vec::new();
        if self.rng.random_bool(p.junk) {
            frames.push(self.junk(&request, &id));
        }
        let message = if self.rng.random_bool(p.refuse) {
            Message::Refused("the simulated worker refuses".into())
        } else {
            let results = request
                .evals
                .iter()
                .map(|e| EvalResult {
                    eval_id: e.eval_id,
                    micros: cost(self.base_cost, e, p.speed).as_micros() as u64,
                    outcome: if self.rng.random_bool(p.fail) {
                        Err(EvalFailure::Panicked("simulated".into()))
                    } else {
                        Ok(truth(e))
                    },
                })
                .collect();
            Message::Reply(EvalReply {
                worker_id: id,
                results,
            })
        };
        let frame = Envelope::encode(&message).expect("encodes");
        if self.rng.random_bool(p.corrupt) {
            frames.push(corrupt(&mut self.rng, frame));
        } else {
            frames.push(Ok(frame.clone()));
            if self.rng.random_bool(p.duplicate) {
                frames.push(Ok(frame));
            }
        }
        let mut last = self.now;
        for f in frames {
            let mut when = self.now + self.latency();
            if self.rng.random_bool(p.delay) {
                when += us(self.rng.random_range(0..50_000));
            }
            last = last.max(when);
            self.at(when, Happening::Deliver(Event::Reply { query, reply: f }));
        }
        self.at(last + us(10), Happening::Deliver(Event::Ended { query }));
        self.pump(w);
    }

    /// A reply that is not an answer to `request`.
    fn junk(&mut self, request: &EvalRequest, worker: &str) -> Result<Vec<u8>, String> {
        let reply = |worker: &str, ids: Vec<u64>, fitness: f64| {
            let results = ids
                .into_iter()
                .map(|eval_id| EvalResult {
                    eval_id,
                    micros: 1,
                    outcome: Ok(Score {
                        fitness,
                        exploded: false,
                        not_finite: false,
                        steps: 1,
                    }),
                })
                .collect();
            Envelope::encode(&Message::Reply(EvalReply {
                worker_id: worker.into(),
                results,
            }))
            .expect("encodes")
        };
        let ids: Vec<u64> = request.evals.iter().map(|e| e.eval_id).collect();
        match self.rng.random_range(0..6) {
            0 => Err("a peer's error reply".into()),
            1 => Ok(reply("flood", ids, 1e9)),
            2 => Ok(reply(worker, ids, f64::NAN)),
            3 => Ok(reply(worker, ids.iter().map(|i| i + 1).collect(), 1.0)),
            4 => Ok(reply(worker, ids[1..].to_vec(), 1.0)),
            _ => Ok(Envelope::encode(&Message::Hello(WorkerHello {
                worker_id: worker.into(),
                slots: 1,
                simulator: SIMULATOR.into(),
            }))
            .expect("encodes")),
        }
    }

    fn hello(&mut self, w: usize) {
        let worker = &self.workers[w];
        let hello = if worker.profile.garbage_hello {
            Err(HelloFailure::Invalid("frame does not decode".into()))
        } else {
            Ok(WorkerHello {
                worker_id: worker.id.clone(),
                slots: worker.profile.slots as u32,
                simulator: if worker.profile.foreign {
                    "another-build"
                } else {
                    SIMULATOR
                }
                .into(),
            })
        };
        let event = Event::Hello {
            worker: worker.id.clone().into(),
            hello,
        };
        let when = self.now + self.latency();
        self.at(when, Happening::Deliver(event));
    }

    /// The worker's requests end with no reply (it died); its liveliness goes.
    fn kill(&mut self, w: usize) {
        let worker = &mut self.workers[w];
        if !worker.alive {
            return;
        }
        worker.alive = false;
        let open: Vec<QueryId> = worker
            .waiting
            .drain(..)
            .map(|(q, _)| q)
            .chain(std::mem::take(&mut worker.running).into_keys())
            .collect();
        let id = worker.id.clone();
        for query in open {
            let when = self.now + us(self.rng.random_range(1000..6000));
            self.at(when, Happening::Deliver(Event::Ended { query }));
        }
        if !self.workers[w].left_in_hang {
            let when = self.now + us(self.rng.random_range(0..2000));
            self.at(when, Happening::Deliver(Event::Left { worker: id.into() }));
        }
    }

    fn step(&mut self, what: Happening) {
        match what {
            Happening::Deliver(event) => self.deliver(event),
            Happening::Arrive(w, query, request) => {
                if self.workers[w].alive {
                    self.workers[w].waiting.push((query, request));
                    self.pump(w);
                } else {
                    // Sent to a worker that died meanwhile: the stream ends empty.
                    let when = self.now + us(self.rng.random_range(1000..6000));
                    self.at(when, Happening::Deliver(Event::Ended { query }));
                }
            }
            Happening::Done(w, query) => match self.workers[w].hung_until {
                _ if !self.workers[w].alive => {}
                Some(until) => self.at(until + us(1), Happening::Done(w, query)),
                None => self.answer(w, query),
            },
            Happening::Join(w) => {
                self.workers[w].alive = true;
                self.hello(w);
            }
            Happening::Kill(w) => self.kill(w),
            Happening::Hang(w, length) => {
                if self.workers[w].alive && self.workers[w].hung_until.is_none() {
                    self.workers[w].hung_until = Some(self.now + length);
                    self.at(self.now + length, Happening::Recover(w));
                    if length > LIVELINESS_LEASE {
                        self.workers[w].left_in_hang = true;
                        let worker = self.workers[w].id.clone().into();
                        self.at(
                            self.now + LIVELINESS_LEASE,
                            Happening::Deliver(Event::Left { worker }),
                        );
                    }
                }
            }
            Happening::Recover(w) => {
                self.workers[w].hung_until = None;
                if self.workers[w].alive && std::mem::take(&mut self.workers[w].left_in_hang) {
                    self.hello(w);
                }
                self.pump(w);
            }
        }
    }

    /// Runs one generation to its end.
    fn round(&mut self, generation: u32, size: usize) {
        let tasks: Vec<Task> = (0..size)
            .map(|index| Task {
                index,
                genome: (0..3)
                    .map(|g| (generation as f64) + index as f64 * 0.25 + g as f64)
                    .collect(),
                seed: u64::from(generation) * 1000 + index as u64,
                phase: generation % 2,
            })
            .collect();
        self.ledger.start(generation, tasks.clone());
        let commands = self.scheduler.start_round(self.now, generation, tasks);
        self.check(commands, Expected::default());
        let started = self.now;
        let mut idle_ticks = 0;
        while !self.scheduler.round_done() && !self.gave_up {
            let next = self.agenda.first_key_value().map(|(k, _)| k.0);
            let wake = self.scheduler.next_wakeup();
            match (next, wake) {
                (_, Some(w)) if next.is_none_or(|n| w < n) => {
                    if w <= self.now {
                        idle_ticks += 1;
                        if idle_ticks > 3 {
                            self.fail(format!("the scheduler keeps asking to be woken at {w:?}"));
                        }
                    }
                    self.now = self.now.max(w);
                    self.deliver(Event::Tick);
                }
                (Some(_), _) => {
                    idle_ticks = 0;
                    let ((when, _), what) = self.agenda.pop_first().expect("an event");
                    self.now = self.now.max(when);
                    self.step(what);
                }
                (None, _) => self.fail(format!(
                    "generation {generation} stalled with nothing pending"
                )),
            }
            if self.now > started + ROUND_LIMIT {
                self.fail(format!(
                    "generation {generation} did not complete within {ROUND_LIMIT:?}"
                ));
            }
        }
        if self.gave_up {
            return;
        }
        if let Some(missing) = self.ledger.accepted.iter().position(Option::is_none) {
            self.fail(format!(
                "generation {generation} completed without task {missing}"
            ));
        }
    }
}

/// What the scheduler must answer to one event, from the ledger.
#[derive(Debug, Default)]
struct Expected {
    /// Task positions a valid reply answers.
    records: BTreeSet<usize>,
    cancels: BTreeSet<QueryId>,
    /// Requests settled by this event (re-queues counted once the records are known).
    settled: Vec<Live>,
}

impl Ledger {
    fn start(&mut self, generation: u32, tasks: Vec<Task>) {
        self.generation = generation;
        self.accepted = vec![None; tasks.len()];
        self.errors = vec![0; tasks.len()];
        self.tasks = tasks;
    }

    fn position(&self, index: usize) -> usize {
        self.tasks
            .iter()
            .position(|t| t.index == index)
            .expect("a task of the round")
    }

    fn item(&self, pos: usize) -> EvalItem {
        let t = &self.tasks[pos];
        EvalItem {
            eval_id: eval_id(self.generation, t.index),
            genome: t.genome.clone(),
            seed: t.seed,
            phase: t.phase,
        }
    }

    /// Counts `event` as the schedule saw it and says what the scheduler must answer.
    fn before(&mut self, now: Time, event: &Event) -> Expected {
        let mut x = Expected::default();
        match event {
            Event::Hello { worker, hello } => match hello {
                Ok(h) if h.simulator == SIMULATOR => {
                    let w: usize = worker
                        .as_str()
                        .trim_start_matches("sim-")
                        .parse()
                        .expect("a sim id");
                    self.joined.insert(worker.clone(), w);
                }
                _ => self.counters.refused_workers += 1,
            },
            Event::Left { worker } => {
                if self.joined.remove(worker).is_some() {
                    let gone: Vec<QueryId> = self
                        .live
                        .iter()
                        .filter(|(_, l)| &l.worker == worker)
                        .map(|(q, _)| *q)
                        .collect();
                    for q in gone {
                        x.cancels.insert(q);
                        x.settled.push(self.live.remove(&q).expect("live"));
                    }
                }
            }
            Event::Reply { query, reply } => self.reply(*query, reply, &mut x),
            Event::Ended { query } => {
                self.streaming.remove(query);
                if let Some(l) = self.live.remove(query) {
                    if !l.refused {
                        self.counters.lost_replies += 1;
                    }
                    x.settled.push(l);
                }
            }
            Event::Tick => {}
        }
        let due: Vec<QueryId> = self
            .live
            .iter()
            .filter(|(_, l)| l.deadline <= now)
            .map(|(q, _)| *q)
            .collect();
        for q in due {
            self.counters.timeouts += 1;
            x.cancels.insert(q);
            x.settled.push(self.live.remove(&q).expect("live"));
        }
        x
    }

    fn reply(&mut self, query: QueryId, reply: &Result<Vec<u8>, String>, x: &mut Expected) {
        let message = match reply.as_ref().map(|f| Envelope::decode(f)) {
            Ok(Ok(m)) => Some(m),
            _ => None,
        };
        let Some(l) = self.live.get_mut(&query) else {
            let c = &mut self.counters;
            match (self.streaming.get(&query), message) {
                (None, _) => c.stale_replies += 1,
                (Some(l), Some(Message::Reply(r))) if answers(l, &r) => c.stale_replies += 1,
                (Some(_), Some(Message::Refused(_))) => c.refused_by_worker += 1,
                (Some(_), _) => c.malformed_replies += 1,
            }
            return;
        };
        let Some(message) = message else {
            return self.counters.malformed_replies += 1;
        };
        let r = match message {
            Message::Refused(_) => {
                self.counters.refused_by_worker += 1;
                l.refused = true;
                return;
            }
            Message::Reply(r) => r,
            _ => return self.counters.malformed_replies += 1,
        };
        if !answers(l, &r) {
            return self.counters.malformed_replies += 1;
        }
        let l = self.live.remove(&query).expect("live");
        self.streaming.insert(query, l.clone());
        if l.generation != self.generation {
            self.counters.stale_replies += 1;
            return;
        }
        let mut failed = Vec::new();
        for res in &r.results {
            let pos = self.position((res.eval_id & 0xffff_ffff) as usize);
            match &res.outcome {
                Ok(_) if self.accepted[pos].is_some() || x.records.contains(&pos) => {
                    self.counters.duplicate_replies += 1
                }
                Ok(_) => {
                    x.records.insert(pos);
                }
                Err(_) => {
                    self.counters.failed_evaluations += 1;
                    failed.push(res.eval_id);
                }
            }
        }
        // Only the failed ones can go back to the queue.
        x.settled.push(Live {
            ids: failed,
            failed: true,
            ..l
        });
    }

    /// Counts the failures and re-queues of the requests an event settled, now that its
    /// records are known.
    fn settle_expected(&mut self, x: &mut Expected) {
        let mut requeued = BTreeSet::new();
        for l in x.settled.drain(..) {
            if l.generation != self.generation {
                continue;
            }
            for id in l.ids {
                let pos = self.position((id & 0xffff_ffff) as usize);
                let open = self.accepted[pos].is_none() && !x.records.contains(&pos);
                if open && (l.failed || l.refused) {
                    self.errors[pos] += 1;
                }
                let held = self.live.values().any(|o| o.ids.contains(&id));
                if open && !held && requeued.insert(pos) {
                    self.counters.redispatched += 1;
                }
            }
        }
    }
}

/// Whether `r` answers request `l`: from its worker, its evaluations in order, finite fitness.
fn answers(l: &Live, r: &EvalReply) -> bool {
    r.worker_id == l.worker.as_str()
        && r.results.len() == l.ids.len()
        && r.results.iter().zip(&l.ids).all(|(res, id)| {
            res.eval_id == *id
                && res
                    .outcome
                    .as_ref()
                    .ok()
                    .is_none_or(|s| s.fitness.is_finite())
        })
}

/// A corrupted frame: truncated, bit-flipped in its version, garbage, or emptied.
fn corrupt(rng: &mut ChaCha8Rng, mut frame: Vec<u8>) -> Result<Vec<u8>, String> {
    match rng.random_range(0..4) {
        0 => {
            let keep = rng.random_range(0..frame.len());
            frame.truncate(keep);
        }
        1 => frame[0] ^= 0x40,
        2 => frame = (0..rng.random_range(0..64)).map(|_| rng.random()).collect(),
        _ => frame.push(rng.random()),
    }
    Ok(frame)
}

/// A random profile: mostly well-behaved, some slow or fast, some faulty.
fn profile(rng: &mut ChaCha8Rng, faulty: f64) -> Profile {
    let p = |rng: &mut ChaCha8Rng, max: f64| {
        if rng.random_bool(faulty) {
            rng.random_range(0.0..max)
        } else {
            0.0
        }
    };
    Profile {
        slots: if rng.random_bool(0.7) {
            1
        } else {
            rng.random_range(2..=4)
        },
        speed: [0.25, 1.0, 1.0, 1.0, 3.0, 20.0][rng.random_range(0..6)],
        refuse: p(rng, 0.1),
        fail: p(rng, 0.02),
        duplicate: p(rng, 0.3),
        delay: p(rng, 0.3),
        corrupt: p(rng, 0.1),
        junk: p(rng, 0.3),
        foreign: rng.random_bool(0.03),
        garbage_hello: rng.random_bool(0.03),
    }
}

/// One seeded schedule, run and checked; its counters, and whether it (rightly) gave up.
fn simulate(seed: u64) -> (Counters, bool) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = if rng.random_bool(0.3) {
        rng.random_range(1..=4)
    } else {
        rng.random_range(1..=64)
    };
    let faulty = [0.0, 0.2, 0.6][rng.random_range(0..3)];
    let base_cost = 10f64.powf(rng.random_range(-5.0..-1.5));
    let generations = rng.random_range(1..=4);
    let size = rng.random_range(1..=120);
    let initial = Duration::from_secs(rng.random_range(1..=30));
    let workers: Vec<SimWorker> = (0..n)
        .map(|i| SimWorker {
            id: format!("sim-{i}"),
            profile: profile(&mut rng, faulty),
            alive: false,
            hung_until: None,
            left_in_hang: false,
            waiting: Vec::new(),
            running: BTreeMap::new(),
        })
        .collect();
    let mut sim = Sim {
        seed,
        rng,
        now: Duration::ZERO,
        seq: 0,
        agenda: BTreeMap::new(),
        workers,
        scheduler: Scheduler::new("sim".into(), "digest".into(), SIMULATOR.into(), initial),
        ledger: Ledger::default(),
        base_cost,
        cancelled: BTreeSet::new(),
        gave_up: false,
    };
    // Worker 0 is well-behaved, never killed and never foreign: a generation always has someone.
    sim.workers[0].profile = Profile {
        foreign: false,
        garbage_hello: false,
        refuse: 0.0,
        fail: 0.0,
        ..sim.workers[0].profile.clone()
    };
    // Faults fall while the run is on: about its length if every worker were well.
    let slots: usize = sim.workers.iter().map(|w| w.profile.slots).sum();
    let work = base_cost * 1.5 * size as f64 * generations as f64;
    let horizon = Duration::from_secs_f64((2.0 * work / slots as f64).max(0.005));
    for w in 0..n {
        let join = if w == 0 || sim.rng.random_bool(0.7) {
            Duration::ZERO
        } else {
            sim.rng.random_range(Duration::ZERO..horizon)
        };
        sim.at(join, Happening::Join(w));
        if w > 0 && sim.rng.random_bool(faulty * 0.5) {
            let when = sim.rng.random_range(join..join + horizon);
            sim.at(when, Happening::Kill(w));
        }
        if sim.rng.random_bool(faulty * 0.5) {
            let when = sim.rng.random_range(join..join + horizon);
            let length = Duration::from_millis(sim.rng.random_range(1..20_000));
            sim.at(when, Happening::Hang(w, length));
        }
    }
    for generation in 0..generations {
        sim.round(generation, size);
        if sim.gave_up {
            break;
        }
    }
    if sim.scheduler.counters() != &sim.ledger.counters {
        sim.fail(format!(
            "the counters say\n{:#?}\nthe schedule did\n{:#?}",
            sim.scheduler.counters(),
            sim.ledger.counters
        ));
    }
    (sim.ledger.counters, sim.gave_up)
}

/// How many schedules saw each kind of event at least once, to show what the run covered.
fn tally(seen: &mut BTreeMap<&'static str, u64>, c: &Counters, gave_up: bool) {
    for (name, n) in [
        ("timeouts", c.timeouts),
        ("lost replies", c.lost_replies),
        ("duplicate replies", c.duplicate_replies),
        ("stale replies", c.stale_replies),
        ("malformed replies", c.malformed_replies),
        ("refusals", c.refused_by_worker),
        ("failed evaluations", c.failed_evaluations),
        ("refused workers", c.refused_workers),
        ("straggler copies", c.straggler_duplicates),
        ("re-dispatches", c.redispatched),
        ("give-ups", u64::from(gave_up)),
    ] {
        *seen.entry(name).or_default() += u64::from(n > 0);
    }
}

fn schedules() -> std::ops::Range<u64> {
    if let Some(seed) = std::env::var("GGE_SIM_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        return seed..seed + 1;
    }
    let n = std::env::var("GGE_SIM_SCHEDULES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(CI_SCHEDULES);
    0..n
}

#[test]
fn the_scheduler_survives_thousands_of_fault_schedules() {
    let started = std::time::Instant::now();
    let range = schedules();
    let count = range.end - range.start;
    let mut seen = BTreeMap::new();
    for seed in range {
        let (counters, gave_up) = simulate(seed);
        tally(&mut seen, &counters, gave_up);
    }
    println!(
        "{count} simulated schedules in {:.1} s; schedules with {seen:?}",
        started.elapsed().as_secs_f64()
    );
}
