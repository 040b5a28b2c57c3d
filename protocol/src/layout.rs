//! A `[network]` table compiled against its scene's sensors and channels: the checks, the genome
//! schema it implies (every evolvable gene with its intervals), which nodes and genes a set of
//! active subnetworks runs, and decoding a genome into a [`Network`].

use crate::gene::{GeneDef, GeneKind, GeneSpec};
use crate::network::{
    Action, ActionKind, BoxPartition, ChannelKind, Network, Reset, StrategyFn, Subnetwork, Vector,
    ROOT,
};
use crate::network_spec::{
    default_priority, ActionSpec, ActionType, DirectCommand, MirrorSpec, NetworkSpec, VectorSpec,
};
use crate::unguided;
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
    #[error("vector {index} ({from} -> {to}): {reason}")]
    BadVector {
        index: usize,
        from: String,
        to: String,
        reason: String,
    },
    #[error(
        "`{node}` names subnetwork `{name}`, which the layout does not have (subnetworks: {known})"
    )]
    UnknownSubnetwork {
        node: String,
        name: String,
        known: String,
    },
    #[error("subnetwork `{0}` is nested in itself (its parents form a cycle)")]
    NestingCycle(String),
    #[error("reset `{reset}` restarts `{restart}`, which is neither the root nor a subnetwork (subnetworks: {known})")]
    BadRestart {
        reset: String,
        restart: String,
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
    #[error(
        "action `{action}` mirrors `{twin}`, which the layout does not have (actions: {known})"
    )]
    UnknownTwin {
        action: String,
        twin: String,
        known: String,
    },
    #[error("action `{action}` mirrors `{twin}`, which is itself a mirror (of `{of}`); mirror `{of}` instead")]
    MirrorOfMirror {
        action: String,
        twin: String,
        of: String,
    },
    #[error("action `{action}` mirrors `{twin}`, a boxes action; boxes actions cannot be mirrored (their genes choose left or right per box, there is no sign to flip)")]
    MirrorOfBoxes { action: String, twin: String },
    #[error("action `{action}` is a {kind} action but mirrors `{twin}`, a {twin_kind} action; a mirror has its twin's type")]
    MirrorType {
        action: String,
        kind: &'static str,
        twin: String,
        twin_kind: &'static str,
    },
    #[error("action `{action}`: a mirror's sign must be 1 or -1, found {sign}")]
    MirrorSign { action: String, sign: f64 },
    #[error("network.unguided: {0}")]
    BadUnguided(String),
    #[error("a genome of {found} genes does not fit this layout of {expected}")]
    GenomeLength { expected: usize, found: usize },
    #[error("phase {phase} is not a phase of this job (it has {count})")]
    UnknownPhase { phase: usize, count: usize },
    #[error("gene {index} (`{name}`) is {value}, which is not a finite number")]
    NotFinite {
        index: usize,
        name: String,
        value: f64,
    },
}

impl LayoutError {
    /// `action` drives `channel`, which is none of the scene's `channels`.
    pub fn unknown_channel(action: &str, channel: &str, channels: &[(&str, ChannelKind)]) -> Self {
        let known: Vec<&str> = channels.iter().map(|(c, _)| *c).collect();
        LayoutError::UnknownChannel {
            action: action.to_string(),
            channel: channel.to_string(),
            known: known.join(", "),
        }
    }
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
    Hold {
        target: GeneSpec,
        max_torque: GeneSpec,
        urgency: GeneSpec,
    },
    Free {
        urgency: GeneSpec,
    },
    /// A mirror: no genes; its twin's decoded parameters.
    Mirror(Mirror),
}

/// A checked mirror: its twin's index among the layout's actions, the sign, and its own input
/// (strategy, pid; `None`: the twin's).
#[derive(Debug, Clone, PartialEq)]
struct Mirror {
    twin: usize,
    sign: f64,
    input: Option<String>,
}

