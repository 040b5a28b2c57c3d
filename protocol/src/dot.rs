//! Drawing a decoded trigger network as Graphviz DOT (like Fig. 4.14 and Fig. 5.16): pure string building.
//!
//! Only what can act is drawn: the root, and the nodes reachable from it (or from a drawn
//! reset's restart) along active vectors; nodes pruned by inactive vectors (§4.3.5) are left
//! out. Subnetworks are clusters around their relay and actions. Vectors are labelled with
//! their magnitude |v|; actions with their type and evolved parameters and their priority.
//! A reset's restart is a dashed edge.

use crate::network::{Action, ActionKind, Network, NodeKind, StrategyFn, ROOT};
use std::fmt::Write as _;

/// A DOT string literal; line breaks become DOT's `\n`.
fn quote(s: &str) -> String {
    let escaped = s
        .replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n");
    format!("\"{escaped}\"")
}

/// A short number for labels: 3 decimals at most.
fn num(x: f64) -> String {
    short(x, 3)
}

/// `x` with at most `decimals` decimals, trailing zeros dropped.
fn short(x: f64, decimals: usize) -> String {
    let s = format!("{x:.decimals$}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".to_string()
    } else {
        s.to_string()
    }
}

/// `g(arg)` written out (Table 4.1; even powers and roots keep the sign).
fn apply(f: StrategyFn, arg: &str) -> String {
    match f {
        StrategyFn::X => arg.to_string(),
        StrategyFn::X2 => format!("{arg}²"),
        StrategyFn::X3 => format!("{arg}³"),
        StrategyFn::Sqrt => format!("√{arg}"),
        StrategyFn::Cbrt => format!("∛{arg}"),
    }
}

/// An action's label: name, type with its evolved parameters, channel, priority.
pub fn action_label(a: &Action) -> String {
    let what = match &a.kind {
        ActionKind::Strategy {
            input,
            function: f,
            scale,
            input_norm,
        } => {
            let arg = if *input_norm == 1.0 {
                input.clone()
            } else {
                format!("({input}/{})", num(*input_norm))
            };
            format!("strategy {}·F·{}", num(*scale), apply(*f, &arg))
        }
        ActionKind::Pid {
            input,
            setpoint,
            kp,
            ki,
            kd,
        } => format!(
            "pid on {input} − {}\nkp {}  ki {}  kd {}",
            num(*setpoint),
            num(*kp),
            num(*ki),
            num(*kd)
        ),
        ActionKind::Boxes { right, force, .. } => format!(
            "boxes ±{}, {} of {} right",
            num(*force),
            right.iter().filter(|r| **r).count(),
            right.len()
        ),
        ActionKind::Hold {
            target,
            max_torque,
            urgency,
        } => format!(
            "hold {}° in {} s, ≤ {} N·m",
            short(target.to_degrees(), 1),
            num(*urgency),
            num(*max_torque)
        ),
        ActionKind::Free { .. } => "free".to_string(),
    };
    let duration = a
        .duration
        .map_or(String::new(), |d| format!(", for {} s", num(d)));
    format!(
        "{}\n{what}\n{}, p {}{duration}",
        a.name,
        a.channel,
        num(a.priority)
    )
}

/// The actions and nested subnetworks directly inside `parent` (`None`: the top level).
fn cluster(
    network: &Network,
    parent: Option<&str>,
    shown: &[&str],
    depth: usize,
    out: &mut String,
) {
    let pad = "  ".repeat(depth + 1);
    for a in &network.actions {
        if a.subnetwork.as_deref() == parent && shown.contains(&a.name.as_str()) {
            let _ = writeln!(
                out,
                "{pad}{} [shape=box, label={}];",
                quote(&a.name),
                quote(&action_label(a))
            );
        }
    }
    for s in &network.subnetworks {
        if s.parent.as_deref() != parent || !shown.contains(&s.name.as_str()) {
            continue;
        }
        let _ = writeln!(
            out,
            "{pad}subgraph {} {{",
            quote(&format!("cluster_{}", s.name))
        );
        let _ = writeln!(out, "{pad}  label={}; style=rounded;", quote(&s.name));
        let _ = writeln!(
            out,
            "{pad}  {} [shape=circle, label={}];",
            quote(&s.name),
            quote(&format!("{}\np {}", s.name, num(s.priority)))
        );
        cluster(network, Some(&s.name), shown, depth + 1, out);
        let _ = writeln!(out, "{pad}}}");
    }
}

