//! URDF robot descriptions (`*.urdf`) read into the same [`Robot`] as the TOML format (docs/robots.md).

use crate::pose::{apply, Pose, IDENTITY};
use crate::robot::{Body, Joint, Obstacle, Probe, Robot, Target, WORLD};
use crate::source::{JobError, Source};
use quick_xml::events::Event;
use std::collections::BTreeMap;
use toml::{Table, Value};
use urdf_rs::{Geometry, JointType};

/// Why a URDF description cannot be converted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UrdfError {
    #[error("not well-formed XML: {message}")]
    Xml { line: usize, message: String },
    #[error("not a URDF robot: {0}")]
    Urdf(String),
    #[error("joint `{joint}`: {role} link `{link}` is not a link of this robot (links: {known})")]
    UnknownLink {
        joint: String,
        role: &'static str,
        link: String,
        known: String,
    },
    #[error("link `{link}` is the child of two joints, `{first}` and `{second}`; joints must form a tree")]
    TwoParents {
        link: String,
        first: String,
        second: String,
    },
    #[error("link `{link}` is its own ancestor: the joints form a loop")]
    Loop { link: String },
    #[error("joint `{joint}` is {kind}, which cannot be simulated: use revolute, continuous, prismatic, fixed or spherical joints (a floating joint only from the `world` link, to place a free robot), or the TOML format")]
    UnsupportedJoint { joint: String, kind: &'static str },
    #[error("joint `{joint}` mimics `{other}`; mimic joints are not supported")]
    Mimic { joint: String, other: String },
    #[error("joint `{joint}`: a {kind} joint needs <limit lower=\"..\" upper=\"..\"/> with lower < upper, found lower = {lower}, upper = {upper} (a hinge without stops is `continuous`)")]
    Limits {
        joint: String,
        kind: &'static str,
        lower: f64,
        upper: f64,
    },
    #[error("link `{link}`: mesh `{file}` is not supported; give the link a box, sphere, cylinder or capsule <collision>")]
    Mesh { link: String, file: String },
    #[error("link `{link}` has no <collision> or <visual> geometry; every link but `world` is a body and needs a shape")]
    NoGeometry { link: String },
    #[error("link `world` is the fixed world: it cannot have geometry or mass")]
    WorldLink,
    #[error("<gge>: {message}")]
    Extension { line: usize, message: String },
}

impl UrdfError {
    /// The 1-based line of `source` the error is about (1 when unknown).
    fn line(&self, source: Source) -> usize {
        match self {
            UrdfError::Xml { line, .. } | UrdfError::Extension { line, .. } => *line,
            UrdfError::Urdf(_) => 1,
            UrdfError::UnknownLink { joint, .. }
            | UrdfError::UnsupportedJoint { joint, .. }
            | UrdfError::Mimic { joint, .. }
            | UrdfError::Limits { joint, .. } => name_line(source, joint),
            UrdfError::TwoParents { second: name, .. }
            | UrdfError::Loop { link: name }
            | UrdfError::Mesh { link: name, .. }
            | UrdfError::NoGeometry { link: name } => name_line(source, name),
            UrdfError::WorldLink => name_line(source, WORLD),
        }
    }
}

/// The line of the element named `name` (`name="…"` or `name='…'`).
pub(crate) fn name_line(source: Source, name: &str) -> usize {
    let double = format!("name=\"{name}\"");
    if source.text.contains(&double) {
        source.line_of(&double)
    } else {
        source.line_of(&format!("name='{name}'"))
    }
}

/// Parses and checks a URDF description's text.
pub fn parse(source: Source) -> Result<Robot, JobError> {
    let robot = convert(source.text).map_err(|e| match e {
        UrdfError::Urdf(_) => source.syntax(e.to_string()),
        e => source.invalid_on(e.line(source), e.to_string()),
    })?;
    robot.check_in(source)?;
    Ok(robot)
}

/// A URDF `<origin xyz rpy>`: rpy about the fixed x, then y, then z axes.
fn pose_of(o: &urdf_rs::Pose) -> Pose {
    Pose::of_rpy(o.rpy.0, o.xyz.0)
}

/// A computed vector as TOML (`+ 0.0` turns a computed -0 into 0, as a file would say it).
fn vector(v: [f64; 3]) -> Value {
    Value::Array(v.into_iter().map(|x| Value::Float(x + 0.0)).collect())
}

