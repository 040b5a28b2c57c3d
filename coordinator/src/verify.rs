//! Verified results by replication, as volunteer computing does it (BOINC's adaptive
//! replication): which workers are trusted, which are on probation, which results need a second
//! opinion, and who lied.
//!
//! An evaluation is a pure function of job, genome, seed and phase, so two honest workers give
//! bit-identical scores. The coordinator's own local workers are trusted. Any other worker is on
//! probation until [`VerifyConfig::probation`] of its results have matched another worker's
//! (every one of them is repeated elsewhere); then a [`VerifyConfig::fraction`] sample of its
//! results is. A result that differs from a trusted one, or from two workers that agree, marks
//! its worker a liar: the scheduler quarantines it.

use crate::scheduler::WorkerId;
use protocol::message::Score;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::{BTreeMap, BTreeSet};
use tracing::info;

/// Disagreeing opinions on one evaluation after which the run gives up on it.
pub const MAX_OPINIONS: usize = 4;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum VerifyError {
    #[error("--verify must be a fraction in [0, 1], found {0}")]
    Fraction(f64),
    #[error("--probation must be at least 1 matched result while --verify is on, found 0")]
    Probation,
}

/// How much of the untrusted workers' work is repeated.
#[derive(Debug, Clone, PartialEq)]
pub struct VerifyConfig {
    /// The share of a verified worker's results repeated elsewhere; 0 turns verification off
    /// (every worker is trusted, nothing is repeated).
    pub fraction: f64,
    /// Results of a new worker that must match another worker's before it is sampled only.
    pub probation: u32,
}

impl VerifyConfig {
    pub const DEFAULT_FRACTION: f64 = 0.05;
    pub const DEFAULT_PROBATION: u32 = 10;

    /// Every worker trusted, nothing repeated.
    pub fn off() -> Self {
        Self {
            fraction: 0.0,
            probation: 0,
        }
    }

    pub fn on(&self) -> bool {
        self.fraction > 0.0
    }

    pub fn validate(&self) -> Result<(), VerifyError> {
        if !(0.0..=1.0).contains(&self.fraction) {
            return Err(VerifyError::Fraction(self.fraction));
        }
        if self.on() && self.probation == 0 {
            return Err(VerifyError::Probation);
        }
        Ok(())
    }
}

impl Default for VerifyConfig {
    fn default() -> Self {
        Self {
            fraction: Self::DEFAULT_FRACTION,
            probation: Self::DEFAULT_PROBATION,
        }
    }
}

/// How far a worker's results are believed: its trust standing.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trust {
    /// One of the coordinator's own processes (or verification is off).
    Trusted,
    /// Every result is repeated; `matched` of them have agreed so far.
    Probation { matched: u32 },
    /// A sample of its results is repeated.
    Verified,
}

/// What the opinions on one evaluation decide.
#[derive(Debug, Clone, PartialEq)]
pub enum Verdict {
    /// Take `score`. `unconfirmed` names the worker whose result is taken on trust of a
    /// verified worker, without a second opinion; `liars` differ from it.
    Accept {
        score: Score,
        unconfirmed: Option<WorkerId>,
        liars: Vec<WorkerId>,
    },
    /// Another worker must repeat the evaluation.
    Repeat,
    /// [`MAX_OPINIONS`] opinions and no two agree.
    Disputed,
}

/// The trust standing of every worker seen, and the results taken on trust.
#[derive(Debug)]
pub struct Verifier {
    config: VerifyConfig,
    trusted: BTreeSet<WorkerId>,
    trust: BTreeMap<WorkerId, Trust>,
    quarantined: BTreeSet<WorkerId>,
    /// Per worker, per generation: its results accepted without a second opinion.
    unconfirmed: BTreeMap<WorkerId, BTreeMap<u32, u32>>,
    rng: ChaCha8Rng,
}

impl Verifier {
    /// `trusted`: the ids of the coordinator's own worker processes.
    pub fn new(config: VerifyConfig, trusted: impl IntoIterator<Item = WorkerId>) -> Self {
        Self {
            config,
            trusted: trusted.into_iter().collect(),
            trust: BTreeMap::new(),
            quarantined: BTreeSet::new(),
            unconfirmed: BTreeMap::new(),
            rng: ChaCha8Rng::seed_from_u64(0x6765_6576),
        }
    }

    pub fn on(&self) -> bool {
        self.config.on()
    }

    /// A worker's trust standing (a worker not seen before starts on probation).
    pub fn trust(&mut self, worker: &WorkerId) -> Trust {
        if !self.on() || self.trusted.contains(worker) {
            return Trust::Trusted;
        }
        *self
            .trust
            .entry(worker.clone())
            .or_insert(Trust::Probation { matched: 0 })
    }

    /// Whether `worker`'s results are taken without a second opinion.
    pub fn is_trusted(&self, worker: &WorkerId) -> bool {
        !self.on() || self.trusted.contains(worker)
    }

    pub fn is_quarantined(&self, worker: &WorkerId) -> bool {
        self.quarantined.contains(worker)
    }

