//! The states a run can roll back to: kept from the start of the oldest generation that holds a
//! result taken on trust from an untrusted worker still here (see `verify.rs`).

use crate::checkpoint::Checkpoint;
use crate::output::{Best, OutputError, RunDir};
use protocol::Job;
use std::collections::BTreeMap;
use tracing::warn;

#[derive(Debug, thiserror::Error)]
pub enum RollBackError {
    #[error("cannot roll back to generation {generation}: the run kept states from generation {kept:?} on")]
    NotKept { generation: u32, kept: Option<u32> },
    #[error(transparent)]
    Output(#[from] OutputError),
}

/// The state at the start of each generation a roll-back may go back to.
#[derive(Debug, Default)]
pub struct Snapshots {
    states: BTreeMap<u32, Checkpoint>,
}

impl Snapshots {
    /// Keeps `state`, at the start of its generation, and drops the states older than
    /// `oldest` (all older ones without it).
    pub fn keep(&mut self, state: &Checkpoint, oldest: Option<u32>) {
        let generation = state.evolution.generation();
        let from = oldest.map_or(generation, |o| o.min(generation));
        self.states.retain(|g, _| *g >= from);
        self.states.insert(generation, state.clone());
    }

    /// Puts the run back at the start of `generation`: its state, `generations.csv` cut to
    /// the rows before it, `best.toml` of its champion, and its checkpoint.
    pub fn roll_back(
        &mut self,
        generation: u32,
        job: &Job,
        state: &mut Checkpoint,
        dir: &mut RunDir,
    ) -> Result<(), RollBackError> {
        let Some(snapshot) = self.states.get(&generation) else {
            let kept = self.states.keys().next().copied();
            return Err(RollBackError::NotKept { generation, kept });
        };
        warn!(
            from = state.evolution.generation(),
            to = generation,
            "rolling back: results taken on trust from a quarantined worker are thrown away"
        );
        *state = snapshot.clone();
        self.states.retain(|g, _| *g <= generation);
        *dir = RunDir::resume(&dir.path, state.rows)?;
        match state.evolution.champion() {
            Some(c) => dir.write_best(&Best::new(job, &c))?,
            None => {
                let _ = std::fs::remove_file(dir.path.join("best.toml"));
                let _ = std::fs::remove_file(dir.path.join("best.dot"));
            }
        }
        state.save(&dir.path)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ga::{Archipelago, Evolution};
    use std::path::Path;

    fn job() -> Job {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/jobs/pendulum-short.toml"
        );
        Job::load(Path::new(path)).unwrap()
    }

    /// Evaluates the current generation with made-up fitness, as a run would record it.
    fn evaluate_and_advance(state: &mut Checkpoint, dir: &mut RunDir) {
        for (index, trial) in state.evolution.missing() {
            let fitness = (index as f64 + 1.0) * f64::from(state.evolution.generation() + 1);
            state.evolution.record(index, trial, fitness).unwrap();
        }
        let stats = state.evolution.advance().unwrap();
        dir.record(&stats).unwrap();
        state.rows = stats.generation + 1;
    }

    fn rows(dir: &Path) -> usize {
        crate::output::read_generations(&dir.join("generations.csv"))
            .unwrap()
            .len()
    }

    #[test]
    fn a_roll_back_restores_the_generation_its_rows_and_keeps_older_states_for_another() {
        let job = job();
        let tmp = tempfile::tempdir().unwrap();
        let genes = job.layout().genes().to_vec();
        let evolution = Archipelago::new(None, 5, |seed| {
            Evolution::try_with_phases(job.ga().clone(), genes.clone(), job.gene_phases(), seed)
        })
        .unwrap();
        let mut state = Checkpoint::new(
            "r".into(),
            5,
            job.name().to_string(),
            job.source().to_string(),
            job.includes().clone(),
            evolution,
        );
        let mut dir = RunDir::create(tmp.path()).unwrap();
        let mut snapshots = Snapshots::default();
        let mut at = Vec::new();
        for _ in 0..6 {
            // A worker's results taken on trust since generation 1 keep the states from there.
            snapshots.keep(
                &state,
                Some(1).filter(|_| state.evolution.generation() >= 1),
            );
            at.push(state.evolution.population());
            evaluate_and_advance(&mut state, &mut dir);
        }
        assert_eq!(rows(tmp.path()), 6);
        snapshots.roll_back(4, &job, &mut state, &mut dir).unwrap();
        assert_eq!(state.evolution.generation(), 4);
        assert_eq!(state.evolution.population(), at[4]);
        assert_eq!(rows(tmp.path()), 4);
        assert_eq!(
            Checkpoint::load(tmp.path()).unwrap().evolution.generation(),
            4
        );
        // Another liar's results from further back: the older state is still there.
        snapshots.roll_back(2, &job, &mut state, &mut dir).unwrap();
        assert_eq!(state.evolution.population(), at[2]);
        assert_eq!(rows(tmp.path()), 2);
        // Generation 0 was never needed, so never kept.
        let e = snapshots.roll_back(0, &job, &mut state, &mut dir);
        assert!(
            matches!(
                e,
                Err(RollBackError::NotKept {
                    generation: 0,
                    kept: Some(1)
                })
            ),
            "{e:?}"
        );
    }
}