/// The typed parameters, or which key is missing or does not belong to this type.
fn params_of(a: &ActionSpec) -> Result<Params, String> {
    let present = a.present();
    let command = a.command.unwrap_or_default();
    let (allowed, kind): (&[&str], &str) = match (a.kind, command) {
        (ActionType::Strategy, _) => (
            &["input", "input_norm", "functions", "scale", "duration"],
            "strategy",
        ),
        (ActionType::Pid, _) => (&["input", "setpoint", "kp", "ki", "kd", "duration"], "pid"),
        (ActionType::Boxes, _) => (&["partition", "force", "genes", "duration"], "boxes"),
        (ActionType::Direct, DirectCommand::Hold) => (
            &["command", "target", "max_torque", "urgency"],
            "direct hold",
        ),
        (ActionType::Direct, DirectCommand::Free) => (&["command", "urgency"], "direct free"),
    };
    let misplaced = |(k, set): &&(&str, bool)| *set && *k != "priority" && !allowed.contains(k);
    if let Some((key, _)) = present.iter().find(misplaced) {
        return Err(format!(
            "`{key}` does not apply to a {kind} action (its keys: {})",
            allowed.join(", ")
        ));
    }
    let need = |v: Option<GeneSpec>, key: &str| v.ok_or(format!("a {kind} action needs `{key}`"));
    let input = || {
        a.input
            .clone()
            .ok_or(format!("a {kind} action needs `input`"))
    };
    Ok(match a.kind {
        ActionType::Strategy => {
            let input_norm = a.input_norm.unwrap_or(1.0);
            if !(input_norm.is_finite() && input_norm > 0.0) {
                return Err(format!(
                    "input_norm must be a positive number, found {input_norm}"
                ));
            }
            let functions = if a.functions.is_empty() {
                StrategyFn::ALL.to_vec()
            } else {
                a.functions.clone()
            };
            Params::Strategy {
                input: input()?,
                input_norm,
                functions,
                scale: need(a.scale, "scale")?,
            }
        }
        ActionType::Pid => Params::Pid {
            input: input()?,
            setpoint: a.setpoint.unwrap_or(0.0),
            kp: need(a.kp, "kp")?,
            ki: need(a.ki, "ki")?,
            kd: need(a.kd, "kd")?,
        },
        ActionType::Boxes => {
            let force = a.force.ok_or("a boxes action needs `force`")?;
            if !(force.is_finite() && force > 0.0) {
                return Err(format!("force must be a positive number, found {force}"));
            }
            Params::Boxes {
                partition: a.partition.unwrap_or_default(),
                force,
                genes: a.genes.unwrap_or(GeneSpec::range(0.0, 1.0)),
            }
        }
        ActionType::Direct => match command {
            DirectCommand::Hold => Params::Hold {
                target: need(a.target, "target")?,
                max_torque: need(a.max_torque, "max_torque")?,
                urgency: need(a.urgency, "urgency")?,
            },
            DirectCommand::Free => Params::Free {
                urgency: a.urgency.unwrap_or(GeneSpec::Fixed(0.0)),
            },
        },
    })
}

/// A mirror's keys: anything beyond name, type, channel, subnetwork, mirror and (strategy,
/// pid) input is refused, since a mirror takes its twin's parameters.
fn check_mirror_keys(a: &ActionSpec) -> Result<(), String> {
    let own: &[&str] = match a.kind {
        ActionType::Strategy | ActionType::Pid => &["input"],
        ActionType::Boxes | ActionType::Direct => &[],
    };
    let present = a.present();
    if let Some((key, _)) = present.iter().find(|(k, set)| *set && !own.contains(k)) {
        let mut keys = vec!["name", "type", "channel", "subnetwork"];
        keys.extend(own);
        keys.push("mirror");
        return Err(format!(
            "`{key}` does not apply to a mirror: a mirror takes its twin's parameters (its keys: {})",
            keys.join(", ")
        ));
    }
    Ok(())
}

/// Checks mirror `actions[index]` against its twin and the rules of a mirror (§6.5).
fn resolve_mirror(
    actions: &[ActionSpec],
    index: usize,
    m: &MirrorSpec,
) -> Result<Mirror, LayoutError> {
    let a = &actions[index];
    let action = a.name.clone();
    check_mirror_keys(a).map_err(|reason| LayoutError::BadAction {
        action: action.clone(),
        reason,
    })?;
    if m.sign != 1.0 && m.sign != -1.0 {
        return Err(LayoutError::MirrorSign {
            action,
            sign: m.sign,
        });
    }
    let Some(twin) = actions.iter().position(|t| t.name == m.of) else {
        let known: Vec<&str> = actions.iter().map(|t| t.name.as_str()).collect();
        return Err(LayoutError::UnknownTwin {
            action,
            twin: m.of.clone(),
            known: known.join(", "),
        });
    };
    let t = &actions[twin];
    if let Some(of) = &t.mirror {
        return Err(LayoutError::MirrorOfMirror {
            action,
            twin: t.name.clone(),
            of: of.of.clone(),
        });
    }
    if t.kind == ActionType::Boxes {
        return Err(LayoutError::MirrorOfBoxes {
            action,
            twin: t.name.clone(),
        });
    }
    if t.kind != a.kind {
        return Err(LayoutError::MirrorType {
            action,
            kind: a.kind.name(),
            twin: t.name.clone(),
            twin_kind: t.kind.name(),
        });
    }
    Ok(Mirror {
        twin,
        sign: m.sign,
        input: a.input.clone(),
    })
}

