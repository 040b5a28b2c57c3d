//! MJCF out and in: every robot of the scenarios written as MJCF reads back as the same robot,
//! and a hand-written MuJoCo model of our own reads as the robot it describes.

mod common;

use common::{read, repo};
use protocol::mjcf_export::{export, MjcfOptions};
use protocol::pose::Pose;
use protocol::robot::{Ground, JointType, Robot, Shape, StartMode};
use protocol::scene::parse_robot;
use protocol::Source;
use toml::Value;

const OPTIONS: MjcfOptions = MjcfOptions {
    timestep: 1.0 / 60.0,
    gravity: 9.81,
};

/// A robot as MJCF round-trips it: masses given, rotations and axes in one canonical form, a
/// disabled ground at its defaults, probes by name.
fn canonical(mut r: Robot) -> Robot {
    for b in &mut r.bodies {
        b.mass = Some(b.mass());
        b.density = 1000.0;
        b.rotation = Pose::of_rpy(b.rotation, b.position).rpy();
    }
    for o in &mut r.obstacles {
        o.rotation = Pose::of_rpy(o.rotation, o.position).rpy();
    }
    for j in &mut r.joints {
        j.axes = j.directions();
        if j.kind == JointType::Fixed {
            j.limits = Vec::new();
            (j.stiffness, j.motor_damping, j.max_torque) = (0.0, 0.0, 0.0);
            j.start = StartMode::Free;
        }
    }
    if !r.ground.enabled {
        r.ground = Ground {
            enabled: false,
            ..Ground::default()
        };
    } else if r.ground.slope == 0.0 {
        r.ground.downhill = 0.0;
    }
    r.probes.sort_by(|a, b| a.name.cmp(&b.name));
    r
}

/// Where two values differ beyond 1e-9 (relative to the larger), by path.
fn differences(path: &str, a: &Value, b: &Value, out: &mut Vec<String>) {
    match (a, b) {
        (Value::Table(x), Value::Table(y)) => {
            for k in x.keys().chain(y.keys().filter(|k| !x.contains_key(*k))) {
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => differences(&format!("{path}.{k}"), u, v, out),
                    (u, v) => out.push(format!("{path}.{k}: {u:?} against {v:?}")),
                }
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (u, v)) in x.iter().zip(y).enumerate() {
                differences(&format!("{path}[{i}]"), u, v, out);
            }
        }
        (Value::Float(x), Value::Float(y))
            if (x - y).abs() > 1e-9 * x.abs().max(y.abs()).max(1.0) =>
        {
            out.push(format!("{path}: {x} against {y}"));
        }
        (Value::Float(_), Value::Float(_)) => {}
        (x, y) if x != y => out.push(format!("{path}: {x} against {y}")),
        _ => {}
    }
}

fn read_back(origin: &str, xml: &str) -> Robot {
    protocol::mjcf::parse(Source::new(origin, xml)).unwrap_or_else(|e| panic!("{e}\n{xml}"))
}

#[test]
fn every_scenario_robot_reads_back_from_its_mjcf_export_as_the_same_robot() {
    let files = [
        "scenarios/robots/arm.toml",
        "scenarios/robots/arm.urdf",
        "scenarios/robots/biped.toml",
        "scenarios/robots/quadruped.toml",
        "scenarios/robots/sphere-plate.toml",
        "scenarios/robots/tunnel-arm.toml",
        "tests/jobs/robots/stepper.toml",
    ];
    for file in files {
        let text = read(file);
        let robot = parse_robot(Source::new(file, &text)).unwrap_or_else(|e| panic!("{e}"));
        let xml = export(&robot, &OPTIONS);
        let back = read_back("export.xml", &xml);
        assert_eq!(back.bodies.len(), robot.bodies.len(), "{file}");
        assert_eq!(back.joints.len(), robot.joints.len(), "{file}");
        let mass = |r: &Robot| r.bodies.iter().map(|b| b.mass()).sum::<f64>();
        assert!((mass(&back) - mass(&robot)).abs() < 1e-9, "{file}");
        let (a, b) = (canonical(robot), canonical(back));
        let mut found = Vec::new();
        let (a, b) = (Value::try_from(&a).unwrap(), Value::try_from(&b).unwrap());
        differences(file, &a, &b, &mut found);
        assert!(found.is_empty(), "{file}:\n{}", found.join("\n"));
    }
}

