//! The `[trials]` table: how many randomised trials an individual's evaluation has, how their
//! fitnesses become one, and what varies from trial to trial (§2.2.3, Jakobi's minimal
//! simulation: "randomly varied from generation to generation and from trial to trial"; §7.2,
//! §7.3: noise for "higher levels of reliable fitness"). docs/trials.md has the details.
//!
//! ```toml
//! [trials]
//! count = 5                      # trials per individual, each its own evaluation
//! reduce = "mean"                # or "min", "median", { quantile = 0.25 }
//! vary = "each-evaluation"       # or "each-generation", "never"
//! mass = [0.95, 1.05]            # every body's mass times a scale drawn in this range
//! friction = [0.6, 1.0]          # the ground's friction coefficient
//! slope = 2.0                    # the ground tilted by up to 2 degrees, downhill any way
//! start_jitter = 0.01            # rad: each joint axis starts held up to this far off 0
//! sensor_noise = { angle = 0.005, rate = 0.05, position = 0.002, velocity = 0.02 }
//! actuator_noise = { target = 0.005, effort = 1.0 }
//! motor = [0.9, 1.1]             # each axis's torque limit times a scale drawn in this range
//! push = { body = "torso", impulse = [0, 15], from = 4.0, to = 18.0 }
//! delay = [0, 1]                 # control steps the controller's sensors lag behind
//! ```

use serde::{Deserialize, Serialize};

/// How the fitnesses of an individual's trials become its fitness.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case", deny_unknown_fields)]
pub enum Reduce {
    #[default]
    Mean,
    /// The lowest: an individual is as fit as its worst trial (for a job that maximises).
    Min,
    Median,
    /// The `q`-quantile, linearly interpolated between the sorted values (0 the lowest, 1 the
    /// highest, 0.5 the median).
    Quantile(f64),
}

impl Reduce {
    /// The one fitness of `values` (at least one, all finite).
    pub fn apply(self, values: &[f64]) -> f64 {
        match self {
            Reduce::Mean => values.iter().sum::<f64>() / values.len() as f64,
            Reduce::Min => values.iter().copied().fold(f64::INFINITY, f64::min),
            Reduce::Median => quantile(values, 0.5),
            Reduce::Quantile(q) => quantile(values, q),
        }
    }
}

/// The `q`-quantile of `values`, interpolating linearly between order statistics.
fn quantile(values: &[f64], q: f64) -> f64 {
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    let at = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (at - lo as f64)
}

/// Which evaluations meet the same conditions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum Vary {
    /// Every trial of every individual of every generation draws its own conditions.
    #[default]
    EachEvaluation,
    /// Every individual of a generation meets the same `count` conditions (common random
    /// numbers); the next generation draws others.
    EachGeneration,
    /// The same `count` conditions for the whole run.
    Never,
}

/// The kinds of sensor the noise is given for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorKind {
    /// Lengths: positions, distances (m).
    Position,
    /// Linear velocities (m/s).
    Velocity,
    /// Angles: joint angles, roll, pitch, yaw, tilt (rad).
    Angle,
    /// Angular rates (rad/s).
    Rate,
}

impl SensorKind {
    /// The kind of a sensor, by its name as a scene reports it (`robot.rs`, the cart-pole's four);
    /// `None` for contacts, which take no noise.
    pub fn of(sensor: &str) -> Option<SensorKind> {
        let last = sensor.rsplit('.').next().unwrap_or(sensor);
        if sensor.contains(".touches.") || sensor.starts_with("touches.") {
            return None;
        }
        Some(match last {
            "x" | "y" | "z" | "distance" | "clearance" => SensorKind::Position,
            "vx" | "vy" | "vz" | "x_dot" => SensorKind::Velocity,
            "roll" | "pitch" | "yaw" | "tilt" | "angle" | "theta" => SensorKind::Angle,
            "wx" | "wy" | "wz" | "rate" | "theta_dot" => SensorKind::Rate,
            _ => return None,
        })
    }
}

/// Standard deviations of the Gaussian noise added, every control step, to what the controller
/// reads of each kind of sensor (the measurements the fitness is computed from stay true).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct SensorNoise {
    #[serde(default)]
    pub position: f64,
    #[serde(default)]
    pub velocity: f64,
    #[serde(default)]
    pub angle: f64,
    #[serde(default)]
    pub rate: f64,
}

impl SensorNoise {
    /// The standard deviation for a sensor of kind `kind`.
    pub fn sigma(&self, kind: Option<SensorKind>) -> f64 {
        match kind {
            Some(SensorKind::Position) => self.position,
            Some(SensorKind::Velocity) => self.velocity,
            Some(SensorKind::Angle) => self.angle,
            Some(SensorKind::Rate) => self.rate,
            None => 0.0,
        }
    }
}

