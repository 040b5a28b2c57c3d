//! `coordinator gait-plan` (docs/gait-plan.md): its inverse kinematics reaches the foot poses
//! (checked by an independent forward kinematics), its job loads with scenarios/biped.toml's
//! network layout and reproduces its ranges, a description without the named feet is refused
//! by name, and the search is the same for the same seed.

use clap::Parser;
use coordinator::cli::{Cli, Command, GaitPlanArgs};
use coordinator::gait_plan::command;
use coordinator::gait_plan::kinematics::{self, shift, Angles};
use coordinator::gait_plan::legs::{Leg, Legs};
use coordinator::gait_plan::postures;
use coordinator::gait_plan::{load_robot, Planner};
use nalgebra::{Point3, Rotation3, Vector3};
use protocol::robot::Robot;
use protocol::Job;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn biped() -> (Robot, Legs) {
    let (robot, _) = load_robot(&root().join("scenarios/robots/biped.toml")).unwrap();
    let legs = Legs::find(&robot, ["l_foot", "r_foot"]).unwrap();
    (robot, legs)
}

/// `coordinator gait-plan` with `extra` options, the job written into `dir`.
fn args(dir: &Path, extra: &[&str]) -> GaitPlanArgs {
    let (robot, template) = (
        root().join("scenarios/robots/biped.toml"),
        root().join("scenarios/biped.toml"),
    );
    let out = dir.join("planned.toml");
    let mut argv: Vec<String> = ["coordinator", "gait-plan", "--threads", "1"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    for (k, v) in [
        ("--robot", &robot),
        ("--template", &template),
        ("--out", &out),
    ] {
        argv.push(k.to_string());
        argv.push(v.display().to_string());
    }
    argv.extend(extra.iter().map(|s| s.to_string()));
    match Cli::parse_from(argv).command {
        Some(Command::GaitPlan(a)) => a,
        other => panic!("not gait-plan: {other:?}"),
    }
}

/// The foot centre after `angles`, by turning the point about each axis in turn, the foot's
/// end first (Rodrigues' rotations, not the planner's composed isometries).
fn foot_centre(robot: &Robot, leg: &Leg, angles: &Angles) -> Point3<f64> {
    let mut p = Point3::from(robot.bodies[leg.foot].position);
    for (axis, &a) in leg.axes.iter().zip(angles).rev() {
        let turn = Rotation3::from_axis_angle(&axis.direction, a);
        p = axis.anchor + turn * (p - axis.anchor);
    }
    p
}

#[test]
fn inverse_kinematics_puts_the_foot_where_asked_to_a_millimetre() {
    let (robot, legs) = biped();
    let start = Point3::from(robot.bodies[legs.right.foot].position);
    // The right foot 6 cm ahead, 4 cm in and 5 cm up relative to the pelvis, flat.
    let goal = Vector3::new(0.06, 0.04, 0.05);
    let angles = kinematics::solve(&robot, &legs.right, &shift(goal), &[0.0; 6]).unwrap();
    let reached = foot_centre(&robot, &legs.right, &angles);
    let miss = (reached - (start + goal)).norm();
    assert!(miss < 1e-3, "the foot misses by {miss} m: {angles:?}");
    assert!(angles.iter().any(|a| a.abs() > 0.05), "{angles:?}");
}

#[test]
fn every_key_posture_keeps_the_stance_foot_and_places_the_other() {
    let (robot, legs) = biped();
    let numbers = coordinator::gait_plan::numbers::Numbers::default();
    let p = postures::postures(&robot, &legs, &numbers.geometry).unwrap();
    let centre = |leg: &Leg| Point3::from(robot.bodies[leg.foot].position);
    let world = |leg: &Leg, a: &Angles, pelvis: Vector3<f64>| foot_centre(&robot, leg, a) + pelvis;
    // Weight over the right foot: both feet where they started.
    for (leg, a) in [(&legs.left, &p[0].left), (&legs.right, &p[0].right)] {
        let miss = (world(leg, a, p[0].pelvis) - centre(leg)).norm();
        assert!(miss < 1e-3, "posture 1 moves a foot by {miss} m");
    }
    // Left foot up: `lift` straight above its start.
    let up = world(&legs.left, &p[1].left, p[1].pelvis) - centre(&legs.left);
    let want = Vector3::new(0.0, 0.0, numbers.geometry.lift);
    assert!(
        (up - want).norm() < 1e-3,
        "posture 2 lifts the left foot by {up:?}"
    );
    // The right foot stays put through posture 5.
    for (i, q) in p.iter().take(5).enumerate() {
        let miss = (world(&legs.right, &q.right, q.pelvis) - centre(&legs.right)).norm();
        assert!(
            miss < 1e-3,
            "posture {} moves the right foot by {miss} m",
            i + 1
        );
    }
}

#[test]
fn the_planned_job_loads_with_biped_tomls_layout_and_ranges() {
    let dir = tempfile::tempdir().unwrap();
    let a = args(dir.path(), &[]);
    let outcome = command::plan(&a, &mut |_| {}).unwrap();
    let planned = Job::load(&outcome.out).unwrap();
    let original = Job::load(&root().join("scenarios/biped.toml")).unwrap();
    let names =
        |j: &Job| -> Vec<String> { j.layout().genes().iter().map(|g| g.name.clone()).collect() };
    assert_eq!(names(&planned), names(&original));
    assert_eq!(planned.phases().len(), original.phases().len());
    // The default numbers are those of biped.toml's plan: every planned centre within 1 mrad.
    let d = coordinator::gait_plan::check::differences(&original, &planned);
    let targets: Vec<_> = d.iter().filter(|g| g.name.ends_with(".target")).collect();
    assert_eq!(targets.len(), 45);
    for g in targets {
        assert!(g.middle < 1e-3, "{} moved by {} rad", g.name, g.middle);
        assert!(
            g.bounds < 2e-3,
            "{}'s bounds moved by {} rad",
            g.name,
            g.bounds
        );
    }
    let centre = Planner::genome(&planned);
    assert_eq!(centre.len(), original.layout().genes().len());
}

#[test]
fn feet_that_are_no_bodies_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let a = args(dir.path(), &["--feet", "l_foot,left_sole"]);
    let Err(e) = command::plan(&a, &mut |_| {}) else {
        panic!("a foot `left_sole` was accepted");
    };
    let message = e.to_string();
    assert!(message.contains("`left_sole` is not a body"), "{message}");
    assert!(
        message.contains("r_foot"),
        "the bodies are listed: {message}"
    );
    let out = a.out.clone().unwrap();
    assert!(!out.exists(), "a refused plan wrote {}", out.display());
    let b = args(dir.path(), &["--feet", "l_foot"]);
    let message = command::plan(&b, &mut |_| {}).err().unwrap().to_string();
    assert!(message.contains("`l_foot`"), "{message}");
}

