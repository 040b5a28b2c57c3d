//! The trigger-network executor (§4.3, §4.4; docs/trigger-networks.md, "Execution rules"): when
//! each node starts, which actions run at a time, and what the running actions write to the
//! actuator channels each control step.
//!
//! Trigger times depend only on the network, never on the simulated state. They are resolved
//! per *epoch*: the first epoch begins when the root is triggered at t = 0, and each reset
//! begins a new one. Within an epoch:
//! - the epoch's entry node (the root, or the relay a reset restarts) starts at the epoch's time;
//! - a vector of magnitude m from a source started at t0 fires at t0 + m·t_a when the source
//!   has a duration t_a (an action's `duration`, a direct action's urgency; negative read as
//!   0), and at t0 + m·time_unit when it has none (root, relay); a continuous action (no
//!   duration) never ends: a vector with m < 1 fires at t0 + m·time_unit (the fraction of a
//!   nominal one-unit run), one with m ≥ 1 never fires;
//! - any other node starts when every vector into it has fired (the latest of them, fluent
//!   EX, eq. 4.3), except the vectors out of pruned nodes: a node that the root cannot reach
//!   along active vectors (and reset restarts) never runs and is removed with its vectors
//!   "without any impact on the behavior of the network" (§4.3.5), so nothing waits for it;
//!   vectors into the root and out of a reset do nothing (the root has no iVEC, a reset's one
//!   output is its restart);
//! - nodes on or behind a cycle the root reaches never start: resolution stops when a pass
//!   makes no progress (a cycle the root cannot reach is pruned).
//!
//! A reset that starts ends the epoch: every node's trigger state returns to "not triggered"
//! (running actions stop, PID memories clear; channel commands already given stand, as the
//! robot keeps its state) and its restart node begins the next epoch at the reset's time. If
//! several resets start, the earliest wins (ties: layout order). At most one reset fires per
//! control step; one that comes due again within the same step fires at the next step, so a
//! zero-time loop restarts once per step instead of hanging.
//!
//! An action is applied on the steps whose time t satisfies start ≤ t < start + t_a (to 1e-9 s;
//! continuous: every step from its start), and at least on the first step at or after its
//! start (so a zero-urgency `free` still commands its axis). Each step the running actions are
//! applied in ascending priority: by the priorities of their enclosing subnetworks from the top
//! level down, then by their own (ties: subnetworks before actions, then layout order). Effort
//! channels sum their contributions; on a target channel the last writer wins, and its command
//! stands after the action ends, until another action commands the axis.

use crate::boxes::box_index;
use protocol::network::ChannelKind;
use protocol::network::{Action, ActionKind, Network, NodeKind, StrategyFn, ROOT};
use std::cmp::Ordering;

/// Tolerance on trigger times, so a trigger at 0.5 s starts on the step at 15·(1/30) s.
const TIME_EPS: f64 = 1e-9;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum NetworkError {
    /// An unknown sensor or channel: the layout's own checks, for networks built without one.
    #[error(transparent)]
    Layout(#[from] protocol::LayoutError),
    #[error("action `{action}` drives channel `{channel}`, which takes {takes}; a {kind} action needs {needs} channel")]
    WrongChannel {
        action: String,
        channel: String,
        kind: &'static str,
        takes: &'static str,
        needs: &'static str,
    },
    #[error("a vector names node `{0}`, which the network does not have")]
    UnknownNode(String),
    #[error("`{node}` is in subnetwork `{subnetwork}`, which the network does not have or which is nested in itself")]
    BadSubnetwork { node: String, subnetwork: String },
    #[error("reset `{reset}` restarts `{restart}`, which is neither the root nor a relay")]
    BadRestart { reset: String, restart: String },
}

/// What one channel receives in one control step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Output {
    /// An effort channel: the sum of the running actions' contributions (0 when none runs).
    Effort(f64),
    /// A target channel (a joint axis): the command standing on it.
    Target(AxisCommand),
}

impl Output {
    /// The effort on an effort channel; 0 on a target channel.
    pub fn effort(&self) -> f64 {
        match self {
            Output::Effort(u) => *u,
            Output::Target(_) => 0.0,
        }
    }
}

/// The command standing on a joint axis (§4.4.1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AxisCommand {
    /// Released: only the joint's stops act. Every axis starts free.
    Free,
    /// Drive the axis to `angle` (rad) with at most `max_torque` (N·m), arriving `remaining`
    /// seconds from now; at 0, hold it there.
    Hold {
        angle: f64,
        max_torque: f64,
        remaining: f64,
    },
}

