//! The simulated cluster: workers (trusted, honest or lying; slow, fast, refusing, failing,
//! hanging, dying, foreign) and a bus that delays, duplicates, reorders and corrupts their
//! replies, in virtual time. It knows nothing of the scheduler: it turns what happens into the
//! events to deliver to it.

use coordinator::scheduler::{Event, HelloFailure, QueryId, Time, WorkerId};
use protocol::message::{
    EvalFailure, EvalItem, EvalReply, EvalRequest, EvalResult, Score, WorkerHello,
};
use protocol::{Envelope, Message};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::time::Duration;

pub const SIMULATOR: &str = "sim-physics";
/// The bus drops a hung worker's liveliness after this long.
pub const LIVELINESS_LEASE: Duration = Duration::from_secs(10);

pub fn us(n: u64) -> Duration {
    Duration::from_micros(n)
}

/// The undisturbed fitness of an evaluation: a pure function of what it was asked.
pub fn truth(item: &EvalItem) -> Score {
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

/// Whose a worker is and whether it tells the truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Kind {
    /// One of the coordinator's own local workers.
    Trusted,
    Honest,
    /// Answers `after` evaluations honestly, then lies with fitness + `offset`.
    Liar {
        after: u32,
        offset: f64,
    },
}

/// How a simulated worker behaves.
#[derive(Debug, Clone)]
pub struct Profile {
    pub kind: Kind,
    pub slots: usize,
    /// Multiplies every evaluation's cost (slow and fast workers).
    pub speed: f64,
    /// Per request: refuse it.
    pub refuse: f64,
    /// Per evaluation: fail it.
    pub fail: f64,
    /// Per reply: send it twice; delay it (reordering); replace it by a corrupt one; add junk.
    pub duplicate: f64,
    pub delay: f64,
    pub corrupt: f64,
    pub junk: f64,
    /// Answers its hello as another simulator build, or with garbage.
    pub foreign: bool,
    pub garbage_hello: bool,
}

#[derive(Debug)]
pub struct SimWorker {
    pub id: WorkerId,
    pub profile: Profile,
    pub alive: bool,
    /// Hung until then (no work progresses).
    hung_until: Option<Time>,
    /// Its liveliness was lost during a hang; it says hello again when it recovers.
    left_in_hang: bool,
    waiting: Vec<(QueryId, EvalRequest)>,
    /// Requests running, each on a slot, with how many of their evaluations were answered.
    running: BTreeMap<QueryId, (EvalRequest, usize)>,
    /// Evaluations it answered (a liar lies once it has answered `after`).
    answered: u32,
}

impl SimWorker {
    pub fn new(id: WorkerId, profile: Profile) -> Self {
        Self {
            id,
            profile,
            alive: false,
            hung_until: None,
            left_in_hang: false,
            waiting: Vec::new(),
            running: BTreeMap::new(),
            answered: 0,
        }
    }

    /// Its score for `item`: the truth, or a lie once a liar has answered enough.
    fn score(&mut self, item: &EvalItem) -> Score {
        let mut s = truth(item);
        if let Kind::Liar { after, offset } = self.profile.kind {
            if self.answered >= after {
                s.fitness += offset;
            }
        }
        self.answered += 1;
        s
    }
}

/// What happens at a moment of virtual time.
#[derive(Debug)]
pub enum Happening {
    Deliver(Event),
    Arrive(usize, QueryId, EvalRequest),
    Done(usize, QueryId),
    Join(usize),
    Kill(usize),
    Hang(usize, Duration),
    Recover(usize),
}

pub struct World {
    pub rng: ChaCha8Rng,
    pub now: Time,
    seq: u64,
    agenda: BTreeMap<(Time, u64), Happening>,
    pub workers: Vec<SimWorker>,
    base_cost: f64,
    /// An evaluation every worker fails (its genome breaks the physics): the run gives up.
    pub poisoned: Option<u64>,
}

impl World {
    pub fn new(rng: ChaCha8Rng, workers: Vec<SimWorker>, base_cost: f64) -> Self {
        Self {
            rng,
            now: Duration::ZERO,
            seq: 0,
            agenda: BTreeMap::new(),
            workers,
            base_cost,
            poisoned: None,
        }
    }

    pub fn at(&mut self, when: Time, what: Happening) {
        self.seq += 1;
        self.agenda.insert((when.max(self.now), self.seq), what);
    }

    /// When the next happening is due.
    pub fn next(&self) -> Option<Time> {
        self.agenda.first_key_value().map(|(k, _)| k.0)
    }

