//! A robot description written as a MuJoCo model (MJCF), for MuJoCo to simulate beside us
//! (docs/mujoco.md): the bodies nested along the joint tree with their masses and inertias,
//! universal and ball joints as hinges in sequence, the motors as position servos, the ground,
//! obstacles and targets. What MJCF has no word for goes into `<custom>` texts that
//! [`crate::mjcf`] reads back.

use crate::pose::{apply_inverse, Pose};
use crate::robot::{Body, Joint, JointType, Probe, Robot, Shape, StartMode, WORLD};
use quick_xml::escape::escape;
use std::collections::BTreeMap;
use std::fmt::Write;

/// The simulation settings a model carries: MuJoCo's physics step and gravity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MjcfOptions {
    /// Seconds per physics step: the job's `dt / substeps`.
    pub timestep: f64,
    /// m/s², downwards.
    pub gravity: f64,
}

/// MJCF contact bits: an articulation's bodies (`ROBOT`) touch the world and free bodies
/// (`WORLD_BITS`) but not each other, as in our scenes (two articulations do not touch either).
const ROBOT_BITS: (u32, u32) = (1, 2);
const WORLD_BITS: (u32, u32) = (3, 3);

/// The MJCF model of `robot`.
pub fn export(robot: &Robot, options: &MjcfOptions) -> String {
    let mut x = String::new();
    let _ = writeln!(x, "<mujoco model=\"{}\">", esc(&robot.name));
    x.push_str("  <compiler angle=\"radian\" autolimits=\"true\"/>\n");
    let _ = writeln!(
        x,
        "  <option timestep=\"{}\" gravity=\"0 0 {}\" integrator=\"implicitfast\"/>",
        num(options.timestep),
        num(-options.gravity)
    );
    custom(&mut x, robot);
    x.push_str("  <worldbody>\n");
    world_geoms(&mut x, robot);
    let tree = Tree::of(robot);
    for body in &robot.bodies {
        if tree.joint_of(&body.name).is_none() {
            tree.write_body(&mut x, body, None, 2);
        }
    }
    x.push_str("  </worldbody>\n");
    actuators(&mut x, robot);
    x.push_str("</mujoco>\n");
    x
}

/// The names MuJoCo's hinges of joint `j` take: its own name for one axis, `<j>.axis<k>` for
/// several (the name of the channel that drives it).
pub fn hinge_names(j: &Joint) -> Vec<String> {
    match j.kind.axes() {
        1 => vec![j.name.clone()],
        n => (1..=n).map(|k| format!("{}.axis{k}", j.name)).collect(),
    }
}

/// The description, non-default joint settings and probes that sites cannot say.
fn custom(x: &mut String, robot: &Robot) {
    let mut texts: Vec<(String, String)> = Vec::new();
    if !robot.description.is_empty() {
        texts.push(("gge:description".into(), robot.description.clone()));
    }
    // MJCF nests bodies along the tree; the order of the description (and of its sensors).
    let names = |it: &mut dyn Iterator<Item = &str>| it.collect::<Vec<_>>().join(" ");
    let bodies = names(&mut robot.bodies.iter().map(|b| b.name.as_str()));
    let joints = names(&mut robot.joints.iter().map(|j| j.name.as_str()));
    texts.push(("gge:order:bodies".into(), bodies));
    texts.push(("gge:order:joints".into(), joints));
    for j in &robot.joints {
        let mut data = Vec::new();
        if j.kind == JointType::Fixed {
            // MJCF nests a welded body without a joint element to carry the name.
            data.push(format!("welds={}", j.child));
            data.push(format!("anchor={}", vec3(j.anchor).replace(' ', ",")));
        }
        if j.start == StartMode::Free {
            data.push("start=free".to_string());
        }
        if !j.multibody {
            data.push("multibody=false".to_string());
        }
        if !data.is_empty() {
            texts.push((format!("gge:joint:{}", j.name), data.join(" ")));
        }
    }
    for p in &robot.probes {
        if let Some(data) = probe_extras(p) {
            texts.push((format!("gge:probe:{}", p.name), data));
        }
    }
    if texts.is_empty() {
        return;
    }
    x.push_str("  <custom>\n");
    for (name, data) in texts {
        let _ = writeln!(
            x,
            "    <text name=\"{}\" data=\"{}\"/>",
            esc(&name),
            esc(&data)
        );
    }
    x.push_str("  </custom>\n");
}