/// Standard deviations of the Gaussian noise added, every control step, to what the actions
/// command: a held target angle (rad) and a driven effort channel (its unit: N, N·m or rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct ActuatorNoise {
    #[serde(default)]
    pub target: f64,
    #[serde(default)]
    pub effort: f64,
}

/// A push: once per trial, at a time drawn in [`from`, `to`] s, an impulse of a magnitude drawn
/// in `impulse` (N·s), horizontal, in a direction drawn uniformly, on `body`'s centre, spread
/// over one control step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Push {
    pub body: String,
    pub impulse: [f64; 2],
    pub from: f64,
    pub to: f64,
}

/// The `[trials]` table as a job file writes it (see the module doc).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialsSpec {
    pub count: u32,
    #[serde(default)]
    pub reduce: Reduce,
    #[serde(default)]
    pub vary: Vary,
    pub mass: Option<[f64; 2]>,
    pub friction: Option<[f64; 2]>,
    /// Degrees.
    pub slope: Option<f64>,
    /// Radians.
    pub start_jitter: Option<f64>,
    #[serde(default)]
    pub sensor_noise: SensorNoise,
    #[serde(default)]
    pub actuator_noise: ActuatorNoise,
    pub motor: Option<[f64; 2]>,
    pub push: Option<Push>,
    pub delay: Option<[u32; 2]>,
}

/// The most trials an individual may have.
pub const MAX_TRIALS: u32 = 1000;
/// The most control steps of delay.
pub const MAX_DELAY: u32 = 100;

/// What a scene can vary: a cart-pole has no ground, joints or bodies to push.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Varies {
    /// A robot scene: everything.
    Robot,
    /// A cart-pole: masses (cart and pole), sensor and actuator noise, delay.
    CartPole,
    /// A scene without dynamics: nothing is simulated.
    Nothing,
}

/// A problem with a `[trials]` table: the key it is about (to find its line) and what is wrong.
#[derive(Debug, Clone, PartialEq)]
pub struct TrialsProblem {
    pub key: &'static str,
    pub message: String,
}

fn problem(key: &'static str, message: String) -> TrialsProblem {
    TrialsProblem { key, message }
}

/// `[lo, hi]` with `lo <= hi`, both finite and at least `min` (`what` names it in errors).
fn check_range(key: &'static str, r: [f64; 2], min: f64, what: &str) -> Result<(), TrialsProblem> {
    let [lo, hi] = r;
    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
        return Err(problem(
            key,
            format!("trials.{key} must be [lo, hi] with finite lo <= hi, found [{lo}, {hi}]"),
        ));
    }
    if lo < min {
        return Err(problem(
            key,
            format!("trials.{key}: {what}, found [{lo}, {hi}]"),
        ));
    }
    Ok(())
}

/// A standard deviation or spread: finite and >= 0.
fn check_spread(key: &'static str, name: &str, v: f64) -> Result<(), TrialsProblem> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(problem(
            key,
            format!("trials.{name} must be a number >= 0, found {v}"),
        ))
    }
}

impl TrialsSpec {
    /// Checks the table for a scene that can vary `varies`, whose bodies are `bodies`.
    pub fn validate(&self, varies: Varies, bodies: &[&str]) -> Result<(), TrialsProblem> {
        if !(1..=MAX_TRIALS).contains(&self.count) {
            return Err(problem(
                "count",
                format!(
                    "trials.count must be in 1..={MAX_TRIALS}, found {}",
                    self.count
                ),
            ));
        }
        if let Reduce::Quantile(q) = self.reduce {
            if !(0.0..=1.0).contains(&q) {
                return Err(problem(
                    "reduce",
                    format!("trials.reduce: a quantile must be in [0, 1], found {q}"),
                ));
            }
        }
        self.check_values(bodies)?;
        self.check_scene(varies)
    }