/// How a node's output vectors count time.
#[derive(Debug, Clone, Copy)]
enum Timing {
    /// Root, relay, reset: magnitudes in time units.
    Instant,
    /// An action with duration t_a.
    Timed(f64),
    /// An action that runs until the episode ends.
    Continuous,
}

/// The trigger structure: node 0 is the root, then the relays, the actions and the resets,
/// each in network order.
#[derive(Debug, Clone)]
struct Graph {
    timing: Vec<Timing>,
    /// Per node: (source node, magnitude) of each vector into it.
    inputs: Vec<Vec<(usize, f64)>>,
    time_unit: f64,
}

impl Graph {
    fn new(network: &Network) -> Result<Self, NetworkError> {
        let mut timing = vec![Timing::Instant; 1 + network.subnetworks.len()];
        timing.extend(network.actions.iter().map(|a| match a.time() {
            Some(d) => Timing::Timed(d),
            None => Timing::Continuous,
        }));
        timing.extend(network.resets.iter().map(|_| Timing::Instant));
        let mut inputs = vec![Vec::new(); timing.len()];
        let reachable = network.reachable();
        for v in &network.vectors {
            let source = node_index(network, &v.source)?;
            let target = node_index(network, &v.target)?;
            let from_reset = network.kind_of(&v.source) == Some(NodeKind::Reset);
            let pruned = !reachable.contains(&v.source.as_str());
            if target != 0 && !from_reset && !pruned {
                inputs[target].push((source, v.magnitude));
            }
        }
        Ok(Self {
            timing,
            inputs,
            time_unit: network.time_unit,
        })
    }

    /// When a vector of magnitude `m` from `source`, started at `t0`, fires, if ever.
    fn fire(&self, source: usize, t0: f64, m: f64) -> Option<f64> {
        match self.timing[source] {
            Timing::Instant => Some(t0 + m * self.time_unit),
            Timing::Timed(d) => Some(t0 + m * d),
            Timing::Continuous if m < 1.0 => Some(t0 + m * self.time_unit),
            Timing::Continuous => None,
        }
    }

    /// The start time of every node (`None`: never) in an epoch begun by triggering `entry` at `t`.
    fn epoch(&self, entry: usize, t: f64) -> Vec<Option<f64>> {
        let n = self.timing.len();
        // resolved[i]: Some(start) once known, where start None means "never".
        let mut resolved: Vec<Option<Option<f64>>> = vec![None; n];
        resolved[entry] = Some(Some(t));
        loop {
            let mut progress = false;
            for i in 0..n {
                if resolved[i].is_some() {
                    continue;
                }
                if self.inputs[i].is_empty() {
                    resolved[i] = Some(None);
                    progress = true;
                    continue;
                }
                let mut start = Some(f64::NEG_INFINITY);
                let mut ready = true;
                for &(source, m) in &self.inputs[i] {
                    let Some(t0) = resolved[source] else {
                        ready = false;
                        break;
                    };
                    let fired = t0.and_then(|t0| self.fire(source, t0, m));
                    start = match (start, fired) {
                        (Some(a), Some(b)) => Some(a.max(b)),
                        _ => None,
                    };
                }
                if ready {
                    resolved[i] = Some(start);
                    progress = true;
                }
            }
            if !progress {
                break;
            }
        }
        resolved.into_iter().map(Option::flatten).collect()
    }
}

/// The index of a node in [`Graph`] order.
fn node_index(network: &Network, name: &str) -> Result<usize, NetworkError> {
    let relays = network.subnetworks.len();
    let actions = network.actions.len();
    if name == ROOT {
        return Ok(0);
    }
    if let Some(i) = network.subnetworks.iter().position(|s| s.name == name) {
        return Ok(1 + i);
    }
    if let Some(i) = network.actions.iter().position(|a| a.name == name) {
        return Ok(1 + relays + i);
    }
    if let Some(i) = network.resets.iter().position(|r| r.name == name) {
        return Ok(1 + relays + actions + i);
    }
    Err(NetworkError::UnknownNode(name.to_string()))
}

/// Start time of every action in the first epoch (`None`: never starts), by the rules of the
/// module doc.
pub fn start_times(network: &Network) -> Result<Vec<Option<f64>>, NetworkError> {
    let starts = Graph::new(network)?.epoch(0, 0.0);
    let first = 1 + network.subnetworks.len();
    Ok(starts[first..first + network.actions.len()].to_vec())
}

