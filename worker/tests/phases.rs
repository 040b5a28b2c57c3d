//! Evaluating in a phase: the phase's pruned network and its own fitness formula.

use protocol::message::Evaluation;
use protocol::{Job, LayoutError};
use std::path::Path;
use worker::{evaluate, evaluate_phase, replay_phase, EvalError};

/// tests/jobs/pendulum-phases.toml: phase 0 runs b1 (a_theta) only, phase 1 adds b2 (a_x) and
/// scores `steps - 100 * mean_abs_x`. Genes: a_theta.function, a_theta.scale, a_x.function, a_x.scale.
fn job() -> Job {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/jobs/pendulum-phases.toml");
    Job::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn measured(e: &Evaluation, name: &str) -> f64 {
    e.measurements.iter().find(|(n, _)| n == name).unwrap().1
}

#[test]
fn a_phase_runs_its_pruned_network_with_its_formula() {
    let job = job();
    // x³ on θ with a weak scale; a strong x strategy that changes the episode when it runs.
    let genome = [2.5, 0.4, 0.5, 1.5];
    let without_x = [2.5, 0.4, 0.5, 0.0];
    let one = evaluate_phase(&job, &genome, 9, 0).unwrap();
    assert_eq!(
        one,
        evaluate(&job, &genome, 9).unwrap(),
        "evaluate is phase 0"
    );
    // Phase 0 prunes a_x: the same episode as the whole network with a zero x force.
    let two_without_x = evaluate_phase(&job, &without_x, 9, 1).unwrap();
    assert_eq!(one.measurements, two_without_x.measurements);
    let two = evaluate_phase(&job, &genome, 9, 1).unwrap();
    assert_ne!(one.measurements, two.measurements, "a_x runs in phase 1");
    assert_eq!(one.fitness, measured(&one, "steps"));
    let expected = measured(&two, "steps") - 100.0 * measured(&two, "mean_abs_x");
    assert_eq!(two.fitness, expected);
    assert_ne!(two.fitness, measured(&two, "steps"));
    // Replay of the phase's network agrees with the evaluation.
    let network = job.network(&genome, 1).unwrap();
    assert_eq!(replay_phase(&job, &network, 9, 1).unwrap().evaluation, two);
    assert_eq!(
        evaluate_phase(&job, &genome, 9, 2),
        Err(EvalError::Genome(LayoutError::UnknownPhase {
            phase: 2,
            count: 2
        }))
    );
}
