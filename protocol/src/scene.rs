//! What a job simulates: the `[scene]` table as written ([`SceneSpec`]), the scene it compiles to
//! with its robot description loaded ([`Scene`]), and the sensors, actuator channels and
//! measurements each kind offers.

use crate::network::ChannelKind;
use crate::robot::Robot;
use crate::source::{Includes, JobError, Source};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// Which cart-pole equations a `cart-pole` scene integrates (§2.5.3: the rigid-body model, and
/// the classic equations of the standard cart-pole benchmark).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CartPoleDynamics {
    /// A cart on a prismatic joint and a pole on a hinge, in rapier3d.
    RigidBody,
    /// The equations of Barto, Sutton & Anderson (1983), explicit Euler.
    Classic,
}

fn default_gravity() -> f64 {
    9.8
}
fn default_cart_mass() -> f64 {
    1.0
}
fn default_pole_mass() -> f64 {
    0.1
}
fn default_half_length() -> f64 {
    0.5
}
fn default_x_max() -> f64 {
    2.4
}
fn default_theta_max() -> f64 {
    12.0
}
fn default_friction() -> f64 {
    0.0
}

/// The cart-pole of §2.5 / §5.3. Lengths in metres, masses in kg, forces in N, angles in degrees
/// where the key says `_deg`; the sensors report SI units (m, m/s, rad, rad/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CartPole {
    pub dynamics: CartPoleDynamics,
    /// Failure when |x| > x_max (m) (strict, as the standard classic-control environment).
    #[serde(default = "default_x_max")]
    pub x_max: f64,
    /// Failure when |θ| > theta_max_deg (degrees).
    #[serde(default = "default_theta_max")]
    pub theta_max_deg: f64,
    #[serde(default = "default_gravity")]
    pub gravity: f64,
    #[serde(default = "default_cart_mass")]
    pub cart_mass: f64,
    #[serde(default = "default_pole_mass")]
    pub pole_mass: f64,
    #[serde(default = "default_half_length")]
    pub pole_half_length: f64,
    /// Initial state (x, ẋ, θ, θ̇) in SI units.
    #[serde(default)]
    pub initial: [f64; 4],
    /// Each evaluation adds uniform noise in ±initial_noise to every initial state variable,
    /// drawn from the evaluation's seed (the standard environment uses 0.05).
    #[serde(default)]
    pub initial_noise: f64,
    /// Rigid body only: Coulomb friction coefficient of the cart's rail (0 = none).
    #[serde(default = "default_friction")]
    pub cart_friction: f64,
    /// Rigid body only: viscous damping of the pole's hinge (N·m·s/rad).
    #[serde(default)]
    pub hinge_damping: f64,
}

impl CartPole {
    pub fn theta_max(&self) -> f64 {
        self.theta_max_deg.to_radians()
    }

    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("x_max", self.x_max),
            ("theta_max_deg", self.theta_max_deg),
            ("gravity", self.gravity),
            ("cart_mass", self.cart_mass),
            ("pole_mass", self.pole_mass),
            ("pole_half_length", self.pole_half_length),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("scene.{key} must be a positive number, found {v}"));
            }
        }
        let non_negative = [
            ("initial_noise", self.initial_noise),
            ("cart_friction", self.cart_friction),
            ("hinge_damping", self.hinge_damping),
        ];
        for (key, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("scene.{key} must be a number >= 0, found {v}"));
            }
        }
        if self.initial.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "scene.initial must be four finite numbers, found {:?}",
                self.initial
            ));
        }
        Ok(())
    }
}

/// A scene that only names its sensors, actuator channels and measurements, with no dynamics:
/// for validating and describing layouts (gene counts) before a robot exists. Workers refuse
/// to evaluate it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ChannelsOnly {
    /// Sensors actions may read.
    #[serde(default)]
    pub sensors: Vec<String>,
    /// Target channels (joint axes driven by direct joint control; the last writer wins).
    #[serde(default)]
    pub targets: Vec<String>,
    /// Effort channels (forces, torques, angle adjustments; contributions add up).
    #[serde(default)]
    pub efforts: Vec<String>,
    /// Measurements a fitness formula may name.
    #[serde(default)]
    pub measurements: Vec<String>,
}