impl Mirror {
    /// The mirror `spec` of the decoded `twin`: the twin's parameters with the sign on hold
    /// target, strategy scale and PID gains, the twin's priority and duration, its own name,
    /// channel, subnetwork and (if given) input.
    fn reflect(&self, twin: &Action, spec: &ActionSpec) -> Action {
        let s = self.sign;
        let input = |twins: String| self.input.clone().unwrap_or(twins);
        let kind = match twin.kind.clone() {
            ActionKind::Hold {
                target,
                max_torque,
                urgency,
            } => ActionKind::Hold {
                target: s * target,
                max_torque,
                urgency,
            },
            ActionKind::Strategy {
                input: i,
                input_norm,
                function,
                scale,
            } => ActionKind::Strategy {
                input: input(i),
                input_norm,
                function,
                scale: s * scale,
            },
            ActionKind::Pid {
                input: i,
                setpoint,
                kp,
                ki,
                kd,
            } => ActionKind::Pid {
                input: input(i),
                setpoint,
                kp: s * kp,
                ki: s * ki,
                kd: s * kd,
            },
            other @ (ActionKind::Free { .. } | ActionKind::Boxes { .. }) => other,
        };
        Action {
            name: spec.name.clone(),
            channel: spec.channel.clone(),
            priority: twin.priority,
            duration: twin.duration,
            subnetwork: spec.subnetwork.clone(),
            kind,
        }
    }
}

/// A layout compiled against its scene: the genome schema, and the way back from a genome to a network.
#[derive(Debug, Clone)]
pub struct Layout {
    /// The explicit layout (an unguided one expanded).
    spec: NetworkSpec,
    params: Vec<Params>,
    genes: Vec<GeneDef>,
    /// What each gene of `genes` belongs to.
    owners: Vec<GeneOwner>,
}

/// What a gene belongs to: a node (a relay or an action), or a vector between two nodes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum GeneOwner {
    Node(String),
    Vector { from: String, to: String },
}

/// Asks for one parameter: its owner, gene name, spec and kind; returns its value.
type Value<'a> = dyn FnMut(&GeneOwner, String, &GeneSpec, GeneKind) -> f64 + 'a;

/// Walks the layout in a fixed order (subnetworks, actions, vectors), asking `value` for each
/// parameter; the same walk builds the gene list and decodes a genome, so the two can never
/// disagree. Mirrors ask for nothing: they are resolved from their decoded twins at the end.
fn walk(layout: &Layout, value: &mut Value) -> Network {
    let spec = &layout.spec;
    let subnetworks = spec
        .subnetworks
        .iter()
        .map(|s| Subnetwork {
            name: s.name.clone(),
            priority: value(
                &GeneOwner::Node(s.name.clone()),
                format!("{}.priority", s.name),
                &s.priority,
                GeneKind::Real,
            ),
            parent: s.parent.clone(),
        })
        .collect();
    let mut actions: Vec<Option<Action>> = spec
        .actions
        .iter()
        .zip(&layout.params)
        .map(|(a, params)| walk_action(a, params, value))
        .collect();
    for (i, params) in layout.params.iter().enumerate() {
        if let Params::Mirror(m) = params {
            let mirrored = actions[m.twin]
                .as_ref()
                .map(|twin| m.reflect(twin, &spec.actions[i]));
            actions[i] = mirrored;
        }
    }
    let resets = spec
        .resets
        .iter()
        .map(|r| Reset {
            name: r.name.clone(),
            restart: r.restart.clone(),
        })
        .collect();
    Network {
        force_scale: spec.force_scale,
        time_unit: spec.time_unit,
        subnetworks,
        actions: actions.into_iter().flatten().collect(),
        resets,
        vectors: walk_vectors(&spec.vectors, value),
    }
}

