//! The simulation's own account of verification, from the rules docs/verification.md states:
//! each worker's trust standing, what the opinions on a task decide, the results taken on
//! trust, and what a quarantine must undo. The ledger asks it what the scheduler must do.

use coordinator::scheduler::WorkerId;
use coordinator::verify::{Trust, VerifyConfig, MAX_OPINIONS};
use protocol::message::Score;
use std::collections::{BTreeMap, BTreeSet};

/// One worker's valid result for a task, waiting for a second opinion.
#[derive(Debug, Clone)]
pub struct Reading {
    pub worker: WorkerId,
    pub score: Score,
    /// It came on a copy of a request still running elsewhere (a straggler's).
    pub copy: bool,
}

/// What the readings of a task decide.
#[derive(Debug, PartialEq)]
pub enum Decision {
    /// Record `score`: `liars` gave another.
    Record { score: Score, liars: Vec<WorkerId> },
    /// A verified worker's lone result: taken on trust or sampled (the scheduler's draw).
    Sample,
    /// Another worker must repeat it.
    Repeat,
    /// [`MAX_OPINIONS`] readings and no two agree.
    Disputed,
}

/// Bit-for-bit equality, as the verifier compares.
pub fn same(a: &Score, b: &Score) -> bool {
    a.fitness.to_bits() == b.fitness.to_bits()
        && a.exploded == b.exploded
        && a.not_finite == b.not_finite
        && a.steps == b.steps
}

pub struct TrustBook {
    config: VerifyConfig,
    trusted: BTreeSet<WorkerId>,
    /// Untrusted workers' results that matched another worker's.
    matched: BTreeMap<WorkerId, u32>,
    /// Per worker: the (generation, task position) of its results taken on trust since it
    /// last left, not rolled back.
    taken: BTreeMap<WorkerId, Vec<(u32, usize)>>,
    pub quarantined: BTreeSet<WorkerId>,
    /// Results taken on trust whose worker left before it was caught: they stand.
    pub stood: BTreeSet<(u32, usize)>,
}

impl TrustBook {
    pub fn new(config: VerifyConfig, trusted: BTreeSet<WorkerId>) -> Self {
        Self {
            config,
            trusted,
            matched: BTreeMap::new(),
            taken: BTreeMap::new(),
            quarantined: BTreeSet::new(),
            stood: BTreeSet::new(),
        }
    }

    pub fn trust(&self, worker: &WorkerId) -> Trust {
        if !self.config.on() || self.trusted.contains(worker) {
            return Trust::Trusted;
        }
        match self.matched.get(worker).copied().unwrap_or(0) {
            m if m >= self.config.probation => Trust::Verified,
            matched => Trust::Probation { matched },
        }
    }

    pub fn is_trusted(&self, worker: &WorkerId) -> bool {
        self.trust(worker) == Trust::Trusted
    }

    /// What `readings` (distinct workers, the newest last) decide; matched results count
    /// towards their workers' probation.
    pub fn decide(&mut self, readings: &[Reading]) -> Decision {
        let newest = readings.last().expect("a reading");
        if readings.len() == 1 {
            return match self.trust(&newest.worker) {
                Trust::Trusted => Decision::Record {
                    score: newest.score,
                    liars: Vec::new(),
                },
                Trust::Verified => Decision::Sample,
                Trust::Probation { .. } => Decision::Repeat,
            };
        }
        let truth = readings
            .iter()
            .find(|r| self.is_trusted(&r.worker))
            .or_else(|| {
                readings.iter().find(|r| {
                    readings
                        .iter()
                        .any(|o| o.worker != r.worker && same(&o.score, &r.score))
                })
            })
            .map(|r| r.score);
        let Some(truth) = truth else {
            return match readings.len() >= MAX_OPINIONS {
                true => Decision::Disputed,
                false => Decision::Repeat,
            };
        };
        let mut liars = Vec::new();
        for r in readings {
            if !same(&r.score, &truth) {
                liars.push(r.worker.clone());
            } else if !self.is_trusted(&r.worker) {
                *self.matched.entry(r.worker.clone()).or_default() += 1;
            }
        }
        Decision::Record {
            score: truth,
            liars,
        }
    }

    /// `worker`'s lone result for task `pos` of `generation` was recorded without a second
    /// opinion.
    pub fn taken_on_trust(&mut self, worker: &WorkerId, generation: u32, pos: usize) {
        self.taken
            .entry(worker.clone())
            .or_default()
            .push((generation, pos));
    }

    /// Quarantines `worker`: the oldest generation of its results taken on trust (to roll
    /// back to), and how many there were.
    pub fn quarantine(&mut self, worker: &WorkerId) -> (Option<u32>, usize) {
        self.quarantined.insert(worker.clone());
        let taken = self.taken.remove(worker).unwrap_or_default();
        (taken.iter().map(|(g, _)| *g).min(), taken.len())
    }

    /// `worker` left: its results taken on trust stand.
    pub fn forget(&mut self, worker: &WorkerId) {
        self.stood
            .extend(self.taken.remove(worker).unwrap_or_default());
    }

    /// The run went back to the start of `generation`.
    pub fn roll_back(&mut self, generation: u32) {
        for taken in self.taken.values_mut() {
            taken.retain(|(g, _)| *g < generation);
        }
        self.stood.retain(|(g, _)| *g < generation);
    }
}
