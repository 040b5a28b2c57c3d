//! The `[network]` table as a job file writes it: actions, subnetworks, resets, vectors and the
//! unguided generator's settings, each parameter with its guidance (§4.3, §4.6, §4.7). Checked and
//! compiled into a genome schema by `layout.rs`.

use crate::gene::GeneSpec;
use crate::network::{BoxPartition, ChannelKind, StrategyFn, ROOT};
use serde::{Deserialize, Serialize};

pub(crate) fn default_priority() -> GeneSpec {
    GeneSpec::Fixed(0.0)
}
pub(crate) fn default_active() -> GeneSpec {
    GeneSpec::Fixed(1.0)
}
fn default_time_unit() -> f64 {
    1.0
}
fn default_restart() -> String {
    ROOT.to_string()
}
fn default_sign() -> f64 {
    1.0
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ActionType {
    /// Control strategy (§4.4.2, Table 4.1): `s · F · g(input / input_norm)`.
    Strategy,
    /// PID control (§4.4.3, eq. 4.7) on `input − setpoint`; negative gains are allowed.
    Pid,
    /// A fixed-magnitude left/right force chosen per box of a state-space partition (§2.5.2).
    Boxes,
    /// Direct joint control (§4.4.1): `hold` a target angle, or `free` the axis.
    Direct,
}

impl ActionType {
    /// The type as a job file writes it.
    pub fn name(self) -> &'static str {
        match self {
            ActionType::Strategy => "strategy",
            ActionType::Pid => "pid",
            ActionType::Boxes => "boxes",
            ActionType::Direct => "direct",
        }
    }

    /// The kind of channel actions of this type drive.
    pub fn channel_kind(self) -> ChannelKind {
        match self {
            ActionType::Direct => ChannelKind::Target,
            _ => ChannelKind::Effort,
        }
    }
}

/// The command of a direct joint-control action (§4.4.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DirectCommand {
    /// Drive the axis to `target` within `urgency` s with at most `max_torque`, then hold it.
    #[default]
    Hold,
    /// Release the axis: only its stops remain.
    Free,
}

/// One action node as a job file writes it. The keys a type needs are checked when the layout
/// is built (a flat table keeps toml's line numbers in every error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionSpec {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: ActionType,
    /// The actuator channel: an effort channel for strategy, pid and boxes; a target channel
    /// (a joint axis) for direct actions.
    pub channel: String,
    /// The subnetwork (relay) the action belongs to; absent: the top level.
    pub subnetwork: Option<String>,
    /// strategy, pid: the sensor read.
    pub input: Option<String>,
    /// strategy: the input is divided by this before `g` (e.g. θ_max, so `g` sees ±1 at the limit).
    pub input_norm: Option<f64>,
    /// strategy: the functions `g` evolution may choose from; one entry fixes it. Default: Table 4.1.
    #[serde(default)]
    pub functions: Vec<StrategyFn>,
    /// strategy: the evolved scale `s`.
    pub scale: Option<GeneSpec>,
    /// pid: the set point of `e = input − setpoint` (default 0).
    pub setpoint: Option<f64>,
    pub kp: Option<GeneSpec>,
    pub ki: Option<GeneSpec>,
    pub kd: Option<GeneSpec>,
    /// boxes: the partition (default `barto-162`).
    pub partition: Option<BoxPartition>,
    /// boxes: the fixed force magnitude.
    pub force: Option<f64>,
    /// boxes: guidance for every box gene (`< 0.5` left, otherwise right; default [0, 1]).
    pub genes: Option<GeneSpec>,
    /// direct: `hold` (default) or `free`.
    pub command: Option<DirectCommand>,
    /// direct hold: the target angle in radians (guidance: inside the joint's stops).
    pub target: Option<GeneSpec>,
    /// direct hold: the maximum torque ("muscle strength", N·m).
    pub max_torque: Option<GeneSpec>,
    /// direct: seconds allotted to reach the target, the action's duration `t_a` (free: default 0).
    pub urgency: Option<GeneSpec>,
    /// Orders the action within its subnetwork (ascending); absent: fixed 0 (a mirror: its twin's).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub priority: Option<GeneSpec>,
    /// strategy, pid, boxes: seconds the action runs once triggered; absent: until the episode
    /// ends or a reset (continuous).
    pub duration: Option<GeneSpec>,
    /// This action is the mirror image of another (§6.5): no genes of its own, its twin's
    /// decoded parameters with a sign.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mirror: Option<MirrorSpec>,
}

