//! Randomised trials (worker/src/trials.rs): each variation of `[trials]` changes the episode,
//! and only with trials; a trial repeated is the same to the bit; seeds draw different
//! conditions, in the documented order and streams; noise reaches the measurements only through
//! the controller; a push moves the robot; a delay shifts what the controller reads.

mod common;

use common::{column, measurement, read};
use protocol::message::Evaluation;
use protocol::{Includes, Job};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use worker::executor::Executor;
use worker::trials::Conditions;
use worker::{evaluate, record, Episode};

const QUADRUPED: &str = "tests/jobs/quadruped-stand.toml";

/// A PID keeping the torso level through hip 1's set point (it reads `torso.roll` and drives
/// the effort channel `j1.axis1.adjust`), and a hold of hip 2 (a target channel).
const CONTROLLER: &str = r#"
[[network.actions]]
name = "level"
type = "pid"
channel = "j1.axis1.adjust"
input = "torso.roll"
kp = { fixed = 2.0 }
ki = { fixed = 0.0 }
kd = { fixed = 0.1 }

[[network.actions]]
name = "hip2"
type = "direct"
channel = "j2.axis1"
target = { fixed = 0.2 }
urgency = { fixed = 0.5 }
max_torque = { fixed = 20.0 }

[[network.vectors]]
from = "root"
to = "level"
value = { fixed = 0.0 }

[[network.vectors]]
from = "root"
to = "hip2"
value = { fixed = 0.0 }
"#;

/// The quadruped standing 2 s (tests/jobs/quadruped-stand.toml, 60 steps) with `extra`
/// appended (actions, a `[trials]` table).
fn quadruped(extra: &str) -> Job {
    let includes: Includes = [(
        "../../scenarios/robots/quadruped.toml".to_string(),
        read("scenarios/robots/quadruped.toml"),
    )]
    .into_iter()
    .collect();
    let text = read(QUADRUPED).replace("steps = 300", "steps = 60") + extra;
    Job::parse_with(&text, QUADRUPED, includes).unwrap_or_else(|e| panic!("{e}"))
}

/// The cart-pole of scenarios/pendulum-strategy.toml for 300 steps, with `extra` appended.
fn pendulum(extra: &str) -> Job {
    let text = read("scenarios/pendulum-strategy.toml").replace("steps = 3000", "steps = 300");
    Job::parse(&(text + extra), "pendulum-strategy.toml").unwrap_or_else(|e| panic!("{e}"))
}

/// A pendulum genome that balances (worker/tests/balance.rs): per strategy its function gene
/// and its scale.
const BALANCING: [f64; 4] = [0.5, 0.3, 0.5, 0.05];

/// An evaluation to the bit: fitness, flags, steps and every measurement.
fn bits(e: &Evaluation) -> (u64, bool, bool, u32, Vec<(String, u64)>) {
    let m = e.measurements.iter().map(|(n, v)| (n.clone(), v.to_bits()));
    (
        e.fitness.to_bits(),
        e.exploded,
        e.not_finite,
        e.steps,
        m.collect(),
    )
}

/// A recorded episode to the bit: every value of every row.
fn row_bits(e: &Episode) -> Vec<Vec<u64>> {
    e.rows
        .iter()
        .map(|r| r.iter().map(|v| v.to_bits()).collect())
        .collect()
}

/// The episode of `job`'s network for `genome` in phase 0 with evaluation seed `seed`; its
/// evaluation is `evaluate`'s.
fn episode(job: &Job, genome: &[f64], seed: u64) -> Episode {
    let network = job.network(genome, 0).unwrap();
    let e = record(job, &network, seed, 0, job.steps_of(0)).unwrap();
    let evaluated = evaluate(job, genome, seed, 0).unwrap();
    assert_eq!(bits(&e.evaluation), bits(&evaluated), "record = evaluate");
    e
}