/// An element inside `<gge>` (or `<gge>` itself): its tag, line and typed attributes.
struct Extension {
    tag: String,
    line: usize,
    attributes: Table,
}

impl Extension {
    fn name(&self) -> Option<&str> {
        self.attributes.get("name").and_then(Value::as_str)
    }

    fn error(&self, message: String) -> UrdfError {
        UrdfError::Extension {
            line: self.line,
            message: format!("<{}>: {message}", self.tag),
        }
    }

    /// The element's attributes as a part of the TOML model.
    fn part<T: serde::de::DeserializeOwned>(&self) -> Result<T, UrdfError> {
        part(self.attributes.clone()).map_err(|m| self.error(m))
    }
}

/// An attribute's value as TOML: text for names, booleans, a number, or a vector of numbers.
fn typed(key: &str, text: &str) -> Value {
    if ["name", "body", "relative_to", "start", "description"].contains(&key) {
        return Value::String(text.to_string());
    }
    match text.trim() {
        "true" => return Value::Boolean(true),
        "false" => return Value::Boolean(false),
        _ => {}
    }
    let numbers: Option<Vec<f64>> = text.split_whitespace().map(|s| s.parse().ok()).collect();
    match numbers {
        Some(n) if n.len() == 1 => Value::Float(n[0]),
        Some(n) if n.len() > 1 => Value::Array(n.into_iter().map(Value::Float).collect()),
        _ => Value::String(text.to_string()),
    }
}

/// Checks that `text` is well-formed XML and reads the `<gge>` elements under its root.
fn extensions(text: &str) -> Result<Vec<Extension>, UrdfError> {
    let source = Source::new("", text);
    let line_at = |at: u64| source.line_at(at as usize);
    let mut reader = quick_xml::Reader::from_str(text);
    let mut out = Vec::new();
    let (mut depth, mut inside) = (0usize, false);
    loop {
        let event = reader.read_event().map_err(|e| UrdfError::Xml {
            line: line_at(reader.error_position()),
            message: e.to_string(),
        })?;
        let line = line_at(reader.buffer_position());
        let (element, opens) = match &event {
            Event::Start(e) => (e, true),
            Event::Empty(e) => (e, false),
            Event::End(_) => {
                depth = depth.saturating_sub(1);
                inside &= depth > 1;
                continue;
            }
            Event::Eof => break,
            _ => continue,
        };
        let tag = String::from_utf8_lossy(element.name().as_ref()).into_owned();
        let ours = (depth == 1 && tag == "gge") || (inside && depth == 2);
        if ours {
            let mut attributes = Table::new();
            for a in element.attributes() {
                let a = a.map_err(|e| UrdfError::Xml {
                    line,
                    message: e.to_string(),
                })?;
                let key = String::from_utf8_lossy(a.key.as_ref()).into_owned();
                let value =
                    a.decode_and_unescape_value(reader.decoder())
                        .map_err(|e| UrdfError::Xml {
                            line,
                            message: e.to_string(),
                        })?;
                attributes.insert(key.clone(), typed(&key, &value));
            }
            out.push(Extension {
                tag: tag.clone(),
                line,
                attributes,
            });
        }
        if opens {
            inside |= depth == 1 && tag == "gge";
            depth += 1;
        }
    }
    Ok(out)
}

/// The elements `<gge>` may hold.
const ELEMENTS: [&str; 6] = ["ground", "body", "joint", "probe", "target", "obstacle"];
/// Keys a `<gge>` element may set on a body or a joint: what URDF cannot say.
const BODY_KEYS: [&str; 3] = ["friction", "density", "collides"];
const JOINT_KEYS: [&str; 6] = [
    "stiffness",
    "motor_damping",
    "max_torque",
    "damping",
    "armature",
    "start",
];

/// A converted body or joint with the attributes of its `<tag name="…">` extensions, as the
/// TOML model (whose defaults fill what is absent).
fn amended<T: serde::de::DeserializeOwned>(
    mut table: Table,
    extensions: &[Extension],
    tag: &str,
    allowed: &[&str],
) -> Result<T, UrdfError> {
    let name = table["name"].as_str().unwrap_or_default().to_string();
    let mut last = None;
    for e in extensions
        .iter()
        .filter(|e| e.tag == tag && e.name() == Some(&name))
    {
        for (k, v) in &e.attributes {
            if k == "name" {
                continue;
            }
            if !allowed.contains(&k.as_str()) {
                return Err(e.error(format!(
                    "`{k}` cannot be set on {tag} `{name}` here (URDF says the rest); allowed: {}",
                    allowed.join(", ")
                )));
            }
            table.insert(k.clone(), v.clone());
        }
        last = Some(e);
    }
    part(table).map_err(|m| match last {
        Some(e) => e.error(m),
        None => UrdfError::Urdf(format!("{tag} `{name}`: {m}")),
    })
}

