//! One schedule played: the world's happenings delivered to the scheduler in virtual time, every
//! answer checked against the ledger, generations run from the results accepted for the one
//! before (so a lie taken on trust changes all after it), roll-backs obeyed, and the end state
//! checked against the undisturbed run.

use crate::ledger::{Accepted, Expected, How, Ledger};
use crate::trust::same;
use crate::world::{truth, Happening, Kind, World};
use coordinator::scheduler::{eval_id, Event, Order, QueryId, Scheduler, Task, WorkerId};
use protocol::message::{EvalItem, Score};
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;

/// A generation that has not completed after this much virtual time has stalled.
const ROUND_LIMIT: Duration = Duration::from_secs(3600);

/// How a round ended.
enum End {
    Complete,
    RollBack(u32),
    GaveUp,
}

pub struct Sim {
    pub seed: u64,
    pub world: World,
    pub scheduler: Scheduler,
    pub ledger: Ledger,
    /// Requests the scheduler cancelled: their replies are no longer read.
    cancelled: BTreeSet<QueryId>,
    /// The scheduler gave up on a task that failed too often, or was disputed.
    pub gave_up: bool,
    rolled_back: Option<u32>,
    /// Accepted results of each finished generation, in task order.
    pub history: Vec<Vec<Accepted>>,
    /// Print every event and the orders it brings (`GGE_SIM_TRACE=1`, for a replay).
    trace: bool,
}

impl Sim {
    pub fn new(seed: u64, world: World, scheduler: Scheduler, ledger: Ledger) -> Self {
        Self {
            seed,
            world,
            scheduler,
            ledger,
            cancelled: BTreeSet::new(),
            gave_up: false,
            rolled_back: None,
            history: Vec::new(),
            trace: std::env::var_os("GGE_SIM_TRACE").is_some(),
        }
    }

    pub fn fail(&self, what: String) -> ! {
        panic!(
            "simulated schedule {} failed at {:?}: {what}\nreplay: GGE_SIM_SEED={} cargo test --release -p coordinator --test simulation -- --nocapture",
            self.seed, self.world.now, self.seed
        )
    }

    /// Runs `generations` of `size` tasks, going back where a roll-back says; a schedule
    /// with `liars` rolls back at most that often (each roll-back quarantines one), so it
    /// runs at most `generations` rounds per roll-back and once more.
    pub fn run(&mut self, generations: u32, size: usize, liars: usize) {
        let mut g = 0;
        for _ in 0..=generations as usize * (liars + 1) {
            if g == generations {
                return;
            }
            let tasks = self.tasks(g, size);
            match self.round(g, tasks) {
                End::Complete => {
                    let scores = self.ledger.accepted.iter().flatten().cloned().collect();
                    self.history.push(scores);
                    g += 1;
                }
                End::RollBack(back) if back <= g => {
                    let rollbacks = self.scheduler.counters().rollbacks;
                    if rollbacks > liars as u64 {
                        self.fail(format!("{rollbacks} roll-backs with {liars} liars"));
                    }
                    self.history.truncate(back as usize);
                    g = back;
                }
                End::RollBack(back) => self.fail(format!(
                    "a roll-back to generation {back}, after generation {g}"
                )),
                End::GaveUp => return,
            }
        }
        self.fail(format!(
            "generation {g} of {generations} not reached after {} roll-backs",
            self.scheduler.counters().rollbacks
        ));
    }

    /// Generation `g`'s tasks: genomes from the results accepted for generation g − 1.
    fn tasks(&self, g: u32, size: usize) -> Vec<Task> {
        tasks(&self.history, g, size)
    }

