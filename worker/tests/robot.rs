//! Articulated robots from description files: standing still on held motors, bit-for-bit
//! determinism, direct joint control reaching its target within the urgency, contacts, falls.

use protocol::Job;
use std::time::Instant;
use worker::record;

mod common;

use common::column;
use common::{measurement, repo_job as job};

#[test]
fn quadruped_holding_zero_angles_stands_for_the_whole_episode() {
    let job = job("tests/jobs/quadruped-stand.toml");
    let started = Instant::now();
    let e = worker::evaluate(&job, &[], 0, 0).unwrap();
    let took = started.elapsed();
    eprintln!(
        "quadruped stand: {:?} for {} steps ({:.0} steps/s); {:?}",
        took,
        e.steps,
        f64::from(e.steps) / took.as_secs_f64(),
        e.measurements
    );
    assert!(!e.exploded);
    assert_eq!(e.steps, 300);
    assert_eq!(measurement(&e, "fallen"), 0.0);
    assert!(measurement(&e, "z_low") > 0.15, "{:?}", e.measurements);
    assert!(measurement(&e, "tilt_high") < 0.05, "{:?}", e.measurements);
    // No creep: a solver artefact here is fitness that evolution would exploit (eq. 4.8).
    assert!(measurement(&e, "x").abs() < 0.002, "{:?}", e.measurements);
    assert!(measurement(&e, "y").abs() < 0.002, "{:?}", e.measurements);
    assert!(
        measurement(&e, "theta").abs() < 0.002,
        "{:?}",
        e.measurements
    );
}

#[test]
fn an_episode_is_bit_identical_when_repeated() {
    let job = job("scenarios/arm-reach.toml");
    let genome = [0.7, -1.2, 0.4];
    let network = job.layout().decode(&genome).unwrap();
    let a = record(&job, &network, 1, 0, job.steps_of(0)).unwrap();
    let b = record(&job, &network, 2, 0, job.steps_of(0)).unwrap();
    assert_eq!(a.rows.len(), 151);
    let bits = |e: &worker::Episode| -> Vec<u64> {
        e.rows.iter().flatten().map(|v| v.to_bits()).collect()
    };
    assert_eq!(bits(&a), bits(&b));
    assert_eq!(
        a.evaluation.fitness.to_bits(),
        b.evaluation.fitness.to_bits()
    );
}

#[test]
fn hold_drives_the_axis_to_its_target_within_the_urgency_then_holds_it() {
    let job = job("scenarios/arm-reach.toml");
    // a1 to 0.6 rad over 2 s from t = 0; a2 (v1 = 1: after a1 ends) to -0.8 rad from t = 2 s.
    let network = job.layout().decode(&[0.6, -0.8, 1.0]).unwrap();
    let e = record(&job, &network, 0, 0, job.steps_of(0)).unwrap();
    let (t, q1, q2) = (
        column(&e, "time"),
        column(&e, "j1.axis1.angle"),
        column(&e, "j2.axis1.angle"),
    );
    let at = |s: f64| t.iter().position(|x| (x - s).abs() < 1e-6).unwrap();
    // Halfway through its urgency the set point is halfway: the joint follows it closely.
    assert!(
        (q1[at(1.0)] - 0.3).abs() < 0.06,
        "q1(1 s) = {}",
        q1[at(1.0)]
    );
    // At the end of the urgency it is at the target (within the sag of a finite-gain motor
    // under gravity), and it stays there.
    for s in [2.0, 3.0, 5.0] {
        assert!((q1[at(s)] - 0.6).abs() < 0.06, "q1({s} s) = {}", q1[at(s)]);
    }
    // a2 waits for a1: j2 holds its start angle 0 for the first 2 s, then moves.
    assert!(q2[at(1.9)].abs() < 0.03, "q2(1.9 s) = {}", q2[at(1.9)]);
    assert!(
        (q2[at(3.0)] + 0.4).abs() < 0.08,
        "q2(3 s) = {}",
        q2[at(3.0)]
    );
    assert!(
        (q2[at(5.0)] + 0.8).abs() < 0.06,
        "q2(5 s) = {}",
        q2[at(5.0)]
    );
}

#[test]
fn feet_touch_the_ground_and_the_torso_does_not() {
    let job = job("tests/jobs/quadruped-stand.toml");
    let e = record(
        &job,
        &job.layout().decode(&[]).unwrap(),
        0,
        0,
        job.steps_of(0),
    )
    .unwrap();
    let last = |name: &str| *column(&e, name).last().unwrap();
    for k in 1..=4 {
        assert_eq!(last(&format!("foot{k}.touches.ground")), 1.0, "foot{k}");
    }
    assert_eq!(last("torso.touches.ground"), 0.0);
    assert_eq!(last("touches.ground"), 1.0);
}