/// Converts a URDF description into a [`Robot`] (not yet validated).
///
/// Every link but `world` becomes a body: the shape of its first collision geometry (or, when
/// it has none, of its first visual geometry, not colliding), placed where that geometry is at
/// zero joint angles, with the link's inertial mass. A fixed joint from `world` welds its child
/// to the world; a floating joint from `world` only places a free root.
pub fn convert(text: &str) -> Result<Robot, UrdfError> {
    let extensions = extensions(text)?;
    let urdf = urdf_rs::read_from_string(text).map_err(|e| {
        let message = e.to_string();
        UrdfError::Urdf(message.trim_start_matches("custom: ").to_string())
    })?;
    let solid = |l: &urdf_rs::Link| {
        !(l.collision.is_empty() && l.visual.is_empty() && l.inertial.mass.value == 0.0)
    };
    if urdf.links.iter().any(|l| l.name == WORLD && solid(l)) {
        return Err(UrdfError::WorldLink);
    }
    let links: Vec<&urdf_rs::Link> = urdf.links.iter().filter(|l| l.name != WORLD).collect();
    let tree = Tree::of(&urdf.joints, &links)?;
    let mut bodies = Vec::new();
    // Each body's geometry frame in its link's frame, for probe points given in link frames.
    let mut geometry_frames: BTreeMap<&str, Pose> = BTreeMap::new();
    for link in &links {
        let (body, local) = body_of(link, &tree, &extensions)?;
        geometry_frames.insert(&link.name, local);
        bodies.push(body);
    }
    let mut joints = Vec::new();
    for j in &urdf.joints {
        if let Some(joint) = joint_of(j, &tree, &extensions)? {
            joints.push(joint);
        }
    }
    let mut robot = Robot {
        name: urdf.name.clone(),
        description: String::new(),
        ground: Default::default(),
        bodies,
        joints,
        probes: Vec::new(),
        targets: Vec::new(),
        obstacles: Vec::new(),
    };
    for e in &extensions {
        apply_extension(&mut robot, e, &geometry_frames)?;
    }
    Ok(robot)
}

/// The joints as a tree: each link's joint to its parent, checked (known links, one parent,
/// joints that can be simulated).
struct Tree<'a> {
    parent_joint: BTreeMap<&'a str, &'a urdf_rs::Joint>,
    joints: usize,
}

impl<'a> Tree<'a> {
    fn of(joints: &'a [urdf_rs::Joint], links: &[&urdf_rs::Link]) -> Result<Self, UrdfError> {
        let known = || {
            let names: Vec<&str> = links.iter().map(|l| l.name.as_str()).collect();
            names.join(", ")
        };
        let is_link = |name: &str| links.iter().any(|l| l.name == name);
        let mut parent_joint: BTreeMap<&str, &urdf_rs::Joint> = BTreeMap::new();
        for j in joints {
            let (parent, child) = (j.parent.link.as_str(), j.child.link.as_str());
            for (role, link, ok) in [
                ("parent", parent, parent == WORLD || is_link(parent)),
                ("child", child, is_link(child)),
            ] {
                if !ok {
                    return Err(UrdfError::UnknownLink {
                        joint: j.name.clone(),
                        role,
                        link: link.to_string(),
                        known: known(),
                    });
                }
            }
            if let Some(first) = parent_joint.insert(child, j) {
                return Err(UrdfError::TwoParents {
                    link: child.to_string(),
                    first: first.name.clone(),
                    second: j.name.clone(),
                });
            }
            check_joint_kind(j)?;
        }
        Ok(Tree {
            parent_joint,
            joints: joints.len(),
        })
    }

