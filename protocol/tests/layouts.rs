//! Trigger-network layouts: the unguided generator (Table 4.4), the guided quadruped (Table 4.5),
//! relays, resets and direct joint control in job files, and their gene counts.

mod common;

use protocol::network::{ActionKind, NodeKind, ROOT};
use protocol::{Job, Network};
use std::collections::BTreeMap;

fn test_job(name: &str) -> Job {
    common::load(&format!("tests/jobs/{name}"))
}

#[test]
fn unguided_generator_gives_the_structure_of_table_4_4() {
    let job = test_job("quadruped-unguided.toml");
    let spec = job.layout().spec();
    assert_eq!(spec.subnetworks.len(), 4);
    let relays: Vec<&str> = spec.subnetworks.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(relays, ["b1", "b2", "b3", "b4"]);
    let home = |node: &str| -> Option<String> {
        if relays.contains(&node) {
            return Some(node.to_string());
        }
        spec.actions
            .iter()
            .find(|a| a.name == node)
            .and_then(|a| a.subnetwork.clone())
    };
    let mut actions: BTreeMap<String, usize> = BTreeMap::new();
    for a in &spec.actions {
        *actions.entry(a.subnetwork.clone().unwrap()).or_default() += 1;
    }
    let mut inside: BTreeMap<String, usize> = BTreeMap::new();
    let mut connections = Vec::new();
    let mut from_root = 0;
    for v in &spec.vectors {
        match (v.from.as_str(), home(&v.from), home(&v.to)) {
            (ROOT, _, _) => from_root += 1,
            (_, Some(a), Some(b)) if a == b => *inside.entry(a).or_default() += 1,
            (from, _, _) => {
                assert!(relays.contains(&from) && relays.contains(&v.to.as_str()));
                connections.push((v.from.clone(), v.to.clone()));
            }
        }
    }
    for b in &relays {
        assert_eq!(actions[*b], 8, "8 actions in {b}");
        assert_eq!(
            inside[*b], 36,
            "36 vectors in {b}: the 9·8/2 pairs of relay + 8 actions"
        );
    }
    assert_eq!(
        connections.len(),
        6,
        "every pair of the 4 subnetworks: {connections:?}"
    );
    assert_eq!(from_root, 4);
    // One signed vector per pair: no pair appears twice, in either direction.
    let mut pairs: Vec<(String, String)> = spec
        .vectors
        .iter()
        .map(|v| {
            let (a, b) = (v.from.clone(), v.to.clone());
            if a < b {
                (a, b)
            } else {
                (b, a)
            }
        })
        .collect();
    let n = pairs.len();
    pairs.sort();
    pairs.dedup();
    assert_eq!(pairs.len(), n);
    // 4 × (8 actions × 2 + 36 vectors × 2) + 6 connections × 2 = 364 (thesis: 358).
    assert_eq!(job.layout().genes().len(), 364);
    assert!(job.layout().describe().ends_with("genes: 364"));
}

#[test]
fn guided_quadruped_has_the_layout_of_table_4_5() {
    let job = test_job("quadruped-guided.toml");
    let genes = common::gene_names(&job);
    assert_eq!(
        genes.len(),
        32,
        "16 actions × (angle, urgency); every vector fixed"
    );
    assert_eq!(
        &genes[..4],
        ["a11.target", "a11.urgency", "a12.target", "a12.urgency"]
    );
    assert!(job.layout().describe().ends_with("genes: 32"));
    let genome: Vec<f64> = job.layout().genes().iter().map(|g| g.init.hi).collect();
    let net = job.layout().decode(&genome).unwrap();
    assert_eq!(net.kind_of("b2"), Some(NodeKind::Relay));
    assert_eq!(net.kind_of("reset"), Some(NodeKind::Reset));
    assert_eq!(net.resets[0].restart, "b1");
    let a11 = net.actions.iter().find(|a| a.name == "a11").unwrap();
    assert_eq!(a11.subnetwork.as_deref(), Some("b1"));
    assert_eq!(a11.time(), Some(2.0), "a hold's duration is its urgency");
    assert!(
        matches!(a11.kind, ActionKind::Hold { target, max_torque, .. }
        if target == 0.785 && max_torque == 20.0)
    );
    // The decoded network survives best.toml.
    let text = toml::to_string(&net).unwrap();
    let back: Network = toml::from_str(&text).unwrap();
    assert_eq!(back, net);
}