#[test]
fn a_robot_whose_motors_are_off_falls() {
    let path = common::repo("tests/jobs/quadruped-stand.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let robot_path = "../../scenarios/robots/quadruped.toml";
    let robot = std::fs::read_to_string(path.parent().unwrap().join(robot_path)).unwrap();
    // Free hips on friction 1 stand (the flat feet resist turning and cannot slide apart): on
    // a frictionless floor the legs must splay and the torso drop.
    let limp = robot
        .replace("armature = 0.002", "armature = 0.002\nstart = \"free\"")
        .replace("[ground]\nfriction = 1.0", "[ground]\nfriction = 0.0")
        .replace("mass = 0.1\n", "mass = 0.1\nfriction = 0.0\n")
        .replace("mass = 0.3\n", "mass = 0.3\nfriction = 0.0\n");
    assert_ne!(limp, robot);
    let includes = [(robot_path.to_string(), limp)].into_iter().collect();
    // Fallen: the torso 5 cm lower than standing (0.19 m).
    let text = text.replace("below = 0.1,", "below = 0.14,");
    assert!(text.contains("below = 0.14,"));
    let job = Job::parse_with(&text, "limp.toml", includes).unwrap();
    let e = worker::evaluate(&job, &[], 0, 0).unwrap();
    assert_eq!(measurement(&e, "fallen"), 1.0, "{:?}", e.measurements);
    assert!(measurement(&e, "fall_time") < 1.0, "{:?}", e.measurements);
    assert!(measurement(&e, "z_low") < 0.11, "{:?}", e.measurements);
}

#[test]
fn measurements_scale_and_reduce_the_states_from_their_start_time() {
    let path = common::repo("tests/jobs/quadruped-stand.toml");
    let robot_path = "../../scenarios/robots/quadruped.toml";
    let robot = std::fs::read_to_string(path.parent().unwrap().join(robot_path)).unwrap();
    let includes = [(robot_path.to_string(), robot)].into_iter().collect();
    let extra = [
        (
            "x_units",
            "reduce = \"delta\", sensor = \"torso.x\", scale = 15.625",
        ),
        ("z_end", "reduce = \"end\""),
        ("z_start5", "reduce = \"start\", from = 5.0"),
        ("z_start501", "reduce = \"start\", from = 5.01"),
        ("z_delta5", "reduce = \"delta\", from = 5.0"),
        ("z_sum5", "reduce = \"sum\", from = 5.0"),
        ("z_mean5", "reduce = \"mean\", from = 5.0, scale = -2.0"),
        ("z_max5", "reduce = \"max\", from = 5.0"),
        ("z_min5", "reduce = \"min\", from = 5.0"),
        ("z_sum0", "reduce = \"sum\""),
        ("z_max0", "reduce = \"max\""),
        ("z_late_start", "reduce = \"start\", from = 20.0"),
        ("z_late_delta", "reduce = \"delta\", from = 20.0"),
        ("z_late_sum", "reduce = \"sum\", from = 20.0, scale = 3.0"),
        ("z_late_mean", "reduce = \"mean\", from = 20.0"),
        ("z_late_min", "reduce = \"min\", from = 20.0"),
        ("z_last", "reduce = \"mean\", from = 10.0"),
        ("z_win_mean", "reduce = \"mean\", from = 5.0, to = 6.0"),
        ("z_win_delta", "reduce = \"delta\", from = 5.0, to = 6.01"),
        ("z_win_end", "reduce = \"end\", to = 2.0"),
        ("z_win_max", "reduce = \"max\", to = 0.0"),
        ("z_win_late", "reduce = \"end\", from = 8.0, to = 30.0"),
    ];
    let lines: String = extra
        .iter()
        .map(|(name, keys)| {
            let sensor = if keys.contains("sensor") {
                ""
            } else {
                "sensor = \"torso.z\", "
            };
            format!("{name} = {{ {sensor}{keys} }}\n")
        })
        .collect();
    let text = std::fs::read_to_string(&path).unwrap().replace(
        "[scene.measurements]\n",
        &format!("[scene.measurements]\n{lines}"),
    );
    let job = Job::parse_with(&text, "stand.toml", includes).unwrap_or_else(|e| panic!("{e}"));
    let e = record(
        &job,
        &job.layout().decode(&[]).unwrap(),
        0,
        0,
        job.steps_of(0),
    )
    .unwrap();
    let m = |name: &str| measurement(&e.evaluation, name);
    // Row k is the state at k/30 s: the start state, then the state after each of 300 steps.
    let (z, x) = (column(&e, "torso.z"), column(&e, "torso.x"));
    assert_eq!(z.len(), 301);
    let bits = |v: f64| v.to_bits();
    let sum = |from: usize| z[from..].iter().fold(0.0, |s, v| s + v);
    let max = |from: usize| z[from..].iter().copied().fold(f64::MIN, f64::max);
    let min = |from: usize| z[from..].iter().copied().fold(f64::MAX, f64::min);
    assert_eq!(bits(m("x_units")), bits((x[300] - x[0]) * 15.625));
    assert_eq!(bits(m("x_units")), bits(m("x") * 15.625));
    assert_eq!(bits(m("z_end")), bits(z[300]));
    // From 5 s: state 150 is the start; 5.01 s: the first state at or after it, 151.
    assert_eq!(bits(m("z_start5")), bits(z[150]));
    assert_eq!(bits(m("z_start501")), bits(z[151]));
    assert_eq!(bits(m("z_delta5")), bits(z[300] - z[150]));
    assert_eq!(bits(m("z_sum5")), bits(sum(150)));
    assert_eq!(bits(m("z_mean5")), bits(sum(150) / 151.0 * -2.0));
    assert_eq!(bits(m("z_max5")), bits(max(150)));
    assert_eq!(bits(m("z_min5")), bits(min(150)));
    // From 0: the sum and the mean are over the states after each step, max and min include
    // the start state, as before.
    assert_eq!(bits(m("z_sum0")), bits(sum(1)));
    assert_eq!(bits(m("z_max0")), bits(max(0)));
    assert_eq!(bits(m("z_low")), bits(min(0)));
    assert_ne!(max(150), max(0), "the start is the highest state");
    // After the end (20 s of a 10 s episode): the last state alone.
    assert_eq!(bits(m("z_late_start")), bits(z[300]));
    assert_eq!(m("z_late_delta"), 0.0);
    assert_eq!(bits(m("z_late_sum")), bits(z[300] * 3.0));
    assert_eq!(bits(m("z_late_mean")), bits(z[300]));
    assert_eq!(bits(m("z_late_min")), bits(z[300]));
    // Exactly at the end (10 s): the last state too.
    assert_eq!(bits(m("z_last")), bits(z[300]));
    // Windows: from state 150 to state 180 (6 s); 6.01 s ends at the last state before it, 180.
    let window = z[150..=180].iter().fold(0.0, |s, v| s + v);
    assert_eq!(bits(m("z_win_mean")), bits(window / 31.0));
    assert_eq!(bits(m("z_win_delta")), bits(z[180] - z[150]));
    assert_eq!(bits(m("z_win_end")), bits(z[60]));
    assert_eq!(
        bits(m("z_win_max")),
        bits(z[0]),
        "to = 0: the start state alone"
    );
    assert_eq!(
        bits(m("z_win_late")),
        bits(z[300]),
        "a window past the end stops there"
    );
}

/// The arm-reach job with `[scene]` extended by `line`.
fn arm_reach_with(line: &str) -> Job {
    let dir = common::repo("scenarios");
    let text = std::fs::read_to_string(dir.join("arm-reach.toml"))
        .unwrap()
        .replace(
            "solver_iterations = 4\n",
            &format!("solver_iterations = 4\n{line}\n"),
        );
    let robot = std::fs::read_to_string(dir.join("robots/arm.toml")).unwrap();
    let includes = [("robots/arm.toml".to_string(), robot)]
        .into_iter()
        .collect();
    Job::parse_with(&text, "scenarios/arm-reach.toml", includes).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_smooth_hold_starts_and_arrives_at_rest_and_is_halfway_at_half_time() {
    // a1 to 0.6 rad over 2 s from t = 0, as in the linear test above.
    let genome = [0.6, -0.8, 1.0];
    let replay_of = |job: &Job| {
        record(
            job,
            &job.layout().decode(&genome).unwrap(),
            0,
            0,
            job.steps_of(0),
        )
        .unwrap()
    };
    let linear = replay_of(&arm_reach_with(""));
    assert_eq!(
        linear.rows,
        replay_of(&arm_reach_with("hold_profile = \"linear\"")).rows,
        "linear is the default"
    );
    let smooth = replay_of(&arm_reach_with("hold_profile = \"smooth\""));
    let t = column(&smooth, "time");
    let at = |s: f64| t.iter().position(|x| (x - s).abs() < 1e-6).unwrap();
    let (q, rate) = (
        column(&smooth, "j1.axis1.angle"),
        column(&smooth, "j1.axis1.rate"),
    );
    let (ql, rate_l) = (
        column(&linear, "j1.axis1.angle"),
        column(&linear, "j1.axis1.rate"),
    );
    // 3s² - 2s³: 15.6 % of the way at a quarter of the urgency (linear: 25 %), half at half.
    assert!(
        (q[at(0.5)] - 0.094).abs() < 0.03,
        "q(0.5 s) = {}",
        q[at(0.5)]
    );
    assert!(
        q[at(0.5)] < ql[at(0.5)] - 0.03,
        "{} vs linear {}",
        q[at(0.5)],
        ql[at(0.5)]
    );
    assert!((q[at(1.0)] - 0.3).abs() < 0.06, "q(1 s) = {}", q[at(1.0)]);
    // It leaves and arrives slowly: the linear hold starts at 0.3 rad/s and stops from it.
    assert!(rate[at(0.1)].abs() < 0.1, "rate(0.1 s) = {}", rate[at(0.1)]);
    assert!(
        rate_l[at(0.1)] > 0.2,
        "linear rate(0.1 s) = {}",
        rate_l[at(0.1)]
    );
    assert!(rate[at(1.9)].abs() < 0.1, "rate(1.9 s) = {}", rate[at(1.9)]);
    assert!((q[at(3.0)] - 0.6).abs() < 0.06, "q(3 s) = {}", q[at(3.0)]);
}