#[test]
fn without_trials_or_with_nothing_varied_an_episode_is_the_one_without_trials() {
    // The robot: its seed is unused without trials, and trials that vary nothing change nothing.
    let plain = quadruped(CONTROLLER);
    assert!(plain.trials().is_none());
    let nothing = quadruped(&format!("{CONTROLLER}\n[trials]\ncount = 3\n"));
    let reference = row_bits(&episode(&plain, &[], 0));
    for seed in [0, 1, 99] {
        assert_eq!(row_bits(&episode(&plain, &[], seed)), reference, "{seed}");
        assert_eq!(row_bits(&episode(&nothing, &[], seed)), reference, "{seed}");
    }
    // The cart-pole: stream 0 still draws its start state, with or without trials.
    let plain = pendulum("");
    let nothing = pendulum("\n[trials]\ncount = 3\n");
    let massive = pendulum("\n[trials]\ncount = 3\nmass = [2.0, 3.0]\n");
    for seed in [0, 1, 99] {
        let reference = episode(&plain, &BALANCING, seed);
        assert_eq!(
            row_bits(&episode(&nothing, &BALANCING, seed)),
            row_bits(&reference)
        );
        assert_eq!(
            row_bits(&episode(&massive, &BALANCING, seed))[0],
            row_bits(&reference)[0],
            "the start state"
        );
    }
}

/// One `[trials]` line per variation (with the controller, so that noise and delay act).
const VARIATIONS: [&str; 10] = [
    "mass = [0.5, 1.5]",
    "friction = [0.05, 0.1]",
    "slope = 10.0",
    "start_jitter = 0.1",
    "motor = [0.01, 0.02]",
    "push = { body = \"torso\", impulse = [2, 3], from = 0.5, to = 1.0 }",
    "delay = [2, 3]",
    "sensor_noise = { angle = 0.05 }",
    "actuator_noise = { target = 0.05 }",
    "actuator_noise = { effort = 0.05 }",
];

/// A whole `[trials]` table.
const EVERYTHING: &str = "mass = [0.9, 1.1]\nfriction = [0.6, 1.0]\nslope = 2.0\nstart_jitter = 0.01\nsensor_noise = { angle = 0.005, rate = 0.05, position = 0.002, velocity = 0.02 }\nactuator_noise = { target = 0.005, effort = 1.0 }\nmotor = [0.9, 1.1]\npush = { body = \"torso\", impulse = [0, 3], from = 0.2, to = 1.5 }\ndelay = [0, 1]";

#[test]
fn each_variation_changes_the_robots_episode_and_a_trial_repeated_is_the_same_to_the_bit() {
    let nothing = row_bits(&episode(
        &quadruped(&format!("{CONTROLLER}\n[trials]\ncount = 3\n")),
        &[],
        5,
    ));
    for line in VARIATIONS.iter().chain(&[EVERYTHING]) {
        let job = quadruped(&format!("{CONTROLLER}\n[trials]\ncount = 3\n{line}\n"));
        let once = episode(&job, &[], 5);
        assert_eq!(row_bits(&episode(&job, &[], 5)), row_bits(&once), "{line}");
        assert!(row_bits(&once) != nothing, "{line} changes nothing");
        // Another seed, other conditions and noise.
        assert!(
            row_bits(&episode(&job, &[], 6)) != row_bits(&once),
            "{line}: seeds 5, 6"
        );
    }
    // The PID reads an angle: noise on the other kinds of sensor changes nothing.
    let other = "sensor_noise = { rate = 0.5, position = 0.05, velocity = 0.5 }";
    let job = quadruped(&format!("{CONTROLLER}\n[trials]\ncount = 3\n{other}\n"));
    assert!(row_bits(&episode(&job, &[], 5)) == nothing, "{other}");
}

#[test]
fn each_variation_of_a_cart_pole_changes_its_episode() {
    let nothing = row_bits(&episode(
        &pendulum("\n[trials]\ncount = 3\n"),
        &BALANCING,
        5,
    ));
    for line in [
        "mass = [0.5, 1.5]",
        "delay = [2, 3]",
        "sensor_noise = { angle = 0.01 }",
        "sensor_noise = { position = 0.05, velocity = 0.1 }",
        "actuator_noise = { effort = 0.5 }",
    ] {
        let job = pendulum(&format!("\n[trials]\ncount = 3\n{line}\n"));
        let once = episode(&job, &BALANCING, 5);
        assert_eq!(
            row_bits(&episode(&job, &BALANCING, 5)),
            row_bits(&once),
            "{line}"
        );
        assert!(row_bits(&once) != nothing, "{line} changes nothing");
    }
    // The strategies read θ and x, not θ̇: noise on what no controller reads changes nothing.
    let rate = pendulum("\n[trials]\ncount = 3\nsensor_noise = { rate = 0.1 }\n");
    assert!(row_bits(&episode(&rate, &BALANCING, 5)) == nothing);
}

