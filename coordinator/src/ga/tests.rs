//! The GA's unit tests: generations, phases, elites, trials and checkpoint state of `Evolution`.

use super::trials::splitmix64;
use super::*;
use protocol::ga::{Crossover, Initialisation, Mutation, PopulationSize, Probability};
use protocol::gene::GeneKind;
use protocol::trials::Reduce;
use protocol::Interval;

pub(super) fn config(population: PopulationSize, generations: u32) -> GaConfig {
    GaConfig {
        population,
        generations,
        selection: Selection::Roulette,
        tournament_size: 2,
        reverse: false,
        elitism: 0,
        init: Initialisation::Uniform,
        min_distance: 0.1,
        crossover: Crossover {
            p: 0.7,
            alpha_max: 0.5,
            alpha_min: 0.1,
        },
        mutation: Mutation {
            p: Probability(0.1),
            b: 5.0,
        },
        target_mean: None,
        target_best: None,
    }
}

pub(super) fn genes(n: usize) -> Vec<GeneDef> {
    (0..n)
        .map(|i| GeneDef {
            name: format!("g{i}"),
            init: Interval { lo: -1.0, hi: 1.0 },
            feasible: Interval { lo: -2.0, hi: 2.0 },
            kind: GeneKind::Real,
        })
        .collect()
}

pub(super) fn sphere(x: &[f64]) -> f64 {
    -x.iter().map(|v| (v - 0.3).powi(2)).sum::<f64>()
}

/// Records `f` for every missing individual, in the given order of indices.
fn evaluate(evo: &mut Evolution, order: impl Iterator<Item = usize>, f: impl Fn(&[f64]) -> f64) {
    for i in order {
        let fit = f(&evo.population()[i]);
        evo.record(i, 0, fit).unwrap();
    }
}

/// The individuals of `missing` trials (one trial each without a plan).
fn individuals(missing: Vec<(usize, u32)>) -> Vec<usize> {
    missing.into_iter().map(|(i, _)| i).collect()
}

fn evaluate_all(evo: &mut Evolution, f: impl Fn(&[f64]) -> f64) {
    let missing = individuals(evo.missing());
    evaluate(evo, missing.into_iter(), f);
}

fn bits(evo: &Evolution) -> Vec<Vec<u64>> {
    evo.population()
        .iter()
        .map(|x| x.iter().map(|v| v.to_bits()).collect())
        .collect()
}

#[test]
fn record_refuses_non_finite_duplicates_and_out_of_range() {
    let mut evo = Evolution::new(config(PopulationSize::Fixed(4), 5), genes(2), 1);
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        assert!(matches!(
            evo.record(0, 0, bad),
            Err(GaError::NonFinite { index: 0, .. })
        ));
    }
    assert_eq!(
        evo.record(4, 0, 1.0),
        Err(GaError::OutOfRange {
            index: 4,
            len: 4,
            generation: 0
        })
    );
    evo.record(0, 0, 1.0).unwrap();
    let err = evo.record(0, 0, 2.0).unwrap_err();
    assert_eq!(
        err,
        GaError::AlreadyRecorded {
            index: 0,
            trial: 0,
            generation: 0,
            kept: 1.0,
            ignored: 2.0
        }
    );
    assert!(err.to_string().contains("already has fitness 1"), "{err}");
    assert_eq!(evo.fitness()[0], Some(1.0));
    assert_eq!(individuals(evo.missing()), vec![1, 2, 3]);
    assert_eq!(evo.evaluations(), 1);
    assert!(!evo.is_complete());
    assert_eq!(
        evo.advance(),
        Err(GaError::Incomplete {
            generation: 0,
            missing: 3,
            len: 4
        })
    );
}

#[test]
fn recorded_is_complete_and_evaluations_count_the_records() {
    let mut evo = Evolution::new(config(PopulationSize::Fixed(3), 5), genes(2), 1);
    for i in 0..3 {
        assert_eq!((evo.recorded(), evo.is_complete()), (i, false));
        evo.record(i, 0, 1.0).unwrap();
    }
    assert_eq!((evo.recorded(), evo.is_complete()), (3, true));
    assert_eq!(evo.evaluations(), 3);
    evo.advance().unwrap();
    assert_eq!((evo.recorded(), evo.is_complete()), (0, false));
    evo.record(2, 0, 1.0).unwrap();
    assert_eq!((evo.recorded(), evo.evaluations()), (1, 4));
}