/// The priority path of a node inside `subnetwork`: (priority, node index) of each enclosing
/// subnetwork from the top level down.
fn subnetwork_path(
    network: &Network,
    node: &str,
    subnetwork: Option<&str>,
) -> Result<Vec<(f64, usize)>, NetworkError> {
    let mut path = Vec::new();
    let mut at = subnetwork;
    while let Some(name) = at {
        let found = network.subnetworks.iter().position(|s| s.name == name);
        let (Some(i), true) = (found, path.len() < network.subnetworks.len()) else {
            return Err(NetworkError::BadSubnetwork {
                node: node.to_string(),
                subnetwork: name.to_string(),
            });
        };
        path.push((network.subnetworks[i].priority, 1 + i));
        at = network.subnetworks[i].parent.as_deref();
    }
    path.reverse();
    Ok(path)
}

/// Lexicographic order of priority paths: priority first, then node index.
fn path_order(a: &[(f64, usize)], b: &[(f64, usize)]) -> Ordering {
    for (x, y) in a.iter().zip(b) {
        let o = x.0.total_cmp(&y.0).then(x.1.cmp(&y.1));
        if o != Ordering::Equal {
            return o;
        }
    }
    a.len().cmp(&b.len())
}

/// What an action computes, with its sensors resolved to indices.
#[derive(Debug, Clone)]
enum Law {
    /// `gain · g(input / norm)`, gain = s · F.
    Strategy {
        input: usize,
        norm: f64,
        function: StrategyFn,
        gain: f64,
    },
    /// `kp·e + ki·∫e dt + kd·de/dt`; the integral includes the current step's e·dt; the
    /// derivative is (e − previous e)/dt, 0 on the action's first step.
    Pid {
        input: usize,
        setpoint: f64,
        kp: f64,
        ki: f64,
        kd: f64,
        integral: f64,
        previous: Option<f64>,
    },
    /// `±force` by the box of (x, ẋ, θ, θ̇).
    Boxes {
        state: [usize; 4],
        force: f64,
        right: Vec<bool>,
    },
    /// Direct joint control: a standing command on a target channel.
    Hold {
        angle: f64,
        max_torque: f64,
        urgency: f64,
    },
    Free,
}

impl Law {
    /// The contribution of an effort law.
    fn output(&mut self, sensors: &[f64], dt: f64) -> f64 {
        match self {
            Law::Strategy {
                input,
                norm,
                function,
                gain,
            } => *gain * function.apply(sensors[*input] / *norm),
            Law::Pid {
                input,
                setpoint,
                kp,
                ki,
                kd,
                integral,
                previous,
            } => {
                let e = sensors[*input] - *setpoint;
                *integral += e * dt;
                let de = previous.map_or(0.0, |p| (e - p) / dt);
                *previous = Some(e);
                *kp * e + *ki * *integral + *kd * de
            }
            Law::Boxes {
                state: [x, v, t, w],
                force,
                right,
            } => {
                let b = box_index(sensors[*x], sensors[*v], sensors[*t], sensors[*w]);
                if right.get(b).copied().unwrap_or(false) {
                    *force
                } else {
                    -*force
                }
            }
            Law::Hold { .. } | Law::Free => 0.0,
        }
    }

    /// Forgets what the law remembers: it starts afresh when its node is triggered again.
    fn restart(&mut self) {
        if let Law::Pid {
            integral, previous, ..
        } = self
        {
            *integral = 0.0;
            *previous = None;
        }
    }
}

/// One action as the executor runs it.
#[derive(Debug, Clone)]
struct Run {
    node: usize,
    /// t_a; `None`: continuous.
    time: Option<f64>,
    channel: usize,
    law: Law,
    /// Applied at least once in this epoch.
    applied: bool,
}

/// A standing command, with the time its approach ends.
#[derive(Debug, Clone, Copy)]
enum Standing {
    Free,
    Hold {
        angle: f64,
        max_torque: f64,
        deadline: f64,
    },
}

/// Runs one decoded network over an episode.
#[derive(Debug, Clone)]
pub struct Executor {
    graph: Graph,
    /// Node index of the first reset.
    first_reset: usize,
    /// Per reset: the node its restart triggers.
    restarts: Vec<usize>,
    /// Start of every node in the current epoch.
    starts: Vec<Option<f64>>,
    /// The reset that ends the current epoch, if any starts: (time, reset node).
    reset_due: Option<(f64, usize)>,
    /// Time of the previous step.
    previous_step: Option<f64>,
    /// Actions in application order (ascending priority).
    runs: Vec<Run>,
    kinds: Vec<ChannelKind>,
    standing: Vec<Standing>,
    /// Per channel, this step's effort sum.
    effort: Vec<f64>,
    /// Per channel: an effort channel a running action contributed to this step.
    driven: Vec<bool>,
    out: Vec<Output>,
}