    /// The opinions so far on one evaluation of `generation` (distinct workers, the newest
    /// last) decide it, or ask for another.
    pub fn verdict(&mut self, opinions: &[(WorkerId, Score)], generation: u32) -> Verdict {
        let Some((newest, score)) = opinions.last() else {
            return Verdict::Repeat;
        };
        if opinions.len() == 1 {
            return match self.trust(newest) {
                Trust::Trusted => accept(*score, None, Vec::new()),
                Trust::Verified if self.rng.random::<f64>() >= self.config.fraction => {
                    *self
                        .unconfirmed
                        .entry(newest.clone())
                        .or_default()
                        .entry(generation)
                        .or_default() += 1;
                    accept(*score, Some(newest.clone()), Vec::new())
                }
                _ => Verdict::Repeat,
            };
        }
        let truth = opinions
            .iter()
            .find(|(w, _)| self.trust(w) == Trust::Trusted)
            .or_else(|| {
                opinions.iter().find(|(w, s)| {
                    opinions
                        .iter()
                        .any(|(other, t)| other != w && same_score(s, t))
                })
            })
            .map(|(_, s)| *s);
        let Some(truth) = truth else {
            return match opinions.len() >= MAX_OPINIONS {
                true => Verdict::Disputed,
                false => Verdict::Repeat,
            };
        };
        let mut liars = Vec::new();
        for (w, s) in opinions {
            if !same_score(s, &truth) {
                liars.push(w.clone());
            } else {
                self.matched(w);
            }
        }
        accept(truth, None, liars)
    }

    /// One more of `worker`'s results agreed with another's.
    fn matched(&mut self, worker: &WorkerId) {
        let Some(s) = self.trust.get_mut(worker) else {
            return;
        };
        let Trust::Probation { matched } = *s else {
            return;
        };
        let matched = matched + 1;
        *s = if matched >= self.config.probation {
            info!(
                worker = worker.as_str(),
                matched, "worker verified: a sample of its results is repeated from now on"
            );
            Trust::Verified
        } else {
            Trust::Probation { matched }
        };
    }

    /// Quarantines `worker`; the generations of its results taken on trust, oldest first, and
    /// how many there were.
    pub fn quarantine(&mut self, worker: &WorkerId) -> (Option<u32>, u32) {
        self.quarantined.insert(worker.clone());
        self.trust.remove(worker);
        let taken = self.unconfirmed.remove(worker).unwrap_or_default();
        (taken.keys().next().copied(), taken.values().sum())
    }

    /// The run rolls back to the start of `generation`: every result taken on trust from it on
    /// is gone with the generations that held it.
    pub fn roll_back(&mut self, generation: u32) {
        for taken in self.unconfirmed.values_mut() {
            taken.retain(|g, _| *g < generation);
        }
        self.unconfirmed.retain(|_, taken| !taken.is_empty());
    }

    /// `worker` left: its results taken on trust stand (it cannot be caught any more).
    pub fn forget(&mut self, worker: &WorkerId) {
        self.unconfirmed.remove(worker);
    }

    /// The oldest generation holding a result taken on trust from a worker still here: a run
    /// keeps its state from the start of that generation on, to roll back to.
    pub fn oldest_unconfirmed(&self) -> Option<u32> {
        self.unconfirmed
            .values()
            .filter_map(|g| g.keys().next().copied())
            .min()
    }
}

fn accept(score: Score, unconfirmed: Option<WorkerId>, liars: Vec<WorkerId>) -> Verdict {
    Verdict::Accept {
        score,
        unconfirmed,
        liars,
    }
}

