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
//!
//! Trials ([`TrialPlan`], the job's `[trials]`): each individual is evaluated `count` times, one
//! record per trial, and its fitness is the trials' reduction once all are in. Elites are
//! evaluated again, on their generation's new conditions, unless the conditions never vary.

pub mod champion;
pub mod crossover;
pub mod init;
pub mod islands;
pub mod mutation;
pub mod selection;
pub mod stats;
pub mod trials;

pub use champion::Champion;
pub use islands::Archipelago;
pub use stats::GenerationStats;
pub use trials::TrialPlan;

use protocol::ga::{GaConfig, Selection};
use protocol::trials::Vary;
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
        "trial {trial} of individual {index} is out of range: an individual has {count} trials"
    )]
    NoSuchTrial {
        index: usize,
        trial: u32,
        count: u32,
    },
    #[error(
        "individual {index} of generation {generation}: fitness {fitness} is not a finite number"
    )]
    NonFinite {
        index: usize,
        generation: u32,
        fitness: f64,
    },
    #[error("trial {trial} of individual {index} of generation {generation} already has fitness {kept}; {ignored} ignored")]
    AlreadyRecorded {
        index: usize,
        trial: u32,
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
    /// Per individual: its fitness, once every trial is in (the trials' reduction).
    fitness: Vec<Option<f64>>,
    /// Per individual and trial: the trial's fitness (one trial without a plan).
    trial_fitness: Vec<Vec<Option<f64>>>,
    /// The job's `[trials]`; `None`: one noise-free evaluation per individual.
    trials: Option<TrialPlan>,
    rng: ChaCha8Rng,
    evaluations: u64,
    /// The best individual of the phase of the last closed generation (the one place the
    /// run's best so far is kept).
    champion: Option<Champion>,
    finished: bool,
}

/// A generation being bred: its individuals, and the fitness and trials of those that keep them.
struct Next {
    population: Vec<Vec<f64>>,
    fitness: Vec<Option<f64>>,
    trials: Vec<Vec<Option<f64>>>,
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
            trial_fitness: vec![vec![None]; n],
            trials: None,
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

    /// This run with every individual evaluated in `plan.count` trials. Call it before anything
    /// is recorded.
    pub fn with_trials(mut self, plan: TrialPlan) -> Self {
        let k = plan.count.max(1) as usize;
        self.trial_fitness = vec![vec![None; k]; self.population.len()];
        self.trials = Some(plan);
        self
    }

    /// Trials per individual (1 without a plan).
    pub fn trial_count(&self) -> u32 {
        self.trials.map_or(1, |p| p.count)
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

    /// The seed for evaluating trial `trial` of individual `index` of the current generation
    /// ([`trials::eval_seed`]), independent of the GA's rng.
    pub fn eval_seed(&self, index: usize, trial: u32) -> u64 {
        trials::eval_seed(
            self.seed,
            self.generation,
            index,
            trial,
            self.trials.as_ref(),
        )
    }

    /// Records the fitness of trial `trial` of individual `index`; the first record wins. Once
    /// every trial of the individual is in, its fitness is their reduction.
    pub fn record(&mut self, index: usize, trial: u32, fitness: f64) -> Result<(), GaError> {
        let generation = self.generation;
        let len = self.population.len();
        let count = self.trial_count();
        let trials = self
            .trial_fitness
            .get_mut(index)
            .ok_or(GaError::OutOfRange {
                index,
                len,
                generation,
            })?;
        let slot = trials.get_mut(trial as usize).ok_or(GaError::NoSuchTrial {
            index,
            trial,
            count,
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
                trial,
                generation,
                kept,
                ignored: fitness,
            });
        }
        *slot = Some(fitness);
        self.evaluations += 1;
        let values: Option<Vec<f64>> = trials.iter().copied().collect();
        if let Some(values) = values {
            self.fitness[index] = Some(match self.trials {
                Some(plan) => plan.reduce.apply(&values),
                None => values[0],
            });
        }
        Ok(())
    }

    /// The trials of the current generation still without fitness, as (individual, trial),
    /// ascending.
    pub fn missing(&self) -> Vec<(usize, u32)> {
        let mut out = Vec::new();
        for (i, trials) in self.trial_fitness.iter().enumerate() {
            for (t, f) in trials.iter().enumerate() {
                if f.is_none() {
                    out.push((i, t as u32));
                }
            }
        }
        out
    }

