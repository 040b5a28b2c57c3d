//! One evaluation as a worker answers it: timed, its error or panic turned into an [`EvalFailure`].

use crate::evaluate_phase;
use protocol::message::{EvalFailure, EvalItem, EvalResult, Evaluation, Score};
use protocol::Job;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

/// Evaluates `genome` in `phase`; a panic inside the simulation is a failure, not a crash.
pub fn evaluate_guarded(
    job: &Job,
    genome: &[f64],
    seed: u64,
    phase: usize,
) -> Result<Evaluation, EvalFailure> {
    match catch_unwind(AssertUnwindSafe(|| {
        evaluate_phase(job, genome, seed, phase)
    })) {
        Ok(Ok(evaluation)) => Ok(evaluation),
        Ok(Err(e)) => Err(EvalFailure::Error(e.to_string())),
        Err(panic) => Err(EvalFailure::Panicked(panic_message(panic.as_ref()))),
    }
}

/// The answer to one item of a request, with the time it took.
pub fn evaluate_item(job: &Job, item: &EvalItem) -> EvalResult {
    let started = Instant::now();
    let outcome = evaluate_guarded(job, &item.genome, item.seed, item.phase as usize)
        .map(|e| Score::from(&e));
    EvalResult {
        eval_id: item.eval_id,
        micros: started.elapsed().as_micros() as u64,
        outcome,
    }
}

fn panic_message(panic: &(dyn std::any::Any + Send)) -> String {
    panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic without a message".into())
}
