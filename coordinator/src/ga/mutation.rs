//! Non-uniform mutation (§4.2.4, Michalewicz's form): each gene with probability p_m, within its feasible interval.

use protocol::ga::Mutation;
use protocol::{GeneDef, Interval};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// `Δ(g, y) = y·(1 − r^((1 − g/g_max)^b))`: a step in `[0, y]` that shrinks to 0 as g → g_max.
pub fn delta(g: u32, g_max: u32, y: f64, b: f64, r: f64) -> f64 {
    let progress = if g_max == 0 {
        1.0
    } else {
        (f64::from(g) / f64::from(g_max)).min(1.0)
    };
    y * (1.0 - r.powf((1.0 - progress).powf(b)))
}

/// One mutated gene: `x + Δ(g, hi − x)` or `x − Δ(g, x − lo)` with equal chance, `r` uniform in [0, 1).
pub fn mutate_gene(
    x: f64,
    feasible: Interval,
    g: u32,
    g_max: u32,
    b: f64,
    rng: &mut ChaCha8Rng,
) -> f64 {
    let up = rng.random::<bool>();
    let r = rng.random::<f64>();
    let x = feasible.clamp(x);
    let moved = if up {
        x + delta(g, g_max, feasible.hi - x, b, r)
    } else {
        x - delta(g, g_max, x - feasible.lo, b, r)
    };
    feasible.clamp(moved)
}

/// Mutates each gene of `individual` with probability `m.p` in generation `g` of `g_max`.
pub fn mutate(
    genes: &[GeneDef],
    individual: &mut [f64],
    m: &Mutation,
    g: u32,
    g_max: u32,
    rng: &mut ChaCha8Rng,
) {
    for (x, gene) in individual.iter_mut().zip(genes) {
        if rng.random::<f64>() < m.p.0 {
            *x = mutate_gene(*x, gene.feasible, g, g_max, m.b, rng);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::ga::Probability;
    use protocol::gene::GeneKind;
    use rand::SeedableRng;

    const N: usize = 20_000;
    const UNIT: Interval = Interval { lo: 0.0, hi: 1.0 };

    /// Mean |Δ| of `N` mutations of 0.5 in [0, 1], and whether all stayed inside.
    fn mean_step(g: u32, g_max: u32, b: f64) -> (f64, bool) {
        let mut rng = ChaCha8Rng::seed_from_u64(21 + u64::from(g));
        let xs: Vec<f64> = (0..N)
            .map(|_| mutate_gene(0.5, UNIT, g, g_max, b, &mut rng))
            .collect();
        (
            xs.iter().map(|x| (x - 0.5).abs()).sum::<f64>() / N as f64,
            xs.iter().all(|&x| UNIT.contains(x)),
        )
    }

    #[test]
    fn non_uniform_step_shrinks_to_zero_at_g_max() {
        // At g = 0 the exponent is 1: |Δ| = 0.5·(1 − r), mean 0.25, std 0.5/√12.
        let (m0, inside) = mean_step(0, 100, 5.0);
        assert!(inside);
        let sigma = 0.5 / 12f64.sqrt() / (N as f64).sqrt();
        assert!(
            (m0 - 0.25).abs() < 5.0 * sigma,
            "mean step {m0} at g = 0, expected 0.25"
        );
        let means: Vec<f64> = [0, 10, 25, 50, 75, 99]
            .iter()
            .map(|&g| mean_step(g, 100, 5.0))
            .map(|(m, inside)| {
                assert!(inside);
                m
            })
            .collect();
        assert!(
            means.windows(2).all(|w| w[1] < w[0]),
            "mean |Δ| not decreasing: {means:?}"
        );
        assert!(means[5] < 1e-3, "mean |Δ| {} near g_max", means[5]);
        assert_eq!(mean_step(100, 100, 5.0).0, 0.0);
        // With b = 0 the step never shrinks before g_max.
        let (flat, _) = mean_step(75, 100, 0.0);
        assert!(
            (flat - 0.25).abs() < 5.0 * sigma,
            "b = 0: mean step {flat}, expected 0.25"
        );
    }

    #[test]
    fn mutation_stays_in_the_feasible_interval_near_its_ends() {
        let feasible = Interval { lo: -2.0, hi: 3.0 };
        let mut rng = ChaCha8Rng::seed_from_u64(22);
        for x in [-2.0, -1.999, 2.999, 3.0] {
            for g in [0, 50] {
                for _ in 0..1000 {
                    let y = mutate_gene(x, feasible, g, 100, 2.0, &mut rng);
                    assert!(feasible.contains(y), "{x} mutated to {y}");
                }
            }
        }
        assert_eq!(delta(0, 10, 2.0, 5.0, 0.0), 2.0);
        assert_eq!(delta(0, 10, 2.0, 5.0, 1.0), 0.0);
    }

    #[test]
    fn each_gene_mutates_with_probability_p_m() {
        let gene = GeneDef {
            name: "x".into(),
            init: UNIT,
            feasible: UNIT,
            kind: GeneKind::Real,
        };
        let genes = vec![gene; 100];
        let m = Mutation {
            p: Probability(0.05),
            b: 5.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(23);
        let mut changed = 0;
        for _ in 0..200 {
            let mut x = vec![0.5; 100];
            mutate(&genes, &mut x, &m, 0, 100, &mut rng);
            changed += x.iter().filter(|&&v| v != 0.5).count();
        }
        let trials = 200.0 * 100.0;
        let freq = changed as f64 / trials;
        let sigma = (0.05 * 0.95 / trials).sqrt();
        assert!(
            (freq - 0.05).abs() < 5.0 * sigma,
            "mutated {freq}, expected 0.05"
        );
    }

    /// Up-steps use the room above x (hi − x), down-steps the room below (x − lo), both of the
    /// gene's feasible interval (not its initialisation interval): at g = 0, |Δ| is uniform in
    /// [0, room], so its mean is half the room on each side; and with a continuous r, no step
    /// lands exactly on a bound (a step too long for its room would be clamped there).
    #[test]
    fn each_side_steps_within_its_own_room_of_the_feasible_interval() {
        let gene = GeneDef {
            name: "x".into(),
            init: Interval { lo: 0.15, hi: 0.25 },
            feasible: Interval { lo: -1.0, hi: 3.0 },
            kind: GeneKind::Real,
        };
        let m = Mutation {
            p: Probability(1.0),
            b: 5.0,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(24);
        let (mut up, mut down) = (Vec::new(), Vec::new());
        for _ in 0..N {
            let mut x = [0.2];
            mutate(std::slice::from_ref(&gene), &mut x, &m, 0, 100, &mut rng);
            assert!(x[0] > -1.0 && x[0] < 3.0, "0.2 mutated to {}", x[0]);
            match x[0] > 0.2 {
                true => up.push(x[0] - 0.2),
                false => down.push(0.2 - x[0]),
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let half = N as f64 / 2.0;
        for (side, steps, room) in [("up", &up, 2.8), ("down", &down, 1.2)] {
            let n = steps.len() as f64;
            assert!(
                (n - half).abs() < 5.0 * half.sqrt() / 2.0_f64.sqrt(),
                "{n} steps {side}"
            );
            let sigma = room / 12f64.sqrt() / n.sqrt();
            let got = mean(steps);
            assert!(
                (got - room / 2.0).abs() < 5.0 * sigma,
                "mean step {side} {got}, expected {}",
                room / 2.0
            );
        }
    }
}
