//! What the scheduler must answer, from what the schedule did: requests live and answered, each
//! task's readings and result, who is quarantined, and every counter. It keeps its own account,
//! apart from the scheduler's state; the one thing it cannot know, whether a verified worker's
//! lone result was sampled (the verifier's own draw), it reads from what the scheduler recorded.

use crate::trust::{same, Decision, Reading, TrustBook};
use crate::world::{truth, SIMULATOR};
use coordinator::scheduler::{
    eval_id, Counters, Event, QueryId, Task, Time, WorkerId, MAX_BATCH, MAX_ERRORS_PER_EVALUATION,
};
use coordinator::verify::Trust;
use protocol::message::{EvalItem, EvalReply, EvalRequest, Score};
use protocol::{Envelope, Message};
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

/// How an accepted result came to be believed.
#[derive(Debug, Clone, PartialEq)]
pub enum How {
    /// A trusted worker's (or any worker's, verification off).
    Trusted,
    /// Two workers gave it, or a trusted one confirmed it.
    Confirmed,
    /// A verified worker's, unsampled: taken on trust.
    OnTrust(WorkerId),
}

#[derive(Debug, Clone)]
pub struct Accepted {
    pub score: Score,
    pub how: How,
}

#[derive(Debug, Clone)]
struct Live {
    worker: WorkerId,
    round: u64,
    ids: Vec<u64>,
    /// Those of its evaluations a part of its answer came for.
    answered: BTreeSet<u64>,
    /// Evaluations it carries as copies of ones another request held when it was sent.
    copies: BTreeSet<u64>,
    deadline: Time,
    refused: bool,
}

/// How one evaluation of a settled request ended.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Ending {
    Unanswered,
    Refused,
    Failed,
    Scored,
}

/// A settled request: its evaluations and whether its round was current when it settled.
#[derive(Debug)]
struct Settled {
    counted: bool,
    round: u64,
    ids: Vec<(u64, Ending)>,
}

/// What the scheduler must answer to one event.
#[derive(Debug, Default)]
pub struct Expected {
    /// Task positions recorded, with their scores.
    pub records: BTreeMap<usize, Score>,
    pub cancels: BTreeSet<QueryId>,
    /// Workers to quarantine, each with the result that showed it lying.
    pub quarantined: Vec<(WorkerId, String)>,
    pub rollback: Option<u32>,
    /// Tasks the scheduler may give up on (failed too often, or disputed).
    pub give_ups: BTreeSet<usize>,
    settled: Vec<Settled>,
}

/// What a schedule showed, for the coverage the test asserts.
#[derive(Debug, Default, Clone)]
pub struct Seen {
    /// Valid results read that were lies.
    pub lies_read: u64,
    /// Liars caught while on probation, and verified liars caught by a sampled lie.
    pub caught_on_probation: u64,
    pub caught_by_sample: u64,
    /// Untrusted results confirmed by a straggler's copy.
    pub confirmed_by_copy: u64,
    /// Lies taken on trust.
    pub lies_on_trust: u64,
    /// A liar left (died, or hung past its lease) after one of its lies was read; one died.
    pub liar_left_after_lying: u64,
    pub liar_died_after_lying: u64,
}

pub struct Ledger {
    pub counters: Counters,
    live: BTreeMap<QueryId, Live>,
    streaming: BTreeMap<QueryId, Live>,
    pub joined: BTreeMap<WorkerId, usize>,
    /// The serial of the round being evaluated; none once a roll-back dropped it.
    round: Option<u64>,
    rounds: u64,
    pub generation: u32,
    tasks: Vec<Task>,
    pub accepted: Vec<Option<Accepted>>,
    errors: Vec<u32>,
    /// Per task: the readings waiting for a second opinion.
    readings: Vec<Vec<Reading>>,
    /// Per task: the verified worker whose lone lie was sampled.
    sampled: BTreeMap<usize, WorkerId>,
    pub trust: TrustBook,
    /// Workers with a lie read, and those of them whose lie was compared with the truth.
    pub liars_read: BTreeSet<WorkerId>,
    pub liars_compared: BTreeSet<WorkerId>,
    pub seen: Seen,
}

