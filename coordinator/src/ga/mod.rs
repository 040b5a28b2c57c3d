//! The sans-IO genetic algorithm (§4.2, §4.7): `Evolution` owns the population, its fitness slots and the seeded rng.
//!
//! A caller asks for [`Evolution::population`], evaluates individuals however it likes (in any
//! order, any number of times), [`Evolution::record`]s the first fitness of each, and calls
//! [`Evolution::advance`] once the generation is complete. Everything random comes from one
//! `ChaCha8Rng` used only in [`Evolution::new`] and [`Evolution::advance`], so a seed gives the same
//! run bit for bit whatever order the records arrive in.
//!
//! Generation g breeds generation g + 1 with α(g) and Δ(g, ·) (g_max = `config.generations`).
//! Elites are copied unchanged *with their fitness*, so they are not evaluated again.
//!
//! Phases ([`GenePhase`], §5.4.5, §6.5): a run is a sequence of phases, each with the genes it evolves.
//! A job without phases is one phase of every gene over the whole run, and the rules below then
//! change nothing. Crossover and mutation touch only the evolving genes of the phase of the child's
//! generation; a child takes the others unchanged from its own parent (the first child of a pair
//! from the first parent). α and Δ use the generation *within that phase* and the phase's length
//! as g_max, so each phase starts with wide steps: generation g breeds g + 1 with
//! g' = g − start(phase of g + 1), 0 when g + 1 opens a phase. At a boundary every individual,
//! elites too, must be evaluated again (the phase's network and formula change), the phase's
//! `freeze` genes are set in every individual to the best individual *of the phase that ended*
//! (the best over all its generations, ties to the earliest), its `draw` genes are drawn afresh in
//! every individual, uniform in their initialisation intervals (after the children are bred, in
//! individual then gene order), and [`Evolution::best`] starts
//! afresh: fitness of different phases is not comparable. Population sizing stays over the whole
//! run; `target_mean`/`target_best` end the run only in its last phase.

pub mod champion;
pub mod crossover;
pub mod init;
pub mod mutation;
pub mod selection;
pub mod stats;

pub use champion::Champion;
pub use stats::GenerationStats;

use protocol::job::{GaConfig, Selection};
use protocol::{GeneDef, GenePhase};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use selection::{better, Roulette};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GaError {
    #[error("invalid GA configuration: {0}")]
    Config(String),
    #[error("individual {index} is out of range: generation {generation} has {len} individuals")]
    OutOfRange {
        index: usize,
        len: usize,
        generation: u32,
    },
    #[error(
        "individual {index} of generation {generation}: fitness {fitness} is not a finite number"
    )]
    NonFinite {
        index: usize,
        generation: u32,
        fitness: f64,
    },
    #[error("individual {index} of generation {generation} already has fitness {kept}; {ignored} ignored")]
    AlreadyRecorded {
        index: usize,
        generation: u32,
        kept: f64,
        ignored: f64,
    },
    #[error(
        "generation {generation} is incomplete: {missing} of {len} individuals have no fitness"
    )]
    Incomplete {
        generation: u32,
        missing: usize,
        len: usize,
    },
    #[error("the run finished at generation {generation}")]
    Finished { generation: u32 },
    #[error("phase `{phase}` has gene masks of {len} genes, the layout has {genes}")]
    PhaseMask {
        phase: String,
        len: usize,
        genes: usize,
    },
    #[error("phases must each last at least 1 generation and add up to ga.generations ({generations}); found {lengths:?}")]
    PhaseGenerations { lengths: Vec<u32>, generations: u32 },
}

/// A GA run in progress; serializable so it can be checkpointed.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Evolution {
    #[serde(with = "config_as_toml")]
    config: GaConfig,
    genes: Vec<GeneDef>,
    /// At least one; their generations add up to `config.generations`.
    phases: Vec<GenePhase>,
    seed: u64,
    generation: u32,
    population: Vec<Vec<f64>>,
    fitness: Vec<Option<f64>>,
    rng: ChaCha8Rng,
    evaluations: u64,
    /// The best individual of the phase of the last closed generation (the one place the
    /// run's best so far is kept).
    champion: Option<Champion>,
    finished: bool,
}

