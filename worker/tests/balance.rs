//! The scenario jobs' hand-picked genomes balance the pole for the whole horizon (3000 steps)
//! on many evaluation seeds, and what does not balance in our model, measured.

mod common;

use common::{job, job_with};
use protocol::gene::GeneKind;
use protocol::Job;
use worker::evaluate;

/// The steps balanced on each of `seeds` evaluation seeds.
fn steps(job: &Job, genome: &[f64], seeds: u64) -> Vec<f64> {
    (0..seeds)
        .map(|s| evaluate(job, genome, s, 0).unwrap().fitness)
        .collect()
}

fn assert_feasible(job: &Job, genome: &[f64]) {
    for (g, v) in job.layout().genes().iter().zip(genome) {
        assert!(
            g.feasible.contains(*v),
            "{} = {v} is outside its feasible interval",
            g.name
        );
    }
}

fn assert_balances(name: &str, genome: &[f64]) {
    let job = job(name);
    assert_feasible(&job, genome);
    let s = steps(&job, genome, 20);
    assert!(s.iter().all(|&n| n == 3000.0), "{name}: {s:?}");
}

/// Strategy genome: function genes pick g = x (index 0 of Table 4.1) for both actions.
const X: f64 = 0.5;
const X3: f64 = 2.5;

#[test]
fn strategy_balances_at_x_max_2_5() {
    assert_balances("pendulum-strategy.toml", &[X, 0.3, X, 0.05]);
}

#[test]
fn strategy_balances_at_x_max_1() {
    assert_balances("pendulum-strategy-x1.toml", &[X, 0.3, X, 0.02]);
}

#[test]
fn pid_balances() {
    // theta: kp, ki, kd; x: kp, ki, kd.
    assert_balances("pendulum-pid.toml", &[30.0, 0.0, 5.0, 1.0, 0.0, 2.0]);
}

#[test]
fn pid_with_integral_terms_balances_too() {
    assert_balances("pendulum-pid.toml", &[40.0, 2.0, 6.0, 2.0, 0.2, 3.0]);
}

/// A hand-made box table: push right where θ + 0.1·θ̇ (in degrees, at the box's centre) + ẋ ≥ 0.
fn box_table(w_theta_dot: f64, w_x_dot: f64) -> Vec<f64> {
    let x_dot = [-1.0, 0.0, 1.0];
    let theta = [-9.0, -3.5, -0.5, 0.5, 3.5, 9.0];
    let theta_dot = [-75.0, 0.0, 75.0];
    (0..162)
        .map(|b| {
            let (v, t, w) = ((b / 3) % 3, (b / 9) % 6, b / 54);
            let s = theta[t] + w_theta_dot * theta_dot[w] + w_x_dot * x_dot[v];
            if s >= 0.0 {
                1.0
            } else {
                0.0
            }
        })
        .collect()
}

#[test]
fn a_hand_made_box_table_balances_both_dynamics() {
    let rigid = job("pendulum-boxes.toml");
    assert_eq!(rigid.layout().genes().len(), 162);
    assert_eq!(
        evaluate(&rigid, &box_table(0.1, 1.0), 0, 0)
            .unwrap()
            .fitness,
        3000.0
    );
    let classic = job("pendulum-boxes-classic.toml");
    assert_eq!(
        evaluate(&classic, &box_table(0.05, 0.0), 0, 0)
            .unwrap()
            .fitness,
        3000.0
    );
}

#[test]
fn without_hinge_damping_theta_and_x_strategies_do_not_balance() {
    // The pole mode of f = a·θ + b·x is undamped, and the 30 Hz zero-order hold makes it grow.
    let job = job_with("pendulum-strategy.toml", |t| {
        t.replace("hinge_damping = 0.02", "hinge_damping = 0.0")
    });
    for genome in [[X, 0.2, X, 0.05], [X, 0.3, X, 0.05], [X, 0.3, X, 0.1]] {
        let s = steps(&job, &genome, 5);
        assert!(s.iter().all(|&n| n < 1000.0), "{genome:?}: {s:?}");
    }
}

#[test]
fn the_thesis_cubic_strategy_does_not_balance_here() {
    // f_theta = 19.32·θ³, f_x = 3.74·x³ (§5.3.5), with F = 20: s = 0.966 and 0.187, g = x³, read
    // with θ and x normalised (as the job does), in rad and m, and in degrees and m.
    let job = job("pendulum-strategy.toml");
    assert_eq!(job.layout().genes()[0].kind, GeneKind::Discrete(5));
    let normalised = steps(&job, &[X3, 0.966, X3, 0.187], 5);
    assert!(normalised.iter().all(|&n| n < 300.0), "{normalised:?}");
    for norm in ["1.0", "0.017453292519943295"] {
        let j = job_with("pendulum-strategy.toml", |t| {
            t.replace("input_norm = 0.20944", &format!("input_norm = {norm}"))
                .replace("input_norm = 2.5 ", "input_norm = 1.0 ")
        });
        let s = steps(&j, &[X3, 0.966, X3, 0.187], 5);
        assert!(s.iter().all(|&n| n < 300.0), "input_norm {norm}: {s:?}");
    }
}
