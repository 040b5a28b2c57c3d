//! Articulated robots from description files: standing still on held motors, bit-for-bit
//! determinism, direct joint control reaching its target within the urgency, contacts, falls.

use protocol::Job;
use std::path::Path;
use std::time::Instant;
use worker::replay;

fn job(path: &str) -> Job {
    Job::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path))
        .unwrap_or_else(|e| panic!("{e}"))
}

fn measurement(e: &protocol::message::Evaluation, name: &str) -> f64 {
    e.measurements
        .iter()
        .find(|(n, _)| n == name)
        .unwrap_or_else(|| panic!("no measurement {name}"))
        .1
}

#[test]
fn quadruped_holding_zero_angles_stands_for_the_whole_episode() {
    let job = job("tests/jobs/quadruped-stand.toml");
    let started = Instant::now();
    let e = worker::evaluate(&job, &[], 0).unwrap();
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

/// The column `name` of a replay.
fn column(e: &worker::Episode, name: &str) -> Vec<f64> {
    let i = e.columns.iter().position(|c| c == name).unwrap();
    e.rows.iter().map(|r| r[i]).collect()
}

#[test]
fn an_episode_is_bit_identical_when_repeated() {
    let job = job("scenarios/arm-reach.toml");
    let genome = [0.7, -1.2, 0.4];
    let network = job.layout.decode(&genome).unwrap();
    let a = replay(&job, &network, 1).unwrap();
    let b = replay(&job, &network, 2).unwrap();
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
    let network = job.layout.decode(&[0.6, -0.8, 1.0]).unwrap();
    let e = replay(&job, &network, 0).unwrap();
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
    let e = replay(&job, &job.layout.decode(&[]).unwrap(), 0).unwrap();
    let last = |name: &str| *column(&e, name).last().unwrap();
    for k in 1..=4 {
        assert_eq!(last(&format!("foot{k}.touches.ground")), 1.0, "foot{k}");
    }
    assert_eq!(last("torso.touches.ground"), 0.0);
    assert_eq!(last("touches.ground"), 1.0);
}

#[test]
fn a_robot_whose_motors_are_off_falls() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/jobs/quadruped-stand.toml");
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
    let e = worker::evaluate(&job, &[], 0).unwrap();
    assert_eq!(measurement(&e, "fallen"), 1.0, "{:?}", e.measurements);
    assert!(measurement(&e, "fall_time") < 1.0, "{:?}", e.measurements);
    assert!(measurement(&e, "z_low") < 0.11, "{:?}", e.measurements);
}
