//! BLX-α crossover with the dynamically managed α (§4.2.3), applied per pair with probability p_c; children clamped to the feasible interval.

use protocol::ga::Crossover;
use protocol::{GeneDef, Interval};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// α in generation `g` of `g_max`: `α_max − g·(α_max − α_min)/g_max`, α_min from g_max on.
pub fn alpha(c: &Crossover, g: u32, g_max: u32) -> f64 {
    let frac = if g_max == 0 {
        1.0
    } else {
        (f64::from(g) / f64::from(g_max)).min(1.0)
    };
    c.alpha_max - frac * (c.alpha_max - c.alpha_min)
}

/// One child gene: uniform in `[min − I·α, max + I·α]`, `I = max − min`, then clamped to `feasible`.
pub fn blx_gene(x1: f64, x2: f64, alpha: f64, feasible: Interval, rng: &mut ChaCha8Rng) -> f64 {
    let (lo, hi) = (x1.min(x2), x1.max(x2));
    let spread = (hi - lo) * alpha;
    feasible.clamp(rng.random_range(lo - spread..=hi + spread))
}

/// One BLX-α child of `p1` and `p2`.
pub fn blx(
    genes: &[GeneDef],
    p1: &[f64],
    p2: &[f64],
    alpha: f64,
    rng: &mut ChaCha8Rng,
) -> Vec<f64> {
    genes
        .iter()
        .zip(p1.iter().zip(p2))
        .map(|(gene, (&a, &b))| blx_gene(a, b, alpha, gene.feasible, rng))
        .collect()
}