/// One action's parameters: its type's, then priority and duration. `None` for a mirror.
fn walk_action(a: &ActionSpec, params: &Params, value: &mut Value) -> Option<Action> {
    let n = &a.name;
    let owner = GeneOwner::Node(n.clone());
    let kind = walk_kind(n, &owner, params, value)?;
    let priority = a.priority.unwrap_or_else(default_priority);
    let priority = value(&owner, format!("{n}.priority"), &priority, GeneKind::Real);
    let duration = a
        .duration
        .as_ref()
        .map(|d| value(&owner, format!("{n}.duration"), d, GeneKind::Real));
    Some(Action {
        name: n.clone(),
        channel: a.channel.clone(),
        priority,
        duration,
        subnetwork: a.subnetwork.clone(),
        kind,
    })
}

/// The parameters of action `n`'s type. `None` for a mirror.
fn walk_kind(n: &str, owner: &GeneOwner, params: &Params, value: &mut Value) -> Option<ActionKind> {
    let mut real = |key: &str, g: &GeneSpec| value(owner, format!("{n}.{key}"), g, GeneKind::Real);
    Some(match params {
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
                owner,
                format!("{n}.function"),
                &function_gene,
                GeneKind::Discrete(functions.len()),
            );
            ActionKind::Strategy {
                input: input.clone(),
                input_norm: *input_norm,
                function: functions[f as usize],
                scale: value(owner, format!("{n}.scale"), scale, GeneKind::Real),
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
            kp: real("kp", kp),
            ki: real("ki", ki),
            kd: real("kd", kd),
        },
        Params::Boxes {
            partition,
            force,
            genes,
        } => ActionKind::Boxes {
            partition: *partition,
            force: *force,
            right: (0..partition.boxes())
                .map(|i| real(&format!("box{i}"), genes) >= 0.5)
                .collect(),
        },
        Params::Hold {
            target,
            max_torque,
            urgency,
        } => ActionKind::Hold {
            target: real("target", target),
            max_torque: real("max_torque", max_torque),
            urgency: real("urgency", urgency),
        },
        Params::Free { urgency } => ActionKind::Free {
            urgency: real("urgency", urgency),
        },
        Params::Mirror(_) => return None,
    })
}