    /// The genomes of the `n` fittest individuals of the complete current generation, fittest
    /// first (ties to the lower index).
    pub fn fittest(&self, n: usize) -> Vec<Vec<f64>> {
        let reverse = self.config.reverse;
        let mut order: Vec<(usize, f64)> = (self.fitness.iter().enumerate())
            .filter_map(|(i, f)| f.map(|f| (i, f)))
            .collect();
        // Fittest first in the job's direction; the stable sort keeps ties in index order.
        order.sort_by(|a, b| match reverse {
            true => a.1.total_cmp(&b.1),
            false => b.1.total_cmp(&a.1),
        });
        order
            .into_iter()
            .take(n)
            .map(|(i, _)| self.population[i].clone())
            .collect()
    }

    /// Puts `genomes` in place of the last individuals of the current generation (the bred
    /// children), each without fitness, to be evaluated afresh.
    pub fn immigrate(&mut self, genomes: Vec<Vec<f64>>) {
        let n = self.population.len();
        let k = self.trial_count() as usize;
        for (i, genome) in (n.saturating_sub(genomes.len())..n).zip(genomes) {
            self.population[i] = genome;
            self.fitness[i] = None;
            self.trial_fitness[i] = vec![None; k];
        }
    }

    /// Whether the current generation is the first of its phase.
    pub fn opens_phase(&self) -> bool {
        self.phase_of(self.generation).1 == self.generation
    }

    /// The fitness of each trial of individual `index` of the current generation so far.
    pub fn trial_fitness(&self, index: usize) -> &[Option<f64>] {
        &self.trial_fitness[index]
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
        let mut next = self.elites(fitness, n, boundary);
        let k = self.trial_count() as usize;
        let wheel =
            (self.config.selection == Selection::Roulette).then(|| Roulette::new(fitness, reverse));
        let rng = &mut self.rng;
        let parent = |rng: &mut ChaCha8Rng| match &wheel {
            Some(wheel) => wheel.spin(rng),
            None => selection::tournament(fitness, self.config.tournament_size, reverse, rng),
        };
        while next.population.len() < n {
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
                if next.population.len() < n {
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
                    next.population.push(child);
                    next.fitness.push(None);
                    next.trials.push(vec![None; k]);
                }
            }
        }
        if boundary {
            self.enter_phase(phase, &mut next.population);
        }
        self.population = next.population;
        self.fitness = next.fitness;
        self.trial_fitness = next.trials;
        self.generation += 1;
    }

    /// The next generation's first individuals: the best `elitism` (at most `n`) of the closing
    /// one, with their fitness and trials, or none of it where they must be evaluated again:
    /// across a phase `boundary` (the network and formula change) and when their trials'
    /// conditions change.
    fn elites(&self, fitness: &[f64], n: usize, boundary: bool) -> Next {
        let reverse = self.config.reverse;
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
        let carry = !boundary && self.trials.is_none_or(|p| p.vary == Vary::Never);
        let k = self.trial_count() as usize;
        Next {
            population: elites.iter().map(|&i| self.population[i].clone()).collect(),
            fitness: elites
                .iter()
                .map(|&i| carry.then_some(fitness[i]))
                .collect(),
            trials: elites
                .iter()
                .map(|&i| match carry {
                    true => self.trial_fitness[i].clone(),
                    false => vec![None; k],
                })
                .collect(),
        }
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
                let (trials, trial_seeds) = match self.trials {
                    Some(p) => (
                        self.trial_fitness[index]
                            .iter()
                            .flatten()
                            .copied()
                            .collect(),
                        (0..p.count).map(|t| self.eval_seed(index, t)).collect(),
                    ),
                    None => (Vec::new(), Vec::new()),
                };
                self.champion = Some(Champion {
                    phase,
                    generation: self.generation,
                    index,
                    seed: self.eval_seed(index, 0),
                    fitness: f,
                    trials,
                    trial_seeds,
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

/// `GaConfig` goes into checkpoints as its TOML text: its job-file form (an untagged population
/// size, `alpha` shorthands) needs a self-describing format, and bincode is not one.
mod config_as_toml {
    use protocol::ga::GaConfig;
    use serde::{de::Error as _, ser::Error as _, Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(config: &GaConfig, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&toml::to_string(config).map_err(S::Error::custom)?)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<GaConfig, D::Error> {
        toml::from_str(&String::deserialize(d)?).map_err(D::Error::custom)
    }
}

#[cfg(test)]
mod tests;