#[test]
fn seeds_draw_their_conditions_in_the_documented_order_from_stream_1() {
    let job = quadruped(&format!(
        "{CONTROLLER}\n[trials]\ncount = 3\n{}\n",
        EVERYTHING
    ));
    let spec = job.trials().unwrap();
    let drawn: Vec<Conditions> = (0..20).map(|s| Conditions::draw(spec, &job, s)).collect();
    for (s, c) in drawn.iter().enumerate() {
        assert_eq!(
            &Conditions::draw(spec, &job, s as u64),
            c,
            "a seed draws the same"
        );
        for other in &drawn[s + 1..] {
            assert_ne!(c.values(), other.values(), "seed {s}");
        }
    }
    // Seed 7, drawn by hand: 9 bodies, then the friction, the slope and its direction, 8
    // axes' start angles, 8 motor scales, the push's time, impulse and direction, the delay.
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    rng.set_stream(1);
    let c = &drawn[7];
    let mass: Vec<f64> = (0..9).map(|_| rng.random_range(0.9..=1.1)).collect();
    assert_eq!(c.mass, mass);
    assert_eq!(c.friction, Some(rng.random_range(0.6..=1.0)));
    let slope: f64 = rng.random_range(0.0..=2.0);
    assert_eq!(c.slope, Some([slope, rng.random_range(0.0..360.0)]));
    let start: Vec<f64> = (0..8).map(|_| rng.random_range(-0.01..=0.01)).collect();
    assert_eq!(c.start, start);
    let motor: Vec<f64> = (0..8).map(|_| rng.random_range(0.9..=1.1)).collect();
    assert_eq!(c.motor, motor);
    let push = c.push.as_ref().unwrap();
    assert_eq!(push.time, rng.random_range(0.2..=1.5));
    assert_eq!(push.impulse, rng.random_range(0.0..=3.0));
    assert_eq!(push.direction, rng.random_range(0.0..360.0));
    assert_eq!(
        (push.body, push.step),
        (0, (push.time * 30.0 - 1e-9).ceil() as u32)
    );
    assert_eq!(c.delay, rng.random_range(0..=1u32));
    // Noise draws come from another stream: the conditions are the same without noise.
    let quiet = EVERYTHING
        .lines()
        .filter(|l| !l.contains("noise"))
        .collect::<Vec<_>>()
        .join("\n");
    let quiet = quadruped(&format!("{CONTROLLER}\n[trials]\ncount = 3\n{quiet}\n"));
    assert_eq!(&Conditions::draw(quiet.trials().unwrap(), &quiet, 7), c);
}