/// Every vector's value and activation; the active ones with their sign resolved.
fn walk_vectors(specs: &[VectorSpec], value: &mut Value) -> Vec<Vector> {
    let mut vectors = Vec::new();
    for v in specs {
        let label = format!("{}->{}", v.from, v.to);
        let owner = GeneOwner::Vector {
            from: v.from.clone(),
            to: v.to.clone(),
        };
        let signed = value(&owner, format!("{label}.value"), &v.value, GeneKind::Real);
        let active = value(&owner, format!("{label}.active"), &v.active, GeneKind::Real) >= 0.5;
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
    vectors
}

/// Checks the node names, the nesting of subnetworks, the resets and the vectors' ends.
fn check_structure(spec: &NetworkSpec) -> Result<(), LayoutError> {
    let names = check_names(spec)?;
    check_nesting(spec)?;
    check_vectors(spec, &names)
}

/// Every node's name is unique and none is the root's; returns them, the root first.
fn check_names(spec: &NetworkSpec) -> Result<Vec<&str>, LayoutError> {
    let mut names: Vec<&str> = vec![ROOT];
    let all = spec
        .subnetworks
        .iter()
        .map(|s| &s.name)
        .chain(spec.actions.iter().map(|a| &a.name))
        .chain(spec.resets.iter().map(|r| &r.name));
    for name in all {
        if name == ROOT {
            return Err(LayoutError::ReservedName(name.clone()));
        }
        if names.contains(&name.as_str()) {
            return Err(LayoutError::DuplicateNode(name.clone()));
        }
        names.push(name);
    }
    Ok(names)
}

/// Subnetworks and actions name known parents, the nesting has no cycle, resets restart the
/// root or a subnetwork.
fn check_nesting(spec: &NetworkSpec) -> Result<(), LayoutError> {
    let subnetworks: Vec<&str> = spec.subnetworks.iter().map(|s| s.name.as_str()).collect();
    let known_subnetworks = || subnetworks.join(", ");
    let memberships = spec
        .subnetworks
        .iter()
        .map(|s| (&s.name, &s.parent))
        .chain(spec.actions.iter().map(|a| (&a.name, &a.subnetwork)));
    for (node, parent) in memberships {
        if let Some(p) = parent {
            if !subnetworks.contains(&p.as_str()) {
                return Err(LayoutError::UnknownSubnetwork {
                    node: node.clone(),
                    name: p.clone(),
                    known: known_subnetworks(),
                });
            }
        }
    }
    for s in &spec.subnetworks {
        let mut at = s;
        for _ in 0..=spec.subnetworks.len() {
            match &at.parent {
                None => break,
                Some(p) => at = spec.subnetworks.iter().find(|x| &x.name == p).unwrap(),
            }
        }
        if at.parent.is_some() {
            return Err(LayoutError::NestingCycle(s.name.clone()));
        }
    }
    for r in &spec.resets {
        if r.restart != ROOT && !subnetworks.contains(&r.restart.as_str()) {
            return Err(LayoutError::BadRestart {
                reset: r.name.clone(),
                restart: r.restart.clone(),
                known: known_subnetworks(),
            });
        }
    }
    Ok(())
}

/// Every vector joins two different known nodes, never into the root or out of a reset.
fn check_vectors(spec: &NetworkSpec, names: &[&str]) -> Result<(), LayoutError> {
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
        let bad = |reason: &str| LayoutError::BadVector {
            index,
            from: v.from.clone(),
            to: v.to.clone(),
            reason: reason.to_string(),
        };
        if v.from == v.to {
            return Err(bad("a vector needs two different nodes"));
        }
        if v.to == ROOT {
            return Err(bad(
                "the root has no input vectors; write the vector from the root",
            ));
        }
        if spec.resets.iter().any(|r| r.name == v.from) {
            return Err(bad(
                "a reset has no output vectors (its output is `restart`); write the vector into the reset",
            ));
        }
    }
    Ok(())
}

/// Action `actions[index]`'s parameters, checked (a mirror against its twin), with its input
/// and channel checked against the scene's sensors and channels.
fn check_action(
    actions: &[ActionSpec],
    index: usize,
    sensors: &[&str],
    channels: &[(&str, ChannelKind)],
) -> Result<Params, LayoutError> {
    let a = &actions[index];
    let name = a.name.as_str();
    let p = match &a.mirror {
        Some(m) => Params::Mirror(resolve_mirror(actions, index, m)?),
        None => params_of(a).map_err(|reason| LayoutError::BadAction {
            action: name.to_string(),
            reason,
        })?,
    };
    let input = match &p {
        Params::Strategy { input, .. } | Params::Pid { input, .. } => Some(input),
        Params::Mirror(m) => m.input.as_ref(),
        _ => None,
    };
    if let Some(input) = input.filter(|i| !sensors.contains(&i.as_str())) {
        return Err(LayoutError::UnknownSensor {
            action: name.to_string(),
            sensor: input.clone(),
            known: sensors.join(", "),
        });
    }
    let Some(&(_, channel_kind)) = channels.iter().find(|(c, _)| *c == a.channel) else {
        return Err(LayoutError::unknown_channel(name, &a.channel, channels));
    };
    let needs = a.kind.channel_kind();
    if channel_kind != needs {
        return Err(LayoutError::BadAction {
            action: name.to_string(),
            reason: format!(
                "channel `{}` takes {}; a {} action needs {} channel",
                a.channel,
                kind_name(channel_kind),
                a.kind.name(),
                kind_name(needs)
            ),
        });
    }
    Ok(p)
}

