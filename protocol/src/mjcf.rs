//! MuJoCo models (`*.xml`, MJCF) read into the same [`Robot`] as the TOML format
//! (docs/robots.md, "MJCF"): parsed by the `mjcf-rs` crate (includes, defaults and angle units
//! resolved), then one geom per body, hinges in sequence as our universal and ball joints,
//! `<position>` actuators as the motors, sites as probes and targets, and the `<custom>` texts
//! that [`crate::mjcf_export`] writes for what MJCF has no word for.

use crate::pose::{apply, Pose, IDENTITY};
use crate::robot::{
    Body, Ground, Joint, JointType, Obstacle, Probe, Robot, Shape, StartMode, Target, COM, WORLD,
};
use crate::source::{JobError, Source};
use mjcf_rs::body::{Geom, GeomType, JointType as MjJoint};
use mjcf_rs::extras::ActuatorKind;
use mjcf_rs::Model;
use quick_xml::events::Event;
use std::collections::BTreeMap;

/// Why an MJCF model cannot be read as a robot: the message, and the name of the element it is
/// about (its line is found by it).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{message}")]
pub struct MjcfError {
    pub name: String,
    pub message: String,
}

fn error(name: &str, message: impl Into<String>) -> MjcfError {
    MjcfError {
        name: name.to_string(),
        message: message.into(),
    }
}

/// Parses and checks an MJCF model's text; `<include>` files are found beside `source`.
pub fn parse(source: Source) -> Result<Robot, JobError> {
    let dir = std::path::Path::new(source.origin)
        .parent()
        .unwrap_or(std::path::Path::new("."));
    let model = Model::from_str(source.text, dir).map_err(|e| source.syntax(e.to_string()))?;
    let texts = custom_texts(source.text).map_err(|e| source.syntax(e))?;
    let robot = convert(&model, &texts)
        .map_err(|e| source.invalid_on(crate::urdf::name_line(source, &e.name), e.message))?;
    robot.check_in(source)?;
    Ok(robot)
}

/// The `<custom><text name=… data=…>` pairs (mjcf-rs skips `<custom>`).
fn custom_texts(xml: &str) -> Result<BTreeMap<String, String>, String> {
    let mut reader = quick_xml::Reader::from_str(xml);
    let mut out = BTreeMap::new();
    loop {
        match reader.read_event() {
            Err(e) => return Err(format!("not well-formed XML: {e}")),
            Ok(Event::Eof) => return Ok(out),
            Ok(Event::Empty(e) | Event::Start(e)) if e.name().as_ref() == b"text" => {
                let mut pair = (String::new(), String::new());
                for a in e.attributes().flatten() {
                    let value = a
                        .unescape_value()
                        .map_err(|e| format!("not well-formed XML: {e}"))?
                        .into_owned();
                    match a.key.as_ref() {
                        b"name" => pair.0 = value,
                        b"data" => pair.1 = value,
                        _ => {}
                    }
                }
                out.insert(pair.0, pair.1);
            }
            Ok(_) => {}
        }
    }
}

fn pose_of(p: &mjcf_rs::Pose) -> Pose {
    let (q, t) = (p.rotation, p.translation);
    Pose::of_quat([q.w, q.x, q.y, q.z], [t.x, t.y, t.z])
}

/// Every body's frame in the world (index 0 is the world).
fn world_frames(model: &Model) -> Vec<Pose> {
    let mut frames = vec![IDENTITY; model.bodies.len()];
    for (id, entry) in model.bodies_iter() {
        let parent = entry.parent.map_or(IDENTITY, |p| frames[p]);
        frames[id] = parent.then(&pose_of(&entry.body.pose));
    }
    frames
}

/// What a body is called (`body<id>` when unnamed).
fn body_name(model: &Model, id: usize) -> String {
    match id {
        0 => WORLD.to_string(),
        _ => model.bodies[id]
            .body
            .name
            .clone()
            .unwrap_or(format!("body{id}")),
    }
}

