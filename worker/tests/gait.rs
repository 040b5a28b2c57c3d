//! Gaits and falls by ground contact: the footstep counter on contact sequences, the stepper
//! robot's footsteps, distance and drift, and `fall.may_touch` ending an episode at once.

mod common;

use common::{column, measurement, read};
use protocol::{Includes, Job};
use worker::measure::{Foot, Footsteps};
use worker::Episode;

/// Footsteps counted over a contact sequence, `ab` per step: each foot's `1` touches, `0` not;
/// a foot off the ground is 5 cm up, and every foot moves 1 cm forward per step, so every
/// touch-down after `airborne` is a step if it is the foot's turn.
fn count(airborne: f64, dt: f64, steps: &[&str]) -> u32 {
    let mut f = Footsteps::new(airborne, 0.01, 0.01, dt);
    for (k, s) in steps.iter().enumerate() {
        let foot = |c: u8| Foot {
            touches: c == b'1',
            clearance: if c == b'1' { 0.0 } else { 0.05 },
            x: 0.01 * k as f64,
        };
        let b = s.as_bytes();
        f.update([foot(b[0]), foot(b[1])]);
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

/// The feet over a sequence of control steps: per step, each foot's (touches, clearance, x).
fn feet_counted(lift: f64, advance: f64, steps: &[[(bool, f64, f64); 2]]) -> Footsteps {
    let mut f = Footsteps::new(0.1, lift, advance, 0.1);
    for s in steps {
        f.update(s.map(|(touches, clearance, x)| Foot {
            touches,
            clearance,
            x,
        }));
    }
    f
}

#[test]
fn a_touch_down_is_a_step_when_the_sole_rose_a_centimetre_and_landed_ahead() {
    let down = |x: f64| (true, 0.0, x);
    let up = |clearance: f64, x: f64| (false, clearance, x);
    // Foot a off the ground for one step (0.1 s), b standing at 0.
    let a = |off: (bool, f64, f64), land: f64| {
        [
            [down(0.0), down(0.0)],
            [off, down(0.0)],
            [down(land), down(0.0)],
        ]
    };
    let count = |steps: &[[(bool, f64, f64); 2]]| feet_counted(0.01, 0.01, steps).count();
    // 3 cm up, 10 cm ahead: a step.
    assert_eq!(count(&a(up(0.03, 0.05), 0.1)), 1);
    // A heel raised on a planted toe: off the ground, the sole's lowest point 5 mm up.
    assert_eq!(count(&a(up(0.005, 0.0), 0.0)), 0);
    // A shuffle: 10 cm ahead, 5 mm up.
    assert_eq!(count(&a(up(0.005, 0.05), 0.1)), 0);
    // Lifted 3 cm and put back 5 mm ahead, or 10 cm behind.
    assert_eq!(count(&a(up(0.03, 0.0), 0.005)), 0);
    assert_eq!(count(&a(up(0.03, -0.05), -0.1)), 0);
    // Exactly the thresholds: a step.
    assert_eq!(count(&a(up(0.01, 0.0), 0.01)), 1);
    // The height that counts is the highest while off the ground, the advance from the last
    // contact to the landing: a 4 cm high, 12 cm step, then b 2 cm up and 8 cm ahead.
    let walk = [
        [down(0.0), down(0.0)],
        [down(0.01), down(0.0)],
        [up(0.02, 0.05), down(0.0)],
        [up(0.04, 0.1), down(0.0)],
        [down(0.13), down(0.0)],
        [down(0.13), up(0.02, 0.04)],
        [down(0.13), down(0.08)],
    ];
    let f = feet_counted(0.01, 0.01, &walk);
    assert_eq!(f.count(), 2);
    assert!(
        (f.step_length() - (0.12 + 0.08) / 2.0).abs() < 1e-12,
        "{}",
        f.step_length()
    );
    assert!(
        (f.clearance() - (0.04 + 0.02) / 2.0).abs() < 1e-12,
        "{}",
        f.clearance()
    );
    // A touch-down that is no step leaves the turn where it was: a shuffles, then b steps
    // (counted, b's turn taken), then a steps.
    let turns = [
        a(up(0.005, 0.05), 0.1).to_vec(),
        vec![
            [down(0.1), down(0.0)],
            [down(0.1), up(0.03, 0.1)],
            [down(0.1), down(0.2)],
        ],
        a(up(0.03, 0.15), 0.2)[1..].to_vec(),
    ]
    .concat();
    assert_eq!(count(&turns), 2);
    // None counted: both means 0.
    let none = feet_counted(0.01, 0.01, &a(up(0.005, 0.0), 0.0));
    assert_eq!((none.step_length(), none.clearance()), (0.0, 0.0));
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

/// The feet of each recorded row after the first (the states after each step): `touches`,
/// `clearance` and `x` of `fa` and `fb`, each foot's x moved `ahead` m forward per step.
fn recorded_feet(episode: &Episode, ahead: f64) -> Vec<[Foot; 2]> {
    let col = |name: String| episode.columns.iter().position(|c| *c == name).unwrap();
    let sensors = |f: &str| ["touches.ground", "clearance", "x"].map(|q| col(format!("{f}.{q}")));
    let (a, b) = (sensors("fa"), sensors("fb"));
    let foot = |row: &[f64], [t, c, x]: [usize; 3], k: usize| Foot {
        touches: row[t] != 0.0,
        clearance: row[c],
        x: row[x] + ahead * k as f64,
    };
    (episode.rows[1..].iter().enumerate())
        .map(|(k, row)| [foot(row, a, k), foot(row, b, k)])
        .collect()
}

/// The footsteps a counter finds in `feet`.
fn counted(mut counter: Footsteps, feet: &[[Foot; 2]]) -> Footsteps {
    for f in feet {
        counter.update(*f);
    }
    counter
}

#[test]
fn the_steppers_lifts_in_place_are_no_footsteps() {
    let job = stepper(|j| j);
    let network = job.layout().decode(&[]).unwrap();
    let episode = worker::record(&job, &network, 0, 0, job.steps_of(0)).unwrap();
    let e = &episode.evaluation;
    assert_eq!(e.steps, 90, "{:?}", e.measurements);
    assert_eq!(measurement(e, "fallen"), 0.0);
    // fa, fb, fa rise 10 cm and land where they left: no step forward, no footstep.
    assert_eq!(measurement(e, "footsteps"), 0.0, "{:?}", e.measurements);
    assert_eq!(measurement(e, "step_length"), 0.0);
    assert_eq!(measurement(e, "clearance"), 0.0);
    assert_eq!(e.fitness, 0.0);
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
    // The soles' clearance: resting on the ground at the start, 10 cm up at the top of a lift.
    let clearance = column(&episode, "fa.clearance");
    assert!(clearance[0].abs() < 2e-3, "{}", clearance[0]);
    let top = clearance.iter().copied().fold(f64::MIN, f64::max);
    // (The slide's motor holds the 1 kg foot 5 mm below its target.)
    assert!((top - 0.095).abs() < 3e-3, "fa rises to {top}");
    // The count is the counter's over the recorded feet; the same contacts with every foot
    // landing further forward are 3 alternating footsteps, each 10 cm up.
    let dt = job.dt();
    let (still, ahead) = (recorded_feet(&episode, 0.0), recorded_feet(&episode, 0.01));
    assert_eq!(
        counted(Footsteps::new(0.2, 0.01, 0.01, dt), &still).count(),
        0
    );
    let forward = counted(Footsteps::new(0.2, 0.01, 0.01, dt), &ahead);
    assert_eq!(forward.count(), 3);
    assert!(
        (forward.clearance() - 0.095).abs() < 3e-3,
        "{}",
        forward.clearance()
    );
    // fa lifts three times, but the first on step 1, before a contact is ever recorded.
    let lifts = (still.iter().zip(&still[1..]))
        .filter(|(before, now)| before[0].touches && !now[0].touches)
        .count();
    assert_eq!(lifts, 2, "fa seen leaving the ground twice");
    // Off the ground for about 0.5 s per lift: with airborne 0.6 s none is a touch-down; with
    // a lift of 20 cm none rose enough.
    assert_eq!(
        counted(Footsteps::new(0.6, 0.01, 0.01, dt), &ahead).count(),
        0
    );
    assert_eq!(
        counted(Footsteps::new(0.2, 0.2, 0.01, dt), &ahead).count(),
        0
    );
}

/// The walker: the stepper's feet on slides along x too (a carriage per foot between the beam
/// and the foot's vertical slide), walked through `moves` (channel, target), each 0.3 s and
/// triggered by the end of the one before.
fn walker(moves: &[(&str, f64)], steps: u32) -> Job {
    let foot = |f: &str, y: f64| {
        format!(
            r#"
[[bodies]]
name = "c{f}"
shape = "box"
size = [0.02, 0.02, 0.02]
position = [0.0, {y}, 0.3]
mass = 0.1
collides = false

[[bodies]]
name = "f{f}"
shape = "box"
size = [0.1, 0.1, 0.1]
position = [0.0, {y}, 0.05]
mass = 1.0

[[joints]]
name = "x{f}"
type = "prismatic"
parent = "beam"
child = "c{f}"
anchor = [0.0, {y}, 0.3]
axes = [[1.0, 0.0, 0.0]]
limits = [[-0.5, 0.5]]
stiffness = 2000.0
motor_damping = 100.0
max_torque = 100.0

[[joints]]
name = "j{f}"
type = "prismatic"
parent = "c{f}"
child = "f{f}"
anchor = [0.0, {y}, 0.05]
axes = [[0.0, 0.0, 1.0]]
limits = [[-0.05, 0.2]]
stiffness = 2000.0
motor_damping = 100.0
max_torque = 100.0
"#
        )
    };
    let robot = format!(
        "name = \"walker\"\n[[bodies]]\nname = \"beam\"\nshape = \"box\"\nsize = [0.2, 0.5, 0.05]\nposition = [0.0, 0.0, 0.5]\nfixed = true\ncollides = false\n{}{}",
        foot("a", -0.15),
        foot("b", 0.15)
    );
    let mut job = format!(
        "name = \"walker\"\nseed = 1\n[scene]\nkind = \"robot\"\nrobot = \"walker.toml\"\nfall = {{ body = \"beam\", may_touch = [\"fa\", \"fb\"], stop = true }}\n[scene.gait]\nbody = \"fa\"\nfeet = [\"fa\", \"fb\"]\nairborne = 0.2\n[simulation]\nsteps = {steps}\n[fitness]\nformula = \"footsteps\"\n[ga]\npopulation = 4\ngenerations = 1\ncrossover = {{ p = 0.0, alpha = 0.1 }}\nmutation = {{ p = 0.0 }}\n[network]\n"
    );
    for (i, (channel, target)) in moves.iter().enumerate() {
        job += &format!(
            "[[network.actions]]\nname = \"m{i}\"\ntype = \"direct\"\nchannel = \"{channel}.axis1\"\ntarget = {{ fixed = {target:?} }}\nurgency = {{ fixed = 0.3 }}\nmax_torque = {{ fixed = 100.0 }}\n"
        );
        let (from, value) = if i == 0 {
            ("root".to_string(), 0.0)
        } else {
            (format!("m{}", i - 1), 1.0)
        };
        job += &format!(
            "[[network.vectors]]\nfrom = \"{from}\"\nto = \"m{i}\"\nvalue = {{ fixed = {value:?} }}\n"
        );
    }
    let includes: Includes = [("walker.toml".to_string(), robot)].into_iter().collect();
    Job::parse_with(&job, "walker.toml", includes).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn a_footstep_rises_a_centimetre_and_lands_ahead() {
    let (up, down, shuffle) = (0.05, -0.01, 0.01);
    let moves = [
        // fa stands for 0.3 s (a foot lifted before it first touched would take no step).
        ("ja", 0.0),
        // fa steps 10 cm: a footstep.
        ("ja", up),
        ("xa", 0.1),
        ("ja", down),
        // fb shuffles 10 cm forward 5 mm above the ground: none.
        ("jb", shuffle),
        ("xb", 0.1),
        ("jb", down),
        // fa is lifted 5 cm and put back where it was: none.
        ("ja", up),
        ("ja", down),
        // fb steps 5 cm backwards: none.
        ("jb", up),
        ("xb", 0.05),
        ("jb", down),
        // fb steps 15 cm, then fa 10 cm: two footsteps.
        ("jb", up),
        ("xb", 0.2),
        ("jb", down),
        ("ja", up),
        ("xa", 0.2),
        ("ja", down),
    ];
    let job = walker(&moves, 190);
    let network = job.layout().decode(&[]).unwrap();
    let episode = worker::record(&job, &network, 0, 0, job.steps_of(0)).unwrap();
    let e = &episode.evaluation;
    eprintln!("{:?}", e.measurements);
    let (xa, xb, ca, cb) = (
        column(&episode, "fa.x"),
        column(&episode, "fb.x"),
        column(&episode, "fa.clearance"),
        column(&episode, "fb.clearance"),
    );
    let (ta, tb) = (
        column(&episode, "fa.touches.ground"),
        column(&episode, "fb.touches.ground"),
    );
    for k in (0..xa.len()).step_by(3) {
        eprintln!(
            "{k} a {:.4} {:.4} {} b {:.4} {:.4} {}",
            xa[k], ca[k], ta[k], xb[k], cb[k], tb[k]
        );
    }
    assert_eq!(
        (e.steps, measurement(e, "fallen")),
        (190, 0.0),
        "{:?}",
        e.measurements
    );
    assert_eq!(measurement(e, "footsteps"), 3.0, "{:?}", e.measurements);
    let length = measurement(e, "step_length");
    assert!((length - (0.1 + 0.15 + 0.1) / 3.0).abs() < 3e-3, "{length}");
    let clearance = measurement(e, "clearance");
    assert!((clearance - (up - 0.005)).abs() < 2e-3, "{clearance}");
    assert!(
        (measurement(e, "distance") - 0.2).abs() < 3e-3,
        "{:?}",
        e.measurements
    );
    // Counted as before (any alternating touch-down after 0.2 s off the ground), the shuffle,
    // the lift in place and the step back were footsteps too: 5.
    let (ta, tb) = (
        column(&episode, "fa.touches.ground"),
        column(&episode, "fb.touches.ground"),
    );
    let mut before = Footsteps::new(0.2, f64::NEG_INFINITY, f64::NEG_INFINITY, job.dt());
    for k in 1..ta.len() {
        let foot = |t: f64| Foot {
            touches: t != 0.0,
            clearance: 0.0,
            x: k as f64,
        };
        before.update([foot(ta[k]), foot(tb[k])]);
    }
    assert_eq!(before.count(), 5);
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
