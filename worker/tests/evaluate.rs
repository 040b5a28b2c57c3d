//! `evaluate` and `replay`: determinism, measurements, errors, and no panic on any finite genome.

mod common;

use common::{job, job_with};
use protocol::scene::Scene;
use protocol::{Job, LayoutError};
use worker::{evaluate, record, EvalError, SIMULATOR};

const GENOME: [f64; 4] = [0.5, 0.3, 0.5, 0.05];

#[test]
fn evaluation_is_deterministic_and_seeded() {
    let job = job("pendulum-strategy.toml");
    let short = job_with("pendulum-strategy.toml", |t| {
        t.replace("steps = 3000", "steps = 200")
    });
    let bits = |e: &protocol::message::Evaluation| {
        e.measurements
            .iter()
            .map(|(n, v)| (n.clone(), v.to_bits()))
            .collect::<Vec<_>>()
    };
    let (a, b) = (
        evaluate(&short, &GENOME, 7, 0).unwrap(),
        evaluate(&short, &GENOME, 7, 0).unwrap(),
    );
    assert_eq!(bits(&a), bits(&b));
    let c = evaluate(&short, &GENOME, 8, 0).unwrap();
    assert_ne!(bits(&a), bits(&c), "another seed, another initial state");
    let names: Vec<&str> = a.measurements.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, job.scene().measurements());
    assert_eq!(a.steps, 200);
    assert!(!a.exploded);
}

#[test]
fn replay_records_the_same_episode() {
    let job = job_with("pendulum-strategy.toml", |t| {
        t.replace("steps = 3000", "steps = 300")
    });
    for genome in [GENOME, [2.5, 0.9, 0.5, 0.0]] {
        let network = job.layout().decode(&genome).unwrap();
        let episode = record(&job, &network, 3, 0, job.steps_of(0)).unwrap();
        let evaluation = evaluate(&job, &genome, 3, 0).unwrap();
        assert_eq!(episode.evaluation, evaluation);
        assert_eq!(
            episode.columns,
            ["time", "x", "x_dot", "theta", "theta_dot", "force"]
        );
        assert_eq!(episode.rows.len(), evaluation.steps as usize + 1);
        let last = episode.rows.last().unwrap();
        let final_x = evaluation
            .measurements
            .iter()
            .find(|(n, _)| n == "final_x")
            .unwrap()
            .1;
        assert_eq!(last[1], final_x);
        // Row k: time k·dt, and the force the network computed from that row's state.
        let row = &episode.rows[10];
        assert!((row[0] - 10.0 / 30.0).abs() < 1e-12);
        assert!(episode.rows.iter().all(|r| r.len() == 6));
    }
}

#[test]
fn failure_ends_the_episode_and_is_measured() {
    let job = job("pendulum-strategy.toml");
    // No force at all: the pole falls within a couple of seconds.
    let e = evaluate(&job, &[0.5, 0.0, 0.5, 0.0], 1, 0).unwrap();
    let m = |name: &str| e.measurements.iter().find(|(n, _)| n == name).unwrap().1;
    assert!(m("steps") > 10.0 && m("steps") < 200.0, "{e:?}");
    assert_eq!(e.fitness, m("steps"));
    assert_eq!(
        e.steps as f64,
        m("steps") + 1.0,
        "the failing step is taken, not counted"
    );
    assert!(m("final_theta").abs() > 12f64.to_radians());
    assert!((m("time") - m("steps") / 30.0).abs() < 1e-12);
    assert_eq!(m("max_steps"), 3000.0);
}

#[test]
fn bad_genomes_are_errors_with_their_values() {
    let job = job("pendulum-strategy.toml");
    let e = evaluate(&job, &[0.5, 0.3], 0, 0).unwrap_err();
    assert_eq!(
        e,
        EvalError::Genome(LayoutError::GenomeLength {
            expected: 4,
            found: 2
        })
    );
    assert!(
        e.to_string().contains("2 genes") && e.to_string().contains('4'),
        "{e}"
    );
    let e = evaluate(&job, &[0.5, f64::NAN, 0.5, 0.0], 0, 0).unwrap_err();
    assert!(e.to_string().contains("a_theta.scale"), "{e}");
}