#[test]
fn unguided_layouts_keep_the_jobs_own_resets_and_vectors() {
    let text = channels_job(&format!(
        r#"unguided = {{ subnetworks = 2, priority = {{ init = [0.0, 1.0] }} }}
[[network.resets]]
name = "r"
restart = "b1"
{HOLD}[[network.vectors]]
from = "b2.a"
to = "r"
value = {{ fixed = 1.0 }}
"#
    ));
    let job = Job::parse(&text, "t.toml").unwrap_or_else(|e| panic!("{e}"));
    let genes = common::gene_names(&job);
    assert_eq!(
        genes,
        [
            "b1.priority",
            "b2.priority",
            "b1.a.target",
            "b1.a.max_torque",
            "b1.a.priority",
            "b2.a.target",
            "b2.a.max_torque",
            "b2.a.priority",
            "b1->b1.a.value",
            "b1->b1.a.active",
            "b2->b2.a.value",
            "b2->b2.a.active",
            "b1->b2.value",
            "b1->b2.active",
        ]
    );
    let vectors: Vec<(&str, &str)> = job
        .layout()
        .spec()
        .vectors
        .iter()
        .map(|v| (v.from.as_str(), v.to.as_str()))
        .collect();
    assert_eq!(
        vectors,
        [
            ("root", "b1"),
            ("root", "b2"),
            ("b1", "b1.a"),
            ("b2", "b2.a"),
            ("b1", "b2"),
            ("b2.a", "r"),
        ]
    );
}

fn refused(text: &str) -> String {
    Job::parse(text, "bad.toml")
        .expect_err("should be refused")
        .to_string()
}

/// A small job on the `channels` scene with the given `[network]` body.
fn channels_job(network: &str) -> String {
    format!(
        r#"name = "t"
seed = 1
[scene]
kind = "channels"
targets = ["j1", "j2"]
efforts = ["f"]
sensors = ["x"]
[network]
{network}
[fitness]
formula = "1"
[ga]
population = 2
generations = 1
crossover = {{ p = 0.0, alpha = 0.0 }}
mutation = {{ p = 0.0 }}
"#
    )
}

const HOLD: &str = r#"[[network.actions]]
name = "a"
type = "direct"
channel = "j1"
target = { init = [-1.0, 1.0], feasible = [-1.5, 1.5] }
max_torque = { init = [1.0, 5.0] }
urgency = { fixed = 2.0 }
priority = { init = [0.0, 1.0] }
"#;

#[test]
fn every_parameter_may_be_evolved_or_fixed() {
    let text = channels_job(&format!(
        r#"[[network.subnetworks]]
name = "outer"
priority = {{ init = [0.0, 2.0] }}
[[network.subnetworks]]
name = "inner"
parent = "outer"
{HOLD}subnetwork = "inner"
[[network.actions]]
name = "off"
type = "direct"
command = "free"
channel = "j2"
urgency = {{ init = [0.0, 1.0] }}
[[network.vectors]]
from = "root"
to = "outer"
value = {{ init = [0.0, 1.0] }}
active = {{ init = [0.0, 1.0] }}
[[network.vectors]]
from = "outer"
to = "inner"
value = {{ fixed = 0.0 }}
[[network.vectors]]
from = "inner"
to = "a"
value = {{ fixed = 0.0 }}
"#
    ));
    let job = Job::parse(&text, "t.toml").unwrap_or_else(|e| panic!("{e}"));
    let genes = common::gene_names(&job);
    assert_eq!(
        genes,
        [
            "outer.priority",
            "a.target",
            "a.max_torque",
            "a.priority",
            "off.urgency",
            "root->outer.value",
            "root->outer.active",
        ]
    );
    assert_eq!(job.layout().genes()[1].feasible.hi, 1.5);
    let net = job
        .layout()
        .decode(&[1.5, 0.25, 3.0, 0.5, 0.75, 0.5, 0.2])
        .unwrap();
    assert_eq!(net.subnetworks[0].priority, 1.5);
    assert_eq!(net.subnetworks[1].parent.as_deref(), Some("outer"));
    assert_eq!(net.vectors.len(), 2, "root -> outer is inactive at 0.2");
    assert_eq!(
        net.actions[0].kind,
        ActionKind::Hold {
            target: 0.25,
            max_torque: 3.0,
            urgency: 2.0
        }
    );
    assert_eq!(net.actions[1].kind, ActionKind::Free { urgency: 0.75 });
}

