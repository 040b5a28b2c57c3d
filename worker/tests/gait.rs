//! Gaits and falls by ground contact: the footstep counter on contact sequences, the stepper
//! robot's footsteps, distance and drift, and `fall.may_touch` ending an episode at once.

mod common;

use common::{measurement, read};
use protocol::{Includes, Job};
use worker::measure::Footsteps;

/// Footsteps counted over a contact sequence, `ab` per step: each foot's `1` touches, `0` not.
fn count(airborne: f64, dt: f64, steps: &[&str]) -> u32 {
    let mut f = Footsteps::new(airborne, dt);
    for s in steps {
        let b = s.as_bytes();
        f.update([b[0] == b'1', b[1] == b'1']);
    }
    f.count()
}

/// `n` copies of the step `s`.
fn times(n: usize, s: &'static str) -> Vec<&'static str> {
    vec![s; n]
}

#[test]
fn footsteps_alternate_and_a_foot_landing_twice_counts_once() {
    // dt 0.1 s, airborne 0.2 s: a foot must be off for 2 steps.
    let standing = times(5, "11");
    assert_eq!(count(0.2, 0.1, &standing), 0);
    // a lifts for 2 steps and lands: 1. It lands again (a bounce of the same foot): still 1.
    let mut s = [standing.clone(), times(2, "01"), times(3, "11")].concat();
    assert_eq!(count(0.2, 0.1, &s), 1);
    s.extend([times(2, "01"), times(3, "11")].concat());
    assert_eq!(count(0.2, 0.1, &s), 1);
    // Then b: 2; then a: 3; then b: 4.
    s.extend([times(2, "10"), times(1, "11")].concat());
    assert_eq!(count(0.2, 0.1, &s), 2);
    s.extend([times(4, "01"), times(1, "11")].concat());
    assert_eq!(count(0.2, 0.1, &s), 3);
    s.extend([times(2, "10"), times(1, "11")].concat());
    assert_eq!(count(0.2, 0.1, &s), 4);
    // A walk with no double support: a down while b up, and so on.
    let walk = [
        "11", "10", "10", "11", "01", "01", "11", "10", "10", "11", "01", "01", "11",
    ];
    assert_eq!(count(0.2, 0.1, &walk), 4);
}

#[test]
fn a_touch_down_needs_the_foot_off_the_ground_for_airborne_seconds() {
    let dt = 1.0 / 30.0;
    // 0.1 s at 1/30 s is 3 steps.
    let lift = |n: usize| [times(1, "11"), times(n, "01"), times(1, "11")].concat();
    assert_eq!(count(0.1, dt, &lift(2)), 0);
    assert_eq!(count(0.1, dt, &lift(3)), 1);
    assert_eq!(count(0.1001, dt, &lift(3)), 0);
    assert_eq!(count(0.1001, dt, &lift(4)), 1);
    // airborne 0: any lift of at least one step.
    assert_eq!(count(0.0, dt, &lift(1)), 1);
    assert_eq!(count(0.0, dt, &times(4, "11")), 0);
    // A short hop in between resets the time off the ground: 2 + 2 steps off is no touch-down.
    let hop = [
        times(1, "11"),
        times(2, "01"),
        times(1, "11"),
        times(2, "01"),
        times(1, "11"),
    ]
    .concat();
    assert_eq!(count(0.1, dt, &hop), 0);
}

#[test]
fn landing_from_the_start_or_with_both_feet_at_once_counts_as_described() {
    // Feet in the air from the start are not airborne until they first touch: no footstep.
    let dropped = [times(10, "00"), times(3, "11")].concat();
    assert_eq!(count(0.1, 0.1, &dropped), 0);
    // After that first contact, a lift counts.
    let then = [dropped, times(2, "10"), times(1, "11")].concat();
    assert_eq!(count(0.1, 0.1, &then), 1);
    // Both feet landing on the same step count once, credited to the foot whose turn it is:
    // hops count one footstep each.
    let hop = [times(2, "00"), times(1, "11")].concat();
    let hops = [times(1, "11"), hop.clone(), hop.clone(), hop].concat();
    assert_eq!(count(0.2, 0.1, &hops), 3);
    // a is credited with the third hop: b's next touch-down alone counts, a's does not.
    let a_again = [hops.clone(), times(2, "01"), times(1, "11")].concat();
    assert_eq!(count(0.2, 0.1, &a_again), 3);
    let after = [hops, times(2, "10"), times(1, "11")].concat();
    assert_eq!(count(0.2, 0.1, &after), 4);
}

fn stepper(edit: impl Fn(String) -> String) -> Job {
    let includes: Includes = [(
        "robots/stepper.toml".to_string(),
        read("tests/jobs/robots/stepper.toml"),
    )]
    .into_iter()
    .collect();
    let text = edit(read("tests/jobs/stepper-walk.toml"));
    Job::parse_with(&text, "tests/jobs/stepper-walk.toml", includes)
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_stepper_takes_three_alternating_footsteps() {
    let job = stepper(|j| j);
    let network = job.layout().decode(&[]).unwrap();
    let episode = worker::record(&job, &network, 0, 0, job.steps_of(0)).unwrap();
    let e = &episode.evaluation;
    assert_eq!(e.steps, 90, "{:?}", e.measurements);
    assert_eq!(measurement(e, "fallen"), 0.0);
    assert_eq!(measurement(e, "footsteps"), 3.0, "{:?}", e.measurements);
    assert_eq!(e.fitness, 3.0);
    // distance and drift are the gait body's x and y at the end minus at the start.
    assert_eq!(
        measurement(e, "distance").to_bits(),
        measurement(e, "fa_x").to_bits()
    );
    assert_eq!(
        measurement(e, "drift").to_bits(),
        measurement(e, "fa_y").to_bits()
    );
    assert!(
        measurement(e, "distance").abs() < 1e-3,
        "{:?}",
        e.measurements
    );
    // The count is the counter's over the recorded contacts (the states after each step).
    let column = |name: &str| episode.columns.iter().position(|c| c == name).unwrap();
    let (a, b) = (column("fa.touches.ground"), column("fb.touches.ground"));
    let mut steps = Footsteps::new(0.2, job.dt());
    let mut lifts = 0;
    for (before, row) in episode.rows.iter().zip(&episode.rows[1..]) {
        steps.update([row[a] != 0.0, row[b] != 0.0]);
        lifts += usize::from(before[a] == 1.0 && row[a] == 0.0);
    }
    assert_eq!(steps.count(), 3);
    // fa lifts three times, but the first on step 1, before a contact is ever recorded.
    assert_eq!(lifts, 2, "fa seen leaving the ground twice");
    // Off the ground for about 0.5 s per lift: with airborne 0.6 s none is a touch-down.
    let strict = stepper(|j| j.replace("airborne = 0.2", "airborne = 0.6"));
    let e = worker::evaluate(&strict, &[], 0, 0).unwrap();
    assert_eq!(measurement(&e, "footsteps"), 0.0, "{:?}", e.measurements);
}

#[test]
fn a_body_not_allowed_to_touch_the_ground_is_a_fall_at_the_first_step() {
    let dt = 1.0 / 30.0;
    // fb rests on the ground from the start: with only fa allowed, the robot has fallen after
    // step 1, and `stop` ends the episode there.
    let job = stepper(|j| j.replace("may_touch = [\"fa\", \"fb\"]", "may_touch = [\"fa\"]"));
    let e = worker::evaluate(&job, &[], 0, 0).unwrap();
    assert_eq!(e.steps, 1, "{:?}", e.measurements);
    assert_eq!(measurement(&e, "fallen"), 1.0);
    assert_eq!(measurement(&e, "fall_time"), dt);
    assert_eq!(measurement(&e, "steps"), 1.0);
    let none = stepper(|j| j.replace("may_touch = [\"fa\", \"fb\"]", "may_touch = []"));
    let e = worker::evaluate(&none, &[], 0, 0).unwrap();
    assert_eq!((e.steps, measurement(&e, "fallen")), (1, 1.0));
    // Without `stop` the episode goes on; the fall time stays that of the first fall.
    let on = stepper(|j| {
        j.replace(
            "may_touch = [\"fa\", \"fb\"], stop = true",
            "may_touch = [\"fa\"]",
        )
    });
    let e = worker::evaluate(&on, &[], 0, 0).unwrap();
    assert_eq!(e.steps, 90);
    assert_eq!(measurement(&e, "fallen"), 1.0);
    assert_eq!(measurement(&e, "fall_time"), dt);
}

#[test]
fn a_quadruped_whose_feet_may_not_touch_has_fallen_at_once() {
    let includes: Includes = [(
        "../../scenarios/robots/quadruped.toml".to_string(),
        read("scenarios/robots/quadruped.toml"),
    )]
    .into_iter()
    .collect();
    let job = |fall: &str| {
        let text = read("tests/jobs/quadruped-stand.toml")
            .replace("fall = { body = \"torso\", below = 0.1, tilt = 0.5 }", fall)
            .replace("steps = 300", "steps = 60");
        Job::parse_with(&text, "tests/jobs/quadruped-stand.toml", includes.clone())
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let fallen = |may_touch: &str| {
        let job = job(&format!(
            "fall = {{ body = \"torso\", may_touch = {may_touch}, stop = true }}"
        ));
        let e = worker::evaluate(&job, &[], 0, 0).unwrap();
        assert_eq!(
            measurement(&e, "fall_time"),
            f64::from(e.steps) / 30.0,
            "{may_touch}"
        );
        (e.steps, measurement(&e, "fallen"))
    };
    let legs_and_feet =
        "[\"leg1\", \"foot1\", \"leg2\", \"foot2\", \"leg3\", \"foot3\", \"leg4\", \"foot4\"]";
    assert_eq!(fallen(legs_and_feet), (60, 0.0));
    // Its feet start 3.2 mm above the ground and land on the first step.
    assert_eq!(fallen("[\"torso\"]"), (1, 1.0));
    // The legs' lower ends stay 2.1 cm above the ground: within rapier's 2 cm contact
    // prediction, but not touching (docs/robots.md, sensors), so the feet alone may touch.
    assert_eq!(
        fallen("[\"foot1\", \"foot2\", \"foot3\", \"foot4\"]"),
        (60, 0.0)
    );
}
