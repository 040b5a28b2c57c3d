//! The trigger-network executor (§4.3): when each node starts, which actions run at a time,
//! and what the running actions write to the actuator channels each control step.
//!
//! Trigger times depend only on the network, never on the simulated state, so they are
//! resolved once, when the executor is built:
//! - the root starts at t = 0 and has no duration: its vector of magnitude m fires at m·time_unit;
//! - an action with duration t_a (negative read as 0) fires its vector at t0 + m·t_a;
//! - a continuous action (no duration) never ends: a vector of magnitude m < 1 fires at
//!   t0 + m·time_unit (the fraction of a nominal one-unit run), one with m ≥ 1 never fires;
//! - a node starts when every vector into it has fired (the latest of them); a node with no
//!   vector into it never runs; vectors into the root are ignored (the root has no iVEC);
//! - nodes on or behind a cycle never start: resolution stops when a pass makes no progress.
//!
//! An action runs on the steps whose time t satisfies start ≤ t < start + duration (to 1e-9 s).
//! Each step the running actions are applied in ascending priority (ties in layout order):
//! effort channels sum their contributions, target channels keep the last write.

use crate::boxes::box_index;
use protocol::network::{ActionKind, Network, StrategyFn, ROOT};
use protocol::scene::ChannelKind;

/// Tolerance on trigger times, so a trigger at 0.5 s starts on the step at 15·(1/30) s.
const TIME_EPS: f64 = 1e-9;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum NetworkError {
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
    #[error("a vector names node `{0}`, which the network does not have")]
    UnknownNode(String),
}

/// When a vector of magnitude `m` from a source started at `t0` fires, if ever.
fn fire_time(t0: f64, duration: Option<f64>, is_root: bool, m: f64, time_unit: f64) -> Option<f64> {
    match (is_root, duration) {
        (true, _) => Some(t0 + m * time_unit),
        (false, Some(d)) => Some(t0 + m * d.max(0.0)),
        (false, None) if m < 1.0 => Some(t0 + m * time_unit),
        (false, None) => None,
    }
}

/// Start time of every action (`None`: never starts), by the rules of the module doc.
pub fn start_times(network: &Network) -> Result<Vec<Option<f64>>, NetworkError> {
    let index = |name: &str| -> Result<Option<usize>, NetworkError> {
        if name == ROOT {
            return Ok(None);
        }
        network
            .actions
            .iter()
            .position(|a| a.name == name)
            .map(Some)
            .ok_or_else(|| NetworkError::UnknownNode(name.to_string()))
    };
    let n = network.actions.len();
    // Inputs of each action: (source action or root, magnitude).
    let mut inputs: Vec<Vec<(Option<usize>, f64)>> = vec![Vec::new(); n];
    for v in &network.vectors {
        let source = index(&v.source)?;
        if let Some(target) = index(&v.target)? {
            inputs[target].push((source, v.magnitude));
        }
    }
    // resolved[i]: Some(start) once known, where start None means "never".
    let mut resolved: Vec<Option<Option<f64>>> = vec![None; n];
    loop {
        let mut progress = false;
        for i in 0..n {
            if resolved[i].is_some() {
                continue;
            }
            if inputs[i].is_empty() {
                resolved[i] = Some(None);
                progress = true;
                continue;
            }
            let mut start = Some(f64::NEG_INFINITY);
            let mut ready = true;
            for &(source, m) in &inputs[i] {
                let fired = match source {
                    None => fire_time(0.0, None, true, m, network.time_unit),
                    Some(s) => match resolved[s] {
                        None => {
                            ready = false;
                            break;
                        }
                        Some(t0) => t0.and_then(|t0| {
                            fire_time(t0, network.actions[s].duration, false, m, network.time_unit)
                        }),
                    },
                };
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
    Ok(resolved.into_iter().map(Option::flatten).collect())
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
}

impl Law {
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
        }
    }
}

#[derive(Debug, Clone)]
struct Node {
    start: Option<f64>,
    end: f64,
    channel: usize,
    law: Law,
}

/// Runs one decoded network over an episode.
#[derive(Debug, Clone)]
pub struct Executor {
    /// Actions in ascending priority (stable: ties keep layout order).
    nodes: Vec<Node>,
    kinds: Vec<ChannelKind>,
    out: Vec<f64>,
}

impl Executor {
    /// Resolves the network against a scene's sensors and channels, and its trigger times.
    pub fn new(
        network: &Network,
        sensors: &[&str],
        channels: &[(&str, ChannelKind)],
    ) -> Result<Self, NetworkError> {
        let starts = start_times(network)?;
        let mut nodes = Vec::with_capacity(network.actions.len());
        let mut order: Vec<usize> = (0..network.actions.len()).collect();
        order.sort_by(|&a, &b| {
            network.actions[a]
                .priority
                .total_cmp(&network.actions[b].priority)
        });
        for i in order {
            let a = &network.actions[i];
            let sensor = |name: &str| {
                sensors
                    .iter()
                    .position(|s| *s == name)
                    .ok_or_else(|| NetworkError::UnknownSensor {
                        action: a.name.clone(),
                        sensor: name.to_string(),
                        known: sensors.join(", "),
                    })
            };
            let channel = channels
                .iter()
                .position(|(c, _)| *c == a.channel)
                .ok_or_else(|| NetworkError::UnknownChannel {
                    action: a.name.clone(),
                    channel: a.channel.clone(),
                    known: channels
                        .iter()
                        .map(|(c, _)| *c)
                        .collect::<Vec<_>>()
                        .join(", "),
                })?;
            let law = match &a.kind {
                ActionKind::Strategy {
                    input,
                    input_norm,
                    function,
                    scale,
                } => Law::Strategy {
                    input: sensor(input)?,
                    norm: *input_norm,
                    function: *function,
                    gain: scale * network.force_scale,
                },
                ActionKind::Pid {
                    input,
                    setpoint,
                    kp,
                    ki,
                    kd,
                } => Law::Pid {
                    input: sensor(input)?,
                    setpoint: *setpoint,
                    kp: *kp,
                    ki: *ki,
                    kd: *kd,
                    integral: 0.0,
                    previous: None,
                },
                ActionKind::Boxes { force, right, .. } => Law::Boxes {
                    state: [
                        sensor("x")?,
                        sensor("x_dot")?,
                        sensor("theta")?,
                        sensor("theta_dot")?,
                    ],
                    force: *force,
                    right: right.clone(),
                },
            };
            let start = starts[i];
            let end = match (start, a.duration) {
                (Some(s), Some(d)) => s + d.max(0.0),
                _ => f64::INFINITY,
            };
            nodes.push(Node {
                start,
                end,
                channel,
                law,
            });
        }
        let kinds: Vec<ChannelKind> = channels.iter().map(|(_, k)| *k).collect();
        Ok(Self {
            nodes,
            out: vec![0.0; kinds.len()],
            kinds,
        })
    }

    /// The outputs on every channel (in the scene's channel order) at time `t`, from the
    /// sensors (in the scene's sensor order); `dt` is the control step. A channel no running
    /// action writes reads 0.
    pub fn step(&mut self, t: f64, dt: f64, sensors: &[f64]) -> &[f64] {
        self.out.fill(0.0);
        for node in &mut self.nodes {
            let Some(start) = node.start else { continue };
            if t + TIME_EPS < start || t + TIME_EPS >= node.end {
                continue;
            }
            let u = node.law.output(sensors, dt);
            match self.kinds[node.channel] {
                ChannelKind::Effort => self.out[node.channel] += u,
                ChannelKind::Target => self.out[node.channel] = u,
            }
        }
        &self.out
    }
}