    /// Runs one generation to its end.
    fn round(&mut self, generation: u32, tasks: Vec<Task>) -> End {
        self.ledger.start(generation, tasks.clone());
        let orders = self
            .scheduler
            .start_round(self.world.now, generation, tasks);
        self.check(orders, Expected::default());
        let started = self.world.now;
        let mut idle_ticks = 0;
        while !self.scheduler.round_done() && !self.gave_up {
            let next = self.world.next();
            match self.scheduler.next_wakeup() {
                Some(w) if next.is_none_or(|n| w < n) => {
                    if w <= self.world.now {
                        idle_ticks += 1;
                        if idle_ticks > 3 {
                            self.fail(format!("the scheduler keeps asking to be woken at {w:?}"));
                        }
                    }
                    self.world.now = self.world.now.max(w);
                    self.deliver(Event::Tick);
                }
                _ => match self.world.pop() {
                    Some(what) => {
                        idle_ticks = 0;
                        self.step(what);
                    }
                    None => self.fail(format!(
                        "generation {generation} stalled with nothing pending"
                    )),
                },
            }
            if self.world.now > started + ROUND_LIMIT {
                self.fail(format!(
                    "generation {generation} did not complete within {ROUND_LIMIT:?}"
                ));
            }
        }
        self.check_quarantined();
        if self.gave_up {
            return End::GaveUp;
        }
        if let Some(back) = self.rolled_back.take() {
            return End::RollBack(back);
        }
        if let Some(missing) = self.ledger.accepted.iter().position(Option::is_none) {
            self.fail(format!(
                "generation {generation} completed without task {missing}"
            ));
        }
        End::Complete
    }

    fn step(&mut self, what: Happening) {
        if let Happening::Kill(w) = &what {
            let worker = &self.world.workers[*w];
            if worker.alive && self.ledger.liars_read.contains(&worker.id) {
                self.ledger.seen.liar_died_after_lying += 1;
            }
        }
        if let Some(event) = self.world.step(what) {
            self.deliver(event);
        }
    }

    /// Delivers one event to the scheduler and checks what it answers.
    fn deliver(&mut self, event: Event) {
        if let Event::Reply { query, .. } | Event::Ended { query } = &event {
            // The bus loop stops reading a cancelled request.
            if self.cancelled.contains(query) {
                return;
            }
        }
        let orders = self.scheduler.handle(self.world.now, event.clone());
        if self.trace {
            println!(
                "{:?} {}\n  -> {}",
                self.world.now,
                brief(&event),
                briefs(&orders)
            );
        }
        let recorded: BTreeSet<usize> = orders
            .iter()
            .filter_map(|o| match o {
                Order::Record { index, .. } => Some(self.ledger.position(*index)),
                _ => None,
            })
            .collect();
        let expected = self.ledger.expect(self.world.now, &event, &recorded);
        self.check(orders, expected);
    }

    fn check(&mut self, orders: Vec<Order>, x: Expected) {
        self.check_quarantines(&x);
        let mut records = BTreeMap::new();
        let mut cancels = BTreeSet::new();
        let mut rollback = None;
        for o in orders {
            match o {
                Order::Record { index, score } => {
                    let pos = self.ledger.position(index);
                    if records.insert(pos, score).is_some() {
                        self.fail(format!("task {index} recorded twice in one answer"));
                    }
                    self.check_undisturbed(pos, &score);
                }
                Order::Cancel { query } => {
                    cancels.insert(query);
                    self.cancelled.insert(query);
                }
                Order::Send {
                    query,
                    worker,
                    request,
                    lease,
                } => {
                    let Some(&w) = self.ledger.joined.get(&worker) else {
                        self.fail(format!(
                            "request {query:?} sent to {worker}, which is not a joined worker"
                        ));
                    };
                    let may_hold = self.world.workers[w].profile.slots + 1;
                    let now = self.world.now;
                    if let Err(e) = self
                        .ledger
                        .sent(now, query, &worker, &request, lease, may_hold)
                    {
                        self.fail(e);
                    }
                    self.world.send(w, query, request);
                }
                Order::RollBack { generation } => rollback = Some(generation),
                Order::GiveUp(f) => {
                    if !x.give_ups.contains(&self.ledger.position(f.index)) {
                        self.fail(format!("the scheduler gave up too early: {f}"));
                    }
                    self.gave_up = true;
                    return;
                }
            }
        }
        if let Some(pos) = x.give_ups.first() {
            self.fail(format!(
                "{} failed {} times, or its readings disagree, and the scheduler did not give up",
                self.ledger.explain(*pos),
                self.ledger.errors(*pos)
            ));
        }
        self.check_records(&records, &x);
        if cancels != x.cancels {
            self.fail(format!("cancelled {cancels:?}, expected {:?}", x.cancels));
        }
        if rollback != x.rollback {
            self.fail(format!(
                "rolled back to {rollback:?}, the results taken on trust call for {:?}",
                x.rollback
            ));
        }
        self.rolled_back = self.rolled_back.or(rollback);
    }