impl Ledger {
    pub fn new(trust: TrustBook) -> Self {
        Self {
            counters: Counters::default(),
            live: BTreeMap::new(),
            streaming: BTreeMap::new(),
            joined: BTreeMap::new(),
            round: None,
            rounds: 0,
            generation: 0,
            tasks: Vec::new(),
            accepted: Vec::new(),
            errors: Vec::new(),
            readings: Vec::new(),
            sampled: BTreeMap::new(),
            trust,
            liars_read: BTreeSet::new(),
            liars_compared: BTreeSet::new(),
            seen: Seen::default(),
        }
    }

    pub fn start(&mut self, generation: u32, tasks: Vec<Task>) {
        self.rounds += 1;
        self.round = Some(self.rounds);
        self.generation = generation;
        self.accepted = vec![None; tasks.len()];
        self.errors = vec![0; tasks.len()];
        self.readings = vec![Vec::new(); tasks.len()];
        self.sampled.clear();
        self.tasks = tasks;
    }

    pub fn position(&self, index: usize) -> usize {
        self.tasks
            .iter()
            .position(|t| t.index == index)
            .expect("a task of the round")
    }

    fn position_of(&self, id: u64) -> usize {
        self.position((id & 0xffff_ffff) as usize)
    }

    pub fn item(&self, pos: usize) -> EvalItem {
        let t = &self.tasks[pos];
        EvalItem {
            eval_id: eval_id(self.generation, t.index),
            genome: t.genome.clone(),
            seed: t.seed,
            phase: t.phase,
        }
    }

    /// Failed requests of task `pos` (refusals and failures).
    pub fn errors(&self, pos: usize) -> u32 {
        self.errors[pos]
    }

    /// Task `pos`'s readings and their workers' standing, to explain a failure.
    pub fn explain(&self, pos: usize) -> String {
        let readings: Vec<String> = self.readings[pos]
            .iter()
            .map(|r| {
                let standing = match self.trust.trust(&r.worker) {
                    Trust::Trusted => "trusted".to_string(),
                    Trust::Verified => "verified".to_string(),
                    Trust::Probation { matched } => format!("on probation, {matched} matched"),
                };
                format!("{} ({standing}): {}", r.worker, r.score.fitness)
            })
            .collect();
        format!(
            "task {} of generation {}, undisturbed {}, readings waiting [{}]",
            self.tasks[pos].index,
            self.generation,
            truth(&self.item(pos)).fitness,
            readings.join(", ")
        )
    }