#[test]
fn invalid_configurations_are_refused() {
    let mut bad = genes(1);
    bad[0].feasible = Interval { lo: 0.0, hi: 0.5 };
    assert!(matches!(
        Evolution::try_new(config(PopulationSize::Fixed(4), 5), bad, 1),
        Err(GaError::Config(_))
    ));
    let err = Evolution::try_new(config(PopulationSize::Fixed(1), 5), genes(1), 1).unwrap_err();
    assert!(err.to_string().contains("min 1"), "{err}");
}

#[test]
fn eval_seeds_depend_on_seed_generation_and_index_only() {
    let mut evo = Evolution::new(config(PopulationSize::Fixed(8), 5), genes(2), 7);
    let other = Evolution::new(config(PopulationSize::Fixed(8), 5), genes(2), 8);
    let g0: Vec<u64> = (0..8).map(|i| evo.eval_seed(i, 0)).collect();
    let mut distinct = g0.clone();
    distinct.sort_unstable();
    distinct.dedup();
    assert_eq!(distinct.len(), 8);
    assert_ne!(g0[0], other.eval_seed(0, 0));
    let twin = Evolution::new(config(PopulationSize::Fixed(8), 5), genes(2), 7);
    assert_eq!(g0, (0..8).map(|i| twin.eval_seed(i, 0)).collect::<Vec<_>>());
    evaluate_all(&mut evo, sphere);
    evo.advance().unwrap();
    assert!((0..8).all(|i| evo.eval_seed(i, 0) != g0[i]));
}

/// `splitmix64` is SplitMix64's output function (Steele, Lea & Flood 2014; Vigna's
/// splitmix64.c): its published first outputs for seeds 0 and 1234567. An evaluation's seed
/// is splitmix64(splitmix64(splitmix64(seed) ^ generation) ^ index); the expected values come
/// from an independent implementation (Python).
#[test]
fn eval_seeds_are_splitmix64_of_seed_generation_and_index() {
    assert_eq!(splitmix64(0), 0xE220_A839_7B1D_CDAF);
    assert_eq!(splitmix64(1_234_567), 6_457_827_717_110_365_317);
    let mut evo = Evolution::new(config(PopulationSize::Fixed(8), 5), genes(2), 7);
    assert_eq!(
        [
            evo.eval_seed(0, 0),
            evo.eval_seed(1, 0),
            evo.eval_seed(5, 0)
        ],
        [
            11_241_344_834_629_033_336,
            17_770_702_679_626_417_888,
            1_293_217_547_870_288_028
        ]
    );
    evaluate_all(&mut evo, sphere);
    evo.advance().unwrap();
    assert_eq!(evo.generation(), 1);
    assert_eq!(evo.eval_seed(3, 0), 15_068_375_702_381_615_036);
}

#[test]
fn same_seed_gives_the_same_run_whatever_the_record_order() {
    let mut cfg = config(PopulationSize::Fixed(10), 20);
    cfg.elitism = 1;
    let mut a = Evolution::new(cfg.clone(), genes(3), 42);
    let mut b = Evolution::new(cfg.clone(), genes(3), 42);
    let mut c = Evolution::new(cfg, genes(3), 43);
    for _ in 0..6 {
        evaluate_all(&mut a, sphere);
        let mut order = individuals(b.missing());
        order.reverse();
        let third = order.len() / 3;
        order.rotate_left(third);
        for &i in &order {
            // A duplicate reply is refused and changes nothing.
            let fit = sphere(&b.population()[i]);
            b.record(i, 0, fit).unwrap();
            assert!(b.record(i, 0, fit + 1.0).is_err());
        }
        evaluate_all(&mut c, sphere);
        assert_eq!(a.advance().unwrap(), b.advance().unwrap());
        c.advance().unwrap();
    }
    assert_eq!(a.generation(), 6);
    assert_eq!(bits(&a), bits(&b));
    assert_ne!(bits(&a), bits(&c));
}

