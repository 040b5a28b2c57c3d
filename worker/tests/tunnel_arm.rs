//! The tunnel arm of §5.4 (scenarios/tunnel-arm.toml, scenarios/robots/tunnel-arm.toml): a
//! two-part arm whose tip must reach a target through a tunnel in a wall without touching it.
//!
//! Geometry (world, metres): shoulder at (0, 0, 0.2), both parts 2 m long and 0.08 m in radius;
//! the wall spans x 2.1..3.3 with a 0.8 x 0.8 m tunnel around y = 0, z = 2.05; the target is at
//! (3.0, 0, 2.05). The tip reaches it with the lower part leaning 0.5257 rad towards the wall
//! and the upper part bent a further 0.9851 rad (1.5108 rad from vertical, nearly level).

mod common;

use common::{column, measurement};
use protocol::Job;
use std::collections::HashMap;
use worker::Episode;

fn job() -> Job {
    let path = common::repo("scenarios/tunnel-arm.toml");
    Job::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// A genome from named genes; every other gene is 0, except b1's activations, which are 1: b1's
/// other actions hold their axis at 0, b2's other actions are inactive (activation 0 < 0.5).
fn genome(job: &Job, genes: &[(&str, f64)]) -> Vec<f64> {
    let mut named: HashMap<String, f64> = ["a1", "a2", "a3", "a4"]
        .iter()
        .map(|a| (format!("b1->{a}.active"), 1.0))
        .collect();
    named.extend(genes.iter().map(|&(n, v)| (n.to_string(), v)));
    for name in named.keys() {
        assert!(
            job.layout().genes().iter().any(|g| &g.name == name),
            "no gene {name}"
        );
    }
    job.layout()
        .genes()
        .iter()
        .map(|g| named.get(&g.name).copied().unwrap_or(0.0))
        .collect()
}

/// The last phase, where both subnetworks run (the job evolves b1 alone first).
fn whole(job: &Job) -> usize {
    job.phases().len().saturating_sub(1)
}

/// The episode of `genome` in `phase`, recorded.
fn run_in(job: &Job, genome: &[f64], phase: usize) -> Episode {
    let network = job.network(genome, phase).unwrap();
    let e = worker::record(job, &network, 0, phase, job.steps_of(phase)).unwrap();
    // The replay is the evaluation the GA sees.
    let again = worker::evaluate(job, genome, 0, phase).unwrap();
    assert_eq!(again.fitness.to_bits(), e.evaluation.fitness.to_bits());
    e
}

/// The episode of `genome` with both subnetworks.
fn run(job: &Job, genome: &[f64]) -> Episode {
    run_in(job, genome, whole(job))
}

/// The value of `name` at time `t` (s).
fn at(e: &Episode, name: &str, t: f64) -> f64 {
    let time = column(e, "time");
    let i = time.iter().position(|x| (x - t).abs() < 1e-6).unwrap();
    column(e, name)[i]
}

const WALLS: [&str; 5] = [
    "ground",
    "wall_top",
    "wall_bottom",
    "wall_left",
    "wall_right",
];

/// The plan's b1 (below): a1 holds the lower part upright, a3 levels the upper part over 2 s.
const PLANS_B1: [(&str, f64); 4] = [
    ("a1.target", 0.0),
    ("a1.urgency", 2.0),
    ("a3.target", std::f64::consts::FRAC_PI_2), // level
    ("a3.urgency", 2.0),
];

/// Whether a gene is b2's: its actions' parameters and its vectors.
fn in_b2(name: &str) -> bool {
    ["a5.", "a6.", "a7.", "a8.", "b2->"]
        .iter()
        .any(|p| name.starts_with(p))
}

/// `plan` with b2's genes drawn uniformly in their initialisation intervals, as the second
/// phase's `new_genes = "draw"` draws them.
fn with_random_b2(job: &Job, plan: &[f64], rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
    use rand::Rng;
    job.layout()
        .genes()
        .iter()
        .zip(plan)
        .map(|(g, &p)| match in_b2(&g.name) {
            true => rng.random_range(g.init.lo..=g.init.hi),
            false => p,
        })
        .collect()
}

/// The thesis's plan (§5.4.3, Fig. 5.11), by hand: b1 (a1 holding the lower part upright, a3
/// levelling the upper part over 2 s) brings the tip in front of the opening; b2 (a5, a7
/// together over 2 s, from when a1 and a3 end) leans the lower part forward while the upper part
/// unbends by as much, so it stays level and slides in. The lateral actions a2, a4 hold 0 and
/// a6, a8 are deactivated.
fn through_the_tunnel(job: &Job) -> Vec<f64> {
    let b2 = [
        ("a5.target", 0.5257),
        ("a5.urgency", 2.0),
        ("a7.target", 0.9851),
        ("a7.urgency", 2.0),
        ("b2->a5.active", 1.0),
        ("b2->a7.active", 1.0),
    ];
    genome(job, &[&PLANS_B1[..], &b2[..]].concat())
}

#[test]
fn the_planned_genome_reaches_the_target_through_the_tunnel_without_touching() {
    let job = job();
    let e = run(&job, &through_the_tunnel(&job));
    let ev = &e.evaluation;
    assert!(!ev.exploded);
    assert_eq!(
        ev.steps, 270,
        "the episode ran to its end: {:?}",
        ev.measurements
    );
    assert_eq!(measurement(ev, "touched"), 0.0);
    for s in WALLS {
        let touches = column(&e, &format!("touches.{s}"));
        assert!(touches.iter().all(|v| *v == 0.0), "touched {s}");
    }
    // At the end the tip is within 5 cm of the target centre, inside the tunnel, and the
    // elbow is in front of the wall.
    assert!(measurement(ev, "d") < 0.05, "{:?}", ev.measurements);
    assert!(ev.fitness < 1e-5, "fitness {}", ev.fitness);
    let tip_x = 3.0 + measurement(ev, "d_x");
    assert!((2.1..3.3).contains(&tip_x), "tip x {tip_x}");
    assert!(*column(&e, "elbow.x").last().unwrap() < 2.1 - 0.08);
    // When b1 is over (2 s) the tip waits in front of the opening, level with it.
    let (x, z) = (3.0 + at(&e, "tip.x", 2.0), 2.05 + at(&e, "tip.z", 2.0));
    assert!(x < 2.1 - 0.08 && x > 1.8, "tip x at 2 s: {x}");
    assert!((z - 2.05).abs() < 0.25, "tip z at 2 s: {z}");
    // It went in through the opening: whenever the tip is past the wall's face, it is inside
    // the tunnel's cross-section (0.8 x 0.8 m less the part's 0.08 m radius).
    let (xs, ys, zs) = (
        column(&e, "tip.x"),
        column(&e, "tip.y"),
        column(&e, "tip.z"),
    );
    let mut inside = 0;
    for i in 0..xs.len() {
        if 3.0 + xs[i] > 2.1 {
            inside += 1;
            assert!(ys[i].abs() < 0.32, "tip y {} at row {i}", ys[i]);
            assert!(zs[i].abs() < 0.32, "tip z {} at row {i}", zs[i]);
        }
    }
    assert!(inside > 100, "{inside} rows with the tip in the tunnel");
}

/// §5.4.5's final network: the lateral actions deactivated (a2, a4 in b1; a6, a8 in b2). b2
/// starts when a1 and a3 have ended, as if a2 and a4 were not there (§4.3.5), and the free
/// lateral axes stay where they started.
#[test]
fn with_the_lateral_actions_deactivated_b2_still_starts_and_the_tip_reaches_the_target() {
    let job = job();
    let mut plan = through_the_tunnel(&job);
    let names: Vec<&str> = job
        .layout()
        .genes()
        .iter()
        .map(|g| g.name.as_str())
        .collect();
    for gene in ["b1->a2.active", "b1->a4.active"] {
        plan[names.iter().position(|n| *n == gene).unwrap()] = 0.0;
    }
    let e = run(&job, &plan);
    let ev = &e.evaluation;
    assert_eq!(measurement(ev, "touched"), 0.0, "{:?}", ev.measurements);
    assert_eq!(ev.steps, 270);
    assert!(measurement(ev, "d") < 0.05, "{:?}", ev.measurements);
    // b2 started at 2 s, when a1 and a3 ended: the shoulder leans from then on.
    assert!(at(&e, "j1.axis1.angle", 2.0).abs() < 0.02);
    assert!(at(&e, "j1.axis1.angle", 3.0) > 0.1);
    for axis in ["j1.axis2", "j2.axis2"] {
        let q = at(&e, &format!("{axis}.angle"), 9.0);
        assert!(q.abs() < 0.01, "{axis} at 9 s: {q}");
    }
}

#[test]
fn in_the_first_phase_b2_is_pruned_and_the_arm_stops_in_front_of_the_opening() {
    let job = job();
    // Fig. 5.10's layout: 8 x (angle, urgency), 8 relay-to-action magnitudes, 8 activations.
    assert_eq!(job.layout().genes().len(), 32);
    assert_eq!(job.phases().len(), 2);
    assert_eq!(job.phases()[0].subnetworks, ["b1"]);
    assert_eq!(job.phases()[1].subnetworks, ["b1", "b2"]);
    assert_eq!(job.phases()[1].start, 50);
    let e = run_in(&job, &through_the_tunnel(&job), 0);
    let ev = &e.evaluation;
    assert_eq!(measurement(ev, "touched"), 0.0);
    assert_eq!(ev.steps, 270);
    // b1's pose to the end: the tip level with the opening, 0.1 m in front of the wall, about
    // 1 m short of the target: f ≈ 1^5.
    let x = 3.0 + measurement(ev, "d_x");
    assert!(x > 1.9 && x < 2.1 - 0.08, "tip x {x}");
    assert!(measurement(ev, "d_z").abs() < 0.25, "{:?}", ev.measurements);
    assert!(
        ev.fitness > 0.9 && ev.fitness < 1.3,
        "fitness {}",
        ev.fitness
    );
    // Nothing moves after b1: the shoulder stays upright (a5 is pruned).
    for t in [2.5, 5.0, 8.0] {
        let q = at(&e, "j1.axis1.angle", t);
        assert!(q.abs() < 0.02, "j1.axis1 at {t} s: {q}");
    }
}

#[test]
fn driving_straight_at_the_target_hits_the_wall_and_fails() {
    let job = job();
    // b1 alone, straight to the final angles: the tip sweeps down onto the wall's top part.
    let straight = genome(
        &job,
        &[
            ("a1.target", 0.5257),
            ("a1.urgency", 2.0),
            ("a3.target", 0.9851),
            ("a3.urgency", 2.0),
        ],
    );
    let e = run(&job, &straight);
    let ev = &e.evaluation;
    assert_eq!(measurement(ev, "touched"), 1.0, "{:?}", ev.measurements);
    assert!(
        ev.steps < 60,
        "the episode ends at the contact: {} steps",
        ev.steps
    );
    assert_eq!(*column(&e, "touches.wall_top").last().unwrap(), 1.0);
    assert_eq!(ev.fitness, 100_000.0);
    // Worse than not moving at all (tip 3 m short of the target and 2.15 m above it).
    let still = worker::evaluate(&job, &genome(&job, &[]), 0, whole(&job)).unwrap();
    assert_eq!(measurement(&still, "touched"), 0.0);
    assert_eq!(still.steps, 270);
    let expected = 3.0_f64.powi(5) + 2.15_f64.powi(5);
    assert!(
        (still.fitness - expected).abs() < 0.01 * expected,
        "{}",
        still.fitness
    );
    assert!(ev.fitness > 100.0 * still.fitness);
}

#[test]
fn bending_into_the_ground_fails_too() {
    let job = job();
    // The lower part leans 80° away from the wall and the upper part folds down: the tip hits
    // the ground behind the base.
    let down = genome(
        &job,
        &[
            ("a1.target", -1.4),
            ("a1.urgency", 1.0),
            ("a3.target", -1.2),
            ("a3.urgency", 1.0),
        ],
    );
    let e = run(&job, &down);
    assert_eq!(measurement(&e.evaluation, "touched"), 1.0);
    assert_eq!(*column(&e, "touches.ground").last().unwrap(), 1.0);
    assert!(e.evaluation.steps < 270);
}

/// The parent and child of a universal joint are linked through a gimbal body, so the joint's
/// own `contacts_enabled(false)` does not separate them: the lower part's end cap, resting on
/// the base, used to grind against it and the shoulder barely turned (−0.013 rad after 1 s of
/// a command ramping to −0.15 rad). Robot bodies now never collide with each other.
#[test]
fn the_shoulder_follows_its_command_with_the_lower_part_resting_on_the_base() {
    let job = job();
    let lean = genome(&job, &[("a1.target", -0.3), ("a1.urgency", 2.0)]);
    let e = run(&job, &lean);
    for (t, expect) in [(1.0, -0.15), (2.0, -0.3), (4.0, -0.3)] {
        let q = at(&e, "j1.axis1.angle", t);
        assert!((q - expect).abs() < 0.03, "j1.axis1 at {t} s: {q}");
    }
    // The other axes hold their start angles.
    for axis in ["j1.axis2", "j2.axis1", "j2.axis2"] {
        let q = at(&e, &format!("{axis}.angle"), 4.0);
        assert!(q.abs() < 0.03, "{axis} at 4 s: {q}");
    }
}

/// Why evolution stops at the tunnel's mouth (scenarios/README.md, "tunnel-arm", decision 7):
/// after the plan's b1, b2s drawn uniformly in their initialisation intervals (as the second
/// phase's `new_genes = "draw"` draws them) mostly swing the arm elsewhere; about a fifth touch
/// the wall or the ground, one in a thousand gets the tip into the tunnel, none to the target.
#[test]
fn random_b2s_after_the_plans_b1_rarely_enter_the_tunnel() {
    use rand::SeedableRng;
    let job = job();
    let plan = through_the_tunnel(&job);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (n, mut touched, mut entered, mut deep, mut best) = (1000, 0, 0, 0, f64::MAX);
    for _ in 0..n {
        let genome = with_random_b2(&job, &plan, &mut rng);
        let f = worker::evaluate(&job, &genome, 0, whole(&job))
            .unwrap()
            .fitness;
        best = best.min(f);
        touched += usize::from(f >= 1e5);
        entered += usize::from(f < 0.3); // d_x < 0.79 m: the tip 0.1 m or more into the tunnel
        deep += usize::from(f < 0.03); // d_x < 0.5 m: 0.4 m or more in
    }
    println!("{n} random b2s: {touched} touched, {entered} with f < 0.3, {deep} with f < 0.03, best {best}");
    assert!((150..300).contains(&touched), "{touched} touched");
    assert!((1..20).contains(&entered), "{entered} entered");
    assert!(deep < 5, "{deep} deep");
    assert!(best > 1e-3, "best {best}: a random b2 reached the target");
}

/// How much of `tunnel-arm-guided`'s success is the draw at the phase switch (scenarios/README.md,
/// "tunnel-arm"): after the plan's b1, b2s drawn uniformly in the guided job's initialisation
/// intervals (a5 and a7 tied: started together, the same 2 s) touch the wall more often than the
/// untied ones (the tie forces the lean), get deep into the tunnel where the untied never do,
/// and reach the target (tip within 0.1 m, no touch) about twice in a thousand.
#[test]
fn tied_random_b2s_after_the_plans_b1_get_deep_and_seldom_reach_the_target() {
    use rand::SeedableRng;
    let path = common::repo("scenarios/tunnel-arm-guided.toml");
    let job = Job::load(&path).unwrap_or_else(|e| panic!("{e}"));
    let plan = genome(&job, &PLANS_B1);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let (n, mut touched, mut deep, mut reached, mut best) = (1000, 0, 0, 0, f64::MAX);
    for _ in 0..n {
        let genome = with_random_b2(&job, &plan, &mut rng);
        let e = worker::evaluate(&job, &genome, 0, whole(&job)).unwrap();
        best = best.min(e.fitness);
        touched += usize::from(e.fitness >= 1e5);
        deep += usize::from(e.fitness < 0.03); // d_x < 0.5 m: 0.4 m or more in
        reached += usize::from(e.fitness < 1e5 && measurement(&e, "d") < 0.1);
    }
    println!(
        "{n} tied random b2s: {touched} touched, {deep} with f < 0.03, {reached} within 0.1 m, best f {best}"
    );
    assert!((600..800).contains(&touched), "{touched} touched");
    assert!(deep >= 5, "{deep} deep");
    assert!((1..10).contains(&reached), "{reached} reached");
}