impl ChannelsOnly {
    pub fn validate(&self) -> Result<(), String> {
        let mut seen: Vec<&str> = Vec::new();
        for name in self.targets.iter().chain(&self.efforts) {
            if seen.contains(&name.as_str()) {
                return Err(format!("scene channel `{name}` is declared twice"));
            }
            seen.push(name);
        }
        Ok(())
    }
}

/// How a measurement reduces a sensor's values over the control steps of an episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Reduce {
    /// The value after the last step.
    #[default]
    End,
    /// The value at t = 0.
    Start,
    /// End minus start (e.g. distance travelled, rotation since the start).
    Delta,
    /// Sum over the states after each step.
    Sum,
    /// Mean over the states after each step.
    Mean,
    Max,
    Min,
}

fn default_scale() -> f64 {
    1.0
}

/// A named measurement a fitness formula may use: a sensor reduced over the episode from time
/// `from` on, times `scale`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeasurementSpec {
    pub sensor: String,
    #[serde(default)]
    pub reduce: Reduce,
    /// Multiplies the reduced value (e.g. metres into another length unit); finite, non-zero.
    #[serde(default = "default_scale")]
    pub scale: f64,
    /// Seconds: the reduction starts at the first state at time >= `from` (that state is its
    /// start); an episode that ends before is reduced over its last state alone.
    #[serde(default)]
    pub from: f64,
    /// Seconds: the reduction stops after the last state at time <= `to` (that state is its
    /// end); absent: the episode's end. Must not be before `from`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to: Option<f64>,
}

impl MeasurementSpec {
    /// The first state (0: the start state, k: the state after step k) at time k·dt >= `from`,
    /// to within 1e-9 of a step: `from = 8.3` at dt = 1/30 is state 249, although 8.3 / dt is
    /// 249.00000000000003 in f64.
    pub fn from_step(&self, dt: f64) -> u32 {
        // Saturating: a `from` beyond u32::MAX steps is never reached.
        (self.from / dt - 1e-9).ceil().max(0.0) as u32
    }

    /// The last state reduced (see [`Self::from_step`]): the last at time <= `to`, to within
    /// 1e-9 of a step; `u32::MAX` without `to`.
    pub fn to_step(&self, dt: f64) -> u32 {
        self.to
            .map_or(u32::MAX, |to| (to / dt + 1e-9).floor().max(0.0) as u32)
    }

    fn validate(&self, name: &str) -> Result<(), String> {
        if let Some(to) = self.to {
            if !(to.is_finite() && to >= self.from) {
                return Err(format!(
                    "measurement `{name}`: to must be a finite number of seconds >= from ({}), found {to}",
                    self.from
                ));
            }
        }
        if !(self.scale.is_finite() && self.scale != 0.0) {
            return Err(format!(
                "measurement `{name}`: scale must be a finite, non-zero number, found {}",
                self.scale
            ));
        }
        if !(self.from.is_finite() && self.from >= 0.0) {
            return Err(format!(
                "measurement `{name}`: from must be a finite number of seconds >= 0, found {}",
                self.from
            ));
        }
        Ok(())
    }
}

/// When the robot has fallen: `body`'s centre below `below` m, its tilt above `tilt` rad, or a
/// body not in `may_touch` touching the ground (each criterion may be absent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Fall {
    pub body: String,
    pub below: Option<f64>,
    pub tilt: Option<f64>,
    /// The bodies that may touch the ground (e.g. the feet); any other body touching it during
    /// a control step is a fall. Absent: contacts are no criterion.
    #[serde(default)]
    pub may_touch: Option<Vec<String>>,
    /// End the episode at the fall (default: keep simulating).
    #[serde(default)]
    pub stop: bool,
}

fn default_airborne() -> f64 {
    0.1
}

fn default_lift() -> f64 {
    0.01
}
fn default_advance() -> f64 {
    0.01
}

/// Walking measurements (`[scene.gait]`): `distance` and `drift` of `body` (its x and y at the
/// end minus at the start); `footsteps`, the alternating steps of the two `feet` (a foot off the
/// ground for `airborne` s whose sole rose at least `lift` m and that landed at least `advance` m
/// ahead, +x, of where it left); `step_length` and `clearance`, the counted steps' mean advance
/// and mean highest sole clearance (docs/robots.md, "Gaits").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gait {
    pub body: String,
    /// Exactly two bodies.
    pub feet: Vec<String>,
    /// Seconds a foot must have been off the ground before a contact is a touch-down.
    #[serde(default = "default_airborne")]
    pub airborne: f64,
    /// Metres the foot's sole must rise above the ground while off it for its touch-down to be
    /// a step.
    #[serde(default = "default_lift")]
    pub lift: f64,
    /// Metres ahead (+x) of where it left the ground the foot must land for its touch-down to
    /// be a step.
    #[serde(default = "default_advance")]
    pub advance: f64,
}

