//! A template job's key postures — its direct actions with evolved targets on leg axes, grouped
//! by behaviour and by what triggers them — and the template rewritten with a plan: the
//! targets' ranges, the urgencies, torque bounds, trigger points and the times that follow.

use super::legs::Legs;
use super::numbers::Numbers;
use super::postures::Posture;
use protocol::gene::GeneSpec;
use protocol::job::JobFile;
use protocol::network_spec::{ActionSpec, ActionType};
use protocol::robot::Robot;
use toml_edit::{value, Array, DocumentMut, InlineTable};

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum TemplateError {
    #[error("{0}: {1}")]
    Syntax(String, String),
    #[error("{origin}: action `{action}` drives `{channel}`, but the description has no joint `{joint}` (joints: {joints})")]
    UnknownJoint {
        origin: String,
        action: String,
        channel: String,
        joint: String,
        joints: String,
    },
    #[error("{origin}: action `{action}` drives `{channel}`, which is no axis of the legs (leg axes: {axes})")]
    NotALegAxis {
        origin: String,
        action: String,
        channel: String,
        axes: String,
    },
    #[error(
        "{origin}: action `{action}` is triggered by no vector, so it belongs to no key posture"
    )]
    Untriggered { origin: String, action: String },
    #[error("{origin}: the direct leg actions with evolved targets form {found} key postures ({groups}); a plan has 6: b1 weight onto the right foot, b2 left foot up, b3 swing then land, b4 weight onto the left foot then right foot up")]
    Postures {
        origin: String,
        found: usize,
        groups: String,
    },
}

/// A planned action: its index in `[[network.actions]]`, its key posture, its leg and axis.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    pub index: usize,
    pub name: String,
    pub posture: usize,
    pub right: bool,
    pub axis: usize,
}

/// The times a plan's schedule fixes: the urgencies and gap, and the episode's end.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Schedule {
    pub urgency: [f64; 6],
    pub gap: f64,
    pub end: f64,
}

impl Schedule {
    /// The times a job writes from its schedule, in a fixed order: b2's start, b3's start,
    /// b3's swing and landing together, b3's start plus k stepping cycles, the end minus k.
    fn events(&self) -> Vec<f64> {
        let [u1, u2, u3, u4, u5, u6] = self.urgency;
        let g = self.gap;
        let (b2, b3) = (u1 + g, u1 + g + u2 + g);
        let cycle = u3 + u4 + g + u5 + g + u6;
        let mut out = vec![b2, b3, u3 + u4];
        out.extend((1..=10).map(|k| b3 + f64::from(k) * cycle));
        out.extend((1..=10).map(|k| self.end - f64::from(k) * cycle));
        out
    }

    /// `t` of `old`'s schedule, moved to the same event of `self`; `None` if it is no event.
    fn retime(&self, old: &Schedule, t: f64) -> Option<f64> {
        let at = old.events().iter().position(|e| (e - t).abs() < 1e-3)?;
        Some(round(self.events()[at], 4))
    }
}

/// A template job and its key postures.
#[derive(Debug, Clone)]
pub struct Template {
    pub origin: String,
    pub text: String,
    pub file: JobFile,
    pub planned: Vec<Planned>,
    /// The schedule the template was written with.
    pub schedule: Schedule,
}

fn round(x: f64, decimals: i32) -> f64 {
    let s = 10f64.powi(decimals);
    (x * s).round() / s
}

/// The leg axis `channel` names: (right leg?, axis index), or why it is none.
fn leg_axis(
    origin: &str,
    robot: &Robot,
    legs: &Legs,
    a: &ActionSpec,
) -> Result<Option<(bool, usize)>, TemplateError> {
    for (right, leg) in [(false, &legs.left), (true, &legs.right)] {
        if let Some(k) = leg.axes.iter().position(|x| x.channel == a.channel) {
            return Ok(Some((right, k)));
        }
    }
    let joint = a.channel.split('.').next().unwrap_or("");
    if !robot.joints.iter().any(|j| j.name == joint) {
        let joints: Vec<&str> = robot.joints.iter().map(|j| j.name.as_str()).collect();
        return Err(TemplateError::UnknownJoint {
            origin: origin.to_string(),
            action: a.name.clone(),
            channel: a.channel.clone(),
            joint: joint.to_string(),
            joints: joints.join(", "),
        });
    }
    let in_leg = |leg: &super::legs::Leg| leg.axes.iter().any(|x| x.joint == joint);
    if in_leg(&legs.left) || in_leg(&legs.right) {
        let axes: Vec<&str> = [&legs.left, &legs.right]
            .iter()
            .flat_map(|l| l.axes.iter().map(|x| x.channel.as_str()))
            .collect();
        return Err(TemplateError::NotALegAxis {
            origin: origin.to_string(),
            action: a.name.clone(),
            channel: a.channel.clone(),
            axes: axes.join(", "),
        });
    }
    Ok(None)
}

