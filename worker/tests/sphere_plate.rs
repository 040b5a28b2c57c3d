//! The sphere-plate job of §4.5.2 (scenarios/sphere-plate.toml): the arm carries the plate to
//! the other side of the base; with a working controller the sphere stays on the plate for the
//! whole motion, without one it rolls off.

mod common;

use common::{column, measurement};
use protocol::message::Evaluation;
use protocol::Job;

/// Half the plate's width (m): a sphere further than this from the centre is off the plate.
const HALF_WIDTH: f64 = 1.25;

/// The genome with these gene values, by name; every gene of the layout must be given.
fn genome(job: &Job, values: &[(&str, f64)]) -> Vec<f64> {
    let genes = job.layout().genes();
    assert_eq!(genes.len(), values.len(), "the layout's genes: {genes:?}");
    genes
        .iter()
        .map(|g| {
            values
                .iter()
                .find(|(n, _)| *n == g.name)
                .unwrap_or_else(|| panic!("no value for gene {}", g.name))
                .1
        })
        .collect()
}

/// a1 as the thesis's delta = -theta (g = x, s = -1), and the given PID gains
/// (a2 on the offset, a3 on the velocity).
fn controller(job: &Job, a2: [f64; 3], a3: [f64; 3]) -> Vec<f64> {
    genome(
        job,
        &[
            ("a1.function", 0.5), // Table 4.1's first function, g(x) = x
            ("a1.scale", -1.0),
            ("a2.kp", a2[0]),
            ("a2.ki", a2[1]),
            ("a2.kd", a2[2]),
            ("a3.kp", a3[0]),
            ("a3.ki", a3[1]),
            ("a3.kd", a3[2]),
        ],
    )
}

/// The sphere stayed on the plate for the whole episode, and the arm got across.
fn assert_stays_on(e: &Evaluation) {
    let m = |n| measurement(e, n);
    assert_eq!(
        e.steps, 180,
        "the episode ended early: {:?}",
        e.measurements
    );
    assert_eq!(m("touched"), 0.0, "{:?}", e.measurements);
    assert!(m("d_max") < HALF_WIDTH, "{:?}", e.measurements);
    assert!(m("x_end") > 3.0, "the plate ended at x = {}", m("x_end"));
}

#[test]
fn a_pd_controller_keeps_the_sphere_on_the_plate_for_the_whole_motion() {
    let job = common::job("sphere-plate.toml");
    // (Picked again when r3 and the plate stopped colliding through j4's gimbal: kd 0 then
    // bounces the sphere 22 cm high at 1.4 s; kd -0.1 keeps it within 3.2 cm, d_mean 0.196.)
    let g = controller(&job, [1.6, 0.0, -0.1], [0.5, 0.0, 0.0]);
    let network = job.layout().decode(&g).unwrap();
    let episode = worker::record(&job, &network, 0, 0, job.steps_of(0)).unwrap();
    let e = &episode.evaluation;
    eprintln!(
        "PD controller: fitness {:.2}, {:?}",
        e.fitness, e.measurements
    );
    assert_stays_on(e);
    assert!(measurement(e, "d_mean") < 0.25, "{:?}", e.measurements);
    // a1 keeps r3 within 6° of vertical while r2 turns by 30°.
    assert!(measurement(e, "r3_tilt") < 0.1, "{:?}", e.measurements);
    // The plate went from the start side (x < 0) across the base.
    let px = column(&episode, "p.x");
    assert!(px[0] < -1.9 && *px.last().unwrap() > 3.0, "{px:?}");
    // The motion is planar: nothing pushes the sphere sideways (j4's second axis has no action).
    let y = column(&episode, "sp.y");
    assert!(y.iter().all(|y| y.abs() < 1e-3), "sideways drift {y:?}");
    // The sphere rolls on the plate all along: its centre stays at its resting height.
    let z = column(&episode, "sp.z");
    assert!(
        z.iter().all(|z| z.abs() < 0.05),
        "the sphere left the surface: {z:?}"
    );
}

#[test]
fn the_evolved_controller_of_seed_1_keeps_the_sphere_on_the_plate() {
    let job = common::job("sphere-plate.toml");
    let e = worker::evaluate(&job, &EVOLVED_SEED_1, 0, 0).unwrap();
    eprintln!("evolved: fitness {:.2}, {:?}", e.fitness, e.measurements);
    assert_stays_on(&e);
    assert!(measurement(&e, "d_mean") < 0.3, "{:?}", e.measurements);
}

