//! Verification under thousands of seeded schedules of trusted, honest and lying workers, with no
//! processes and no network: the scheduler with a `Verifier` (fraction and probation drawn per
//! schedule), workers that answer their requests in a random order, and a driver that plays the
//! run: each generation's genomes depend on the results accepted for the one before, so a lie
//! taken on trust changes everything after it, and a roll-back restarts from the generation
//! named. Liars answer honestly for a while (some pass probation) and then lie, each with its own
//! value. Every schedule checks that every generation completes; that the results the run ends
//! with are the undisturbed ones except lies of liars that were never caught (never more than
//! the verified liars' results taken on trust, and none at `--verify 1`); that every quarantined
//! worker lied and every liar caught had its lies undone; and that no trusted or honest worker is
//! quarantined. `GGE_LIE_SCHEDULES=N` runs N schedules, `GGE_LIE_SEED=S` one.

use coordinator::scheduler::{
    eval_id, Event, Order as Command, QueryId, Scheduler, Task, WorkerId,
};
use coordinator::verify::{Verifier, VerifyConfig};
use protocol::message::{EvalItem, EvalReply, EvalRequest, EvalResult, Score, WorkerHello};
use protocol::{Envelope, Message};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeSet;
use std::time::Duration;

const CI_SCHEDULES: u64 = 20_000;
const SIM: &str = "sim-physics";
/// Deliveries after which a generation that has not completed has stalled.
const STEP_LIMIT: usize = 200_000;