#[test]
fn bad_layouts_are_refused_with_reasons() {
    let on_effort = channels_job(&HOLD.replace("channel = \"j1\"", "channel = \"f\""));
    let e = refused(&on_effort);
    assert!(
        e.contains(
            "action `a`: channel `f` takes an effort; a direct action needs a target channel"
        ),
        "{e}"
    );
    let e = refused(&channels_job(
        &HOLD.replace("urgency = { fixed = 2.0 }\n", ""),
    ));
    assert!(e.contains("a direct hold action needs `urgency`"), "{e}");
    let e = refused(&channels_job(&format!(
        "{HOLD}duration = {{ fixed = 1.0 }}\n"
    )));
    assert!(
        e.contains("`duration` does not apply to a direct hold action"),
        "{e}"
    );
    let e = refused(&channels_job(&format!("{HOLD}subnetwork = \"b9\"\n")));
    assert!(
        e.contains("subnetwork `b9`") && e.starts_with("bad.toml:"),
        "{e}"
    );
    let e = refused(&channels_job(&format!(
        "[[network.subnetworks]]\nname = \"p\"\nparent = \"q\"\n[[network.subnetworks]]\nname = \"q\"\nparent = \"p\"\n{HOLD}"
    )));
    assert!(e.contains("nested in itself"), "{e}");
    let e = refused(&channels_job(&format!(
        "[[network.resets]]\nname = \"r\"\nrestart = \"a\"\n{HOLD}"
    )));
    assert!(
        e.contains("restarts `a`, which is neither the root nor a subnetwork"),
        "{e}"
    );
    let e = refused(&channels_job(&format!(
        "{HOLD}[[network.vectors]]\nfrom = \"a\"\nto = \"root\"\nvalue = {{ fixed = 0.0 }}\n"
    )));
    assert!(e.contains("the root has no input vectors"), "{e}");
    let e = refused(&channels_job(&format!(
        "[[network.resets]]\nname = \"r\"\n{HOLD}[[network.vectors]]\nfrom = \"r\"\nto = \"a\"\nvalue = {{ fixed = 0.0 }}\n"
    )));
    assert!(e.contains("a reset has no output vectors"), "{e}");
    let e = refused(&channels_job(&format!(
        "unguided = {{ subnetworks = 2 }}\n[[network.subnetworks]]\nname = \"s\"\n{HOLD}"
    )));
    assert!(
        e.contains("network.unguided") && e.contains("remove subnetwork `s`"),
        "{e}"
    );
    let e = refused(&channels_job(&format!(
        "unguided = {{ subnetworks = 0 }}\n{HOLD}"
    )));
    assert!(e.contains("at least 1 subnetwork"), "{e}");
}

#[test]
fn a_scene_without_the_channel_refuses_a_direct_action() {
    let text = scenario_text("pendulum-strategy.toml");
    let text = text.replacen(
        "[[network.actions]]",
        "[[network.actions]]\nname = \"h\"\ntype = \"direct\"\nchannel = \"hip.axis1\"\ntarget = { fixed = 0.0 }\nmax_torque = { fixed = 1.0 }\nurgency = { fixed = 1.0 }\n\n[[network.actions]]",
        1,
    );
    let e = refused(&text);
    assert!(
        e.contains("channel `hip.axis1`, which this scene does not have (channels: cart.force)"),
        "{e}"
    );
}

fn scenario_text(name: &str) -> String {
    common::read(&format!("scenarios/{name}"))
}

