//! The scheduler and its verification under thousands of seeded fault schedules, in the manner
//! of FoundationDB's simulator: simulated workers (joins, leaves, kills, hangs that recover,
//! slow and fast ones, foreign builds; trusted, honest and lying ones) answer on a simulated bus
//! that duplicates, delays, reorders and corrupts replies, in virtual time. Half the schedules
//! verify results (fraction and probation drawn per schedule) with liars among the workers, so
//! lies meet time-outs, deaths, leaving workers and straggler copies in one schedule.
//!
//! Every schedule checks each answer of the scheduler against a ledger kept from what the
//! schedule did (`ledger.rs`, with its own account of the verification rules in `trust.rs`):
//! what it records and with which result, what it cancels and sends (no worker sent more than
//! it may hold, no repeat to the worker it checks, none to an untrusted one while a trusted one
//! is here), whom it quarantines (each worker shown lying, at once; no other), when it rolls back
//! and to where, and every counter. Each generation completes (or the run rightly gives up);
//! at the end every lie that stands is a verified liar's result taken on trust, never at
//! `--verify 1`, and no liar caught while it was here left a lie behind. Over all schedules the
//! faults met are asserted, not only counted ([`assert_coverage`]).
//!
//! `GGE_SIM_SCHEDULES=N` runs N schedules (default [`CI_SCHEDULES`]); `GGE_SIM_SEED=S` replays
//! one. The soak: `GGE_SIM_SCHEDULES=300000 cargo test --release -p coordinator --test
//! simulation -- --nocapture`.

mod ledger;
mod sim;
mod trust;
mod world;

use coordinator::scheduler::{eval_id, Counters, Scheduler, WorkerId};
use coordinator::verify::{Verifier, VerifyConfig};
use ledger::{Ledger, Seen};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use sim::Sim;
use std::collections::{BTreeMap, BTreeSet};
use std::time::Duration;
use trust::TrustBook;
use world::{Happening, Kind, Profile, SimWorker, World, SIMULATOR};

/// Schedules a CI run simulates.
const CI_SCHEDULES: u64 = 10_000;
/// Below this many schedules (a replay, a quick look) the coverage is printed, not asserted.
const COVERAGE_FROM: u64 = 1000;