    /// The records of one answer against the ledger's.
    fn check_records(&self, records: &BTreeMap<usize, Score>, x: &Expected) {
        for (&pos, score) in records {
            match x.records.get(&pos) {
                Some(s) if same(s, score) => {}
                Some(s) => self.fail(format!(
                    "{}: recorded as {}, its readings decide {}",
                    self.ledger.explain(pos),
                    score.fitness,
                    s.fitness
                )),
                None if self.ledger.accepted[pos].is_some() => {
                    self.fail(format!("{}: accepted twice", self.ledger.explain(pos)))
                }
                None => self.fail(format!(
                    "{}: recorded as {}, though its readings decide nothing yet",
                    self.ledger.explain(pos),
                    score.fitness
                )),
            }
        }
        if let Some((pos, s)) = x.records.iter().find(|(p, _)| !records.contains_key(p)) {
            self.fail(format!(
                "task {} of generation {} not recorded; its readings decided it as {}",
                pos, self.ledger.generation, s.fitness
            ));
        }
    }

    /// A recorded result is the undisturbed one, or a liar's lie.
    fn check_undisturbed(&self, pos: usize, score: &Score) {
        let want = truth(&self.ledger.item(pos));
        if !same(score, &want) && self.liar_of(score.fitness - want.fitness).is_none() {
            self.fail(format!(
                "{}: accepted as {score:?}, undisturbed {want:?}, and no liar's",
                self.ledger.explain(pos)
            ));
        }
    }

    /// The liar that lies by `offset`.
    fn liar_of(&self, offset: f64) -> Option<&WorkerId> {
        self.world
            .workers
            .iter()
            .find_map(|w| match w.profile.kind {
                Kind::Liar { offset: o, .. } if (o - offset).abs() < 1e-6 => Some(&w.id),
                _ => None,
            })
    }

    /// No worker quarantined that did not lie; every worker shown to lie quarantined.
    fn check_quarantines(&self, x: &Expected) {
        let counted = self.scheduler.counters().quarantined_workers;
        if counted != self.ledger.counters.quarantined_workers || !x.quarantined.is_empty() {
            self.check_quarantined();
        }
        for (worker, why) in &x.quarantined {
            if !self.scheduler.is_quarantined(worker) {
                self.fail(format!("{why}: it must be quarantined, and is not"));
            }
        }
    }

    /// The scheduler's quarantined workers are the ledger's.
    fn check_quarantined(&self) {
        for w in &self.world.workers {
            let theirs = self.scheduler.is_quarantined(&w.id);
            if theirs && !self.ledger.trust.quarantined.contains(&w.id) {
                let lied = match self.ledger.liars_read.contains(&w.id) {
                    true => "it lied, but no lie of it had been compared with an accepted result",
                    false => "it never lied",
                };
                self.fail(format!(
                    "{} ({:?}) was quarantined: {lied}",
                    w.id, w.profile.kind
                ));
            }
        }
    }

