//! The job's `[network]` table (the trigger-network layout with its guidance), the genome schema
//! it implies, and decoding a genome into a [`Network`].

use crate::gene::{GeneDef, GeneKind, GeneSpec};
use crate::network::{Action, ActionKind, BoxPartition, Network, StrategyFn, Vector, ROOT};
use serde::{Deserialize, Serialize};
use std::fmt::Write as _;

/// One individual: a value for every evolvable gene of the layout, in [`Layout::genes`] order.
pub type Genome = Vec<f64>;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LayoutError {
    #[error("two nodes are named `{0}`; node names must be unique")]
    DuplicateNode(String),
    #[error("`{0}` is reserved for the root node")]
    ReservedName(String),
    #[error("vector {index} names node `{name}`, which the layout does not have (nodes: {known})")]
    UnknownNode {
        index: usize,
        name: String,
        known: String,
    },
    #[error("action `{action}` reads sensor `{sensor}`, which this scene does not have (sensors: {known})")]
    UnknownSensor {
        action: String,
        sensor: String,
        known: String,
    },
    #[error("action `{action}` drives channel `{channel}`, which this scene does not have (channels: {known})")]
    UnknownChannel {
        action: String,
        channel: String,
        known: String,
    },
    #[error("action `{action}`: {reason}")]
    BadAction { action: String, reason: String },
    #[error("a genome of {found} genes does not fit this layout of {expected}")]
    GenomeLength { expected: usize, found: usize },
    #[error("gene {index} (`{name}`) is {value}, which is not a finite number")]
    NotFinite {
        index: usize,
        name: String,
        value: f64,
    },
}

fn default_priority() -> GeneSpec {
    GeneSpec::Fixed(0.0)
}
fn default_active() -> GeneSpec {
    GeneSpec::Fixed(1.0)
}
fn default_time_unit() -> f64 {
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
}

/// One action node as a job file writes it. The keys a type needs are checked when the layout
/// is built (a flat table keeps toml's line numbers in every error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActionSpec {
    pub name: String,
    #[serde(rename = "type")]
    pub kind: ActionType,
    pub channel: String,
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
    #[serde(default = "default_priority")]
    pub priority: GeneSpec,
    /// Seconds the action runs once triggered; absent: until the episode ends (continuous).
    pub duration: Option<GeneSpec>,
}

/// An action's parameters by type, checked: what [`walk`] reads.
#[derive(Debug, Clone, PartialEq)]
enum Params {
    Strategy {
        input: String,
        input_norm: f64,
        functions: Vec<StrategyFn>,
        scale: GeneSpec,
    },
    Pid {
        input: String,
        setpoint: f64,
        kp: GeneSpec,
        ki: GeneSpec,
        kd: GeneSpec,
    },
    Boxes {
        partition: BoxPartition,
        force: f64,
        genes: GeneSpec,
    },
}

impl ActionSpec {
    /// The typed parameters, or which key is missing or does not belong to this type.
    fn params(&self) -> Result<Params, String> {
        let present: [(&str, bool); 11] = [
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
        ];
        let (allowed, kind): (&[&str], &str) = match self.kind {
            ActionType::Strategy => (&["input", "input_norm", "functions", "scale"], "strategy"),
            ActionType::Pid => (&["input", "setpoint", "kp", "ki", "kd"], "pid"),
            ActionType::Boxes => (&["partition", "force", "genes"], "boxes"),
        };
        if let Some((key, _)) = present.iter().find(|(k, set)| *set && !allowed.contains(k)) {
            return Err(format!(
                "`{key}` does not apply to a {kind} action (its keys: {})",
                allowed.join(", ")
            ));
        }
        let need =
            |v: Option<GeneSpec>, key: &str| v.ok_or(format!("a {kind} action needs `{key}`"));
        let input = || {
            self.input
                .clone()
                .ok_or(format!("a {kind} action needs `input`"))
        };
        Ok(match self.kind {
            ActionType::Strategy => {
                let input_norm = self.input_norm.unwrap_or(1.0);
                if !(input_norm.is_finite() && input_norm > 0.0) {
                    return Err(format!(
                        "input_norm must be a positive number, found {input_norm}"
                    ));
                }
                let functions = if self.functions.is_empty() {
                    StrategyFn::ALL.to_vec()
                } else {
                    self.functions.clone()
                };
                Params::Strategy {
                    input: input()?,
                    input_norm,
                    functions,
                    scale: need(self.scale, "scale")?,
                }
            }
            ActionType::Pid => Params::Pid {
                input: input()?,
                setpoint: self.setpoint.unwrap_or(0.0),
                kp: need(self.kp, "kp")?,
                ki: need(self.ki, "ki")?,
                kd: need(self.kd, "kd")?,
            },
            ActionType::Boxes => {
                let force = self.force.ok_or("a boxes action needs `force`")?;
                if !(force.is_finite() && force > 0.0) {
                    return Err(format!("force must be a positive number, found {force}"));
                }
                Params::Boxes {
                    partition: self.partition.unwrap_or_default(),
                    force,
                    genes: self.genes.unwrap_or(GeneSpec::range(0.0, 1.0)),
                }
            }
        })
    }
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
    pub actions: Vec<ActionSpec>,
    #[serde(default)]
    pub vectors: Vec<VectorSpec>,
}

