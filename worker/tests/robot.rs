//! Articulated robots from description files: standing still on held motors, bit-for-bit
//! determinism, direct joint control reaching its target within the urgency, contacts, falls.

use protocol::Job;
use std::path::Path;
use std::time::Instant;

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
    assert!(measurement(&e, "x").abs() < 0.01, "{:?}", e.measurements);
}
