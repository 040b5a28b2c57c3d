//! `[trials]` in job files: a full table loads, and every bad value is refused with the file, the
//! line of its key and what is wrong.

mod common;

use protocol::trials::{Reduce, Vary};
use protocol::Job;

const TRIALS: &str = r#"
[trials]
count = 5
reduce = { quantile = 0.25 }
vary = "each-generation"
mass = [0.95, 1.05]
friction = [0.6, 1.0]
slope = 2.0
start_jitter = 0.01
sensor_noise = { angle = 0.005, rate = 0.05 }
actuator_noise = { target = 0.005 }
motor = [0.9, 1.1]
push = { body = "torso", impulse = [0, 15], from = 4.0, to = 18.0 }
delay = [0, 1]
"#;

/// The quadruped stand job (a robot scene) with `trials` appended.
fn quadruped(trials: &str) -> Result<Job, String> {
    let text = common::read("tests/jobs/quadruped-stand.toml") + trials;
    let includes = [(
        "../../scenarios/robots/quadruped.toml".to_string(),
        common::read("scenarios/robots/quadruped.toml"),
    )]
    .into_iter()
    .collect();
    Job::parse_with(&text, "tests/jobs/quadruped-stand.toml", includes).map_err(|e| e.to_string())
}

/// The pendulum strategy job (a cart-pole) with `trials` appended.
fn pendulum(trials: &str) -> Result<Job, String> {
    let text = common::read("scenarios/pendulum-strategy.toml") + trials;
    Job::parse(&text, "pendulum.toml").map_err(|e| e.to_string())
}

#[test]
fn a_full_trials_table_loads_and_a_job_without_has_one_trial() {
    let job = quadruped(TRIALS).unwrap_or_else(|e| panic!("{e}"));
    let t = job.trials().expect("trials");
    assert_eq!(
        (t.count, t.reduce, t.vary),
        (5, Reduce::Quantile(0.25), Vary::EachGeneration)
    );
    assert_eq!(t.mass, Some([0.95, 1.05]));
    assert_eq!(t.sensor_noise.angle, 0.005);
    assert_eq!(t.sensor_noise.position, 0.0, "unset kinds have no noise");
    assert_eq!(job.trial_count(), 5);
    let plain = quadruped("").unwrap();
    assert!(plain.trials().is_none());
    assert_eq!(plain.trial_count(), 1);
    let noisy = pendulum("[trials]\ncount = 3\nmass = [0.9, 1.1]\ndelay = [1, 2]\n").unwrap();
    assert_eq!(noisy.trial_count(), 3);
}

/// The error of the quadruped job with the line `key = value` in its `[trials]` replaced.
fn refused_with(key: &str, line: &str) -> String {
    let table = TRIALS.to_string();
    let old = table
        .lines()
        .find(|l| l.starts_with(&format!("{key} =")))
        .unwrap();
    quadruped(&table.replace(old, line)).expect_err("should be refused")
}

#[test]
fn bad_trials_are_refused_with_the_line_of_their_key_and_the_value() {
    let text = common::read("tests/jobs/quadruped-stand.toml") + TRIALS;
    let line_of = |key: &str| {
        let from = text.find("[trials]").unwrap();
        let at = from + text[from..].find(&format!("{key} =")).unwrap();
        protocol::Source::new("", &text).line_at(at)
    };
    for (key, bad, says) in [
        (
            "count",
            "count = 0",
            "trials.count must be in 1..=1000, found 0",
        ),
        (
            "reduce",
            "reduce = { quantile = 1.5 }",
            "a quantile must be in [0, 1], found 1.5",
        ),
        ("mass", "mass = [0.0, 1.1]", "0 makes a body weightless"),
        (
            "mass",
            "mass = [1.1, 0.9]",
            "finite lo <= hi, found [1.1, 0.9]",
        ),
        (
            "friction",
            "friction = [-0.1, 1.0]",
            "a friction coefficient must be >= 0",
        ),
        (
            "slope",
            "slope = 60.0",
            "trials.slope must be in [0, 45) degrees, found 60",
        ),
        (
            "start_jitter",
            "start_jitter = -0.01",
            "trials.start_jitter must be a number >= 0, found -0.01",
        ),
        (
            "sensor_noise",
            "sensor_noise = { angle = -1.0 }",
            "trials.sensor_noise.angle must be a number >= 0, found -1",
        ),
        ("motor", "motor = [-1.0, 1.0]", "a scale must be >= 0"),
        (
            "push",
            "push = { body = \"wing\", impulse = [0, 15], from = 4.0, to = 18.0 }",
            "trials.push.body `wing` is not a body of the robot",
        ),
        (
            "push",
            "push = { body = \"torso\", impulse = [0, 15], from = 9.0, to = 8.0 }",
            "from <= to",
        ),
        ("delay", "delay = [2, 1]", "lo <= hi <= 100, found [2, 1]"),
    ] {
        let e = refused_with(key, bad);
        assert!(e.contains(says), "{key}: {e}");
        let at = format!("tests/jobs/quadruped-stand.toml:{}:", line_of(key));
        assert!(e.starts_with(&at), "{key}: {e} (expected {at})");
    }
}

#[test]
fn unknown_keys_and_sensor_kinds_are_refused_by_name() {
    let e = refused_with("sensor_noise", "sensor_noise = { smell = 0.1 }");
    assert!(e.contains("unknown field `smell`"), "{e}");
    assert!(e.contains("`position`, `velocity`, `angle`, `rate`"), "{e}");
    let e = quadruped("[trials]\ncount = 2\nwind = 3.0\n").unwrap_err();
    assert!(e.contains("unknown field `wind`"), "{e}");
}

#[test]
fn a_cart_pole_refuses_what_it_cannot_vary() {
    for key in [
        "friction = [0.5, 1.0]",
        "slope = 1.0",
        "start_jitter = 0.1",
        "motor = [1, 1]",
    ] {
        let e = pendulum(&format!("[trials]\ncount = 2\n{key}\n")).unwrap_err();
        let name = key.split(' ').next().unwrap();
        assert!(
            e.contains(&format!("trials.{name} does not apply to a cart-pole")),
            "{e}"
        );
    }
}