impl Executor {
    /// Resolves the network against a scene's sensors and channels, and its first epoch.
    pub fn new(
        network: &Network,
        sensors: &[&str],
        channels: &[(&str, ChannelKind)],
    ) -> Result<Self, NetworkError> {
        let graph = Graph::new(network)?;
        let first_action = 1 + network.subnetworks.len();
        let first_reset = first_action + network.actions.len();
        let restarts = restarts_of(network, first_action)?;
        let runs = application_order(network, first_action)?
            .into_iter()
            .map(|i| run_of(network, i, first_action + i, sensors, channels))
            .collect::<Result<Vec<_>, _>>()?;
        let kinds: Vec<ChannelKind> = channels.iter().map(|(_, k)| *k).collect();
        let mut executor = Self {
            graph,
            first_reset,
            restarts,
            starts: Vec::new(),
            reset_due: None,
            previous_step: None,
            runs,
            out: kinds.iter().map(|_| Output::Effort(0.0)).collect(),
            standing: vec![Standing::Free; kinds.len()],
            effort: vec![0.0; kinds.len()],
            driven: vec![false; kinds.len()],
            kinds,
        };
        executor.begin(0, 0.0);
        Ok(executor)
    }

    /// Starts an epoch: every trigger state cleared, `entry` triggered at `t`.
    fn begin(&mut self, entry: usize, t: f64) {
        self.starts = self.graph.epoch(entry, t);
        self.reset_due = None;
        for (r, start) in self.starts[self.first_reset..].iter().enumerate() {
            if let Some(s) = *start {
                if self.reset_due.is_none_or(|(due, _)| s < due) {
                    self.reset_due = Some((s, self.first_reset + r));
                }
            }
        }
        for run in &mut self.runs {
            run.applied = false;
            run.law.restart();
        }
    }

    /// The outputs on every channel (in the scene's channel order) at time `t`, from the
    /// sensors (in the scene's sensor order); `dt` is the control step. Steps must come in
    /// increasing time.
    pub fn step(&mut self, t: f64, dt: f64, sensors: &[f64]) -> &[Output] {
        if let Some((due, reset)) = self.reset_due.filter(|(due, _)| *due <= t + TIME_EPS) {
            let deferred = self.previous_step.is_some_and(|p| due <= p + TIME_EPS);
            let entry = self.restarts[reset - self.first_reset];
            self.begin(entry, if deferred { t } else { due });
        }
        self.previous_step = Some(t);
        self.effort.fill(0.0);
        self.driven.fill(false);
        for run in &mut self.runs {
            let Some(start) = self.starts[run.node] else {
                continue;
            };
            if t + TIME_EPS < start {
                continue;
            }
            let ended = run.time.is_some_and(|d| t + TIME_EPS >= start + d);
            if ended && run.applied {
                continue;
            }
            run.applied = true;
            match run.law {
                Law::Hold {
                    angle,
                    max_torque,
                    urgency,
                } => {
                    self.standing[run.channel] = Standing::Hold {
                        angle,
                        max_torque,
                        deadline: start + urgency,
                    }
                }
                Law::Free => self.standing[run.channel] = Standing::Free,
                _ => {
                    self.effort[run.channel] += run.law.output(sensors, dt);
                    self.driven[run.channel] = true;
                }
            }
        }
        for (c, out) in self.out.iter_mut().enumerate() {
            *out = match (self.kinds[c], self.standing[c]) {
                (ChannelKind::Effort, _) => Output::Effort(self.effort[c]),
                (ChannelKind::Target, Standing::Free) => Output::Target(AxisCommand::Free),
                (
                    ChannelKind::Target,
                    Standing::Hold {
                        angle,
                        max_torque,
                        deadline,
                    },
                ) => Output::Target(AxisCommand::Hold {
                    angle,
                    max_torque,
                    remaining: (deadline - t).max(0.0),
                }),
            };
        }
        &self.out
    }

    /// The outputs of the last [`Self::step`] (before the first: every channel 0 or free).
    pub fn outputs(&self) -> &[Output] {
        &self.out
    }

