//! A decoded trigger network: every parameter resolved to a value, what the worker executes
//! and what `best.toml` shows.

use serde::{Deserialize, Serialize};

/// The name of the network's entry node, triggered at t = 0.
pub const ROOT: &str = "root";

/// The output functions `g` of a control-strategy action (Table 4.1). Even powers and roots
/// keep the sign of their input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum StrategyFn {
    X,
    X2,
    X3,
    Sqrt,
    Cbrt,
}

impl StrategyFn {
    pub const ALL: [StrategyFn; 5] = [
        StrategyFn::X,
        StrategyFn::X2,
        StrategyFn::X3,
        StrategyFn::Sqrt,
        StrategyFn::Cbrt,
    ];

    pub fn apply(self, x: f64) -> f64 {
        match self {
            StrategyFn::X => x,
            StrategyFn::X2 => x * x.abs(),
            StrategyFn::X3 => x * x * x,
            StrategyFn::Sqrt => x.signum() * x.abs().sqrt(),
            StrategyFn::Cbrt => x.cbrt(),
        }
    }
}

/// The 162-box partition of Barto, Sutton & Anderson (1983): x at ±0.8, ±2.4 m; ẋ at ±0.5 m/s;
/// θ at 0, ±1°, ±6°, ±12°; θ̇ at ±50°/s.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum BoxPartition {
    /// Written `barto-162` in job files.
    #[default]
    #[serde(rename = "barto-162")]
    Barto162,
}

impl BoxPartition {
    pub fn boxes(self) -> usize {
        match self {
            BoxPartition::Barto162 => 162,
        }
    }
}

/// What an action computes each control step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum ActionKind {
    /// `output = scale · F · g(input / input_norm)`.
    Strategy {
        input: String,
        input_norm: f64,
        function: StrategyFn,
        scale: f64,
    },
    /// `u = kp·e + ki·∫e dt + kd·de/dt` with `e = input − setpoint` (eq. 4.7).
    Pid {
        input: String,
        setpoint: f64,
        kp: f64,
        ki: f64,
        kd: f64,
    },
    /// A fixed-magnitude force, `+force` in boxes whose gene is ≥ 0.5 and `−force` in the others.
    Boxes {
        partition: BoxPartition,
        force: f64,
        right: Vec<bool>,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Action {
    pub name: String,
    pub channel: String,
    /// Applied in ascending priority each control step.
    pub priority: f64,
    /// Seconds the action runs once triggered; `None` runs until the episode ends.
    pub duration: Option<f64>,
    #[serde(flatten)]
    pub kind: ActionKind,
}

/// An active trigger vector with its sign resolved: `source` triggers `target` at
/// `t0 + delay·t_a` (or `t0 + delay` seconds for sources with no duration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vector {
    pub source: String,
    pub target: String,
    /// |v|.
    pub magnitude: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Network {
    /// The job's global force constant `F` of control-strategy actions.
    pub force_scale: f64,
    /// Seconds one trigger-magnitude unit stands for when the source has no duration.
    pub time_unit: f64,
    pub actions: Vec<Action>,
    pub vectors: Vec<Vector>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn even_powers_and_roots_keep_the_sign() {
        assert_eq!(StrategyFn::X2.apply(-2.0), -4.0);
        assert_eq!(StrategyFn::X3.apply(-2.0), -8.0);
        assert_eq!(StrategyFn::Sqrt.apply(-4.0), -2.0);
        assert!((StrategyFn::Cbrt.apply(-8.0) + 2.0).abs() < 1e-12);
    }
}