fn convert(model: &Model, texts: &BTreeMap<String, String>) -> Result<Robot, MjcfError> {
    let frames = world_frames(model);
    let mut robot = Robot {
        name: model.name.clone().unwrap_or("mjcf".into()),
        description: texts.get("gge:description").cloned().unwrap_or_default(),
        ground: Ground {
            enabled: false,
            ..Ground::default()
        },
        bodies: Vec::new(),
        joints: Vec::new(),
        probes: Vec::new(),
        targets: Vec::new(),
        obstacles: Vec::new(),
    };
    world_parts(model, &mut robot)?;
    let autolimits = model.compiler.autolimits;
    for (id, entry) in model.bodies_iter() {
        let name = body_name(model, id);
        let (body, frame) = body_of(&name, &entry.body, &frames[id])?;
        let parent = entry.parent.unwrap_or(0);
        let joint = joint_of(model, id, &frames[id], autolimits)?;
        let fixed = joint.is_none() && parent == 0 && !has_freejoint(&entry.body);
        robot.bodies.push(Body { fixed, ..body });
        robot.joints.extend(joint);
        for site in &entry.body.sites {
            let at = frames[id].then(&pose_of(&site.pose)).t;
            robot.probes.push(Probe {
                name: site
                    .name
                    .clone()
                    .unwrap_or(format!("site{}", robot.probes.len())),
                body: name.clone(),
                point: frame.local(at),
                relative_to: WORLD.into(),
                offset: [0.0; 3],
            });
        }
    }
    motors(model, &mut robot)?;
    extras(texts, &mut robot)?;
    reorder(texts, &mut robot);
    Ok(robot)
}

/// Bodies and joints in the order `gge:order:bodies` and `gge:order:joints` give (names they
/// do not give keep the model's order, after those they do).
fn reorder(texts: &BTreeMap<String, String>, robot: &mut Robot) {
    let rank = |key: &str, name: &str| {
        let order = texts.get(key).map(String::as_str).unwrap_or("");
        order
            .split_whitespace()
            .position(|n| n == name)
            .unwrap_or(usize::MAX)
    };
    robot
        .bodies
        .sort_by_key(|b| rank("gge:order:bodies", &b.name));
    robot
        .joints
        .sort_by_key(|j| rank("gge:order:joints", &j.name));
}

fn has_freejoint(body: &mjcf_rs::body::Body) -> bool {
    body.joints.iter().any(|j| j.type_ == MjJoint::Free)
}

/// The world body's plane (the ground), boxes (obstacles) and sites (targets).
fn world_parts(model: &Model, robot: &mut Robot) -> Result<(), MjcfError> {
    let world = &model.bodies[0].body;
    for (k, g) in world.geoms.iter().enumerate() {
        let name = g.name.clone().unwrap_or(format!("geom{k}"));
        let pose = pose_of(&g.pose);
        match g.type_ {
            GeomType::Plane if !robot.ground.enabled => {
                let n = apply(&pose.r, [0.0, 0.0, 1.0]);
                let height = (n[0] * pose.t[0] + n[1] * pose.t[1] + n[2] * pose.t[2]) / n[2];
                let slope = n[2].clamp(-1.0, 1.0).acos().to_degrees();
                let downhill = n[1].atan2(n[0]).to_degrees();
                robot.ground = Ground {
                    enabled: true,
                    height,
                    friction: g.friction[0],
                    slope,
                    downhill,
                };
            }
            GeomType::Box => robot.obstacles.push(Obstacle {
                name,
                size: g.size.map(|s| 2.0 * s),
                position: pose.t,
                rotation: pose.rpy(),
                friction: g.friction[0],
            }),
            other => {
                return Err(error(
                    &name,
                    format!("world geom `{name}` is a {other:?}: the world holds one plane (the ground) and boxes (obstacles)"),
                ))
            }
        }
    }
    for (k, s) in world.sites.iter().enumerate() {
        robot.targets.push(Target {
            name: s.name.clone().unwrap_or(format!("target{k}")),
            position: pose_of(&s.pose).t,
            radius: s.size[0],
        });
    }
    Ok(())
}