#[test]
fn extreme_finite_genomes_never_panic() {
    let extremes = [
        0.0,
        -0.0,
        1e-300,
        -1e-300,
        1e10,
        -1e10,
        1e300,
        -1e300,
        f64::MAX,
        f64::MIN,
    ];
    let jobs = [
        job_with("pendulum-strategy.toml", |t| {
            t.replace("steps = 3000", "steps = 100")
        }),
        job_with("pendulum-strategy.toml", |t| {
            t.replace("steps = 3000", "steps = 100")
                .replace("\"rigid-body\"", "\"classic\"")
        }),
        job_with("pendulum-pid.toml", |t| {
            t.replace("steps = 3000", "steps = 100")
        }),
    ];
    for job in &jobs {
        let n = job.layout().genes().len();
        for (i, &v) in extremes.iter().enumerate() {
            for (k, &w) in extremes.iter().enumerate() {
                let genome: Vec<f64> = (0..n)
                    .map(|g| if (g + i) % 2 == 0 { v } else { w })
                    .collect();
                let e = evaluate(job, &genome, (i * 31 + k) as u64, 0).unwrap();
                assert!(e.fitness.is_finite(), "{genome:?}: {e:?}");
                assert!(
                    e.measurements.iter().all(|(_, v)| !v.is_nan()) || e.exploded,
                    "{genome:?}: {e:?}"
                );
            }
        }
    }
}

#[test]
fn a_blown_up_simulation_gets_the_worst_fitness() {
    for dynamics in ["rigid-body", "classic"] {
        let job = job_with("pendulum-strategy.toml", |t| {
            t.replace("\"rigid-body\"", &format!("\"{dynamics}\""))
                .replace("formula = \"steps\"", "formula = \"steps\"\nworst = -1")
        });
        // s·F overflows to infinity: the force is not finite on the first step.
        let e = evaluate(&job, &[0.5, 1e308, 0.5, 0.0], 2, 0).unwrap();
        assert!(e.exploded, "{dynamics}: {e:?}");
        assert_eq!(e.fitness, -1.0);
    }
}

#[test]
fn a_non_finite_formula_gets_the_worst_fitness_without_exploding() {
    let job = job_with("pendulum-strategy.toml", |t| {
        t.replace("steps = 3000", "steps = 50").replace(
            "formula = \"steps\"",
            "formula = \"1 / (steps - 50)\"\nworst = -7",
        )
    });
    let e = evaluate(&job, &[0.5, 0.3, 0.5, 0.05], 0, 0).unwrap();
    assert_eq!(e.fitness, -7.0);
    assert!(!e.exploded);
}

#[test]
fn classic_jobs_evaluate_at_their_own_step() {
    let job = job("pendulum-boxes-classic.toml");
    assert!(matches!(job.scene(), Scene::CartPole(_)));
    assert_eq!(job.dt(), 0.02);
    let e = evaluate(&job, &[1.0; 162], 0, 0).unwrap();
    // Always pushing right: the pole falls back within a second.
    assert!(e.fitness > 0.0 && e.fitness < 50.0, "{e:?}");
}

#[test]
fn simulator_names_the_locked_rapier_version() {
    let lock = common::read("Cargo.lock");
    let at = lock
        .find("name = \"rapier3d\"\nversion = \"")
        .expect("rapier3d in Cargo.lock");
    let version = lock[at..]
        .lines()
        .nth(1)
        .unwrap()
        .trim_start_matches("version = ")
        .trim_matches('"');
    assert!(
        SIMULATOR.starts_with(&format!("rapier3d-{version}/")),
        "{SIMULATOR} vs {version}"
    );
    assert!(SIMULATOR.contains("enhanced-determinism"));
}

#[test]
fn a_scene_without_dynamics_is_refused_with_a_clear_error() {
    let job = Job::load(&common::repo("tests/jobs/quadruped-guided.toml")).unwrap();
    let genome: Vec<f64> = job.layout().genes().iter().map(|g| g.init.lo).collect();
    let e = evaluate(&job, &genome, 1, 0).unwrap_err();
    assert_eq!(e, EvalError::NoDynamics("channels"));
    assert!(
        e.to_string()
            .contains("scene kind `channels` has no dynamics"),
        "{e}"
    );
}