/// The network as a Graphviz `digraph` (see the module doc).
pub fn to_dot(network: &Network) -> String {
    let shown = network.reachable();
    let mut out = String::from("digraph tnet {\n  rankdir=LR;\n  node [fontname=\"Helvetica\", fontsize=10];\n  edge [fontname=\"Helvetica\", fontsize=9];\n");
    let _ = writeln!(
        out,
        "  {} [shape=doublecircle, label=\"root\"];",
        quote(ROOT)
    );
    cluster(network, None, &shown, 0, &mut out);
    for r in &network.resets {
        if shown.contains(&r.name.as_str()) {
            let _ = writeln!(
                out,
                "  {} [shape=octagon, label={}];",
                quote(&r.name),
                quote(&r.name)
            );
            let _ = writeln!(
                out,
                "  {} -> {} [style=dashed, label=\"restart\"];",
                quote(&r.name),
                quote(&r.restart)
            );
        }
    }
    for v in &network.vectors {
        let dead = v.target == ROOT || network.kind_of(&v.source) == Some(NodeKind::Reset);
        if dead || !shown.contains(&v.source.as_str()) || !shown.contains(&v.target.as_str()) {
            continue;
        }
        let _ = writeln!(
            out,
            "  {} -> {} [label={}];",
            quote(&v.source),
            quote(&v.target),
            quote(&num(v.magnitude))
        );
    }
    out.push_str("}\n");
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::network::{Action, Reset, Subnetwork, Vector};

    fn hold(name: &str, subnetwork: &str, target_deg: f64) -> Action {
        Action {
            name: name.into(),
            channel: "j1.axis1".into(),
            priority: 1.0,
            duration: None,
            subnetwork: Some(subnetwork.into()),
            kind: ActionKind::Hold {
                target: target_deg.to_radians(),
                max_torque: 50.0,
                urgency: 2.0,
            },
        }
    }

    fn vector(source: &str, target: &str, magnitude: f64) -> Vector {
        Vector {
            source: source.into(),
            target: target.into(),
            magnitude,
        }
    }

    #[test]
    fn draws_reachable_nodes_in_clusters_with_magnitudes() {
        let network = Network {
            force_scale: 0.0,
            time_unit: 1.0,
            subnetworks: vec![
                Subnetwork {
                    name: "r1".into(),
                    priority: 1.0,
                    parent: None,
                },
                Subnetwork {
                    name: "r2".into(),
                    priority: 1.0,
                    parent: None,
                },
            ],
            actions: vec![
                hold("a1", "r1", 39.0),
                hold("a2", "r2", 74.0),
                hold("pruned", "r2", 0.0),
            ],
            resets: vec![Reset {
                name: "reset".into(),
                restart: "r1".into(),
            }],
            vectors: vec![
                vector(ROOT, "r1", 0.0),
                vector(ROOT, "r2", 0.0),
                vector("r1", "a1", 0.0),
                vector("r2", "a2", 0.0),
                vector("a1", "r2", 0.58),
                vector("a2", "reset", 1.0),
            ],
        };
        let dot = to_dot(&network);
        assert!(dot.starts_with("digraph tnet {"), "{dot}");
        assert!(dot.contains("subgraph \"cluster_r1\""), "{dot}");
        assert!(dot.contains("\"a1\" -> \"r2\" [label=\"0.58\"];"), "{dot}");
        assert!(dot.contains("hold 39° in 2 s, ≤ 50 N·m"), "{dot}");
        assert!(dot.contains("\"reset\" -> \"r1\" [style=dashed"), "{dot}");
        assert!(!dot.contains("pruned"), "{dot}");
        assert!(dot.trim_end().ends_with('}'));
    }

    #[test]
    fn names_are_escaped() {
        assert_eq!(quote("a\"b\nc"), "\"a\\\"b\\nc\"");
    }
}