/// A key posture's place, (subnetwork index, 0 for the behaviour's first stage or 1 for the
/// stage an action's end triggers), and its actions: (index, right leg?, axis).
type Groups = Vec<((usize, usize), Vec<(usize, bool, usize)>)>;

/// The direct leg actions with evolved targets of `file`, grouped by key posture, unsorted.
fn groups(
    origin: &str,
    robot: &Robot,
    legs: &Legs,
    file: &JobFile,
) -> Result<Groups, TemplateError> {
    let net = &file.network;
    let order = |s: &str| net.subnetworks.iter().position(|n| n.name == s);
    let mut found: Groups = Vec::new();
    for (i, a) in net.actions.iter().enumerate() {
        let evolved = matches!(a.target, Some(GeneSpec::Evolved { .. }));
        let Some(sub) = a.subnetwork.as_deref().and_then(order) else {
            continue;
        };
        if a.kind != ActionType::Direct || !evolved {
            continue;
        }
        let Some((right, axis)) = leg_axis(origin, robot, legs, a)? else {
            continue;
        };
        let trigger = net.vectors.iter().find(|v| v.to == a.name).ok_or_else(|| {
            TemplateError::Untriggered {
                origin: origin.to_string(),
                action: a.name.clone(),
            }
        })?;
        let key = (sub, usize::from(order(&trigger.from).is_none()));
        match found.iter_mut().find(|(k, _)| *k == key) {
            Some((_, v)) => v.push((i, right, axis)),
            None => found.push((key, vec![(i, right, axis)])),
        }
    }
    Ok(found)
}

impl Template {
    /// The template `text` (named `origin` in errors) read against the legs of `robot`.
    pub fn read(
        origin: &str,
        text: &str,
        robot: &Robot,
        legs: &Legs,
    ) -> Result<Template, TemplateError> {
        let file: JobFile = toml::from_str(text)
            .map_err(|e| TemplateError::Syntax(origin.to_string(), e.to_string()))?;
        let net = &file.network;
        let mut found = groups(origin, robot, legs, &file)?;
        found.sort_by_key(|(k, _)| *k);
        if found.len() != 6 {
            let groups: Vec<String> = found
                .iter()
                .map(|((s, stage), v)| {
                    let stage = if *stage == 0 { "" } else { " (second)" };
                    format!("{}{stage}: {} actions", net.subnetworks[*s].name, v.len())
                })
                .collect();
            return Err(TemplateError::Postures {
                origin: origin.to_string(),
                found: found.len(),
                groups: groups.join(", "),
            });
        }
        let planned: Vec<Planned> = found
            .iter()
            .enumerate()
            .flat_map(|(p, (_, v))| {
                v.iter().map(move |&(index, right, axis)| Planned {
                    index,
                    name: net.actions[index].name.clone(),
                    posture: p,
                    right,
                    axis,
                })
            })
            .collect();
        let schedule = schedule_of(&file, &planned);
        Ok(Template {
            origin: origin.to_string(),
            text: text.to_string(),
            file,
            planned,
            schedule,
        })
    }

    /// The key posture of action `name`, or of the action it mirrors.
    fn posture_of(&self, name: &str) -> Option<usize> {
        let actions = &self.file.network.actions;
        let twin = actions
            .iter()
            .find(|a| a.name == name)
            .and_then(|a| a.mirror.as_ref())
            .map_or(name, |m| m.of.as_str());
        self.planned
            .iter()
            .find(|p| p.name == twin)
            .map(|p| p.posture)
    }
}

fn fixed(g: Option<&GeneSpec>) -> Option<f64> {
    match g {
        Some(GeneSpec::Fixed(v)) => Some(*v),
        _ => None,
    }
}

/// The schedule a template was written with: its postures' urgencies, the gap its first
/// trigger after an action's end leaves, and its last phase's end.
fn schedule_of(file: &JobFile, planned: &[Planned]) -> Schedule {
    let actions = &file.network.actions;
    let mut urgency = [0.0; 6];
    for p in planned.iter().rev() {
        urgency[p.posture] = fixed(actions[p.index].urgency.as_ref()).unwrap_or(0.0);
    }
    let gap = file
        .network
        .vectors
        .iter()
        .find_map(|v| {
            let from = planned.iter().find(|p| p.name == v.from)?;
            let value = fixed(Some(&v.value)).filter(|x| *x > 1.0 + 1e-9)?;
            Some((value - 1.0) * urgency[from.posture])
        })
        .unwrap_or(0.0);
    let steps = file
        .phases
        .last()
        .and_then(|p| p.steps.as_ref().map(|s| *s.get_ref()))
        .unwrap_or(file.simulation.steps);
    let dt = file.simulation.dt.unwrap_or(1.0 / 30.0);
    Schedule {
        urgency,
        gap,
        end: f64::from(steps) * dt,
    }
}

