//! Parent selection: roulette wheel with the φ shift (eq. 4.1), optional probability reversal (eq. 4.2), tournament.
//!
//! φ shifts only when it must: a generation whose fitness is all positive keeps `φ(f) = f`
//! (plain fitness-proportionate selection, as the thesis's step-count fitness has it); otherwise
//! `φ(f) = f − f_min + ε·(f_max − f_min)` with ε = [`PHI_EPSILON`], which keeps the worst
//! individual selectable; uniform when every fitness is equal. φ is non-decreasing, maps every
//! finite fitness to ℝ⁺, and is used for selection only.

use rand::distr::weighted::WeightedIndex;
use rand::distr::Distribution;
use rand_chacha::ChaCha8Rng;

/// The worst individual's φ, as a fraction of the generation's fitness spread.
pub const PHI_EPSILON: f64 = 0.1;

/// Whether fitness `a` is strictly better than `b` (lower is better when `reverse`).
pub fn better(a: f64, b: f64, reverse: bool) -> bool {
    if reverse {
        a < b
    } else {
        a > b
    }
}

/// φ(f) for each fitness (see the module docs); all ones when the fitness is flat.
pub fn phi(fitness: &[f64]) -> Vec<f64> {
    let lo = fitness.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = fitness.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    // Work in units of max |f| so that the spread cannot overflow; φ's scale does not matter.
    let scale = lo.abs().max(hi.abs());
    let spread = hi / scale - lo / scale;
    // NaN when every fitness is 0.
    if spread.is_nan() || spread <= 0.0 {
        return vec![1.0; fitness.len()];
    }
    if lo > 0.0 {
        return fitness.iter().map(|f| f / scale).collect();
    }
    fitness
        .iter()
        .map(|f| f / scale - lo / scale + PHI_EPSILON * spread)
        .collect()
}

/// Selection probabilities: eq. 4.1 on φ, then, when `reverse`, eq. 4.2 literally:
/// `P'(c_j) = (1 − P(c_j)) / Σ_k (1 − P(c_k))`.
pub fn probabilities(fitness: &[f64], reverse: bool) -> Vec<f64> {
    let phi = phi(fitness);
    let total: f64 = phi.iter().sum();
    let p: Vec<f64> = phi.iter().map(|w| w / total).collect();
    if !reverse || p.len() < 2 {
        return p;
    }
    let total: f64 = p.iter().map(|p| 1.0 - p).sum();
    p.iter().map(|p| (1.0 - p) / total).collect()
}

/// A roulette wheel built once per generation.
pub struct Roulette {
    wheel: Option<WeightedIndex<f64>>,
}

impl Roulette {
    pub fn new(fitness: &[f64], reverse: bool) -> Self {
        Roulette {
            wheel: WeightedIndex::new(probabilities(fitness, reverse)).ok(),
        }
    }

    /// One spin: the index of the chosen individual.
    pub fn spin(&self, rng: &mut ChaCha8Rng) -> usize {
        // Only a population of one has no usable wheel.
        self.wheel.as_ref().map_or(0, |w| w.sample(rng))
    }
}

