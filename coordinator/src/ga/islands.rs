//! `Archipelago`: the run's islands (`[islands]`, §7.3's "more computing power" put to use as
//! ECJ and DEAP do), each an [`Evolution`] with its own population and seed, seen by the run as
//! one population whose individual `i` is individual `i mod P` of island `i / P`.
//!
//! Island 0 has the run's seed, so a job without `[islands]` (one island) runs exactly as
//! before. Every `migrate_every` generations, before breeding, each island's `migrants` fittest
//! individuals are copied; after breeding they replace the last children of each island they
//! are sent to (ring: the next island; full: every other), in island order, and are evaluated
//! there afresh, on that island's seeds. No migration opens a phase (its frozen genes are set
//! from each island's own best). Nothing depends on the order results arrive in, so a run is
//! the same on any number of workers.

use super::{Champion, Evolution, GaError, GenerationStats};
use crate::ga::selection::better;
use protocol::ga::GaConfig;
use protocol::islands::{IslandsSpec, Topology};
use serde::{Deserialize, Serialize};

/// The seed of island `island` of a run of seed `seed` (island 0: the run's own).
pub fn island_seed(seed: u64, island: usize) -> u64 {
    if island == 0 {
        return seed;
    }
    // SplitMix64's finaliser over the seed and the island.
    let mut z = seed ^ (island as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Archipelago {
    spec: Option<IslandsSpec>,
    islands: Vec<Evolution>,
}

impl Archipelago {
    /// The islands of `spec` (one without), island `i` made by `make(island_seed(seed, i))`.
    pub fn new(
        spec: Option<IslandsSpec>,
        seed: u64,
        make: impl Fn(u64) -> Result<Evolution, GaError>,
    ) -> Result<Self, GaError> {
        let count = spec.as_ref().map_or(1, |s| s.count as usize);
        let islands = (0..count)
            .map(|i| make(island_seed(seed, i)))
            .collect::<Result<_, _>>()?;
        Ok(Self { spec, islands })
    }

    fn first(&self) -> &Evolution {
        &self.islands[0]
    }

    /// Individuals per island in the current generation.
    fn size(&self) -> usize {
        self.first().population().len()
    }

    /// Individuals over all islands in the current generation.
    pub fn individuals(&self) -> usize {
        self.size() * self.islands.len()
    }

    /// The island of individual `index`, and its index there.
    fn split(&self, index: usize) -> (&Evolution, usize) {
        let size = self.size();
        (&self.islands[index / size], index % size)
    }

    pub fn islands(&self) -> usize {
        self.islands.len()
    }

    pub fn trial_count(&self) -> u32 {
        self.first().trial_count()
    }

    pub fn config(&self) -> &GaConfig {
        self.first().config()
    }

    pub fn generation(&self) -> u32 {
        self.first().generation()
    }

    pub fn phase(&self) -> usize {
        self.first().phase()
    }

    /// Evaluations recorded over the run, on every island.
    pub fn evaluations(&self) -> u64 {
        self.islands.iter().map(Evolution::evaluations).sum()
    }

    /// The run ends when any island's does (its budget, or a target reached).
    pub fn finished(&self) -> bool {
        self.islands.iter().any(Evolution::finished)
    }

    /// The genome of individual `index`.
    pub fn genome(&self, index: usize) -> &[f64] {
        let (island, own) = self.split(index);
        &island.population()[own]
    }

    /// Every individual's genome, island after island.
    pub fn population(&self) -> Vec<Vec<f64>> {
        let all = self.islands.iter().flat_map(|e| e.population().iter());
        all.cloned().collect()
    }

    /// Individuals with their fitness in the current generation, over every island.
    pub fn recorded(&self) -> usize {
        self.islands.iter().map(Evolution::recorded).sum()
    }

    /// The fitness of each trial of individual `index` so far.
    pub fn trial_fitness(&self, index: usize) -> &[Option<f64>] {
        let (island, own) = self.split(index);
        island.trial_fitness(own)
    }

    pub fn eval_seed(&self, index: usize, trial: u32) -> u64 {
        let (island, own) = self.split(index);
        island.eval_seed(own, trial)
    }

    /// Records trial `trial` of individual `index` on its island; an index beyond every
    /// island's is refused.
    pub fn record(&mut self, index: usize, trial: u32, fitness: f64) -> Result<(), GaError> {
        let (len, size) = (self.individuals(), self.size());
        if index >= len {
            let generation = self.generation();
            return Err(GaError::OutOfRange {
                index,
                len,
                generation,
            });
        }
        self.islands[index / size].record(index % size, trial, fitness)
    }

    /// The trials still without fitness, as (individual, trial), ascending.
    pub fn missing(&self) -> Vec<(usize, u32)> {
        let size = self.size();
        let each = self.islands.iter().enumerate();
        each.flat_map(|(k, e)| e.missing().into_iter().map(move |(i, t)| (k * size + i, t)))
            .collect()
    }

    /// The run's best so far: the best of the islands' champions (ties to the lower island),
    /// its index counted over all islands.
    pub fn champion(&self) -> Option<Champion> {
        let reverse = self.config().reverse;
        let size = self.size();
        let mut best: Option<Champion> = None;
        for (k, c) in self.islands.iter().enumerate() {
            let Some(c) = c.champion() else { continue };
            if best
                .as_ref()
                .is_none_or(|b| better(c.fitness, b.fitness, reverse))
            {
                best = Some(Champion {
                    index: k * size + c.index,
                    ..c.clone()
                });
            }
        }
        best
    }

    /// Closes the complete generation on every island: the stats of all their individuals,
    /// then breeding, and migration when it is due (module doc).
    pub fn advance(&mut self) -> Result<GenerationStats, GaError> {
        let generation = self.generation();
        let fitness: Vec<f64> = self
            .islands
            .iter()
            .flat_map(|e| e.fitness().iter().flatten().copied())
            .collect();
        let migrants = self.migrants_due();
        let mut evaluations = 0;
        for island in &mut self.islands {
            evaluations += island.evaluations();
            island.advance()?;
        }
        let reverse = self.config().reverse;
        let stats = GenerationStats::of(generation, evaluations, &fitness, reverse);
        if let Some(migrants) = migrants.filter(|_| !self.finished()) {
            self.migrate(migrants);
        }
        Ok(stats)
    }

    /// Each island's migrants, when this generation sends them.
    fn migrants_due(&self) -> Option<Vec<Vec<Vec<f64>>>> {
        let spec = self
            .spec
            .as_ref()
            .filter(|s| s.count > 1 && s.migrants > 0)?;
        let due = (self.generation() + 1).is_multiple_of(spec.migrate_every);
        let n = spec.migrants as usize;
        due.then(|| self.islands.iter().map(|e| e.fittest(n)).collect())
    }

    /// Sends `migrants` (by island) to the islands the topology names, unless the new
    /// generation opens a phase.
    fn migrate(&mut self, migrants: Vec<Vec<Vec<f64>>>) {
        let Some(spec) = &self.spec else { return };
        if self.first().opens_phase() {
            return;
        }
        let count = self.islands.len();
        for to in 0..count {
            let from: Vec<usize> = match spec.topology {
                Topology::Ring => vec![(to + count - 1) % count],
                Topology::Full => (0..count).filter(|&f| f != to).collect(),
            };
            let arriving = from
                .iter()
                .flat_map(|&f| migrants[f].iter().cloned())
                .collect();
            self.islands[to].immigrate(arriving);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ga::tests::{config, genes, sphere};
    use protocol::ga::PopulationSize;

    fn spec(count: u32, migrate_every: u32, migrants: u32, topology: Topology) -> IslandsSpec {
        IslandsSpec {
            count,
            migrate_every,
            migrants,
            topology,
        }
    }

    fn archipelago(spec: Option<IslandsSpec>, seed: u64) -> Archipelago {
        let cfg = config(PopulationSize::Fixed(10), 12);
        Archipelago::new(spec, seed, |s| Evolution::try_new(cfg.clone(), genes(3), s)).unwrap()
    }

    /// Records every missing trial's fitness (`sphere`), in `order` of the missing list.
    fn evaluate(a: &mut Archipelago, reversed: bool) {
        let mut missing = a.missing();
        if reversed {
            missing.reverse();
        }
        for (i, t) in missing {
            let f = sphere(a.genome(i));
            a.record(i, t, f).unwrap();
        }
    }

    fn bits(a: &Archipelago) -> Vec<Vec<u64>> {
        let genomes = a.population().into_iter();
        genomes
            .map(|g| g.iter().map(|x| x.to_bits()).collect())
            .collect()
    }

    #[test]
    fn one_island_is_the_plain_run_bit_for_bit() {
        let cfg = config(PopulationSize::Fixed(10), 12);
        let mut plain = Evolution::try_new(cfg, genes(3), 7).unwrap();
        let mut one = archipelago(None, 7);
        for _ in 0..6 {
            for (i, t) in plain.missing() {
                let f = sphere(&plain.population()[i]);
                plain.record(i, t, f).unwrap();
            }
            evaluate(&mut one, false);
            assert_eq!(plain.advance().unwrap(), one.advance().unwrap());
            assert_eq!(plain.population(), one.population());
        }
    }

    #[test]
    fn islands_have_their_own_seeds_and_the_run_is_the_same_whatever_the_order_of_results() {
        let ring = Some(spec(3, 2, 2, Topology::Ring));
        let (mut a, mut b) = (archipelago(ring.clone(), 7), archipelago(ring, 7));
        assert_eq!(a.population().len(), 30);
        assert_ne!(a.genome(0), a.genome(10));
        assert_ne!(a.eval_seed(0, 0), a.eval_seed(10, 0));
        for _ in 0..8 {
            evaluate(&mut a, false);
            evaluate(&mut b, true);
            assert_eq!(a.advance().unwrap(), b.advance().unwrap());
            assert_eq!(bits(&a), bits(&b));
        }
        assert_eq!(a.champion(), b.champion());
    }

    #[test]
    fn every_migrate_every_generations_the_fittest_go_to_the_next_island_and_are_evaluated_there() {
        let mut a = archipelago(Some(spec(3, 2, 2, Topology::Ring)), 3);
        evaluate(&mut a, false);
        let fittest: Vec<Vec<Vec<f64>>> = a.islands.iter().map(|e| e.fittest(2)).collect();
        a.advance().unwrap();
        // Generation 1 is not a migration's: no island's last children are the others' best.
        let last = |a: &Archipelago, k: usize| a.islands[k].population()[8..].to_vec();
        assert_ne!(last(&a, 1), fittest[0]);
        evaluate(&mut a, false);
        let fittest: Vec<Vec<Vec<f64>>> = a.islands.iter().map(|e| e.fittest(2)).collect();
        a.advance().unwrap();
        for (k, sent) in fittest.iter().enumerate() {
            assert_eq!(&last(&a, (k + 1) % 3), sent, "island {k}'s migrants");
        }
        // They are evaluated afresh on the island they went to.
        assert_eq!(a.missing().len(), 30);
    }

    #[test]
    fn a_full_topology_sends_the_fittest_to_every_other_island() {
        let mut a = archipelago(Some(spec(3, 1, 1, Topology::Full)), 3);
        evaluate(&mut a, false);
        let fittest: Vec<Vec<f64>> = a.islands.iter().map(|e| e.fittest(1).remove(0)).collect();
        a.advance().unwrap();
        for to in 0..3 {
            let arrived = &a.islands[to].population()[8..];
            let from: Vec<&Vec<f64>> = (0..3).filter(|&f| f != to).map(|f| &fittest[f]).collect();
            assert_eq!(arrived.iter().collect::<Vec<_>>(), from, "island {to}");
        }
    }

    #[test]
    fn the_champion_is_the_best_of_all_islands_counted_over_all_individuals() {
        let mut a = archipelago(Some(spec(4, 3, 1, Topology::Ring)), 11);
        evaluate(&mut a, false);
        let best = (0..40)
            .max_by(|&i, &j| {
                sphere(a.genome(i))
                    .total_cmp(&sphere(a.genome(j)))
                    .then(j.cmp(&i))
            })
            .unwrap();
        let genome = a.genome(best).to_vec();
        a.advance().unwrap();
        let c = a.champion().unwrap();
        assert_eq!((c.index, c.genome), (best, genome));
    }

    #[test]
    fn a_checkpointed_archipelago_continues_identically() {
        let mut a = archipelago(Some(spec(2, 1, 1, Topology::Ring)), 5);
        for _ in 0..3 {
            evaluate(&mut a, false);
            a.advance().unwrap();
        }
        let bytes = bincode::serde::encode_to_vec(&a, bincode::config::standard()).unwrap();
        let (mut b, _): (Archipelago, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard()).unwrap();
        for _ in 0..3 {
            evaluate(&mut a, false);
            evaluate(&mut b, false);
            assert_eq!(a.advance().unwrap(), b.advance().unwrap());
        }
        assert_eq!(bits(&a), bits(&b));
    }
}
