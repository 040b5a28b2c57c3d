//! Robot descriptions (`scenarios/*.robot.toml`): named bodies, joints with their axes, stops and
//! motors, probes, targets and obstacles; their checks, and the sensors and channels they offer.
//!
//! The world is z-up, in metres, kilograms, seconds and radians. Every body, joint anchor and
//! axis is given in world coordinates at the start pose, where every joint angle is 0.

use crate::network::ChannelKind;
use crate::source::{JobError, Source};
use serde::{Deserialize, Serialize};

fn default_true() -> bool {
    true
}
fn default_friction() -> f64 {
    1.0
}
fn default_density() -> f64 {
    1000.0
}
fn default_stiffness() -> f64 {
    100.0
}
fn default_motor_damping() -> f64 {
    10.0
}
fn default_max_torque() -> f64 {
    10.0
}

/// The ground: a plane through the point `(0, 0, height)`, level, or tilted by `slope` degrees
/// so that it descends towards `downhill` (degrees from +x towards +y).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ground {
    #[serde(default = "default_true")]
    pub enabled: bool,
    #[serde(default)]
    pub height: f64,
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Degrees from level, in [0, 45).
    #[serde(default)]
    pub slope: f64,
    /// The direction the tilted ground descends in, degrees from +x towards +y.
    #[serde(default)]
    pub downhill: f64,
}

impl Default for Ground {
    fn default() -> Self {
        Ground {
            enabled: true,
            height: 0.0,
            friction: default_friction(),
            slope: 0.0,
            downhill: 0.0,
        }
    }
}

impl Ground {
    /// The ground plane's upward unit normal (world): z tilted by `slope` towards `downhill`.
    pub fn normal(&self) -> [f64; 3] {
        let (a, d) = (self.slope.to_radians(), self.downhill.to_radians());
        [a.sin() * d.cos(), a.sin() * d.sin(), a.cos()]
    }