/// A layout compiled against its scene: the genome schema, and the way back from a genome to a network.
#[derive(Debug, Clone)]
pub struct Layout {
    spec: NetworkSpec,
    params: Vec<Params>,
    genes: Vec<GeneDef>,
}

/// Walks the layout in a fixed order, asking `value` for each parameter; the same walk builds
/// the gene list and decodes a genome, so the two can never disagree.
fn walk(layout: &Layout, value: &mut dyn FnMut(String, &GeneSpec, GeneKind) -> f64) -> Network {
    let spec = &layout.spec;
    let mut actions = Vec::with_capacity(spec.actions.len());
    for (a, params) in spec.actions.iter().zip(&layout.params) {
        let n = &a.name;
        let kind = match params {
            Params::Strategy {
                input,
                input_norm,
                functions,
                scale,
            } => {
                let function_gene = if functions.len() == 1 {
                    GeneSpec::Fixed(0.0)
                } else {
                    GeneSpec::range(0.0, functions.len() as f64)
                };
                let f = value(
                    format!("{n}.function"),
                    &function_gene,
                    GeneKind::Discrete(functions.len()),
                );
                ActionKind::Strategy {
                    input: input.clone(),
                    input_norm: *input_norm,
                    function: functions[f as usize],
                    scale: value(format!("{n}.scale"), scale, GeneKind::Real),
                }
            }
            Params::Pid {
                input,
                setpoint,
                kp,
                ki,
                kd,
            } => ActionKind::Pid {
                input: input.clone(),
                setpoint: *setpoint,
                kp: value(format!("{n}.kp"), kp, GeneKind::Real),
                ki: value(format!("{n}.ki"), ki, GeneKind::Real),
                kd: value(format!("{n}.kd"), kd, GeneKind::Real),
            },
            Params::Boxes {
                partition,
                force,
                genes,
            } => {
                let right = (0..partition.boxes())
                    .map(|i| value(format!("{n}.box{i}"), genes, GeneKind::Real) >= 0.5)
                    .collect();
                ActionKind::Boxes {
                    partition: *partition,
                    force: *force,
                    right,
                }
            }
        };
        let priority = value(format!("{n}.priority"), &a.priority, GeneKind::Real);
        let duration = a
            .duration
            .as_ref()
            .map(|d| value(format!("{n}.duration"), d, GeneKind::Real));
        actions.push(Action {
            name: n.clone(),
            channel: a.channel.clone(),
            priority,
            duration,
            kind,
        });
    }
    let mut vectors = Vec::new();
    for v in &spec.vectors {
        let label = format!("{}->{}", v.from, v.to);
        let signed = value(format!("{label}.value"), &v.value, GeneKind::Real);
        let active = value(format!("{label}.active"), &v.active, GeneKind::Real) >= 0.5;
        if !active {
            continue;
        }
        let (source, target) = if signed >= 0.0 {
            (v.from.clone(), v.to.clone())
        } else {
            (v.to.clone(), v.from.clone())
        };
        vectors.push(Vector {
            source,
            target,
            magnitude: signed.abs(),
        });
    }
    Network {
        force_scale: spec.force_scale,
        time_unit: spec.time_unit,
        actions,
        vectors,
    }
}