#[test]
fn the_quadruped_exports_its_masses_joint_ranges_and_motors() {
    let text = read("scenarios/robots/quadruped.toml");
    let robot = parse_robot(Source::new("quadruped.toml", &text)).unwrap();
    let xml = export(&robot, &OPTIONS);
    assert_eq!(
        xml.matches("<joint ").count(),
        8,
        "4 universal hips, two hinges each"
    );
    assert_eq!(xml.matches("<position ").count(), 8);
    assert_eq!(xml.matches(r#"range="-1 1""#).count(), 8);
    assert!(xml.contains(r#"<inertial pos="0 0 0" mass="4" "#), "{xml}");
    assert!(xml.contains(r#"timestep="0.016666666666666666" gravity="0 0 -9.81""#));
    assert!(xml.contains(r#"<freejoint name="torso"/>"#));
}

#[test]
fn a_mujoco_model_of_our_own_reads_as_the_robot_it_describes() {
    let file = "tests/jobs/robots/hopper.xml";
    let robot = parse_robot(Source::new(repo(file).to_str().unwrap(), &read(file)))
        .unwrap_or_else(|e| panic!("{e}"));
    let names: Vec<&str> = robot.bodies.iter().map(|b| b.name.as_str()).collect();
    assert_eq!(names, ["torso", "thigh", "shin", "foot"]);
    let torso = &robot.bodies[0];
    assert_eq!((torso.shape, torso.fixed), (Shape::Box, false));
    // The shin is a `fromto` capsule from z = 0.55 to z = 0.15 (0.4 m long, 0.04 m radius).
    let shin = &robot.bodies[2];
    assert_eq!(shin.shape, Shape::Capsule);
    assert!((shin.length.unwrap() - 0.4).abs() < 1e-12 && (shin.position[2] - 0.35).abs() < 1e-12);
    let kinds: Vec<(&str, JointType)> = robot
        .joints
        .iter()
        .map(|j| (j.name.as_str(), j.kind))
        .collect();
    assert_eq!(
        kinds,
        [
            ("hip", JointType::Universal),
            ("knee", JointType::Hinge),
            ("ankle", JointType::Fixed)
        ]
    );
    let hip = &robot.joints[0];
    // Degrees in the file (the compiler's default), radians here; the class's gains.
    assert!(
        (hip.limits[0][1] - 60f64.to_radians()).abs() < 1e-12,
        "{:?}",
        hip.limits
    );
    assert_eq!(
        (hip.stiffness, hip.motor_damping, hip.max_torque),
        (80.0, 4.0, 40.0)
    );
    assert_eq!(robot.joints[1].start, StartMode::Hold);
    assert_eq!(robot.probes.len(), 1);
    let toe = &robot.probes[0];
    assert_eq!((toe.name.as_str(), toe.body.as_str()), ("toe", "foot"));
    assert!(
        (toe.point[0] - 0.1).abs() < 1e-12 && (toe.point[2] + 0.02).abs() < 1e-12,
        "{toe:?}"
    );
    assert!(robot.ground.enabled && robot.ground.friction == 0.9);
    assert_eq!(robot.targets[0].name, "goal");
}

#[test]
fn what_a_robot_cannot_be_is_named_with_its_line() {
    let model = |body: &str| {
        format!(
            "<mujoco>\n<worldbody>\n<geom type=\"plane\" size=\"0 0 1\"/>\n{body}\n</worldbody>\n</mujoco>\n"
        )
    };
    let cases = [
        (
            "<body name=\"a\" pos=\"0 0 1\">\n<freejoint/>\n<geom type=\"box\" size=\"1 1 1\"/>\n<geom type=\"sphere\" size=\"1\"/>\n</body>",
            "x.xml:4: body `a` has 2 geoms",
        ),
        (
            "<body name=\"a\" pos=\"0 0 1\">\n<joint name=\"b\" type=\"ball\"/>\n<geom type=\"box\" size=\"1 1 1\"/>\n</body>",
            "x.xml:4: body `a` moves by joints [Ball]",
        ),
        (
            "<body name=\"a\" pos=\"0 0 1\">\n<joint name=\"h\" stiffness=\"5\"/>\n<geom type=\"box\" size=\"1 1 1\"/>\n</body>",
            "x.xml:5: joint `h` has a spring (stiffness 5)",
        ),
    ];
    for (body, expected) in cases {
        let text = model(body);
        let e = protocol::mjcf::parse(Source::new("x.xml", &text))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with(expected), "{e}\nexpected {expected}");
    }
    let e = protocol::mjcf::parse(Source::new("x.xml", "<mujoco><worldbody>")).unwrap_err();
    assert!(e.to_string().starts_with("x.xml:"), "{e}");
}