#[test]
fn the_search_is_the_same_for_the_same_seed_and_differs_for_another() {
    let dir = tempfile::tempdir().unwrap();
    let run = |seed: &str| {
        let a = args(
            dir.path(),
            &["--budget", "6", "--trials", "1", "--seed", seed],
        );
        let mut log = Vec::new();
        let o = command::plan(&a, &mut |line| log.push(line)).unwrap();
        (o.found.best.numbers, o.found.best.text, log)
    };
    let (n1, t1, log1) = run("3");
    let (n2, t2, log2) = run("3");
    assert_eq!(log1, log2);
    assert_eq!(n1, n2);
    assert_eq!(t1, t2);
    assert!(log1.len() >= 2, "the search tried one plan: {log1:?}");
    let (_, _, log3) = run("4");
    assert_ne!(log1[1..], log3[1..], "the seed changes nothing");
}

#[test]
fn the_binary_writes_a_plan_and_refuses_a_foot_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sub/planned.toml");
    let run = |extra: &[&str]| {
        std::process::Command::new(env!("CARGO_BIN_EXE_coordinator"))
            .arg("gait-plan")
            .arg("--robot")
            .arg(root().join("scenarios/robots/biped.toml"))
            .arg("--template")
            .arg(root().join("scenarios/biped.toml"))
            .arg("--out")
            .arg(&out)
            .args(extra)
            .output()
            .unwrap()
    };
    let refused = run(&["--feet", "l_foot,nope"]);
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(!refused.status.success());
    assert!(stderr.contains("`nope` is not a body"), "{stderr}");
    assert!(!out.exists());
    let written = run(&[]);
    let stdout = String::from_utf8_lossy(&written.stdout);
    assert!(
        written.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&written.stderr)
    );
    assert!(stdout.contains("planned job:"), "{stdout}");
    Job::load(&out).unwrap();
}