#[test]
fn a_checkpointed_run_continues_identically() {
    let mut cfg = config(PopulationSize::Shrinking { max: 12, min: 6 }, 8);
    cfg.target_best = Some(10.0);
    let mut a = Evolution::new(cfg, genes(3), 5);
    for _ in 0..3 {
        evaluate_all(&mut a, sphere);
        a.advance().unwrap();
    }
    let opts = bincode::config::standard();
    let bytes = bincode::serde::encode_to_vec(&a, opts).unwrap();
    let (mut b, _): (Evolution, usize) = bincode::serde::decode_from_slice(&bytes, opts).unwrap();
    assert_eq!(b.config(), a.config());
    for _ in 0..3 {
        evaluate_all(&mut a, sphere);
        evaluate_all(&mut b, sphere);
        assert_eq!(a.advance().unwrap(), b.advance().unwrap());
    }
    assert_eq!(bits(&a), bits(&b));
}

#[test]
fn the_run_ends_after_the_generation_budget() {
    let mut evo = Evolution::new(config(PopulationSize::Fixed(6), 3), genes(2), 3);
    for g in 0..3 {
        assert!(!evo.finished());
        evaluate_all(&mut evo, sphere);
        let stats = evo.advance().unwrap();
        assert_eq!(
            (stats.generation, stats.evaluations),
            (g, 6 * u64::from(g + 1))
        );
    }
    assert!(evo.finished());
    assert_eq!(evo.generation(), 2);
    assert_eq!(evo.advance(), Err(GaError::Finished { generation: 2 }));
}

/// How many generations a run on `f` closes before it finishes (budget 10).
fn generations_run(cfg: GaConfig, f: fn(&[f64]) -> f64) -> u32 {
    let mut evo = Evolution::new(cfg, genes(2), 9);
    let mut closed = 0;
    while !evo.finished() {
        evaluate_all(&mut evo, f);
        evo.advance().unwrap();
        closed += 1;
    }
    closed
}

#[test]
fn the_run_ends_when_target_mean_or_target_best_is_reached() {
    let five = |_: &[f64]| 5.0;
    let base = config(PopulationSize::Fixed(4), 10);
    let with = |mean: Option<f64>, best: Option<f64>, reverse: bool| GaConfig {
        target_mean: mean,
        target_best: best,
        reverse,
        ..base.clone()
    };
    assert_eq!(generations_run(with(None, None, false), five), 10);
    assert_eq!(generations_run(with(Some(4.0), None, false), five), 1);
    assert_eq!(generations_run(with(Some(6.0), None, false), five), 10);
    assert_eq!(generations_run(with(Some(6.0), None, true), five), 1);
    assert_eq!(generations_run(with(Some(4.0), None, true), five), 10);
    assert_eq!(generations_run(with(None, Some(5.0), false), five), 1);
    assert_eq!(generations_run(with(None, Some(5.5), false), five), 10);
    assert_eq!(generations_run(with(None, Some(4.5), true), five), 10);
    // target_best uses the best, not the mean: one individual above the target is enough.
    let first_high = |x: &[f64]| if x[0] > 0.0 { 10.0 } else { 0.0 };
    assert_eq!(generations_run(with(None, Some(9.0), false), first_high), 1);
    assert!(generations_run(with(Some(9.0), None, false), first_high) > 1);
}

#[test]
fn the_population_shrinks_from_200_to_50() {
    let mut evo = Evolution::new(
        config(PopulationSize::Shrinking { max: 200, min: 50 }, 4),
        genes(2),
        4,
    );
    let mut sizes = vec![];
    while !evo.finished() {
        sizes.push(evo.population().len());
        assert_eq!(evo.fitness().len(), evo.population().len());
        evaluate_all(&mut evo, sphere);
        evo.advance().unwrap();
    }
    assert_eq!(sizes, vec![200, 150, 100, 50]);
}

