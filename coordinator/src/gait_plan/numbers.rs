//! The plan's few numbers: the postures' lengths, the behaviours' urgencies, the gap between
//! them and two torque bounds; their defaults (those that made scenarios/biped.toml), `--set`,
//! and the random draws of the search.

use super::postures::Geometry;
use rand::Rng;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum NumbersError {
    #[error("`--set {0}`: expected NAME=VALUE")]
    Syntax(String),
    #[error("`--set {0}`: unknown number `{1}` (numbers: {2})")]
    Unknown(String, String, String),
    #[error("`--set {0}`: `{1}` is not a finite number")]
    Value(String, String),
}

/// Everything a plan is made from besides the description.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Numbers {
    pub geometry: Geometry,
    /// Each key posture's urgency (s), in the order of [`super::postures::NAMES`].
    pub urgency: [f64; 6],
    /// Seconds from one behaviour's end to the next's start.
    pub gap: f64,
    /// The landing leg's torque bound (N·m), so it does not shove the body up.
    pub land_torque: f64,
    /// The trailing leg's torque bound while the weight moves onto the leading foot (N·m).
    pub trail_torque: f64,
}

impl Default for Numbers {
    /// The numbers of scenarios/biped.toml's plan (read back from its ranges).
    fn default() -> Self {
        Numbers {
            geometry: Geometry {
                step: 0.0711,
                half_width: 0.0918,
                crouch: 0.0742,
                lift: 0.035,
                land_height: 0.0129,
                com_ahead: -0.0104,
                com_inset: 0.0127,
            },
            urgency: [2.4569, 0.9171, 0.4041, 0.3139, 1.6274, 0.3014],
            gap: 0.1288,
            land_torque: 260.7,
            trail_torque: 289.4,
        }
    }
}

/// A number's name, what it is, and whether the search varies it.
pub const NAMES: [(&str, &str, bool); 16] = [
    (
        "step",
        "m the swinging foot lands ahead of the stance foot",
        true,
    ),
    (
        "half_width",
        "m either side of the walking line the feet step",
        true,
    ),
    ("crouch", "m the pelvis is lower than at the start", true),
    ("lift", "m a lifted foot rises", true),
    (
        "land_height",
        "m above the ground the landing posture aims the foot",
        false,
    ),
    (
        "com_ahead",
        "m the centre of mass is ahead of the stance foot's centre",
        false,
    ),
    (
        "com_inset",
        "m the centre of mass is inside the stance foot's centre",
        true,
    ),
    (
        "urgency1",
        "s to shift the weight onto the right foot (b1)",
        true,
    ),
    ("urgency2", "s to lift the left foot (b2)", true),
    ("urgency3", "s to swing the left foot ahead (b3)", true),
    ("urgency4", "s to put it down (b3)", true),
    (
        "urgency5",
        "s to shift the weight onto the left foot (b4)",
        true,
    ),
    ("urgency6", "s to lift the right foot (b4)", true),
    (
        "gap",
        "s from one behaviour's end to the next's start",
        false,
    ),
    ("land_torque", "N·m, the landing leg's torque bound", true),
    (
        "trail_torque",
        "N·m, the trailing leg's bound in the weight shift",
        true,
    ),
];

impl Numbers {
    /// The numbers in the order of [`NAMES`].
    pub fn values(&self) -> [f64; 16] {
        let g = &self.geometry;
        let u = &self.urgency;
        [
            g.step,
            g.half_width,
            g.crouch,
            g.lift,
            g.land_height,
            g.com_ahead,
            g.com_inset,
            u[0],
            u[1],
            u[2],
            u[3],
            u[4],
            u[5],
            self.gap,
            self.land_torque,
            self.trail_torque,
        ]
    }

    /// The numbers from values in the order of [`NAMES`].
    pub fn from_values(v: [f64; 16]) -> Numbers {
        Numbers {
            geometry: Geometry {
                step: v[0],
                half_width: v[1],
                crouch: v[2],
                lift: v[3],
                land_height: v[4],
                com_ahead: v[5],
                com_inset: v[6],
            },
            urgency: [v[7], v[8], v[9], v[10], v[11], v[12]],
            gap: v[13],
            land_torque: v[14],
            trail_torque: v[15],
        }
    }

    /// These numbers with `NAME=VALUE` applied.
    pub fn with(self, assignment: &str) -> Result<Numbers, NumbersError> {
        let (name, value) = assignment
            .split_once('=')
            .ok_or_else(|| NumbersError::Syntax(assignment.to_string()))?;
        let (name, value) = (name.trim(), value.trim());
        let Some(i) = NAMES.iter().position(|(n, _, _)| *n == name) else {
            let all: Vec<&str> = NAMES.iter().map(|(n, _, _)| *n).collect();
            return Err(NumbersError::Unknown(
                assignment.to_string(),
                name.to_string(),
                all.join(", "),
            ));
        };
        let x: f64 = value
            .parse()
            .ok()
            .filter(|x: &f64| x.is_finite())
            .ok_or_else(|| NumbersError::Value(assignment.to_string(), value.to_string()))?;
        let mut v = self.values();
        v[i] = x;
        Ok(Numbers::from_values(v))
    }

    /// A draw around these numbers: each the search varies times 1 + `spread`·U(−1, 1).
    pub fn draw(&self, rng: &mut impl Rng, spread: f64) -> Numbers {
        let mut v = self.values();
        for (x, (_, _, searched)) in v.iter_mut().zip(NAMES) {
            if searched {
                *x *= 1.0 + spread * rng.random_range(-1.0..=1.0);
            }
        }
        Numbers::from_values(v)
    }

    /// `name = value` lines, one per number, with what it is.
    pub fn describe(&self) -> String {
        let mut out = String::new();
        for (x, (name, what, _)) in self.values().iter().zip(NAMES) {
            out += &format!("{name} = {x:.4}  # {what}\n");
        }
        out
    }
}