impl Layout {
    /// Checks the layout against the scene's sensors and channels (with their kinds) and
    /// derives the genome schema. An unguided layout is expanded first.
    pub fn new(
        spec: NetworkSpec,
        sensors: &[&str],
        channels: &[(&str, ChannelKind)],
    ) -> Result<Self, LayoutError> {
        let spec = match &spec.unguided {
            Some(u) => unguided::expand(&spec, u).map_err(LayoutError::BadUnguided)?,
            None => spec,
        };
        check_structure(&spec)?;
        let params = (0..spec.actions.len())
            .map(|i| check_action(&spec.actions, i, sensors, channels))
            .collect::<Result<Vec<_>, _>>()?;
        let mut layout = Self {
            spec,
            params,
            genes: Vec::new(),
            owners: Vec::new(),
        };
        let (mut genes, mut owners) = (Vec::new(), Vec::new());
        walk(&layout, &mut |owner, name, g, kind| match *g {
            GeneSpec::Fixed(v) => v,
            GeneSpec::Evolved { init, feasible } => {
                genes.push(GeneDef {
                    name,
                    init,
                    feasible,
                    kind,
                });
                owners.push(owner.clone());
                init.lo
            }
        });
        layout.genes = genes;
        layout.owners = owners;
        Ok(layout)
    }

    /// The evolvable genes, in genome order.
    pub fn genes(&self) -> &[GeneDef] {
        &self.genes
    }

    /// What gene `index` (genome order) belongs to.
    pub fn gene_owner(&self, index: usize) -> &GeneOwner {
        &self.owners[index]
    }

    /// The explicit layout: an unguided one as generated.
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
        Ok(walk(self, &mut |_, _, g, kind| match *g {
            GeneSpec::Fixed(v) => v,
            GeneSpec::Evolved { .. } => {
                let x = genome[next];
                next += 1;
                kind.decode(x)
            }
        }))
    }

    /// The subnetwork a node is counted in: an action's own, a relay's own (it heads it).
    fn home(&self, node: &str) -> Option<&str> {
        let spec = &self.spec;
        if let Some(s) = spec.subnetworks.iter().find(|s| s.name == node) {
            return Some(&s.name);
        }
        spec.actions
            .iter()
            .find(|a| a.name == node)
            .and_then(|a| a.subnetwork.as_deref())
    }

    /// Action `index`'s type as `describe` lists it; a mirror's is its twin's, on its own input.
    fn kind_text(&self, index: usize) -> String {
        match &self.params[index] {
            Params::Strategy { input, .. } => format!("strategy on {input}"),
            Params::Pid { input, .. } => format!("pid on {input}"),
            Params::Boxes { partition, .. } => format!("boxes ({} boxes)", partition.boxes()),
            Params::Hold { .. } => "hold".to_string(),
            Params::Free { .. } => "free".to_string(),
            Params::Mirror(m) => match (&self.params[m.twin], &m.input) {
                (Params::Strategy { .. }, Some(input)) => format!("strategy on {input}"),
                (Params::Pid { .. }, Some(input)) => format!("pid on {input}"),
                _ => self.kind_text(m.twin),
            },
        }
    }

    /// A human-readable listing of the layout: subnetworks, nodes, vectors, and every gene
    /// with its intervals, ending with `genes: N`.
    pub fn describe(&self) -> String {
        let spec = &self.spec;
        let mut out = String::new();
        let _ = writeln!(
            out,
            "nodes: {} (root + {} relays + {} actions + {} resets)",
            1 + spec.subnetworks.len() + spec.actions.len() + spec.resets.len(),
            spec.subnetworks.len(),
            spec.actions.len(),
            spec.resets.len()
        );
        let (inside, between) = self.describe_subnetworks(&mut out);
        for (i, a) in spec.actions.iter().enumerate() {
            let within = a
                .subnetwork
                .as_ref()
                .map_or(String::new(), |s| format!(" (in {s})"));
            let mirror = match &self.params[i] {
                Params::Mirror(m) => {
                    format!(", mirror of {}, sign {}", spec.actions[m.twin].name, m.sign)
                }
                _ => String::new(),
            };
            let _ = writeln!(
                out,
                "  action {:<12} {} -> {}{within}{mirror}",
                a.name,
                self.kind_text(i),
                a.channel
            );
        }
        for r in &spec.resets {
            let _ = writeln!(out, "  reset {} -> restarts {}", r.name, r.restart);
        }
        let _ = writeln!(
            out,
            "vectors: {} ({inside} inside subnetworks, {between} between subnetworks, {} with the root, a reset or the top level)",
            spec.vectors.len(),
            spec.vectors.len() - inside - between
        );
        for v in &spec.vectors {
            let _ = writeln!(out, "  vector {} -> {}", v.from, v.to);
        }
        self.describe_genes(&mut out);
        let _ = write!(out, "genes: {}", self.genes.len());
        out
    }

    /// `describe`'s line per subnetwork; returns how many vectors lie inside one subnetwork
    /// and how many between two.
    fn describe_subnetworks(&self, out: &mut String) -> (usize, usize) {
        let spec = &self.spec;
        let genes_of = |prefix: &str| {
            self.genes
                .iter()
                .filter(|g| g.name.starts_with(prefix))
                .count()
        };
        let (mut inside, mut between) = (0, 0);
        for v in &spec.vectors {
            match (self.home(&v.from), self.home(&v.to)) {
                (Some(a), Some(b)) if a == b => inside += 1,
                (Some(_), Some(_)) => between += 1,
                _ => {}
            }
        }
        for s in &spec.subnetworks {
            let n = &s.name;
            let actions: Vec<&ActionSpec> = spec
                .actions
                .iter()
                .filter(|a| a.subnetwork.as_deref() == Some(n))
                .collect();
            let inside: Vec<&VectorSpec> = spec
                .vectors
                .iter()
                .filter(|v| self.home(&v.from) == Some(n) && self.home(&v.to) == Some(n))
                .collect();
            let action_genes: usize = actions
                .iter()
                .map(|a| genes_of(&format!("{}.", a.name)))
                .sum();
            let vector_genes: usize = inside
                .iter()
                .map(|v| genes_of(&format!("{}->{}.", v.from, v.to)))
                .sum();
            let parent = s
                .parent
                .as_ref()
                .map_or(String::new(), |p| format!(" in {p}"));
            let _ = writeln!(
                out,
                "  subnetwork {n}{parent}: {} actions ({action_genes} genes), {} vectors inside ({vector_genes} genes), {} relay genes",
                actions.len(),
                inside.len(),
                genes_of(&format!("{n}.priority"))
            );
        }
        (inside, between)
    }

    /// `describe`'s gene table: every gene with its initialisation and feasible intervals.
    fn describe_genes(&self, out: &mut String) {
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
    }
}

