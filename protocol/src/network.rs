//! A decoded trigger network: every parameter resolved to a value, what the worker executes
//! and what `best.toml` shows.

use serde::{Deserialize, Serialize};

/// The name of the network's entry node, triggered at t = 0.
pub const ROOT: &str = "root";

/// An actuator channel: what an action's output drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelKind {
    /// Contributions of all running actions add up (forces, torques, angle adjustments);
    /// strategy, PID and boxes actions drive these.
    Effort,
    /// A joint axis's commanded angle: the last (highest-priority) writer wins and the command
    /// stands until another action commands the axis; direct joint control drives these.
    Target,
}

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
    /// Direct joint control, `hold` (§4.4.1): drive the channel's joint axis to `target` (rad)
    /// within `urgency` seconds with at most `max_torque` (N·m), then keep holding it until
    /// another action commands the axis. `urgency` is the action's duration `t_a`.
    Hold {
        target: f64,
        max_torque: f64,
        urgency: f64,
    },
    /// Direct joint control, `free` (§4.4.1): release the axis (only its stops remain).
    /// `urgency` is the action's duration `t_a` for its output vectors.
    Free { urgency: f64 },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Action {
    pub name: String,
    pub channel: String,
    /// Applied in ascending priority each control step, inside its subnetwork.
    pub priority: f64,
    /// Seconds a strategy, PID or boxes action runs once triggered; `None` runs until the
    /// episode ends or a reset. Direct actions use their urgency instead.
    pub duration: Option<f64>,
    /// The subnetwork (relay) the action belongs to; `None`: the top level.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subnetwork: Option<String>,
    #[serde(flatten)]
    pub kind: ActionKind,
}

impl Action {
    /// The action's duration `t_a` once triggered: the urgency of a direct action, the
    /// `duration` of the others (`None`: continuous). Negative values read as 0.
    pub fn time(&self) -> Option<f64> {
        match self.kind {
            ActionKind::Hold { urgency, .. } | ActionKind::Free { urgency } => Some(urgency),
            _ => self.duration,
        }
        .map(|d| d.max(0.0))
    }
}

/// A subnetwork and its header, the relay node of the same name (§4.3.3, §4.3.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Subnetwork {
    pub name: String,
    /// Orders this subnetwork among its siblings (ascending, §4.3.6).
    pub priority: f64,
    /// The subnetwork this one is nested in; `None`: the top level.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parent: Option<String>,
}

/// A reset node (§4.3.4): when triggered, every node's trigger state returns to its initial
/// state, then `restart` (the root or a relay) is triggered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reset {
    pub name: String,
    pub restart: String,
}

/// An active trigger vector with its sign resolved: `source` triggers `target` at
/// `t0 + magnitude·t_a` (or `t0 + magnitude·time_unit` for sources with no duration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Vector {
    pub source: String,
    pub target: String,
    /// |v|.
    pub magnitude: f64,
}

/// The kinds of node a network has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NodeKind {
    Root,
    Relay,
    Action,
    Reset,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Network {
    /// The job's global force constant `F` of control-strategy actions.
    pub force_scale: f64,
    /// Seconds one trigger-magnitude unit stands for when the source has no duration.
    pub time_unit: f64,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub subnetworks: Vec<Subnetwork>,
    pub actions: Vec<Action>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub resets: Vec<Reset>,
    /// The active vectors only.
    pub vectors: Vec<Vector>,
}

impl Network {
    /// The names of the nodes that can be triggered: the root, and whatever active vectors (and
    /// the restarts of reachable resets) reach from it; vectors into the root or out of a reset
    /// do nothing (the root has no inputs, a reset no outputs) and are not followed. The other
    /// nodes are pruned (§4.3.5): they never run, and no node waits for their vectors.
    pub fn reachable(&self) -> Vec<&str> {
        let mut seen = vec![ROOT];
        loop {
            let before = seen.len();
            for v in &self.vectors {
                let live = seen.contains(&v.source.as_str())
                    && self.kind_of(&v.source) != Some(NodeKind::Reset)
                    && v.target != ROOT;
                if live && !seen.contains(&v.target.as_str()) {
                    seen.push(&v.target);
                }
            }
            for r in &self.resets {
                if seen.contains(&r.name.as_str()) && !seen.contains(&r.restart.as_str()) {
                    seen.push(&r.restart);
                }
            }
            if seen.len() == before {
                return seen;
            }
        }
    }

    /// What kind of node `name` is, if the network has it.
    pub fn kind_of(&self, name: &str) -> Option<NodeKind> {
        if name == ROOT {
            Some(NodeKind::Root)
        } else if self.subnetworks.iter().any(|s| s.name == name) {
            Some(NodeKind::Relay)
        } else if self.actions.iter().any(|a| a.name == name) {
            Some(NodeKind::Action)
        } else if self.resets.iter().any(|r| r.name == name) {
            Some(NodeKind::Reset)
        } else {
            None
        }
    }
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
