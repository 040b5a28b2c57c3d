//! Randomised trials as the GA sees them: how many an individual has, how their fitnesses become
//! one, and the seed of each trial (the job's `[trials]`, docs/trials.md).

use protocol::trials::{Reduce, TrialsSpec, Vary};
use serde::{Deserialize, Serialize};

/// An individual's evaluation in trials: `count` evaluations, each its own work item, reduced
/// to one fitness; `vary` says which evaluations share their conditions (their seed).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrialPlan {
    pub count: u32,
    pub reduce: Reduce,
    pub vary: Vary,
}

impl From<&TrialsSpec> for TrialPlan {
    fn from(t: &TrialsSpec) -> Self {
        TrialPlan {
            count: t.count,
            reduce: t.reduce,
            vary: t.vary,
        }
    }
}

/// Separates trial seeds from the seeds of a run without trials.
const TRIAL_TAG: u64 = 0x7472_6961_6c73_0001;
/// Separates held-out seeds from every seed a run derives from its own seed.
const HELD_OUT_TAG: u64 = 0x6865_6c64_6f75_7401;

pub(crate) fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The evaluation seed of individual `index`'s trial `trial` in generation `generation` of a run
/// seeded `seed`. Without trials it is a hash of (seed, generation, index), as it always was; with
/// them, a hash of that (`each-evaluation`), of (seed, generation) (`each-generation`) or of the
/// seed alone (`never`), and of the trial.
pub fn eval_seed(
    seed: u64,
    generation: u32,
    index: usize,
    trial: u32,
    plan: Option<&TrialPlan>,
) -> u64 {
    let run = splitmix64(seed);
    let of_generation = splitmix64(run ^ u64::from(generation));
    let of_individual = splitmix64(of_generation ^ index as u64);
    let Some(plan) = plan else {
        return of_individual;
    };
    let base = match plan.vary {
        Vary::EachEvaluation => of_individual,
        Vary::EachGeneration => of_generation,
        Vary::Never => run,
    };
    splitmix64(base ^ splitmix64(TRIAL_TAG.wrapping_add(u64::from(trial))))
}

/// The seed of held-out trial `i` (`coordinator replay --trials N`): the same for every run and
/// champion, and apart from every seed evolution derives from a run's seed.
pub fn held_out_seed(i: u32) -> u64 {
    splitmix64(HELD_OUT_TAG ^ splitmix64(u64::from(i)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan(vary: Vary) -> TrialPlan {
        TrialPlan {
            count: 3,
            reduce: Reduce::Mean,
            vary,
        }
    }

    #[test]
    fn without_trials_the_seed_is_the_old_hash_of_seed_generation_and_index() {
        let old = splitmix64(splitmix64(splitmix64(42) ^ 7) ^ 3);
        assert_eq!(eval_seed(42, 7, 3, 0, None), old);
    }

    #[test]
    fn trial_seeds_follow_vary() {
        let each = plan(Vary::EachEvaluation);
        let seeds = |p: &TrialPlan, g: u32, i: usize| -> Vec<u64> {
            (0..3).map(|t| eval_seed(42, g, i, t, Some(p))).collect()
        };
        let s = seeds(&each, 1, 0);
        assert!(
            s[0] != s[1] && s[1] != s[2] && s[0] != s[2],
            "trials differ"
        );
        assert_ne!(s, seeds(&each, 1, 1), "individuals differ");
        assert_ne!(s, seeds(&each, 2, 0), "generations differ");
        assert!(
            !s.contains(&eval_seed(42, 1, 0, 0, None)),
            "apart from the trial-less seed"
        );
        let gen = plan(Vary::EachGeneration);
        assert_eq!(
            seeds(&gen, 1, 0),
            seeds(&gen, 1, 5),
            "a generation shares its trials"
        );
        assert_ne!(seeds(&gen, 1, 0), seeds(&gen, 2, 0));
        let never = plan(Vary::Never);
        assert_eq!(
            seeds(&never, 1, 0),
            seeds(&never, 9, 4),
            "the run shares its trials"
        );
        assert_ne!(
            seeds(&never, 1, 0),
            (0..3)
                .map(|t| eval_seed(43, 1, 0, t, Some(&never)))
                .collect::<Vec<_>>()
        );
    }

    #[test]
    fn held_out_seeds_are_apart_from_the_runs() {
        let held: Vec<u64> = (0..100).map(held_out_seed).collect();
        let mut sorted = held.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 100);
        for seed in 0..4 {
            for g in 0..20 {
                for i in 0..10 {
                    for t in 0..5 {
                        let p = plan(Vary::EachEvaluation);
                        assert!(!held.contains(&eval_seed(seed, g, i, t, Some(&p))));
                    }
                    assert!(!held.contains(&eval_seed(seed, g, i, 0, None)));
                }
            }
        }
    }
}
