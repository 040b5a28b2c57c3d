//! Evaluating in a phase: the phase's pruned network and its own fitness formula.

mod common;

use protocol::message::Evaluation;
use protocol::{Job, LayoutError};
use worker::{evaluate, record, EvalError};

/// tests/jobs/pendulum-phases.toml: phase 0 runs b1 (a_theta) only, phase 1 adds b2 (a_x) and
/// scores `steps - 100 * mean_abs_x`. Genes: a_theta.function, a_theta.scale, a_x.function, a_x.scale.
fn job() -> Job {
    let path = common::repo("tests/jobs/pendulum-phases.toml");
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
    let one = evaluate(&job, &genome, 9, 0).unwrap();
    // Phase 0 prunes a_x: the same episode as the whole network with a zero x force.
    let two_without_x = evaluate(&job, &without_x, 9, 1).unwrap();
    assert_eq!(one.measurements, two_without_x.measurements);
    let two = evaluate(&job, &genome, 9, 1).unwrap();
    assert_ne!(one.measurements, two.measurements, "a_x runs in phase 1");
    assert_eq!(one.fitness, measured(&one, "steps"));
    let expected = measured(&two, "steps") - 100.0 * measured(&two, "mean_abs_x");
    assert_eq!(two.fitness, expected);
    assert_ne!(two.fitness, measured(&two, "steps"));
    // Replay of the phase's network agrees with the evaluation.
    let network = job.network(&genome, 1).unwrap();
    assert_eq!(
        record(&job, &network, 9, 1, job.steps_of(1))
            .unwrap()
            .evaluation,
        two
    );
    assert_eq!(
        evaluate(&job, &genome, 9, 2),
        Err(EvalError::Genome(LayoutError::UnknownPhase {
            phase: 2,
            count: 2
        }))
    );
}

#[test]
fn a_phase_with_steps_balances_for_at_most_that_many() {
    let path = common::repo("tests/jobs/pendulum-phases.toml");
    let text = std::fs::read_to_string(path).unwrap().replace(
        "formula = \"steps - 100 * mean_abs_x\"\n",
        "formula = \"steps - 100 * mean_abs_x\"\nsteps = 50\n",
    );
    let job = Job::parse(&text, "pendulum-phases.toml").unwrap_or_else(|e| panic!("{e}"));
    // a_x's scale 0: the same balancing in both phases, for longer than 50 steps.
    let genome = [2.5, 0.4, 0.5, 0.0];
    let one = evaluate(&job, &genome, 9, 0).unwrap();
    assert_eq!(measured(&one, "max_steps"), 3000.0);
    assert!(one.steps > 50, "{:?}", one.measurements);
    let two = evaluate(&job, &genome, 9, 1).unwrap();
    assert_eq!(measured(&two, "max_steps"), 50.0);
    assert_eq!((two.steps, measured(&two, "steps")), (50, 50.0));
    // A replay may run longer or shorter than the phase's episodes.
    let network = job.network(&genome, 1).unwrap();
    assert_eq!(
        record(&job, &network, 9, 1, job.steps_of(1))
            .unwrap()
            .evaluation,
        two
    );
    let short = record(&job, &network, 9, 1, 25).unwrap();
    assert_eq!(measured(&short.evaluation, "max_steps"), 25.0);
    assert_eq!((short.evaluation.steps, short.rows.len()), (25, 26));
}

/// tests/jobs/stepper-walk.toml (90 steps) in two phases of the whole network, the second
/// `steps = 30`.
fn stepper_in_phases() -> Job {
    let read = common::read;
    let text = read("tests/jobs/stepper-walk.toml")
        .replace("generations = 1\n", "generations = 2\n")
        .replace("[scene.measurements]\n", "[scene.measurements]\nfb_top = { sensor = \"fb.z\", reduce = \"max\" }\n")
        + "\n[[phases]]\nname = \"stand\"\nsubnetworks = []\ngenerations = 1\n\n[[phases]]\nname = \"walk\"\nsubnetworks = []\ngenerations = 1\nsteps = 30\n";
    let includes = [(
        "robots/stepper.toml".to_string(),
        read("tests/jobs/robots/stepper.toml"),
    )]
    .into_iter()
    .collect();
    Job::parse_with(&text, "stepper-walk.toml", includes).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_phase_with_steps_gives_robot_episodes_of_that_length() {
    let job = stepper_in_phases();
    assert_eq!((job.steps_of(0), job.steps_of(1)), (90, 30));
    let stand = evaluate(&job, &[], 0, 0).unwrap();
    assert_eq!((stand.steps, measured(&stand, "steps")), (90, 90.0));
    let walk = evaluate(&job, &[], 0, 1).unwrap();
    assert_eq!((walk.steps, measured(&walk, "steps")), (30, 30.0));
    assert_eq!(measured(&walk, "time"), 30.0 / 30.0);
    // fb is lifted 10 cm from 1.2 s on: after the stand phase's 90 steps, not the walk's 30.
    assert!(measured(&walk, "fb_top") < 0.06, "{:?}", walk.measurements);
    assert!(
        measured(&stand, "fb_top") > 0.14,
        "{:?}",
        stand.measurements
    );
    let network = job.network(&[], 1).unwrap();
    let replayed = record(&job, &network, 0, 1, job.steps_of(1)).unwrap();
    assert_eq!(replayed.rows.len(), 31);
    assert_eq!(replayed.evaluation, walk);
    let longer = record(&job, &network, 0, 1, 120).unwrap();
    assert_eq!((longer.evaluation.steps, longer.rows.len()), (120, 121));
    assert_eq!(
        measured(&longer.evaluation, "fb_top"),
        measured(&stand, "fb_top")
    );
    // The first 31 rows are the phase's episode (the last of them its end state: no set
    // points are applied after it).
    assert_eq!(longer.rows[..30], replayed.rows[..30]);
    let state = 1 + job.scene().sensors().len();
    assert_eq!(longer.rows[30][..state], replayed.rows[30][..state]);
}