#[test]
fn conditions_describe_themselves_for_a_csv() {
    assert_eq!(Conditions::COLUMNS.len(), 10);
    let job = quadruped(&format!(
        "{CONTROLLER}\n[trials]\ncount = 3\n{}\n",
        EVERYTHING
    ));
    let c = Conditions::draw(job.trials().unwrap(), &job, 7);
    let v = c.values();
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    assert_eq!(v[0], mean(&c.mass));
    assert_eq!(v[1], c.friction.unwrap());
    assert_eq!([v[2], v[3]], c.slope.unwrap());
    assert_eq!(
        v[4],
        mean(&c.start.iter().map(|a| a.abs()).collect::<Vec<_>>())
    );
    assert_eq!(v[5], mean(&c.motor));
    let p = c.push.as_ref().unwrap();
    assert_eq!(
        [v[6], v[7], v[8], v[9]],
        [p.time, p.impulse, p.direction, f64::from(c.delay)]
    );
    // What is not varied: nominal values, NaN where there are none.
    let nothing = quadruped("\n[trials]\ncount = 3\n");
    let v = Conditions::draw(nothing.trials().unwrap(), &nothing, 7).values();
    assert_eq!(v[..6], [1.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    assert!(v[6].is_nan() && v[8].is_nan());
    assert_eq!([v[7], v[9]], [0.0, 0.0]);
    let cart = pendulum("\n[trials]\ncount = 3\nmass = [2.0, 2.0]\n");
    let c = Conditions::draw(cart.trials().unwrap(), &cart, 7);
    assert_eq!(c.mass, [2.0, 2.0]);
    assert!(c.values()[1].is_nan(), "a cart-pole has no ground");
}

#[test]
fn noise_reaches_the_measurements_only_through_the_controller() {
    let noise = "sensor_noise = { angle = 0.05, rate = 0.5, position = 0.01, velocity = 0.1 }\nactuator_noise = { target = 0.05, effort = 0.5 }";
    let trials = |extra: &str| format!("\n[trials]\ncount = 3\n{extra}\n");
    // No action: the start holds are no action's, no channel is driven, no sensor is read.
    let quiet = row_bits(&episode(&quadruped(&trials("")), &[], 3));
    assert_eq!(
        row_bits(&episode(&quadruped(&trials(noise)), &[], 3)),
        quiet
    );
    // A PID that never starts reads no sensor and drives nothing; a hold is noisy.
    let late = CONTROLLER.replace(
        "to = \"level\"\nvalue = { fixed = 0.0 }",
        "to = \"level\"\nvalue = { fixed = 100.0 }",
    );
    let sensors_only = "sensor_noise = { angle = 0.05, rate = 0.5, position = 0.01, velocity = 0.1 }\nactuator_noise = { effort = 0.5 }";
    let a = quadruped(&(late.clone() + &trials("")));
    let b = quadruped(&(late.clone() + &trials(sensors_only)));
    assert_eq!(
        row_bits(&episode(&b, &[], 3)),
        row_bits(&episode(&a, &[], 3))
    );
    let held = quadruped(&(late + &trials("actuator_noise = { target = 0.05 }")));
    assert_ne!(
        row_bits(&episode(&held, &[], 3)),
        row_bits(&episode(&a, &[], 3))
    );
    // With the PID reading the torso's roll, the noise changes the episode, but the
    // measurements are the true state's: the recorded rows' own reductions.
    let job = quadruped(&(CONTROLLER.to_string() + &trials(noise)));
    let e = episode(&job, &[], 3);
    assert_ne!(
        row_bits(&e),
        row_bits(&episode(
            &quadruped(&(CONTROLLER.to_string() + &trials(""))),
            &[],
            3
        ))
    );
    let x = column(&e, "torso.x");
    let z = column(&e, "torso.z");
    let ev = &e.evaluation;
    assert_eq!(
        measurement(ev, "x").to_bits(),
        (x[x.len() - 1] - x[0]).to_bits()
    );
    let z_low = z.iter().copied().fold(f64::INFINITY, f64::min);
    assert_eq!(measurement(ev, "z_low").to_bits(), z_low.to_bits());
}

#[test]
fn a_push_moves_the_robot_in_its_direction_at_its_step() {
    let trials = |push: &str| format!("\n[trials]\ncount = 3\n{push}\n");
    let still = episode(&quadruped(&trials("")), &[], 4);
    let job = quadruped(&trials(
        "push = { body = \"torso\", impulse = [3, 3], from = 1.0, to = 1.0 }",
    ));
    let c = Conditions::draw(job.trials().unwrap(), &job, 4);
    let push = c.push.clone().unwrap();
    assert_eq!((push.step, push.impulse), (30, 3.0));
    let pushed = episode(&job, &[], 4);
    // Row k is the state at k·dt: the push acts over step 30, from row 30 to row 31.
    assert_eq!(row_bits(&pushed)[..=30], row_bits(&still)[..=30]);
    let (vx, vy) = (column(&pushed, "torso.vx"), column(&pushed, "torso.vy"));
    let (sx, sy) = (column(&still, "torso.vx"), column(&still, "torso.vy"));
    let (dvx, dvy) = (vx[31] - sx[31], vy[31] - sy[31]);
    let a = push.direction.to_radians();
    let along = dvx * a.cos() + dvy * a.sin();
    let across = -dvx * a.sin() + dvy * a.cos();
    // 3 N·s on the torso, held back by its legs and their feet's friction.
    assert!(along > 0.1, "{along} m/s along the push");
    assert!(across.abs() < 0.2 * along, "{across} m/s across it");
    let (x, y) = (column(&pushed, "torso.x"), column(&pushed, "torso.y"));
    let (ux, uy) = (column(&still, "torso.x"), column(&still, "torso.y"));
    let moved = (x[60] - ux[60]) * a.cos() + (y[60] - uy[60]) * a.sin();
    assert!(moved > 0.003, "moved {moved} m");
    // A push after the episode's end is never applied.
    let late = quadruped(&trials(
        "push = { body = \"torso\", impulse = [3, 3], from = 2.5, to = 3.0 }",
    ));
    assert_eq!(row_bits(&episode(&late, &[], 4)), row_bits(&still));
}

#[test]
fn a_delay_shifts_what_the_controller_reads() {
    for d in [0usize, 1, 3] {
        let job = pendulum(&format!("\n[trials]\ncount = 3\ndelay = [{d}, {d}]\n"));
        let e = episode(&job, &BALANCING, 8);
        let network = job.network(&BALANCING, 0).unwrap();
        let scene = job.scene();
        let mut executor = Executor::new(&network, &scene.sensors(), &scene.channels()).unwrap();
        let dt = job.dt();
        // Row k: time, x, x_dot, theta, theta_dot, the force applied over step k.
        for k in 0..e.rows.len() - 1 {
            let read = &e.rows[k.saturating_sub(d)][1..5];
            let force = executor.step(k as f64 * dt, dt, read)[0].effort();
            assert_eq!(
                force.to_bits(),
                e.rows[k][5].to_bits(),
                "delay {d}, step {k}"
            );
        }
    }
}

#[test]
fn actuator_noise_is_gaussian_from_stream_2_on_the_driven_channel() {
    let job = pendulum("\n[trials]\ncount = 3\nactuator_noise = { effort = 0.5 }\n");
    let seed = 9;
    let e = episode(&job, &BALANCING, seed);
    let network = job.network(&BALANCING, 0).unwrap();
    let scene = job.scene();
    let mut executor = Executor::new(&network, &scene.sensors(), &scene.channels()).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(2);
    let dt = job.dt();
    for k in 0..e.rows.len() - 1 {
        let commanded = executor.step(k as f64 * dt, dt, &e.rows[k][1..5])[0].effort();
        // Box–Muller: u in (0, 1], then v.
        let u = 1.0 - rng.random::<f64>();
        let v: f64 = rng.random();
        let normal = (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos();
        let applied = e.rows[k][5];
        assert!(
            (applied - commanded - 0.5 * normal).abs() < 1e-12,
            "step {k}"
        );
    }
}

/// The cost of trials on the standing biped (tests/jobs/biped-stand.toml, 300 steps): ms per
/// episode without `[trials]` and with a whole table (`--ignored --nocapture`).
#[test]
#[ignore = "a measurement, not a check"]
fn the_cost_of_trials_on_the_biped() {
    let plain = common::repo_job("tests/jobs/biped-stand.toml");
    let everything = EVERYTHING.replace("\"torso\"", "\"hip\"");
    let text =
        read("tests/jobs/biped-stand.toml") + &format!("\n[trials]\ncount = 3\n{everything}\n");
    let includes: Includes = [(
        "../../scenarios/robots/biped.toml".to_string(),
        read("scenarios/robots/biped.toml"),
    )]
    .into_iter()
    .collect();
    let varied = Job::parse_with(&text, "tests/jobs/biped-stand.toml", includes).unwrap();
    for round in 0..3 {
        for (name, job) in [("without trials", &plain), ("with trials", &varied)] {
            let t = std::time::Instant::now();
            let e = evaluate(job, &[], round, 0).unwrap();
            let ms = t.elapsed().as_secs_f64() * 1e3;
            eprintln!("{name}: {ms:.1} ms for {} steps", e.steps);
        }
    }
}
