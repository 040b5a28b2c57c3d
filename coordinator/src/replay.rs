//! Replaying a run's best individual: the episode, step by step, as CSV, and for a walking
//! robot the line that says how far it walked.

use crate::output::{Best, OutputError};
use protocol::message::Evaluation;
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

/// What a replay wrote and measured.
#[derive(Debug, Clone)]
pub struct Replayed {
    /// Rows written: one per control step, and the final state.
    pub rows: usize,
    pub evaluation: Evaluation,
    /// The episode itself, e.g. to draw it.
    pub episode: worker::Episode,
}

/// Replays the best individual in `best_path` (see [`replay_best`]).
pub fn replay_to_csv(
    job: &Job,
    best_path: &Path,
    out: &Path,
    steps: Option<u32>,
) -> Result<Replayed, ReplayError> {
    let best = Best::load(best_path)?;
    replay_best(job, &best, &best_path.display().to_string(), out, steps)
}

/// Replays `best` on `job`, in the phase it was evaluated in, for `steps` control steps
/// (default: the phase's), and writes one row per step to `out`. `origin` names `best` in errors.
pub fn replay_best(
    job: &Job,
    best: &Best,
    origin: &str,
    out: &Path,
    steps: Option<u32>,
) -> Result<Replayed, ReplayError> {
    let episode = episode_of(job, best, origin, steps)?;
    write_episode(episode, out)
}

/// Replays `job` as it is, its network having no genes (a robot holding its start pose, or
/// fixed actions), on its own seed, for `steps` control steps (default: its episode's).
pub fn replay_without_genes(
    job: &Job,
    out: &Path,
    steps: Option<u32>,
) -> Result<Replayed, ReplayError> {
    let mismatch = |reason: String| ReplayError::Mismatch {
        path: "(no --best)".into(),
        job: job.name().to_string(),
        reason,
    };
    let genes = job.layout().genes().len();
    if genes > 0 {
        return Err(mismatch(format!(
            "its network has {genes} genes; replay a run's best.toml with --best"
        )));
    }
    let network = job.network(&[], 0).map_err(|e| mismatch(e.to_string()))?;
    let steps = steps.unwrap_or(job.steps_of(0));
    let episode = worker::record(job, &network, job.seed(), 0, steps)
        .map_err(|e| ReplayError::Evaluation(e.to_string()))?;
    write_episode(episode, out)
}

/// Writes `episode` to `out` as CSV, one row per step.
fn write_episode(episode: worker::Episode, out: &Path) -> Result<Replayed, ReplayError> {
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
    Ok(Replayed {
        rows: episode.rows.len(),
        evaluation: episode.evaluation.clone(),
        episode,
    })
}

/// The episode of `best` on `job` in the phase it was evaluated in, for `steps` control steps
/// (default: the phase's); warns when it does not reproduce the recorded fitness.
pub fn episode_of(
    job: &Job,
    best: &Best,
    origin: &str,
    steps: Option<u32>,
) -> Result<worker::Episode, ReplayError> {
    if best.digest != job.digest() {
        tracing::warn!(theirs = %best.digest, ours = %job.digest(), "best.toml was evolved on another version of this job file");
    }
    let phase = best.phase as usize;
    let network = job
        .network(&best.genome, phase)
        .map_err(|e| ReplayError::Mismatch {
            path: origin.to_string(),
            job: job.name().to_string(),
            reason: e.to_string(),
        })?;
    let evaluated = job.steps_of(phase);
    let steps = steps.unwrap_or(evaluated);
    let episode = worker::record(job, &network, best.seed, phase, steps)
        .map_err(|e| ReplayError::Evaluation(e.to_string()))?;
    let replayed = episode.evaluation.fitness;
    // With trials, the replay is of the first trial (its seed is `best.seed`).
    let recorded = best.trials.first().copied().unwrap_or(best.fitness);
    if steps != evaluated {
        tracing::info!(
            steps,
            evaluated,
            "replaying for another episode length than evaluated: the fitness is not compared with the recorded one"
        );
    } else if replayed.to_bits() != recorded.to_bits() {
        tracing::warn!(
            recorded,
            replayed,
            simulator = worker::SIMULATOR,
            "the replay does not reproduce the recorded fitness: the run was evolved with another simulator build or job"
        );
    }
    Ok(episode)
}

/// For a scene with a gait: `walked D m in T s (V m/s), S steps of L m, clearance C m, fell:
/// yes|no`: the gait body's forward distance, the time simulated and the mean speed, the
/// footsteps (docs/robots.md: alternating, the sole 1 cm up, landing 1 cm ahead), their mean
/// length and the mean highest clearance of their soles, and whether the robot fell.
pub fn walk_line(job: &Job, e: &Evaluation) -> Option<String> {
    match job.scene() {
        protocol::scene::Scene::Robot(r) if r.spec.gait.is_some() => {}
        _ => return None,
    }
    let get = |name: &str| e.measurement(name);
    let fell = if get("fallen") > 0.5 { "yes" } else { "no" };
    Some(format!(
        "walked {:.2} m in {:.1} s ({:.3} m/s), {} steps of {:.2} m, clearance {:.3} m, fell: {fell}",
        get("distance"),
        get("time"),
        get("distance") / get("time"),
        get("footsteps"),
        get("step_length"),
        get("clearance"),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::scene::Scene;

    fn job(path: &str) -> Job {
        Job::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)).unwrap()
    }

    #[test]
    fn a_job_without_genes_replays_with_each_motors_set_point_and_bound() {
        let job = job("tests/jobs/quadruped-stand.toml");
        let out = std::env::temp_dir().join(format!("stand-{}.csv", std::process::id()));
        let r = replay_without_genes(&job, &out, Some(30)).unwrap();
        let text = std::fs::read_to_string(&out).unwrap();
        std::fs::remove_file(&out).ok();
        assert_eq!((r.rows, text.lines().count()), (31, 32));
        let Scene::Robot(scene) = job.scene() else {
            panic!("a robot scene")
        };
        let columns = &r.episode.columns;
        for (j, k) in scene.robot.axes() {
            let joint = scene.robot.joints.iter().find(|x| x.name == j).unwrap();
            let at = |suffix: &str| {
                let name = format!("{j}.axis{k}.{suffix}");
                columns.iter().position(|c| *c == name).unwrap()
            };
            // Every motor holds its start angle, 0, with the joint's own torque bound; nothing
            // is applied after the last state.
            let (last, steps) = r.episode.rows.split_last().unwrap();
            for row in steps {
                let driven = (row[at("setpoint")], row[at("torque_bound")]);
                assert_eq!(driven, (0.0, joint.max_torque));
            }
            assert_eq!((last[at("setpoint")], last[at("torque_bound")]), (0.0, 0.0));
        }
        assert!(r.episode.rows.iter().all(|row| row.len() == columns.len()));
    }

    #[test]
    fn a_job_with_genes_is_not_replayed_without_a_champion() {
        let out = std::env::temp_dir().join("never-written.csv");
        let e = replay_without_genes(&job("scenarios/quadruped-guided.toml"), &out, None);
        let message = e.unwrap_err().to_string();
        assert!(
            message.contains("its network has") && message.contains("--best"),
            "{message}"
        );
    }
}