    /// A link's frame in the world at zero joint angles: its chain of joint origins.
    fn frame_of(&self, link: &str) -> Result<Pose, UrdfError> {
        let mut chain = Vec::new();
        let mut at = link;
        while let Some(j) = self.parent_joint.get(at) {
            chain.push(pose_of(&j.origin));
            if chain.len() > self.joints {
                return Err(UrdfError::Loop {
                    link: link.to_string(),
                });
            }
            at = &j.parent.link;
        }
        Ok(chain.iter().rev().fold(IDENTITY, |p, o| p.then(o)))
    }

    /// Whether `link` is welded to the world (a fixed joint from `world`).
    fn welded(&self, link: &str) -> bool {
        self.parent_joint
            .get(link)
            .is_some_and(|j| j.parent.link == WORLD && j.joint_type == JointType::Fixed)
    }
}

/// Planar joints, floating joints between links and mimic joints cannot be simulated.
fn check_joint_kind(j: &urdf_rs::Joint) -> Result<(), UrdfError> {
    let kind = match j.joint_type {
        JointType::Planar => Some("planar"),
        JointType::Floating if j.parent.link != WORLD => Some("floating"),
        _ => None,
    };
    if let Some(kind) = kind {
        return Err(UrdfError::UnsupportedJoint {
            joint: j.name.clone(),
            kind,
        });
    }
    match &j.mimic {
        Some(m) => Err(UrdfError::Mimic {
            joint: j.name.clone(),
            other: m.joint.clone(),
        }),
        None => Ok(()),
    }
}

/// A link's body, and its geometry's frame in the link's frame.
fn body_of(
    link: &urdf_rs::Link,
    tree: &Tree,
    extensions: &[Extension],
) -> Result<(Body, Pose), UrdfError> {
    let (geometry, origin, collides) = match (link.collision.first(), link.visual.first()) {
        (Some(c), _) => (&c.geometry, &c.origin, true),
        (None, Some(v)) => (&v.geometry, &v.origin, false),
        (None, None) => {
            return Err(UrdfError::NoGeometry {
                link: link.name.clone(),
            })
        }
    };
    let local = pose_of(origin);
    let at = tree.frame_of(&link.name)?.then(&local);
    let mut b = Table::new();
    b.insert("name".into(), Value::String(link.name.clone()));
    let shape = shape_of(geometry, &link.name, &mut b)?;
    b.insert("shape".into(), Value::String(shape.into()));
    b.insert("position".into(), vector(at.t));
    b.insert("rotation".into(), vector(at.rpy()));
    if link.inertial.mass.value > 0.0 {
        b.insert("mass".into(), Value::Float(link.inertial.mass.value));
    }
    if tree.welded(&link.name) {
        b.insert("fixed".into(), Value::Boolean(true));
    }
    if !collides {
        b.insert("collides".into(), Value::Boolean(false));
    }
    Ok((amended::<Body>(b, extensions, "body", &BODY_KEYS)?, local))
}

/// A geometry's shape name, its sizes put into `b`; meshes are refused.
fn shape_of(geometry: &Geometry, link: &str, b: &mut Table) -> Result<&'static str, UrdfError> {
    Ok(match geometry {
        Geometry::Box { size } => {
            b.insert("size".into(), vector(size.0));
            "box"
        }
        Geometry::Sphere { radius } => {
            b.insert("radius".into(), Value::Float(*radius));
            "sphere"
        }
        Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => {
            b.insert("radius".into(), Value::Float(*radius));
            b.insert("length".into(), Value::Float(*length));
            if matches!(geometry, Geometry::Capsule { .. }) {
                "capsule"
            } else {
                "cylinder"
            }
        }
        Geometry::Mesh { filename, .. } => {
            return Err(UrdfError::Mesh {
                link: link.to_string(),
                file: filename.clone(),
            })
        }
    })
}

