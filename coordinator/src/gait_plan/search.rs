//! The random search over a plan's numbers: each drawn plan's genome walked as planned and with
//! every planned angle perturbed by up to ±width rad, seeded; the plan that walks most often
//! (then furthest) kept, within a budget of evaluations.

use super::numbers::Numbers;
use super::{GaitPlanError, Made, Planner};
use protocol::message::Evaluation;
use protocol::Job;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// How the search runs.
#[derive(Debug, Clone, Copy)]
pub struct SearchOptions {
    /// Evaluations in all (20-s episodes of the stepping phase); 0 scores the given plan only
    /// when asked, and draws none.
    pub budget: u32,
    /// Perturbed episodes per plan, after the plan's own.
    pub trials: u32,
    /// Each planned angle is perturbed by U(−width, width) rad.
    pub width: f64,
    /// A searched number is drawn as itself times 1 + spread·U(−1, 1).
    pub spread: f64,
    pub seed: u64,
    pub threads: usize,
    /// Footsteps a walk must take (without falling) to count.
    pub min_steps: f64,
}

/// A plan's score: of its `tried` episodes (its own first), how many walked, and how far the
/// hip went on average (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Score {
    pub walked: u32,
    pub tried: u32,
    pub distance: f64,
}

impl Score {
    fn better_than(&self, other: &Score) -> bool {
        (self.walked, self.distance) > (other.walked, other.distance)
    }
}

/// Whether an episode walked: no fall, and at least `min_steps` footsteps.
pub fn walked(e: &Evaluation, min_steps: f64) -> bool {
    e.measurement("fallen") < 0.5 && e.measurement("footsteps") >= min_steps
}

/// The genome `base` with each of `angles` moved by U(−width, width) (trial `trial`'s draw, the
/// same for every plan), kept within its feasible interval.
fn perturbed(job: &Job, base: &[f64], angles: &[usize], o: &SearchOptions, trial: u32) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(o.seed);
    rng.set_stream(1 + u64::from(trial));
    let mut g = base.to_vec();
    for &i in angles {
        let f = job.layout().genes()[i].feasible;
        g[i] = f.clamp(g[i] + rng.random_range(-o.width..=o.width));
    }
    g
}

/// Episodes of the last phase for each genome, on up to `threads` threads, in order.
fn evaluate_all(
    job: &Job,
    genomes: &[Vec<f64>],
    threads: usize,
) -> Result<Vec<Evaluation>, GaitPlanError> {
    let phase = job.phases().len().saturating_sub(1);
    let chunk = genomes.len().div_ceil(threads.max(1)).max(1);
    let results: Vec<Result<Evaluation, worker::EvalError>> = std::thread::scope(|s| {
        let handles: Vec<_> = genomes
            .chunks(chunk)
            .map(|part| {
                s.spawn(move || {
                    part.iter()
                        .map(|g| worker::evaluate(job, g, 0, phase))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        handles
            .into_iter()
            .flat_map(|h| h.join().expect("an evaluation thread panicked"))
            .collect()
    });
    results
        .into_iter()
        .map(|r| r.map_err(|e| GaitPlanError::Evaluation(e.to_string())))
        .collect()
}

/// Scores `made`: its own genome first (a plan that falls as planned is not tried further),
/// then `o.trials` perturbed ones. Returns the score and the evaluations spent.
pub fn score(
    planner: &Planner,
    made: &Made,
    o: &SearchOptions,
) -> Result<(Score, u32), GaitPlanError> {
    let base = Planner::genome(&made.job);
    let own = evaluate_all(&made.job, std::slice::from_ref(&base), 1)?.remove(0);
    let mut s = Score {
        walked: u32::from(walked(&own, o.min_steps)),
        tried: 1,
        distance: own.measurement("distance"),
    };
    if s.walked == 0 || o.trials == 0 {
        return Ok((s, 1));
    }
    let angles = planner.angle_genes(&made.job);
    let genomes: Vec<Vec<f64>> = (0..o.trials)
        .map(|t| perturbed(&made.job, &base, &angles, o, t))
        .collect();
    let runs = evaluate_all(&made.job, &genomes, o.threads)?;
    s.walked += runs.iter().filter(|e| walked(e, o.min_steps)).count() as u32;
    s.tried += o.trials;
    let sum: f64 = runs.iter().map(|e| e.measurement("distance")).sum::<f64>() + s.distance;
    s.distance = sum / f64::from(s.tried);
    Ok((s, 1 + o.trials))
}

/// The search's result: the best plan, its score, the plans tried and evaluations spent.
pub struct Found {
    pub best: Made,
    pub score: Score,
    pub plans: u32,
    pub evaluations: u32,
}

/// Random search from `start` (the first plan tried, as given), drawing further plans around it
/// while `o.budget` lasts; `log` hears one line per plan.
pub fn search(
    planner: &Planner,
    start: &Numbers,
    o: &SearchOptions,
    log: &mut dyn FnMut(String),
) -> Result<Found, GaitPlanError> {
    let mut draws = ChaCha8Rng::seed_from_u64(o.seed);
    let first = planner.make(start)?;
    let (mut best_score, mut spent) = score(planner, &first, o)?;
    log(format!("plan 0 (as given): {}", line(&best_score)));
    let (mut best, mut plans) = (first, 1);
    // Every plan made costs at least one evaluation; one that cannot be made costs none, so
    // the plans drawn are bounded by the budget too.
    while spent < o.budget && plans <= o.budget {
        let numbers = start.draw(&mut draws, o.spread);
        plans += 1;
        let made = match planner.make(&numbers) {
            Ok(m) => m,
            Err(e) => {
                log(format!("plan {}: not made: {e}", plans - 1));
                continue;
            }
        };
        let (s, used) = score(planner, &made, o)?;
        spent += used;
        log(format!("plan {}: {}", plans - 1, line(&s)));
        if s.better_than(&best_score) {
            (best, best_score) = (made, s);
        }
    }
    Ok(Found {
        best,
        score: best_score,
        plans,
        evaluations: spent,
    })
}

/// The plan of `numbers` made, unscored (no episode spent).
pub fn unsearched(planner: &Planner, numbers: &Numbers) -> Result<Found, GaitPlanError> {
    Ok(Found {
        best: planner.make(numbers)?,
        score: Score {
            walked: 0,
            tried: 0,
            distance: f64::NAN,
        },
        plans: 1,
        evaluations: 0,
    })
}

/// `W of N walk, mean distance D m`.
pub fn line(s: &Score) -> String {
    format!(
        "{} of {} episodes walk, mean distance {:.3} m",
        s.walked, s.tried, s.distance
    )
}
