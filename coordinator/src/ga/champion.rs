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
    pub seed: u64,
    pub fitness: f64,
    pub genome: Vec<f64>,
}