/// A body from its one geom, and that geom's frame in the world (the body's frame in ours).
fn body_of(
    name: &str,
    body: &mjcf_rs::body::Body,
    frame: &Pose,
) -> Result<(Body, Pose), MjcfError> {
    let [g] = body.geoms.as_slice() else {
        return Err(error(
            name,
            format!(
                "body `{name}` has {} geoms; each body needs exactly one (a box, sphere, capsule or cylinder)",
                body.geoms.len()
            ),
        ));
    };
    let (shape, size, radius, length, local) = shape_of(name, g)?;
    let at = frame.then(&local);
    let mass = body.inertial.as_ref().map(|i| i.mass).or(g.mass);
    let b = Body {
        name: name.to_string(),
        shape,
        size,
        radius,
        length,
        position: at.t,
        rotation: at.rpy(),
        mass,
        density: g.density.unwrap_or(1000.0),
        friction: g.friction[0],
        fixed: false,
        collides: g.contype != 0 || g.conaffinity != 0,
    };
    Ok((b, at))
}

type ShapeOf = (Shape, Option<[f64; 3]>, Option<f64>, Option<f64>, Pose);

/// A geom's shape, sizes and frame in its body (a `fromto` capsule or cylinder along its line).
fn shape_of(name: &str, g: &Geom) -> Result<ShapeOf, MjcfError> {
    let mut local = pose_of(&g.pose);
    let mut half = g.size[1];
    if let Some(ft) = g.fromto {
        let d = [ft[3] - ft[0], ft[4] - ft[1], ft[5] - ft[2]];
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        half = len / 2.0;
        local = z_along(d, [0, 1, 2].map(|i| (ft[i] + ft[i + 3]) / 2.0));
    }
    Ok(match g.type_ {
        GeomType::Box => (Shape::Box, Some(g.size.map(|s| 2.0 * s)), None, None, local),
        GeomType::Sphere => (Shape::Sphere, None, Some(g.size[0]), None, local),
        GeomType::Capsule => (
            Shape::Capsule,
            None,
            Some(g.size[0]),
            Some(2.0 * half),
            local,
        ),
        GeomType::Cylinder => (
            Shape::Cylinder,
            None,
            Some(g.size[0]),
            Some(2.0 * half),
            local,
        ),
        other => {
            return Err(error(
                name,
                format!(
                    "body `{name}`'s geom is a {other:?}; use a box, sphere, capsule or cylinder"
                ),
            ))
        }
    })
}

/// A frame at `t` whose z axis points along `d` (the shortest rotation from z).
fn z_along(d: [f64; 3], t: [f64; 3]) -> Pose {
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
    let n = d.map(|c| c / len);
    // Half-way quaternion between z and n: (1 + z·n, z × n), normalised by of_quat.
    let q = if n[2] < -1.0 + 1e-12 {
        [0.0, 1.0, 0.0, 0.0]
    } else {
        [1.0 + n[2], -n[1], n[0], 0.0]
    };
    Pose::of_quat(q, t)
}