fn default_substeps() -> u32 {
    1
}
fn default_friction_correction() -> bool {
    true
}
fn default_iterations() -> usize {
    4
}

/// How `hold` moves a joint axis's set point from where it stands to the target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum HoldProfile {
    /// At constant speed, arriving when the urgency runs out (then it stops at once).
    #[default]
    Linear,
    /// Along a cubic ease-in-ease-out (3s² − 2s³ of the way at fraction s of the urgency): it
    /// starts and arrives at rest, so a robot's body is not jerked at either end.
    Smooth,
}

/// `kind = "robot"` as a job file writes it: an articulated robot from a description file
/// (`robot.rs`, `urdf.rs`), simulated in rapier3d.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RobotSceneSpec {
    /// The description file, relative to the job file.
    pub robot: String,
    #[serde(default = "default_gravity")]
    pub gravity: f64,
    /// Physics steps per control step (each `dt / substeps`).
    #[serde(default = "default_substeps")]
    pub substeps: u32,
    /// rapier's solver iterations per physics step.
    #[serde(default = "default_iterations")]
    pub solver_iterations: usize,
    /// Solve friction in the position-correction pass too (rapier's `friction_in_bias_pass`):
    /// without it a robot standing still creeps (scenarios/README.md). A rolling sphere drifts
    /// sideways with it (1.7 cm in the sphere-plate job), so that job turns it off.
    #[serde(default = "default_friction_correction")]
    pub friction_correction: bool,
    /// How a direct action's `hold` moves its axis's set point to the target over the urgency.
    #[serde(default)]
    pub hold_profile: HoldProfile,
    pub fall: Option<Fall>,
    /// Walking measurements: `distance`, `drift`, `footsteps`, `step_length`, `clearance` (see
    /// [`Gait`]).
    #[serde(default)]
    pub gait: Option<Gait>,
    /// End the episode when a body touches one of these (ground, obstacles, free bodies), e.g. a wall.
    #[serde(default)]
    pub stop_on_touch: Vec<String>,
    /// Named measurements for the fitness formula, besides `time`, `steps`, `fallen`,
    /// `fall_time`, `touched` and, with a gait, the [`GAIT_MEASUREMENTS`].
    #[serde(default)]
    pub measurements: BTreeMap<String, MeasurementSpec>,
}

/// A robot scene with its description loaded and checked against it: what workers simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotScene {
    /// The scene as written; `spec.robot` is the description's path.
    pub spec: RobotSceneSpec,
    /// The loaded description.
    pub robot: Robot,
    /// The description's sensors and channels, computed once.
    sensors: Vec<String>,
    channels: Vec<(String, ChannelKind)>,
}

/// Measurements every robot scene reports.
pub const ROBOT_MEASUREMENTS: [&str; 5] = ["time", "steps", "fallen", "fall_time", "touched"];

/// Measurements a robot scene with a `[scene.gait]` reports, after [`ROBOT_MEASUREMENTS`].
pub const GAIT_MEASUREMENTS: [&str; 5] =
    ["distance", "drift", "footsteps", "step_length", "clearance"];

/// `name` is a body of `model`, or the error `what` names it with the bodies there are.
fn check_body(model: &Robot, what: &str, name: &str) -> Result<(), String> {
    if model.bodies.iter().any(|b| b.name == name) {
        return Ok(());
    }
    let bodies: Vec<&str> = model.bodies.iter().map(|b| b.name.as_str()).collect();
    Err(format!(
        "{what} `{name}` is not a body of robot `{}` (bodies: {})",
        model.name,
        bodies.join(", ")
    ))
}

/// The ground contacts `what` reads exist: the ground is enabled.
fn check_ground(model: &Robot, what: &str) -> Result<(), String> {
    if model.ground.enabled {
        Ok(())
    } else {
        Err(format!(
            "{what} reads ground contacts, but robot `{}` has no ground ([ground] enabled = false)",
            model.name
        ))
    }
}

