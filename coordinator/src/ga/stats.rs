//! `GenerationStats`: the summary of one generation's raw (never shifted) fitness.

use serde::{Deserialize, Serialize};

/// What a generation achieved. `best` is direction-aware: the highest fitness, or the lowest
/// when the job minimises (`ga.reverse`); `min` is always the lowest.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GenerationStats {
    pub generation: u32,
    /// Evaluations recorded since the start of the run (elites carried over are not re-counted).
    pub evaluations: u64,
    pub best: f64,
    pub mean: f64,
    pub min: f64,
    /// Population standard deviation (divides by n).
    pub std: f64,
}

impl GenerationStats {
    /// The statistics of `fitness`, which must not be empty.
    pub fn of(generation: u32, evaluations: u64, fitness: &[f64], reverse: bool) -> Self {
        let n = fitness.len() as f64;
        let mean = fitness.iter().sum::<f64>() / n;
        let var = fitness.iter().map(|f| (f - mean).powi(2)).sum::<f64>() / n;
        let min = fitness.iter().copied().fold(f64::INFINITY, f64::min);
        let max = fitness.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let best = if reverse { min } else { max };
        GenerationStats {
            generation,
            evaluations,
            best,
            mean,
            min,
            std: var.sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stats_of_a_small_population() {
        let s = GenerationStats::of(3, 10, &[1.0, 2.0, 3.0, 4.0], false);
        assert_eq!((s.generation, s.evaluations), (3, 10));
        assert_eq!((s.best, s.mean, s.min), (4.0, 2.5, 1.0));
        assert!((s.std - 1.25f64.sqrt()).abs() < 1e-12);
        assert_eq!(
            GenerationStats::of(0, 4, &[1.0, 2.0, 3.0, 4.0], true).best,
            1.0
        );
    }
}
