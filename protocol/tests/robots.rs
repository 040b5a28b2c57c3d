//! Robot descriptions as jobs use them: every scenario robot loads, and a description or a job
//! that names a body, joint, axis or sensor the robot does not have is refused with the file,
//! the line and what is known.

mod common;

use protocol::scene::Scene;
use protocol::{Includes, Job};

use common::{line_of, read, repo};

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

#[test]
fn every_scenario_robot_loads_with_its_job() {
    for job in ["arm-reach.toml", "quadruped-guided.toml"] {
        let job = Job::load(&repo("scenarios").join(job)).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(job.includes().len(), 1);
        assert!(job.scene().sensors().len() > 10);
    }
}

#[test]
fn free_bodies_are_surroundings_that_every_body_can_sense() {
    let text = read("scenarios/robots/sphere-plate.toml");
    let robot = protocol::robot::Robot::parse(protocol::Source::new("sphere-plate.toml", &text))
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

/// The quadruped stand job's `[scene.gait]` table on the torso and two feet, before its
/// measurements (`airborne` as given, e.g. "" for the default).
fn with_gait(job: String, feet: &str, airborne: &str) -> String {
    job.replace(
        "[scene.measurements]",
        &format!("[scene.gait]\nbody = \"torso\"\nfeet = {feet}\n{airborne}\n[scene.measurements]"),
    )
}

fn accepted(job: impl Fn(String) -> String) -> Job {
    let text = job(read("tests/jobs/quadruped-stand.toml"));
    Job::parse_with(
        &text,
        "tests/jobs/quadruped-stand.toml",
        [(
            "../../scenarios/robots/quadruped.toml".to_string(),
            read("scenarios/robots/quadruped.toml"),
        )]
        .into_iter()
        .collect(),
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

const FALL: &str = "fall = { body = \"torso\", below = 0.1, tilt = 0.5 }";
const BODIES: &str = "(bodies: torso, leg1, foot1, leg2, foot2, leg3, foot3, leg4, foot4)";

#[test]
fn may_touch_and_gait_bodies_must_be_bodies_of_the_robot_on_a_ground() {
    let line = line_of(&read("tests/jobs/quadruped-stand.toml"), "[scene]");
    fn may_touch(list: &'static str) -> impl Fn(String) -> String {
        move |j: String| {
            j.replace(
                FALL,
                &format!("fall = {{ body = \"torso\", may_touch = {list} }}"),
            )
        }
    }
    let err = edited(may_touch("[\"foot1\", \"paw\"]"), |r| r);
    assert_eq!(
        err,
        format!("tests/jobs/quadruped-stand.toml:{line}: scene.fall.may_touch: `paw` is not a body of robot `quadruped` {BODIES}")
    );
    let no_ground = |r: String| r.replace("[ground]\nfriction = 1.0", "[ground]\nenabled = false");
    let err = edited(may_touch("[\"foot1\"]"), no_ground);
    assert!(
        err.ends_with("scene.fall.may_touch reads ground contacts, but robot `quadruped` has no ground ([ground] enabled = false)"),
        "{err}"
    );
    let job = accepted(may_touch("[]"));
    let Scene::Robot(scene) = job.scene() else {
        panic!("a robot job")
    };
    assert_eq!(scene.spec.fall.as_ref().unwrap().may_touch, Some(vec![]));

    let err = edited(|j| with_gait(j, "[\"foot1\", \"hoof\"]", ""), |r| r);
    assert!(
        err.ends_with(&format!(
            "scene.gait.feet: `hoof` is not a body of robot `quadruped` {BODIES}"
        )),
        "{err}"
    );
    let err = edited(
        |j| {
            with_gait(j, "[\"foot1\", \"foot2\"]", "")
                .replace("body = \"torso\"\nfeet", "body = \"hip\"\nfeet")
        },
        |r| r,
    );
    assert!(
        err.ends_with(&format!(
            "scene.gait.body `hip` is not a body of robot `quadruped` {BODIES}"
        )),
        "{err}"
    );
    for (feet, shown) in [
        ("[\"foot1\"]", "[foot1]"),
        ("[\"foot1\", \"foot2\", \"foot3\"]", "[foot1, foot2, foot3]"),
        ("[\"foot1\", \"foot1\"]", "[foot1, foot1]"),
    ] {
        let err = edited(|j| with_gait(j, feet, ""), |r| r);
        assert!(
            err.ends_with(&format!(
                "scene.gait.feet must name exactly two different bodies, found {shown}"
            )),
            "{err}"
        );
    }
    let err = edited(
        |j| with_gait(j, "[\"foot1\", \"foot2\"]", "airborne = -0.5"),
        |r| r,
    );
    assert!(
        err.ends_with("scene.gait.airborne must be a number of seconds >= 0, found -0.5"),
        "{err}"
    );
    let err = edited(|j| with_gait(j, "[\"foot1\", \"foot2\"]", ""), no_ground);
    assert!(
        err.ends_with("scene.gait reads ground contacts, but robot `quadruped` has no ground ([ground] enabled = false)"),
        "{err}"
    );
    let job = accepted(|j| with_gait(j, "[\"foot1\", \"foot2\"]", ""));
    let Scene::Robot(scene) = job.scene() else {
        panic!("a robot job")
    };
    assert_eq!(
        scene.spec.gait.as_ref().unwrap().airborne,
        0.1,
        "the default"
    );
}

#[test]
fn bad_measurement_scales_and_starts_are_refused_with_the_values() {
    let line = line_of(&read("tests/jobs/quadruped-stand.toml"), "[scene]");
    let x = "x = { sensor = \"torso.x\", reduce = \"delta\" }";
    for (keys, message) in [
        (
            "scale = 0.0",
            "measurement `x`: scale must be a finite, non-zero number, found 0",
        ),
        (
            "scale = inf",
            "measurement `x`: scale must be a finite, non-zero number, found inf",
        ),
        (
            "from = -1.5",
            "measurement `x`: from must be a finite number of seconds >= 0, found -1.5",
        ),
        (
            "from = nan",
            "measurement `x`: from must be a finite number of seconds >= 0, found NaN",
        ),
        (
            "from = 3.0, to = 2.0",
            "measurement `x`: to must be a finite number of seconds >= from (3), found 2",
        ),
    ] {
        let err = edited(
            |j| {
                j.replace(
                    x,
                    &format!("x = {{ sensor = \"torso.x\", reduce = \"delta\", {keys} }}"),
                )
            },
            |r| r,
        );
        assert_eq!(
            err,
            format!("tests/jobs/quadruped-stand.toml:{line}: {message}")
        );
    }
    let job = accepted(|j| {
        j.replace(
            x,
            "x = { sensor = \"torso.x\", reduce = \"delta\", scale = -15.625, from = 2.5 }",
        )
    });
    let Scene::Robot(scene) = job.scene() else {
        panic!("a robot job")
    };
    let m = &scene.spec.measurements["x"];
    assert_eq!((m.scale, m.from), (-15.625, 2.5));
    // 2.5 s at 1/30 s is state 75; 2.51 s is state 76.
    assert_eq!(m.from_step(1.0 / 30.0), 75);
    assert_eq!(m.to_step(1.0 / 30.0), u32::MAX, "no `to`: to the end");
    assert_eq!(scene.spec.measurements["y"].from_step(1.0 / 30.0), 0);
    let at = |from: f64| {
        let mut m = m.clone();
        m.from = from;
        m.from_step(1.0 / 30.0)
    };
    assert_eq!(at(2.51), 76);
    // 8.3 / dt is 249.00000000000003 in f64: within 1e-9 of a step, that is state 249.
    assert_eq!(at(8.3), 249);
}

#[test]
fn gait_measurement_names_are_built_in_only_with_a_gait() {
    let distance = |j: String| {
        j.replace(
            "[scene.measurements]\n",
            "[scene.measurements]\ndistance = { sensor = \"torso.x\", reduce = \"delta\" }\n",
        )
    };
    // Without a gait, `distance` is the job's own.
    let job = accepted(distance);
    assert!(job.scene().measurements().contains(&"distance"));
    let err = edited(
        |j| with_gait(distance(j), "[\"foot1\", \"foot2\"]", ""),
        |r| r,
    );
    assert!(
        err.ends_with("measurement `distance` is built in (time, steps, fallen, fall_time, touched, distance, drift, footsteps, step_length, clearance); choose another name"),
        "{err}"
    );
    let err = edited(
        |j| j.replace("formula = \"z_low\"", "formula = \"footsteps\""),
        |r| r,
    );
    assert!(err.contains("footsteps"), "{err}");
    let job = accepted(|j| {
        with_gait(j, "[\"foot1\", \"foot2\"]", "airborne = 0.2").replace(
            "formula = \"z_low\"",
            "formula = \"footsteps + distance - abs(drift)\"",
        )
    });
    assert_eq!(
        job.scene().measurements(),
        [
            "time",
            "steps",
            "fallen",
            "fall_time",
            "touched",
            "distance",
            "drift",
            "footsteps",
            "step_length",
            "clearance",
            "theta",
            "tilt_high",
            "x",
            "y",
            "z_low"
        ]
    );
}

#[test]
fn impulse_joints_are_hinges_or_balls_with_right_angled_axes_and_no_passive_dynamics() {
    // The quadruped's hips are universal joints; its j1 block ends with `armature = 0.002`.
    let on_j1 = |extra: &'static str| move |r: String| r.replacen("armature = 0.002", extra, 1);
    let universal = edited(|j| j, on_j1("multibody = false"));
    assert!(
        universal.contains(
            "joint `j1`: `multibody = false` is for hinge and ball joints, not universal"
        ),
        "{universal}"
    );
    let ball = |axes: &'static str, extra: &'static str| {
        move |r: String| {
            r.replacen("type = \"universal\"", "type = \"ball\"", 1)
                .replacen("axes = [[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]", axes, 1)
                .replacen("limits = [[-1.0, 1.0], [-1.0, 1.0]]", "", 1)
                .replacen("armature = 0.002", extra, 1)
        }
    };
    let skew = edited(
        |j| j,
        ball(
            "axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 1.0, 1.0]]",
            "multibody = false",
        ),
    );
    assert!(skew.contains("axes must be at right angles"), "{skew}");
    let damped = edited(
        |j| j,
        ball(
            "axes = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]",
            "multibody = false\ndamping = 0.5",
        ),
    );
    assert!(
        damped.contains("has no `damping` or `armature`, found 0.5 and 0"),
        "{damped}"
    );
    // The biped's neck and shoulders are impulse balls, its elbows multibody hinges.
    let biped = Job::load(&repo("scenarios/biped.toml")).unwrap_or_else(|e| panic!("{e}"));
    let Scene::Robot(scene) = biped.scene() else {
        panic!()
    };
    let impulse: Vec<&str> = scene
        .robot
        .joints
        .iter()
        .filter(|j| !j.multibody)
        .map(|j| j.name.as_str())
        .collect();
    assert_eq!(impulse, ["neck", "l_shoulder", "r_shoulder"]);
}

#[test]
fn replay_seconds_must_be_at_least_one_step() {
    let err = edited(
        |j| j.replace("steps = 300", "steps = 300\nreplay_seconds = 0.01"),
        |r| r,
    );
    assert!(
        err.contains("simulation.replay_seconds must be at least one step (0.03333333333333333 s), found 0.01"),
        "{err}"
    );
}