impl Fall {
    fn check(&self, model: &Robot) -> Result<(), String> {
        check_body(model, "scene.fall.body", &self.body)?;
        if let Some(may) = &self.may_touch {
            for name in may {
                check_body(model, "scene.fall.may_touch:", name)?;
            }
            check_ground(model, "scene.fall.may_touch")?;
        }
        Ok(())
    }
}

impl Gait {
    fn check(&self, model: &Robot) -> Result<(), String> {
        check_body(model, "scene.gait.body", &self.body)?;
        if self.feet.len() != 2 || self.feet[0] == self.feet[1] {
            return Err(format!(
                "scene.gait.feet must name exactly two different bodies, found [{}]",
                self.feet.join(", ")
            ));
        }
        for foot in &self.feet {
            check_body(model, "scene.gait.feet:", foot)?;
        }
        if !(self.airborne.is_finite() && self.airborne >= 0.0) {
            return Err(format!(
                "scene.gait.airborne must be a number of seconds >= 0, found {}",
                self.airborne
            ));
        }
        for (key, v) in [("lift", self.lift), ("advance", self.advance)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "scene.gait.{key} must be a number of metres >= 0, found {v}"
                ));
            }
        }
        check_ground(model, "scene.gait")
    }
}

/// A robot description read by its origin's name: URDF when it ends in `.urdf`, MJCF when it
/// ends in `.xml`, else our TOML.
pub fn parse_robot(description: Source) -> Result<Robot, JobError> {
    if description.origin.ends_with(".urdf") {
        crate::urdf::parse(description)
    } else if description.origin.ends_with(".xml") {
        crate::mjcf::parse(description)
    } else {
        Robot::parse(description)
    }
}

impl RobotSceneSpec {
    /// The built-in measurements, in the order an evaluation reports them: the
    /// [`ROBOT_MEASUREMENTS`], then with a gait the [`GAIT_MEASUREMENTS`].
    pub fn built_in(&self) -> Vec<&'static str> {
        let gait: &[&'static str] = if self.gait.is_some() {
            &GAIT_MEASUREMENTS
        } else {
            &[]
        };
        ROBOT_MEASUREMENTS.iter().chain(gait).copied().collect()
    }

    pub fn validate(&self) -> Result<(), String> {
        if !(self.gravity.is_finite() && self.gravity >= 0.0) {
            return Err(format!(
                "scene.gravity must be a number >= 0, found {}",
                self.gravity
            ));
        }
        if !(1..=100).contains(&self.substeps) || !(1..=100).contains(&self.solver_iterations) {
            return Err(format!(
                "scene.substeps and scene.solver_iterations must be in 1..=100, found {} and {}",
                self.substeps, self.solver_iterations
            ));
        }
        for (name, m) in &self.measurements {
            m.validate(name)?;
        }
        Ok(())
    }

    /// Loads the description this scene names from `includes` (TOML, or URDF by its `.urdf`
    /// name) and checks the scene against it; `job` is the job's text, for the lines of errors.
    fn load(self, job: Source, includes: &Includes) -> Result<RobotScene, JobError> {
        let text = includes.get(&self.robot).ok_or_else(|| {
            job.invalid(
                "robot =",
                format!("the robot description `{}` was not provided", self.robot),
            )
        })?;
        let origin = Path::new(job.origin)
            .parent()
            .unwrap_or(Path::new(""))
            .join(&self.robot)
            .display()
            .to_string();
        let robot = parse_robot(Source::new(&origin, text))?;
        self.check_against(&robot)
            .map_err(|m| job.invalid("[scene", m))?;
        Ok(RobotScene {
            sensors: robot.sensors(),
            channels: robot.channels(),
            spec: self,
            robot,
        })
    }

    /// The bodies, surroundings and sensors the scene names are the description's.
    fn check_against(&self, robot: &Robot) -> Result<(), String> {
        if let Some(f) = &self.fall {
            f.check(robot)?;
        }
        if let Some(g) = &self.gait {
            g.check(robot)?;
        }
        let around = robot.surroundings();
        if let Some(s) = self
            .stop_on_touch
            .iter()
            .find(|s| !around.contains(&s.as_str()))
        {
            return Err(format!(
                "scene.stop_on_touch names `{s}`, which is not the ground, an obstacle or a free body (known: {})",
                around.join(", ")
            ));
        }
        let built_in = self.built_in();
        let sensors = robot.sensors();
        for (name, m) in &self.measurements {
            if built_in.contains(&name.as_str()) {
                return Err(format!(
                    "measurement `{name}` is built in ({}); choose another name",
                    built_in.join(", ")
                ));
            }
            if !sensors.contains(&m.sensor) {
                return Err(format!(
                    "measurement `{name}` reads sensor `{}`, which robot `{}` does not have (sensors: {})",
                    m.sensor,
                    robot.name,
                    sensors.join(", ")
                ));
            }
        }
        Ok(())
    }
}

