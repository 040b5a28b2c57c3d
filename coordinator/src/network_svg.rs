//! The champion's trigger network drawn as SVG (like Figs 4.14 and 5.16), laid out by
//! layout-rs: no Graphviz needed. Nodes that can never run are greyed, and so are the vectors
//! that lead nowhere; a vector's line is as thick as its magnitude is large.

use layout::adt::dag::NodeHandle;
use layout::backends::svg::SVGWriter;
use layout::core::base::Orientation;
use layout::core::color::Color;
use layout::core::style::{LineStyleKind, StyleAttr};
use layout::std_shapes::render::get_shape_size;
use layout::std_shapes::shapes::{Arrow, Element, LineEndKind, ShapeKind};
use layout::topo::layout::VisualGraph;
use protocol::network::{Network, NodeKind, ROOT};
use std::collections::HashMap;

const FONT: usize = 13;

fn look(live: bool, width: usize, fill: &str) -> StyleAttr {
    let (line, fill) = if live {
        ("#222222", fill)
    } else {
        ("#bbbbbb", "#f2f2f2")
    };
    StyleAttr::new(Color::fast(line), width, Some(Color::fast(fill)), 4, FONT)
}

fn node(g: &mut VisualGraph, shape: ShapeKind, live: bool, fill: &str) -> NodeHandle {
    let size = get_shape_size(Orientation::TopToBottom, &shape, FONT, false);
    g.add_node(Element::create(
        shape,
        look(live, 2, fill),
        Orientation::TopToBottom,
        size,
    ))
}

/// Every node of `network` in `g`, by name.
fn nodes(
    g: &mut VisualGraph,
    network: &Network,
    is_live: &dyn Fn(&str) -> bool,
) -> HashMap<String, NodeHandle> {
    let mut handles = HashMap::new();
    let root = node(g, ShapeKind::DoubleCircle("root".into()), true, "#fff3c4");
    handles.insert(ROOT.to_string(), root);
    for s in &network.subnetworks {
        let label = format!("{}\np {:.2}", s.name, s.priority);
        let h = node(g, ShapeKind::Circle(label), is_live(&s.name), "#dde8f7");
        handles.insert(s.name.clone(), h);
    }
    for a in &network.actions {
        let mut label = protocol::dot::action_label(a);
        if let Some(sub) = &a.subnetwork {
            label.push_str(&format!("\nin {sub}"));
        }
        let h = node(g, ShapeKind::Box(label), is_live(&a.name), "#e4f2e1");
        handles.insert(a.name.clone(), h);
    }
    for r in &network.resets {
        let h = node(
            g,
            ShapeKind::Box(format!("reset {}", r.name)),
            is_live(&r.name),
            "#f7e0dd",
        );
        handles.insert(r.name.clone(), h);
    }
    handles
}

/// `network` as an SVG document.
pub fn network_svg(network: &Network) -> String {
    let live = network.reachable();
    let is_live = |n: &str| live.contains(&n);
    let mut g = VisualGraph::new(Orientation::TopToBottom);
    let handles = nodes(&mut g, network, &is_live);
    let strongest = network
        .vectors
        .iter()
        .map(|v| v.magnitude.abs())
        .fold(1e-9, f64::max);
    for v in &network.vectors {
        let (Some(&from), Some(&to)) = (handles.get(&v.source), handles.get(&v.target)) else {
            continue;
        };
        let dead = v.target == ROOT || network.kind_of(&v.source) == Some(NodeKind::Reset);
        let live = !dead && is_live(&v.source) && is_live(&v.target);
        let width = 1 + (3.0 * v.magnitude.abs() / strongest).round() as usize;
        let mut style = look(live, width, "#ffffff");
        style.font_size = FONT - 2;
        let text = format!("{:+.2}", v.magnitude);
        g.add_edge(
            Arrow::new(
                LineEndKind::None,
                LineEndKind::Arrow,
                LineStyleKind::Normal,
                &text,
                &style,
                &None,
                &None,
            ),
            from,
            to,
        );
    }
    for r in &network.resets {
        if let (Some(&from), Some(&to)) = (handles.get(&r.name), handles.get(&r.restart)) {
            let style = look(is_live(&r.name), 1, "#ffffff");
            g.add_edge(
                Arrow::new(
                    LineEndKind::None,
                    LineEndKind::Arrow,
                    LineStyleKind::Dashed,
                    "restart",
                    &style,
                    &None,
                    &None,
                ),
                from,
                to,
            );
        }
    }
    let mut svg = SVGWriter::new();
    g.do_it(false, false, false, &mut svg);
    fit_height(&svg.finalize())
}

/// The number after `key="` in `tag`.
fn attribute(tag: &str, key: &str) -> Option<f64> {
    let at = tag.find(&format!(" {key}=\""))? + key.len() + 3;
    tag[at..].split('"').next()?.parse().ok()
}

/// The drawing with its height cut to its lowest node plus a margin: layout-rs reserves room
/// below for each label as tall as the label is wide.
fn fit_height(svg: &str) -> String {
    let mut bottom: f64 = 0.0;
    for (open, low) in [("<rect", ["y", "height"]), ("<ellipse", ["cy", "ry"])] {
        for piece in svg.split(open).skip(1) {
            let tag = piece.split('>').next().unwrap_or_default();
            if let (Some(a), Some(b)) = (attribute(tag, low[0]), attribute(tag, low[1])) {
                bottom = bottom.max(a + b);
            }
        }
    }
    let Some(head_end) = svg
        .find("<svg")
        .and_then(|i| svg[i..].find('>').map(|j| i + j))
    else {
        return svg.to_string();
    };
    let head = &svg[..head_end];
    let (Some(width), Some(height)) = (attribute(head, "width"), attribute(head, "height")) else {
        return svg.to_string();
    };
    let fitted = (bottom + 20.0).min(height);
    let new_head = head
        .replace(
            &format!(" height=\"{height}\""),
            &format!(" height=\"{fitted}\""),
        )
        .replace(
            &format!(" viewBox=\"0 0 {width} {height}\""),
            &format!(" viewBox=\"0 0 {width} {fitted}\""),
        );
    format!("{new_head}{}", &svg[head_end..])
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::network::{Action, ActionKind, Vector};

    #[test]
    fn draws_every_node_and_greys_the_unreachable() {
        let action = |name: &str| Action {
            name: name.into(),
            channel: "cart.force".into(),
            priority: 1.0,
            duration: Some(0.5),
            subnetwork: None,
            kind: ActionKind::Free { urgency: 1.0 },
        };
        let network = Network {
            force_scale: 10.0,
            time_unit: 1.0,
            subnetworks: vec![],
            actions: vec![action("a1"), action("lonely")],
            resets: vec![],
            vectors: vec![Vector {
                source: ROOT.into(),
                target: "a1".into(),
                magnitude: 0.42,
            }],
        };
        let svg = network_svg(&network);
        assert!(svg.contains("<svg"), "{svg}");
        for text in ["root", "a1", "lonely", "+0.42"] {
            assert!(svg.contains(text), "{text} missing from {svg}");
        }
        assert!(
            svg.contains("#bbbbbb"),
            "the unreachable action is greyed: {svg}"
        );
    }
}