#[test]
fn elitism_keeps_the_best_unchanged_with_its_fitness() {
    for reverse in [false, true] {
        let mut cfg = config(PopulationSize::Fixed(10), 10);
        cfg.elitism = 2;
        cfg.reverse = reverse;
        cfg.mutation.p = Probability(1.0);
        cfg.crossover.p = 1.0;
        let mut evo = Evolution::new(cfg, genes(3), 6);
        for _ in 0..5 {
            evaluate_all(&mut evo, sphere);
            let mut ranked: Vec<(f64, Vec<f64>)> = evo
                .population()
                .iter()
                .map(|x| (sphere(x), x.clone()))
                .collect();
            ranked.sort_by(|a, b| {
                if reverse {
                    a.0.total_cmp(&b.0)
                } else {
                    b.0.total_cmp(&a.0)
                }
            });
            evo.advance().unwrap();
            for (k, (fit, x)) in ranked[..2].iter().enumerate() {
                assert_eq!(
                    &evo.population()[k],
                    x,
                    "elite {k} changed (reverse {reverse})"
                );
                assert_eq!(evo.fitness()[k], Some(*fit));
            }
            assert_eq!(individuals(evo.missing()), (2..10).collect::<Vec<_>>());
            // With p_m = 1 nothing else survives unchanged.
            assert!(evo.population()[2..]
                .iter()
                .all(|x| ranked.iter().all(|(_, y)| x != y)));
        }
    }
}

#[test]
fn best_is_the_best_seen_over_the_run_in_the_job_direction() {
    for reverse in [false, true] {
        let mut cfg = config(PopulationSize::Fixed(8), 6);
        cfg.reverse = reverse;
        let mut evo = Evolution::new(cfg, genes(2), 10);
        assert!(evo.best().is_none());
        let mut seen: Vec<(Vec<f64>, f64)> = vec![];
        while !evo.finished() {
            evaluate_all(&mut evo, sphere);
            seen.extend(evo.population().iter().map(|x| (x.clone(), sphere(x))));
            let stats = evo.advance().unwrap();
            let (_, best) = evo.best().unwrap();
            assert!(!better(stats.best, best, reverse));
        }
        let pick = |a: f64, b: f64| if reverse { a.min(b) } else { a.max(b) };
        let expected = seen.iter().map(|s| s.1).reduce(pick).unwrap();
        let (x, f) = evo.best().unwrap();
        assert_eq!(f, expected);
        assert_eq!(sphere(x), f);
        let champion = evo.champion().expect("a champion once a generation closed");
        assert_eq!((&champion.genome[..], champion.fitness), (x, f));
    }
}

#[test]
fn the_configured_selection_picks_the_parents() {
    // Copies only, no mutation: the next generation is the selected parents. Individual 0
    // has fitness 400, the 39 others 1: the wheel picks it with P = 400/439 ≈ 0.91, a
    // tournament of 2 only when it is drawn, P = 1 − C(39,2)/C(40,2) = 0.05.
    let copies_of_the_best = |selection| {
        let mut cfg = config(PopulationSize::Fixed(40), 3);
        (cfg.selection, cfg.crossover.p, cfg.mutation.p) = (selection, 0.0, Probability(0.0));
        let mut evo = Evolution::new(cfg, genes(2), 5);
        let best = evo.population()[0].clone();
        evaluate(
            &mut evo,
            0..40,
            |x| if *x == best[..] { 400.0 } else { 1.0 },
        );
        evo.advance().unwrap();
        evo.population().iter().filter(|x| **x == best).count()
    };
    let (roulette, tournament) = (
        copies_of_the_best(Selection::Roulette),
        copies_of_the_best(Selection::Tournament),
    );
    assert!(
        roulette >= 30 && tournament <= 8,
        "{roulette}, {tournament}"
    );
}

#[test]
fn evolution_improves_a_sphere() {
    for selection in [Selection::Roulette, Selection::Tournament] {
        let cfg = GaConfig {
            selection,
            ..config(PopulationSize::Fixed(30), 30)
        };
        let mut evo = Evolution::new(cfg, genes(4), 11);
        let mut means = vec![];
        while !evo.finished() {
            evaluate_all(&mut evo, sphere);
            means.push(evo.advance().unwrap().mean);
        }
        let (first, last) = (means[0], *means.last().unwrap());
        assert!(last > first / 10.0, "{selection:?}: mean {first} -> {last}");
    }
}

const T: bool = true;
const F: bool = false;