/// `mirror = { of = "<action>", sign = -1 }`: one set of genes drives both sides (§6.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MirrorSpec {
    /// The twin: the action whose decoded parameters this one takes.
    pub of: String,
    /// 1 or -1 (default 1): multiplies the twin's hold target, strategy scale or PID gains.
    #[serde(default = "default_sign")]
    pub sign: f64,
}

impl ActionSpec {
    /// Which of the type-specific keys (and `priority`) the job file gives.
    pub(crate) fn present(&self) -> [(&'static str, bool); 17] {
        [
            ("input", self.input.is_some()),
            ("input_norm", self.input_norm.is_some()),
            ("functions", !self.functions.is_empty()),
            ("scale", self.scale.is_some()),
            ("setpoint", self.setpoint.is_some()),
            ("kp", self.kp.is_some()),
            ("ki", self.ki.is_some()),
            ("kd", self.kd.is_some()),
            ("partition", self.partition.is_some()),
            ("force", self.force.is_some()),
            ("genes", self.genes.is_some()),
            ("command", self.command.is_some()),
            ("target", self.target.is_some()),
            ("max_torque", self.max_torque.is_some()),
            ("urgency", self.urgency.is_some()),
            ("duration", self.duration.is_some()),
            ("priority", self.priority.is_some()),
        ]
    }
}

/// A subnetwork and its relay node (the subnetwork header, §4.3.3), as a job file writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SubnetworkSpec {
    /// The subnetwork's name, also the name of its relay node.
    pub name: String,
    /// Orders the subnetwork among its siblings each control step (ascending, §4.3.6).
    #[serde(default = "default_priority")]
    pub priority: GeneSpec,
    /// The subnetwork this one is nested in (its relay heads this relay); absent: the top level.
    pub parent: Option<String>,
}

/// A reset node (§4.3.4) as a job file writes it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResetSpec {
    pub name: String,
    /// The node triggered after the reset: `root` (default) or a subnetwork's relay.
    #[serde(default = "default_restart")]
    pub restart: String,
}

/// A trigger vector between two nodes (§4.3.2): signed value (sign = direction, magnitude =
/// trigger point) and activation gene (`< 0.5` absent).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VectorSpec {
    pub from: String,
    pub to: String,
    pub value: GeneSpec,
    #[serde(default = "default_active")]
    pub active: GeneSpec,
}

/// The `[network]` table of a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NetworkSpec {
    /// `F`, the global force constant of control-strategy actions (§5.3.3).
    #[serde(default)]
    pub force_scale: f64,
    /// Seconds one trigger-magnitude unit stands for when the source has no duration (§4.3.6).
    #[serde(default = "default_time_unit")]
    pub time_unit: f64,
    /// Generate the unguided layout (§4.6.1): `actions` are copied into every subnetwork.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unguided: Option<UnguidedSpec>,
    #[serde(default)]
    pub subnetworks: Vec<SubnetworkSpec>,
    #[serde(default)]
    pub actions: Vec<ActionSpec>,
    #[serde(default)]
    pub resets: Vec<ResetSpec>,
    #[serde(default)]
    pub vectors: Vec<VectorSpec>,
}

fn default_value() -> GeneSpec {
    GeneSpec::range(-2.0, 2.0)
}
fn default_activation() -> GeneSpec {
    GeneSpec::range(0.0, 1.0)
}

/// `[network] unguided = { subnetworks = N, ... }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UnguidedSpec {
    /// How many subnetworks (behaviours) to generate, `b1` … `bN`.
    pub subnetworks: usize,
    /// Every generated vector's signed value (sign = direction). Default: evolved in [−2, 2].
    #[serde(default = "default_value")]
    pub value: GeneSpec,
    /// Every generated vector's activation (`< 0.5` absent). Default: evolved in [0, 1].
    #[serde(default = "default_activation")]
    pub active: GeneSpec,
    /// Every generated subnetwork's priority. Default: fixed 0.
    #[serde(default = "default_priority")]
    pub priority: GeneSpec,
}