    /// Height, friction, slope and downhill are finite, friction >= 0, slope in [0, 45).
    fn check(&self) -> Result<(), RobotProblem> {
        let values = [self.height, self.friction, self.slope, self.downhill];
        if !finite(&values) || self.friction < 0.0 || !(0.0..45.0).contains(&self.slope) {
            return Err(problem(
                "[ground]",
                format!(
                    "[ground]: height, friction, slope and downhill must be finite, friction >= 0 and slope in [0, 45) degrees, found height {}, friction {}, slope {}, downhill {}",
                    self.height, self.friction, self.slope, self.downhill
                ),
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Shape {
    /// `size` = full extents along the body's x, y, z.
    Box,
    /// `radius`.
    Sphere,
    /// `radius` and `length` (of the cylindrical part) along the body's z.
    Capsule,
    /// `radius` and `length` along the body's z.
    Cylinder,
}

/// A rigid body of the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Body {
    pub name: String,
    pub shape: Shape,
    pub size: Option<[f64; 3]>,
    pub radius: Option<f64>,
    pub length: Option<f64>,
    /// Centre of the body at the start pose (world).
    pub position: [f64; 3],
    /// Roll, pitch, yaw (rad, applied x then y then z in the world frame) at the start pose.
    #[serde(default)]
    pub rotation: [f64; 3],
    /// kg; when absent the mass follows from `density` (kg/m³) and the shape's volume.
    pub mass: Option<f64>,
    #[serde(default = "default_density")]
    pub density: f64,
    #[serde(default = "default_friction")]
    pub friction: f64,
    /// Welded to the world (a base that does not move).
    #[serde(default)]
    pub fixed: bool,
    /// Whether the body collides at all (a sensor-only marker does not).
    #[serde(default = "default_true")]
    pub collides: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum JointType {
    /// One rotation axis.
    Hinge,
    /// Two rotation axes: about axis1 (in the parent), then about axis2 (carried by axis1).
    Universal,
    /// Three rotation axes in sequence, each carried by the one before (default x, y, z).
    Ball,
    /// One sliding axis.
    Prismatic,
    /// No motion: the child is welded to the parent.
    Fixed,
}

impl JointType {
    /// How many axes the joint has.
    pub fn axes(self) -> usize {
        match self {
            JointType::Hinge | JointType::Prismatic => 1,
            JointType::Universal => 2,
            JointType::Ball => 3,
            JointType::Fixed => 0,
        }
    }

    fn name(self) -> &'static str {
        match self {
            JointType::Hinge => "hinge",
            JointType::Universal => "universal",
            JointType::Ball => "ball",
            JointType::Prismatic => "prismatic",
            JointType::Fixed => "fixed",
        }
    }
}

/// What an axis does before any action commands it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum StartMode {
    /// The motor holds the start angle (0) with the joint's gains, as a powered servo does.
    #[default]
    Hold,
    /// Only the stops act.
    Free,
}

/// A joint between a parent body (or `world`) and a child body. The joints form a tree.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Joint {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: JointType,
    /// A body name, or `world` for a joint to the fixed world.
    pub parent: String,
    pub child: String,
    /// The joint's centre at the start pose (world).
    pub anchor: [f64; 3],
    /// World directions of axis1, axis2, … at the start pose; a ball joint defaults to x, y, z.
    #[serde(default)]
    pub axes: Vec<[f64; 3]>,
    /// Per axis `[low, high]` stops (rad, or m for prismatic); absent: no stops.
    #[serde(default)]
    pub limits: Vec<[f64; 2]>,
    /// Motor position gain (N·m/rad or N/m) used by `hold`.
    #[serde(default = "default_stiffness")]
    pub stiffness: f64,
    /// Motor velocity gain (N·m·s/rad or N·s/m) used by `hold`.
    #[serde(default = "default_motor_damping")]
    pub motor_damping: f64,
    /// The torque bound of `hold` when the action gives none, and of the start hold.
    #[serde(default = "default_max_torque")]
    pub max_torque: f64,
    /// Passive viscous damping on each axis (N·m·s/rad).
    #[serde(default)]
    pub damping: f64,
    /// Rotor inertia added to each axis (kg·m²), which steadies light links.
    #[serde(default)]
    pub armature: f64,
    #[serde(default)]
    pub start: StartMode,
    /// `true` (default): a reduced-coordinate multibody joint, exact and stiff. `false`: an
    /// impulse (constraint) joint, for a hinge or a ball: its child's subtree becomes a
    /// separate articulation, which makes the mass matrices much smaller (the biped's arms and
    /// head: twice as fast) at the price of a joint that may stretch slightly, and, for a ball, of
    /// per-axis angles measured as the relative rotation's quaternion components (docs/robots.md).
    #[serde(default = "default_multibody")]
    pub multibody: bool,
}

fn default_multibody() -> bool {
    true
}

/// What an impulse joint (`multibody = false`) must be: a hinge or a ball (a ball's axes at
/// right angles, forming its frame), with no passive damping or armature (those act on
/// multibody degrees of freedom).
fn check_impulse_joint(j: &Joint) -> Result<(), String> {
    if !matches!(j.kind, JointType::Hinge | JointType::Ball) {
        return Err(format!(
            "`multibody = false` is for hinge and ball joints, not {}",
            j.kind.name()
        ));
    }
    if j.damping != 0.0 || j.armature != 0.0 {
        return Err(format!(
            "an impulse joint (`multibody = false`) has no `damping` or `armature`, found {} and {}",
            j.damping, j.armature
        ));
    }
    let dot = |a: &[f64; 3], b: &[f64; 3]| {
        (a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (norm(*a) * norm(*b))
    };
    for (i, a) in j.axes.iter().enumerate() {
        if let Some(b) = j.axes[i + 1..].iter().find(|b| dot(a, b).abs() > 1e-6) {
            return Err(format!(
                "an impulse ball joint's axes must be at right angles; {a:?} and {b:?} are not"
            ));
        }
    }
    Ok(())
}

/// A point on a body measured in the frame of a reference (a body, a target, or the world):
/// sensors `<name>.x`, `.y`, `.z` (position relative to the reference's origin + `offset`, in
/// its axes), `.distance`, and `.vx`, `.vy`, `.vz` (velocity relative to the reference, in its
/// axes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Probe {
    pub name: String,
    /// The body the point is on, or `com`: the robot's centre of mass (then `point` must be 0).
    pub body: String,
    /// The point in the body's own frame (default its centre).
    #[serde(default)]
    pub point: [f64; 3],
    /// A body, a target, or `world` (default).
    #[serde(default = "world")]
    pub relative_to: String,
    /// Where on the reference the origin is, in the reference's frame (e.g. a plate's top).
    #[serde(default)]
    pub offset: [f64; 3],
}

fn world() -> String {
    WORLD.to_string()
}

/// A fixed point in the world that probes measure against (drawn as a small sphere; it has no
/// collider).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    pub name: String,
    pub position: [f64; 3],
    #[serde(default)]
    pub radius: f64,
}

/// A static box in the world (a wall). Robots' contacts with it are sensed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    pub name: String,
    /// Full extents.
    pub size: [f64; 3],
    pub position: [f64; 3],
    #[serde(default)]
    pub rotation: [f64; 3],
    #[serde(default = "default_friction")]
    pub friction: f64,
}