    /// The results the run ends with against the undisturbed run: a lie stands only where
    /// a verified liar's result was taken on trust and the liar was not caught while here.
    /// Returns how many stand, and how many of those stand because their liar left.
    pub fn check_end(&self, fraction: f64) -> (u64, u64) {
        for w in &self.world.workers {
            let caught = self.scheduler.is_quarantined(&w.id);
            if self.ledger.liars_compared.contains(&w.id) && !caught {
                self.fail(format!(
                    "a lie of {} was compared with the accepted result, and it is not quarantined",
                    w.id
                ));
            }
        }
        let (mut standing, mut after_leaving) = (0, 0);
        for (g, accepted) in self.history.iter().enumerate() {
            let tasks = tasks(&self.history[..g], g as u32, accepted.len());
            for (pos, (a, t)) in accepted.iter().zip(&tasks).enumerate() {
                let want = truth(&item(g as u32, t));
                if same(&a.score, &want) {
                    continue;
                }
                standing += 1;
                after_leaving += u64::from(self.ledger.trust.stood.contains(&(g as u32, pos)));
                self.check_standing_lie(g as u32, pos, a, fraction);
            }
        }
        (standing, after_leaving)
    }

    fn check_standing_lie(&self, g: u32, pos: usize, a: &Accepted, fraction: f64) {
        let at = format!("generation {g} task {pos}: {:?} stands", a.score);
        let How::OnTrust(w) = &a.how else {
            self.fail(format!("{at}, accepted as {:?}", a.how));
        };
        if fraction >= 1.0 {
            self.fail(format!("{at}, a lie of {w} taken on trust at --verify 1"));
        }
        if self.scheduler.is_quarantined(w) && !self.ledger.trust.stood.contains(&(g, pos)) {
            self.fail(format!(
                "{at}, a lie of {w}, quarantined while it was here, and not undone"
            ));
        }
    }
}

/// Generation `g`'s tasks after `history`: genomes from the sum of the fitness accepted for
/// the generation before.
fn tasks(history: &[Vec<Accepted>], g: u32, size: usize) -> Vec<Task> {
    let parent: f64 = history
        .last()
        .map_or(0.0, |s| s.iter().map(|a| a.score.fitness).sum());
    (0..size)
        .map(|index| Task {
            index,
            genome: (0..3)
                .map(|k| parent + f64::from(g) + index as f64 * 0.25 + f64::from(k))
                .collect(),
            seed: u64::from(g) * 1000 + index as u64,
            phase: g % 2,
        })
        .collect()
}

fn item(g: u32, t: &Task) -> EvalItem {
    EvalItem {
        eval_id: eval_id(g, t.index),
        genome: t.genome.clone(),
        seed: t.seed,
        phase: t.phase,
    }
}

/// An event in a line (a reply's frame decoded).
fn brief(event: &Event) -> String {
    match event {
        Event::Reply { query, reply } => {
            let what = match reply.as_ref().map(|f| protocol::Envelope::decode(f)) {
                Ok(Ok(protocol::Message::Reply(r))) => {
                    let ids: Vec<String> = r
                        .results
                        .iter()
                        .map(|e| match &e.outcome {
                            Ok(s) => format!("{}={:.3}", e.eval_id & 0xffff_ffff, s.fitness),
                            Err(_) => format!("{}=failed", e.eval_id & 0xffff_ffff),
                        })
                        .collect();
                    format!("reply of {} [{}]", r.worker_id, ids.join(" "))
                }
                Ok(Ok(m)) => protocol::message::kind(&m).to_string(),
                Ok(Err(e)) => format!("undecodable: {e}"),
                Err(e) => format!("error reply: {e}"),
            };
            format!("{query:?} {what}")
        }
        other => format!("{other:?}"),
    }
}

/// Orders in a line (a request by its evaluations).
fn briefs(orders: &[Order]) -> String {
    let one = |o: &Order| match o {
        Order::Send {
            query,
            worker,
            request,
            lease,
        } => {
            let ids: Vec<u64> = request
                .evals
                .iter()
                .map(|e| e.eval_id & 0xffff_ffff)
                .collect();
            format!("send {query:?} to {worker} {ids:?} lease {lease:?}")
        }
        Order::Record { index, score } => format!("record {index}={:.3}", score.fitness),
        other => format!("{other:?}"),
    };
    orders.iter().map(one).collect::<Vec<_>>().join("; ")
}