/// The undisturbed score of an evaluation: a pure function of what it was asked.
fn truth(item: &EvalItem) -> Score {
    let mut h = item.seed ^ 0x5bd1_e995;
    for g in &item.genome {
        h = (h ^ g.to_bits())
            .wrapping_mul(0x9e37_79b9_7f4a_7c15)
            .rotate_left(29);
    }
    Score {
        fitness: (h >> 11) as f64 / (1u64 << 53) as f64,
        exploded: false,
        not_finite: false,
        steps: (h % 500) as u32,
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Trusted,
    Honest,
    /// Answers `after` evaluations honestly, then lies with fitness + `offset`.
    Liar {
        after: u32,
        offset: f64,
    },
}

struct Worker {
    id: String,
    kind: Kind,
    answered: u32,
}

impl Worker {
    fn score(&mut self, item: &EvalItem) -> Score {
        let mut s = truth(item);
        if let Kind::Liar { after, offset } = self.kind {
            if self.answered >= after {
                s.fitness += offset;
            }
        }
        self.answered += 1;
        s
    }
}

struct Run {
    seed: u64,
    rng: ChaCha8Rng,
    scheduler: Scheduler,
    workers: Vec<Worker>,
    pending: Vec<(QueryId, usize, EvalRequest)>,
    /// Accepted scores of each finished generation, in task order.
    history: Vec<Vec<Score>>,
    rollbacks: u32,
}

impl Run {
    fn fail(&self, what: String) -> ! {
        panic!("lying schedule {} failed: {what}\nreplay: GGE_LIE_SEED={} cargo test --release -p coordinator --test lying_schedules", self.seed, self.seed)
    }

    /// Generation `g`'s tasks: genomes from the scores accepted for generation g − 1.
    fn tasks(&self, g: u32, size: usize) -> Vec<Task> {
        let parent: f64 = self
            .history
            .last()
            .map_or(0.0, |s| s.iter().map(|s| s.fitness).sum());
        (0..size)
            .map(|index| Task {
                index,
                genome: vec![parent, index as f64, g as f64],
                seed: u64::from(g) * 1000 + index as u64,
                phase: 0,
            })
            .collect()
    }

    /// Runs generation `g` to its end; `Some(generation)` if it asked to roll back there.
    fn generation(&mut self, g: u32, size: usize) -> Option<u32> {
        let tasks = self.tasks(g, size);
        let mut accepted: Vec<Option<Score>> = vec![None; size];
        let mut commands = self.scheduler.start_round(Duration::ZERO, g, tasks);
        for _ in 0..STEP_LIMIT {
            for c in std::mem::take(&mut commands) {
                match c {
                    Command::Send {
                        query,
                        worker,
                        request,
                        ..
                    } => {
                        let w = self
                            .workers
                            .iter()
                            .position(|x| x.id == worker.as_str())
                            .unwrap();
                        self.pending.push((query, w, request));
                    }
                    Command::Record { index, score } => {
                        if accepted[index].replace(score).is_some() {
                            self.fail(format!("generation {g} task {index} recorded twice"));
                        }
                    }
                    // The bus stops reading a cancelled request (a quarantined worker's).
                    Command::Cancel { query } => self.pending.retain(|(q, _, _)| *q != query),
                    Command::RollBack { generation } if generation <= g => {
                        self.rollbacks += 1;
                        return Some(generation);
                    }
                    other => self.fail(format!("unexpected {other:?}")),
                }
            }
            if self.scheduler.round_done() {
                let scores: Vec<Score> = accepted
                    .iter()
                    .map(|s| {
                        s.unwrap_or_else(|| {
                            self.fail(format!("generation {g} done without all results"))
                        })
                    })
                    .collect();
                self.history.push(scores);
                return None;
            }
            if self.pending.is_empty() {
                self.fail(format!("generation {g} stalled: nothing in flight"));
            }
            let (query, w, request) = self
                .pending
                .swap_remove(self.rng.random_range(0..self.pending.len()));
            let worker = &mut self.workers[w];
            let results = request
                .evals
                .iter()
                .map(|item| EvalResult {
                    eval_id: item.eval_id,
                    micros: 100,
                    outcome: Ok(worker.score(item)),
                })
                .collect();
            let frame = Envelope::encode(&Message::Reply(EvalReply {
                worker_id: worker.id.clone(),
                results,
            }))
            .unwrap();
            commands = self.scheduler.handle(
                Duration::ZERO,
                Event::Reply {
                    query,
                    reply: Ok(frame),
                },
            );
            commands.extend(
                self.scheduler
                    .handle(Duration::ZERO, Event::Ended { query }),
            );
        }
        self.fail(format!(
            "generation {g} did not complete in {STEP_LIMIT} deliveries"
        ))
    }
}

/// What one schedule saw: roll-backs, quarantines, and lies that stood uncaught.
#[derive(Default)]
struct Seen {
    rollbacks: u64,
    quarantined: u64,
    uncaught: u64,
}

fn schedule(seed: u64) -> Seen {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let trusted = rng.random_range(0..=2);
    // Without a trusted worker, honest ones must be able to outvote the liars.
    let honest = if trusted == 0 {
        rng.random_range(2..=4)
    } else {
        rng.random_range(0..=3)
    };
    let liars = if trusted == 0 {
        rng.random_range(0..=2)
    } else {
        rng.random_range(0..=3)
    };
    let fraction = [0.05, 0.3, 1.0][rng.random_range(0..3)];
    let config = VerifyConfig {
        fraction,
        probation: rng.random_range(1..=5),
    };
    let workers = workers(&mut rng, trusted, honest, liars);
    let ids: Vec<WorkerId> = workers
        .iter()
        .filter(|w| w.kind == Kind::Trusted)
        .map(|w| WorkerId::from(w.id.clone()))
        .collect();
    let scheduler = Scheduler::new(
        "lies".into(),
        "digest".into(),
        SIM.into(),
        Duration::from_secs(3600),
    )
    .with_verifier(Verifier::new(config.clone(), ids));
    let mut run = Run {
        seed,
        rng,
        scheduler,
        workers,
        pending: Vec::new(),
        history: Vec::new(),
        rollbacks: 0,
    };
    for w in &run.workers {
        let hello = Ok(WorkerHello {
            worker_id: w.id.clone(),
            slots: 1,
            simulator: SIM.into(),
        });
        run.scheduler.handle(
            Duration::ZERO,
            Event::Hello {
                worker: w.id.clone().into(),
                hello,
            },
        );
    }
    let generations = run.rng.random_range(1..=6);
    let size = run.rng.random_range(1..=25);
    let mut g = 0;
    while g < generations {
        match run.generation(g, size) {
            Some(back) => {
                run.history.truncate(back as usize);
                g = back;
            }
            None => g += 1,
        }
        if run.rollbacks > liars as u32 {
            run.fail(format!("{} roll-backs with {liars} liars", run.rollbacks));
        }
    }
    let uncaught = check(&run, &config, size);
    Seen {
        rollbacks: u64::from(run.rollbacks),
        quarantined: run.scheduler.counters().quarantined_workers,
        uncaught,
    }
}

/// `trusted` local workers, `honest` other ones and `liars`, each liar with its own lie.
fn workers(rng: &mut ChaCha8Rng, trusted: usize, honest: usize, liars: usize) -> Vec<Worker> {
    let worker = |id: String, kind| Worker {
        id,
        kind,
        answered: 0,
    };
    let mut all: Vec<Worker> = (0..trusted)
        .map(|i| worker(format!("local-{i}"), Kind::Trusted))
        .chain((0..honest).map(|i| worker(format!("honest-{i}"), Kind::Honest)))
        .collect();
    for i in 0..liars {
        let kind = Kind::Liar {
            after: rng.random_range(0..20),
            offset: 1000.0 * (i + 1) as f64,
        };
        all.push(worker(format!("liar-{i}"), kind));
    }
    all
}

/// The end state against the undisturbed run and the workers' kinds; the lies that stand.
fn check(run: &Run, config: &VerifyConfig, size: usize) -> u64 {
    let mut uncaught = 0;
    let caught: BTreeSet<&str> = run
        .workers
        .iter()
        .map(|w| w.id.as_str())
        .filter(|w| run.scheduler.is_quarantined(&WorkerId::from(*w)))
        .collect();
    for w in &run.workers {
        if caught.contains(w.id.as_str()) && !matches!(w.kind, Kind::Liar { .. }) {
            run.fail(format!("{} ({:?}) quarantined", w.id, w.kind));
        }
    }
    // Replay the undisturbed chain and compare, generation by generation.
    let mut honest = Run {
        history: Vec::new(),
        ..shell(run)
    };
    for (g, scores) in run.history.iter().enumerate() {
        let tasks = honest.tasks(g as u32, size);
        let want: Vec<Score> = tasks
            .iter()
            .map(|t| {
                truth(&EvalItem {
                    eval_id: eval_id(g as u32, t.index),
                    genome: t.genome.clone(),
                    seed: t.seed,
                    phase: t.phase,
                })
            })
            .collect();
        for (i, (got, want)) in scores.iter().zip(&want).enumerate() {
            if got == want {
                continue;
            }
            let offset = got.fitness - want.fitness;
            let liar = run.workers.iter().find(
                |w| matches!(w.kind, Kind::Liar { offset: o, .. } if (o - offset).abs() < 1e-6),
            );
            match liar {
                None => run.fail(format!(
                    "generation {g} task {i}: {got:?}, undisturbed {want:?}, no liar's"
                )),
                Some(l) if caught.contains(l.id.as_str()) => run.fail(format!(
                    "generation {g} task {i}: a lie of {} (quarantined) was not undone",
                    l.id
                )),
                Some(l) if config.fraction >= 1.0 => run.fail(format!(
                    "generation {g} task {i}: a lie of {} stands at --verify 1",
                    l.id
                )),
                // A verified liar's lie taken on trust and never sampled: the documented limit.
                Some(_) => uncaught += 1,
            }
        }
        // Later generations follow the run's own history, lies included.
        honest.history.push(scores.clone());
    }
    uncaught
}

/// A driver with no scheduler state of interest, to rebuild tasks from a history.
fn shell(run: &Run) -> Run {
    Run {
        seed: run.seed,
        rng: ChaCha8Rng::seed_from_u64(0),
        scheduler: Scheduler::new("x".into(), "x".into(), SIM.into(), Duration::from_secs(1)),
        workers: Vec::new(),
        pending: Vec::new(),
        history: Vec::new(),
        rollbacks: 0,
    }
}

#[test]
fn lies_are_caught_and_undone_and_honest_workers_never_blamed() {
    let range = match std::env::var("GGE_LIE_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
    {
        Some(seed) => seed..seed + 1,
        None => {
            0..std::env::var("GGE_LIE_SCHEDULES")
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(CI_SCHEDULES)
        }
    };
    let started = std::time::Instant::now();
    let count = range.end - range.start;
    let (mut rolled, mut quarantined, mut uncaught) = (0, 0, 0);
    for seed in range {
        let seen = schedule(seed);
        rolled += u64::from(seen.rollbacks > 0);
        quarantined += u64::from(seen.quarantined > 0);
        uncaught += u64::from(seen.uncaught > 0);
    }
    println!(
        "{count} lying schedules in {:.1} s: {quarantined} quarantined a liar, {rolled} rolled back, {uncaught} ended with a lie never sampled",
        started.elapsed().as_secs_f64()
    );
}