impl Evolution {
    /// Builds generation 0.
    ///
    /// # Panics
    /// If `config` or `genes` are invalid (see [`Evolution::try_new`]).
    pub fn new(config: GaConfig, genes: Vec<GeneDef>, seed: u64) -> Evolution {
        Self::try_new(config, genes, seed).unwrap_or_else(|e| panic!("{e}"))
    }

    /// Builds generation 0, refusing a config that fails `GaConfig::validate` or a gene whose
    /// initialisation interval is not inside its feasible interval.
    pub fn try_new(config: GaConfig, genes: Vec<GeneDef>, seed: u64) -> Result<Evolution, GaError> {
        let whole = GenePhase::whole_run(genes.len(), config.generations);
        Self::try_with_phases(config, genes, vec![whole], seed)
    }

    /// [`Evolution::try_new`] for a run in `phases` (see the module doc), refusing phases whose
    /// masks do not fit `genes` or whose lengths do not add up to `config.generations`.
    pub fn try_with_phases(
        config: GaConfig,
        genes: Vec<GeneDef>,
        phases: Vec<GenePhase>,
        seed: u64,
    ) -> Result<Evolution, GaError> {
        config.validate().map_err(GaError::Config)?;
        let mask_lengths = |p: &GenePhase| [p.evolving.len(), p.freeze.len(), p.draw.len()];
        if let Some(p) = phases
            .iter()
            .find(|p| mask_lengths(p).iter().any(|&l| l != genes.len()))
        {
            let len = mask_lengths(p).into_iter().find(|&l| l != genes.len());
            return Err(GaError::PhaseMask {
                phase: p.name.clone(),
                len: len.unwrap_or_default(),
                genes: genes.len(),
            });
        }
        let lengths: Vec<u32> = phases.iter().map(|p| p.generations).collect();
        let sum: u64 = lengths.iter().map(|&g| u64::from(g)).sum();
        if lengths.is_empty() || lengths.contains(&0) || sum != u64::from(config.generations) {
            return Err(GaError::PhaseGenerations {
                lengths,
                generations: config.generations,
            });
        }
        if let Some(g) = genes
            .iter()
            .find(|g| !g.feasible.contains_interval(&g.init))
        {
            return Err(GaError::Config(format!(
                "gene {}: initialisation interval [{}, {}] is not inside the feasible interval [{}, {}]",
                g.name, g.init.lo, g.init.hi, g.feasible.lo, g.feasible.hi
            )));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let n = config.population.at(0, config.generations);
        let population = init::population(config.init, &genes, n, config.min_distance, &mut rng);
        Ok(Evolution {
            fitness: vec![None; n],
            config,
            genes,
            phases,
            seed,
            generation: 0,
            population,
            rng,
            evaluations: 0,
            champion: None,
            finished: false,
        })
    }

    pub fn config(&self) -> &GaConfig {
        &self.config
    }

    /// The current generation, 0-based.
    pub fn generation(&self) -> u32 {
        self.generation
    }

    /// The phase of the current generation (index into the job's phases).
    pub fn phase(&self) -> usize {
        self.phase_of(self.generation).0
    }

    /// The phase generation `generation` belongs to, and that phase's first generation.
    fn phase_of(&self, generation: u32) -> (usize, u32) {
        let mut start = 0;
        for (i, p) in self.phases.iter().enumerate() {
            if generation < start + p.generations || i + 1 == self.phases.len() {
                return (i, start);
            }
            start += p.generations;
        }
        unreachable!("a run has at least one phase")
    }

    pub fn population(&self) -> &[Vec<f64>] {
        &self.population
    }

    /// Fitness values recorded so far in the current generation.
    pub fn recorded(&self) -> usize {
        self.fitness.iter().filter(|f| f.is_some()).count()
    }

    /// Evaluations recorded so far over the run.
    pub fn evaluations(&self) -> u64 {
        self.evaluations
    }

    /// The seed for evaluating individual `index` of the current generation: a hash of
    /// (run seed, generation, index), independent of the GA's rng.
    pub fn eval_seed(&self, index: usize) -> u64 {
        let h = splitmix64(self.seed);
        let h = splitmix64(h ^ u64::from(self.generation));
        splitmix64(h ^ index as u64)
    }

    /// Records the fitness of individual `index`; the first record wins.
    pub fn record(&mut self, index: usize, fitness: f64) -> Result<(), GaError> {
        let generation = self.generation;
        let len = self.population.len();
        let slot = self.fitness.get_mut(index).ok_or(GaError::OutOfRange {
            index,
            len,
            generation,
        })?;
        if !fitness.is_finite() {
            return Err(GaError::NonFinite {
                index,
                generation,
                fitness,
            });
        }
        if let Some(kept) = *slot {
            return Err(GaError::AlreadyRecorded {
                index,
                generation,
                kept,
                ignored: fitness,
            });
        }
        *slot = Some(fitness);
        self.evaluations += 1;
        Ok(())
    }

    /// Indices of the current generation still without fitness, ascending.
    pub fn missing(&self) -> Vec<usize> {
        (0..self.fitness.len())
            .filter(|&i| self.fitness[i].is_none())
            .collect()
    }

    pub fn is_complete(&self) -> bool {
        self.fitness.iter().all(Option::is_some)
    }

    pub fn fitness(&self) -> &[Option<f64>] {
        &self.fitness
    }

    /// Closes the complete current generation: returns its stats, then, unless the run is
    /// finished (generation budget, `target_mean` or `target_best` reached, direction-aware),
    /// breeds the next generation.
    pub fn advance(&mut self) -> Result<GenerationStats, GaError> {
        let generation = self.generation;
        if self.finished {
            return Err(GaError::Finished { generation });
        }
        let fitness: Vec<f64> = self.fitness.iter().flatten().copied().collect();
        if fitness.len() < self.population.len() {
            let len = self.population.len();
            return Err(GaError::Incomplete {
                generation,
                missing: len - fitness.len(),
                len,
            });
        }
        let reverse = self.config.reverse;
        let stats = GenerationStats::of(generation, self.evaluations, &fitness, reverse);
        self.crown(&fitness);
        let reached =
            |target: Option<f64>, value: f64| target.is_some_and(|t| !better(t, value, reverse));
        let last_phase = self.phase_of(generation).0 + 1 == self.phases.len();
        self.finished = generation + 1 >= self.config.generations
            || last_phase
                && (reached(self.config.target_mean, stats.mean)
                    || reached(self.config.target_best, stats.best));
        if !self.finished {
            self.breed(&fitness);
        }
        Ok(stats)
    }

    /// Replaces the population with generation g + 1: elites, then mutated children of selected
    /// pairs; at a phase boundary, frozen genes set to the ending phase's best (module doc).
    fn breed(&mut self, fitness: &[f64]) {
        let (g, g_max, reverse) = (
            self.generation,
            self.config.generations,
            self.config.reverse,
        );
        let n = self.config.population.at(g + 1, g_max);
        let (phase, start) = self.phase_of(g + 1);
        let boundary = start == g + 1;
        // α and Δ run over the phase: g' = 0 in its first generation.
        let (g_in, g_len) = (g.saturating_sub(start), self.phases[phase].generations);
        let evolving = &self.phases[phase].evolving;
        let mut ranked: Vec<usize> = (0..fitness.len()).collect();
        ranked.sort_by(|&a, &b| {
            let order = fitness[a].total_cmp(&fitness[b]);
            if reverse {
                order
            } else {
                order.reverse()
            }
        });
        let elites = &ranked[..self.config.elitism.min(n).min(ranked.len())];
        let mut next: Vec<Vec<f64>> = elites.iter().map(|&i| self.population[i].clone()).collect();
        // Across a boundary elites are evaluated again: the network and formula change.
        let mut next_fitness: Vec<Option<f64>> = elites
            .iter()
            .map(|&i| (!boundary).then_some(fitness[i]))
            .collect();
        let wheel =
            (self.config.selection == Selection::Roulette).then(|| Roulette::new(fitness, reverse));
        let rng = &mut self.rng;
        let parent = |rng: &mut ChaCha8Rng| match &wheel {
            Some(wheel) => wheel.spin(rng),
            None => selection::tournament(fitness, self.config.tournament_size, reverse, rng),
        };
        while next.len() < n {
            let (p1, p2) = (parent(rng), parent(rng));
            let (p1, p2) = (&self.population[p1], &self.population[p2]);
            let children = crossover::pair(
                &self.genes,
                p1,
                p2,
                &self.config.crossover,
                g_in,
                g_len,
                rng,
            );
            for (mut child, parent) in children.into_iter().zip([p1, p2]) {
                if next.len() < n {
                    mutation::mutate(
                        &self.genes,
                        &mut child,
                        &self.config.mutation,
                        g_in,
                        g_len,
                        rng,
                    );
                    for ((x, &p), _) in child
                        .iter_mut()
                        .zip(parent)
                        .zip(evolving)
                        .filter(|(_, &e)| !e)
                    {
                        *x = p;
                    }
                    next.push(child);
                    next_fitness.push(None);
                }
            }
        }
        if boundary {
            self.enter_phase(phase, &mut next);
        }
        self.population = next;
        self.fitness = next_fitness;
        self.generation += 1;
    }

    /// At the start of phase `phase`: its frozen genes set to the ending phase's best in every
    /// individual of `next`, its drawn genes drawn afresh in their initialisation intervals.
    fn enter_phase(&mut self, phase: usize, next: &mut [Vec<f64>]) {
        let GenePhase { freeze, draw, .. } = &self.phases[phase];
        let best = self.champion_genome();
        for x in next {
            for ((v, &b), _) in x.iter_mut().zip(&best).zip(freeze).filter(|(_, &f)| f) {
                *v = b;
            }
            for ((v, g), _) in x.iter_mut().zip(&self.genes).zip(draw).filter(|(_, &d)| d) {
                *v = self.rng.random_range(g.init.lo..=g.init.hi);
            }
        }
    }

    /// Takes the closing generation's best into the champion if it is strictly better (ties
    /// to the earliest), or if the champion is of an earlier phase (another formula: its
    /// fitness is not comparable). Elites carry the fitness they had, so they never beat the
    /// champion they were compared with before.
    fn crown(&mut self, fitness: &[f64]) {
        let reverse = self.config.reverse;
        let phase = self.phase_of(self.generation).0 as u32;
        for (index, &f) in fitness.iter().enumerate() {
            let wins = self
                .champion
                .as_ref()
                .is_none_or(|c| c.phase != phase || better(f, c.fitness, reverse));
            if wins {
                self.champion = Some(Champion {
                    phase,
                    generation: self.generation,
                    index,
                    seed: self.eval_seed(index),
                    fitness: f,
                    genome: self.population[index].clone(),
                });
            }
        }
    }

    fn champion_genome(&self) -> Vec<f64> {
        let champion = self.champion.as_ref();
        champion
            .expect("a closed generation has a champion")
            .genome
            .clone()
    }

    /// The best individual of the phase of the last closed generation: what `best.toml` holds
    /// and a run reports. `None` until the first generation is closed.
    pub fn champion(&self) -> Option<&Champion> {
        self.champion.as_ref()
    }

    /// True once `advance` has closed the last generation of the run.
    pub fn finished(&self) -> bool {
        self.finished
    }

    /// The best individual of all closed generations of the current phase and its fitness
    /// (lowest when `config.reverse`); ties go to the earliest. `None` until the phase's first
    /// generation is closed.
    pub fn best(&self) -> Option<(&[f64], f64)> {
        self.champion
            .as_ref()
            .filter(|c| c.phase as usize == self.phase())
            .map(|c| (c.genome.as_slice(), c.fitness))
    }
}

fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// `GaConfig` goes into checkpoints as its TOML text: its job-file form (an untagged population
/// size, `alpha` shorthands) needs a self-describing format, and bincode is not one.
mod config_as_toml {
    use protocol::job::GaConfig;
    use serde::{de::Error as _, ser::Error as _, Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(config: &GaConfig, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&toml::to_string(config).map_err(S::Error::custom)?)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<GaConfig, D::Error> {
        toml::from_str(&String::deserialize(d)?).map_err(D::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::gene::GeneKind;
    use protocol::job::{Crossover, Initialisation, Mutation, PopulationSize, Probability};
    use protocol::Interval;

    fn config(population: PopulationSize, generations: u32) -> GaConfig {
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

    fn genes(n: usize) -> Vec<GeneDef> {
        (0..n)
            .map(|i| GeneDef {
                name: format!("g{i}"),
                init: Interval { lo: -1.0, hi: 1.0 },
                feasible: Interval { lo: -2.0, hi: 2.0 },
                kind: GeneKind::Real,
            })
            .collect()
    }

    fn sphere(x: &[f64]) -> f64 {
        -x.iter().map(|v| (v - 0.3).powi(2)).sum::<f64>()
    }

    /// Records `f` for every missing individual, in the given order of indices.
    fn evaluate(
        evo: &mut Evolution,
        order: impl Iterator<Item = usize>,
        f: impl Fn(&[f64]) -> f64,
    ) {
        for i in order {
            let fit = f(&evo.population()[i]);
            evo.record(i, fit).unwrap();
        }
    }

    fn evaluate_all(evo: &mut Evolution, f: impl Fn(&[f64]) -> f64) {
        let missing = evo.missing();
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
                evo.record(0, bad),
                Err(GaError::NonFinite { index: 0, .. })
            ));
        }
        assert_eq!(
            evo.record(4, 1.0),
            Err(GaError::OutOfRange {
                index: 4,
                len: 4,
                generation: 0
            })
        );
        evo.record(0, 1.0).unwrap();
        let err = evo.record(0, 2.0).unwrap_err();
        assert_eq!(
            err,
            GaError::AlreadyRecorded {
                index: 0,
                generation: 0,
                kept: 1.0,
                ignored: 2.0
            }
        );
        assert!(err.to_string().contains("already has fitness 1"), "{err}");
        assert_eq!(evo.fitness()[0], Some(1.0));
        assert_eq!(evo.missing(), vec![1, 2, 3]);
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
            evo.record(i, 1.0).unwrap();
        }
        assert_eq!((evo.recorded(), evo.is_complete()), (3, true));
        assert_eq!(evo.evaluations(), 3);
        evo.advance().unwrap();
        assert_eq!((evo.recorded(), evo.is_complete()), (0, false));
        evo.record(2, 1.0).unwrap();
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
        let g0: Vec<u64> = (0..8).map(|i| evo.eval_seed(i)).collect();
        let mut distinct = g0.clone();
        distinct.sort_unstable();
        distinct.dedup();
        assert_eq!(distinct.len(), 8);
        assert_ne!(g0[0], other.eval_seed(0));
        let twin = Evolution::new(config(PopulationSize::Fixed(8), 5), genes(2), 7);
        assert_eq!(g0, (0..8).map(|i| twin.eval_seed(i)).collect::<Vec<_>>());
        evaluate_all(&mut evo, sphere);
        evo.advance().unwrap();
        assert!((0..8).all(|i| evo.eval_seed(i) != g0[i]));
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
            [evo.eval_seed(0), evo.eval_seed(1), evo.eval_seed(5)],
            [
                11_241_344_834_629_033_336,
                17_770_702_679_626_417_888,
                1_293_217_547_870_288_028
            ]
        );
        evaluate_all(&mut evo, sphere);
        evo.advance().unwrap();
        assert_eq!(evo.generation(), 1);
        assert_eq!(evo.eval_seed(3), 15_068_375_702_381_615_036);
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
            let mut order = b.missing();
            order.reverse();
            let third = order.len() / 3;
            order.rotate_left(third);
            for &i in &order {
                // A duplicate reply is refused and changes nothing.
                let fit = sphere(&b.population()[i]);
                b.record(i, fit).unwrap();
                assert!(b.record(i, fit + 1.0).is_err());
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
        let (mut b, _): (Evolution, usize) =
            bincode::serde::decode_from_slice(&bytes, opts).unwrap();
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
                assert_eq!(evo.missing(), (2..10).collect::<Vec<_>>());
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
    fn two_phases(
        a: u32,
        b: u32,
        first: &[bool],
        second: &[bool],
        freeze: &[bool],
    ) -> Vec<GenePhase> {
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
        assert_eq!(evo.missing(), (0..10).collect::<Vec<_>>());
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
            missing.push(evo.missing().len());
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
        for i in a.missing().into_iter().take(4) {
            let f = sphere(&a.population()[i]);
            a.record(i, f).unwrap();
        }
        let opts = bincode::config::standard();
        let bytes = bincode::serde::encode_to_vec(&a, opts).unwrap();
        let (mut b, _): (Evolution, usize) =
            bincode::serde::decode_from_slice(&bytes, opts).unwrap();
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
}