/// The joint that links body `id` to its parent: its hinges (or slide) in sequence, none for a
/// free body or one welded to the world, a fixed joint for a body welded to another.
fn joint_of(
    model: &Model,
    id: usize,
    frame: &Pose,
    autolimits: bool,
) -> Result<Option<Joint>, MjcfError> {
    let entry = &model.bodies[id];
    let child = body_name(model, id);
    let parent = body_name(model, entry.parent.unwrap_or(0));
    let joints = &entry.body.joints;
    let kind = match joints.iter().map(|j| j.type_).collect::<Vec<_>>().as_slice() {
        [] if parent == WORLD => return Ok(None),
        [] => JointType::Fixed,
        [MjJoint::Free] if parent == WORLD => return Ok(None),
        [MjJoint::Slide] => JointType::Prismatic,
        [MjJoint::Hinge] => JointType::Hinge,
        [MjJoint::Hinge, MjJoint::Hinge] => JointType::Universal,
        [MjJoint::Hinge, MjJoint::Hinge, MjJoint::Hinge] => JointType::Ball,
        kinds => {
            return Err(error(
                &child,
                format!("body `{child}` moves by joints {kinds:?}; a body takes one to three hinges in sequence, one slide, or a free joint from the world (write a MuJoCo ball as three hinges)"),
            ))
        }
    };
    let names: Vec<String> = joints
        .iter()
        .enumerate()
        .map(|(k, j)| j.name.clone().unwrap_or(format!("{child}.axis{}", k + 1)))
        .collect();
    let name = joint_name(&names, &child);
    let first = joints.first().cloned().unwrap_or_default();
    let anchor = frame
        .then(&Pose {
            r: IDENTITY.r,
            t: first.pos,
        })
        .t;
    let mut limits = Vec::new();
    for (j, hinge) in joints.iter().zip(&names) {
        if j.pos != first.pos || j.damping != first.damping || j.armature != first.armature {
            return Err(error(hinge, format!("joint `{hinge}`: the hinges of body `{child}` must share one position, damping and armature (they make one GGE joint, `{name}`)")));
        }
        if j.stiffness != 0.0 {
            return Err(error(hinge, format!("joint `{hinge}` has a spring (stiffness {}); GGE joints have none, their motors hold them", j.stiffness)));
        }
        if let (true, Some(r)) = (j.limited.resolve(autolimits, j.range.is_some()), j.range) {
            limits.push(r);
        }
    }
    if !limits.is_empty() && limits.len() != joints.len() {
        return Err(error(
            &names[0],
            format!(
                "joint `{name}`: either every hinge of body `{child}` has a range or none does"
            ),
        ));
    }
    Ok(Some(Joint {
        name,
        kind,
        parent,
        child,
        anchor,
        axes: joints.iter().map(|j| apply(&frame.r, j.axis)).collect(),
        limits,
        stiffness: 0.0,
        motor_damping: 0.0,
        max_torque: 0.0,
        damping: first.damping,
        armature: first.armature,
        start: StartMode::Free,
        multibody: true,
    }))
}

/// One joint's name from its hinges' names: `j` for hinges named `j.axis1`, `j.axis2`, …,
/// else the first hinge's.
fn joint_name(names: &[String], child: &str) -> String {
    let stem = |n: &String| n.rsplit_once(".axis").map(|(s, _)| s.to_string());
    match names.first().and_then(stem) {
        Some(s) if names.len() > 1 && names.iter().all(|n| stem(n).as_deref() == Some(&s)) => s,
        _ => names.first().cloned().unwrap_or(child.to_string()),
    }
}

/// `<position>` actuators as the motors of the joints their hinges make: gains, torque bound,
/// and holding from the start. A joint without one is free (only its stops act).
fn motors(model: &Model, robot: &mut Robot) -> Result<(), MjcfError> {
    let hinge_of: BTreeMap<String, usize> = robot
        .joints
        .iter()
        .enumerate()
        .flat_map(|(i, j)| {
            crate::mjcf_export::hinge_names(j)
                .into_iter()
                .map(move |h| (h, i))
        })
        .collect();
    let mut set: BTreeMap<usize, (f64, f64, f64)> = BTreeMap::new();
    for (k, a) in model.actuators.iter().enumerate() {
        let name = a.name.clone().unwrap_or(format!("actuator{k}"));
        if a.kind != ActuatorKind::Position {
            return Err(error(&name, format!("actuator `{name}` is a {:?}; GGE's motors are position servos (<position kp kv forcerange>)", a.kind)));
        }
        let Some(&i) = a.joint.as_ref().and_then(|j| hinge_of.get(j)) else {
            return Err(error(
                &name,
                format!(
                    "actuator `{name}` drives {:?}, not a hinge or slide of this robot",
                    a.joint
                ),
            ));
        };
        let Some([lo, hi]) = a.force_range else {
            return Err(error(
                &name,
                format!("actuator `{name}` has no forcerange; a GGE motor's torque is bounded"),
            ));
        };
        let gains = (
            a.kp.unwrap_or(1.0),
            a.kv.unwrap_or(0.0),
            lo.abs().max(hi.abs()),
        );
        if set.insert(i, gains).is_some_and(|g| g != gains) {
            let joint = &robot.joints[i].name;
            return Err(error(&name, format!("actuator `{name}`: the actuators of joint `{joint}`'s hinges must share kp, kv and forcerange")));
        }
    }
    for (i, (kp, kv, torque)) in set {
        let j = &mut robot.joints[i];
        (j.stiffness, j.motor_damping, j.max_torque, j.start) = (kp, kv, torque, StartMode::Hold);
    }
    Ok(())
}

