//! One evaluation as a worker answers it: timed, its error or panic turned into an [`EvalFailure`].

use crate::evaluate;
use protocol::message::{EvalFailure, EvalItem, EvalResult, Score};
use protocol::Job;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::Instant;

/// The answer to one item of a request: its score, or why it failed (an error, or a panic
/// inside the simulation, which is a failure and not a crash), and the time it took.
pub fn answer(job: &Job, item: &EvalItem) -> EvalResult {
    let started = Instant::now();
    let phase = item.phase as usize;
    let outcome = match catch_unwind(AssertUnwindSafe(|| {
        evaluate(job, &item.genome, item.seed, phase)
    })) {
        Ok(Ok(evaluation)) => Ok(Score::from(&evaluation)),
        Ok(Err(e)) => Err(EvalFailure::Error(e.to_string())),
        Err(panic) => Err(EvalFailure::Panicked(panic_message(panic.as_ref()))),
    };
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