#[test]
fn without_pid_gains_the_sphere_rolls_off() {
    let job = common::job("sphere-plate.toml");
    let zero = controller(&job, [0.0; 3], [0.0; 3]);
    let e = worker::evaluate(&job, &zero, 0, 0).unwrap();
    eprintln!("zero gains: fitness {:.2}, {:?}", e.fitness, e.measurements);
    // It rolls off the plate's edge and falls to the ground, which ends the episode.
    assert_eq!(measurement(&e, "touched"), 1.0, "{:?}", e.measurements);
    assert!(e.steps < 180);
    assert!(measurement(&e, "d_max") > HALF_WIDTH);
    let pd = controller(&job, [1.6, 0.0, 0.0], [0.5, 0.0, 0.0]);
    let good = worker::evaluate(&job, &pd, 0, 0).unwrap();
    assert!(
        good.fitness > 5.0 * e.fitness,
        "{} vs {}",
        good.fitness,
        e.fitness
    );
}

/// Contacts with a free body are sensed: the sphere lies on the plate until it rolls off and
/// falls to the ground, which ends the episode.
#[test]
fn the_plate_senses_the_sphere_until_it_rolls_off() {
    let job = common::job("sphere-plate.toml");
    let zero = controller(&job, [0.0; 3], [0.0; 3]);
    let network = job.layout().decode(&zero).unwrap();
    let e = worker::record(&job, &network, 0, 0, job.steps_of(0)).unwrap();
    let on_plate = column(&e, "p.touches.s");
    let on_ground = column(&e, "s.touches.ground");
    assert_eq!(
        on_plate[1], 1.0,
        "resting on the plate after the first step"
    );
    assert_eq!(column(&e, "touches.s")[1], 1.0);
    assert_eq!(
        *on_ground.last().unwrap(),
        1.0,
        "the episode ends on the ground"
    );
    assert_eq!(*on_plate.last().unwrap(), 0.0);
    let left = on_plate.iter().rposition(|v| *v == 1.0).unwrap();
    assert!(
        left + 1 < on_plate.len(),
        "it left the plate before the end"
    );
    // The arm's links never touch the sphere in this episode: only the plate carries it.
    assert!(column(&e, "r1.touches.s").iter().all(|v| *v == 0.0));
}

#[test]
fn without_a1_r3_leans_with_r2_and_the_sphere_is_lost() {
    let job = common::job("sphere-plate.toml");
    let mut g = controller(&job, [1.6, 0.0, 0.0], [0.5, 0.0, 0.0]);
    let scale = job
        .layout()
        .genes()
        .iter()
        .position(|g| g.name == "a1.scale")
        .unwrap();
    g[scale] = 0.0;
    let e = worker::evaluate(&job, &g, 0, 0).unwrap();
    eprintln!("no a1: fitness {:.2}, {:?}", e.fitness, e.measurements);
    // r2 ends the move leaning 30° (0.52 rad); r3, held in line with it, leans with it (the
    // PIDs only tilt the plate within its ±0.5 rad stops), and the sphere rolls off and falls
    // to the ground, which ends the episode.
    assert!(measurement(&e, "r3_tilt") > 0.35, "{:?}", e.measurements);
    assert_eq!(measurement(&e, "touched"), 1.0, "{:?}", e.measurements);
    assert!(
        measurement(&e, "d_max") > HALF_WIDTH,
        "{:?}",
        e.measurements
    );
}

#[test]
fn the_gains_of_table_4_2_do_not_carry_over_to_our_plant() {
    // Table 4.2: PID_x kp 3.97, ki 1.41, kd -4.11; PID_v kp 3.71, ki 3.60, kd -2.38. In our
    // units (rad per m, rad per m/s) they tilt the plate from stop to stop and the sphere is
    // thrown off. The thesis gives neither its plant nor the units of its gains.
    let job = common::job("sphere-plate.toml");
    let g = controller(&job, [3.97, 1.41, -4.11], [3.71, 3.60, -2.38]);
    let e = worker::evaluate(&job, &g, 0, 0).unwrap();
    eprintln!("Table 4.2: fitness {:.2}, {:?}", e.fitness, e.measurements);
    assert_eq!(measurement(&e, "touched"), 1.0, "{:?}", e.measurements);
    assert!(e.steps < 180);
}

/// The genome of `best.toml` of `coordinator --job scenarios/sphere-plate.toml --seed 1`
/// (generation 61, fitness 43.92): a1 g = x, s = -1.005; a2 kp 0.780, ki -0.180, kd -0.088;
/// a3 kp 0.499, ki 0.539, kd 0.0005.
const EVOLVED_SEED_1: [f64; 8] = [
    0.404824001058328,
    -1.004893897209781,
    0.7801103079069583,
    -0.18006139788428493,
    -0.08842797148940443,
    0.498969129565374,
    0.5389525051432945,
    0.0005308820049117988,
];