    /// Per channel, whether an action contributed to it at the last [`Self::step`]: the effort
    /// channels an action drives (a target channel is never marked; its command is its output).
    pub fn driven(&self) -> &[bool] {
        &self.driven
    }
}

/// Per reset: the node its restart triggers (the root or a subnetwork).
fn restarts_of(network: &Network, first_action: usize) -> Result<Vec<usize>, NetworkError> {
    network
        .resets
        .iter()
        .map(|r| match node_index(network, &r.restart) {
            Ok(i) if i < first_action => Ok(i),
            _ => Err(NetworkError::BadRestart {
                reset: r.name.clone(),
                restart: r.restart.clone(),
            }),
        })
        .collect()
}

/// The actions' indices in application order: by their subnetworks' priorities from the top
/// level down, then their own (ties: layout order).
fn application_order(network: &Network, first_action: usize) -> Result<Vec<usize>, NetworkError> {
    let mut keyed = Vec::with_capacity(network.actions.len());
    for (i, a) in network.actions.iter().enumerate() {
        let mut key = subnetwork_path(network, &a.name, a.subnetwork.as_deref())?;
        key.push((a.priority, first_action + i));
        keyed.push((key, i));
    }
    keyed.sort_by(|a, b| path_order(&a.0, &b.0));
    Ok(keyed.into_iter().map(|(_, i)| i).collect())
}

/// Action `i` (node `node`) resolved against the scene's sensors and channels.
fn run_of(
    network: &Network,
    i: usize,
    node: usize,
    sensors: &[&str],
    channels: &[(&str, ChannelKind)],
) -> Result<Run, NetworkError> {
    let a = &network.actions[i];
    let channel = channels
        .iter()
        .position(|(c, _)| *c == a.channel)
        .ok_or_else(|| protocol::LayoutError::unknown_channel(&a.name, &a.channel, channels))?;
    let (law, kind) = law_of(a, sensors, network.force_scale)?;
    check_channel(a, &law, kind, channels[channel].1)?;
    Ok(Run {
        node,
        time: a.time(),
        channel,
        law,
        applied: false,
    })
}

/// An action's control law, its sensors resolved, and the name of its kind for errors.
fn law_of(
    a: &Action,
    sensors: &[&str],
    force_scale: f64,
) -> Result<(Law, &'static str), NetworkError> {
    let sensor = |name: &str| {
        sensors.iter().position(|s| *s == name).ok_or_else(|| {
            protocol::LayoutError::UnknownSensor {
                action: a.name.clone(),
                sensor: name.to_string(),
                known: sensors.join(", "),
            }
        })
    };
    Ok(match &a.kind {
        ActionKind::Strategy {
            input,
            input_norm,
            function,
            scale,
        } => (
            Law::Strategy {
                input: sensor(input)?,
                norm: *input_norm,
                function: *function,
                gain: scale * force_scale,
            },
            "strategy",
        ),
        ActionKind::Pid {
            input,
            setpoint,
            kp,
            ki,
            kd,
        } => (
            Law::Pid {
                input: sensor(input)?,
                setpoint: *setpoint,
                kp: *kp,
                ki: *ki,
                kd: *kd,
                integral: 0.0,
                previous: None,
            },
            "pid",
        ),
        ActionKind::Boxes { force, right, .. } => (
            Law::Boxes {
                state: [
                    sensor("x")?,
                    sensor("x_dot")?,
                    sensor("theta")?,
                    sensor("theta_dot")?,
                ],
                force: *force,
                right: right.clone(),
            },
            "boxes",
        ),
        ActionKind::Hold {
            target,
            max_torque,
            urgency,
        } => (
            Law::Hold {
                angle: *target,
                max_torque: *max_torque,
                urgency: urgency.max(0.0),
            },
            "hold",
        ),
        ActionKind::Free { .. } => (Law::Free, "free"),
    })
}

/// Refuses an action on a channel of the other kind: holds and frees take target channels,
/// every other law effort channels.
fn check_channel(
    a: &Action,
    law: &Law,
    kind: &'static str,
    takes: ChannelKind,
) -> Result<(), NetworkError> {
    let needs = match law {
        Law::Hold { .. } | Law::Free => ChannelKind::Target,
        _ => ChannelKind::Effort,
    };
    if takes == needs {
        return Ok(());
    }
    let name = |k| match k {
        ChannelKind::Effort => "an effort",
        ChannelKind::Target => "a target",
    };
    Err(NetworkError::WrongChannel {
        action: a.name.clone(),
        channel: a.channel.clone(),
        kind,
        takes: name(takes),
        needs: name(needs),
    })
}