/// Two children of a pair: with probability `c.p` two independent BLX-α children, else copies.
pub fn pair(
    genes: &[GeneDef],
    p1: &[f64],
    p2: &[f64],
    c: &Crossover,
    g: u32,
    g_max: u32,
    rng: &mut ChaCha8Rng,
) -> [Vec<f64>; 2] {
    if rng.random::<f64>() < c.p {
        let a = alpha(c, g, g_max);
        [blx(genes, p1, p2, a, rng), blx(genes, p1, p2, a, rng)]
    } else {
        [p1.to_vec(), p2.to_vec()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::gene::GeneKind;
    use rand::SeedableRng;

    const N: usize = 100_000;

    fn children(x1: f64, x2: f64, alpha: f64, feasible: Interval) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        (0..N)
            .map(|_| blx_gene(x1, x2, alpha, feasible, &mut rng))
            .collect()
    }

    fn min_max(xs: &[f64]) -> (f64, f64) {
        xs.iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
                (lo.min(x), hi.max(x))
            })
    }

    #[test]
    fn blx_children_cover_exactly_the_widened_interval() {
        // Parents 2 and 3, α = 0.5: I = 1, so children are uniform in [1.5, 3.5].
        let xs = children(
            2.0,
            3.0,
            0.5,
            Interval {
                lo: -10.0,
                hi: 10.0,
            },
        );
        let (lo, hi) = min_max(&xs);
        assert!(
            lo >= 1.5 && hi <= 3.5,
            "children in [{lo}, {hi}], outside [1.5, 3.5]"
        );
        // The gap between the extreme of N uniform draws and the end exceeds 20·w/N with probability e^-20.
        let tol = 20.0 * 2.0 / N as f64;
        assert!(
            lo - 1.5 < tol && 3.5 - hi < tol,
            "children in [{lo}, {hi}], do not reach [1.5, 3.5]"
        );
        let mean = xs.iter().sum::<f64>() / N as f64;
        let sigma = 2.0 / 12f64.sqrt() / (N as f64).sqrt();
        assert!(
            (mean - 2.5).abs() < 5.0 * sigma,
            "mean {mean}, expected 2.5"
        );
        // Parent order does not matter, and identical parents give that value.
        assert_eq!(
            min_max(&children(3.0, 2.0, 0.5, Interval { lo: 0.0, hi: 5.0 })),
            (lo, hi)
        );
        assert!(children(4.0, 4.0, 0.5, Interval { lo: 0.0, hi: 5.0 })
            .iter()
            .all(|&x| x == 4.0));
    }

    #[test]
    fn blx_children_are_clamped_to_the_feasible_interval() {
        let feasible = Interval { lo: 2.0, hi: 3.2 };
        let xs = children(2.0, 3.0, 0.5, feasible);
        assert!(xs.iter().all(|&x| feasible.contains(x)));
        // Clamping, not rejection: the mass beyond the bounds sits on them (0.25 below, 0.15 above).
        for (bound, p) in [(2.0, 0.25), (3.2, 0.15)] {
            let freq = xs.iter().filter(|&&x| x == bound).count() as f64 / N as f64;
            let sigma = (p * (1.0 - p) / N as f64).sqrt();
            assert!(
                (freq - p).abs() < 5.0 * sigma,
                "mass {freq} on {bound}, expected {p}"
            );
        }
    }

    #[test]
    fn dynamic_alpha_decreases_linearly() {
        let c = Crossover {
            p: 1.0,
            alpha_max: 0.5,
            alpha_min: 0.1,
        };
        let alphas: Vec<f64> = (0..=10).map(|g| alpha(&c, g, 10)).collect();
        assert_eq!(alphas[0], 0.5);
        assert!((alphas[10] - 0.1).abs() < 1e-12);
        for w in alphas.windows(2) {
            assert!((w[0] - w[1] - 0.04).abs() < 1e-12, "not linear: {alphas:?}");
        }
        assert!((alpha(&c, 20, 10) - 0.1).abs() < 1e-12);
        let fixed = Crossover {
            p: 1.0,
            alpha_max: 0.2,
            alpha_min: 0.2,
        };
        assert!((0..10).all(|g| alpha(&fixed, g, 10) == 0.2));
    }

    #[test]
    fn pair_crosses_with_probability_p_c() {
        let gene = GeneDef {
            name: "x".into(),
            init: Interval { lo: 0.0, hi: 1.0 },
            feasible: Interval { lo: 0.0, hi: 1.0 },
            kind: GeneKind::Real,
        };
        let c = Crossover {
            p: 0.3,
            alpha_max: 0.1,
            alpha_min: 0.1,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let pairs = 20_000;
        let crossed = (0..pairs)
            .filter(|_| {
                pair(
                    std::slice::from_ref(&gene),
                    &[0.2],
                    &[0.8],
                    &c,
                    0,
                    10,
                    &mut rng,
                ) != [vec![0.2], vec![0.8]]
            })
            .count();
        let freq = crossed as f64 / pairs as f64;
        let sigma = (0.3 * 0.7 / pairs as f64).sqrt();
        assert!(
            (freq - 0.3).abs() < 5.0 * sigma,
            "crossed {freq}, expected 0.3"
        );
    }

    /// `blx` clamps each child gene to the gene's feasible interval, not its initialisation
    /// interval: parents at the ends of a narrow init interval have children beyond it.
    #[test]
    fn blx_children_leave_the_init_interval_but_not_the_feasible_one() {
        let gene = GeneDef {
            name: "x".into(),
            init: Interval { lo: 0.4, hi: 0.6 },
            feasible: Interval { lo: 0.35, hi: 2.0 },
            kind: GeneKind::Real,
        };
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let xs: Vec<f64> = (0..N)
            .map(|_| blx(std::slice::from_ref(&gene), &[0.4], &[0.6], 0.5, &mut rng)[0])
            .collect();
        let (lo, hi) = min_max(&xs);
        assert_eq!(lo, 0.35, "clamped at the feasible bound below");
        assert!(hi > 0.69 && hi <= 0.7, "widened to 0.7 above: {hi}");
        let beyond = xs.iter().filter(|&&x| x > 0.6).count() as f64 / N as f64;
        assert!((beyond - 0.25).abs() < 0.01, "{beyond} beyond init");
    }
}