/// Bit-for-bit equality of two scores.
pub fn same_score(a: &Score, b: &Score) -> bool {
    a.fitness.to_bits() == b.fitness.to_bits()
        && a.exploded == b.exploded
        && a.not_finite == b.not_finite
        && a.steps == b.steps
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(fitness: f64) -> Score {
        Score {
            fitness,
            exploded: false,
            not_finite: false,
            steps: 10,
        }
    }

    fn op(w: &str, f: f64) -> (WorkerId, Score) {
        (w.into(), s(f))
    }

    fn id(w: &str) -> WorkerId {
        w.into()
    }

    fn local() -> [WorkerId; 1] {
        [id("local")]
    }

    fn config(fraction: f64, probation: u32) -> VerifyConfig {
        VerifyConfig {
            fraction,
            probation,
        }
    }

    #[test]
    fn a_trusted_workers_result_is_taken_and_an_untrusted_ones_repeated() {
        let mut v = Verifier::new(config(0.05, 2), local());
        assert_eq!(
            v.verdict(&[op("local", 1.0)], 0),
            accept(s(1.0), None, vec![])
        );
        assert_eq!(v.verdict(&[op("remote", 1.0)], 0), Verdict::Repeat);
        assert_eq!(
            v.trust(&id("remote")),
            Trust::Probation { matched: 0 },
            "a repeat request alone is no match"
        );
    }

    #[test]
    fn verification_off_trusts_everyone() {
        let mut v = Verifier::new(VerifyConfig::off(), []);
        assert_eq!(v.trust(&id("anyone")), Trust::Trusted);
        assert_eq!(
            v.verdict(&[op("anyone", 1.0)], 0),
            accept(s(1.0), None, vec![])
        );
    }

    #[test]
    fn probation_ends_after_the_configured_number_of_matches() {
        let mut v = Verifier::new(config(0.05, 3), local());
        for i in 0..3 {
            assert_eq!(v.trust(&id("r")), Trust::Probation { matched: i });
            let ops = [op("r", 2.0), op("local", 2.0)];
            assert_eq!(v.verdict(&ops, 0), accept(s(2.0), None, vec![]));
        }
        assert_eq!(v.trust(&id("r")), Trust::Verified);
    }

    #[test]
    fn a_result_that_differs_from_a_trusted_one_is_a_lie_whoever_answered_first() {
        let mut v = Verifier::new(config(0.05, 3), local());
        let liar_first = [op("r", 1e12), op("local", 2.0)];
        assert_eq!(
            v.verdict(&liar_first, 0),
            accept(s(2.0), None, vec![id("r")])
        );
        // One bit of difference is a difference.
        let bit = f64::from_bits(2.0f64.to_bits() + 1);
        let liar_second = [op("local", 2.0), op("r2", bit)];
        assert_eq!(
            v.verdict(&liar_second, 0),
            accept(s(2.0), None, vec![id("r2")])
        );
    }

    #[test]
    fn two_untrusted_workers_that_disagree_need_a_third_and_the_odd_one_out_lied() {
        let mut v = Verifier::new(config(0.05, 3), []);
        let two = [op("a", 1.0), op("b", 5.0)];
        assert_eq!(v.verdict(&two, 0), Verdict::Repeat);
        let three = [op("a", 1.0), op("b", 5.0), op("c", 1.0)];
        assert_eq!(v.verdict(&three, 0), accept(s(1.0), None, vec![id("b")]));
        assert_eq!(v.trust(&id("a")), Trust::Probation { matched: 1 });
        assert_eq!(v.trust(&id("c")), Trust::Probation { matched: 1 });
        let all_differ = [op("a", 1.0), op("b", 2.0), op("c", 3.0), op("d", 4.0)];
        assert_eq!(v.verdict(&all_differ, 0), Verdict::Disputed);
    }

    #[test]
    fn a_verified_worker_is_sampled_at_the_fraction_and_its_other_results_taken_on_trust() {
        let mut v = Verifier::new(config(0.25, 1), local());
        v.verdict(&[op("r", 1.0), op("local", 1.0)], 0);
        assert_eq!(v.trust(&id("r")), Trust::Verified);
        let n = 4000;
        let repeated = (0..n)
            .filter(|i| v.verdict(&[op("r", 1.0)], 3 + i % 2) == Verdict::Repeat)
            .count();
        let share = repeated as f64 / n as f64;
        assert!((share - 0.25).abs() < 0.03, "repeated share {share}");
        assert_eq!(v.oldest_unconfirmed(), Some(3));
        let (oldest, taken) = v.quarantine(&id("r"));
        assert_eq!((oldest, taken as usize), (Some(3), n as usize - repeated));
        assert!(v.is_quarantined(&id("r")));
        assert_eq!(v.oldest_unconfirmed(), None);
    }

    #[test]
    fn a_roll_back_forgets_the_results_taken_on_trust_from_its_generation_on() {
        let mut v = Verifier::new(config(0.0001, 1), local());
        for w in ["a", "b"] {
            v.verdict(&[op(w, 1.0), op("local", 1.0)], 0);
        }
        v.verdict(&[op("a", 1.0)], 2);
        v.verdict(&[op("a", 1.0)], 5);
        v.verdict(&[op("b", 1.0)], 3);
        assert_eq!(v.oldest_unconfirmed(), Some(2));
        v.roll_back(3);
        // a's result of generation 2 stands; b's of 3 and a's of 5 went with the roll-back.
        assert_eq!(v.oldest_unconfirmed(), Some(2));
        assert_eq!(v.quarantine(&id("b")), (None, 0));
        assert_eq!(v.quarantine(&id("a")), (Some(2), 1));
    }

    #[test]
    fn a_worker_that_left_has_its_trusted_results_kept() {
        let mut v = Verifier::new(config(0.0001, 1), local());
        v.verdict(&[op("r", 1.0), op("local", 1.0)], 0);
        v.verdict(&[op("r", 1.0)], 7);
        assert_eq!(v.oldest_unconfirmed(), Some(7));
        v.forget(&id("r"));
        assert_eq!(v.oldest_unconfirmed(), None);
    }

    #[test]
    fn validate_names_the_bad_value() {
        assert_eq!(config(1.5, 3).validate(), Err(VerifyError::Fraction(1.5)));
        assert!(
            matches!(config(f64::NAN, 3).validate(), Err(VerifyError::Fraction(f)) if f.is_nan())
        );
        assert_eq!(config(0.1, 0).validate(), Err(VerifyError::Probation));
        assert_eq!(VerifyConfig::off().validate(), Ok(()));
        assert_eq!(VerifyConfig::default().validate(), Ok(()));
    }
}
