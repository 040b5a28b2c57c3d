//! Second opinions and quarantine: a worker's score for a task judged against the others'
//! (recorded, held for another worker, or disputed), liars quarantined, and the roll-back their
//! results taken on trust call for.

use super::round::Round;
use super::{Counters, Failing, Order, Scheduler, WorkerId};
use crate::verify::{Verdict, Verifier};
use protocol::message::Score;
use std::collections::BTreeSet;
use tracing::warn;

/// One worker's valid score for a task of the current round, and what it changes.
pub(super) struct Opinion<'a> {
    pub(super) round: &'a mut Round,
    pub(super) verifier: &'a mut Verifier,
    pub(super) counters: &'a mut Counters,
    pub(super) out: &'a mut Vec<Order>,
}

impl Opinion<'_> {
    /// Task `i`'s score from `worker`: recorded, held for a second opinion (the task goes back
    /// to the queue when its request is settled), or deciding the opinions before it. Returns
    /// the workers shown to have lied.
    pub(super) fn take(&mut self, i: usize, worker: &WorkerId, score: Score) -> Vec<WorkerId> {
        let round = &mut *self.round;
        if round.tasks[i].result.is_some() || round.has_opinion(i, worker) {
            self.counters.duplicate_replies += 1;
            return Vec::new();
        }
        round.tasks[i].opinions.push((worker.clone(), score));
        let opinions = &round.tasks[i].opinions;
        match self.verifier.verdict(opinions, round.generation) {
            Verdict::Repeat => Vec::new(),
            Verdict::Disputed => {
                round.given_up = true;
                self.out.push(Order::GiveUp(Failing {
                    generation: round.generation,
                    index: round.tasks[i].task.index,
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
                let index = round.tasks[i].task.index;
                for (w, theirs) in opinions.iter().filter(|(w, _)| liars.contains(w)) {
                    warn!(worker = %w, generation = round.generation, index, theirs = theirs.fitness, accepted = score.fitness, "a result differs from the accepted one");
                }
                round.accept(i, score, self.out);
                liars
            }
        }
    }
}

impl Scheduler {
    /// Quarantines `liars`; if results of theirs were taken on trust, drops the round and
    /// orders a roll-back to the oldest generation they shaped.
    pub(super) fn quarantine_liars(&mut self, liars: &BTreeSet<WorkerId>, out: &mut Vec<Order>) {
        let back = liars.iter().filter_map(|l| self.quarantine(l, out)).min();
        if let Some(generation) = back {
            self.counters.rollbacks += 1;
            self.verifier.roll_back(generation);
            warn!(generation, "results taken on trust from a quarantined worker shaped generation {generation} on: rolling back to it");
            self.round = None;
            out.push(Order::RollBack { generation });
        }
    }

    /// Quarantines `worker` for a result that differed: drops it and its requests, throws
    /// away its results waiting for a second opinion; the oldest generation holding one of its
    /// results taken on trust (the run must roll back to it), if any.
    pub(super) fn quarantine(&mut self, worker: &WorkerId, out: &mut Vec<Order>) -> Option<u32> {
        if self.verifier.is_quarantined(worker) {
            return None;
        }
        let (oldest, taken) = self.verifier.quarantine(worker);
        self.counters.quarantined_workers += 1;
        self.counters.discarded_results += u64::from(taken);
        warn!(worker = worker.as_str(), taken_on_trust = taken, "worker quarantined: its requests are cancelled, its later replies not read, its hello refused");
        self.on_left(worker, out);
        if let Some(round) = self.round.as_mut() {
            for t in &mut round.tasks {
                let before = t.opinions.len();
                t.opinions.retain(|(w, _)| w != worker);
                self.counters.discarded_results += (before - t.opinions.len()) as u64;
            }
        }
        oldest
    }
}