    /// Counts `event` as the schedule saw it and says what the scheduler must answer at
    /// `now`. `recorded`: the task positions the scheduler recorded (read only to learn which
    /// verified workers' lone results its draw sampled).
    pub fn expect(&mut self, now: Time, event: &Event, recorded: &BTreeSet<usize>) -> Expected {
        let mut x = Expected::default();
        match event {
            Event::Hello { worker, hello } => match hello {
                Ok(_) if self.trust.quarantined.contains(worker) => {
                    self.counters.refused_workers += 1
                }
                Ok(h) if h.simulator == SIMULATOR => {
                    let w: usize = worker.as_str().rsplit('-').next().unwrap().parse().unwrap();
                    self.joined.insert(worker.clone(), w);
                }
                _ => self.counters.refused_workers += 1,
            },
            Event::Left { worker } => {
                if self.joined.contains_key(worker) && self.liars_read.contains(worker) {
                    self.seen.liar_left_after_lying += 1;
                }
                self.left(worker, &mut x)
            }
            Event::Reply { query, reply } => self.reply(*query, reply, recorded, &mut x),
            Event::Ended { query } => {
                self.streaming.remove(query);
                if let Some(l) = self.live.remove(query) {
                    if !l.refused {
                        self.counters.lost_replies += 1;
                    }
                    x.settled.push(self.unanswered(l));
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
            let l = self.live.remove(&q).expect("live");
            x.settled.push(self.unanswered(l));
        }
        self.settle(&mut x);
        x
    }

    /// A request settled without its answer.
    fn unanswered(&self, l: Live) -> Settled {
        let ending = if l.refused {
            Ending::Refused
        } else {
            Ending::Unanswered
        };
        Settled {
            counted: Some(l.round) == self.round,
            round: l.round,
            ids: (l.ids.iter())
                .filter(|id| !l.answered.contains(id))
                .map(|&id| (id, ending))
                .collect(),
        }
    }

    /// `worker` left (or was quarantined): its live requests are cancelled.
    fn left(&mut self, worker: &WorkerId, x: &mut Expected) {
        if self.joined.remove(worker).is_none() {
            return;
        }
        self.trust.forget(worker);
        let gone: Vec<QueryId> = self
            .live
            .iter()
            .filter(|(_, l)| &l.worker == worker)
            .map(|(q, _)| *q)
            .collect();
        for q in gone {
            x.cancels.insert(q);
            let l = self.live.remove(&q).expect("live");
            x.settled.push(self.unanswered(l));
        }
    }

    fn reply(
        &mut self,
        query: QueryId,
        reply: &Result<Vec<u8>, String>,
        recorded: &BTreeSet<usize>,
        x: &mut Expected,
    ) {
        let message = match reply.as_ref().map(|f| Envelope::decode(f)) {
            Ok(Ok(m)) => Some(m),
            _ => None,
        };
        let Some(l) = self.live.get_mut(&query) else {
            let c = &mut self.counters;
            match (self.streaming.get(&query), message) {
                (None, _) => c.stale_replies += 1,
                (Some(l), Some(Message::Reply(r))) if part(l, &r) == Part::Copy => {
                    c.stale_replies += 1
                }
                (Some(_), Some(Message::Refused(_))) => c.refused_by_worker += 1,
                (Some(_), _) => c.malformed_replies += 1,
            }
            return;
        };
        let r = match message {
            Some(Message::Refused(_)) => {
                self.counters.refused_by_worker += 1;
                l.refused = true;
                return;
            }
            Some(Message::Reply(r)) => match part(l, &r) {
                Part::Answer => r,
                Part::Copy => return self.counters.stale_replies += 1,
                Part::Malformed => return self.counters.malformed_replies += 1,
            },
            _ => return self.counters.malformed_replies += 1,
        };
        l.answered.extend(r.results.iter().map(|res| res.eval_id));
        let l = l.clone();
        if l.answered.len() == l.ids.len() {
            self.live.remove(&query);
            self.streaming.insert(query, l.clone());
        }
        if Some(l.round) != self.round {
            self.counters.stale_replies += 1;
            return;
        }
        self.answer(&l, r, recorded, x);
    }

    /// A valid answer of the current round: its scores read, its failures counted, the liars
    /// it showed quarantined.
    fn answer(&mut self, l: &Live, r: EvalReply, recorded: &BTreeSet<usize>, x: &mut Expected) {
        let mut ids = Vec::new();
        let mut liars = BTreeSet::new();
        for res in r.results {
            match res.outcome {
                Ok(score) => {
                    ids.push((res.eval_id, Ending::Scored));
                    let reading = Reading {
                        worker: l.worker.clone(),
                        score,
                        copy: l.copies.contains(&res.eval_id),
                    };
                    let pos = self.position_of(res.eval_id);
                    liars.extend(self.read(pos, reading, recorded, x));
                }
                Err(_) => {
                    self.counters.failed_evaluations += 1;
                    ids.push((res.eval_id, Ending::Failed));
                }
            }
        }
        x.settled.push(Settled {
            counted: true,
            round: l.round,
            ids,
        });
        self.quarantine(&liars, x);
    }

    /// Task `pos`'s `reading`: a duplicate, held for another, or deciding the task. Returns
    /// the workers it showed lying.
    fn read(
        &mut self,
        pos: usize,
        reading: Reading,
        recorded: &BTreeSet<usize>,
        x: &mut Expected,
    ) -> Vec<WorkerId> {
        let w = reading.worker.clone();
        if self.accepted[pos].is_some() || self.readings[pos].iter().any(|r| r.worker == w) {
            self.counters.duplicate_replies += 1;
            return Vec::new();
        }
        let lie = !same(&reading.score, &truth(&self.item(pos)));
        if lie {
            self.seen.lies_read += 1;
            self.liars_read.insert(w.clone());
        }
        self.readings[pos].push(reading.clone());
        match self.trust.decide(&self.readings[pos]) {
            Decision::Repeat => Vec::new(),
            Decision::Disputed => {
                x.give_ups.insert(pos);
                Vec::new()
            }
            Decision::Sample if recorded.contains(&pos) => {
                self.trust.taken_on_trust(&w, self.generation, pos);
                self.seen.lies_on_trust += u64::from(lie);
                self.record(pos, reading.score, How::OnTrust(w), x);
                Vec::new()
            }
            Decision::Sample => {
                if lie {
                    self.sampled.insert(pos, w);
                }
                Vec::new()
            }
            Decision::Record { score, liars } => {
                self.decided(pos, score, &liars, x);
                liars
            }
        }
    }

    /// Task `pos` is decided as `score` over its readings; `liars` gave another.
    fn decided(&mut self, pos: usize, score: Score, liars: &[WorkerId], x: &mut Expected) {
        let readings = &self.readings[pos];
        let how = match readings.len() {
            1 => How::Trusted,
            _ => How::Confirmed,
        };
        if readings.len() > 1 {
            self.counters.confirmed += 1;
            let first = &readings[0];
            let confirming = readings[1..]
                .iter()
                .any(|r| r.copy && same(&r.score, &score));
            if !self.trust.is_trusted(&first.worker) && confirming {
                self.seen.confirmed_by_copy += 1;
            }
        }
        self.counters.mismatches += liars.len() as u64;
        for liar in liars {
            let theirs = readings.iter().find(|r| &r.worker == liar).unwrap();
            let why = format!(
                "{liar} gave task {} of generation {} the result {}, the accepted one is {}",
                self.tasks[pos].index, self.generation, theirs.score.fitness, score.fitness
            );
            match (self.trust.trust(liar), self.sampled.get(&pos)) {
                (Trust::Probation { .. }, _) => self.seen.caught_on_probation += 1,
                (_, Some(s)) if s == liar => self.seen.caught_by_sample += 1,
                _ => {}
            }
            self.liars_compared.insert(liar.clone());
            x.quarantined.push((liar.clone(), why));
        }
        self.record(pos, score, how, x);
    }

    fn record(&mut self, pos: usize, score: Score, how: How, x: &mut Expected) {
        self.readings[pos].clear();
        self.accepted[pos] = Some(Accepted { score, how });
        x.records.insert(pos, score);
    }

    /// Quarantines `liars`: their requests cancelled, their readings thrown away; a roll-back
    /// to the oldest generation of their results taken on trust.
    fn quarantine(&mut self, liars: &BTreeSet<WorkerId>, x: &mut Expected) {
        let mut back: Option<u32> = None;
        for liar in liars {
            if self.trust.quarantined.contains(liar) {
                continue;
            }
            let (oldest, taken) = self.trust.quarantine(liar);
            self.counters.quarantined_workers += 1;
            self.counters.discarded_results += taken as u64;
            self.left(liar, x);
            for readings in &mut self.readings {
                let before = readings.len();
                readings.retain(|r| &r.worker != liar);
                self.counters.discarded_results += (before - readings.len()) as u64;
            }
            back = back.into_iter().chain(oldest).min();
        }
        if let Some(generation) = back {
            self.counters.rollbacks += 1;
            self.trust.roll_back(generation);
            x.rollback = Some(generation);
            self.round = None;
        }
    }

    /// Counts the failures and re-queues of the requests an event settled. A task goes back
    /// to the queue when the last request holding it settles.
    fn settle(&mut self, x: &mut Expected) {
        let settled = std::mem::take(&mut x.settled);
        let mut requeued = BTreeSet::new();
        for (k, s) in settled.iter().enumerate() {
            if !s.counted {
                continue;
            }
            for &(id, ending) in &s.ids {
                let pos = self.position_of(id);
                let open = self.accepted[pos].is_none();
                if open && matches!(ending, Ending::Refused | Ending::Failed) {
                    self.errors[pos] += 1;
                    if self.errors[pos] >= MAX_ERRORS_PER_EVALUATION {
                        x.give_ups.insert(pos);
                    }
                }
                let held = self.holds(s.round, id)
                    || settled[k + 1..]
                        .iter()
                        .any(|o| o.round == s.round && o.ids.iter().any(|(i, _)| *i == id));
                if open && !held && requeued.insert(pos) {
                    match ending {
                        Ending::Scored => self.counters.repeated += 1,
                        _ => self.counters.redispatched += 1,
                    }
                }
            }
        }
    }

    /// Whether a live request of round `round` holds evaluation `id`.
    fn holds(&self, round: u64, id: u64) -> bool {
        self.live
            .values()
            .any(|l| l.round == round && l.ids.contains(&id) && !l.answered.contains(&id))
    }

    /// Request `query` of `request` to `worker` (who may hold `may_hold`), leased for
    /// `lease` from `now`: checked against what may be sent, and counted.
    pub fn sent(
        &mut self,
        now: Time,
        query: QueryId,
        worker: &WorkerId,
        request: &EvalRequest,
        lease: Duration,
        may_hold: usize,
    ) -> Result<(), String> {
        let holding = self.live.values().filter(|l| &l.worker == worker).count();
        if holding >= may_hold {
            return Err(format!(
                "{worker} sent request {query:?} while holding {holding}; it may hold {may_hold}"
            ));
        }
        if request.evals.is_empty() || request.evals.len() > MAX_BATCH {
            return Err(format!("a request of {} evaluations", request.evals.len()));
        }
        let round = self.round.expect("a round to send from");
        let mut copies = BTreeSet::new();
        for e in &request.evals {
            let pos = self.position_of(e.eval_id);
            if e.eval_id >> 32 != u64::from(self.generation) || self.accepted[pos].is_some() {
                return Err(format!(
                    "evaluation {} sent, not an open one of generation {}",
                    e.eval_id, self.generation
                ));
            }
            if *e != self.item(pos) {
                return Err(format!(
                    "evaluation {} sent with other contents than its task",
                    e.eval_id
                ));
            }
            let copy = self.holds(round, e.eval_id);
            if copy {
                copies.insert(e.eval_id);
            }
            self.may_check(pos, worker, copy)?;
        }
        let c = &mut self.counters;
        c.requests += 1;
        c.dispatched += request.evals.len() as u64;
        c.straggler_duplicates += copies.len() as u64;
        let live = Live {
            worker: worker.clone(),
            round,
            ids: request.evals.iter().map(|e| e.eval_id).collect(),
            answered: BTreeSet::new(),
            copies,
            deadline: now + lease,
            refused: false,
        };
        self.live.insert(query, live);
        Ok(())
    }

    /// Whether task `pos` may go to `worker`: never to check its own result; a repeat (not a
    /// straggler's copy) only to a trusted worker while one is here.
    fn may_check(&self, pos: usize, worker: &WorkerId, copy: bool) -> Result<(), String> {
        let readings = &self.readings[pos];
        if readings.iter().any(|r| &r.worker == worker) {
            return Err(format!(
                "{} sent to {worker} to check its own result",
                self.explain(pos)
            ));
        }
        let trusted_here = self.joined.keys().find(|w| self.trust.is_trusted(w));
        if let Some(t) = trusted_here.filter(|_| !copy && !readings.is_empty()) {
            if !self.trust.is_trusted(worker) {
                return Err(format!(
                    "{} sent to untrusted {worker} for a second opinion while trusted {t} is here",
                    self.explain(pos)
                ));
            }
        }
        Ok(())
    }
}

/// What a reply is to request `l`.
#[derive(Debug, PartialEq)]
enum Part {
    /// From its worker, results of a run of its evaluations in order, none answered before,
    /// each a finite fitness or a failure.
    Answer,
    /// As valid, for evaluations all answered before.
    Copy,
    Malformed,
}

fn part(l: &Live, r: &EvalReply) -> Part {
    let Some(at) = r
        .results
        .first()
        .and_then(|f| l.ids.iter().position(|&i| i == f.eval_id))
    else {
        return Part::Malformed;
    };
    let valid = r.worker_id == l.worker.as_str()
        && at + r.results.len() <= l.ids.len()
        && r.results.iter().zip(&l.ids[at..]).all(|(res, id)| {
            res.eval_id == *id
                && res
                    .outcome
                    .as_ref()
                    .ok()
                    .is_none_or(|s| s.fitness.is_finite())
        });
    let before = r
        .results
        .iter()
        .filter(|res| l.answered.contains(&res.eval_id))
        .count();
    match (valid, before) {
        (true, 0) => Part::Answer,
        (true, n) if n == r.results.len() => Part::Copy,
        _ => Part::Malformed,
    }
}
