//! Replaying a run's best individual: the episode, step by step, as CSV.

use crate::output::{Best, OutputError};
use protocol::Job;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("{path} does not fit job `{job}`: {reason}")]
    Mismatch {
        path: String,
        job: String,
        reason: String,
    },
    #[error("replay failed: {0}")]
    Evaluation(String),
    #[error("{path}: {source}")]
    Csv { path: String, source: csv::Error },
}

/// Replays `best` on `job`, in the phase it was evaluated in, for `steps` control steps (default:
/// the phase's), and writes one row per step to `out`; returns the replayed fitness and the
/// number of rows.
pub fn replay_to_csv(
    job: &Job,
    best_path: &Path,
    out: &Path,
    steps: Option<u32>,
) -> Result<(f64, usize), ReplayError> {
    let best = Best::load(best_path)?;
    let mismatch = |reason: String| ReplayError::Mismatch {
        path: best_path.display().to_string(),
        job: job.file.name.clone(),
        reason,
    };
    if best.digest != job.digest {
        tracing::warn!(theirs = %best.digest, ours = %job.digest, "best.toml was evolved on another version of this job file");
    }
    let phase = best.phase as usize;
    let network = job
        .network(&best.genome, phase)
        .map_err(|e| mismatch(e.to_string()))?;
    let evaluated = job.steps_of(phase);
    let steps = steps.unwrap_or(evaluated);
    let episode = worker::replay_phase_for(job, &network, best.seed, phase, steps)
        .map_err(|e| ReplayError::Evaluation(e.to_string()))?;
    let replayed = episode.evaluation.fitness;
    if steps != evaluated {
        tracing::info!(
            steps,
            evaluated,
            "replaying for another episode length than evaluated: the fitness is not compared with the recorded one"
        );
    } else if replayed.to_bits() != best.fitness.to_bits() {
        tracing::warn!(
            recorded = best.fitness,
            replayed,
            simulator = worker::SIMULATOR,
            "the replay does not reproduce the recorded fitness: the run was evolved with another simulator build or job"
        );
    }
    let csv_err = |source| ReplayError::Csv {
        path: out.display().to_string(),
        source,
    };
    let mut w = csv::Writer::from_path(out).map_err(csv_err)?;
    w.write_record(&episode.columns).map_err(csv_err)?;
    for row in &episode.rows {
        w.write_record(row.iter().map(|v| v.to_string()))
            .map_err(csv_err)?;
    }
    w.flush().map_err(|e| csv_err(e.into()))?;
    Ok((episode.evaluation.fitness, episode.rows.len()))
}