impl Layout {
    /// Checks the layout against the scene's sensors and channels and derives the genome schema.
    pub fn new(
        spec: NetworkSpec,
        sensors: &[&str],
        channels: &[&str],
    ) -> Result<Self, LayoutError> {
        let mut names: Vec<&str> = vec![ROOT];
        let mut params = Vec::with_capacity(spec.actions.len());
        for a in &spec.actions {
            let name = a.name.as_str();
            if name == ROOT {
                return Err(LayoutError::ReservedName(name.to_string()));
            }
            if names.contains(&name) {
                return Err(LayoutError::DuplicateNode(name.to_string()));
            }
            names.push(name);
            let p = a.params().map_err(|reason| LayoutError::BadAction {
                action: name.to_string(),
                reason,
            })?;
            if let Params::Strategy { input, .. } | Params::Pid { input, .. } = &p {
                if !sensors.contains(&input.as_str()) {
                    return Err(LayoutError::UnknownSensor {
                        action: name.to_string(),
                        sensor: input.clone(),
                        known: sensors.join(", "),
                    });
                }
            }
            if !channels.contains(&a.channel.as_str()) {
                return Err(LayoutError::UnknownChannel {
                    action: name.to_string(),
                    channel: a.channel.clone(),
                    known: channels.join(", "),
                });
            }
            params.push(p);
        }
        for (index, v) in spec.vectors.iter().enumerate() {
            for end in [&v.from, &v.to] {
                if !names.contains(&end.as_str()) {
                    return Err(LayoutError::UnknownNode {
                        index,
                        name: end.clone(),
                        known: names.join(", "),
                    });
                }
            }
        }
        let mut layout = Self {
            spec,
            params,
            genes: Vec::new(),
        };
        let mut genes = Vec::new();
        walk(&layout, &mut |name, g, kind| match *g {
            GeneSpec::Fixed(v) => v,
            GeneSpec::Evolved { init, feasible } => {
                genes.push(GeneDef {
                    name,
                    init,
                    feasible,
                    kind,
                });
                init.lo
            }
        });
        layout.genes = genes;
        Ok(layout)
    }

    /// The evolvable genes, in genome order.
    pub fn genes(&self) -> &[GeneDef] {
        &self.genes
    }

    pub fn spec(&self) -> &NetworkSpec {
        &self.spec
    }

    /// Checks that a genome fits this layout: right length, every gene finite.
    pub fn check(&self, genome: &[f64]) -> Result<(), LayoutError> {
        if genome.len() != self.genes.len() {
            return Err(LayoutError::GenomeLength {
                expected: self.genes.len(),
                found: genome.len(),
            });
        }
        if let Some((index, &value)) = genome.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(LayoutError::NotFinite {
                index,
                name: self.genes[index].name.clone(),
                value,
            });
        }
        Ok(())
    }

    /// The network a genome stands for.
    pub fn decode(&self, genome: &[f64]) -> Result<Network, LayoutError> {
        self.check(genome)?;
        let mut next = 0;
        Ok(walk(self, &mut |_, g, kind| match *g {
            GeneSpec::Fixed(v) => v,
            GeneSpec::Evolved { .. } => {
                let x = genome[next];
                next += 1;
                kind.decode(x)
            }
        }))
    }

    /// A human-readable listing of the layout: nodes, vectors, and every gene with its intervals,
    /// ending with `genes: N`.
    pub fn describe(&self) -> String {
        let mut out = String::new();
        let _ = writeln!(
            out,
            "nodes: {} (root + {} actions)",
            self.spec.actions.len() + 1,
            self.spec.actions.len()
        );
        for (a, p) in self.spec.actions.iter().zip(&self.params) {
            let kind = match p {
                Params::Strategy { input, .. } => format!("strategy on {input}"),
                Params::Pid { input, .. } => format!("pid on {input}"),
                Params::Boxes { partition, .. } => format!("boxes ({} boxes)", partition.boxes()),
            };
            let _ = writeln!(out, "  action {:<12} {kind} -> {}", a.name, a.channel);
        }
        for v in &self.spec.vectors {
            let _ = writeln!(out, "  vector {} -> {}", v.from, v.to);
        }
        let _ = writeln!(out, "{:<28} {:>24} {:>24}", "gene", "init", "feasible");
        for g in &self.genes {
            let kind = match g.kind {
                GeneKind::Real => String::new(),
                GeneKind::Discrete(n) => format!("  (one of {n})"),
            };
            let _ = writeln!(
                out,
                "{:<28} {:>24} {:>24}{kind}",
                g.name,
                format!("[{}, {}]", g.init.lo, g.init.hi),
                format!("[{}, {}]", g.feasible.lo, g.feasible.hi)
            );
        }
        let _ = write!(out, "genes: {}", self.genes.len());
        out
    }
}