/// A random profile: mostly well-behaved, some slow or fast, some faulty.
fn profile(rng: &mut ChaCha8Rng, kind: Kind, faulty: f64) -> Profile {
    let p = |rng: &mut ChaCha8Rng, max: f64| {
        if rng.random_bool(faulty) {
            rng.random_range(0.0..max)
        } else {
            0.0
        }
    };
    Profile {
        kind,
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

/// The workers' kinds: many honest ones without verification; with it a few trusted, honest
/// and lying ones, enough honest ones to outvote the liars where none is trusted.
fn kinds(rng: &mut ChaCha8Rng, verifying: bool) -> Vec<Kind> {
    if !verifying {
        let n = match rng.random_bool(0.3) {
            true => rng.random_range(1..=4),
            false => rng.random_range(1..=64),
        };
        return vec![Kind::Honest; n];
    }
    let trusted = rng.random_range(0..=2);
    let (honest, liars) = match trusted {
        0 => (rng.random_range(2..=4), rng.random_range(0..=2)),
        _ => (rng.random_range(0..=3), rng.random_range(0..=3)),
    };
    let mut kinds = vec![Kind::Trusted; trusted];
    kinds.extend(vec![Kind::Honest; honest]);
    for i in 0..liars {
        kinds.push(Kind::Liar {
            after: rng.random_range(0..20),
            offset: 1000.0 * (i + 1) as f64,
        });
    }
    kinds
}

fn name(kind: Kind, i: usize) -> WorkerId {
    let kind = match kind {
        Kind::Trusted => "trusted",
        Kind::Honest => "honest",
        Kind::Liar { .. } => "liar",
    };
    format!("{kind}-{i}").into()
}

/// What one schedule met, for the coverage.
struct Outcome {
    verifying: bool,
    counters: Counters,
    gave_up: bool,
    seen: Seen,
    /// Lies standing at the end (verified liars' results taken on trust, never caught).
    standing: u64,
    /// Of those, lies whose liar left before it was caught.
    stood_after_leaving: u64,
}

/// Workers of `kinds` with random profiles, and how many of them (the first) are pillars:
/// never killed, never foreign, never refusing or failing, so that a generation always has a
/// worker to finish it: the first trusted one, else the first two honest ones (two liars and
/// one honest worker disagree; a second honest one settles it).
fn workers(
    rng: &mut ChaCha8Rng,
    kinds: &[Kind],
    faulty: f64,
    verifying: bool,
) -> (Vec<SimWorker>, usize) {
    let pillars = match kinds.first() {
        Some(Kind::Trusted) | None => 1,
        _ if verifying => 2,
        _ => 1,
    };
    let mut workers: Vec<SimWorker> = kinds
        .iter()
        .enumerate()
        .map(|(i, &kind)| SimWorker::new(name(kind, i), profile(rng, kind, faulty)))
        .collect();
    for w in &mut workers[..pillars] {
        w.profile = Profile {
            foreign: false,
            garbage_hello: false,
            refuse: 0.0,
            fail: 0.0,
            ..w.profile.clone()
        };
    }
    (workers, pillars)
}

/// One seeded schedule, run and checked.
fn simulate(seed: u64) -> Outcome {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let verifying = rng.random_bool(0.5);
    let kinds = kinds(&mut rng, verifying);
    let faulty = [0.0, 0.2, 0.6][rng.random_range(0..3)];
    let base_cost = 10f64.powf(rng.random_range(-5.0..-1.5));
    let generations = match verifying {
        true => rng.random_range(1..=6),
        false => rng.random_range(1..=4),
    };
    let size = match verifying {
        true => rng.random_range(1..=40),
        false => rng.random_range(1..=120),
    };
    let initial = Duration::from_secs(rng.random_range(1..=30));
    let config = match verifying {
        true => VerifyConfig {
            fraction: [0.05, 0.3, 1.0][rng.random_range(0..3)],
            probation: rng.random_range(1..=5),
        },
        false => VerifyConfig::off(),
    };
    let (workers, pillars) = workers(&mut rng, &kinds, faulty, verifying);
    let trusted: BTreeSet<WorkerId> = workers
        .iter()
        .filter(|w| w.profile.kind == Kind::Trusted)
        .map(|w| w.id.clone())
        .collect();
    // Faults fall while the run is on: about its length if every worker were well.
    let slots: usize = workers.iter().map(|w| w.profile.slots).sum();
    let work = base_cost * 1.5 * size as f64 * f64::from(generations);
    let horizon = Duration::from_secs_f64((2.0 * work / slots as f64).max(0.005));
    let scheduler = Scheduler::new("sim".into(), "digest".into(), SIMULATOR.into(), initial)
        .with_verifier(Verifier::new(config.clone(), trusted.iter().cloned()));
    let ledger = Ledger::new(TrustBook::new(config.clone(), trusted));
    let mut world = World::new(rng, workers, base_cost);
    if world.rng.random_bool(0.03) {
        let g = world.rng.random_range(0..generations);
        world.poisoned = Some(eval_id(g, world.rng.random_range(0..size)));
    }
    plan_faults(&mut world, pillars, faulty, horizon);
    let mut sim = Sim::new(seed, world, scheduler, ledger);
    let liars = kinds
        .iter()
        .filter(|k| matches!(k, Kind::Liar { .. }))
        .count();
    sim.run(generations, size, liars);
    finish(&sim, verifying, config.fraction)
}

/// The end of a schedule run at `fraction`: its end state and counters checked; what it met.
fn finish(sim: &Sim, verifying: bool, fraction: f64) -> Outcome {
    let (standing, stood_after_leaving) = match sim.gave_up {
        true => (0, 0),
        false => sim.check_end(fraction),
    };
    if sim.scheduler.counters() != &sim.ledger.counters {
        sim.fail(format!(
            "the counters say\n{:#?}\nthe schedule did\n{:#?}",
            sim.scheduler.counters(),
            sim.ledger.counters
        ));
    }
    Outcome {
        verifying,
        counters: sim.ledger.counters.clone(),
        gave_up: sim.gave_up,
        seen: sim.ledger.seen.clone(),
        standing,
        stood_after_leaving,
    }
}

/// Joins, kills and hangs over the first `horizon` of the run; pillars are never killed.
fn plan_faults(world: &mut World, pillars: usize, faulty: f64, horizon: Duration) {
    for w in 0..world.workers.len() {
        let join = if w < pillars || world.rng.random_bool(0.7) {
            Duration::ZERO
        } else {
            world.rng.random_range(Duration::ZERO..horizon)
        };
        world.at(join, Happening::Join(w));
        if w >= pillars && world.rng.random_bool(faulty * 0.5) {
            let when = world.rng.random_range(join..join + horizon);
            world.at(when, Happening::Kill(w));
        }
        if world.rng.random_bool(faulty * 0.5) {
            let when = world.rng.random_range(join..join + horizon);
            let length = Duration::from_millis(world.rng.random_range(1..20_000));
            world.at(when, Happening::Hang(w, length));
        }
    }
}

/// Schedules that met each fault, with verification off and on.
#[derive(Default, Debug)]
struct Coverage {
    schedules: u64,
    plain: BTreeMap<&'static str, u64>,
    verifying: BTreeMap<&'static str, u64>,
}

impl Coverage {
    fn add(&mut self, o: &Outcome) {
        self.schedules += 1;
        let c = &o.counters;
        let s = &o.seen;
        let lied = s.lies_read > 0;
        let faults = [
            ("timeouts", c.timeouts > 0),
            ("lost replies", c.lost_replies > 0),
            ("duplicate replies", c.duplicate_replies > 0),
            ("stale replies", c.stale_replies > 0),
            ("malformed replies", c.malformed_replies > 0),
            ("refusals", c.refused_by_worker > 0),
            ("failed evaluations", c.failed_evaluations > 0),
            ("refused workers", c.refused_workers > 0),
            ("straggler copies", c.straggler_duplicates > 0),
            ("re-dispatches", c.redispatched > 0),
            ("give-ups", o.gave_up),
        ];
        let lies = [
            ("repeats", c.repeated > 0),
            ("a lie and a time-out", lied && c.timeouts > 0),
            ("a lie and a lost reply", lied && c.lost_replies > 0),
            ("a liar died after lying", s.liar_died_after_lying > 0),
            ("a liar left after lying", s.liar_left_after_lying > 0),
            ("a liar caught on probation", s.caught_on_probation > 0),
            ("a liar caught by a sample", s.caught_by_sample > 0),
            ("a straggler copy confirming", s.confirmed_by_copy > 0),
            ("a lie taken on trust", s.lies_on_trust > 0),
            ("a roll-back", c.rollbacks > 0),
            (
                "a roll-back and a time-out",
                c.rollbacks > 0 && c.timeouts > 0,
            ),
            ("a lie standing at the end", o.standing > 0),
            ("a lie standing, its liar left", o.stood_after_leaving > 0),
        ];
        let (table, extra): (_, &[_]) = match o.verifying {
            false => (&mut self.plain, &[]),
            true => (&mut self.verifying, &lies),
        };
        for (name, met) in faults.iter().chain(extra) {
            *table.entry(name).or_default() += u64::from(*met);
        }
    }
}

/// Per 10,000 schedules, at least this many must have met each fault, without verification
/// and with it: about a third of what the CI run meets, so that a change to the simulator or
/// the scheduler that stops a fault from happening fails here.
const PLAIN_PER_10K: &[(&str, u64)] = &[
    ("timeouts", 220),
    ("lost replies", 640),
    ("duplicate replies", 260),
    ("stale replies", 870),
    ("malformed replies", 870),
    ("refusals", 540),
    ("failed evaluations", 330),
    ("refused workers", 910),
    ("straggler copies", 790),
    ("re-dispatches", 890),
    ("give-ups", 50),
];
const VERIFYING_PER_10K: &[(&str, u64)] = &[
    ("timeouts", 185),
    ("lost replies", 460),
    ("duplicate replies", 80),
    ("stale replies", 800),
    ("malformed replies", 770),
    ("refusals", 250),
    ("failed evaluations", 180),
    ("refused workers", 260),
    ("straggler copies", 540),
    ("re-dispatches", 860),
    ("give-ups", 45),
    ("repeats", 1530),
    ("a lie and a time-out", 90),
    ("a lie and a lost reply", 225),
    ("a liar died after lying", 49),
    ("a liar left after lying", 14),
    ("a liar caught on probation", 310),
    ("a liar caught by a sample", 260),
    ("a straggler copy confirming", 330),
    ("a lie taken on trust", 270),
    ("a roll-back", 228),
    ("a roll-back and a time-out", 30),
    ("a lie standing at the end", 76),
    ("a lie standing, its liar left", 2),
];

fn assert_coverage(c: &Coverage) {
    let mut short = Vec::new();
    for (table, want) in [(&c.plain, PLAIN_PER_10K), (&c.verifying, VERIFYING_PER_10K)] {
        for &(name, per_10k) in want {
            let need = per_10k * c.schedules / 10_000;
            let met = table.get(name).copied().unwrap_or(0);
            if met < need {
                short.push(format!("{name}: {met} schedules, at least {need} expected"));
            }
        }
    }
    assert!(
        short.is_empty(),
        "the schedules did not meet the faults they are for:\n{}\ncoverage {c:#?}",
        short.join("\n")
    );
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
fn the_scheduler_survives_thousands_of_fault_schedules_and_liars_are_caught() {
    let started = std::time::Instant::now();
    let range = schedules();
    let count = range.end - range.start;
    let mut coverage = Coverage::default();
    for seed in range {
        coverage.add(&simulate(seed));
    }
    println!(
        "{count} simulated schedules in {:.1} s; schedules with {coverage:#?}",
        started.elapsed().as_secs_f64()
    );
    if count >= COVERAGE_FROM {
        assert_coverage(&coverage);
    }
}