/// The `gge:joint:…` and `gge:probe:…` texts: a joint's start and multibody settings, a
/// probe's reference and offset (or a probe of the centre of mass).
fn extras(texts: &BTreeMap<String, String>, robot: &mut Robot) -> Result<(), MjcfError> {
    for (key, data) in texts {
        let settings = || data.split_whitespace().filter_map(|kv| kv.split_once('='));
        if let Some(name) = key.strip_prefix("gge:joint:") {
            let welded = settings()
                .find(|(k, _)| *k == "welds")
                .map(|(_, child)| child);
            let joint = match welded {
                Some(child) => robot
                    .joints
                    .iter_mut()
                    .find(|j| j.kind == JointType::Fixed && j.child == child),
                None => robot.joints.iter_mut().find(|j| j.name == name),
            };
            let Some(j) = joint else {
                return Err(error(
                    key,
                    format!("custom text `{key}`: no joint `{name}`"),
                ));
            };
            for (k, v) in settings() {
                match (k, v) {
                    ("start", "free") => j.start = StartMode::Free,
                    ("start", "hold") => j.start = StartMode::Hold,
                    ("multibody", v) => j.multibody = v != "false",
                    ("welds", _) => j.name = name.to_string(),
                    ("anchor", v) => j.anchor = vector(v).ok_or_else(|| error(key, format!("custom text `{key}`: anchor `{v}` is not three numbers a,b,c")))?,
                    _ => return Err(error(key, format!("custom text `{key}`: unknown setting `{k}={v}` (start=hold|free, multibody=true|false, welds=BODY, anchor=a,b,c)"))),
                }
            }
        } else if let Some(name) = key.strip_prefix("gge:probe:") {
            let of_com = settings().any(|kv| kv == ("body", COM));
            let probe = probe_of(robot, name, key, of_com)?;
            for (k, v) in settings() {
                match k {
                    "body" if v == COM => (probe.body, probe.point) = (COM.into(), [0.0; 3]),
                    "relative_to" => probe.relative_to = v.to_string(),
                    "offset" => probe.offset = vector(v).ok_or_else(|| error(key, format!("custom text `{key}`: offset `{v}` is not three numbers a,b,c")))?,
                    _ => return Err(error(key, format!("custom text `{key}`: unknown setting `{k}={v}` (body=com, relative_to, offset)"))),
                }
            }
        }
    }
    Ok(())
}

/// The probe `name` (a site), or a new probe of the centre of mass (`of_com`: it has no site).
fn probe_of<'a>(
    robot: &'a mut Robot,
    name: &str,
    key: &str,
    of_com: bool,
) -> Result<&'a mut Probe, MjcfError> {
    if !robot.probes.iter().any(|p| p.name == name) {
        if !of_com {
            return Err(error(
                key,
                format!("custom text `{key}` names no probe (no site `{name}`, and no `body=com`)"),
            ));
        }
        robot.probes.push(Probe {
            name: name.to_string(),
            body: COM.into(),
            point: [0.0; 3],
            relative_to: WORLD.into(),
            offset: [0.0; 3],
        });
    }
    Ok(robot
        .probes
        .iter_mut()
        .find(|p| p.name == name)
        .expect("just made"))
}

fn vector(text: &str) -> Option<[f64; 3]> {
    let v: Vec<f64> = text
        .split(',')
        .map(|s| s.trim().parse().ok())
        .collect::<Option<_>>()?;
    v.try_into().ok()
}