/// A strategy's `input_norm` and a boxes action's `force` must be positive and finite: zero
/// and infinity are refused with the value, a small positive number is taken.
#[test]
fn input_norm_and_force_must_be_positive_and_finite() {
    let strategy = scenario_text("pendulum-strategy.toml");
    for (bad, shown) in [("0.0", "0"), ("inf", "inf"), ("-0.5", "-0.5")] {
        let text = strategy.replacen("input_norm = 0.20944", &format!("input_norm = {bad}"), 1);
        let e = refused(&text);
        assert!(
            e.contains(&format!(
                "input_norm must be a positive number, found {shown}"
            )),
            "{bad}: {e}"
        );
    }
    let text = strategy.replacen("input_norm = 0.20944", "input_norm = 1e-9", 1);
    Job::parse(&text, "ok.toml").unwrap_or_else(|e| panic!("{e}"));
    let boxes = scenario_text("pendulum-boxes.toml");
    for (bad, shown) in [("0.0", "0"), ("inf", "inf")] {
        let e = refused(&boxes.replacen("force = 10.0", &format!("force = {bad}"), 1));
        assert!(
            e.contains(&format!("force must be a positive number, found {shown}")),
            "{bad}: {e}"
        );
    }
    Job::parse(
        &boxes.replacen("force = 10.0", "force = 1e-9", 1),
        "ok.toml",
    )
    .unwrap_or_else(|e| panic!("{e}"));
}

/// Each box's gene pushes right from 0.5 up and left below it (scenarios/pendulum-boxes.toml).
#[test]
fn a_box_gene_of_one_half_or_more_pushes_right() {
    let job = Job::parse(&scenario_text("pendulum-boxes.toml"), "boxes.toml").unwrap();
    let mut genome = vec![0.0; job.layout().genes().len()];
    genome[..4].copy_from_slice(&[0.5, 0.4999, 0.75, 1.0]);
    let net = job.layout().decode(&genome).unwrap();
    let ActionKind::Boxes { right, force, .. } = &net.actions[0].kind else {
        panic!("{:?}", net.actions[0].kind)
    };
    assert_eq!(right[..5], [true, false, true, true, false]);
    assert_eq!(right.len(), 162);
    assert_eq!(*force, 10.0);
}

/// A genome of the wrong length, or with a gene that is not finite, is refused with what is
/// wrong: the lengths, or the gene's index, name and value.
#[test]
fn a_genome_must_fit_the_layout() {
    let job = test_job("pendulum-short.toml");
    let n = job.layout().genes().len();
    let ok = vec![0.5; n];
    job.layout().check(&ok).unwrap();
    let e = job.layout().check(&ok[..n - 1]).unwrap_err().to_string();
    assert!(
        e.contains(&n.to_string()) && e.contains(&(n - 1).to_string()),
        "{e}"
    );
    let e = job
        .layout()
        .decode(&vec![0.5; n + 1])
        .unwrap_err()
        .to_string();
    assert!(e.contains(&(n + 1).to_string()), "{e}");
    let mut bad = ok.clone();
    bad[1] = f64::NAN;
    let e = job.layout().check(&bad).unwrap_err().to_string();
    let name = &job.layout().genes()[1].name;
    assert!(e.contains("NaN") && e.contains(name.as_str()), "{e}");
}

/// A trigger-magnitude unit stands for one second unless `[network] time_unit` says otherwise
/// (§4.3.6: a source without a duration triggers at t0 + magnitude · time unit).
#[test]
fn time_unit_is_one_second_unless_the_network_says() {
    let net = |text: &str| {
        let job = Job::parse(text, "t.toml").unwrap_or_else(|e| panic!("{e}"));
        let n = job.layout().genes().len();
        job.layout().decode(&vec![0.5; n]).unwrap()
    };
    let text = channels_job(HOLD);
    assert_eq!(net(&text).time_unit, 1.0);
    let text = text.replacen("[network]\n", "[network]\ntime_unit = 0.25\n", 1);
    assert_eq!(net(&text).time_unit, 0.25);
}