/// Phase "a" evolving `first` for `a` generations, then phase "b" evolving `second` for `b`,
/// freezing `freeze` at its start.
fn two_phases(a: u32, b: u32, first: &[bool], second: &[bool], freeze: &[bool]) -> Vec<GenePhase> {
    vec![
        GenePhase {
            name: "a".into(),
            generations: a,
            evolving: first.to_vec(),
            freeze: vec![false; first.len()],
            draw: vec![false; first.len()],
        },
        GenePhase {
            name: "b".into(),
            generations: b,
            evolving: second.to_vec(),
            freeze: freeze.to_vec(),
            draw: vec![false; second.len()],
        },
    ]
}

#[test]
fn draw_genes_start_afresh_at_their_phase() {
    // Phase a evolves genes 0-1 with a converging selection; phase b draws genes 2-3 afresh.
    let mut phases = two_phases(4, 4, &[T, T, F, F], &[T, T, T, T], &[F; 4]);
    phases[1].draw = vec![F, F, T, T];
    let run = |phases: Vec<GenePhase>| {
        let mut evo = Evolution::try_with_phases(busy(10, 8), genes(4), phases, 21).unwrap();
        let tails0 = slice_bits(&evo, 2..4);
        while evo.phase() == 0 {
            evaluate_all(&mut evo, sphere);
            evo.advance().unwrap();
        }
        (tails0, slice_bits(&evo, 2..4), evo.population().to_vec())
    };
    let (tails0, tails, population) = run(phases.clone());
    // Until phase b each tail is one of generation 0's (see the test above); drawn afresh,
    // none is.
    assert!(tails.iter().all(|t| !tails0.contains(t)), "{tails:?}");
    let init = genes(4)[2].init;
    for x in &population {
        assert!(x[2..].iter().all(|v| (init.lo..=init.hi).contains(v)));
    }
    // Ten fresh draws, not one value copied ten times.
    let mut distinct = tails.clone();
    distinct.sort();
    distinct.dedup();
    assert_eq!(distinct.len(), 10);
    // The same seed draws the same values.
    assert_eq!(run(phases).1, tails);
}

/// A configuration under which every evolving gene changes often: p_c = 1, p_m = 0.5.
fn busy(n: usize, generations: u32) -> GaConfig {
    let mut cfg = config(PopulationSize::Fixed(n), generations);
    cfg.crossover.p = 1.0;
    cfg.mutation.p = Probability(0.5);
    cfg
}

/// Genes `range` of every individual, as exact bits.
fn slice_bits(evo: &Evolution, range: std::ops::Range<usize>) -> Vec<Vec<u64>> {
    evo.population()
        .iter()
        .map(|x| x[range.clone()].iter().map(|v| v.to_bits()).collect())
        .collect()
}

#[test]
fn genes_outside_the_phase_never_change_until_their_phase() {
    let phases = two_phases(4, 4, &[T, T, F, F], &[T, T, T, T], &[F; 4]);
    let mut evo = Evolution::try_with_phases(busy(10, 8), genes(4), phases, 21).unwrap();
    let (heads0, tails0) = (slice_bits(&evo, 0..2), slice_bits(&evo, 2..4));
    let mut heads_moved = false;
    while evo.phase() == 0 {
        // Each individual carries the untouched tail of some individual of generation 0.
        for tail in slice_bits(&evo, 2..4) {
            assert!(
                tails0.contains(&tail),
                "gen {}: tail {tail:?} is new",
                evo.generation()
            );
        }
        heads_moved |= slice_bits(&evo, 0..2).iter().any(|h| !heads0.contains(h));
        evaluate_all(&mut evo, sphere);
        evo.advance().unwrap();
    }
    assert!(heads_moved, "the evolving genes never changed");
    assert_eq!(evo.generation(), 4);
    while !evo.finished() {
        evaluate_all(&mut evo, sphere);
        evo.advance().unwrap();
    }
    assert!(
        slice_bits(&evo, 2..4).iter().any(|t| !tails0.contains(t)),
        "the tail did not evolve in its phase"
    );
}