/// A probe's settings beyond a site at its point: its reference and offset, or all of it for
/// a probe of the centre of mass (which has no body to put a site on).
fn probe_extras(p: &Probe) -> Option<String> {
    let mut data = Vec::new();
    if p.body == crate::robot::COM {
        data.push("body=com".to_string());
    }
    if p.relative_to != WORLD {
        data.push(format!("relative_to={}", p.relative_to));
    }
    if p.offset != [0.0; 3] {
        data.push(format!("offset={}", vec3(p.offset).replace(' ', ",")));
    }
    (!data.is_empty()).then(|| data.join(" "))
}

/// The ground plane, the obstacles and the targets.
fn world_geoms(x: &mut String, robot: &Robot) {
    let g = &robot.ground;
    if g.enabled {
        let n = g.normal();
        // The rotation that takes z to the ground's normal: about z × n by the slope.
        let axis = [-n[1], n[0], 0.0];
        let half = g.slope.to_radians() / 2.0;
        let len = (axis[0] * axis[0] + axis[1] * axis[1]).sqrt();
        let q = if len < 1e-12 {
            [1.0, 0.0, 0.0, 0.0]
        } else {
            let s = half.sin() / len;
            [half.cos(), axis[0] * s, axis[1] * s, 0.0]
        };
        let _ = writeln!(
            x,
            "    <geom name=\"ground\" type=\"plane\" size=\"0 0 1\" pos=\"0 0 {}\" quat=\"{}\" friction=\"{}\" contype=\"{}\" conaffinity=\"{}\"/>",
            num(g.height), quat(q), num(g.friction), WORLD_BITS.0, WORLD_BITS.1
        );
    }
    for o in &robot.obstacles {
        let pose = Pose::of_rpy(o.rotation, o.position);
        let _ = writeln!(
            x,
            "    <geom name=\"{}\" type=\"box\" size=\"{}\" pos=\"{}\" quat=\"{}\" friction=\"{}\" contype=\"{}\" conaffinity=\"{}\"/>",
            esc(&o.name), vec3(o.size.map(|s| s / 2.0)), vec3(o.position), quat(pose.quat()),
            num(o.friction), WORLD_BITS.0, WORLD_BITS.1
        );
    }
    for t in &robot.targets {
        let _ = writeln!(
            x,
            "    <site name=\"{}\" pos=\"{}\" size=\"{}\"/>",
            esc(&t.name),
            vec3(t.position),
            num(t.radius.max(0.01))
        );
    }
}

/// The joint tree: each child body's joint, each parent's children.
struct Tree<'a> {
    robot: &'a Robot,
    joint_of: BTreeMap<&'a str, &'a Joint>,
    children: BTreeMap<&'a str, Vec<&'a Body>>,
}

impl<'a> Tree<'a> {
    fn of(robot: &'a Robot) -> Tree<'a> {
        let joint_of: BTreeMap<&str, &Joint> =
            robot.joints.iter().map(|j| (j.child.as_str(), j)).collect();
        let mut children: BTreeMap<&str, Vec<&Body>> = BTreeMap::new();
        for b in &robot.bodies {
            if let Some(j) = joint_of.get(b.name.as_str()) {
                children.entry(j.parent.as_str()).or_default().push(b);
            }
        }
        Tree {
            robot,
            joint_of,
            children,
        }
    }

    fn joint_of(&self, body: &str) -> Option<&'a Joint> {
        self.joint_of.get(body).copied()
    }

    /// `body` and its subtree, nested in `parent` (the world when `None`).
    fn write_body(&self, x: &mut String, body: &Body, parent: Option<&Body>, depth: usize) {
        let pad = "  ".repeat(depth);
        let frame = Pose::of_rpy(body.rotation, body.position);
        let joint = self.joint_of(&body.name);
        // A joint to the world places its child in the world too.
        let at = match parent {
            Some(p) => Pose::of_rpy(p.rotation, p.position).relative(&frame),
            None => frame,
        };
        let _ = writeln!(
            x,
            "{pad}<body name=\"{}\" pos=\"{}\" quat=\"{}\">",
            esc(&body.name),
            vec3(at.t),
            quat(at.quat())
        );
        match joint {
            Some(j) => write_joint(x, j, &frame, &pad),
            None if !body.fixed => {
                let _ = writeln!(x, "{pad}  <freejoint name=\"{}\"/>", esc(&body.name));
            }
            None => {}
        }
        write_shape(x, body, joint.is_some(), &pad);
        for p in self.robot.probes.iter().filter(|p| p.body == body.name) {
            let _ = writeln!(
                x,
                "{pad}  <site name=\"{}\" pos=\"{}\" size=\"0.01\"/>",
                esc(&p.name),
                vec3(p.point)
            );
        }
        for child in self.children.get(body.name.as_str()).into_iter().flatten() {
            self.write_body(x, child, Some(body), depth + 1);
        }
        let _ = writeln!(x, "{pad}</body>");
    }
}

