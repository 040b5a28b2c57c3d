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
            Some(c) => dir.write_best(&Best::new(job, c))?,
            None => {
                let _ = std::fs::remove_file(dir.path.join("best.toml"));
                let _ = std::fs::remove_file(dir.path.join("best.dot"));
            }
        }
        state.save(&dir.path)?;
        Ok(())
    }
}