#[test]
fn a_freeze_boundary_sets_the_phase_best_in_everyone_and_holds_it() {
    let phases = two_phases(3, 4, &[T, T, F, F], &[F, F, T, T], &[T, T, F, F]);
    let mut cfg = busy(10, 7);
    cfg.elitism = 1;
    let mut evo = Evolution::try_with_phases(cfg, genes(4), phases, 22).unwrap();
    // Phase b scores with another formula, lower than phase a's everywhere.
    let phase_b = |x: &[f64]| sphere(x) - 10.0;
    let mut best: Option<(Vec<f64>, f64)> = None;
    while evo.phase() == 0 {
        evaluate_all(&mut evo, sphere);
        for x in evo.population() {
            if best.as_ref().is_none_or(|(_, f)| sphere(x) > *f) {
                best = Some((x.clone(), sphere(x)));
            }
        }
        evo.advance().unwrap();
    }
    let (best, _) = best.unwrap();
    assert!(
        evo.best().is_none(),
        "the best starts afresh in a new phase"
    );
    let frozen: Vec<f64> = best[..2].to_vec();
    assert!(evo.population().iter().all(|x| x[..2] == frozen[..]));
    // Everyone, the elite too, is evaluated in the new phase.
    assert_eq!(individuals(evo.missing()), (0..10).collect::<Vec<_>>());
    let tails = slice_bits(&evo, 2..4);
    let mut first = true;
    while !evo.finished() {
        evaluate_all(&mut evo, phase_b);
        let generation_best = evo
            .population()
            .iter()
            .map(|x| phase_b(x))
            .fold(f64::MIN, f64::max);
        evo.advance().unwrap();
        if first {
            assert_eq!(evo.best().unwrap().1, generation_best);
            first = false;
        }
        if !evo.finished() {
            assert!(evo.population().iter().all(|x| x[..2] == frozen[..]));
        }
    }
    assert_ne!(
        slice_bits(&evo, 2..4),
        tails,
        "phase b's genes did not evolve"
    );
}

#[test]
fn with_evolve_earlier_genes_keep_evolving() {
    let phases = two_phases(3, 4, &[T, T, F, F], &[T, T, T, T], &[F; 4]);
    let mut evo = Evolution::try_with_phases(busy(10, 7), genes(4), phases, 22).unwrap();
    while evo.phase() == 0 {
        evaluate_all(&mut evo, sphere);
        evo.advance().unwrap();
    }
    let mut heads = slice_bits(&evo, 0..2);
    let mut changes = 0;
    while !evo.finished() {
        evaluate_all(&mut evo, sphere);
        evo.advance().unwrap();
        let now = slice_bits(&evo, 0..2);
        changes += usize::from(now != heads);
        heads = now;
    }
    assert_eq!(
        changes, 3,
        "phase a's genes must change in every generation of phase b"
    );
}

#[test]
fn elites_are_evaluated_again_at_a_boundary_only() {
    let phases = two_phases(3, 3, &[T, T], &[T, T], &[F, F]);
    let mut cfg = busy(8, 6);
    cfg.elitism = 2;
    let mut evo = Evolution::try_with_phases(cfg, genes(2), phases, 23).unwrap();
    let mut missing = vec![];
    while !evo.finished() {
        missing.push(individuals(evo.missing()).len());
        evaluate_all(&mut evo, sphere);
        evo.advance().unwrap();
    }
    assert_eq!(missing, [8, 6, 6, 8, 6, 6]);
}

