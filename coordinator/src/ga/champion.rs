//! `Champion`: the best individual so far of a phase, with what it takes to replay it exactly.

use serde::{Deserialize, Serialize};

/// The best individual seen so far in a phase, with the seed and phase its fitness was
/// measured with.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Champion {
    /// The job's phase (0 without phases): its network and formula gave `fitness`.
    pub phase: u32,
    pub generation: u32,
    pub index: usize,
    /// The evaluation seed of its (first) trial.
    pub seed: u64,
    pub fitness: f64,
    /// With trials: each trial's fitness, whose reduction is `fitness`, and its seed (the
    /// first is `seed`); both empty without.
    pub trials: Vec<f64>,
    pub trial_seeds: Vec<u64>,
    pub genome: Vec<f64>,
}
