//! URDF robot descriptions: the URDF arm is the TOML arm, frames chain from the root, and what
//! cannot be simulated (unknown links, floating and planar joints, meshes) is refused with the
//! file, the line and why.

mod common;

use protocol::robot::{JointType, Robot};
use protocol::{Includes, Job};
use std::path::PathBuf;

use common::{read, repo};

fn urdf(text: &str) -> Result<Robot, String> {
    protocol::urdf::parse(protocol::Source::new("robot.urdf", text)).map_err(|e| e.to_string())
}

fn close(a: &[f64], b: &[f64], what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() < 1e-9, "{what}: {a:?} != {b:?}");
    }
}

#[test]
fn the_urdf_arm_is_the_toml_arm() {
    let toml = Robot::parse(protocol::Source::new(
        "arm.toml",
        &read("scenarios/robots/arm.toml"),
    ))
    .unwrap();
    let urdf = urdf(&read("scenarios/robots/arm.urdf")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(urdf.bodies.len(), toml.bodies.len());
    for (u, t) in urdf.bodies.iter().zip(&toml.bodies) {
        assert_eq!(u.name, t.name);
        assert_eq!(u.shape, t.shape, "{}", t.name);
        assert_eq!((u.size, u.radius, u.length), (t.size, t.radius, t.length));
        assert_eq!(
            (u.mass(), u.fixed, u.collides),
            (t.mass(), t.fixed, t.collides)
        );
        assert_eq!(u.friction, t.friction);
        close(&u.position, &t.position, &t.name);
        close(&u.rotation, &t.rotation, &t.name);
    }
    assert_eq!(urdf.joints.len(), toml.joints.len());
    for (u, t) in urdf.joints.iter().zip(&toml.joints) {
        assert_eq!(
            (&u.name, u.kind, &u.parent, &u.child),
            (&t.name, t.kind, &t.parent, &t.child)
        );
        close(&u.anchor, &t.anchor, &t.name);
        close(u.axes.as_flattened(), t.axes.as_flattened(), &t.name);
        close(u.limits.as_flattened(), t.limits.as_flattened(), &t.name);
        let gains = |j: &protocol::robot::Joint| {
            [
                j.stiffness,
                j.motor_damping,
                j.max_torque,
                j.damping,
                j.armature,
            ]
        };
        assert_eq!(gains(u), gains(t), "{}", t.name);
        assert_eq!(u.start, t.start);
    }
    assert_eq!(urdf.probes.len(), 1);
    close(&urdf.probes[0].point, &toml.probes[0].point, "probe");
    // Here the conversion is exact: the two descriptions are the same robot, bit for bit.
    assert_eq!(urdf, toml);
    assert_eq!(urdf.sensors(), toml.sensors());
    assert_eq!(urdf.channels(), toml.channels());
}

#[test]
fn a_job_names_a_urdf_robot_as_it_names_a_toml_one() {
    let text = read("scenarios/arm-reach.toml").replace("robots/arm.toml", "robots/arm.urdf");
    let includes: Includes = [(
        "robots/arm.urdf".to_string(),
        read("scenarios/robots/arm.urdf"),
    )]
    .into_iter()
    .collect();
    let job = Job::parse_with(&text, "scenarios/arm-reach.toml", includes)
        .unwrap_or_else(|e| panic!("{e}"));
    let toml = Job::load(&repo("scenarios/arm-reach.toml")).unwrap();
    assert_eq!(job.scene().sensors(), toml.scene().sensors());
    assert_eq!(job.layout().genes(), toml.layout().genes());
    // Loading from the file system reads the URDF file into the job's includes.
    let dir = tempfile_dir();
    std::fs::create_dir_all(dir.join("robots")).unwrap();
    std::fs::write(dir.join("job.toml"), &text).unwrap();
    std::fs::copy(
        repo("scenarios/robots/arm.urdf"),
        dir.join("robots/arm.urdf"),
    )
    .unwrap();
    let loaded = Job::load(&dir.join("job.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(loaded.digest(), job.digest());
    std::fs::remove_dir_all(dir).unwrap();
}

fn tempfile_dir() -> PathBuf {
    std::env::temp_dir().join(format!("gge-urdf-test-{}", std::process::id()))
}

/// A free torso placed by a floating joint from `world`, turned a quarter about z, with a leg
/// on a hinge at the torso's +x end.
const ROTATED: &str = r#"<robot name="walker">
  <link name="world"/>
  <joint name="place" type="floating">
    <parent link="world"/>
    <child link="torso"/>
    <origin xyz="0 0 0.5" rpy="0 0 1.5707963267948966"/>
  </joint>
  <link name="torso">
    <collision><geometry><box size="2 0.4 0.2"/></geometry></collision>
  </link>
  <joint name="hip" type="continuous">
    <parent link="torso"/>
    <child link="leg"/>
    <origin xyz="1 0 0"/>
    <axis xyz="1 0 0"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="leg">
    <inertial>
      <mass value="2"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/>
    </inertial>
    <collision>
      <origin xyz="0 0 -0.2"/>
      <geometry><cylinder radius="0.05" length="0.4"/></geometry>
    </collision>
  </link>
  <gge>
    <body name="leg" friction="0.7"/>
    <joint name="hip" stiffness="50" start="free"/>
    <probe name="foot" body="leg" point="0 0 -0.4"/>
    <ground friction="0.9"/>
    <obstacle name="wall" size="0.1 2 1" position="3 0 0.5"/>
  </gge>
</robot>
"#;

#[test]
fn frames_chain_from_the_root_and_carry_the_axes() {
    let r = urdf(ROTATED).unwrap_or_else(|e| panic!("{e}"));
    let (torso, leg) = (&r.bodies[0], &r.bodies[1]);
    assert!(
        !torso.fixed,
        "a floating joint from world only places the root"
    );
    close(&torso.position, &[0.0, 0.0, 0.5], "torso");
    close(
        &torso.rotation,
        &[0.0, 0.0, std::f64::consts::FRAC_PI_2],
        "torso",
    );
    assert_eq!(
        torso.mass, None,
        "no inertial: the mass follows from the density"
    );
    close(&leg.position, &[0.0, 1.0, 0.3], "leg");
    assert_eq!((leg.mass, leg.friction), (Some(2.0), 0.7));
    assert_eq!(r.joints.len(), 1);
    let hip = &r.joints[0];
    assert_eq!((hip.kind, hip.parent.as_str()), (JointType::Hinge, "torso"));
    close(&hip.anchor, &[0.0, 1.0, 0.5], "hip");
    close(&hip.axes[0], &[0.0, 1.0, 0.0], "hip axis");
    assert!(hip.limits.is_empty(), "continuous: no stops");
    assert_eq!((hip.damping, hip.stiffness), (0.5, 50.0));
    assert_eq!(hip.max_torque, 10.0, "no effort: the default torque bound");
    // The probe's point is in the leg's link frame: the body's centre is 0.2 below it.
    close(&r.probes[0].point, &[0.0, 0.0, -0.2], "foot");
    assert_eq!((r.ground.friction, r.obstacles.len()), (0.9, 1));
}

/// The line of ROTATED where `needle` first is.
fn line(needle: &str) -> usize {
    common::line_of(ROTATED, needle)
}

/// The error for the ROTATED robot with `from` replaced by `to`.
fn refused(from: &str, to: &str) -> String {
    let text = ROTATED.replacen(from, to, 1);
    assert_ne!(text, ROTATED, "{from}");
    match urdf(&text) {
        Ok(_) => panic!("accepted with {to}"),
        Err(e) => e,
    }
}

#[test]
fn an_unknown_link_is_refused_at_its_joint() {
    assert_eq!(
        refused(r#"<parent link="torso"/>"#, r#"<parent link="torsoo"/>"#),
        format!(
            "robot.urdf:{}: joint `hip`: parent link `torsoo` is not a link of this robot (links: torso, leg)",
            line(r#"name="hip""#)
        )
    );
}

#[test]
fn a_floating_or_planar_joint_between_links_is_refused() {
    for kind in ["floating", "planar"] {
        let err = refused(r#"type="continuous""#, &format!(r#"type="{kind}""#));
        assert!(
            err.starts_with(&format!(
                "robot.urdf:{}: joint `hip` is {kind}, which cannot be simulated",
                line(r#"name="hip""#)
            )),
            "{err}"
        );
    }
}

#[test]
fn a_mesh_is_refused() {
    let err = refused(
        r#"<cylinder radius="0.05" length="0.4"/>"#,
        r#"<mesh filename="package://walker/leg.stl"/>"#,
    );
    assert_eq!(
        err,
        format!("robot.urdf:{}: link `leg`: mesh `package://walker/leg.stl` is not supported; give the link a box, sphere, cylinder or capsule <collision>", line(r#"<link name="leg""#))
    );
}

#[test]
fn what_urdf_leaves_unsaid_is_refused_with_a_reason() {
    // (from, to, the line's needle in ROTATED, the message's start)
    let cases = [
        (
            r#"type="continuous""#,
            r#"type="revolute""#,
            r#"name="hip""#,
            "joint `hip`: a revolute joint needs <limit lower",
        ),
        (
            r#"<body name="leg""#,
            r#"<body name="lleg""#,
            "<body name",
            "<gge>: <body>: `lleg` is not a body of this robot (bodies: torso, leg)",
        ),
        (
            r#"stiffness="50""#,
            r#"axes="1 0 0""#,
            "stiffness=",
            "<gge>: <joint>: `axes` cannot be set on joint `hip` here",
        ),
        (
            r#"stiffness="50""#,
            r#"stiffness="stiff""#,
            "stiffness=",
            "<gge>: <joint>: invalid type: string \"stiff\", expected f64",
        ),
        (
            r#"body="leg" point"#,
            r#"body="arm" point"#,
            "<probe",
            "probe `foot`: body `arm` is neither a body of this robot nor `com`",
        ),
        (
            "<ground ",
            "<grund ",
            "<ground",
            "<gge>: <grund>: unknown element `grund`",
        ),
        (
            r#"<link name="leg">"#,
            r#"<link name="world">"#,
            r#"<link name="world""#,
            "link `world` is the fixed world: it cannot have geometry or mass",
        ),
        (
            "</collision>\n  </link>\n  <joint",
            "</collision>\n  </lnk>\n  <joint",
            "</link>\n  <joint",
            "not well-formed XML",
        ),
    ];
    for (from, to, needle, expect) in cases {
        let err = refused(from, to);
        let expect = format!("robot.urdf:{}: {expect}", line(needle));
        assert!(err.starts_with(&expect), "{expect}\n{err}");
    }
}