/// A robot description file as written.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Robot {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub ground: Ground,
    pub bodies: Vec<Body>,
    #[serde(default)]
    pub joints: Vec<Joint>,
    #[serde(default)]
    pub probes: Vec<Probe>,
    #[serde(default)]
    pub targets: Vec<Target>,
    #[serde(default)]
    pub obstacles: Vec<Obstacle>,
}

/// A probe's `body` that stands for the robot's centre of mass.
pub const COM: &str = "com";

/// The name of the fixed world as a joint parent or a probe reference.
pub const WORLD: &str = "world";
/// The name of the ground as a contact partner.
pub const GROUND: &str = "ground";

/// A check a description fails: the message, and a text to find its line by.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotProblem {
    pub needle: String,
    pub message: String,
}

fn problem(needle: impl Into<String>, message: String) -> RobotProblem {
    RobotProblem {
        needle: needle.into(),
        message,
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

impl Body {
    /// The shape's size checks; `Ok(volume)`.
    fn volume(&self) -> Result<f64, String> {
        let positive = |key: &str, v: Option<f64>| match v {
            Some(v) if v.is_finite() && v > 0.0 => Ok(v),
            Some(v) => Err(format!("`{key}` must be a positive number, found {v}")),
            None => Err(format!("a {:?} needs `{key}`", self.shape).to_lowercase()),
        };
        let unused = |keys: &[(&str, bool)]| match keys.iter().find(|(_, set)| *set) {
            Some((k, _)) => Err(format!(
                "`{k}` does not apply to a {}",
                format!("{:?}", self.shape).to_lowercase()
            )),
            None => Ok(()),
        };
        let pi = std::f64::consts::PI;
        match self.shape {
            Shape::Box => {
                unused(&[
                    ("radius", self.radius.is_some()),
                    ("length", self.length.is_some()),
                ])?;
                let s = self.size.ok_or("a box needs `size` = [x, y, z]")?;
                if !s.iter().all(|v| v.is_finite() && *v > 0.0) {
                    return Err(format!(
                        "`size` must be three positive numbers, found {s:?}"
                    ));
                }
                Ok(s[0] * s[1] * s[2])
            }
            Shape::Sphere => {
                unused(&[
                    ("size", self.size.is_some()),
                    ("length", self.length.is_some()),
                ])?;
                let r = positive("radius", self.radius)?;
                Ok(4.0 / 3.0 * pi * r.powi(3))
            }
            Shape::Capsule | Shape::Cylinder => {
                unused(&[("size", self.size.is_some())])?;
                let r = positive("radius", self.radius)?;
                let l = positive("length", self.length)?;
                let caps = if self.shape == Shape::Capsule {
                    4.0 / 3.0 * pi * r.powi(3)
                } else {
                    0.0
                };
                Ok(pi * r * r * l + caps)
            }
        }
    }

    /// The body's mass (kg).
    pub fn mass(&self) -> f64 {
        self.mass
            .unwrap_or_else(|| self.density * self.volume().unwrap_or(0.0))
    }

    /// The principal moments of inertia (kg·m²) about the body's own x, y and z axes, for its
    /// mass spread evenly over its shape (as rapier computes them from the collider).
    pub fn inertia(&self) -> [f64; 3] {
        let m = self.mass();
        let (r, l) = (self.radius.unwrap_or(0.0), self.length.unwrap_or(0.0));
        match self.shape {
            Shape::Box => {
                let [x, y, z] = self.size.unwrap_or_default().map(|v| v * v);
                [y + z, x + z, x + y].map(|v| m * v / 12.0)
            }
            Shape::Sphere => [0.4 * m * r * r; 3],
            Shape::Cylinder => {
                let side = m * (3.0 * r * r + l * l) / 12.0;
                [side, side, 0.5 * m * r * r]
            }
            Shape::Capsule => {
                // The cylinder and the two half-spheres, of one density.
                let (cylinder, ball) = (r * r * l, 4.0 / 3.0 * r * r * r);
                let (mc, mb) = (
                    m * cylinder / (cylinder + ball),
                    m * ball / (cylinder + ball),
                );
                let side = mc * (l * l / 12.0 + r * r / 4.0)
                    + mb * (0.4 * r * r + l * l / 4.0 + 3.0 * l * r / 8.0);
                [side, side, 0.5 * mc * r * r + 0.4 * mb * r * r]
            }
        }
    }
}

impl Joint {
    /// The world directions of its axes at the start pose (a ball joint's default: x, y, z).
    pub fn directions(&self) -> Vec<[f64; 3]> {
        if self.kind == JointType::Ball && self.axes.is_empty() {
            vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
        } else {
            self.axes.clone()
        }
    }
}

impl Robot {
    /// Parses and checks a description's text.
    pub fn parse(source: Source) -> Result<Robot, JobError> {
        let robot: Robot = source.toml()?;
        robot.check_in(source)?;
        Ok(robot)
    }

    /// [`Self::validate`], the error on the line of `source` (the description's text) it is about.
    pub fn check_in(&self, source: Source) -> Result<(), JobError> {
        self.validate()
            .map_err(|p| source.invalid(&p.needle, p.message))
    }

    /// Every check of the description: unique names, known bodies, axes and stops that fit
    /// each joint's type, a joint tree.
    pub fn validate(&self) -> Result<(), RobotProblem> {
        if self.bodies.is_empty() {
            return Err(problem(
                "[[bodies]]",
                "a robot needs at least one body".into(),
            ));
        }
        self.check_names()?;
        self.ground.check()?;
        self.bodies.iter().try_for_each(check_body)?;
        let parent_of = self.check_joint_tree()?;
        for j in &self.joints {
            check_joint_axes(j).map_err(|m| {
                problem(
                    format!("\"{}\"", j.name),
                    format!("joint `{}`: {m}", j.name),
                )
            })?;
        }
        self.check_no_loop(&parent_of)?;
        self.check_probes()?;
        self.check_obstacles()
    }

    /// Names are unique across bodies, targets, obstacles, joints and probes, and well formed.
    fn check_names(&self) -> Result<(), RobotProblem> {
        let mut names: Vec<&str> = Vec::new();
        let reserved = [WORLD, GROUND, COM, "touches", "time"];
        let all_named = self
            .bodies
            .iter()
            .map(|b| &b.name)
            .chain(self.targets.iter().map(|t| &t.name))
            .chain(self.obstacles.iter().map(|o| &o.name))
            .chain(self.joints.iter().map(|j| &j.name))
            .chain(self.probes.iter().map(|p| &p.name));
        for name in all_named {
            let needle = format!("\"{name}\"");
            if reserved.contains(&name.as_str()) {
                return Err(problem(needle, format!("`{name}` is a reserved name")));
            }
            if name.is_empty() || name.contains(['.', ' ']) {
                return Err(problem(
                    needle,
                    format!("name `{name}` must be non-empty, without dots or spaces"),
                ));
            }
            if names.contains(&name.as_str()) {
                return Err(problem(
                    needle,
                    format!("two parts are named `{name}`; bodies, joints, probes, targets and obstacles need distinct names"),
                ));
            }
            names.push(name);
        }
        Ok(())
    }

    /// Each joint joins known, distinct bodies, and each body hangs from one joint at most;
    /// returns, per body, the joint it hangs from.
    fn check_joint_tree(&self) -> Result<Vec<Option<&str>>, RobotProblem> {
        let body_names: Vec<&str> = self.bodies.iter().map(|b| b.name.as_str()).collect();
        let known_bodies = body_names.join(", ");
        let mut parent_of: Vec<Option<&str>> = vec![None; self.bodies.len()];
        for j in &self.joints {
            let needle = format!("\"{}\"", j.name);
            let bad = |m: String| problem(&needle, format!("joint `{}`: {m}", j.name));
            if j.parent != WORLD && !body_names.contains(&j.parent.as_str()) {
                return Err(bad(format!(
                    "parent `{}` is not a body of this robot (bodies: {known_bodies}, or `world`)",
                    j.parent
                )));
            }
            let Some(child) = body_names.iter().position(|b| *b == j.child) else {
                return Err(bad(format!(
                    "child `{}` is not a body of this robot (bodies: {known_bodies})",
                    j.child
                )));
            };
            if j.child == j.parent {
                return Err(bad("parent and child are the same body".into()));
            }
            if self.bodies[child].fixed {
                return Err(bad(format!(
                    "child `{}` is fixed to the world; a fixed body can only be a parent",
                    j.child
                )));
            }
            if let Some(other) = parent_of[child] {
                return Err(bad(format!(
                    "body `{}` already hangs from joint `{other}`; joints must form a tree",
                    j.child
                )));
            }
            parent_of[child] = Some(&j.name);
        }
        Ok(parent_of)
    }

    /// A body's chain of parents ends at the world or at a root body.
    fn check_no_loop(&self, parent_of: &[Option<&str>]) -> Result<(), RobotProblem> {
        let body_names: Vec<&str> = self.bodies.iter().map(|b| b.name.as_str()).collect();
        for (i, b) in self.bodies.iter().enumerate() {
            let mut at = i;
            for _ in 0..=self.bodies.len() {
                let Some(joint) = parent_of[at] else { break };
                let j = self.joints.iter().find(|j| j.name == joint).expect("named");
                match body_names.iter().position(|n| *n == j.parent) {
                    Some(p) if p == i => {
                        return Err(problem(
                            format!("\"{}\"", b.name),
                            format!(
                                "body `{}` is its own ancestor: the joints form a loop",
                                b.name
                            ),
                        ))
                    }
                    Some(p) => at = p,
                    None => break,
                }
            }
        }
        Ok(())
    }

    /// Probes name a body (or `com`) and a reference that exist.
    fn check_probes(&self) -> Result<(), RobotProblem> {
        let body_names: Vec<&str> = self.bodies.iter().map(|b| b.name.as_str()).collect();
        let known_bodies = body_names.join(", ");
        let references: Vec<&str> = body_names
            .iter()
            .copied()
            .chain(self.targets.iter().map(|t| t.name.as_str()))
            .chain([WORLD])
            .collect();
        for p in &self.probes {
            let needle = format!("\"{}\"", p.name);
            if p.body == COM && p.point != [0.0; 3] {
                return Err(problem(
                    needle,
                    format!(
                        "probe `{}`: `body = \"com\"` measures the centre of mass itself; `point` must be absent, found {:?}",
                        p.name, p.point
                    ),
                ));
            }
            if p.body != COM && !body_names.contains(&p.body.as_str()) {
                return Err(problem(
                    needle,
                    format!(
                        "probe `{}`: body `{}` is neither a body of this robot nor `com` (bodies: {known_bodies})",
                        p.name, p.body
                    ),
                ));
            }
            if !references.contains(&p.relative_to.as_str()) {
                return Err(problem(
                    needle,
                    format!(
                        "probe `{}`: `relative_to = \"{}\"` is neither a body, a target nor `world` (known: {})",
                        p.name,
                        p.relative_to,
                        references.join(", ")
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Obstacles have a positive size and a finite position.
    fn check_obstacles(&self) -> Result<(), RobotProblem> {
        for o in &self.obstacles {
            if !o.size.iter().all(|v| v.is_finite() && *v > 0.0) || !finite(&o.position) {
                return Err(problem(
                    format!("\"{}\"", o.name),
                    format!(
                        "obstacle `{}`: size must be positive, position finite",
                        o.name
                    ),
                ));
            }
        }
        Ok(())
    }

    /// What robot bodies can touch and the sensors report: the ground (if any), the obstacles,
    /// then the free bodies.
    pub fn surroundings(&self) -> Vec<&str> {
        let ground = self.ground.enabled.then_some(GROUND);
        ground
            .into_iter()
            .chain(self.obstacles.iter().map(|o| o.name.as_str()))
            .chain(self.free_bodies())
            .collect()
    }

    /// The colliding bodies that no joint links to another (e.g. the sphere on the plate): they
    /// touch every body, so contacts with them are sensed like the ground's.
    pub fn free_bodies(&self) -> impl Iterator<Item = &str> {
        self.bodies
            .iter()
            .filter(|b| {
                b.collides
                    && !self
                        .joints
                        .iter()
                        .any(|j| j.parent == b.name || j.child == b.name)
            })
            .map(|b| b.name.as_str())
    }

    /// Every sensor, in the order a simulation reports them:
    /// - per body: `<b>.x .y .z` (centre), `.vx .vy .vz`, `.roll .pitch .yaw`, `.wx .wy .wz`,
    ///   `.tilt` (angle between the body's z and the world's z), `.clearance` (the height of the
    ///   lowest point of the body's shape above the ground's plane, negative when it sinks in);
    /// - per joint axis: `<j>.axis<k>.angle`, `<j>.axis<k>.rate` (rad, rad/s; m, m/s prismatic);
    /// - `com.x .y .z`: the robot's centre of mass;
    /// - per probe: `<p>.x .y .z .distance .vx .vy .vz`;
    /// - per surrounding s (ground, obstacles, free bodies): `<b>.touches.<s>` (1 while body b
    ///   touches s, else 0), and `touches.<s>` (1 while any body does).
    pub fn sensors(&self) -> Vec<String> {
        let mut out = Vec::new();
        for b in &self.bodies {
            for q in BODY_SENSORS {
                out.push(format!("{}.{q}", b.name));
            }
        }
        for (j, k) in self.axes() {
            out.push(format!("{j}.axis{k}.angle"));
            out.push(format!("{j}.axis{k}.rate"));
        }
        for q in ["x", "y", "z"] {
            out.push(format!("com.{q}"));
        }
        for p in &self.probes {
            for q in PROBE_SENSORS {
                out.push(format!("{}.{q}", p.name));
            }
        }
        for s in self.surroundings() {
            for b in &self.bodies {
                out.push(format!("{}.touches.{s}", b.name));
            }
            out.push(format!("touches.{s}"));
        }
        out
    }

    /// Every joint axis as (joint name, 1-based axis number), in joint order.
    pub fn axes(&self) -> Vec<(&str, usize)> {
        self.joints
            .iter()
            .flat_map(|j| (1..=j.kind.axes()).map(move |k| (j.name.as_str(), k)))
            .collect()
    }

    /// Per joint axis: `<j>.axis<k>` (target: direct hold/free), `<j>.axis<k>.torque` (effort:
    /// N·m, or N on a prismatic axis, added to the motor's), `<j>.axis<k>.adjust` (effort: rad
    /// added to the axis's commanded angle, e.g. a PID correcting a held posture).
    pub fn channels(&self) -> Vec<(String, ChannelKind)> {
        let mut out = Vec::new();
        for (j, k) in self.axes() {
            out.push((format!("{j}.axis{k}"), ChannelKind::Target));
            out.push((format!("{j}.axis{k}.torque"), ChannelKind::Effort));
            out.push((format!("{j}.axis{k}.adjust"), ChannelKind::Effort));
        }
        out
    }
}

/// Per-body sensor suffixes, in reporting order.
pub const BODY_SENSORS: [&str; 14] = [
    "x",
    "y",
    "z",
    "vx",
    "vy",
    "vz",
    "roll",
    "pitch",
    "yaw",
    "wx",
    "wy",
    "wz",
    "tilt",
    "clearance",
];
/// Per-probe sensor suffixes, in reporting order.
pub const PROBE_SENSORS: [&str; 7] = ["x", "y", "z", "distance", "vx", "vy", "vz"];

/// A body has a shape with a volume, a positive mass, a finite pose and friction >= 0.
fn check_body(b: &Body) -> Result<(), RobotProblem> {
    let needle = format!("\"{}\"", b.name);
    let volume = b
        .volume()
        .map_err(|m| problem(&needle, format!("body `{}`: {m}", b.name)))?;
    let mass = b.mass.unwrap_or(b.density * volume);
    if !(mass.is_finite() && mass > 0.0) {
        return Err(problem(
            &needle,
            format!("body `{}`: mass must be positive, found {mass}", b.name),
        ));
    }
    if !(finite(&b.position) && finite(&b.rotation) && b.friction >= 0.0) {
        return Err(problem(
            &needle,
            format!(
                "body `{}`: position and rotation must be finite, friction >= 0",
                b.name
            ),
        ));
    }
    Ok(())
}

/// A joint's axes, stops, gains and anchor fit its type (and an impulse joint's rules).
fn check_joint_axes(j: &Joint) -> Result<(), String> {
    let n = j.kind.axes();
    let given = if j.kind == JointType::Ball && j.axes.is_empty() {
        3
    } else {
        j.axes.len()
    };
    if given != n {
        return Err(format!(
            "a {} joint has {n} axes, found {} in `axes`",
            j.kind.name(),
            j.axes.len()
        ));
    }
    if j.axes.iter().any(|a| !finite(a) || norm(*a) < 1e-9) {
        return Err("every axis must be a finite non-zero direction".into());
    }
    for (i, a) in j.axes.iter().enumerate() {
        for b in &j.axes[i + 1..] {
            let cross = [
                a[1] * b[2] - a[2] * b[1],
                a[2] * b[0] - a[0] * b[2],
                a[0] * b[1] - a[1] * b[0],
            ];
            if norm(cross) < 1e-6 * norm(*a) * norm(*b) {
                return Err("two of its axes are parallel".into());
            }
        }
    }
    if !j.limits.is_empty() && j.limits.len() != n {
        return Err(format!(
            "`limits` needs one [low, high] per axis ({n}), found {}",
            j.limits.len()
        ));
    }
    if let Some(l) = j.limits.iter().find(|l| !(finite(&l[..]) && l[0] <= l[1])) {
        return Err(format!("limits {l:?} must be finite with low <= high"));
    }
    let gains = [
        ("stiffness", j.stiffness),
        ("motor_damping", j.motor_damping),
        ("max_torque", j.max_torque),
        ("damping", j.damping),
        ("armature", j.armature),
    ];
    if let Some((k, v)) = gains.iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
        return Err(format!("`{k}` must be a number >= 0, found {v}"));
    }
    if !finite(&j.anchor) {
        return Err("`anchor` must be finite".into());
    }
    if !j.multibody {
        check_impulse_joint(j)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(text: &str) -> Robot {
        toml::from_str(text).unwrap_or_else(|e| panic!("{e}"))
    }

    const ARM: &str = r#"
name = "arm"
[[bodies]]
name = "base"
shape = "box"
size = [0.2, 0.2, 0.1]
position = [0, 0, 0.05]
fixed = true
[[bodies]]
name = "link"
shape = "capsule"
radius = 0.05
length = 0.5
position = [0, 0, 0.4]
[[joints]]
name = "j1"
type = "universal"
parent = "base"
child = "link"
anchor = [0, 0, 0.1]
axes = [[1, 0, 0], [0, 1, 0]]
limits = [[-1, 1], [-0.5, 0.5]]
[[probes]]
name = "tip"
body = "link"
point = [0, 0, 0.3]
[[obstacles]]
name = "wall"
size = [0.1, 1, 1]
position = [1, 0, 0.5]
"#;

    #[test]
    fn names_its_sensors_and_channels() {
        let r = parse(ARM);
        r.validate().unwrap();
        let s = r.sensors();
        for name in [
            "base.x",
            "link.tilt",
            "link.clearance",
            "j1.axis1.angle",
            "j1.axis2.rate",
            "com.z",
            "tip.distance",
            "link.touches.ground",
            "touches.wall",
        ] {
            assert!(s.iter().any(|n| n == name), "{name} missing from {s:?}");
        }
        assert_eq!(s.len(), 2 * 14 + 4 + 3 + 7 + 2 * 3);
        let c = r.channels();
        assert_eq!(c.len(), 6);
        assert_eq!(c[0], ("j1.axis1".to_string(), ChannelKind::Target));
        assert_eq!(c[5], ("j1.axis2.adjust".to_string(), ChannelKind::Effort));
    }

    #[test]
    fn refuses_what_a_joint_cannot_be() {
        let cases = [
            (
                r#"child = "link""#,
                r#"child = "lnk""#,
                "child `lnk` is not a body",
            ),
            (
                r#"parent = "base""#,
                r#"parent = "bse""#,
                "parent `bse` is not a body",
            ),
            (
                "axes = [[1, 0, 0], [0, 1, 0]]",
                "axes = [[1, 0, 0]]",
                "a universal joint has 2 axes, found 1",
            ),
            (
                "axes = [[1, 0, 0], [0, 1, 0]]",
                "axes = [[1, 0, 0], [2, 0, 0]]",
                "parallel",
            ),
            (
                "limits = [[-1, 1], [-0.5, 0.5]]",
                "limits = [[1, -1], [-0.5, 0.5]]",
                "low <= high",
            ),
            (
                r#"body = "link""#,
                r#"body = "arm2""#,
                "probe `tip`: body `arm2`",
            ),
            (
                "length = 0.5",
                "length = -0.5",
                "`length` must be a positive",
            ),
            (
                r#"name = "wall""#,
                r#"name = "link""#,
                "two parts are named `link`",
            ),
        ];
        for (from, to, expect) in cases {
            let text = ARM.replacen(from, to, 1);
            assert_ne!(text, ARM, "{from}");
            let err = parse(&text).validate().unwrap_err();
            assert!(err.message.contains(expect), "{}: {}", expect, err.message);
        }
    }

    #[test]
    fn mass_follows_density_and_volume() {
        let r = parse(ARM);
        let base = r.bodies[0].mass();
        assert!((base - 1000.0 * 0.2 * 0.2 * 0.1).abs() < 1e-9, "{base}");
    }
}
