//! The biped job end to end. scenarios/biped.toml cut down to its first two phases (b1, then b2
//! with b1 frozen) and a small budget, through the real coordinator with two real workers and in
//! process: the same `generations.csv`, and the champion replays to its recorded fitness. And the
//! whole job, stepping phase included, on a small budget: its champion walks.

mod support;

use std::path::{Path, PathBuf};
use support::*;

/// scenarios/biped.toml with 6 individuals, 2 generations of b1 (60 steps) and 2 of b2 (90
/// steps), written into `dir` beside a copy of its robot.
fn short_biped(dir: &Path) -> PathBuf {
    let text = scenario_text(
        "biped",
        &[
            ("population = 50", "population = 6"),
            ("generations = 150", "generations = 4"),
        ],
    );
    let (head, rest) = text.split_once("\n[[phases]]").unwrap();
    let network = &rest[rest.find("\n[network]").unwrap()..];
    let phases = r#"
[[phases]]
name = "b1"
subnetworks = ["b1"]
generations = 2
steps = 60
formula = "steps + min(d_c, 3.32)^5 - sqrt(f_x^2 + f_y^2)^5"

[[phases]]
name = "b2"
subnetworks = ["b1", "b2"]
generations = 2
steps = 90
formula = "-sqrt(c2_x^2 + c2_y^2)^5 - sqrt(f2_x^2 + f2_y^2)^5"
earlier = "freeze"
new_genes = "draw"
"#;
    beside_scenario_robots(dir, "biped-short", &format!("{head}\n{phases}{network}"))
}

#[test]
fn a_two_phase_biped_run_is_the_same_on_two_workers_and_in_process() {
    let tmp = tempfile::tempdir().unwrap();
    let job = short_biped(tmp.path());
    let bus = tmp.path().join("bus");
    let (c, port) = coordinator(&job, &bus, 2);
    let _w = [worker(port, "a"), worker(port, "b")];
    let lines = finish(c, |_| {});
    let local = tmp.path().join("local");
    run_in_process(&job, &local);
    let csv = read(&bus, "generations.csv");
    assert_eq!(csv, read(&local, "generations.csv"));
    let rows: Vec<&str> = csv.lines().collect();
    assert_eq!(rows.len(), 5, "{csv}");
    let phases: Vec<&str> = lines
        .iter()
        .filter(|l| l.starts_with("gen "))
        .map(|l| l.rsplit("  phase ").next().unwrap())
        .collect();
    assert_eq!(phases, ["b1", "b1", "b2", "b2"]);
    // b1's fitness is the balanced steps plus the shift reward: 60 steps of a biped that does
    // not fall, and a positive shift to the right from the guided start.
    assert!(column(&csv, "best")[0] > 60.0, "{csv}");
    // The champion (of b2) replays to its recorded fitness, and the run directory keeps it.
    let best = read(&bus, "best.toml");
    assert!(best.contains("\nphase = 1\n"), "{best}");
    assert!(bus.join("replay.csv").exists());
    let (_, said) = replay_reproduces_best(&job, &bus);
    // A gait scene ends the replay with the walked line.
    let last = said.lines().last().unwrap();
    assert!(
        last.starts_with("walked ") && last.ends_with("fell: no"),
        "{said}"
    );
}

/// What the walked line of a gait replay says: `walked D m in T s (V m/s), N steps of L m,
/// clearance C m, fell: yes|no`.
struct Walk {
    metres: f64,
    seconds: f64,
    steps: u32,
    step_length: f64,
    clearance: f64,
    fell: bool,
}

fn walk(line: &str) -> Walk {
    let fields: Vec<&str> = line.split([' ', ',']).filter(|w| !w.is_empty()).collect();
    let number = |i: usize| -> f64 {
        fields
            .get(i)
            .and_then(|w| w.parse().ok())
            .unwrap_or_else(|| panic!("not a walked line: {line}"))
    };
    // walked D m in T s (V m/s) N steps of L m clearance C m fell: no
    assert!(line.starts_with("walked ") && fields.len() == 18, "{line}");
    Walk {
        metres: number(1),
        seconds: number(4),
        steps: number(8) as u32,
        step_length: number(11),
        clearance: number(14),
        fell: fields[17] == "yes",
    }
}

/// scenarios/biped.toml as it is, its three phases (b1 weight shift, b2 leg preparation, then
/// the stepping cycle, each with its own formula, earlier phases frozen) on a budget of 12
/// individuals and 3 generations each: 108 evaluations, about 25 s on two cores. A random
/// stepping genome in the guided ranges walks one time in nine (scenarios/README.md, "Biped"),
/// so 36 stepping evaluations find walkers; the seed fixes which. The stepping champion,
/// replayed for the phase's 20 s, must walk: forward at least 30 cm in at least five
/// alternating footsteps, without falling. A biped that stands (no stepping actions, or a
/// formula that pays for standing) walks 0 m in 0 steps.
#[test]
fn the_stepping_phase_evolves_a_biped_that_walks() {
    let tmp = tempfile::tempdir().unwrap();
    let job = edited_scenario(
        tmp.path(),
        "biped",
        &[
            ("population = 50", "population = 12"),
            ("generations = 150", "generations = 9"),
            ("generations = 50", "generations = 3"),
        ],
    );
    let out = tmp.path().join("run");
    let started = std::time::Instant::now();
    let lines = run_in_process(&job, &out);
    eprintln!(
        "3 x 3 generations of 12: {:.1} s",
        started.elapsed().as_secs_f64()
    );
    let phases: Vec<&str> = lines
        .iter()
        .filter_map(|l| l.strip_prefix("gen "))
        .map(|l| l.rsplit("  phase ").next().unwrap())
        .collect();
    assert_eq!(phases, [["b1"; 3], ["b2"; 3], ["stepping"; 3]].concat());
    let best = read(&out, "best.toml");
    assert!(
        best.contains("\nphase = 2\n"),
        "not a stepping champion: {best}"
    );
    // Replayed at the stepping phase's length (600 steps, 20 s), to its recorded fitness.
    let (_, said) = replay_reproduces_best(&job, &out);
    let line = said.lines().last().unwrap();
    let w = walk(line);
    assert_eq!(w.seconds, 20.0, "{said}");
    assert!(!w.fell, "the champion fell: {line}");
    assert!(w.metres >= 0.3, "the champion walked too little: {line}");
    assert!(w.steps >= 5, "the champion took too few steps: {line}");
    // Honest steps (docs/robots.md): feet lifted clear of the ground, landing well ahead.
    assert!(w.step_length >= 0.05, "steps too short: {line}");
    assert!(w.clearance >= 0.02, "feet too low: {line}");
    // The run printed and kept the same walk.
    let summary = read(&out, "summary.toml");
    assert!(summary.contains(line), "{summary}");
}