/// A joint's hinges (or slide) in its child's frame `frame`, in sequence, each axis carried by
/// the ones before as in our universal and ball joints; a fixed joint writes nothing.
fn write_joint(x: &mut String, j: &Joint, frame: &Pose, pad: &str) {
    let kind = match j.kind {
        JointType::Fixed => return,
        JointType::Prismatic => "slide",
        _ => "hinge",
    };
    let pos = frame.local(j.anchor);
    for (k, (name, axis)) in hinge_names(j).iter().zip(j.directions()).enumerate() {
        let range = j
            .limits
            .get(k)
            .map(|[lo, hi]| format!(" range=\"{} {}\"", num(*lo), num(*hi)))
            .unwrap_or_default();
        let _ = writeln!(
            x,
            "{pad}  <joint name=\"{}\" type=\"{kind}\" pos=\"{}\" axis=\"{}\"{range} damping=\"{}\" armature=\"{}\"/>",
            esc(name),
            vec3(pos),
            vec3(apply_inverse(&frame.r, axis)),
            num(j.damping),
            num(j.armature)
        );
    }
}

/// The body's shape (as a geom in its own frame) and its mass and inertia.
fn write_shape(x: &mut String, b: &Body, articulated: bool, pad: &str) {
    let (kind, size) = match b.shape {
        Shape::Box => ("box", vec3(b.size.unwrap_or_default().map(|s| s / 2.0))),
        Shape::Sphere => ("sphere", num(b.radius.unwrap_or(0.0))),
        Shape::Capsule | Shape::Cylinder => {
            let kind = if b.shape == Shape::Capsule {
                "capsule"
            } else {
                "cylinder"
            };
            let (r, l) = (b.radius.unwrap_or(0.0), b.length.unwrap_or(0.0));
            (kind, format!("{} {}", num(r), num(l / 2.0)))
        }
    };
    let (contype, conaffinity) = match (b.collides, articulated) {
        (false, _) => (0, 0),
        (true, true) => ROBOT_BITS,
        (true, false) => WORLD_BITS,
    };
    let _ = writeln!(
        x,
        "{pad}  <inertial pos=\"0 0 0\" mass=\"{}\" diaginertia=\"{}\"/>",
        num(b.mass()),
        vec3(b.inertia())
    );
    let _ = writeln!(
        x,
        "{pad}  <geom name=\"{}\" type=\"{kind}\" size=\"{size}\" friction=\"{}\" contype=\"{contype}\" conaffinity=\"{conaffinity}\"/>",
        esc(&b.name),
        num(b.friction)
    );
}

/// A position servo per axis with the joint's gains and torque bound.
fn actuators(x: &mut String, robot: &Robot) {
    let driven: Vec<&Joint> = robot
        .joints
        .iter()
        .filter(|j| j.kind != JointType::Fixed)
        .collect();
    if driven.is_empty() {
        return;
    }
    x.push_str("  <actuator>\n");
    for j in driven {
        for (k, hinge) in hinge_names(j).iter().enumerate() {
            let _ = writeln!(
                x,
                "    <position name=\"{}.axis{}\" joint=\"{}\" kp=\"{}\" kv=\"{}\" forcerange=\"{} {}\"/>",
                esc(&j.name),
                k + 1,
                esc(hinge),
                num(j.stiffness),
                num(j.motor_damping),
                num(-j.max_torque),
                num(j.max_torque)
            );
        }
    }
    x.push_str("  </actuator>\n");
}

fn esc(s: &str) -> std::borrow::Cow<'_, str> {
    escape(s)
}

/// A number as MJCF writes it (shortest round-trip form; no `-0`).
fn num(v: f64) -> String {
    format!("{}", v + 0.0)
}

fn vec3(v: [f64; 3]) -> String {
    v.map(num).join(" ")
}

fn quat(q: [f64; 4]) -> String {
    q.map(num).join(" ")
}