/// A URDF joint as a joint of the model; `None` for a root welded to or floating in the world
/// (its body carries it).
fn joint_of(
    j: &urdf_rs::Joint,
    tree: &Tree,
    extensions: &[Extension],
) -> Result<Option<Joint>, UrdfError> {
    let from_world = j.parent.link == WORLD;
    let kind = match j.joint_type {
        JointType::Revolute | JointType::Continuous => "hinge",
        JointType::Prismatic => "prismatic",
        JointType::Spherical => "ball",
        JointType::Fixed if !from_world => "fixed",
        _ => return Ok(None),
    };
    let frame = tree.frame_of(&j.child.link)?;
    let mut t = Table::new();
    t.insert("name".into(), Value::String(j.name.clone()));
    t.insert("type".into(), Value::String(kind.into()));
    t.insert("parent".into(), Value::String(j.parent.link.clone()));
    t.insert("child".into(), Value::String(j.child.link.clone()));
    t.insert("anchor".into(), vector(frame.t));
    let axes: Vec<[f64; 3]> = match kind {
        "hinge" | "prismatic" => vec![apply(&frame.r, j.axis.xyz.0)],
        "ball" => (0..3).map(|c| [0, 1, 2].map(|i| frame.r[i][c])).collect(),
        _ => Vec::new(),
    };
    t.insert(
        "axes".into(),
        Value::Array(axes.into_iter().map(vector).collect()),
    );
    if matches!(j.joint_type, JointType::Revolute | JointType::Prismatic) {
        t.insert("limits".into(), limits_of(j, kind)?);
    }
    if j.limit.effort > 0.0 {
        t.insert("max_torque".into(), Value::Float(j.limit.effort));
    }
    if let Some(d) = &j.dynamics {
        t.insert("damping".into(), Value::Float(d.damping));
    }
    Ok(Some(amended::<Joint>(t, extensions, "joint", &JOINT_KEYS)?))
}

/// A revolute or prismatic joint's `[[lower, upper]]`, which must have lower < upper.
fn limits_of(j: &urdf_rs::Joint, kind: &str) -> Result<Value, UrdfError> {
    let (lower, upper) = (j.limit.lower, j.limit.upper);
    if lower.partial_cmp(&upper) != Some(std::cmp::Ordering::Less) {
        return Err(UrdfError::Limits {
            joint: j.name.clone(),
            kind: if kind == "hinge" {
                "revolute"
            } else {
                "prismatic"
            },
            lower,
            upper,
        });
    }
    Ok(Value::Array(vec![Value::Array(vec![
        Value::Float(lower),
        Value::Float(upper),
    ])]))
}

/// Takes one `<gge>` element into `robot`: the description, the ground, a target, an obstacle
/// or a probe; `<body>` and `<joint>` (already amended) only have their names checked.
fn apply_extension(
    robot: &mut Robot,
    e: &Extension,
    geometry_frames: &BTreeMap<&str, Pose>,
) -> Result<(), UrdfError> {
    match e.tag.as_str() {
        "gge" => {
            let table = &e.attributes;
            if let Some(k) = table.keys().find(|k| *k != "description") {
                return Err(e.error(format!(
                    "`{k}` is not an attribute of <gge> (only `description`)"
                )));
            }
            if let Some(d) = table.get("description").and_then(Value::as_str) {
                robot.description = d.to_string();
            }
        }
        "ground" => robot.ground = e.part()?,
        "target" => robot.targets.push(e.part::<Target>()?),
        "obstacle" => robot.obstacles.push(e.part::<Obstacle>()?),
        "probe" => {
            // `point` in the body's link frame, `offset` in the reference link's frame.
            let mut probe: Probe = e.part()?;
            if let Some(g) = geometry_frames.get(probe.body.as_str()) {
                probe.point = g.local(probe.point);
            }
            if let Some(g) = geometry_frames.get(probe.relative_to.as_str()) {
                probe.offset = g.local(probe.offset);
            }
            robot.probes.push(probe);
        }
        "body" | "joint" => {
            let (names, plural): (Vec<&str>, _) = if e.tag == "body" {
                (
                    robot.bodies.iter().map(|b| b.name.as_str()).collect(),
                    "bodies",
                )
            } else {
                (
                    robot.joints.iter().map(|j| j.name.as_str()).collect(),
                    "joints",
                )
            };
            let name = e.name().unwrap_or_default();
            if !names.contains(&name) {
                return Err(e.error(format!(
                    "`{name}` is not a {} of this robot ({plural}: {})",
                    e.tag,
                    names.join(", ")
                )));
            }
        }
        other => {
            return Err(e.error(format!(
                "unknown element `{other}` (known: {})",
                ELEMENTS.join(", ")
            )))
        }
    }
    Ok(())
}

/// A table as a part of the TOML model, or the deserialiser's message.
fn part<T: serde::de::DeserializeOwned>(table: Table) -> Result<T, String> {
    Value::Table(table)
        .try_into()
        .map_err(|e: toml::de::Error| e.message().to_string())
}