/// The best of `size` distinct individuals drawn uniformly (direction-aware; ties go to the first drawn).
pub fn tournament(fitness: &[f64], size: usize, reverse: bool, rng: &mut ChaCha8Rng) -> usize {
    let size = size.clamp(1, fitness.len());
    let drawn = rand::seq::index::sample(rng, fitness.len(), size);
    drawn
        .iter()
        .reduce(|a, b| {
            if better(fitness[b], fitness[a], reverse) {
                b
            } else {
                a
            }
        })
        .unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    const DRAWS: usize = 100_000;

    /// Asserts that observed frequencies match `expected` within 5 binomial sigmas.
    fn assert_frequencies(counts: &[usize], expected: &[f64]) {
        for (i, (&c, &p)) in counts.iter().zip(expected).enumerate() {
            let freq = c as f64 / DRAWS as f64;
            let sigma = (p * (1.0 - p) / DRAWS as f64).sqrt();
            assert!(
                (freq - p).abs() <= 5.0 * sigma + 1e-12,
                "individual {i}: frequency {freq}, expected {p} (5 sigma = {})",
                5.0 * sigma
            );
        }
    }

    fn spin_counts(fitness: &[f64], reverse: bool, seed: u64) -> Vec<usize> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let wheel = Roulette::new(fitness, reverse);
        let mut counts = vec![0; fitness.len()];
        for _ in 0..DRAWS {
            counts[wheel.spin(&mut rng)] += 1;
        }
        counts
    }

    // Positive fitness [1, 2, 3, 4] is used as it is: P = f / 10.
    const PHI_1234: [f64; 4] = [0.1, 0.2, 0.3, 0.4];
    // Fitness with a value <= 0 is shifted: [-3, -2, -1, 0] has spread 3, ε·spread = 0.3,
    // so φ = [0.3, 1.3, 2.3, 3.3], Σ = 7.2.
    const PHI_SHIFTED: [f64; 4] = [0.3 / 7.2, 1.3 / 7.2, 2.3 / 7.2, 3.3 / 7.2];

    #[test]
    fn roulette_frequencies_follow_eq_4_1_with_the_phi_shift() {
        assert_frequencies(&spin_counts(&[1.0, 2.0, 3.0, 4.0], false, 1), &PHI_1234);
        assert_frequencies(
            &spin_counts(&[-3.0, -2.0, -1.0, 0.0], false, 2),
            &PHI_SHIFTED,
        );
        // Shifting and scaling non-positive fitness changes nothing.
        assert_frequencies(
            &spin_counts(&[-1e6, -0.7e6, -0.4e6, -0.1e6], false, 2),
            &PHI_SHIFTED,
        );
    }

    #[test]
    fn roulette_frequencies_with_reversal_follow_eq_4_2() {
        // (1 − P_j) / Σ(1 − P_k) with Σ(1 − P_k) = m − 1 = 3.
        let expected: Vec<f64> = PHI_1234.iter().map(|p| (1.0 - p) / 3.0).collect();
        assert_frequencies(&spin_counts(&[1.0, 2.0, 3.0, 4.0], true, 3), &expected);
        let p = probabilities(&[1.0, 2.0, 3.0, 4.0], true);
        assert!((p.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn phi_keeps_positive_fitness_and_shifts_a_generation_with_a_zero() {
        // All positive: φ(f) = f, in units of the largest (so no size overflows).
        assert_eq!(probabilities(&[1e300, 3e300], false), vec![0.25, 0.75]);
        // A zero is not positive: shifted, so the worst keeps ε of the spread.
        assert_eq!(phi(&[0.0, 1.0]), vec![PHI_EPSILON, 1.0 + PHI_EPSILON]);
    }

    #[test]
    fn reversal_swaps_the_probabilities_of_two_and_keeps_one() {
        assert_eq!(probabilities(&[1.0, 3.0], true), vec![0.75, 0.25]);
        assert_eq!(probabilities(&[-2.0], true), vec![1.0]);
    }

    #[test]
    fn roulette_is_uniform_when_all_fitness_is_equal() {
        assert_frequencies(&spin_counts(&[7.0; 4], false, 4), &[0.25; 4]);
        assert_eq!(probabilities(&[-3.0; 5], true), vec![0.2; 5]);
    }

    #[test]
    fn tournament_frequencies_for_size_two() {
        // Of the 6 pairs of distinct individuals, index i wins the i pairs with a weaker partner.
        let fitness = [1.0, 2.0, 3.0, 4.0];
        for reverse in [false, true] {
            let mut rng = ChaCha8Rng::seed_from_u64(5);
            let mut counts = vec![0; 4];
            for _ in 0..DRAWS {
                counts[tournament(&fitness, 2, reverse, &mut rng)] += 1;
            }
            let mut expected = vec![0.0, 1.0 / 6.0, 2.0 / 6.0, 3.0 / 6.0];
            if reverse {
                expected.reverse();
            }
            assert_frequencies(&counts, &expected);
        }
    }
}