    fn check_values(&self, bodies: &[&str]) -> Result<(), TrialsProblem> {
        if let Some(m) = self.mass {
            let what = "a scale must be above 0 (0 makes a body weightless)";
            check_range("mass", m, f64::MIN_POSITIVE, what)?;
        }
        if let Some(f) = self.friction {
            check_range("friction", f, 0.0, "a friction coefficient must be >= 0")?;
        }
        if let Some(s) = self.slope {
            if !(s.is_finite() && (0.0..45.0).contains(&s)) {
                return Err(problem(
                    "slope",
                    format!("trials.slope must be in [0, 45) degrees, found {s}"),
                ));
            }
        }
        if let Some(j) = self.start_jitter {
            check_spread("start_jitter", "start_jitter", j)?;
        }
        let s = &self.sensor_noise;
        for (name, v) in [
            ("sensor_noise.position", s.position),
            ("sensor_noise.velocity", s.velocity),
            ("sensor_noise.angle", s.angle),
            ("sensor_noise.rate", s.rate),
        ] {
            check_spread("sensor_noise", name, v)?;
        }
        let a = &self.actuator_noise;
        check_spread("actuator_noise", "actuator_noise.target", a.target)?;
        check_spread("actuator_noise", "actuator_noise.effort", a.effort)?;
        if let Some(m) = self.motor {
            check_range("motor", m, 0.0, "a scale must be >= 0")?;
        }
        if let Some(p) = &self.push {
            p.check(bodies)?;
        }
        if let Some([lo, hi]) = self.delay {
            if lo > hi || hi > MAX_DELAY {
                return Err(problem(
                    "delay",
                    format!("trials.delay must be [lo, hi] control steps with lo <= hi <= {MAX_DELAY}, found [{lo}, {hi}]"),
                ));
            }
        }
        Ok(())
    }

    /// What a scene cannot vary is refused, naming the key.
    fn check_scene(&self, varies: Varies) -> Result<(), TrialsProblem> {
        let scene = match varies {
            Varies::Robot => return Ok(()),
            Varies::CartPole => "a cart-pole (it varies mass, sensor_noise, actuator_noise and delay; its start state varies with [scene] initial_noise)",
            Varies::Nothing => {
                let m = "trials do not apply to a scene without dynamics (kind = \"channels\")";
                return Err(problem("count", m.into()));
            }
        };
        let robot_only: [(&'static str, bool); 5] = [
            ("friction", self.friction.is_some()),
            ("slope", self.slope.is_some()),
            ("start_jitter", self.start_jitter.is_some()),
            ("motor", self.motor.is_some()),
            ("push", self.push.is_some()),
        ];
        match robot_only.iter().find(|(_, set)| *set) {
            Some((key, _)) => Err(problem(
                key,
                format!("trials.{key} does not apply to {scene}"),
            )),
            None => Ok(()),
        }
    }
}

impl Push {
    fn check(&self, bodies: &[&str]) -> Result<(), TrialsProblem> {
        if !bodies.contains(&self.body.as_str()) {
            return Err(problem(
                "push",
                format!(
                    "trials.push.body `{}` is not a body of the robot (bodies: {})",
                    self.body,
                    bodies.join(", ")
                ),
            ));
        }
        check_range("push", self.impulse, 0.0, "an impulse must be >= 0 N·s")?;
        if !(self.from.is_finite()
            && self.to.is_finite()
            && 0.0 <= self.from
            && self.from <= self.to)
        {
            return Err(problem(
                "push",
                format!(
                    "trials.push needs 0 <= from <= to (seconds), found from {}, to {}",
                    self.from, self.to
                ),
            ));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reductions_of_trials() {
        let v = [3.0, 1.0, 4.0, 1.5];
        assert_eq!(Reduce::Mean.apply(&v), 2.375);
        assert_eq!(Reduce::Min.apply(&v), 1.0);
        assert_eq!(Reduce::Median.apply(&v), 2.25, "between 1.5 and 3");
        assert_eq!(Reduce::Quantile(0.0).apply(&v), 1.0);
        assert_eq!(Reduce::Quantile(1.0).apply(&v), 4.0);
        assert_eq!(Reduce::Quantile(1.0 / 3.0).apply(&v), 1.5);
        for r in [
            Reduce::Mean,
            Reduce::Min,
            Reduce::Median,
            Reduce::Quantile(0.3),
        ] {
            assert_eq!(
                r.apply(&[0.1]).to_bits(),
                0.1f64.to_bits(),
                "{r:?} of one trial"
            );
        }
    }

    #[test]
    fn sensor_kinds_by_name() {
        use SensorKind as K;
        for (name, kind) in [
            ("torso.z", Some(K::Position)),
            ("com_r.distance", Some(K::Position)),
            ("l_foot.clearance", Some(K::Position)),
            ("torso.vx", Some(K::Velocity)),
            ("x_dot", Some(K::Velocity)),
            ("l_knee.axis1.angle", Some(K::Angle)),
            ("torso.tilt", Some(K::Angle)),
            ("theta", Some(K::Angle)),
            ("l_knee.axis1.rate", Some(K::Rate)),
            ("theta_dot", Some(K::Rate)),
            ("x", Some(K::Position)),
            ("l_foot.touches.ground", None),
            ("touches.ground", None),
        ] {
            assert_eq!(SensorKind::of(name), kind, "{name}");
        }
    }
}