/// The `[scene]` table as a job file writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum SceneSpec {
    CartPole(CartPole),
    /// `kind = "robot"`: an articulated robot from a description file.
    Robot(Box<RobotSceneSpec>),
    /// `kind = "channels"`: names only, no dynamics (see [`ChannelsOnly`]).
    Channels(ChannelsOnly),
}

impl SceneSpec {
    /// The description file a robot scene names.
    pub fn robot_file(&self) -> Option<&str> {
        match self {
            SceneSpec::Robot(r) => Some(&r.robot),
            SceneSpec::CartPole(_) | SceneSpec::Channels(_) => None,
        }
    }

    /// Checks the scene and loads what it names from `includes`; `job` is the job's text.
    pub fn compile(self, job: Source, includes: &Includes) -> Result<Scene, JobError> {
        let checked = match &self {
            SceneSpec::CartPole(c) => c.validate(),
            SceneSpec::Robot(r) => r.validate(),
            SceneSpec::Channels(c) => c.validate(),
        };
        checked.map_err(|m| job.invalid("[scene]", m))?;
        Ok(match self {
            SceneSpec::CartPole(c) => Scene::CartPole(c),
            SceneSpec::Robot(r) => Scene::Robot(Box::new(r.load(job, includes)?)),
            SceneSpec::Channels(c) => Scene::Channels(c),
        })
    }
}

/// A job's scene, checked, with what it names loaded.
#[derive(Debug, Clone, PartialEq)]
pub enum Scene {
    CartPole(CartPole),
    Robot(Box<RobotScene>),
    Channels(ChannelsOnly),
}

impl Scene {
    /// Sensors an action may read, in SI units.
    pub fn sensors(&self) -> Vec<&str> {
        match self {
            Scene::CartPole(_) => vec!["x", "x_dot", "theta", "theta_dot"],
            Scene::Robot(r) => r.sensors.iter().map(String::as_str).collect(),
            Scene::Channels(c) => c.sensors.iter().map(String::as_str).collect(),
        }
    }

    /// Actuator channels actions may drive.
    pub fn channels(&self) -> Vec<(&str, ChannelKind)> {
        match self {
            Scene::CartPole(_) => vec![("cart.force", ChannelKind::Effort)],
            Scene::Robot(r) => r.channels.iter().map(|(n, k)| (n.as_str(), *k)).collect(),
            Scene::Channels(c) => c
                .targets
                .iter()
                .map(|n| (n.as_str(), ChannelKind::Target))
                .chain(c.efforts.iter().map(|n| (n.as_str(), ChannelKind::Effort)))
                .collect(),
        }
    }

    /// Measurements a fitness formula may name, taken at the end of the episode.
    pub fn measurements(&self) -> Vec<&str> {
        match self {
            Scene::CartPole(_) => vec![
                "steps",
                "time",
                "max_steps",
                "final_x",
                "final_theta",
                "mean_abs_x",
                "mean_abs_theta",
            ],
            Scene::Robot(r) => r
                .spec
                .built_in()
                .into_iter()
                .chain(r.spec.measurements.keys().map(String::as_str))
                .collect(),
            Scene::Channels(c) => c.measurements.iter().map(String::as_str).collect(),
        }
    }

    /// The integration step a scene uses when the job gives none.
    pub fn default_dt(&self) -> f64 {
        match self {
            Scene::CartPole(c) if c.dynamics == CartPoleDynamics::Classic => 0.02,
            Scene::CartPole(_) | Scene::Robot(_) | Scene::Channels(_) => 1.0 / 30.0,
        }
    }

    /// The `kind` a job file writes for this scene.
    pub fn kind(&self) -> &'static str {
        match self {
            Scene::CartPole(_) => "cart-pole",
            Scene::Robot(_) => "robot",
            Scene::Channels(_) => "channels",
        }
    }
}
