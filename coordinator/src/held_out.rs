//! A champion replayed on held-out randomised trials (`coordinator replay --trials N`): trials
//! drawn from seeds evolution never used, under the job's `[trials]`; their conditions and
//! fitness, for a walking robot how far it walked and when it fell, `trials.csv`, and the line
//! that sums it up.

use crate::ga::trials::held_out_seed;
use crate::output::Best;
use crate::replay::ReplayError;
use protocol::message::Evaluation;
use protocol::Job;
use std::path::Path;
use worker::trials::Conditions;

/// One held-out trial: its number and seed, and what the champion's episode measured.
#[derive(Debug, Clone)]
pub struct Trial {
    pub trial: u32,
    pub seed: u64,
    pub evaluation: Evaluation,
}

impl Trial {
    fn get(&self, name: &str) -> Option<f64> {
        self.evaluation
            .measurements
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| *v)
    }

    /// Fell, or its simulation blew up: it did not walk.
    fn fell(&self) -> bool {
        self.evaluation.exploded || self.get("fallen").is_some_and(|f| f > 0.5)
    }
}

/// Replays `best` on held-out trials 0..`n` of `job` for `steps` control steps (default: its
/// phase's), on `threads` threads; the trials in order.
pub fn replay_held_out(
    job: &Job,
    best: &Best,
    n: u32,
    steps: Option<u32>,
    threads: usize,
) -> Result<Vec<Trial>, ReplayError> {
    let phase = best.phase as usize;
    let network = job
        .network(&best.genome, phase)
        .map_err(|e| ReplayError::Mismatch {
            path: "best.toml".into(),
            job: job.name().to_string(),
            reason: e.to_string(),
        })?;
    let steps = steps.unwrap_or(job.steps_of(phase));
    let next = std::sync::atomic::AtomicU32::new(0);
    let work = || -> Result<Vec<Trial>, ReplayError> {
        let mut done = Vec::new();
        loop {
            let trial = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            if trial >= n {
                return Ok(done);
            }
            let seed = held_out_seed(trial);
            let episode = worker::record(job, &network, seed, phase, steps)
                .map_err(|e| ReplayError::Evaluation(e.to_string()))?;
            done.push(Trial {
                trial,
                seed,
                evaluation: episode.evaluation,
            });
        }
    };
    let mut trials = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads.max(1)).map(|_| s.spawn(work)).collect();
        let mut all = Vec::new();
        for h in handles {
            all.extend(h.join().expect("a replay thread panicked")?);
        }
        Ok::<_, ReplayError>(all)
    })?;
    trials.sort_by_key(|t| t.trial);
    Ok(trials)
}

/// The `q`-quantile of `values` (linear between order statistics); NaN when empty.
fn quantile(values: &[f64], q: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    protocol::trials::Reduce::Quantile(q).apply(values)
}

/// What the trials come to: for a walking robot (a scene with a gait) `walked in A of N
/// trials: distance median D m (p10 …, p90 …), falls at …`; for the others the fitness's median,
/// p10, p90, min and max.
pub fn summary_line(job: &Job, trials: &[Trial]) -> String {
    let n = trials.len();
    let walking = trials.first().is_some_and(|t| t.get("distance").is_some());
    if !walking {
        let f: Vec<f64> = trials.iter().map(|t| t.evaluation.fitness).collect();
        let lo = f.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = f.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        return format!(
            "fitness over {n} held-out trials of `{}`: median {:.4} (p10 {:.4}, p90 {:.4}), min {lo:.4}, max {hi:.4}",
            job.name(),
            quantile(&f, 0.5),
            quantile(&f, 0.1),
            quantile(&f, 0.9),
        );
    }
    let distance: Vec<f64> = trials.iter().filter_map(|t| t.get("distance")).collect();
    let mut falls: Vec<f64> = trials
        .iter()
        .filter(|t| t.fell())
        .map(|t| t.get("fall_time").unwrap_or(f64::NAN))
        .collect();
    falls.sort_by(f64::total_cmp);
    let walked = n - falls.len();
    let falls_text = match falls.len() {
        0 => "no falls".to_string(),
        k => {
            let shown: Vec<String> = falls.iter().take(10).map(|t| format!("{t:.1} s")).collect();
            let more = if k > 10 {
                format!(" and {} more", k - 10)
            } else {
                String::new()
            };
            format!("falls at {}{more}", shown.join(", "))
        }
    };
    format!(
        "walked in {walked} of {n} trials: distance median {:.2} m (p10 {:.2}, p90 {:.2}), {falls_text}",
        quantile(&distance, 0.5),
        quantile(&distance, 0.1),
        quantile(&distance, 0.9),
    )
}

/// Writes the trials, one row each: trial, seed, fitness, exploded, every measurement, and with
/// `[trials]` the conditions each drew ([`Conditions::COLUMNS`]).
pub fn write_csv(job: &Job, path: &Path, trials: &[Trial]) -> Result<(), ReplayError> {
    let csv_err = |source| ReplayError::Csv {
        path: path.display().to_string(),
        source,
    };
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    let Some(first) = trials.first() else {
        return w.flush().map_err(|e| csv_err(e.into()));
    };
    let mut header = vec!["trial", "seed", "fitness", "exploded"];
    header.extend(
        first
            .evaluation
            .measurements
            .iter()
            .map(|(n, _)| n.as_str()),
    );
    if job.trials().is_some() {
        header.extend(Conditions::COLUMNS);
    }
    w.write_record(&header).map_err(csv_err)?;
    for t in trials {
        let mut row = vec![
            t.trial.to_string(),
            t.seed.to_string(),
            t.evaluation.fitness.to_string(),
            u8::from(t.evaluation.exploded).to_string(),
        ];
        row.extend(t.evaluation.measurements.iter().map(|(_, v)| v.to_string()));
        if let Some(spec) = job.trials() {
            let drawn = Conditions::draw(spec, job, t.seed).values();
            row.extend(drawn.iter().map(|v| v.to_string()));
        }
        w.write_record(&row).map_err(csv_err)?;
    }
    w.flush().map_err(|e| csv_err(e.into()))
}