impl Layout {
    /// Whether relay `relay` runs when the subnetworks `listed` are active: it and every relay
    /// enclosing it are listed.
    fn relay_active(&self, relay: &str, listed: &[String]) -> bool {
        let mut at = Some(relay);
        while let Some(name) = at {
            if !listed.iter().any(|l| l == name) {
                return false;
            }
            at = self
                .spec()
                .subnetworks
                .iter()
                .find(|s| s.name == name)
                .and_then(|s| s.parent.as_deref());
        }
        true
    }

    /// Whether `node` runs when the subnetworks `listed` are active (see the module doc).
    pub fn node_active(&self, node: &str, listed: &[String]) -> bool {
        let spec = self.spec();
        if node == ROOT {
            true
        } else if spec.subnetworks.iter().any(|s| s.name == node) {
            self.relay_active(node, listed)
        } else if let Some(a) = spec.actions.iter().find(|a| a.name == node) {
            a.subnetwork
                .as_deref()
                .is_none_or(|s| self.relay_active(s, listed))
        } else if let Some(r) = spec.resets.iter().find(|r| r.name == node) {
            r.restart == ROOT || self.relay_active(&r.restart, listed)
        } else {
            false
        }
    }

    /// For each gene (genome order), whether its node or vector is active when the subnetworks
    /// `listed` are.
    pub fn active_genes(&self, listed: &[String]) -> Vec<bool> {
        (0..self.genes().len())
            .map(|i| match self.gene_owner(i) {
                GeneOwner::Node(n) => self.node_active(n, listed),
                GeneOwner::Vector { from, to } => {
                    self.node_active(from, listed) && self.node_active(to, listed)
                }
            })
            .collect()
    }

    /// `network` without the nodes that are inactive when the subnetworks `listed` are, and
    /// without the vectors that touch them.
    pub fn prune(&self, mut network: Network, listed: &[String]) -> Network {
        let keep = |n: &str| self.node_active(n, listed);
        network.subnetworks.retain(|s| keep(&s.name));
        network.actions.retain(|a| keep(&a.name));
        network.resets.retain(|r| keep(&r.name));
        network
            .vectors
            .retain(|v| keep(&v.source) && keep(&v.target));
        network
    }
}

fn kind_name(kind: ChannelKind) -> &'static str {
    match kind {
        ChannelKind::Effort => "an effort",
        ChannelKind::Target => "a target",
    }
}