    /// The next happening, with the clock moved to it.
    pub fn pop(&mut self) -> Option<Happening> {
        let ((when, _), what) = self.agenda.pop_first()?;
        self.now = self.now.max(when);
        Some(what)
    }

    fn latency(&mut self) -> Duration {
        us(self.rng.random_range(30..400))
    }

    /// Request `query` leaves for worker `w`.
    pub fn send(&mut self, w: usize, query: QueryId, request: EvalRequest) {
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
            assert_eq!(
                request.chunks,
                [request.evals.len() as u32],
                "one chunk per request"
            );
            let took = self.part_cost(w, &request, 0);
            self.workers[w].running.insert(query, (request, 0));
            self.at(self.now + took, Happening::Done(w, query));
        }
    }

    /// What worker `w` takes for the part of `request` that starts at evaluation `from`.
    fn part_cost(&self, w: usize, request: &EvalRequest, from: usize) -> Duration {
        let part =
            &request.evals[from..(from + request.reply_every as usize).min(request.evals.len())];
        let speed = self.workers[w].profile.speed;
        part.iter().map(|e| cost(self.base_cost, e, speed)).sum()
    }

    /// A worker answers the next part of a request (`reply_every` evaluations): its reply
    /// (maybe refused, failed, lied, duplicated, delayed, corrupted, with junk around it); after
    /// the last part (or a refusal), the end of the stream.
    fn answer(&mut self, w: usize, query: QueryId) {
        let (request, from) = self.workers[w].running.remove(&query).expect("running");
        let to = (from + request.reply_every as usize).min(request.evals.len());
        let p = self.workers[w].profile.clone();
        let id = self.workers[w].id.clone();
        let mut frames: Vec<Result<Vec<u8>, String>> = Vec::new();
        if self.rng.random_bool(p.junk) {
            frames.push(self.junk(&request, id.as_str()));
        }
        let refused = from == 0 && self.rng.random_bool(p.refuse);
        let message = if refused {
            Message::Refused("the simulated worker refuses".into())
        } else {
            let mut results = Vec::with_capacity(to - from);
            for e in &request.evals[from..to] {
                let fails = self.rng.random_bool(p.fail) || self.poisoned == Some(e.eval_id);
                let outcome = match fails {
                    true => Err(EvalFailure::Panicked("simulated".into())),
                    false => Ok(self.workers[w].score(e)),
                };
                results.push(EvalResult {
                    eval_id: e.eval_id,
                    micros: cost(self.base_cost, e, p.speed).as_micros() as u64,
                    outcome,
                });
            }
            Message::Reply(EvalReply {
                worker_id: id.to_string(),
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
        if !refused && to < request.evals.len() {
            let took = self.part_cost(w, &request, to);
            self.workers[w].running.insert(query, (request, to));
            return self.at(self.now + took, Happening::Done(w, query));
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
            // Out of order (a part of a request is any run of its evaluations, in order).
            4 => Ok(reply(worker, [ids.clone(), ids].concat(), 1.0)),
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
                worker_id: worker.id.to_string(),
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
            worker: worker.id.clone(),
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
            self.at(when, Happening::Deliver(Event::Left { worker: id }));
        }
    }

    /// Carries out one happening; the event it brings to the scheduler, if any.
    pub fn step(&mut self, what: Happening) -> Option<Event> {
        match what {
            Happening::Deliver(event) => return Some(event),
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
            Happening::Hang(w, length) => self.hang(w, length),
            Happening::Recover(w) => {
                self.workers[w].hung_until = None;
                if self.workers[w].alive && std::mem::take(&mut self.workers[w].left_in_hang) {
                    self.hello(w);
                }
                self.pump(w);
            }
        }
        None
    }

    /// Worker `w` stops working for `length`; past the bus's liveliness lease it is seen to
    /// leave, and says hello again when it recovers.
    fn hang(&mut self, w: usize, length: Duration) {
        if !self.workers[w].alive || self.workers[w].hung_until.is_some() {
            return;
        }
        self.workers[w].hung_until = Some(self.now + length);
        self.at(self.now + length, Happening::Recover(w));
        if length > LIVELINESS_LEASE {
            self.workers[w].left_in_hang = true;
            let worker = self.workers[w].id.clone();
            self.at(
                self.now + LIVELINESS_LEASE,
                Happening::Deliver(Event::Left { worker }),
            );
        }
    }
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
