//! Robot descriptions as jobs use them: every scenario robot loads, and a description or a job
//! that names a body, joint, axis or sensor the robot does not have is refused with the file,
//! the line and what is known.

use protocol::{Includes, Job};
use std::path::{Path, PathBuf};

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

fn read(path: &str) -> String {
    std::fs::read_to_string(repo(path)).unwrap()
}

/// The quadruped stand job with its job text and robot text edited.
fn edited(job: impl Fn(String) -> String, robot: impl Fn(String) -> String) -> String {
    let robot_path = "../../scenarios/robots/quadruped.toml";
    let includes: Includes = [(
        robot_path.to_string(),
        robot(read("scenarios/robots/quadruped.toml")),
    )]
    .into_iter()
    .collect();
    let text = job(read("tests/jobs/quadruped-stand.toml"));
    match Job::parse_with(&text, "tests/jobs/quadruped-stand.toml", includes) {
        Ok(_) => panic!("accepted"),
        Err(e) => e.to_string(),
    }
}

fn line_of(text: &str, needle: &str) -> usize {
    text[..text.find(needle).unwrap()].matches('\n').count() + 1
}

#[test]
fn every_scenario_robot_loads_with_its_job() {
    for job in ["arm-reach.toml", "quadruped-guided.toml"] {
        let job = Job::load(&repo("scenarios").join(job)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(job.includes.len(), 1);
        assert!(job.file.scene.sensors().len() > 10);
    }
}

#[test]
fn free_bodies_are_surroundings_that_every_body_can_sense() {
    let robot = protocol::robot::Robot::parse(
        &read("scenarios/robots/sphere-plate.toml"),
        "sphere-plate.toml",
    )
    .unwrap_or_else(|e| panic!("{e}"));
    // The sphere `s` is linked to nothing; the arm and the plate are one articulation.
    assert_eq!(robot.surroundings(), ["ground", "s"]);
    let sensors = robot.sensors();
    for name in [
        "p.touches.s",
        "r1.touches.s",
        "touches.s",
        "s.touches.ground",
    ] {
        assert!(sensors.iter().any(|n| n == name), "no sensor {name}");
    }
    assert!(!sensors.iter().any(|n| n == "p.touches.r3"));
}

#[test]
fn a_joint_naming_an_unknown_body_is_refused_at_its_line() {
    let robot = read("scenarios/robots/quadruped.toml");
    let err = edited(
        |j| j,
        |r| r.replacen("child = \"leg3\"", "child = \"leg9\"", 1),
    );
    let line = line_of(&robot, "name = \"j3\"");
    assert!(
        err.starts_with(&format!("tests/jobs/../../scenarios/robots/quadruped.toml:{line}: joint `j3`: child `leg9` is not a body of this robot (bodies: torso, leg1")),
        "{err}"
    );
}

#[test]
fn an_action_on_an_axis_the_joint_does_not_have_is_refused() {
    let err = edited(
        |j| {
            j.replace(
                "[network]\n",
                "[network]\n[[network.actions]]\nname = \"a\"\ntype = \"direct\"\nchannel = \"j1.axis3\"\ntarget = { fixed = 0.0 }\nurgency = { fixed = 1.0 }\nmax_torque = { fixed = 1.0 }\n[[network.vectors]]\nfrom = \"root\"\nto = \"a\"\nvalue = { fixed = 0.0 }\n",
            )
        },
        |r| r,
    );
    assert!(err.contains("action `a` drives channel `j1.axis3`, which this scene does not have (channels: j1.axis1, j1.axis1.torque, j1.axis1.adjust, j1.axis2"), "{err}");
    assert!(err.starts_with("tests/jobs/quadruped-stand.toml:"), "{err}");
}

#[test]
fn a_measurement_of_an_unknown_sensor_or_a_bad_fall_body_is_refused() {
    let err = edited(
        |j| j.replace("sensor = \"torso.x\"", "sensor = \"torso.q\""),
        |r| r,
    );
    assert!(err.contains("measurement `x` reads sensor `torso.q`, which robot `quadruped` does not have (sensors: torso.x, torso.y"), "{err}");
    let err = edited(|j| j.replace("body = \"torso\"", "body = \"tail\""), |r| r);
    assert!(
        err.contains("scene.fall.body `tail` is not a body of robot `quadruped`"),
        "{err}"
    );
}

#[test]
fn a_missing_robot_file_names_the_path() {
    let dir = std::env::temp_dir().join(format!("gge-robot-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let job = dir.join("j.toml");
    std::fs::write(&job, read("tests/jobs/quadruped-stand.toml")).unwrap();
    let err = Job::load(&job).unwrap_err().to_string();
    assert!(
        err.contains("scenarios/robots/quadruped.toml: cannot read"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}
