//! Generation 0: uniform and non-clustering initialisation in the genes' initialisation intervals (§2.3.1, §4.2.1).

use protocol::ga::Initialisation;
use protocol::GeneDef;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Candidates a non-clustering placement draws before it settles for the farthest one.
pub const CANDIDATES: usize = 100;

/// Distance between two individuals: the RMS over genes of the difference divided by the gene's
/// initialisation width (genes of zero width are left out). 0 when no gene has a width.
pub fn normalised_distance(genes: &[GeneDef], a: &[f64], b: &[f64]) -> f64 {
    let (sum, n) = genes
        .iter()
        .zip(a.iter().zip(b))
        .filter(|(g, _)| g.init.width() > 0.0)
        .fold((0.0, 0usize), |(sum, n), (g, (x, y))| {
            (sum + ((x - y) / g.init.width()).powi(2), n + 1)
        });
    if n == 0 {
        0.0
    } else {
        (sum / n as f64).sqrt()
    }
}

/// One individual uniform in the initialisation intervals.
pub fn uniform(genes: &[GeneDef], rng: &mut ChaCha8Rng) -> Vec<f64> {
    genes
        .iter()
        .map(|g| rng.random_range(g.init.lo..=g.init.hi))
        .collect()
}

/// `n` individuals, each drawn until it is at least `min_distance` from all placed before it;
/// after [`CANDIDATES`] draws the candidate farthest from its nearest neighbour is taken.
pub fn non_clustering(
    genes: &[GeneDef],
    n: usize,
    min_distance: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<f64>> {
    let mut placed: Vec<Vec<f64>> = Vec::with_capacity(n);
    while placed.len() < n {
        let mut farthest = (f64::NEG_INFINITY, Vec::new());
        for _ in 0..CANDIDATES {
            let candidate = uniform(genes, rng);
            let nearest = placed
                .iter()
                .map(|p| normalised_distance(genes, p, &candidate))
                .fold(f64::INFINITY, f64::min);
            let done = nearest >= min_distance;
            if nearest > farthest.0 || done {
                farthest = (nearest, candidate);
            }
            if done {
                break;
            }
        }
        placed.push(farthest.1);
    }
    placed
}

/// Generation 0 of `n` individuals.
pub fn population(
    kind: Initialisation,
    genes: &[GeneDef],
    n: usize,
    min_distance: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<f64>> {
    match kind {
        Initialisation::Uniform => (0..n).map(|_| uniform(genes, rng)).collect(),
        Initialisation::NonClustering => non_clustering(genes, n, min_distance, rng),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::gene::GeneKind;
    use protocol::Interval;
    use rand::SeedableRng;

    fn genes() -> Vec<GeneDef> {
        [(0.0, 1.0), (-10.0, 10.0)]
            .iter()
            .map(|&(lo, hi)| GeneDef {
                name: format!("g{lo}"),
                init: Interval { lo, hi },
                feasible: Interval {
                    lo: lo - 1.0,
                    hi: hi + 1.0,
                },
                kind: GeneKind::Real,
            })
            .collect()
    }

    fn min_pairwise(genes: &[GeneDef], pop: &[Vec<f64>]) -> f64 {
        let mut min = f64::INFINITY;
        for (i, a) in pop.iter().enumerate() {
            for b in &pop[i + 1..] {
                min = min.min(normalised_distance(genes, a, b));
            }
        }
        min
    }

    #[test]
    fn normalised_distance_is_the_rms_over_genes_with_a_width() {
        let mut genes = genes();
        // Widths 1 and 20: differences of 0.5 and 5 are 0.5 and 0.25 of them.
        let d = normalised_distance(&genes, &[0.0, 0.0], &[0.5, 5.0]);
        assert!(
            (d - ((0.25 + 0.0625) / 2.0_f64).sqrt()).abs() < 1e-15,
            "{d}"
        );
        // A gene of zero width is left out, not a division by zero.
        genes[1].init = Interval { lo: 3.0, hi: 3.0 };
        assert_eq!(normalised_distance(&genes, &[0.0, 3.0], &[0.5, 3.0]), 0.5);
        genes[0].init = Interval { lo: 1.0, hi: 1.0 };
        assert_eq!(normalised_distance(&genes, &[0.0, 3.0], &[0.5, 3.0]), 0.0);
    }

    #[test]
    fn uniform_init_stays_in_the_init_intervals() {
        let genes = genes();
        let mut rng = ChaCha8Rng::seed_from_u64(31);
        let pop = population(Initialisation::Uniform, &genes, 1000, 0.1, &mut rng);
        assert!(pop
            .iter()
            .all(|x| x.iter().zip(&genes).all(|(v, g)| g.init.contains(*v))));
    }

    #[test]
    fn non_clustering_init_keeps_the_minimum_distance() {
        let genes = genes();
        for seed in 0..5 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let pop = population(Initialisation::NonClustering, &genes, 20, 0.1, &mut rng);
            assert_eq!(pop.len(), 20);
            assert!(pop
                .iter()
                .all(|x| x.iter().zip(&genes).all(|(v, g)| g.init.contains(*v))));
            let min = min_pairwise(&genes, &pop);
            assert!(
                min >= 0.1,
                "seed {seed}: minimum pairwise distance {min} < 0.1"
            );
        }
        // The same draw without the constraint does cluster, so the check above has teeth.
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let pop = population(Initialisation::Uniform, &genes, 20, 0.1, &mut rng);
        assert!(min_pairwise(&genes, &pop) < 0.1);
    }

    #[test]
    fn non_clustering_settles_for_the_farthest_when_impossible() {
        // 10 points at distance ≥ 0.9 in one unit interval cannot exist: it still places 10, spread out.
        let genes = &genes()[..1];
        let mut rng = ChaCha8Rng::seed_from_u64(32);
        let pop = non_clustering(genes, 10, 0.9, &mut rng);
        assert_eq!(pop.len(), 10);
        assert!(min_pairwise(genes, &pop) > 0.0);
        assert!((normalised_distance(genes, &[0.0], &[0.5]) - 0.5).abs() < 1e-12);
    }
}