/// A gene's ranges around plan angle `c`: `init` the widest interval centred on `c` of
/// half-width at most `width` within the stops, `feasible` `c` ± `reach` cut to the stops.
pub fn ranges(c: f64, width: f64, reach: f64, limits: Option<[f64; 2]>) -> ([f64; 2], [f64; 2]) {
    let [lo, hi] = limits.unwrap_or([f64::NEG_INFINITY, f64::INFINITY]);
    let half = width.min(c - lo).min(hi - c).max(0.0);
    let init = [round(c - half, 4), round(c + half, 4)];
    let feasible = [round((c - reach).max(lo), 4), round((c + reach).min(hi), 4)];
    (init, feasible)
}

fn pair(v: [f64; 2]) -> Array {
    Array::from_iter(v)
}

fn fixed_table(x: f64) -> InlineTable {
    let mut t = InlineTable::new();
    t.insert("fixed", x.into());
    t
}

/// What to write besides the ranges: the job's new name and robot path.
pub struct Naming<'a> {
    pub name: &'a str,
    pub robot: &'a str,
}

impl Template {
    /// The template's text with `postures` and `numbers` written in: each planned action's
    /// `target` ranges (`width` and `reach` rad, see [`ranges`]), urgency and landing/trailing
    /// torque bounds, the trigger points after a planned action's end, and every duration and
    /// measurement window that is an event of the template's schedule, moved to the plan's.
    pub fn write(
        &self,
        legs: &Legs,
        postures: &[Posture; 6],
        numbers: &Numbers,
        (width, reach): (f64, f64),
        naming: &Naming,
    ) -> Result<String, TemplateError> {
        let syntax =
            |e: toml_edit::TomlError| TemplateError::Syntax(self.origin.clone(), e.to_string());
        let mut doc: DocumentMut = self.text.parse().map_err(syntax)?;
        doc["name"] = value(naming.name);
        doc["scene"]["robot"] = value(naming.robot);
        let new = Schedule {
            urgency: numbers.urgency,
            gap: numbers.gap,
            end: self.schedule.end,
        };
        let inline = || {
            let m = "the actions must be written as [[network.actions]] tables for the plan to rewrite them";
            TemplateError::Syntax(self.origin.clone(), m.to_string())
        };
        let actions = doc
            .get_mut("network")
            .and_then(|n| n.get_mut("actions"))
            .and_then(|a| a.as_array_of_tables_mut())
            .ok_or_else(inline)?;
        for p in &self.planned {
            let (leg, angles) = if p.right {
                (&legs.right, &postures[p.posture].right)
            } else {
                (&legs.left, &postures[p.posture].left)
            };
            let c = round(angles[p.axis], 4);
            let (init, feasible) = ranges(c, width, reach, leg.axes[p.axis].limits);
            let t = actions.get_mut(p.index).ok_or_else(inline)?;
            let mut target = InlineTable::new();
            target.insert("init", pair(init).into());
            target.insert("feasible", pair(feasible).into());
            t["target"] = value(target);
            t["urgency"] = value(fixed_table(round(numbers.urgency[p.posture], 4)));
            let torque = match (p.posture, p.right) {
                (3, _) => Some(numbers.land_torque),
                (4, true) => Some(numbers.trail_torque),
                _ => None,
            };
            if let Some(x) = torque {
                t["max_torque"] = value(fixed_table(round(x, 1)));
            }
        }
        for t in actions.iter_mut() {
            if let Some(d) = t
                .get("duration")
                .and_then(|d| d.get("fixed"))
                .and_then(|d| d.as_float())
            {
                if let Some(moved) = new.retime(&self.schedule, d) {
                    t["duration"] = value(fixed_table(moved));
                }
            }
        }
        self.write_vectors(&mut doc, numbers);
        if let Some(m) = doc["scene"]
            .get_mut("measurements")
            .and_then(|m| m.as_table_like_mut())
        {
            for (_, spec) in m.iter_mut() {
                for key in ["from", "to"] {
                    let Some(t) = spec.get(key).and_then(|v| v.as_float()) else {
                        continue;
                    };
                    if let Some(moved) = new.retime(&self.schedule, t) {
                        spec[key] = value(moved);
                    }
                }
            }
        }
        Ok(doc.to_string())
    }

    /// Each vector from a planned action (or its mirror) that fires after the action ends
    /// (a value above 1) fires `gap` s after the plan's urgency instead.
    fn write_vectors(&self, doc: &mut DocumentMut, numbers: &Numbers) {
        let Some(vectors) = doc["network"]["vectors"].as_array_of_tables_mut() else {
            return;
        };
        for v in vectors.iter_mut() {
            let Some(from) = v.get("from").and_then(|f| f.as_str()) else {
                continue;
            };
            let Some(p) = self.posture_of(from) else {
                continue;
            };
            let Some(old) = v
                .get("value")
                .and_then(|x| x.get("fixed"))
                .and_then(|x| x.as_float())
            else {
                continue;
            };
            if old > 1.0 + 1e-9 {
                let u = numbers.urgency[p];
                v["value"] = value(fixed_table(round((u + numbers.gap) / u, 4)));
            }
        }
    }
}