fn std_of(xs: impl Iterator<Item = f64> + Clone) -> f64 {
    let n = xs.clone().count() as f64;
    let mean = xs.clone().sum::<f64>() / n;
    (xs.map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt()
}

#[test]
fn each_phase_starts_with_wide_mutation_steps() {
    // Copies only (p_c = 0), every gene mutated: the spread of a gene across the population
    // follows Δ's step size, which shrinks to nearly 0 by the end of phase a and is wide
    // again in the first generation of phase b (g' = 0).
    let phases = two_phases(10, 10, &[T, T], &[T, T], &[F, F]);
    let mut cfg = config(PopulationSize::Fixed(20), 20);
    cfg.crossover.p = 0.0;
    cfg.mutation.p = Probability(1.0);
    let mut evo = Evolution::try_with_phases(cfg, genes(2), phases, 24).unwrap();
    let mut spread = vec![];
    while !evo.finished() {
        spread.push(std_of(evo.population().iter().map(|x| x[0])));
        evaluate_all(&mut evo, sphere);
        evo.advance().unwrap();
    }
    assert!(
        spread[10] > 0.5 && spread[10] > 3.0 * spread[9],
        "spread of gene 0 per generation: {spread:?}"
    );
}

#[test]
fn a_phased_run_checkpointed_before_a_freeze_boundary_continues_identically() {
    let phases = two_phases(3, 3, &[T, T, F], &[F, T, T], &[T, F, F]);
    let mut cfg = busy(8, 6);
    cfg.elitism = 1;
    let mut a = Evolution::try_with_phases(cfg, genes(3), phases, 25).unwrap();
    for _ in 0..2 {
        evaluate_all(&mut a, sphere);
        a.advance().unwrap();
    }
    // Half of the last generation of phase a is evaluated when the state is saved.
    for i in individuals(a.missing()).into_iter().take(4) {
        let f = sphere(&a.population()[i]);
        a.record(i, 0, f).unwrap();
    }
    let opts = bincode::config::standard();
    let bytes = bincode::serde::encode_to_vec(&a, opts).unwrap();
    let (mut b, _): (Evolution, usize) = bincode::serde::decode_from_slice(&bytes, opts).unwrap();
    assert_eq!((b.generation(), b.phase()), (2, 0));
    while !a.finished() {
        evaluate_all(&mut a, sphere);
        evaluate_all(&mut b, sphere);
        assert_eq!(a.advance().unwrap(), b.advance().unwrap());
        assert_eq!(bits(&a), bits(&b));
        assert_eq!(a.phase(), b.phase());
    }
    assert!(b.finished());
    assert_eq!(a.best(), b.best());
}

#[test]
fn phases_that_do_not_fit_are_refused() {
    let cfg = config(PopulationSize::Fixed(4), 6);
    let short = two_phases(3, 3, &[T], &[T, T], &[F, F]);
    let err = Evolution::try_with_phases(cfg.clone(), genes(2), short, 1).unwrap_err();
    assert_eq!(
        err,
        GaError::PhaseMask {
            phase: "a".into(),
            len: 1,
            genes: 2
        }
    );
    let long = two_phases(3, 4, &[T, T], &[T, T], &[F, F]);
    let err = Evolution::try_with_phases(cfg.clone(), genes(2), long, 1).unwrap_err();
    assert!(
        err.to_string().contains("ga.generations (6); found [3, 4]"),
        "{err}"
    );
    let empty = two_phases(6, 0, &[T, T], &[T, T], &[F, F]);
    assert!(Evolution::try_with_phases(cfg.clone(), genes(2), empty, 1).is_err());
    assert!(Evolution::try_with_phases(cfg, genes(2), vec![], 1).is_err());
}

#[test]
fn targets_end_the_run_only_in_its_last_phase() {
    let mut cfg = config(PopulationSize::Fixed(4), 6);
    cfg.target_best = Some(5.0);
    let phases = two_phases(3, 3, &[T, T], &[T, T], &[F, F]);
    let mut evo = Evolution::try_with_phases(cfg, genes(2), phases, 26).unwrap();
    let mut closed = 0;
    while !evo.finished() {
        evaluate_all(&mut evo, |_| 5.0);
        evo.advance().unwrap();
        closed += 1;
    }
    assert_eq!(
        closed, 4,
        "phase a runs its 3 generations, phase b stops at its first"
    );
}

fn with_trials(count: u32, reduce: Reduce, vary: Vary, elitism: usize) -> Evolution {
    let mut cfg = config(PopulationSize::Fixed(4), 5);
    cfg.elitism = elitism;
    let plan = TrialPlan {
        count,
        reduce,
        vary,
    };
    Evolution::new(cfg, genes(2), 11).with_trials(plan)
}

#[test]
fn an_individuals_fitness_is_the_reduction_of_its_trials_once_all_are_in() {
    let mut evo = with_trials(3, Reduce::Min, Vary::EachEvaluation, 0);
    assert_eq!(evo.trial_count(), 3);
    assert_eq!(evo.missing().len(), 12);
    assert_eq!(&evo.missing()[..4], &[(0, 0), (0, 1), (0, 2), (1, 0)]);
    evo.record(0, 2, 5.0).unwrap();
    evo.record(0, 0, 3.0).unwrap();
    assert_eq!(evo.fitness()[0], None, "a trial is still missing");
    assert_eq!(evo.trial_fitness(0), &[Some(3.0), None, Some(5.0)]);
    evo.record(0, 1, 4.0).unwrap();
    assert_eq!(evo.fitness()[0], Some(3.0), "the lowest of the three");
    assert_eq!(evo.evaluations(), 3, "every trial is an evaluation");
    let again = evo.record(0, 1, 9.0).unwrap_err();
    assert!(
        matches!(again, GaError::AlreadyRecorded { trial: 1, .. }),
        "{again}"
    );
    let e = evo.record(1, 3, 1.0).unwrap_err();
    assert_eq!(
        e,
        GaError::NoSuchTrial {
            index: 1,
            trial: 3,
            count: 3
        }
    );
    let mut mean = with_trials(3, Reduce::Mean, Vary::EachEvaluation, 0);
    for (t, f) in [1.0, 2.0, 6.0].into_iter().enumerate() {
        mean.record(2, t as u32, f).unwrap();
    }
    assert_eq!(mean.fitness()[2], Some(3.0));
}

#[test]
fn trials_have_their_own_seeds_and_a_run_without_keeps_the_old_ones() {
    let evo = with_trials(3, Reduce::Mean, Vary::EachEvaluation, 0);
    let plain = Evolution::new(config(PopulationSize::Fixed(4), 5), genes(2), 11);
    let seeds: Vec<u64> = (0..3).map(|t| evo.eval_seed(1, t)).collect();
    assert!(seeds[0] != seeds[1] && seeds[1] != seeds[2]);
    assert!(!seeds.contains(&plain.eval_seed(1, 0)));
    let shared = with_trials(3, Reduce::Mean, Vary::EachGeneration, 0);
    assert_eq!(shared.eval_seed(0, 2), shared.eval_seed(3, 2));
}

/// Runs `evo` to its end with made-up fitness per trial (the trial's seed's low bits), and
/// returns every generation's stats.
fn run_trials(mut evo: Evolution, reverse_order: bool) -> Vec<GenerationStats> {
    let mut out = Vec::new();
    while !evo.finished() {
        let mut order = evo.missing();
        if reverse_order {
            order.reverse();
        }
        for (i, t) in order {
            let f = sphere(&evo.population()[i]) + (evo.eval_seed(i, t) % 1000) as f64;
            evo.record(i, t, f).unwrap();
        }
        out.push(evo.advance().unwrap());
    }
    out
}

#[test]
fn a_run_in_trials_is_the_same_whatever_the_record_order() {
    let a = run_trials(
        with_trials(3, Reduce::Median, Vary::EachEvaluation, 1),
        false,
    );
    let b = run_trials(
        with_trials(3, Reduce::Median, Vary::EachEvaluation, 1),
        true,
    );
    assert_eq!(a, b);
    assert_eq!(
        a.last().unwrap().evaluations,
        5 * 4 * 3,
        "elites evaluated again"
    );
}

#[test]
fn elites_are_evaluated_again_on_new_conditions_unless_they_never_vary() {
    for (vary, missing) in [
        (Vary::EachEvaluation, 12),
        (Vary::EachGeneration, 12),
        (Vary::Never, 9),
    ] {
        let mut evo = with_trials(3, Reduce::Mean, vary, 1);
        evaluate_trials(&mut evo);
        evo.advance().unwrap();
        assert_eq!(evo.missing().len(), missing, "{vary:?}");
    }
}

fn evaluate_trials(evo: &mut Evolution) {
    for (i, t) in evo.missing() {
        evo.record(i, t, (i * 10 + t as usize) as f64).unwrap();
    }
}

#[test]
fn the_champion_keeps_its_trials_and_their_seeds() {
    let mut evo = with_trials(2, Reduce::Mean, Vary::EachEvaluation, 0);
    evaluate_trials(&mut evo);
    let seeds = [evo.eval_seed(3, 0), evo.eval_seed(3, 1)];
    evo.advance().unwrap();
    let c = evo.champion().unwrap();
    assert_eq!((c.index, c.fitness), (3, 30.5));
    assert_eq!(c.trials, [30.0, 31.0]);
    assert_eq!(c.trial_seeds, seeds);
    assert_eq!(c.seed, seeds[0]);
    let mut plain = Evolution::new(config(PopulationSize::Fixed(4), 5), genes(2), 11);
    evaluate_trials(&mut plain);
    plain.advance().unwrap();
    assert!(plain.champion().unwrap().trials.is_empty());
}
